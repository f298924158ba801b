"""Closed-loop evaluation: does the feed-forward stop the corrections every 5-10 m?

``plow-slip evaluate`` (:mod:`plow_slip_ros.cli.evaluate`) runs the plant simulator
(:mod:`plow_slip_ros.sim`) in closed loop on a straight AB line at plowing speed, every
scenario with each controller of :mod:`plow_slip_ros.tools.controllers`:

- ``tracker``: pure pursuit alone;
- ``integral``: pure pursuit plus AgOpenGPS's integral (purePursuitIntegralGain 1, one
  guidance cycle per 10 Hz GNSS fix);
- ``feedforward``: pure pursuit plus the :class:`~plow_slip_ros.pipeline.processor.SlipProcessor`'s
  steering correction, i.e. what ``slip_node`` publishes, from the noisy measurements; the
  pursuit also takes the processor's heading offset -psi (it steers the predicted course, not
  the body axis: a crabbing tractor whose body axis is on the line rides l_d psi off it);
- ``feedforward_no_adaptation`` (informational): the same with the online adaptation off.

All controllers of a scenario see the same seed, hence the same noise. Metrics, over the
samples after the first :data:`WARMUP_DISTANCE` metres of travel (path length of C):

    rms_cross_track  = sqrt(mean(y_c^2))     peak_cross_track = max |y_c|       [m]
    steering_activity = sum |delta_{i+1} - delta_i|  (= integral of |d delta/dt| dt)  [rad]

with y_c the TRUE offset of C from the AB line and delta the actual steering angle (the belt
speed ratio on a crawler). The target, per scenario: the feed-forward has at most half the
RMS and half the peak of ``integral``, with at most 1.2 times its steering activity.

The processor is set up from the preset of the tractor's kind (``config/wheeled.yaml``: its
soils are a guess, which is what the adaptation is for) with the node settings of the same
file as shipped, except ``wrench_sensor.x/.y``, set to the simulated hitch sensor
(``--set NAME=VALUE`` overrides a node setting, as a user would tune it). Every input
is stamped with the sample time at 50 Hz, so no time-out rejects it (all are >= 0.05 s); the
processor cycles as the node does, when its scheduler says (``cycle.rate``).
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any, Mapping, Sequence

import numpy as np

from plow_slip_ros.errors import InputError
from plow_slip_ros.sim import Scenario, get_scenario, run
from plow_slip_ros.sim.driver import PurePursuit
from plow_slip_ros.tools.controllers import ADAPTATION_SETTING, AgOpenGPSIntegral, FeedForward

__all__ = ['CONTROLLERS', 'DEFAULT_DURATION', 'DEFAULT_SCENARIOS', 'ControllerSettings',
           'Evaluation', 'evaluate', 'evaluate_runs', 'make_driver', 'make_processor', 'plot',
           'run_controller']

DEFAULT_SCENARIOS = ('wheeled_soil_change', 'wheeled_draft_step', 'wheeled_furrow')
CONTROLLERS = ('tracker', 'integral', 'feedforward')
NO_ADAPTATION = 'feedforward_no_adaptation'
DEFAULT_DURATION = 60.0    # [s] of simulated plowing per run
MIN_DURATION = 15.0        # [s] leaves samples after the warm-up at plowing speed
MAX_DURATION = 3600.0      # [s]
WARMUP_DISTANCE = 20.0     # [m] of travel before the metrics start
TARGET_RMS_RATIO = 0.5     # feedforward / integral, at most
TARGET_PEAK_RATIO = 0.5    # feedforward / integral, at most
TARGET_ACTIVITY_RATIO = 1.2  # feedforward / integral, at most


@dataclass(frozen=True)
class ControllerSettings:
    """What a user of the controllers would tune (nothing of the scenario).

    Attributes:
        lookahead: Pure pursuit look-ahead [m]; None: the scenario's.
        integral_gain: AgOpenGPS purePursuitIntegralGain (1: 0.02 per cycle).
        guidance_rate: AgOpenGPS guidance cycles per second, the GNSS fix rate [Hz].
        preset: Parameter file or preset name for the processor; None: by tractor kind.
        node_overrides: Node settings for the processor (flat names) over the preset's
            (default: none, the preset as shipped).
        use_heading_offset: The feed-forward's pure pursuit also takes the processor's
            heading offset −ψ (steers the predicted course, not the body axis).
    """

    lookahead: float | None = None
    integral_gain: float = 1.0
    guidance_rate: float = 10.0
    preset: str | None = None
    node_overrides: Mapping[str, Any] = field(default_factory=dict)
    use_heading_offset: bool = True

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {'lookahead': self.lookahead, 'integral_gain': self.integral_gain,
                'guidance_rate': self.guidance_rate, 'preset': self.preset,
                'node_overrides': dict(self.node_overrides),
                'use_heading_offset': self.use_heading_offset}


def make_processor(scenario: Scenario, settings: ControllerSettings = ControllerSettings(),
                   *, adaptation: bool | None = None):
    """A fresh :class:`SlipProcessor` for the scenario's tractor and hitch sensor.

    Args:
        scenario: Gives the tractor kind (preset) and the hitch sensor position.
        settings: The preset and node overrides.
        adaptation: Force ``adaptation.enabled`` (None: the preset's).
    """
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_node_config
    from plow_slip_ros.pipeline.processor import SlipProcessor
    node = {'wrench_sensor.x': float(scenario.hitch.x),
            'wrench_sensor.y': float(scenario.hitch.y), **settings.node_overrides}
    if adaptation is not None:
        node[ADAPTATION_SETTING] = bool(adaptation)
    params, node_settings = load_node_config(preset_path(settings.preset or scenario.kind),
                                             node)
    return SlipProcessor(params, node_settings)


def make_driver(controller: str, scenario: Scenario,
                settings: ControllerSettings = ControllerSettings()):
    """A fresh driver ``controller`` for ``scenario`` (see :data:`CONTROLLERS`)."""
    sc = scenario
    lookahead = sc.lookahead if settings.lookahead is None else settings.lookahead
    tracker = PurePursuit.for_vehicle(sc.vehicle, sc.ab_line, lookahead)
    if controller == 'tracker':
        return tracker
    if controller == 'integral':
        return AgOpenGPSIntegral(tracker, gain=settings.integral_gain,
                                 guidance_rate=settings.guidance_rate)
    if controller == 'feedforward':
        return FeedForward(tracker, make_processor(sc, settings),
                           use_heading_offset=settings.use_heading_offset)
    if controller == NO_ADAPTATION:
        return FeedForward(tracker, make_processor(sc, settings, adaptation=False),
                           use_heading_offset=settings.use_heading_offset)
    raise InputError(f'unknown controller {controller!r}; known: '
                     f'{", ".join(CONTROLLERS + (NO_ADAPTATION,))}')


def _metrics(scenario: Scenario, result) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    x, y = result.pose[:, 0], result.pose[:, 1]
    cross = np.array([scenario.ab_line.along_and_cross(a, b)[1] for a, b in zip(x, y)])
    distance = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    window = distance > WARMUP_DISTANCE
    if not np.any(window):
        raise InputError(f'the run is too short: no travel beyond {WARMUP_DISTANCE:g} m')
    actual = result.column('steering_angle' if scenario.kind == 'wheeled'
                           else 'track_speed_ratio')
    first = int(np.argmax(window))
    activity = float(np.sum(np.abs(np.diff(actual[first:]))))
    e = cross[window]
    return ({'rms_cross_track': float(np.sqrt(np.mean(e * e))),
             'peak_cross_track': float(np.max(np.abs(e))),
             'steering_activity': activity,
             'mean_cross_track': float(np.mean(e))}, distance, cross)


def run_controller(scenario: str | Scenario, controller: str, duration: float, seed: int,
                   settings: ControllerSettings = ControllerSettings()) -> dict[str, Any]:
    """One closed-loop run: metrics, the trace and what the run needs to be judged.

    Returns:
        ``{'metrics': {...}, 'distance': array, 'cross_track': array, 'draft': array,
        'total_distance': m, 'duration': s}``; a feed-forward run adds ``'processor'``
        (cycles, invalid cycles and their faults).
    """
    sc = get_scenario(scenario)
    driver = make_driver(controller, sc, settings)
    result = run(sc, duration, seed, driver)
    metrics, distance, cross = _metrics(sc, result)
    out: dict[str, Any] = {'metrics': metrics, 'distance': distance, 'cross_track': cross,
                           'draft': result.column('draft'), 'position': result.pose[:, 0],
                           'total_distance': float(distance[-1]),
                           'duration': float(result.duration)}
    if isinstance(driver, FeedForward):
        out['metrics']['processor'] = dict(driver.stats())
    return out


def _run_task(task: tuple) -> dict[str, Any]:
    return run_controller(*task)


def _ratio(num: float, den: float) -> float | None:
    return num / den if den > 0.0 else None


def _target(controllers: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    ff, ref = controllers['feedforward'], controllers['integral']
    rms = _ratio(ff['rms_cross_track'], ref['rms_cross_track'])
    peak = _ratio(ff['peak_cross_track'], ref['peak_cross_track'])
    act = _ratio(ff['steering_activity'], ref['steering_activity'])
    ok_rms = rms is not None and rms <= TARGET_RMS_RATIO
    ok_peak = peak is not None and peak <= TARGET_PEAK_RATIO
    ok_act = act is not None and act <= TARGET_ACTIVITY_RATIO
    return {'met': ok_rms and ok_peak and ok_act, 'rms': ok_rms, 'peak': ok_peak,
            'steering_activity': ok_act, 'rms_ratio': rms, 'peak_ratio': peak,
            'steering_activity_ratio': act}


def _depth_check(sc: Scenario, run_out: Mapping[str, Any]) -> dict[str, Any] | None:
    """Whether the plow's depth schedule reached the plant (mean draft after / before)."""
    changes = sc.plow.depth_changes
    if not changes:
        return None
    x, draft = run_out['position'], run_out['draft']
    start, end = changes[0].x_start, changes[-1].x_start + changes[-1].transition
    before = draft[(x > start - 20.0) & (x < start)]
    after = draft[x > end + 5.0]
    if before.size == 0 or after.size == 0:
        return {'draft_ratio': None, 'applied': False,
                'note': 'the run does not reach past the depth change'}
    ratio = float(np.mean(after) / np.mean(before))
    expected = changes[-1].factor
    applied = abs(ratio - 1.0) > 0.5 * abs(expected - 1.0)
    note = '' if applied else 'the draft did not follow the depth schedule'
    return {'draft_ratio': ratio, 'expected_depth_factor': expected, 'applied': applied,
            'note': note}


@dataclass(frozen=True)
class Evaluation:
    """The JSON summary and the traces (distance, cross-track error) per run."""

    summary: dict[str, Any]
    traces: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]


