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
"""Fair tuning of every controller's free parameters, per tractor kind, on tuning seeds.

Each controller of the evaluation has a few parameters a user would set once per tractor
(:data:`STAGES`): AgOpenGPS's integral gain, the yaw-rate observer's time constant τ, the
settling distance d₀ and observer gain g of Lenain's sideslip observer, and, for fairness
both ways, the feed-forward's residual observer τ and its two switches (whether its pure
pursuit takes the heading offset, whether it identifies its draft sensitivity online), and
the draft-pin feed-forward's observer τ and identification switch, tuned on its own (τ = 0:
the online adaptation instead; the identification needs τ > 0, so with τ = 0 its point is
refused, recorded with the reason and never run). The pure pursuit's look-ahead is the scenario's
for all.

The objective is the mean, over the tuning scenarios of the kind and the TUNING seeds, of the
RMS cross-track error at C (the point all controllers steer) over a pass of
``length`` metres. Per kind, not per scenario: one tuning per tractor is what a user does,
and a per-scenario optimum would be fitted to the disturbance it is then scored on.

The search is a grid per stage, the stages in turn (coordinate descent): each stage is the
full product of its grids, starting from the best of the previous stage; ties go to the
earlier grid point. Tuning seeds must be disjoint from the scored seeds
(:func:`~plow_slip_ros.tools.evaluate.check_disjoint`).

After the grids, every controller of the evaluation (the untuned pure pursuit included)
gets its tool offset:
the mean lateral offset of the plow from its nominal y_P over the tuning runs at its best
parameters. It is what a user measures on a first pass and enters once (AgOpenGPS's tool
offset); on a plow that yaws on its hitch it is mostly the plow's own side slip, the same
for every controller that holds C, and the plow is scored from it
(:class:`~plow_slip_ros.tools.evaluate.ControllerSettings`).

The result is cached as JSON (:func:`load_or_tune`) under the exact configuration
(scenarios, seeds, length, grids): a changed configuration or ``retune`` tunes again. A
configuration that differs from a cached one only in its grids reuses the cached trials of
the points both have (a trial depends on the controller, its parameters and
:meth:`TuningConfig.trial_key`, nothing else), so widening a grid runs only the new points.
"""
from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from plow_slip_ros.errors import InputError
from plow_slip_ros.sim import get_scenario
from plow_slip_ros.tools.controllers import ADAPTATION_SETTING
from plow_slip_ros.tools.evaluate import (
    CONTROLLERS, IDENTIFICATION_SETTING, OBSERVER_SETTING, TUNING_SCENARIOS,
    ControllerSettings, Progress, check_seeds, run_tasks, with_params)

__all__ = ['QUICK_STAGES', 'STAGES', 'TUNING_LENGTH', 'TUNING_SEEDS', 'TuningConfig',
           'cached_trials', 'complete_tool_offsets', 'differences', 'find_tuning',
           'load_or_tune', 'settings_from', 'tune', 'tuning_seeds_of']

TUNING_SEEDS = tuple(range(101, 104))
TUNING_LENGTH = 300.0     # [m] per tuning pass: the field scenarios' events lie at 150 m
#: 2: tool offsets; 3: relaxation lag, draft-pin observer τ; 4: the feed-forward applies the
#: fail-soft correction of a fault cycle, the oracle gets a tool offset, τ grids reach 0.05 s.
#: (The identification stages of the feed-forwards came with version 4: the stages are part
#: of the key, not of a trial's, so the cached trials of the other points stay valid.)
CACHE_VERSION = 4

#: controller -> stages; a stage maps ControllerSettings fields to the values it tries.
STAGES: Mapping[str, tuple[Mapping[str, tuple[Any, ...]], ...]] = {
    'integral': ({'integral_gain': (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5)},),
    'yaw_observer': ({'yaw_time_constant': (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.25, 0.5, 1.0,
                                            2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)},),
    'sideslip_observer': ({'sideslip_settling_distance': (1.0, 1.5, 2.0, 3.0, 4.5, 6.0,
                                                          9.0)},
                          {'sideslip_observer_gain': (0.0, 0.0125, 0.025, 0.05, 0.1, 0.2, 0.4,
                                                      0.8, 1.6)}),
    # the node's observer.time_constant goes to 60 s
    'feedforward': ({'observer_time_constant': (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.25, 0.5,
                                                1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 60.0)},
                    {'use_heading_offset': (True, False)},
                    {'identification': (False, True)}),
    'feedforward_draft_only': ({'draft_only_observer_time_constant': (
        0.0, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 4.0, 16.0, 60.0)},
        {'draft_only_identification': (False, True)}),
}


