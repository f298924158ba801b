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
"""Plant simulator: synthetic field bags of a plowing tractor.

Deliberately independent of the node's slip model (it never imports
:mod:`plow_slip_ros.model`): planar rigid-body dynamics with inertia, Janosi-Hanamoto
shear-displacement contact, ASAE D497 draft with coloured noise, noisy sensors. Entry points:

- :func:`simulate` writes a rosbag2 MCAP bag folder and returns a :class:`SimSummary`;
- :func:`run` simulates in memory (closed loop with any :class:`Driver`) and returns a
  :class:`SimResult`; a :class:`PlantObserver` driver also sees the true plant
  (:class:`PlantView`: its steady need and draft slope, :mod:`~plow_slip_ros.sim.steady`);
- :data:`SCENARIOS` / :func:`get_scenario` / :func:`scenario_names`: the named scenarios;
  :mod:`plow_slip_ros.sim.scenario_table` is their light table (no numpy).

The names below load their module on first use (PEP 562), so that importing
:mod:`plow_slip_ros.sim.scenario_table` costs no numpy, scipy or rosbags.

``plow-slip simulate --scenario NAME -o DIR`` (:mod:`plow_slip_ros.cli.bags`) writes a bag from
the command line.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from plow_slip_ros.sim.bag import TOPICS, SimSummary, TopicSpec, simulate, write_bag
    from plow_slip_ros.sim.driver import (
        ABLine, Driver, FixedSteering, PlantObserver, PurePursuit)
    from plow_slip_ros.sim.engine import Sample, SimResult, run
    from plow_slip_ros.sim.errors import (
        BagExistsError, SimError, SimParameterError, UnknownScenarioError)
    from plow_slip_ros.sim.scenarios import SCENARIOS, Scenario, get_scenario, scenario_names
    from plow_slip_ros.sim.sensors import (
        TRUTH_LABELS, FaultWindow, Measurement, TruthState)
    from plow_slip_ros.sim.steady import PlantView, SteadyState, SteadyStateError

#: Public name -> the module that defines it.
HOMES = {
    'TOPICS': 'bag', 'SimSummary': 'bag', 'TopicSpec': 'bag', 'simulate': 'bag',
    'write_bag': 'bag',
    'ABLine': 'driver', 'Driver': 'driver', 'FixedSteering': 'driver',
    'PlantObserver': 'driver', 'PurePursuit': 'driver',
    'Sample': 'engine', 'SimResult': 'engine', 'run': 'engine',
    'BagExistsError': 'errors', 'SimError': 'errors', 'SimParameterError': 'errors',
    'UnknownScenarioError': 'errors',
    'SCENARIOS': 'scenarios', 'Scenario': 'scenarios', 'get_scenario': 'scenarios',
    'scenario_names': 'scenarios',
    'TRUTH_LABELS': 'sensors', 'FaultWindow': 'sensors', 'Measurement': 'sensors',
    'TruthState': 'sensors',
    'PlantView': 'steady', 'SteadyState': 'steady', 'SteadyStateError': 'steady',
}

__all__ = [
    'ABLine', 'BagExistsError', 'Driver', 'FaultWindow', 'FixedSteering', 'Measurement',
    'PlantObserver', 'PlantView', 'PurePursuit', 'SCENARIOS', 'Sample', 'Scenario', 'SimError',
    'SimParameterError', 'SimResult', 'SimSummary', 'SteadyState', 'SteadyStateError', 'TOPICS',
    'TRUTH_LABELS', 'TopicSpec', 'TruthState', 'UnknownScenarioError', 'get_scenario', 'run',
    'scenario_names', 'simulate', 'write_bag',
]


def __getattr__(name: str) -> Any:
    """Load the module of a public name on first use (PEP 562)."""
    home = HOMES.get(name)
    if home is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{home}'), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names."""
    return sorted(set(globals()) | set(HOMES))