def _check(scenarios: Sequence[str | Scenario] | None, duration: float,
           seed: int) -> list[Scenario]:
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or \
            not math.isfinite(duration) or not MIN_DURATION <= duration <= MAX_DURATION:
        raise InputError(f'duration must be in [{MIN_DURATION:g}, {MAX_DURATION:g}] s, '
                         f'got {duration!r}')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f'seed must be an integer >= 0, got {seed!r}')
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


def evaluate_runs(scenarios: Sequence[str | Scenario] | None = None, *,
                  duration: float = DEFAULT_DURATION, seed: int = 1,
                  settings: ControllerSettings = ControllerSettings(),
                  workers: int | None = None) -> Evaluation:
    """Run every scenario with every controller; see :func:`evaluate` for the summary.

    Args:
        scenarios: Names or :class:`Scenario` objects (default :data:`DEFAULT_SCENARIOS`).
        duration: Simulated time per run [s].
        seed: Seed of every run (the same for all controllers of a scenario).
        settings: The controllers' user settings.
        workers: Parallel processes (default: up to 2, the CPU count); 1 runs in-process.
            The numbers do not depend on it.
    """
    scs = _check(scenarios, duration, seed)
    controllers = CONTROLLERS + (NO_ADAPTATION,)
    # The feed-forward runs take longest: start them first for an even load.
    order = sorted(controllers, key=lambda c: not c.startswith('feedforward'))
    tasks = [(sc, c, float(duration), int(seed), settings) for c in order for sc in scs]
    if workers is None:
        workers = min(2, os.cpu_count() or 1, len(tasks))
    if workers <= 1:
        results = [_run_task(t) for t in tasks]
    else:
        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=get_context('fork')) as pool:
            results = list(pool.map(_run_task, tasks))
    by_key = {(t[0].name, t[1]): r for t, r in zip(tasks, results)}
    out_scenarios = []
    traces: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    for sc in scs:
        runs = {c: by_key[(sc.name, c)] for c in controllers}
        metrics = {c: runs[c]['metrics'] for c in controllers}
        for c in controllers:
            traces[(sc.name, c)] = (runs[c]['distance'], runs[c]['cross_track'])
        entry: dict[str, Any] = {
            'name': sc.name, 'kind': sc.kind, 'duration': runs['tracker']['duration'],
            'distance': runs['tracker']['total_distance'], 'seed': int(seed),
            'warmup_distance': WARMUP_DISTANCE, 'controllers': metrics,
            'target_met': _target(metrics)}
        depth = _depth_check(sc, runs['tracker'])
        if depth is not None:
            entry['depth_schedule'] = depth
        out_scenarios.append(entry)
    summary = {
        'scenarios': out_scenarios,
        'target': {'rms_ratio': TARGET_RMS_RATIO, 'peak_ratio': TARGET_PEAK_RATIO,
                   'steering_activity_ratio': TARGET_ACTIVITY_RATIO,
                   'reference': 'integral'},
        'adaptation_setting': True,   # kept in the JSON: the setting always exists now
        'settings': settings.as_dict(),
        'target_met': all(s['target_met']['met'] for s in out_scenarios),
    }
    return Evaluation(summary, traces)