@dataclass(frozen=True)
class TuningConfig:
    """What a tuning depends on (the cache key).

    Attributes:
        scenarios: Tuning scenarios (names); each tractor kind is tuned on its own ones.
        seeds: Tuning seeds.
        length: Pass length per tuning run [m].
        stages: Controller -> its stages (see :data:`STAGES`).
        base: Settings the grids start from (e.g. the feed-forward's node overrides).
    """

    scenarios: tuple[str, ...] = TUNING_SCENARIOS
    seeds: tuple[int, ...] = TUNING_SEEDS
    length: float = TUNING_LENGTH
    stages: Mapping[str, tuple[Mapping[str, tuple[Any, ...]], ...]] = \
        field(default_factory=lambda: dict(STAGES))
    base: ControllerSettings = ControllerSettings()

    def key(self) -> dict[str, Any]:
        """JSON-ready identity of the configuration."""
        return {**self.trial_key(),
                'stages': {c: [{k: list(v) for k, v in st.items()} for st in stages]
                           for c, stages in sorted(self.stages.items())}}

    def trial_key(self) -> dict[str, Any]:
        """What one trial depends on besides its controller and parameters (not the grids).

        The feed-forwards run the node's processing on the preset of the tractor kind, so the
        presets' contents are in it too (``presets``: kind -> sha256 of the file): a changed
        preset is a new configuration, never a silently stale cache.
        """
        return {'version': CACHE_VERSION, 'scenarios': list(self.scenarios),
                'seeds': list(self.seeds), 'length': float(self.length),
                'base': self.base.as_dict(), 'presets': preset_digests(self.base)}


#: A trial's identity within one :meth:`TuningConfig.trial_key`: (kind, controller, params).
TrialId = tuple[str, str, str]


def _trial_id(kind: str, controller: str, params: Mapping[str, Any]) -> TrialId:
    return kind, controller, json.dumps(params, sort_keys=True)


def cached_trials(entries: Sequence[Mapping[str, Any]], config: TuningConfig
                  ) -> dict[TrialId, dict[str, Any]]:
    """The trials of the cache ``entries`` made under ``config``'s trial key (any grids)."""
    key = json.loads(json.dumps(config.trial_key()))
    out: dict[TrialId, dict[str, Any]] = {}
    for entry in entries:
        cfg = dict(entry.get('config') or {})
        cfg.pop('stages', None)
        if cfg != key:
            continue
        for kind, ctls in entry.get('kinds', {}).items():
            for ctl, e in ctls.items():
                for trial in e.get('trials', []):
                    out[_trial_id(kind, ctl, trial['params'])] = trial
    return out


#: Node settings every feed-forward trial sets itself (:func:`~.evaluate.make_processor`):
#: the preset's values of these do not reach a trial, so they are not in its key.
TRIAL_SET = (OBSERVER_SETTING, ADAPTATION_SETTING, IDENTIFICATION_SETTING)


def preset_digests(base: ControllerSettings) -> dict[str, str]:
    """Kind -> sha256 of the preset's parameters a feed-forward trial reads for that kind.

    The preset's parameters (flat, sorted, as JSON) without :data:`TRIAL_SET`: the tuned
    values can be written into the presets without making the tuning that found them stale.
    """
    from plow_slip_ros.formats.params_file import preset_path, read_parameter_file
    out = {}
    for kind in ('wheeled', 'tracked'):
        flat = read_parameter_file(preset_path(base.preset or kind))
        kept = {k: v for k, v in sorted(flat.items()) if k not in TRIAL_SET}
        out[kind] = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()
    return out


