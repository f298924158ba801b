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
"""Which implementation of the per-cycle numerics runs: the compiled kernels or the reference.

``PLOW_SLIP_KERNELS=compiled`` (the default) runs the numba kernels of
:mod:`~plow_slip_ros.model.compiled`; ``PLOW_SLIP_KERNELS=reference`` the pure numpy code of
:mod:`~plow_slip_ros.model.contact` and :mod:`~plow_slip_ros.model.equilibrium`, which stays the
reference the kernels are tested against (``test/test_kernels.py``). A model reads the
variable when it is built (:class:`~plow_slip_ros.model.equilibrium.SlipModel`,
``kernels=None``), so one process may hold models of both kinds;
:func:`plow_slip_ros.model.warm_up` compiles or loads the kernels before a first cycle.
"""
from __future__ import annotations

import os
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
