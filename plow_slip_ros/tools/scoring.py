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
"""The closed-loop evaluation's scores: the metrics of a pass, over the seeds, the targets.

Metrics of one pass (:func:`series_metrics`, :func:`steering_activity`), with e the lateral
error at C or at the plow::

    rms   = sqrt(mean(e²))                  p95 = 95th percentile of |e|   [m]
    peak_<event> = max |e| over the EVENT_WINDOW = 10 m after the event    [m]
    activity = 100 m · Σ |δ_{i+1} − δ_i| / pass length   [rad per 100 m]

Over the seeds (:func:`aggregate`): the mean and sd of the RMS, the p95 of the pooled |e|,
the mean of the event peaks and of the activity.

**Targets** (:data:`TARGETS`, :func:`targets`), per scenario and feed-forward (hitch
dynamometer, draft pins): for each metric the ratio of ours to the best reactive peer (the
peer of :data:`PEERS` with the smallest value) and to the oracle (:data:`ORACLE`, the best
observer plus the plant's true steady need: the most any force feed-forward can give). A
target with a limit is met when every ratio it limits is within it, on the scenarios it
names; the others are reported only. Issue 21's targets: RMS at C and at the plow at most
1.00x the best peer on every scenario; the draft-step peak at C at most 0.9x the best peer
and 1.05x the oracle on the rigid plow; mean RMS at C of at most 3 cm on wheels.

**Faults** (:func:`fault_scores`): the peak |e| at C over each fault window of the scenario
(from its start to :data:`FAULT_SETTLE` after its end) minus the same window's peak on the
same pass (same seed, same controller) without the faults; at most :data:`FAULT_LIMIT`
(0.5 cm) on the worst seed.

**The identified draft slope** (:func:`identification_scores`): at each check point (100 m
of plowing after the plow-in and after each event) the node's published slope against the
plant's true one, d(need)/dD (:meth:`~plow_slip_ros.sim.steady.PlantView.draft_slope`),
within :data:`SLOPE_TOLERANCE` (20 %) on :data:`SLOPE_SCENARIOS`; "not identified" while
the node publishes none.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ['ABS_RMS_LIMIT', 'EVENTS', 'EVENT_WINDOW', 'FAULT_LIMIT', 'FAULT_SETTLE', 'ORACLE',
           'PEERS', 'SLOPE_SCENARIOS', 'SLOPE_TOLERANCE', 'TARGETS', 'Target', 'aggregate',
           'fault_scores', 'identification_scores', 'metric', 'series_metrics',
           'steering_activity', 'targets', 'targets_summary', 'window_peaks']

#: The reactive peers: only what a production tractor has (no hitch force, no truth).
PEERS = ('integral', 'yaw_observer', 'sideslip_observer')
#: The limit of a force feed-forward: the best observer plus the plant's true steady need.
ORACLE = 'oracle_feedforward'
EVENT_WINDOW = 10.0         # [m] after an event for its peak
EVENTS = ('plow_in', 'draft_step', 'soil_change')
ABS_RMS_LIMIT = 0.03        # [m] mean RMS at C of the feed-forward, wheeled scenarios
FAULT_SETTLE = 10.0         # [s] after a fault window's end that its peak is looked for
FAULT_LIMIT = 0.005         # [m] largest peak at C a fault may add (worst seed)
SLOPE_TOLERANCE = 0.2       # [-] |identified / true − 1| at most
#: The scenarios on which the identified slope is scored (issue 21).
SLOPE_SCENARIOS = ('field_wheeled_furrow', 'field_wheeled_wet_patch',
                   'field_wheeled_rigid_plow')


@dataclass(frozen=True)
class Target:
    """One metric of the targets table.

    Attributes:
        path: Where the metric is in a controller's aggregate.
        peer_limit: Largest ratio ours / best peer (None: no limit, reported only).
        oracle_limit: Largest ratio ours / oracle (None: no limit).
        scenarios: The scenarios on which the limits apply (None: every scenario).
    """

    path: tuple[str, ...]
    peer_limit: float | None = None
    oracle_limit: float | None = None
    scenarios: tuple[str, ...] | None = None

    def applies(self, scenario: str) -> bool:
        """True when the limits apply on ``scenario``."""
        return self.scenarios is None or scenario in self.scenarios


TARGETS: Mapping[str, Target] = {
    'rms_c': Target(('c', 'rms_mean'), 1.0),
    'rms_plow': Target(('plow', 'rms_mean'), 1.0),
    'p95_c': Target(('c', 'p95')),
    'p95_plow': Target(('plow', 'p95')),
    'plow_in_peak_c': Target(('c', 'peak_plow_in')),
    'plow_in_peak_plow': Target(('plow', 'peak_plow_in')),
    'draft_step_peak_c': Target(('c', 'peak_draft_step'), 0.9, 1.05,
                                ('field_wheeled_rigid_plow',)),
    'draft_step_peak_plow': Target(('plow', 'peak_draft_step')),
    'soil_change_peak_c': Target(('c', 'peak_soil_change')),
    'steering_activity': Target(('activity_per_100m',)),
}


# -- one pass -------------------------------------------------------------------------------
def series_metrics(along: np.ndarray, error: np.ndarray,
                   events: Mapping[str, float]) -> dict[str, float]:
    """RMS, p95, max |e|, mean, sd and the peak |e| after each event of one error series.

    The standard deviation about the pass mean is the line's straightness: the mean offset
    is what an implement offset set once per pass would remove.

    Args:
        along: Distance along the line [m] of every sample (the pass window already cut).
        error: Lateral error [m] at the same samples.
        events: Event name -> position along the line [m]; ``peak_<name>`` is the max |e|
            over [position, position + EVENT_WINDOW] (None when no sample falls there).
    """
    e = np.asarray(error, dtype=float)
    a = np.abs(e)
    out: dict[str, Any] = {'rms': float(np.sqrt(np.mean(e * e))),
                           'p95': float(np.percentile(a, 95.0)),
                           'max': float(np.max(a)), 'mean': float(np.mean(e)),
                           'std': float(np.std(e))}
    for name, start in events.items():
        window = (along >= start) & (along <= start + EVENT_WINDOW)
        out[f'peak_{name}'] = float(np.max(a[window])) if np.any(window) else None
    return out


def steering_activity(steering: np.ndarray, length: float) -> float:
    """Σ |δ_{i+1} − δ_i| per 100 m of pass [rad/100 m or 1/100 m]."""
    return float(np.sum(np.abs(np.diff(np.asarray(steering, dtype=float))))) * 100.0 / length


def window_peaks(time: np.ndarray, error: np.ndarray,
                 windows: Sequence[Any]) -> list[float | None]:
    """The peak |e| over [start, end + FAULT_SETTLE] of each fault window (None: no sample).

    ``windows``: objects with ``start`` and ``end`` [s] (:class:`~plow_slip_ros.sim.sensors.
    FaultWindow`).
    """
    a = np.abs(np.asarray(error, dtype=float))
    out: list[float | None] = []
    for w in windows:
        inside = (time >= w.start) & (time <= w.end + FAULT_SETTLE)
        out.append(float(np.max(a[inside])) if np.any(inside) else None)
    return out


# -- over the seeds -------------------------------------------------------------------------
def _side(runs: Sequence[Mapping[str, Any]], key: str) -> dict[str, Any]:
    rms = np.array([r[key]['rms'] for r in runs])
    pooled = np.concatenate([r['abs_' + key] for r in runs]).astype(float)
    out: dict[str, Any] = {'rms_mean': float(np.mean(rms)), 'rms_std': float(np.std(rms)),
                           'p95': float(np.percentile(pooled, 95.0)),
                           'max': float(max(r[key]['max'] for r in runs)),
                           'mean': float(np.mean([r[key]['mean'] for r in runs])),
                           'std_mean': float(np.mean([r[key]['std'] for r in runs]))}
    for name in EVENTS:
        peaks = [r[key].get(f'peak_{name}') for r in runs]
        if peaks and all(p is not None for p in peaks):
            out[f'peak_{name}'] = float(np.mean(peaks))
            out[f'peak_{name}_std'] = float(np.std(peaks))
    return out


def aggregate(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One controller on one scenario over its seeds (see the module)."""
    act = np.array([r['activity_per_100m'] for r in runs])
    out: dict[str, Any] = {'c': _side(runs, 'c'), 'plow': _side(runs, 'plow'),
                           'activity_per_100m': float(np.mean(act)),
                           'activity_std': float(np.std(act)), 'runs': len(runs)}
    procs = [r['processor'] for r in runs if 'processor' in r]
    if procs:
        out['processor'] = {'cycles': sum(p['cycles'] for p in procs),
                            'invalid_cycles': sum(p['invalid_cycles'] for p in procs)}
        faults: dict[str, int] = {}
        for p in procs:
            for k, n in p.get('faults', {}).items():
                faults[k] = faults.get(k, 0) + n
        out['processor']['faults'] = dict(sorted(faults.items()))
        if any('starved_solves' in p for p in procs):
            out['processor']['starved_solves'] = sum(p.get('starved_solves', 0) for p in procs)
    oracle = [r['oracle'] for r in runs if 'oracle' in r]
    if oracle:
        out['oracle'] = {k: sum(o[k] for o in oracle) for k in oracle[0]}
    return out