def _kinds(config: TuningConfig) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for name in config.scenarios:
        try:
            sc = get_scenario(name)
        except ValueError as err:
            raise InputError(str(err)) from None
        out.setdefault(sc.kind, []).append(sc.name)
    return out


def tune(config: TuningConfig = TuningConfig(), *, jobs: int | None = None,
         known: Mapping[TrialId, Mapping[str, Any]] | None = None,
         progress: Callable[[str], Progress | None] | None = None) -> dict[str, Any]:
    """Grid search per kind and controller (see the module); JSON-ready.

    Args:
        config: What to tune.
        jobs: Worker processes (None: one per core).
        known: Trials already run under ``config.trial_key()`` (:func:`cached_trials`):
            their points are not run again.
        progress: ``progress(step name)`` gives the progress callback of each step's runs
            (the grid stages, then the tool offsets); None: no progress.

    Returns:
        ``{'config': config.key(), 'kinds': {kind: {controller: {'best': {param: value},
        'objective': m, 'trials': [{'params', 'objective' [m], 'per_run': [m...],
        'plow_mean': [m...]}]}}}, 'tool_offsets': {kind: {controller: m}},
        'reused_trials': n}``; a trial with a pass short of its length has the objective None
        (never the best).
    """
    known = known or {}
    reused = 0
    seeds = check_seeds(config.seeds, 'tuning')
    kinds = _kinds(config)
    best: dict[tuple[str, str], dict[str, Any]] = {}
    trials: dict[tuple[str, str], list[dict[str, Any]]] = {}
    n_stages = max(len(s) for s in config.stages.values())
    for stage in range(n_stages):
        points: list[tuple[str, str, dict[str, Any]]] = []
        for kind in kinds:
            for ctl, stages in config.stages.items():
                if stage >= len(stages):
                    continue
                grid = stages[stage]
                names = list(grid)
                start = best.get((kind, ctl), {}).get('params', {})
                for values in itertools.product(*(grid[n] for n in names)):
                    points.append((kind, ctl, {**start, **dict(zip(names, values))}))
        tasks, index = [], []
        refused: dict[int, str] = {}
        per_point: dict[int, list[float | None]] = {}
        plow_mean: dict[int, list[float | None]] = {}
        for i, (kind, ctl, params) in enumerate(points):
            try:
                settings = with_params(config.base, params)
            except ValueError as err:
                # a combination the node refuses (the identification without the observer
                # the best τ of the stage before switched off): no run, never the best
                refused[i] = str(err)
                continue
            old = known.get(_trial_id(kind, ctl, params))
            if old is not None:
                per_point[i], plow_mean[i] = list(old['per_run']), list(old['plow_mean'])
                reused += 1
                continue
            for sc in kinds[kind]:
                for seed in seeds:
                    tasks.append((sc, ctl, seed, settings, float(config.length), False,
                                  True))
                    index.append(i)
        results = run_tasks(tasks, jobs, progress and progress(
            f'tuning stage {stage + 1}/{n_stages}'))
        for i, r in zip(index, results):
            # a pass short of its length (the controller weaves or stalls) fails the trial
            per_point.setdefault(i, []).append(None if 'short' in r else r['c']['rms'])
            plow_mean.setdefault(i, []).append(None if 'short' in r else r['plow']['mean'])
        for i, (kind, ctl, params) in enumerate(points):
            if i in refused:
                trials.setdefault((kind, ctl), []).append(
                    {'params': params, 'objective': None, 'per_run': [], 'plow_mean': [],
                     'refused': refused[i]})
                continue
            runs = per_point[i]
            objective = None if None in runs else float(np.mean(runs))  # type: ignore[arg-type]
            trial = {'params': params, 'objective': objective, 'per_run': runs,
                     'plow_mean': plow_mean[i]}
            trials.setdefault((kind, ctl), []).append(trial)
            if objective is None:
                continue
            current = best.get((kind, ctl))
            if current is None or current.get('stage') != stage or \
                    objective < current['objective']:
                best[(kind, ctl)] = {'params': params, 'objective': objective,
                                     'stage': stage, 'plow_mean': trial['plow_mean']}
    out: dict[str, Any] = {'config': config.key(), 'kinds': {}}
    for (kind, ctl), b in sorted(best.items()):
        out['kinds'].setdefault(kind, {})[ctl] = {
            'best': b['params'], 'objective': b['objective'],
            'trials': trials[(kind, ctl)], 'scenarios': kinds[kind]}
    out['tool_offsets'] = _tool_offsets(config, kinds, seeds, best, out, jobs,
                                        progress and progress('tool offsets'))
    out['reused_trials'] = reused
    return out