def evaluate(scenarios: Sequence[str | Scenario] | None = None, *,
             duration: float = DEFAULT_DURATION, seed: int = 1,
             settings: ControllerSettings = ControllerSettings(),
             workers: int | None = None) -> dict[str, Any]:
    """The evaluation as a JSON-ready dict.

    ``{"scenarios": [{"name", "kind", "duration" [s], "distance" [m], "seed",
    "warmup_distance" [m], "controllers": {"tracker" | "integral" | "feedforward"
    | "feedforward_no_adaptation": {"rms_cross_track" [m], "peak_cross_track" [m],
    "steering_activity" [rad], "mean_cross_track" [m]}}, "target_met": {"met", "rms",
    "peak", "steering_activity", and the three ratios to "integral"}}], "target": ...,
    "target_met": all scenarios}``. Arguments as :func:`evaluate_runs`.

    Raises:
        InputError: Unknown scenario, duration or seed out of range.
    """
    return evaluate_runs(scenarios, duration=duration, seed=seed, settings=settings,
                         workers=workers).summary


# -- plot ---------------------------------------------------------------------------------
_STYLE = {'tracker': ('0.55', '-'), 'integral': ('tab:orange', '-'),
          'feedforward': ('tab:blue', '-'), NO_ADAPTATION: ('tab:blue', ':')}


