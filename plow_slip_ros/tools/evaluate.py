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
"""Closed-loop evaluation: does the feed-forward hold the line better than its best peers?

``plow-slip evaluate`` (:mod:`plow_slip_ros.cli.evaluate`) runs the plant simulator
(:mod:`plow_slip_ros.sim`) in closed loop on a straight AB line at plowing speed, every
scenario with each controller of :mod:`plow_slip_ros.tools.controllers`, over several seeds:

- ``tracker``: pure pursuit alone (the baseline every controller builds on);
- the **peers** (:data:`PEERS`), which use only what a production tractor has (RTK pose and
  velocity, yaw rate, the measured steering angle or belt speeds; no hitch force, no truth):
  ``integral`` (AgOpenGPS's integral, :class:`~.controllers.AgOpenGPSIntegral`),
  ``yaw_observer`` (:class:`~.controllers.YawRateObserver`) and ``sideslip_observer``
  (Lenain et al., :class:`~.controllers.SideslipObserver`);
- ``feedforward``: pure pursuit plus the
  :class:`~plow_slip_ros.pipeline.processor.SlipProcessor`'s steering correction and heading
  offset (what ``slip_node`` publishes, from the hitch sensor and the noisy measurements);
  ``feedforward_draft_only`` the same on draft pins (F_x only);
- ``oracle_feedforward`` (:data:`~.scoring.ORACLE`, :class:`~.controllers.OracleFeedForward`):
  the yaw-rate observer at its tuned τ plus the plant's TRUE steady need at the true draft
  (the simulator's own force balance): the limit of what a force feed-forward can add. It
  is not tuned (the observer's tuning), only given its tool offset like every controller.

Every controller's free parameters are tuned per tractor kind on TUNING seeds disjoint from
the scored seeds (:mod:`plow_slip_ros.tools.tuning`; checked by :func:`check_disjoint`), on
the :data:`TUNING_SCENARIOS`. All controllers of a scenario and seed see the same noise. A
run lasts long enough for a pass of ``length`` metres (:func:`pass_duration`); the metrics
cover the pass from its start (the plow-in: every controller starts from its initial state)
to ``length`` metres along the line.

Metrics of one run, at C (the true pose) and at the plow (its true lateral position: the
truth column ``plow_y`` when the simulator has one, else C's pose and the plow point
(x_P, y_P) of ``base_link``, minus its nominal offset y_P and the controller's tool offset
of :class:`ControllerSettings`, calibrated on the tuning seeds as a user sets it once per
tractor), the aggregates over the seeds and the targets: :mod:`plow_slip_ros.tools.scoring`.
Events: ``plow_in`` (the scenario's ``plow_in`` position when it has one, else the start of
the pass), ``draft_step`` (the first depth change of the plow) and ``soil_change`` (the first
soil change).

A scenario with fault windows (``field_wheeled_fault``) also runs each feed-forward on the
same seeds without the faults (its twin: the same plant, bit for bit, up to the first
fault): the fault score is the peak at C each fault adds (:func:`~.scoring.fault_scores`).
Each feed-forward records, at 100 m of plowing after the plow-in and after each event, the
node's identified draft slope (when it publishes one) beside the plant's true one
(:func:`~.scoring.identification_scores`).

The processor is set up from the preset of the tractor's kind (``config/wheeled.yaml``) with
the node settings of that file, except ``wrench_sensor.x/.y``, set to the simulated hitch
sensor (``node_overrides`` / ``--set NAME=VALUE`` override a node setting). Runs go to a
process pool ('spawn' context) whose workers die with the parent, SIGKILL included
(:func:`plow_slip_ros.tools.lifetime.process_pool`); each run depends only on its scenario,
controller, seed and settings, so the numbers do not depend on the number of workers.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from plow_slip_ros.errors import InputError
from plow_slip_ros.sim import SCENARIOS, Scenario, get_scenario, run
from plow_slip_ros.sim.driver import PurePursuit
from plow_slip_ros.sim.sensors import EXTRA_TRUTH_LABELS
from plow_slip_ros.tools.controllers import (
    ADAPTATION_SETTING, ORACLE_NEED_TIME_CONSTANT, AgOpenGPSIntegral, FeedForward,
    OracleFeedForward, SideslipObserver, YawRateObserver)
from plow_slip_ros.tools.lifetime import process_pool
from plow_slip_ros.tools.scoring import (
    EVENT_WINDOW, EVENTS, FAULT_SETTLE, ORACLE, PEERS, TARGETS, aggregate, fault_scores,
    identification_scores, series_metrics, steering_activity, targets, targets_summary,
    window_peaks)

__all__ = ['CONTROLLERS', 'DEFAULT_SCENARIOS', 'EVENTS', 'FEEDFORWARDS', 'ORACLE', 'PEERS',
           'SCORED_SEEDS', 'TARGETS', 'TUNING_SCENARIOS', 'ControllerSettings', 'Evaluation',
           'aggregate', 'check_disjoint', 'check_length', 'check_seeds', 'evaluate',
           'evaluate_runs', 'identify_at', 'make_driver', 'make_processor', 'pass_duration',
           'quick_scenario', 'reaching_length', 'relaxation_length', 'run_controller',
           'run_tasks', 'scenario_events', 'series_metrics', 'steering_activity', 'targets',
           'with_params', 'without_faults']

#: Every field scenario (the realistic plant: valve, GNSS, draft spectrum, soil, slope, tyres,
#: plow sway, plow-in; the simulator's FIELD_SCENARIOS), both kinds; the idealised scenarios
#: (``wheeled_furrow``, ...) run by name.
DEFAULT_SCENARIOS = ('field_wheeled_furrow', 'field_wheeled_soil_change',
                     'field_wheeled_draft_step', 'field_crawler_offset_plow',
                     'field_wheeled_rigid_plow', 'field_wheeled_wet_patch',
                     'field_wheeled_fault')
#: The scenarios the default tuning runs on, one tuning per tractor kind (the rigid plow, the
#: wet patch and the faults are scored, not tuned on: the fault pass is the furrow's plant).
TUNING_SCENARIOS = ('field_wheeled_furrow', 'field_wheeled_soil_change',
                    'field_wheeled_draft_step', 'field_crawler_offset_plow')
#: The feed-forward with a hitch dynamometer (F_x, F_y, T_z) and with draft pins (F_x only).
FEEDFORWARDS = ('feedforward', 'feedforward_draft_only')
CONTROLLERS = ('tracker',) + PEERS + FEEDFORWARDS + (ORACLE,)
NO_ADAPTATION = 'feedforward_no_adaptation'   # informational, on request
RELAXATION_SETTING = 'observer.relaxation_length'
IDENTIFICATION_SETTING = 'identification.enabled'
OBSERVER_SETTING = 'observer.time_constant'
#: [Hz] ``visualization.rate`` of the closed loop's processor: markers and the predicted path
#: once, at the first cycle (the controller reads neither; the corrections do not depend on
#: them); a ``node_overrides`` entry wins.
VISUALIZATION_RATE = 1e-6
SCORED_SEEDS = tuple(range(1, 11))
PASS_LENGTH = 300.0         # [m] of a scored pass
MIN_LENGTH = 20.0           # [m]
MAX_LENGTH = 3000.0         # [m]
SHORT_PASS = 100.0          # [m] shortest pass of reaching_length (no event: the plow-in)
AFTER_EVENTS = 15.0         # [m] of a reaching_length pass past the last event's window
QUICK_EVENT_X = 75.0        # [m] where a quick pass moves its events (Scenario.with_event_at)
SPEED_MARGIN = 0.65         # the pass lasts length / (SPEED_MARGIN · V_t): 35 % slip at most
PASS_DONE_MARGIN = 1.0      # [m] past the pass's length where a run stops
PASS_DONE_HEADING = math.pi / 4   # [rad] largest heading error from the line at that stop
IDENTIFY_AFTER = 100.0      # [m] of plowing after which the identified slope is checked


@dataclass(frozen=True)
class ControllerSettings:
    """What a user of the controllers would tune (nothing of the scenario).

    Attributes:
        lookahead: Pure pursuit look-ahead [m]; None: the scenario's.
        integral_gain: AgOpenGPS purePursuitIntegralGain (1: 0.02 per cycle).
        guidance_rate: AgOpenGPS guidance cycles per second, the GNSS fix rate [Hz].
        preset: Parameter file or preset name for the processor; None: by tractor kind.
        node_overrides: Node settings for the processor (flat names) over the preset's.
        use_heading_offset: The feed-forward's pure pursuit also takes the processor's
            heading offset −ψ (steers the predicted course, not the body axis).
        yaw_time_constant: τ of the yaw-rate disturbance observer [s].
        yaw_use_course: The yaw-rate observer's pure pursuit steers the course over ground.
        sideslip_settling_distance: d₀ of Lenain's law [m] (K_p = 1/d₀², K_d = 2/d₀).
        sideslip_observer_gain: g of the sideslip observer [1/m].
        observer_time_constant: The feed-forward's residual observer τ
            (``observer.time_constant``) [s]; 0: off (the online adaptation instead;
            with the observer the adaptation is off: the node refuses both together).
            Either way the trial sets ``adaptation.enabled``, not the preset.
        draft_only_observer_time_constant: The same τ for the draft-pin feed-forward,
            tuned on its own (its model error differs: the lateral force comes from the
            plow geometry); None: ``observer_time_constant``.
        relaxation_length: The tyres' relaxation length σ [m] both observers lag the
            measured control by (σ/V; the yaw-rate observer and the feed-forward's
            ``observer.relaxation_length``); None: the preset's.
        identification: The feed-forward identifies its draft sensitivity online
            (``identification.enabled``: c_ff(0) + w·b·D, docs/model.md §8b); needs its
            residual observer (``observer_time_constant`` > 0).
        draft_only_identification: The same for the draft-pin feed-forward (its own τ
            must be > 0); None: ``identification``.
        oracle_time_constant: τn of the oracle's low-pass on the plant's true steady need [s]
            (:class:`~.controllers.OracleFeedForward`; not tuned).
        tool_offsets: Controller -> the implement's lateral offset [m] a user sets once per
            tractor (AgOpenGPS's "tool offset"), measured on the tuning seeds
            (:func:`~plow_slip_ros.tools.tuning.tune`): the mean lateral offset of the plow
            from its nominal y_P while that controller holds C on the line, mostly the
            plow's own side slip on the hitch. The plow is scored from y_P + offset; missing:
            0 (nothing calibrated).
    """

    lookahead: float | None = None
    integral_gain: float = 1.0
    guidance_rate: float = 10.0
    preset: str | None = None
    node_overrides: Mapping[str, Any] = field(default_factory=dict)
    use_heading_offset: bool = True
    yaw_time_constant: float = 1.0
    yaw_use_course: bool = True
    sideslip_settling_distance: float = 6.0
    sideslip_observer_gain: float = 0.2
    observer_time_constant: float = 0.0
    draft_only_observer_time_constant: float | None = None
    relaxation_length: float | None = None
    identification: bool = False
    draft_only_identification: bool | None = None
    oracle_time_constant: float = ORACLE_NEED_TIME_CONSTANT
    tool_offsets: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Refuse an identification without its residual observer (the node refuses it)."""
        if self.identification and self.observer_time_constant <= 0.0:
            raise ValueError('the feed-forward\'s identification needs its residual observer '
                             '(observer_time_constant > 0)')
        if self.draft_only_identified and self.draft_only_time_constant <= 0.0:
            raise ValueError('the draft-pin feed-forward\'s identification needs its residual '
                             'observer (draft_only_observer_time_constant > 0)')

    @property
    def draft_only_time_constant(self) -> float:
        """The draft-pin feed-forward's residual observer τ [s]."""
        return self.observer_time_constant if self.draft_only_observer_time_constant is None \
            else self.draft_only_observer_time_constant

    @property
    def draft_only_identified(self) -> bool:
        """Does the draft-pin feed-forward identify its draft sensitivity?"""
        return self.identification if self.draft_only_identification is None \
            else self.draft_only_identification

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready.

        The identification switches are in it only when set (``identification`` true,
        ``draft_only_identification`` not None): the cache key of a tuning that never set them
        stays that of the configurations before they existed, so its cached trials are reused.
        """
        switches: dict[str, Any] = {}
        if self.identification:
            switches['identification'] = True
        if self.draft_only_identification is not None:
            switches['draft_only_identification'] = self.draft_only_identification
        return {**self._fields(), **switches}

    def _fields(self) -> dict[str, Any]:
        return {'lookahead': self.lookahead, 'integral_gain': self.integral_gain,
                'guidance_rate': self.guidance_rate, 'preset': self.preset,
                'node_overrides': dict(self.node_overrides),
                'use_heading_offset': self.use_heading_offset,
                'yaw_time_constant': self.yaw_time_constant,
                'yaw_use_course': self.yaw_use_course,
                'sideslip_settling_distance': self.sideslip_settling_distance,
                'sideslip_observer_gain': self.sideslip_observer_gain,
                'observer_time_constant': self.observer_time_constant,
                'draft_only_observer_time_constant':
                    self.draft_only_observer_time_constant,
                'relaxation_length': self.relaxation_length,
                'oracle_time_constant': self.oracle_time_constant,
                'tool_offsets': dict(self.tool_offsets)}


def make_processor(scenario: Scenario, settings: ControllerSettings = ControllerSettings(),
                   *, adaptation: bool | None = None, sensor: str | None = None):
    """A fresh :class:`SlipProcessor` for the scenario's tractor and hitch sensor.

    ``visualization.rate`` is :data:`VISUALIZATION_RATE` unless the node overrides set it.

    Args:
        scenario: Gives the tractor kind (preset) and the hitch sensor position.
        settings: The preset and node overrides.
        adaptation: Force ``adaptation.enabled`` (None: the preset's).
        sensor: Force ``wrench_sensor.kind`` (None: the preset's).
    """
    from plow_slip_ros.pipeline.processor import SlipProcessor
    node = {'visualization.rate': VISUALIZATION_RATE,
            'wrench_sensor.x': float(scenario.hitch.x),
            'wrench_sensor.y': float(scenario.hitch.y),
            OBSERVER_SETTING: float(settings.observer_time_constant),
            IDENTIFICATION_SETTING: bool(settings.identification),
            # the observer replaces the online adaptation; without it, the adaptation
            ADAPTATION_SETTING: settings.observer_time_constant <= 0.0,
            **settings.node_overrides}
    if settings.relaxation_length is not None:
        node[RELAXATION_SETTING] = float(settings.relaxation_length)
    if adaptation is not None:
        node[ADAPTATION_SETTING] = bool(adaptation)
    if sensor is not None:
        node['wrench_sensor.kind'] = sensor
    params, node_settings = _node_config(scenario, settings, node)
    return SlipProcessor(params, node_settings)


def _node_config(scenario: Scenario, settings: ControllerSettings, node: Mapping[str, Any]):
    """(model parameters, node Settings) of the preset with the node settings ``node``."""
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_node_config
    return load_node_config(preset_path(settings.preset or scenario.kind), dict(node))


def relaxation_length(scenario: Scenario, settings: ControllerSettings) -> float:
    """σ [m] of :class:`ControllerSettings`, or the preset's (with the node overrides)."""
    if settings.relaxation_length is not None:
        return float(settings.relaxation_length)
    return _node_config(scenario, settings, settings.node_overrides)[1] \
        .observer_relaxation_length


def make_driver(controller: str, scenario: Scenario,
                settings: ControllerSettings = ControllerSettings()):
    """A fresh driver ``controller`` for ``scenario`` (see :data:`CONTROLLERS`)."""
    sc = scenario
    s = settings
    lookahead = sc.lookahead if s.lookahead is None else s.lookahead
    tracker = PurePursuit.for_vehicle(sc.vehicle, sc.ab_line, lookahead)
    if controller == 'tracker':
        return tracker
    if controller == 'integral':
        return AgOpenGPSIntegral(tracker, gain=s.integral_gain, guidance_rate=s.guidance_rate)
    if controller == 'yaw_observer':
        return YawRateObserver(tracker, time_constant=s.yaw_time_constant,
                               use_course=s.yaw_use_course,
                               relaxation_length=relaxation_length(sc, s))
    if controller == 'sideslip_observer':
        return SideslipObserver(tracker, settling_distance=s.sideslip_settling_distance,
                                observer_gain=s.sideslip_observer_gain,
                                rear_axle=float(getattr(sc.vehicle, 'cog_to_rear_axle', 0.0)))
    if controller == ORACLE:
        return OracleFeedForward(tracker, sc.vehicle.actuator,
                                 time_constant=s.yaw_time_constant,
                                 use_course=s.yaw_use_course,
                                 relaxation_length=relaxation_length(sc, s),
                                 need_time_constant=s.oracle_time_constant)
    feedforward = dict(use_heading_offset=s.use_heading_offset,
                       solver_failures=sc.fault_windows('solver_failure'),
                       identify_at=identify_at(sc))
    if controller == 'feedforward':
        return FeedForward(tracker, make_processor(sc, s), **feedforward)
    if controller == 'feedforward_draft_only':
        s = replace(s, observer_time_constant=s.draft_only_time_constant,
                    identification=s.draft_only_identified, draft_only_identification=None,
                    draft_only_observer_time_constant=None)
        return FeedForward(tracker, make_processor(sc, s, sensor='draft_only'), **feedforward)
    if controller == NO_ADAPTATION:
        return FeedForward(tracker, make_processor(sc, s, adaptation=False), **feedforward)
    raise InputError(f'unknown controller {controller!r}; known: '
                     f'{", ".join(CONTROLLERS + (NO_ADAPTATION,))}')


# -- seeds, scenarios, events -----------------------------------------------------------
def check_seeds(seeds: Iterable[int], what: str) -> tuple[int, ...]:
    """The seeds as a tuple of distinct integers >= 0 (InputError otherwise)."""
    out = tuple(seeds)
    if not out:
        raise InputError(f'no {what} seed')
    for s in out:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise InputError(f'{what} seeds must be integers >= 0, got {s!r}')
    if len(set(out)) != len(out):
        raise InputError(f'{what} seeds repeat: {list(out)}')
    return tuple(int(s) for s in out)


def check_disjoint(tuning_seeds: Iterable[int], scored_seeds: Iterable[int]) -> None:
    """Raise InputError when a scored seed was also a tuning seed (no tuning on the test)."""
    common = sorted(set(tuning_seeds) & set(scored_seeds))
    if common:
        raise InputError(f'the scored seeds {common} were also used for tuning: '
                         'choose disjoint seeds')


def pass_duration(scenario: Scenario, length: float) -> float:
    """Simulated time for a pass of ``length`` metres: length / (SPEED_MARGIN · V_t) [s]."""
    return float(length) / (SPEED_MARGIN * scenario.track_speed)


def _position(obj: Any) -> float | None:
    if obj is None:
        return None
    if isinstance(obj, (int, float)) and not isinstance(obj, bool):
        return float(obj)
    for name in ('x_start', 'position', 'start', 'x'):
        value = getattr(obj, name, None)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    return None


def scenario_events(scenario: Scenario) -> dict[str, float]:
    """Distance along the line [m] of each event of :data:`EVENTS` the scenario has.

    ``plow_in``: the scenario's ``plow_in`` attribute (a position or an object with
    ``x_start``/``position``) when the simulator provides one, else 0 (today's scenarios
    plow from the start: the controllers start from their initial state there).
    """
    sc = scenario
    line = sc.ab_line

    def along(x: float) -> float:
        return float(line.along_and_cross(x, line.point(0.0)[1])[0])

    plow_in = _position(getattr(sc, 'plow_in', None))
    out = {'plow_in': 0.0 if plow_in is None else along(plow_in)}
    changes = getattr(sc.plow, 'depth_changes', ())
    if changes:
        out['draft_step'] = along(changes[0].x_start)
    soil = [c.x_start for strip in (sc.soils.left, sc.soils.right) for c in strip.changes]
    if soil:
        out['soil_change'] = along(min(soil))
    return out


def reaching_length(scenario: Scenario, shortest: float = SHORT_PASS) -> float:
    """The shortest pass [m] that reaches every event of the scenario and its peak window.

    ``max(shortest, last event + EVENT_WINDOW + AFTER_EVENTS, (fault end + FAULT_SETTLE) ·
    V_t)`` (the fault term rounded up to 5 m): the quick evaluation's pass, so that a
    scenario's event and fault windows are scored (a pass that stops at the event makes the
    soil-change or draft-step scenario the plain one).
    """
    sc = scenario
    events = scenario_events(sc).values()
    # a fault window (in time) is reached at the latest at the track speed V_t
    faults = [math.ceil((f.end + FAULT_SETTLE) * sc.track_speed / 5.0) * 5.0
              for f in sc.faults]
    return float(max([shortest] + [x + EVENT_WINDOW + AFTER_EVENTS for x in events] + faults))


def identify_at(scenario: Scenario) -> tuple[float, ...]:
    """Where along the line [m] the identified draft slope is checked.

    IDENTIFY_AFTER metres of plowing after the plow-in and after each further event (soil
    change, draft step).
    """
    return tuple(sorted({x + IDENTIFY_AFTER for x in scenario_events(scenario).values()}))


def without_faults(scenario: Scenario) -> Scenario:
    """The scenario's twin without its fault windows (the same plant, seed for seed)."""
    return replace(scenario, faults=())


def quick_scenario(scenario: Scenario, x: float = QUICK_EVENT_X) -> Scenario:
    """The scenario with its events moved forward to ``x`` [m] for a short pass.

    With the simulator's ``Scenario.with_event_at`` (the events moved along the field, their
    distances kept), a scenario whose first event lies beyond ``x`` gets it at ``x``: its
    :func:`reaching_length` shrinks from 175 m to 100 m. A simulator without it, or a
    scenario without an event or with one before ``x``, stays as it is (the pass then grows
    to reach the event).
    """
    move = getattr(scenario, 'with_event_at', None)
    first = getattr(scenario, 'event_x', None)
    if move is None or first is None or first <= x:
        return scenario
    return move(float(x))


def _plow_error(sc: Scenario, result) -> np.ndarray:
    """Lateral error of the plow's centre of resistance K from its nominal offset y_P [m].

    K is the simulator's truth (``plow_x``, ``plow_y``: with the plow's own yaw on the
    hitch); a result without those columns gives the rigid plow point of ``base_link``.
    """
    line = sc.ab_line
    if result.extra is not None and 'plow_y' in EXTRA_TRUTH_LABELS:
        px, py = result.column('plow_x'), result.column('plow_y')
    else:
        x, y, th = result.pose[:, 0], result.pose[:, 1], result.pose[:, 2]
        xp, yp = float(sc.plow.x), float(sc.plow.y)
        px = x + xp * np.cos(th) - yp * np.sin(th)
        py = y + xp * np.sin(th) + yp * np.cos(th)
    h = line.heading
    cross = -(px - line.ax) * math.sin(h) + (py - line.ay) * math.cos(h)
    return cross - float(sc.plow.y)


def _pass_done(sc: Scenario, length: float) -> Callable[[float, float, float, float], bool]:
    """The simulator's ``stop``: C lies PASS_DONE_MARGIN past ``length`` along the line.

    And heads along it (within PASS_DONE_HEADING), so it does not come back into the pass:
    the samples of the pass, and so every metric, are those of the whole duration; the
    simulated time after the pass (the speed margin of :func:`pass_duration`) is skipped.
    """
    line = sc.ab_line
    h = line.heading
    ch, sh = math.cos(h), math.sin(h)
    end = float(length) + PASS_DONE_MARGIN

    def done(t: float, x: float, y: float, heading: float) -> bool:
        return ((x - line.ax) * ch + (y - line.ay) * sh > end
                and abs(math.remainder(heading - h, math.tau)) < PASS_DONE_HEADING)
    return done


def run_controller(scenario: str | Scenario, controller: str, seed: int,
                   settings: ControllerSettings = ControllerSettings(),
                   length: float = PASS_LENGTH, *, traces: bool = False,
                   allow_short: bool = False,
                   fault_windows: Sequence[Any] | None = None) -> dict[str, Any]:
    """One closed-loop pass: metrics at C and at the plow, steering activity.

    ``allow_short``: a pass that does not reach ``length`` metres in its time (a controller
    that weaves or stalls: a tuning trial) returns ``{'short': reached [m]}`` instead.
    ``fault_windows``: the windows whose peaks at C to measure (None: the scenario's own;
    a fault-free twin is given its scenario's).

    Returns:
        ``{'c': series_metrics, 'plow': series_metrics, 'activity_per_100m', 'distance' [m],
        'duration' [s], 'abs_c', 'abs_plow' (float32 |e| of the pass, for pooled
        percentiles)}``, ``'fault_peaks_c'`` (:func:`~.scoring.window_peaks`) when there
        are fault windows, ``'processor'`` stats for a feed-forward (its identification
        check points within the pass), ``'oracle'`` stats for the oracle, ``'trace'``
        (along, e at C, e at the plow) when ``traces``.

    Raises:
        InputError: The pass did not reach ``length`` metres.
    """
    sc = get_scenario(scenario)
    driver = make_driver(controller, sc, settings)
    result = run(sc, pass_duration(sc, length), int(seed), driver,
                 stop=_pass_done(sc, length))
    line = sc.ab_line
    x, y = result.pose[:, 0], result.pose[:, 1]
    h = line.heading
    along = (x - line.ax) * math.cos(h) + (y - line.ay) * math.sin(h)
    cross = -(x - line.ax) * math.sin(h) + (y - line.ay) * math.cos(h)
    if along[-1] < length:
        if allow_short:
            return {'short': float(along[-1])}
        raise InputError(f'{sc.name}: the pass reached only {along[-1]:.0f} of {length:g} m')
    window = (along >= 0.0) & (along <= length)
    plow = _plow_error(sc, result) - float(settings.tool_offsets.get(controller, 0.0))
    events = scenario_events(sc)
    steer = result.column('steering_angle' if sc.kind == 'wheeled' else 'track_speed_ratio')
    aw = along[window]
    out: dict[str, Any] = {
        'c': series_metrics(aw, cross[window], events),
        'plow': series_metrics(aw, plow[window], events),
        'activity_per_100m': steering_activity(steer[window], length),
        'distance': float(length), 'duration': float(result.duration),
        'abs_c': np.abs(cross[window]).astype(np.float32),
        'abs_plow': np.abs(plow[window]).astype(np.float32)}
    windows = tuple(sc.faults if fault_windows is None else fault_windows)
    if windows:
        out['fault_peaks_c'] = window_peaks(result.time, cross, windows)
    if isinstance(driver, FeedForward):
        out['processor'] = dict(driver.stats())
        if 'identification' in out['processor']:
            out['processor']['identification'] = [
                c for c in out['processor']['identification'] if c['at'] <= length]
    if isinstance(driver, OracleFeedForward):
        out['oracle'] = dict(driver.stats())
    if traces:
        out['trace'] = (aw, cross[window], plow[window])
    return out


def _run_task(task: tuple) -> dict[str, Any]:
    scenario, controller, seed, settings, length, traces, *rest = task
    return run_controller(scenario, controller, seed, settings, length, traces=traces,
                          allow_short=bool(rest and rest[0]),
                          fault_windows=rest[1] if len(rest) > 1 else None)


def _portable(sc: Scenario) -> str | Scenario:
    """The scenario's name when it is a known one (cheap to send to a worker)."""
    return sc.name if SCENARIOS.get(sc.name) == sc else sc


#: ``progress(done, total)``: called after each finished run (a progress bar's update).
Progress = Callable[[int, int], None]


def run_tasks(tasks: Sequence[tuple], jobs: int | None = None,
              progress: Progress | None = None) -> list[dict[str, Any]]:
    """Run closed-loop tasks, each a tuple of :func:`run_controller`'s arguments.

    A task is ``(scenario, controller, seed, settings, length, traces[, allow_short[,
    fault_windows]])``.

    The results come in the order of the tasks.

    Args:
        tasks: The runs.
        jobs: Worker processes (default: 2 or the CPU count if smaller; 1: in-process).
            The results do not depend on it (every run is seeded on its own).
        progress: Told ``(runs done, runs in all)`` after each run (None: nobody).
    """
    if jobs is None:
        jobs = min(2, os.cpu_count() or 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f'jobs must be an integer >= 1, got {jobs!r}')
    jobs = min(jobs, len(tasks)) or 1
    total = len(tasks)
    if jobs == 1:
        out = []
        for t in tasks:
            out.append(_run_task(t))
            if progress is not None:
                progress(len(out), total)
        return out
    with process_pool(jobs) as pool:      # its workers die with this process, SIGKILL too
        futures = [pool.submit(_run_task, t) for t in tasks]
        if progress is not None:
            for done, _ in enumerate(as_completed(futures), 1):
                progress(done, total)
        return [f.result() for f in futures]


@dataclass(frozen=True)
class Evaluation:
    """The JSON summary and the traces of the first seed (along, e at C, e at the plow)."""

    summary: dict[str, Any]
    traces: dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _check_scenarios(scenarios: Sequence[str | Scenario] | None) -> list[Scenario]:
    names = DEFAULT_SCENARIOS if scenarios is None else tuple(scenarios)
    if not names:
        raise InputError('no scenario to evaluate')
    out = []
    for name in names:
        try:
            out.append(get_scenario(name))
        except ValueError as err:
            raise InputError(str(err)) from None
    return out


def check_length(length: float) -> float:
    """The pass length [m] as a float in [MIN_LENGTH, MAX_LENGTH] (InputError otherwise)."""
    if isinstance(length, bool) or not isinstance(length, (int, float)) or \
            not math.isfinite(length) or not MIN_LENGTH <= length <= MAX_LENGTH:
        raise InputError(f'the pass length must be in [{MIN_LENGTH:g}, {MAX_LENGTH:g}] m, '
                         f'got {length!r}')
    return float(length)


def evaluate_runs(scenarios: Sequence[str | Scenario] | None = None, *,
                  seeds: Sequence[int] = SCORED_SEEDS,
                  length: float | Mapping[str, float] = PASS_LENGTH,
                  settings: ControllerSettings | Mapping[str, ControllerSettings]
                  = ControllerSettings(),
                  tuning_seeds: Sequence[int] = (),
                  controllers: Sequence[str] = CONTROLLERS,
                  jobs: int | None = None, progress: Progress | None = None) -> Evaluation:
    """Run every scenario with every controller on every seed; aggregate; check targets.

    Args:
        scenarios: Names or :class:`Scenario` objects (default :data:`DEFAULT_SCENARIOS`).
        seeds: The scored seeds (the same for all controllers of a scenario).
        length: Pass length [m], one for all or one per scenario name (a missing name:
            :data:`PASS_LENGTH`).
        settings: The controllers' settings, one for all or one per tractor kind
            (``{'wheeled': ..., 'tracked': ...}``, e.g. the tuning's).
        tuning_seeds: The seeds ``settings`` were tuned on; must be disjoint from ``seeds``.
        controllers: Which controllers (default :data:`CONTROLLERS`).
        jobs: Worker processes (see :func:`run_tasks`).
        progress: Told ``(runs done, runs in all)`` after each run.

    Raises:
        InputError: Unknown scenario or controller, bad seeds or length, seeds not disjoint.
    """
    scs = _check_scenarios(scenarios)
    seeds = check_seeds(seeds, 'scored')
    check_disjoint(tuning_seeds, seeds)
    lengths = {sc.name: check_length(length.get(sc.name, PASS_LENGTH)
                                     if isinstance(length, Mapping) else length)
               for sc in scs}
    controllers = tuple(controllers)
    known = CONTROLLERS + (NO_ADAPTATION,)
    for c in controllers:
        if c not in known:
            raise InputError(f'unknown controller {c!r}; known: {", ".join(known)}')

    def settings_for(kind: str) -> ControllerSettings:
        if isinstance(settings, ControllerSettings):
            return settings
        if kind not in settings:
            raise InputError(f'no controller settings for a {kind} tractor')
        return settings[kind]

    # The feed-forward and oracle runs take longest: start them first for an even load.
    order = sorted(controllers, key=lambda c: not (c.startswith('feedforward') or c == ORACLE))
    keyed = [((sc.name, c, False), (_portable(sc), c, s, settings_for(sc.kind),
                                    lengths[sc.name], s == seeds[0]))
             for c in order for sc in scs for s in seeds]
    # the fault-free twins of the feed-forwards' runs on a scenario with faults
    keyed += [((sc.name, c, True), (without_faults(sc), c, s, settings_for(sc.kind),
                                    lengths[sc.name], False, False, sc.faults))
              for c in order if c.startswith('feedforward') for sc in scs if sc.faults
              for s in seeds]
    results = run_tasks([t for _, t in keyed], jobs, progress)
    by_key: dict[tuple[str, str, bool], list[dict[str, Any]]] = {}
    for (key, _), r in zip(keyed, results):
        by_key.setdefault(key, []).append(r)
    traces = {}
    out_scenarios = []
    for sc in scs:
        metrics, faults, identification = {}, {}, {}
        for c in controllers:
            runs = by_key[(sc.name, c, False)]
            metrics[c] = aggregate(runs)
            traces[(sc.name, c)] = runs[0]['trace']
            if (sc.name, c, True) in by_key:
                faults[c] = fault_scores(sc.faults, runs, by_key[(sc.name, c, True)])
            if any('identification' in r.get('processor', {}) for r in runs):
                identification[c] = identification_scores(sc.name, runs)
        entry = {
            'name': sc.name, 'kind': sc.kind, 'length': lengths[sc.name],
            'duration': pass_duration(sc, lengths[sc.name]), 'seeds': list(seeds),
            'events': scenario_events(sc), 'controllers': metrics,
            'targets': targets(sc.kind, metrics, scenario=sc.name),
            'targets_draft_only': targets(sc.kind, metrics, 'feedforward_draft_only',
                                          sc.name),
            'settings': settings_for(sc.kind).as_dict()}
        if faults:
            entry['faults'] = faults
        if identification:
            entry['identification'] = identification
        out_scenarios.append(entry)
    met = [s[key]['met'] for s in out_scenarios for key in ('targets', 'targets_draft_only')
           if s[key]['met'] is not None]
    met += [f['met'] for s in out_scenarios for per in s.get('faults', {}).values()
            for f in per.values() if f['met'] is not None]
    met += [c['met'] for s in out_scenarios for per in s.get('identification', {}).values()
            for c in per['checks'] if c['met'] is not None]
    summary = {
        'scenarios': out_scenarios, 'seeds': list(seeds), 'tuning_seeds': list(tuning_seeds),
        'length': max(lengths.values()), 'lengths': lengths, 'event_window': EVENT_WINDOW,
        'fault_settle': FAULT_SETTLE, 'targets': targets_summary(), 'peers': list(PEERS),
        'oracle': ORACLE, 'all_targets_met': bool(met) and all(met)}
    return Evaluation(summary, traces)


def evaluate(scenarios: Sequence[str | Scenario] | None = None, **kwargs: Any) -> dict:
    """:func:`evaluate_runs`' JSON-ready summary (same arguments)."""
    return evaluate_runs(scenarios, **kwargs).summary


def with_params(settings: ControllerSettings, params: Mapping[str, Any]) -> ControllerSettings:
    """``settings`` with the named fields replaced (the tuning's parameters)."""
    return replace(settings, **dict(params))
