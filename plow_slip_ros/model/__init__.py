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
"""Physics core: the quasi-static slip model of the plowing unit (numpy/scipy, numba kernels).

Public API (kept stable): :class:`HitchLoad`, :func:`solve` and the result :class:`SlipState`
(with its :class:`SolverRecord`); plus :class:`Params`, :class:`SlipModel`, the running gear
(:func:`running_gear`), :mod:`limits`, :mod:`trajectory`. The model reads no files: a parameter
file is read by :func:`plow_slip_ros.pipeline.config.load_params`. :func:`warm_up` readies
the compiled kernels (:mod:`~plow_slip_ros.model.backend` selects them or the numpy reference).
"""
import time

from plow_slip_ros.model.backend import selected_kernels
from plow_slip_ros.model.contact import Quadrature
from plow_slip_ros.model.equilibrium import SlipModel, SlipState, SolverRecord, model_for, solve
from plow_slip_ros.model.loads import HitchLoad
from plow_slip_ros.model.params import GRAVITY, PARAMETER_SPECS, Params
from plow_slip_ros.model.running_gear import RunningGear, TrackedGear, WheeledGear, running_gear
from plow_slip_ros.model.trajectory import Pose2D, predict_path

__all__ = ['GRAVITY', 'HitchLoad', 'PARAMETER_SPECS', 'Params', 'Quadrature', 'RunningGear',
           'SlipModel', 'SlipState', 'SolverRecord', 'TrackedGear', 'WheeledGear', 'model_for',
           'running_gear', 'solve', 'warm_up']


def warm_up() -> float:
    """Compile, or load from the on-disk cache, every compiled kernel; the time it took [s].

    Solves a wheeled and a tracked tractor of the default parameters (plain, feed-forward
    and, with an open differential, the finite-difference path) with the compiled kernels,
    and predicts a path from each solution, so that every kernel a cycle calls is ready: the
    first cycle then costs what the others do. A no-op (0.0) with ``PLOW_SLIP_KERNELS=reference``.
    """
    if selected_kernels() == 'reference':
        return 0.0
    start = time.perf_counter()
    base = Params.defaults()
    load = HitchLoad((-20000.0, 1500.0), (0.0, 0.0), 2000.0)
    for flat in ({'tractor.kind': 'wheeled'}, {'tractor.kind': 'tracked'},
                 {'tractor.kind': 'wheeled', 'tractor.drive': 'open_differential'}):
        model = SlipModel(Params.from_flat(flat, base), kernels='compiled')
        state = model.solve(load)
        predict_path(state, Pose2D(), 10.0, 0.5, kernels='compiled')
        model.solve(load, state)
        model.solve(load, feedforward=True)
        model.contact.evaluate(0.1, 0.01, 0.01, 0.05, jacobian=True, steer_derivative=True)
    return time.perf_counter() - start
