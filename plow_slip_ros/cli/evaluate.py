"""``plow-slip evaluate``: the command layer over :mod:`plow_slip_ros.tools.evaluate`."""
from __future__ import annotations

import argparse
import time
from typing import Any, Mapping

from plow_slip_ros.cli.common import (
    EXIT_OK, Command, add_overrides, parse_overrides, user_path)
from plow_slip_ros.cli.signals import terminate_as_interrupt
from plow_slip_ros.errors import InputError


def format_table(summary: Mapping[str, Any]) -> str:
    """The evaluation summary as a text table: one line per scenario and controller."""
    lines = [f"{'scenario':22s} {'controller':26s} {'RMS [m]':>8s} {'peak [m]':>9s} "
             f"{'activity [rad]':>14s} {'mean [m]':>9s}"]
    for entry in summary['scenarios']:
        for name, m in entry['controllers'].items():
            lines.append(f"{entry['name']:22s} {name:26s} {m['rms_cross_track']:8.4f} "
                         f"{m['peak_cross_track']:9.4f} {m['steering_activity']:14.3f} "
                         f"{m['mean_cross_track']:9.4f}")
        t = entry['target_met']
        ratios = ', '.join(f'{k} {t[k + "_ratio"]:.2f}' if t[k + '_ratio'] is not None
                           else f'{k} n/a' for k in ('rms', 'peak', 'steering_activity'))
        lines.append(f"{'':22s} target {'MET' if t['met'] else 'MISSED'} "
                     f"(feedforward/integral: {ratios})")
        note = entry.get('depth_schedule', {}).get('note')
        if note:
            lines.append(f"{'':22s} note: {note}")
    return '\n'.join(lines)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run the closed-loop evaluation and print the table or the JSON.

    SIGTERM and SIGHUP stop it like Ctrl-C (the worker processes too): exit 143 / 129.
    """
    with terminate_as_interrupt():
        return _evaluate(args)


def _evaluate(args: argparse.Namespace) -> int:
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.tools.evaluate import ControllerSettings, evaluate_runs, plot
    start = time.perf_counter()
    if args.plot is not None and not str(args.plot).strip():
        raise InputError('--plot needs a file name')
    settings = ControllerSettings(node_overrides=parse_overrides(args.set))
    ev = evaluate_runs(args.scenario or None, duration=args.duration, seed=args.seed,
                       settings=settings)
    if args.plot:
        with user_path('--plot', args.plot):
            plot(ev, args.plot)
    if args.json:
        print(dumps(ev.summary))
    else:
        print(format_table(ev.summary))
        print(f'{len(ev.summary["scenarios"])} scenario(s), {args.duration:g} s each, '
              f'in {time.perf_counter() - start:.1f} s')
        if args.plot:
            print(f'wrote {args.plot}')
    return EXIT_OK


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    from plow_slip_ros.sim import scenario_names
    from plow_slip_ros.tools.evaluate import DEFAULT_DURATION, DEFAULT_SCENARIOS
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--scenario', metavar='NAME', nargs='+', action='extend',
                   help=f'scenarios (default: {" ".join(DEFAULT_SCENARIOS)}); known: '
                        f'{", ".join(scenario_names())}')
    p.add_argument('--duration', type=float, default=DEFAULT_DURATION, metavar='S',
                   help=f'simulated seconds per run [{DEFAULT_DURATION:g}]')
    p.add_argument('--seed', type=int, default=1, help='seed of every run [1]')
    p.add_argument('--plot', metavar='FILE', help='write a PNG of cross-track vs distance')
    add_overrides(p, 'override a node setting of the feed-forward processor, e.g. '
                     '--set adaptation.gate=25')


EVALUATE = Command(
    'evaluate', 'closed-loop line holding: tracker, integral, feed-forward',
    _evaluate_arguments, cmd_evaluate,
    description='Simulate plowing on a straight AB line with pure pursuit alone, with '
                "AgOpenGPS's integral and with this package's feed-forward; print the "
                'cross-track error and the steering activity.')
