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
"""``plow-slip paper-figures`` and ``plow-slip demo``: the paper's figures, the main job."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plow_slip_ros.cli.common import EXIT_OK, Command, positive_int, user_path
from plow_slip_ros.cli.signals import terminate_as_interrupt

#: The shipped bag the demo replays.
DEMO_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'wheeled_furrow'


#: The demo's evaluation: the scenarios with an event (their passes until the event are the
#: field_wheeled_furrow pass: same set-up and seeds) and the crawler, on the default tuning.
DEMO_SCENARIOS = ('field_wheeled_soil_change', 'field_wheeled_draft_step',
                  'field_crawler_offset_plow')


def cmd_paper_figures(args: argparse.Namespace) -> int:
    """Fig. 4 and Fig. 5 analogues and the paper's claims checked."""
    from plow_slip_ros.cli.progress import Bar
    from plow_slip_ros.tools.paper_claims import paper_figures
    with terminate_as_interrupt(), user_path('--out', args.out), \
            Bar("paper figures and claims", unit='parts') as bar:
        result = paper_figures(args.out, progress=bar)
    for f in result['figures']:
        print(f'wrote {f}')
    for c in result['claims']:
        print(f"claim: {c['claim']}: reproduced = {c['reproduced']}")
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the shipped defaults, into ``--out``, in a few minutes.

    1. the paper's Fig. 4 and Fig. 5 analogues and the claims check;
    2. a replay of the shipped ``wheeled_furrow`` bag through the node's processing: the
       output bag and its report;
    3. the closed-loop evaluation at its ``--quick`` size (2 seeds, passes that reach their
       events) on :data:`DEMO_SCENARIOS`, with the shipped tuning (``--retune``: tune again,
       hours): Markdown table, JSON and plot;
    4. a summary of what each output shows and where it is.

    Every step that takes more than a few seconds has a progress bar on a terminal (a plain
    line elsewhere). SIGTERM and SIGHUP stop it like Ctrl-C (exit 143 / 129).
    """
    with terminate_as_interrupt():
        return _demo(args)


def _demo(args: argparse.Namespace) -> int:
    import shutil
    import time

    from plow_slip_ros.cli.evaluate import EVALUATE, format_table, run_evaluation
    from plow_slip_ros.cli.replay import REPLAY
    from plow_slip_ros.cli.scenario_list import TUNING_SCENARIOS
    from plow_slip_ros.formats.files import atomic_path, dumps
    start = time.perf_counter()
    out = Path(args.out)
    print(f'== 1/3 the paper\'s figures and claims -> {out}/', flush=True)
    rc = cmd_paper_figures(args)
    replayed = False
    if DEMO_BAG.is_dir():
        print(f'== 2/3 replay of the shipped bag {DEMO_BAG.name} through the node\'s '
              'processing', flush=True)
        target = out / 'wheeled_furrow_replay'
        if target.exists():
            with user_path('--out', args.out):
                shutil.rmtree(target)   # the demo's own earlier output
        rc = rc or REPLAY.run(REPLAY.parse([str(DEMO_BAG), '-o', str(target), '--report',
                                            str(out / 'wheeled_furrow_replay.png')]))
        replayed = True
    else:
        print(f'plow-slip: warning: {DEMO_BAG} not found, replay skipped', file=sys.stderr)
    print('== 3/3 closed-loop evaluation (--quick: 2 seeds, passes that reach their events) '
          f'on {", ".join(DEMO_SCENARIOS)}', flush=True)
    argv = ['--quick', '--out', str(out), '--scenario', *DEMO_SCENARIOS]
    argv += ['--retune'] * bool(args.retune) + ['--jobs', str(args.jobs)] * bool(args.jobs)
    runs, _ = run_evaluation(EVALUATE.parse(argv), tuning_scenarios=TUNING_SCENARIOS,
                             log=lambda text: print(text, flush=True))
    table = format_table(runs.summary)
    with user_path('--out', args.out):
        from plow_slip_ros.tools.evaluation_plot import plot
        plot(runs, out / 'evaluate.png')
        with atomic_path(out / 'evaluate.json') as tmp:
            tmp.write_text(dumps(runs.summary) + '\n', encoding='utf-8')
        with atomic_path(out / 'evaluate.md') as tmp:
            tmp.write_text(table + '\n', encoding='utf-8')
    print(table)
    print(summary_text(out, runs.summary, replayed, time.perf_counter() - start))
    return rc


def summary_text(out: Path, summary: dict, replayed: bool, seconds: float) -> str:
    """The demo's closing lines: each output, what it shows, the headline numbers."""
    lines = [f'\ndemo done in {seconds:.0f} s; the outputs in {out}/:',
             '  fig4_hodograph.png      the limit hitch force over its direction (crawler): '
             'where the tractor starts to slip',
             '  fig5_trajectories.png   uncontrolled paths of the wheeled unit: what turns it '
             '(plow offset, soil difference, both)',
             '  paper_claims.json       each claim of the paper, reproduced or not, with its '
             'numbers']
    if replayed:
        lines += ['  wheeled_furrow_replay/  the bag replayed with the node\'s outputs '
                  '(slip, curvature, correction, path prediction)',
                  '  wheeled_furrow_replay.png  predicted vs true curvature, slip, soil '
                  'estimate, correction, predicted paths']
    lines += ['  evaluate.png            does the feed-forward help? RMS and peaks (mean +- '
              'sd over seeds) per controller and scenario',
              '  evaluate.md / .json     the table above / every number of the evaluation']
    for entry in summary['scenarios']:
        ctl = entry['controllers']
        peers = {p: ctl[p]['plow']['rms_mean'] for p in summary['peers'] if p in ctl}
        if 'feedforward' not in ctl or not peers:
            continue
        best = min(peers, key=peers.get)
        ff = ctl['feedforward']['plow']['rms_mean']
        lines.append(f"  {entry['name']}: RMS at the plow {100 * ff:.1f} cm with the "
                     f'feed-forward, {100 * peers[best]:.1f} cm with the best peer ({best}): '
                     f'x{ff / peers[best]:.2f}' if peers[best] > 0 else '')
    lines.append(f"  tuning: {summary.get('tuning_source', '?')}")
    return '\n'.join(lines)


def _out_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument('--out', default='out', metavar='DIR', help='output folder [out]')


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    _out_argument(p)
    p.add_argument('--retune', action='store_true',
                   help='tune the controllers again instead of reading the shipped tuning '
                        '(hours)')
    p.add_argument('--jobs', type=positive_int, metavar='N', help='worker processes [2]')


PAPER_FIGURES = Command('paper-figures', "the paper's Fig. 4 and Fig. 5 analogues",
                        _out_argument, cmd_paper_figures)
DEMO = Command('demo', 'the main job on the shipped defaults, into --out (a few minutes)',
               _demo_arguments, cmd_demo)