def plot(evaluation: Evaluation, path: str | os.PathLike[str]) -> None:
    """PNG of the true cross-track error vs distance, one panel per scenario (atomic)."""
    from plow_slip_ros.tools import plots
    plt = plots.plt
    scs = evaluation.summary['scenarios']
    fig, axes = plt.subplots(len(scs), 1, figsize=(9, 3.0 * len(scs)), squeeze=False)
    for ax, entry in zip(axes[:, 0], scs):
        for name, m in entry['controllers'].items():
            dist, cross = evaluation.traces[(entry['name'], name)]
            colour, line = _STYLE.get(name, ('k', '-'))
            ax.plot(dist, cross, line, color=colour, lw=1.0,
                    label=f"{name} (RMS {100 * m['rms_cross_track']:.1f} cm)")
        ax.axvspan(0.0, WARMUP_DISTANCE, color='0.92', lw=0)
        ax.axhline(0.0, color='k', lw=0.5)
        verdict = 'met' if entry['target_met']['met'] else 'missed'
        ax.set_title(f"{entry['name']}: target {verdict}", fontsize=10)
        ax.set_ylabel('cross-track [m], + left')
        ax.legend(fontsize=8, loc='best')
    axes[-1, 0].set_xlabel('distance travelled [m]')
    fig.tight_layout()
    plots.save(fig, path)
