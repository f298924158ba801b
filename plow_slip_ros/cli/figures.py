"""``plow-slip paper-figures`` and ``plow-slip demo``: the paper's figures, the main job."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plow_slip_ros.cli.common import EXIT_OK, Command, user_path
from plow_slip_ros.cli.signals import terminate_as_interrupt

#: The shipped bag the demo replays.
DEMO_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'wheeled_furrow'


def cmd_paper_figures(args: argparse.Namespace) -> int:
    """Fig. 4 and Fig. 5 analogues and the paper's claims checked."""
    from plow_slip_ros.tools.paper_claims import paper_figures
    with terminate_as_interrupt(), user_path('--out', args.out):
        result = paper_figures(args.out)
    for f in result['figures']:
        print(f'wrote {f}')
    for c in result['claims']:
        print(f"claim: {c['claim']}: reproduced = {c['reproduced']}")
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the shipped defaults, into ``--out``.

    1. the paper's Fig. 4 and Fig. 5 analogues and the claims check;
    2. a replay of the shipped ``wheeled_furrow`` bag through the node's processing: the
       output bag and its report;
    3. the closed-loop evaluation at its ``--quick`` size (the controllers tuned per tractor,
       cached in ``--out``/tuning.json): Markdown table, JSON and plot.

    SIGTERM and SIGHUP stop it like Ctrl-C (exit 143 / 129).
    """
    with terminate_as_interrupt():
        return _demo(args)


def _demo(args: argparse.Namespace) -> int:
    import shutil

    from plow_slip_ros.cli.evaluate import EVALUATE, format_table, run_evaluation
    from plow_slip_ros.cli.replay import REPLAY
    from plow_slip_ros.formats.files import atomic_path, dumps
    from plow_slip_ros.tools import evaluate as ev
    out = Path(args.out)
    rc = cmd_paper_figures(args)
    if DEMO_BAG.is_dir():
        target = out / 'wheeled_furrow_replay'
        if target.exists():
            with user_path('--out', args.out):
                shutil.rmtree(target)   # the demo's own earlier output
        rc = rc or REPLAY.run(REPLAY.parse([str(DEMO_BAG), '-o', str(target), '--report',
                                            str(out / 'wheeled_furrow_replay.png')]))
    else:
        print(f'plow-slip: warning: {DEMO_BAG} not found, replay skipped', file=sys.stderr)
    runs, _ = run_evaluation(EVALUATE.parse(['--quick', '--out', str(out)]))
    with user_path('--out', args.out):
        ev.plot(runs, out / 'evaluate.png')
        with atomic_path(out / 'evaluate.json') as tmp:
            tmp.write_text(dumps(runs.summary) + '\n', encoding='utf-8')
    print(format_table(runs.summary))
    print(f'wrote {out / "evaluate.json"} and {out / "evaluate.png"}')
    return rc


def _out_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument('--out', default='out', metavar='DIR')


PAPER_FIGURES = Command('paper-figures', "the paper's Fig. 4 and Fig. 5 analogues",
                        _out_argument, cmd_paper_figures)
DEMO = Command('demo', 'the main job on the shipped defaults, into --out', _out_argument,
               cmd_demo)