def metric(entry: Mapping[str, Any], path: Sequence[str]) -> float | None:
    """The value at ``path`` in a controller's aggregate (None when missing)."""
    value: Any = entry
    for p in path:
        if not isinstance(value, Mapping) or p not in value:
            return None
        value = value[p]
    return value


def _ratio(mine: float, other: float) -> float | None:
    if other > 0.0:
        return mine / other
    return None


def targets(kind: str, controllers: Mapping[str, Mapping[str, Any]],
            feedforward: str = 'feedforward', scenario: str = '') -> dict[str, Any]:
    """``feedforward`` against the best peer and the oracle per metric (:data:`TARGETS`).

    Returns:
        target name -> ``{'ratio', 'best_peer', 'limit', 'oracle_ratio', 'oracle_limit',
        'met'}`` (``met`` None where no limit applies on ``scenario``), ``'abs_rms_c'`` on
        wheels, and ``'met'``: every limited target met (None: none limited, or no
        feed-forward or peer).
    """
    ff = controllers.get(feedforward)
    peers = [p for p in PEERS if p in controllers]
    out: dict[str, Any] = {}
    if ff is None or not peers:
        return {'met': None}
    oracle = controllers.get(ORACLE)
    for name, target in TARGETS.items():
        mine = metric(ff, target.path)
        values = {p: metric(controllers[p], target.path) for p in peers}
        values = {p: v for p, v in values.items() if v is not None}
        if mine is None or not values:
            continue
        best = min(values, key=lambda p: values[p])
        ratio = _ratio(mine, values[best])
        at_oracle = metric(oracle, target.path) if oracle is not None else None
        oracle_ratio = None if at_oracle is None else _ratio(mine, at_oracle)
        applies = target.applies(scenario)
        peer_limit = target.peer_limit if applies else None
        oracle_limit = target.oracle_limit if applies else None
        checks = []
        if peer_limit is not None:
            checks.append(ratio is not None and ratio <= peer_limit)
        if oracle_limit is not None:
            checks.append(oracle_ratio is not None and oracle_ratio <= oracle_limit)
        out[name] = {'ratio': ratio, 'limit': peer_limit, 'best_peer': best,
                     'oracle_ratio': oracle_ratio, 'oracle_limit': oracle_limit,
                     'met': all(checks) if checks else None}
    if kind == 'wheeled':
        rms = ff['c']['rms_mean']
        out['abs_rms_c'] = {'value': rms, 'limit': ABS_RMS_LIMIT, 'met': rms <= ABS_RMS_LIMIT}
    limited = [v['met'] for v in out.values() if v['met'] is not None]
    out['met'] = all(limited) if limited else None
    return out


