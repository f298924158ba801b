# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""Which implementation of the plant step runs: the compiled kernels or the numpy reference.

``PLOW_SLIP_SIM_KERNELS`` selects the simulator's (``compiled``, the default, or
``reference``); when it is unset the model's ``PLOW_SLIP_KERNELS`` decides, so that
``PLOW_SLIP_KERNELS=reference`` runs everything on the numpy reference. ``compiled`` runs the
numba kernels of :mod:`~plow_slip_ros.sim.compiled` (:class:`~.compiled.CompiledBody`);
``reference`` the numpy code of :mod:`~plow_slip_ros.sim.plant` and
:mod:`~plow_slip_ros.sim.dynamics`, which stays the reference the kernels are tested against
(``test/test_sim_kernels.py``). A run reads the variables when it starts
(:func:`~plow_slip_ros.sim.engine.run`, ``kernels=None``). This module imports nothing heavy
(the simulator's light table does not pay for numba).
"""
from __future__ import annotations

import os
from typing import Literal

from plow_slip_ros.sim.errors import SimParameterError

SimKernels = Literal['compiled', 'reference']
#: The simulator's own switch; it takes precedence over :data:`MODEL_VARIABLE`.
KERNELS_VARIABLE = 'PLOW_SLIP_SIM_KERNELS'
#: The model's switch (its backend module), read when the simulator's is unset.
MODEL_VARIABLE = 'PLOW_SLIP_KERNELS'
KERNELS: tuple[SimKernels, ...] = ('compiled', 'reference')


def selected_kernels(kernels: str | None = None) -> SimKernels:
    """``kernels`` checked, or the environment's choice when None (default ``compiled``).

    Raises:
        SimParameterError: the value is neither ``compiled`` nor ``reference``.
    """
    source = 'kernels'
    if kernels is None:
        for source in (KERNELS_VARIABLE, MODEL_VARIABLE):
            kernels = os.environ.get(source, '').strip()
            if kernels:
                break
        else:
            kernels = 'compiled'
    if kernels not in KERNELS:
        raise SimParameterError(f'{source}={kernels!r}: expected one of {", ".join(KERNELS)}')
    return kernels  # type: ignore[return-value]
