"""Plant simulator: synthetic field bags of a plowing tractor.

Deliberately independent of the node's slip model (it never imports
:mod:`plow_slip_ros.model`): planar rigid-body dynamics with inertia, Janosi-Hanamoto
shear-displacement contact, ASAE D497 draft with coloured noise, noisy sensors. Entry points:

- :func:`simulate` writes a rosbag2 MCAP bag folder and returns a :class:`SimSummary`;
- :func:`run` simulates in memory (closed loop with any :class:`Driver`) and returns a
  :class:`SimResult`;
- :data:`SCENARIOS` / :func:`get_scenario` / :func:`scenario_names`: the named scenarios.

``plow-slip simulate --scenario NAME -o DIR`` (:mod:`plow_slip_ros.cli.bags`) writes a bag from
the command line.
"""
from plow_slip_ros.sim.bag import TOPICS, SimSummary, TopicSpec, simulate, write_bag
from plow_slip_ros.sim.driver import ABLine, Driver, FixedSteering, PurePursuit
from plow_slip_ros.sim.engine import Sample, SimResult, run
from plow_slip_ros.sim.errors import (
    BagExistsError, SimError, SimParameterError, UnknownScenarioError)
from plow_slip_ros.sim.scenarios import SCENARIOS, Scenario, get_scenario, scenario_names
from plow_slip_ros.sim.sensors import TRUTH_LABELS, Measurement, TruthState

__all__ = [
    'ABLine', 'BagExistsError', 'Driver', 'FixedSteering', 'Measurement', 'PurePursuit',
    'SCENARIOS', 'Sample', 'Scenario', 'SimError', 'SimParameterError', 'SimResult',
    'SimSummary', 'TOPICS', 'TRUTH_LABELS', 'TopicSpec', 'TruthState', 'UnknownScenarioError',
    'get_scenario', 'run', 'scenario_names', 'simulate', 'write_bag',
]