def targets_summary() -> dict[str, Any]:
    """The targets as the evaluation's JSON states them."""
    out: dict[str, Any] = {
        name: {'metric': '.'.join(t.path), 'limit': t.peer_limit,
               'oracle_limit': t.oracle_limit,
               'scenarios': None if t.scenarios is None else list(t.scenarios)}
        for name, t in TARGETS.items()}
    out['abs_rms_c'] = {'metric': 'c.rms_mean', 'limit': ABS_RMS_LIMIT, 'kinds': ['wheeled']}
    out['fault_added_peak_c'] = {'limit': FAULT_LIMIT, 'window_after_end_s': FAULT_SETTLE,
                                 'over': 'the worst seed'}
    out['identified_draft_slope'] = {'tolerance': SLOPE_TOLERANCE,
                                     'scenarios': list(SLOPE_SCENARIOS)}
    return out


# -- faults ---------------------------------------------------------------------------------
def fault_scores(windows: Sequence[Any], faulty: Sequence[Mapping[str, Any]],
                 clean: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Peak at C a fault adds, per fault window, over the seeds (see the module).

    Args:
        windows: The scenario's fault windows (``kind``, ``start``, ``end``).
        faulty: The runs with the faults (``'fault_peaks_c'``: one peak per window), by seed.
        clean: The runs of the same seeds without them, in the same order.
    """
    out: dict[str, Any] = {}
    for i, w in enumerate(windows):
        added = []
        for f, c in zip(faulty, clean):
            pf, pc = f['fault_peaks_c'][i], c['fault_peaks_c'][i]
            added.append(None if pf is None or pc is None else pf - pc)
        known = [a for a in added if a is not None]
        worst = max(known) if known else None
        key = f'{w.kind}@{w.start:g}s'
        out[key] = {'kind': w.kind, 'start': float(w.start), 'duration': float(w.duration),
                    'added': added, 'added_mean': float(np.mean(known)) if known else None,
                    'added_max': worst, 'limit': FAULT_LIMIT,
                    'met': None if worst is None else bool(worst <= FAULT_LIMIT)}
    return out


# -- the identified draft slope ----------------------------------------------------------
def identification_scores(scenario: str, runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The node's identified draft slope against the plant's, per check point (see module).

    ``runs``: one feed-forward's runs, each with ``processor.identification`` (the check
    points :class:`~plow_slip_ros.tools.controllers.FeedForward` recorded).

    Returns:
        ``{'status': 'not identified' | 'identified' | 'not reached', 'scored': bool,
        'checks': [{'at', 'plant_slope', 'node_slope' (means over the seeds, None when
        missing), 'ratios', 'within' (seeds within the tolerance), 'seeds', 'met'}]}``.
    """
    lists = [r.get('processor', {}).get('identification', []) for r in runs]
    scored = scenario in SLOPE_SCENARIOS
    if not any(lists):
        return {'status': 'not reached', 'scored': scored, 'checks': []}
    checks = []
    identified = False
    for k in range(max(len(x) for x in lists)):
        rows = [x[k] for x in lists if len(x) > k]
        plant = [r['plant_slope'] for r in rows]
        node = [r['node_slope'] for r in rows]
        ratios = [None if p is None or n is None or p == 0.0 else n / p
                  for p, n in zip(plant, node)]
        identified |= any(n is not None for n in node)
        within = sum(1 for q in ratios if q is not None and abs(q - 1.0) <= SLOPE_TOLERANCE)
        known_p = [p for p in plant if p is not None]
        known_n = [n for n in node if n is not None]
        checks.append({
            'at': rows[0]['at'], 'seeds': len(rows),
            'plant_slope': float(np.mean(known_p)) if known_p else None,
            'plant_slope_std': float(np.std(known_p)) if known_p else None,
            'node_slope': float(np.mean(known_n)) if known_n else None,
            'ratios': ratios, 'within': within,
            'met': (within == len(rows)) if scored and known_n else None})
    return {'status': 'identified' if identified else 'not identified', 'scored': scored,
            'checks': checks}
