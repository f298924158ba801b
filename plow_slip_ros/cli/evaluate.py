"""``plow-slip evaluate``: the command layer over :mod:`plow_slip_ros.tools.evaluate`.

It tunes every controller per tractor kind on the tuning seeds (cached in
``--out``/tuning.json, ``--retune`` to redo), runs the scored seeds and prints a Markdown
table (per scenario and controller) and the targets, feed-forward / best peer.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Mapping

from plow_slip_ros.cli.common import (
    EXIT_OK, Command, add_overrides, parse_overrides, user_path)
from plow_slip_ros.cli.signals import terminate_as_interrupt
from plow_slip_ros.errors import InputError

QUICK_SEEDS = 2          # scored seeds of --quick (the demo)
QUICK_LENGTH = 150.0     # [m] pass of --quick
QUICK_TUNING_SEEDS = 2
QUICK_TUNING_LENGTH = 100.0
TUNING_FILE = 'tuning.json'


def _cm(value: float | None) -> str:
    return '-' if value is None else f'{100.0 * value:.1f}'


def format_table(summary: Mapping[str, Any]) -> str:
    """The evaluation as Markdown: the metrics per scenario and controller, then the targets."""
    lines = ['| scenario | controller | RMS C [cm] | p95 C [cm] | RMS plow [cm] | p95 plow [cm]'
             ' | sd plow [cm] | plow-in peak plow [cm] | draft-step peak plow [cm] '
             '| activity [rad/100 m] | tool offset [cm] |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for entry in summary['scenarios']:
        offsets = entry.get('settings', {}).get('tool_offsets', {})
        for name, m in entry['controllers'].items():
            c, p = m['c'], m['plow']
            lines.append(
                f"| {entry['name']} | {name} | {_cm(c['rms_mean'])} ± {_cm(c['rms_std'])} | "
                f"{_cm(c['p95'])} | {_cm(p['rms_mean'])} ± {_cm(p['rms_std'])} | "
                f"{_cm(p['p95'])} | {_cm(p.get('std_mean'))} | {_cm(p.get('peak_plow_in'))} | "
                f"{_cm(p.get('peak_draft_step'))} | {m['activity_per_100m']:.3f} | "
                f"{_cm(offsets.get(name))} |")
    lines += ['', '| scenario | sensor | target | feed-forward / best peer | limit | best peer '
              '| met |', '|---|---|---|---|---|---|---|']
    for entry in summary['scenarios']:
        for key, sensor in (('targets', 'full'), ('targets_draft_only', 'draft pins')):
            for name, t in entry.get(key, {}).items():
                if name == 'met':
                    continue
                verdict = 'met' if t['met'] else 'MISSED'
                if name == 'abs_rms_c':
                    lines.append(f"| {entry['name']} | {sensor} | mean RMS at C | "
                                 f"{_cm(t['value'])} cm | {_cm(t['limit'])} cm | - | {verdict} |")
                    continue
                ratio = '-' if t['ratio'] is None else f"{t['ratio']:.2f}"
                lines.append(f"| {entry['name']} | {sensor} | {name} | {ratio} | "
                             f"{t['limit']:.1f} | {t['best_peer']} | {verdict} |")
    return '\n'.join(lines)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def run_evaluation(args: argparse.Namespace, *, log: Any = print):
    """Tune (or read the cache) and evaluate as ``args`` say; returns (Evaluation, tuning)."""
    from plow_slip_ros.tools.evaluate import (
        DEFAULT_SCENARIOS, PASS_LENGTH, ControllerSettings, check_length, evaluate_runs)
    from plow_slip_ros.sim import get_scenario
    from plow_slip_ros.tools.tuning import (
        QUICK_STAGES, STAGES, TUNING_LENGTH, TUNING_SEEDS, TuningConfig, load_or_tune,
        settings_from, tuning_seeds_of)
    quick = bool(args.quick)
    n_seeds = args.seeds or (QUICK_SEEDS if quick else 10)
    length = args.length or (QUICK_LENGTH if quick else PASS_LENGTH)
    n_tuning = args.tuning_seeds or (QUICK_TUNING_SEEDS if quick else len(TUNING_SEEDS))
    tuning_length = args.tuning_length or (QUICK_TUNING_LENGTH if quick else TUNING_LENGTH)
    scenarios = tuple(args.scenario or DEFAULT_SCENARIOS)
    check_length(length)            # every check before the (long) tuning
    check_length(tuning_length)
    for name in scenarios:
        try:
            get_scenario(name)
        except ValueError as err:
            raise InputError(str(err)) from None
    base = ControllerSettings(node_overrides=parse_overrides(args.set))
    config = TuningConfig(scenarios=scenarios,
                          seeds=tuple(range(TUNING_SEEDS[0], TUNING_SEEDS[0] + n_tuning)),
                          length=float(tuning_length),
                          stages=dict(QUICK_STAGES if quick else STAGES), base=base)
    cache = None if args.out is None else Path(args.out) / TUNING_FILE
    start = time.perf_counter()
    with user_path('--out', args.out):
        tuning, fresh = load_or_tune(cache, config, retune=args.retune, jobs=args.jobs)
    reused = f", {tuning.get('reused_trials', 0)} grid points from the cache" if fresh else ''
    log(f"tuning {'done' if fresh else 'read from ' + str(cache)} "
        f'({time.perf_counter() - start:.0f} s{reused})')
    ev = evaluate_runs(scenarios, seeds=tuple(range(1, n_seeds + 1)), length=float(length),
                       settings=settings_from(tuning, base),
                       tuning_seeds=tuning_seeds_of(tuning), jobs=args.jobs)
    ev.summary['tuning'] = {kind: {c: {'best': e['best'], 'objective': e['objective']}
                                   for c, e in ctls.items()}
                            for kind, ctls in tuning['kinds'].items()}
    ev.summary['tool_offsets'] = tuning.get('tool_offsets', {})
    return ev, tuning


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
    from plow_slip_ros.tools.evaluate import plot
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
        print(f"\n{len(s['scenarios'])} scenario(s) x {len(s['seeds'])} seed(s), "
              f"{s['length']:g} m passes, in {time.perf_counter() - start:.0f} s")
        if args.plot:
            print(f'wrote {args.plot}')
    return EXIT_OK


def add_evaluation_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the evaluation (also the demo's)."""
    from plow_slip_ros.cli.scenario_list import DEFAULT_SCENARIOS, SCENARIO_NAMES
    p.add_argument('--scenario', metavar='NAME', nargs='+', action='extend',
                   help=f'scenarios (default: {" ".join(DEFAULT_SCENARIOS)}); known: '
                        f'{", ".join(SCENARIO_NAMES)}')
    p.add_argument('--quick', action='store_true',
                   help=f'the demo size: {QUICK_SEEDS} seeds, {QUICK_LENGTH:g} m passes, '
                        'smaller tuning grids')
    p.add_argument('--seeds', type=_positive, metavar='N',
                   help='score seeds 1..N [10; --quick 2]')
    p.add_argument('--length', type=float, metavar='M', help='pass length [300 m]')
    p.add_argument('--tuning-seeds', type=_positive, metavar='N',
                   help='tune on seeds 101..100+N [5; --quick 2]')
    p.add_argument('--tuning-length', type=float, metavar='M',
                   help="tuning pass length [300 m; --quick 100 m]")
    p.add_argument('--jobs', type=_positive, metavar='N', help='worker processes [2]')
    p.add_argument('--retune', action='store_true', help='tune again, ignore the cache')
    add_overrides(p, 'override a node setting of the feed-forward processor, e.g. '
                     '--set adaptation.gate=25')


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    add_evaluation_arguments(p)
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--plot', metavar='FILE', help='write a PNG of the lateral errors')
    p.add_argument('--out', default='out', metavar='DIR',
                   help='folder of the tuning cache tuning.json [out]')


EVALUATE = Command(
    'evaluate', 'closed-loop line holding: the feed-forward against its tuned peers',
    _evaluate_arguments, cmd_evaluate,
    description='Simulate plowing passes on a straight AB line with pure pursuit alone, '
                "AgOpenGPS's integral, a yaw-rate disturbance observer, Lenain's sideslip "
                "observer and this package's feed-forward, each tuned per tractor on tuning "
                'seeds; print the lateral error at C and at the plow, the steering activity '
                'and the targets as Markdown.')
