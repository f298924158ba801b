"""The full closed-loop evaluation and its wall time.

    PYTHONPATH=. python bench/evaluate.py [--out DIR] [plow-slip evaluate options...]

runs ``plow-slip evaluate`` at full size (every field scenario, 10 scored seeds, 300 m passes,
every controller tuned on seeds 101-103 with 300 m passes on the tuning scenarios; the tuning
is cached in DIR/tuning.json), writes DIR/evaluate_full.md, .json and .png and prints the wall
time of the tuning and of the whole.

When the shipped tuning (bench/results/evaluate_tuning.json) is stale (``test_evaluate``'s
``test_the_shipped_tuning_is_the_default_configurations`` says which of its configuration),
retune and evaluate in one go, then ship the new tuning::

    PYTHONPATH=. python bench/evaluate.py --out out/bench --retune
    cp out/bench/tuning.json bench/results/evaluate_tuning.json

(``--tuning bench/results/evaluate_tuning.json`` instead scores with the stale tuning as it
is, measuring the tool offsets it lacks; the log and the JSON say it is stale.)
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv: list[str]) -> int:
    """Run, time, write."""
    from plow_slip_ros.cli.evaluate import EVALUATE, format_table, run_evaluation
    from plow_slip_ros.formats.files import atomic_path, dumps
    from plow_slip_ros.tools.evaluation_plot import plot
    pre = argparse.ArgumentParser()
    pre.add_argument('--out', default='out/bench')
    known, rest = pre.parse_known_args(argv)
    out = Path(known.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    ev, _ = run_evaluation(EVALUATE.parse(['--out', str(out), *rest]),
                           log=lambda text: print(text, flush=True))
    wall = time.perf_counter() - start
    table = format_table(ev.summary)
    with atomic_path(out / 'evaluate_full.md') as tmp:
        tmp.write_text(table + '\n', encoding='utf-8')
    with atomic_path(out / 'evaluate_full.json') as tmp:
        tmp.write_text(dumps(ev.summary | {'wall_time': wall}) + '\n', encoding='utf-8')
    plot(ev, out / 'evaluate_full.png')
    print(table)
    s = ev.summary
    print(f"\n{len(s['scenarios'])} scenarios x {len(s['seeds'])} seeds, {s['length']:g} m "
          f"passes; wall time {wall:.0f} s (tuning included when it ran)")
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
