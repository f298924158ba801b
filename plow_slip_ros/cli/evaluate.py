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
"""``plow-slip evaluate``: the command layer over :mod:`plow_slip_ros.tools.evaluate`.

It takes every controller's tuning per tractor kind from ``--out``/tuning.json or from the
shipped ``bench/results/evaluate_tuning.json`` (tuning only when neither has the
configuration, or with ``--retune``), runs the scored seeds with a progress bar on a terminal
and prints a Markdown table (per scenario and controller) and the targets, feed-forward /
best peer.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Mapping

from plow_slip_ros.cli.common import (
    EXIT_OK, Command, add_overrides, parse_overrides, positive_int, user_path)
from plow_slip_ros.cli.signals import terminate_as_interrupt
from plow_slip_ros.errors import InputError

QUICK_SEEDS = 2          # scored seeds of --quick (the demo)
QUICK_TUNING_SEEDS = 2   # --quick-tuning
QUICK_TUNING_LENGTH = 100.0
TUNING_FILE = 'tuning.json'
#: The tuning of the default configuration that ships with the sources (hours of runs).
SHIPPED_TUNING = Path(__file__).resolve().parents[2] / 'bench' / 'results' / \
    'evaluate_tuning.json'


def _cm(value: float | None) -> str:
    return '-' if value is None else f'{100.0 * value:.1f}'


def format_table(summary: Mapping[str, Any]) -> str:
    """The evaluation as Markdown tables.

    The metrics per scenario and controller, the targets (ours against the best peer and the
    oracle), the faults' added peaks, the identified draft slopes.
    """
    lines = ['| scenario | controller | RMS C [cm] | p95 C [cm] | draft-step peak C [cm] '
             '| RMS plow [cm] | p95 plow [cm] | sd plow [cm] | plow-in peak plow [cm] '
             '| draft-step peak plow [cm] | activity [rad/100 m] | tool offset [cm] |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for entry in summary['scenarios']:
        offsets = entry.get('settings', {}).get('tool_offsets', {})
        for name, m in entry['controllers'].items():
            c, p = m['c'], m['plow']
            lines.append(
                f"| {entry['name']} | {name} | {_cm(c['rms_mean'])} ± {_cm(c['rms_std'])} | "
                f"{_cm(c['p95'])} | {_cm(c.get('peak_draft_step'))} | "
                f"{_cm(p['rms_mean'])} ± {_cm(p['rms_std'])} | "
                f"{_cm(p['p95'])} | {_cm(p.get('std_mean'))} | {_cm(p.get('peak_plow_in'))} | "
                f"{_cm(p.get('peak_draft_step'))} | {m['activity_per_100m']:.3f} | "
                f"{_cm(offsets.get(name))} |")
    lines += ['', '| scenario | sensor | target | ours / best peer | limit | best peer '
              '| ours / oracle | limit | met |', '|---|---|---|---|---|---|---|---|---|']
    for entry in summary['scenarios']:
        for key, sensor in (('targets', 'full'), ('targets_draft_only', 'draft pins')):
            for name, t in entry.get(key, {}).items():
                if name == 'met':
                    continue
                verdict = _verdict(t['met'])
                if name == 'abs_rms_c':
                    lines.append(f"| {entry['name']} | {sensor} | mean RMS at C | "
                                 f"{_cm(t['value'])} cm | {_cm(t['limit'])} cm | - | - | - "
                                 f"| {verdict} |")
                    continue
                lines.append(f"| {entry['name']} | {sensor} | {name} | {_x(t['ratio'])} | "
                             f"{_x(t['limit'], 1)} | {t['best_peer']} | "
                             f"{_x(t.get('oracle_ratio'))} | {_x(t.get('oracle_limit'))} | "
                             f'{verdict} |')
    faults = [(e['name'], c, f) for e in summary['scenarios']
              for c, per in e.get('faults', {}).items() for f in per.values()]
    if faults:
        lines += ['', '| scenario | controller | fault | added peak at C, mean [cm] | worst '
                  'seed [cm] | limit [cm] | met |', '|---|---|---|---|---|---|---|']
        for name, c, f in faults:
            lines.append(f"| {name} | {c} | {f['kind']} {f['start']:g} s + {f['duration']:g} s "
                         f"| {_cm(f['added_mean'])} | {_cm(f['added_max'])} | "
                         f"{_cm(f['limit'])} | {_verdict(f['met'])} |")
    slopes = [(e['name'], c, i) for e in summary['scenarios']
              for c, i in e.get('identification', {}).items()]
    if slopes:
        lines += ['', '| scenario | controller | identified draft slope | at [m] | true slope '
                  '[mrad/kN] | identified [mrad/kN] | seeds within 20 % | met |',
                  '|---|---|---|---|---|---|---|---|']
        for name, c, ident in slopes:
            scored = '' if ident['scored'] else ' (not scored)'
            if not ident['checks']:
                lines.append(f"| {name} | {c} | {ident['status']}{scored} | - | - | - | - | - |")
            for k in ident['checks']:
                lines.append(f"| {name} | {c} | {ident['status']}{scored} | {k['at']:g} | "
                             f"{_slope(k['plant_slope'])} | {_slope(k['node_slope'])} | "
                             f"{k['within']}/{k['seeds']} | {_verdict(k['met'])} |")
    return '\n'.join(lines)


def _x(value: float | None, digits: int = 2) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _slope(value: float | None) -> str:
    """A draft slope [rad/N] in mrad/kN (1e6 x) or '-'."""
    return '-' if value is None else f'{1e6 * value:+.3f}'


def _verdict(met: bool | None) -> str:
    return '-' if met is None else ('met' if met else 'MISSED')


def _display(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def run_evaluation(args: argparse.Namespace, *, log: Any = print,
                   tuning_scenarios: Any = None, progress: bool | None = None):
    """Tune (or read a cached tuning) and evaluate as ``args`` say; (Evaluation, tuning).

    The tuning is read, in this order, from ``--out``/tuning.json and from the shipped
    :data:`SHIPPED_TUNING`, under its exact configuration (scenarios, seeds, length, grids);
    it runs only when neither has it or with ``--retune`` (then cached in --out). ``log``
    gets one line saying which tuning was used.

    Args:
        args: The options of :func:`add_evaluation_arguments` (and ``--out``).
        log: Where the lines about the tuning go.
        tuning_scenarios: The scenarios to tune on (default: the default tuning's scenarios
            when the evaluated ones are among the default ones, the tuning being per tractor
            kind, else the evaluated ones).
        progress: Progress bars on stderr (None: on a terminal; else a plain line a step).
    """
    from plow_slip_ros.cli.progress import Bar, Bars
    from plow_slip_ros.cli.scenario_list import DEFAULT_SCENARIOS, TUNING_SCENARIOS
    from plow_slip_ros.sim import get_scenario
    from plow_slip_ros.tools.evaluate import (
        PASS_LENGTH, ControllerSettings, check_length, evaluate_runs, quick_scenario,
        reaching_length)
    from plow_slip_ros.tools.tuning import (
        QUICK_STAGES, STAGES, TUNING_LENGTH, TUNING_SEEDS, TuningConfig, find_tuning,
        load_or_tune, settings_from, tuning_seeds_of)
    quick, small = bool(args.quick), bool(args.quick_tuning)
    n_seeds = args.seeds or (QUICK_SEEDS if quick else 10)
    n_tuning = args.tuning_seeds or (QUICK_TUNING_SEEDS if small else len(TUNING_SEEDS))
    tuning_length = args.tuning_length or (QUICK_TUNING_LENGTH if small else TUNING_LENGTH)
    scenarios = tuple(args.scenario or DEFAULT_SCENARIOS)
    scs = []
    for name in scenarios:
        try:
            scs.append(get_scenario(name))
        except ValueError as err:
            raise InputError(str(err)) from None
    if args.length:
        length: Any = check_length(args.length)     # every check before the (long) tuning
    elif quick:   # events moved forward if the simulator can; passes that score them
        scs = [quick_scenario(sc) for sc in scs]
        length = {sc.name: reaching_length(sc) for sc in scs}
    else:
        length = PASS_LENGTH
    check_length(tuning_length)
    base = ControllerSettings(node_overrides=parse_overrides(args.set))
    if tuning_scenarios is None:   # one tuning per tractor: the default one covers a subset
        tuning_scenarios = TUNING_SCENARIOS if set(scenarios) <= set(DEFAULT_SCENARIOS) \
            else scenarios
    config = TuningConfig(scenarios=tuple(tuning_scenarios),
                          seeds=tuple(range(TUNING_SEEDS[0], TUNING_SEEDS[0] + n_tuning)),
                          length=float(tuning_length),
                          stages=dict(QUICK_STAGES if small else STAGES), base=base)
    cache = None if args.out is None else Path(args.out) / TUNING_FILE
    start = time.perf_counter()
    found = None
    stale: list[str] = []
    with user_path('--out', args.out):
        if args.tuning is not None:
            tuning, stale = _given_tuning(args, config, base, {sc.kind for sc in scs}, log,
                                          progress)
            found = tuning, Path(args.tuning)
        elif not args.retune:
            found = find_tuning([p for p in (cache, SHIPPED_TUNING) if p is not None], config)
            if found is not None:
                tuning, source = found
                shipped = source.resolve() == SHIPPED_TUNING.resolve()
                log(f"tuning: read from {_display(source)}"
                    f"{' (the shipped tuning)' if shipped else ''}"
                    f": {len(config.seeds)} seeds x {config.length:g} m passes on "
                    f"{', '.join(config.scenarios)}{', the small grids' if small else ''} "
                    '(--retune to tune again)')
        if found is None:
            log('tuning: ' + ('--retune: tuning again' if args.retune else
                              'no cached tuning of this configuration: tuning now') +
                f' ({len(config.seeds)} seeds x {config.length:g} m passes; hours at the '
                'full size, see --quick-tuning)' * (not small))
            bars = Bars('tuning: ', tty=progress)
            try:
                tuning, _ = load_or_tune(cache, config, retune=args.retune, jobs=args.jobs,
                                         progress=bars)
            finally:
                bars.close()
            log(f'tuning: done in {time.perf_counter() - start:.0f} s '
                f"({tuning.get('reused_trials', 0)} grid points from the cache), "
                f'cached in {cache}')
    with Bar('evaluation', tty=progress) as bar:
        ev = evaluate_runs(scs, seeds=tuple(range(1, n_seeds + 1)), length=length,
                           settings=settings_from(tuning, base),
                           tuning_seeds=tuning_seeds_of(tuning), jobs=args.jobs,
                           progress=bar)
    ev.summary['tuning'] = {kind: {c: {'best': e['best'], 'objective': e['objective']}
                                   for c, e in ctls.items()}
                            for kind, ctls in tuning['kinds'].items()}
    ev.summary['tool_offsets'] = tuning.get('tool_offsets', {})
    ev.summary['tuning_source'] = 'tuned now' if found is None else str(found[1])
    if args.tuning is not None:
        ev.summary['tuning_stale'] = stale
    return ev, tuning


def _given_tuning(args: argparse.Namespace, config: Any, base: Any, kinds: set[str],
                  log: Any, progress: bool | None) -> tuple[dict[str, Any], list[str]]:
    """``--tuning FILE``: its entry of ``config``, else its only (or last) entry, stale.

    A stale entry is used as it is, the log and the summary naming what of the present
    configuration it was not made with; a controller it has no tool offset for (one added
    since) gets it measured now on the entry's own tuning runs (:func:`~plow_slip_ros.tools.
    tuning.complete_tool_offsets`). Returns (entry, the differences).
    """
    import json

    from plow_slip_ros.cli.progress import Bars
    from plow_slip_ros.tools.tuning import complete_tool_offsets, differences, find_tuning
    path = Path(args.tuning)
    with user_path('--tuning', args.tuning):
        found = find_tuning([path], config)
        if found is not None:
            log(f'tuning: read from {_display(path)} (--tuning)')
            return found[0], []
        try:
            entries = list(json.loads(path.read_text(encoding='utf-8'))['entries'])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(f'{path}: not a tuning cache ({err})') from None
    if not entries:
        raise InputError(f'{path}: the tuning cache has no entry')
    entry = entries[-1]
    stale = differences(entry, config)
    log(f"tuning: read from {_display(path)} (--tuning), STALE: made with another "
        f"{', '.join(stale)} than this configuration; the figures are those of that tuning")
    bars = Bars('tool offsets: ', tty=progress)
    try:
        entry, added = complete_tool_offsets(entry, base, sorted(kinds), jobs=args.jobs,
                                             progress=bars('missing tool offsets'))
    finally:
        bars.close()
    if added:
        log('tuning: tool offsets measured now on its tuning runs for '
            + ', '.join(f'{c} ({k})' for k, c in added))
    return entry, stale


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run the closed-loop evaluation and print the table or the JSON.

    SIGTERM and SIGHUP stop it like Ctrl-C (the worker processes too): exit 143 / 129.
    """
    with terminate_as_interrupt():
        return _evaluate(args)


def _evaluate(args: argparse.Namespace) -> int:
    """The evaluation itself (see :func:`cmd_evaluate`)."""
    import sys

    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.tools.evaluation_plot import plot
    start = time.perf_counter()
    if args.plot is not None and not str(args.plot).strip():
        raise InputError('--plot needs a file name')
    ev, _ = run_evaluation(args, log=lambda text: print(text, file=sys.stderr))
    if args.plot:
        with user_path('--plot', args.plot):
            plot(ev, args.plot)
    if args.json:
        print(dumps(ev.summary))
    else:
        print(format_table(ev.summary))
        s = ev.summary
        lengths = sorted({f'{e["length"]:g}' for e in s['scenarios']}, key=float)
        print(f"\n{len(s['scenarios'])} scenario(s) x {len(s['seeds'])} seed(s), "
              f"{' or '.join(lengths)} m passes, in {time.perf_counter() - start:.0f} s")
        if args.plot:
            print(f'wrote {args.plot}')
    return EXIT_OK


def add_evaluation_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the evaluation (also the demo's)."""
    from plow_slip_ros.cli.scenario_list import DEFAULT_SCENARIOS, SCENARIO_NAMES
    p.add_argument('--scenario', metavar='NAME', nargs='+', action='extend',
                   help=f'scenarios (default: {" ".join(DEFAULT_SCENARIOS)}); known: '
                        f'{", ".join(SCENARIO_NAMES)}. Any of the default ones is scored with '
                        'the tuning of all of them (one tuning per tractor)')
    p.add_argument('--quick', action='store_true',
                   help=f'the demo size: {QUICK_SEEDS} seeds, each pass just long enough to '
                        'score its events (100 m; events moved to x = 75 m where the '
                        'simulator can, else 175 m for an event at 150 m; the fault pass '
                        '155 m: 10 s past its last fault); the tuning stays the full one '
                        '(cached or shipped)')
    p.add_argument('--seeds', type=positive_int, metavar='N',
                   help='score seeds 1..N [10; --quick 2]')
    p.add_argument('--length', type=float, metavar='M',
                   help='pass length [300 m; --quick: per scenario, see --quick]')
    p.add_argument('--quick-tuning', action='store_true',
                   help=f'tune on the small grids, {QUICK_TUNING_SEEDS} seeds x '
                        f'{QUICK_TUNING_LENGTH:g} m passes (minutes, not hours)')
    p.add_argument('--tuning-seeds', type=positive_int, metavar='N',
                   help='tune on seeds 101..100+N [3; --quick-tuning 2]')
    p.add_argument('--tuning-length', type=float, metavar='M',
                   help="tuning pass length [300 m; --quick-tuning 100 m]")
    p.add_argument('--jobs', type=positive_int, metavar='N', help='worker processes [2]')
    p.add_argument('--retune', action='store_true',
                   help='tune again, ignore the cache and the shipped tuning')
    p.add_argument('--tuning', metavar='FILE',
                   help='take the tuning from this cache file: its entry of this '
                        'configuration, else its last entry as it is (STALE: the log and '
                        'the JSON say what differs; missing tool offsets are measured)')
    add_overrides(p, 'override a node setting of the feed-forward processor, e.g. '
                     '--set adaptation.gate=25')


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    add_evaluation_arguments(p)
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--plot', metavar='FILE', help='write a PNG of the lateral errors')
    p.add_argument('--out', default='out', metavar='DIR',
                   help='folder of the tuning cache tuning.json [out]')


EVALUATE = Command(
    'evaluate', 'closed-loop line holding: the feed-forward against its tuned peers and the '
                'oracle',
    _evaluate_arguments, cmd_evaluate,
    description='Simulate plowing passes on a straight AB line with pure pursuit alone, '
                "AgOpenGPS's integral, a yaw-rate disturbance observer, Lenain's sideslip "
                "observer and this package's feed-forward, each tuned per tractor on tuning "
                'seeds, and the oracle (the yaw-rate observer plus the plant\'s true steady '
                'need: the most a force feed-forward can add); print the lateral error at C '
                'and at the plow, the steering activity, the targets (against the best peer '
                'and the oracle), the faults\' added peaks and the identified draft slopes as '
                'Markdown.')