def _tool_offsets(config: TuningConfig, kinds: Mapping[str, Sequence[str]],
                  seeds: Sequence[int], best: Mapping[tuple[str, str], Mapping[str, Any]],
                  result: Mapping[str, Any], jobs: int | None,
                  progress: Progress | None = None) -> dict[str, dict[str, float]]:
    """Kind -> controller -> mean plow offset over the tuning runs at its best [m].

    A tuned controller takes the runs of its best trial; the others of
    :data:`~plow_slip_ros.tools.evaluate.CONTROLLERS` run once more at the kind's tuned
    settings (``result``, the tuning so far). A controller whose runs fell short of the pass
    gets no offset (0).
    """
    means: dict[tuple[str, str], list[float | None]] = {
        key: list(b['plow_mean']) for key, b in best.items()}
    tuned = settings_from(result, config.base)
    tasks, index = [], []
    for kind, scenarios in kinds.items():
        settings = tuned.get(kind, config.base)
        for ctl in CONTROLLERS:
            if (kind, ctl) in means:
                continue
            for sc in scenarios:
                for seed in seeds:
                    tasks.append((sc, ctl, seed, settings, float(config.length), False, True))
                    index.append((kind, ctl))
    for key, r in zip(index, run_tasks(tasks, jobs, progress)):
        means.setdefault(key, []).append(None if 'short' in r else r['plow']['mean'])
    out: dict[str, dict[str, float]] = {kind: {} for kind in kinds}
    for (kind, ctl), values in sorted(means.items()):
        if None not in values:
            out[kind][ctl] = float(np.mean(values))   # type: ignore[arg-type]
    return out


def settings_from(result: Mapping[str, Any], base: ControllerSettings = ControllerSettings()
                  ) -> dict[str, ControllerSettings]:
    """Kind -> ControllerSettings with every controller's best parameters and tool offsets."""
    out = {}
    offsets = result.get('tool_offsets', {})
    for kind, ctls in result['kinds'].items():
        params: dict[str, Any] = {}
        for entry in ctls.values():
            params.update(entry['best'])
        params['tool_offsets'] = dict(offsets.get(kind, {}))
        out[kind] = with_params(base, params)
    return out


def find_tuning(paths: Sequence[str | Path], config: TuningConfig
                ) -> tuple[dict[str, Any], Path] | None:
    """The first cache entry of ``config`` in the files ``paths`` (missing files skipped).

    Returns:
        (entry, the file it came from), or None when no file has ``config``.

    Raises:
        InputError: A file is not a tuning cache.
    """
    key = config.key()
    for path in paths:
        path = Path(path)
        if not path.exists():
            continue
        try:
            entries = list(json.loads(path.read_text(encoding='utf-8'))['entries'])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(f'{path}: not a tuning cache ({err}); use --retune') from None
        for entry in entries:
            if isinstance(entry, Mapping) and entry.get('config') == key:
                return dict(entry), path
    return None


