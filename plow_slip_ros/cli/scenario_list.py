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
"""The simulator's scenario names as a light table, for the parser of ``plow-slip evaluate``.

Importing :mod:`plow_slip_ros.sim` costs seconds (scipy.signal); building the argument parser
must not. ``test_cli.py`` pins these tuples against :func:`plow_slip_ros.sim.scenario_names`
and :data:`plow_slip_ros.tools.evaluate.DEFAULT_SCENARIOS`.
"""
#: Every scenario of :data:`plow_slip_ros.sim.SCENARIOS`, in its order (the simulator's light
#: table: importing it imports neither numpy nor scipy).
from plow_slip_ros.sim.scenario_table import SCENARIO_NAMES  # noqa: F401

#: The evaluation's default scenarios (:data:`plow_slip_ros.tools.evaluate.DEFAULT_SCENARIOS`).
DEFAULT_SCENARIOS = ('field_wheeled_furrow', 'field_wheeled_soil_change',
                     'field_wheeled_draft_step', 'field_crawler_offset_plow',
                     'field_wheeled_rigid_plow', 'field_wheeled_wet_patch',
                     'field_wheeled_fault')
#: The default tuning's scenarios (:data:`plow_slip_ros.tools.evaluate.TUNING_SCENARIOS`).
TUNING_SCENARIOS = DEFAULT_SCENARIOS[:4]
