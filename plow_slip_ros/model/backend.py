"""Which implementation of the per-cycle numerics runs: the compiled kernels or the reference.

``PLOW_SLIP_KERNELS=compiled`` (the default) runs the numba kernels of
:mod:`~plow_slip_ros.model.compiled`; ``PLOW_SLIP_KERNELS=reference`` the pure numpy code of
:mod:`~plow_slip_ros.model.contact` and :mod:`~plow_slip_ros.model.equilibrium`, which stays the
reference the kernels are tested against (``test/test_kernels.py``). A model reads the variable
when it is built (:class:`~plow_slip_ros.model.equilibrium.SlipModel`, ``kernels=None``), so one
process may hold models of both kinds.
"""
from __future__ import annotations

import os
import time
from typing import Literal

from plow_slip_ros.errors import InputError

Kernels = Literal['compiled', 'reference']
#: The environment variable that selects the implementation.
KERNELS_VARIABLE = 'PLOW_SLIP_KERNELS'
KERNELS: tuple[Kernels, ...] = ('compiled', 'reference')


def selected_kernels(kernels: str | None = None) -> Kernels:
    """``kernels`` checked, or the environment's choice when None (default ``compiled``).

    Raises:
        InputError: the value is neither ``compiled`` nor ``reference``.
    """
    source = 'kernels'
    if kernels is None:
        source = KERNELS_VARIABLE
        kernels = os.environ.get(KERNELS_VARIABLE, '').strip() or 'compiled'
    if kernels not in KERNELS:
        raise InputError(f'{source}={kernels!r}: expected one of {", ".join(KERNELS)}')
    return kernels  # type: ignore[return-value]


def warm_up() -> float:
    """Compile, or load from the on-disk cache, every compiled kernel; the time it took [s].

    Solves a wheeled and a tracked tractor of the default parameters (plain, feed-forward
    and, with an open differential, the finite-difference path) with the compiled kernels,
    so that every kernel a cycle calls is ready: the first cycle then costs what the others
    do. A no-op (0.0) with ``PLOW_SLIP_KERNELS=reference``.
    """
    if selected_kernels() == 'reference':
        return 0.0
    from plow_slip_ros.model.equilibrium import SlipModel
    from plow_slip_ros.model.loads import HitchLoad
    from plow_slip_ros.model.params import Params
    start = time.perf_counter()
    base = Params.defaults()
    load = HitchLoad((-20000.0, 1500.0), (0.0, 0.0), 2000.0)
    for flat in ({'tractor.kind': 'wheeled'}, {'tractor.kind': 'tracked'},
                 {'tractor.kind': 'wheeled', 'tractor.drive': 'open_differential'}):
        model = SlipModel(Params.from_flat(flat, base), kernels='compiled')
        state = model.solve(load)
        model.solve(load, state)
        model.solve(load, feedforward=True)
        model.contact.evaluate(0.1, 0.01, 0.01, 0.05, jacobian=True, steer_derivative=True)
    return time.perf_counter() - start