def load_or_tune(path: str | Path | None, config: TuningConfig = TuningConfig(), *,
                 retune: bool = False, jobs: int | None = None,
                 progress: Callable[[str], Progress | None] | None = None
                 ) -> tuple[dict[str, Any], bool]:
    """The cached tuning of ``config`` from the JSON file ``path``, or a fresh one.

    The file holds one entry per configuration; a fresh tuning is added to it (written
    atomically). ``path`` None: no cache. ``progress``: as :func:`tune`'s.

    A configuration not in the file is tuned, reusing the file's trials of the points it
    shares with entries of the same :meth:`TuningConfig.trial_key` (not with ``retune``).

    Returns:
        (result, tuned now).

    Raises:
        InputError: The cache file is not a tuning cache (say ``retune`` to overwrite it).
    """
    from plow_slip_ros.formats.files import atomic_path, dumps
    key = config.key()
    entries: list[dict[str, Any]] = []
    if path is not None and Path(path).exists():
        try:
            data = json.loads(Path(path).read_text(encoding='utf-8'))
            entries = list(data['entries'])
        except (OSError, ValueError, KeyError, TypeError) as err:
            if not retune:
                raise InputError(f'{path}: not a tuning cache ({err}); use --retune') \
                    from None
            entries = []
        if not retune:
            for entry in entries:
                if entry.get('config') == key:
                    return entry, False
    result = tune(config, jobs=jobs, known=None if retune else cached_trials(entries, config),
                  progress=progress)
    if path is not None:
        entries = [e for e in entries if e.get('config') != key] + [result]
        with atomic_path(path) as tmp:
            tmp.write_text(dumps({'entries': entries}) + '\n', encoding='utf-8')
    return result, True


def differences(entry: Mapping[str, Any], config: TuningConfig) -> list[str]:
    """What of ``config``'s identity the cache ``entry`` was not made with (empty: none).

    The names of :meth:`TuningConfig.key`: ``version``, ``scenarios``, ``seeds``,
    ``length``, ``base``, ``presets`` and ``stages.<controller>`` for each controller whose
    grids differ.
    """
    key = json.loads(json.dumps(config.key()))
    have = entry.get('config') or {}
    out = [name for name in ('version', 'scenarios', 'seeds', 'length', 'base', 'presets')
           if have.get(name) != key[name]]
    stages = have.get('stages') or {}
    out += [f'stages.{c}' for c in sorted(set(key['stages']) | set(stages))
            if stages.get(c) != key['stages'].get(c)]
    return out


def complete_tool_offsets(entry: Mapping[str, Any], base: ControllerSettings =
                          ControllerSettings(), kinds: Sequence[str] | None = None, *,
                          jobs: int | None = None, progress: Progress | None = None
                          ) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """``entry`` with a tool offset for every controller of the evaluation, and those added.

    A cache entry made before a controller existed (e.g. the oracle in a version-3 cache)
    lacks its offset; it is measured as :func:`tune` measures an untuned controller's: the
    mean plow offset over the entry's own tuning scenarios, seeds and pass length at the
    entry's tuned settings. ``kinds``: only these tractor kinds (None: the entry's).
    """
    cfg = entry['config']
    config = TuningConfig(scenarios=tuple(cfg['scenarios']), seeds=tuple(cfg['seeds']),
                          length=float(cfg['length']), base=base)
    scenarios = {k: v for k, v in _kinds(config).items() if kinds is None or k in kinds}
    offsets = {k: dict(v) for k, v in entry.get('tool_offsets', {}).items()}
    have = {(k, c): {'plow_mean': [v]} for k, per in offsets.items() if k in scenarios
            for c, v in per.items()}
    missing = [(k, c) for k in scenarios for c in CONTROLLERS if (k, c) not in have]
    if not missing:
        return dict(entry), []
    new = _tool_offsets(config, scenarios, config.seeds, have, entry, jobs, progress)
    for kind, per in new.items():
        offsets.setdefault(kind, {}).update(per)
    return {**entry, 'tool_offsets': offsets}, missing


def tuning_seeds_of(result: Mapping[str, Any]) -> Sequence[int]:
    """The seeds a tuning result was made on."""
    return tuple(result['config']['seeds'])


#: The demo's smaller grids (``plow-slip evaluate --quick``).
QUICK_STAGES: Mapping[str, tuple[Mapping[str, tuple[Any, ...]], ...]] = {
    'integral': ({'integral_gain': (0.1, 0.2, 0.5)},),
    'yaw_observer': ({'yaw_time_constant': (0.15, 0.25, 0.5, 1.0)},),
    'sideslip_observer': ({'sideslip_settling_distance': (2.0, 3.0)},
                          {'sideslip_observer_gain': (0.4, 0.8)}),
    'feedforward': ({'observer_time_constant': (0.0, 0.5, 4.0)},
                    {'use_heading_offset': (True, False)}),
    'feedforward_draft_only': ({'draft_only_observer_time_constant': (0.0, 4.0)},),
}
