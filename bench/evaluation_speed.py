"""The evaluation's speed, before and after, measured side by side in one run.

    PYTHONPATH=. python bench/evaluation_speed.py [--before /path/to/main] [--no-cli]
        [--long] [--json OUT]

For each source tree (``--before``, e.g. a checkout of main, and this one; this one also with
``PLOW_SLIP_SIM_KERNELS=reference`` without ``--before`` or with ``--reference``), in a fresh
process each:

1. the CPU time (``time.process_time``) of a fixed set of closed-loop runs: the four default
   scenarios x the six controllers x seed 1 at the ``--quick`` pass length of each scenario,
   and their metrics (compared between the trees: the largest relative difference);
2. with ``--long``: one 300 m run (the tuning's and the scored length) of each controller on
   ``field_wheeled_furrow`` and ``field_crawler_offset_plow``, seed 101, for the estimate of
   the full tuning: its number of runs per controller and tractor kind
   (:data:`~plow_slip_ros.tools.tuning.STAGES`, 3 seeds, the tool offsets' runs) times the
   CPU time of that controller's 300 m run;
3. unless ``--no-cli``: ``plow-slip evaluate --quick --json`` (the shipped tuning, 2 workers):
   its wall time and the CPU time of it and its workers, and its JSON (compared as above).

The machine's load (``os.getloadavg``) is printed with every figure; on a shared machine
compare the CPU times.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_RUNS = r'''
import json, sys, time
from plow_slip_ros.sim import get_scenario
from plow_slip_ros.tools.evaluate import (CONTROLLERS, DEFAULT_SCENARIOS, quick_scenario,
                                          reaching_length, run_controller)
import plow_slip_ros.model as model
model.warm_up()
long = sys.argv[1] == 'long'
out = {}
if long:
    todo = [(name, c, 101, 300.0) for name in ('field_wheeled_furrow',
                                              'field_crawler_offset_plow') for c in CONTROLLERS]
else:
    todo = []
    for name in DEFAULT_SCENARIOS:
        sc = quick_scenario(get_scenario(name))
        todo += [(sc, c, 1, reaching_length(sc)) for c in CONTROLLERS]
run_controller(todo[0][0], 'tracker', 1, length=20.0)    # compile / load the kernels
for sc, c, seed, length in todo:
    start = time.process_time()
    r = run_controller(sc, c, seed, length=length)
    cpu = time.process_time() - start
    name = sc if isinstance(sc, str) else sc.name
    out[f'{name}/{c}'] = {'cpu': cpu, 'c': r['c'], 'plow': r['plow'],
                          'activity': r['activity_per_100m']}
print(json.dumps(out))
'''


def _load() -> str:
    return '/'.join(f'{x:.1f}' for x in os.getloadavg())


def _env(tree: Path, kernels: str | None) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop('PLOW_SLIP_SIM_KERNELS', None)
    env.pop('PLOW_SLIP_KERNELS', None)
    if kernels is not None:
        env['PLOW_SLIP_SIM_KERNELS'] = kernels
    return env


def _child(argv: list[str], tree: Path, kernels: str | None) -> tuple[str, float, float]:
    """(stdout, wall [s], CPU of the child and its children [s])."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, cwd=tree, env=_env(tree, kernels), capture_output=True,
                          text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f'{argv} in {tree} failed:\n{proc.stderr}')
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return proc.stdout, wall, cpu


def _numbers(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in ('cpu', 'wall_time', 'tuning_source'):
                yield from _numbers(v, path + (str(k),))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, path + (str(i),))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield path, float(obj)


def largest_difference(a, b) -> tuple[float, str]:
    """The largest |a − b|/|a| over the numbers both hold, and where."""
    other = dict(_numbers(b))
    worst, where = 0.0, '-'
    for path, x in _numbers(a):
        y = other.get(path)
        if y is None:
            continue
        rel = abs(x - y) / abs(x) if x != 0.0 else abs(y)
        if rel > worst:
            worst, where = rel, '/'.join(path)
    return worst, where


def tuning_runs() -> dict[tuple[str, str], int]:
    """(kind, controller) -> 300 m runs of the full tuning (grids, seeds, tool offsets)."""
    from plow_slip_ros.sim import get_scenario
    from plow_slip_ros.tools.evaluate import CONTROLLERS, DEFAULT_SCENARIOS
    from plow_slip_ros.tools.tuning import STAGES, TUNING_SEEDS
    per_kind: dict[str, int] = {}
    for name in DEFAULT_SCENARIOS:
        kind = get_scenario(name).kind
        per_kind[kind] = per_kind.get(kind, 0) + 1
    out = {}
    for kind, n_sc in per_kind.items():
        for ctl in CONTROLLERS:
            stages = STAGES.get(ctl)
            points = 1 if stages is None else sum(
                math.prod(len(v) for v in st.values()) for st in stages)
            out[(kind, ctl)] = points * n_sc * len(TUNING_SEEDS)
    return out


def main(argv: list[str]) -> int:
    """Measure, compare, print."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--before', type=Path, help='the source tree to compare with (e.g. main)')
    p.add_argument('--no-cli', action='store_true', help='skip plow-slip evaluate --quick')
    p.add_argument('--long', action='store_true', help='also the 300 m runs (tuning estimate)')
    p.add_argument('--reference', action='store_true',
                   help='with --before: also this tree with PLOW_SLIP_SIM_KERNELS=reference')
    p.add_argument('--json', type=Path, help='write every figure here')
    args = p.parse_args(argv)
    trees = ([('before', args.before.resolve(), None)] if args.before else []) + \
        ([('reference', ROOT, 'reference')] if args.reference or not args.before else []) + \
        [('compiled', ROOT, 'compiled')]
    report: dict = {'load_start': _load()}
    print(f'load {_load()} at start', flush=True)
    for label, tree, kernels in trees:
        stdout, wall, cpu = _child([sys.executable, '-c', _RUNS, 'quick'], tree, kernels)
        runs = json.loads(stdout.strip().splitlines()[-1])
        total = sum(r['cpu'] for r in runs.values())
        report[label] = {'tree': str(tree), 'quick_runs': runs, 'quick_cpu': total}
        print(f'{label:9s} 24 quick runs: {total:7.1f} s CPU (load {_load()})', flush=True)
        if args.long:
            stdout, _, _ = _child([sys.executable, '-c', _RUNS, 'long'], tree, kernels)
            runs = json.loads(stdout.strip().splitlines()[-1])
            report[label]['long_runs'] = runs
            counts = tuning_runs()
            estimate = 0.0
            for (kind, ctl), n in counts.items():
                name = 'field_wheeled_furrow' if kind == 'wheeled' else \
                    'field_crawler_offset_plow'
                estimate += n * runs[f'{name}/{ctl}']['cpu']
            report[label]['tuning_runs'] = sum(counts.values())
            report[label]['tuning_cpu_estimate'] = estimate
            print(f'{label:9s} 300 m runs: {sum(r["cpu"] for r in runs.values()):7.1f} s CPU; '
                  f'full tuning {sum(counts.values())} runs, estimate {estimate:7.0f} s CPU '
                  f'(load {_load()})', flush=True)
        if not args.no_cli and kernels != 'reference':
            argv_cli = [sys.executable, '-m', 'plow_slip_ros.cli', 'evaluate', '--quick',
                        '--json']
            stdout, wall, cpu = _child(argv_cli, tree, kernels)
            report[label]['cli_quick'] = {'wall': wall, 'cpu': cpu,
                                          'summary': json.loads(stdout)}
            print(f'{label:9s} plow-slip evaluate --quick: {wall:6.1f} s wall, {cpu:6.1f} s '
                  f'CPU with its workers (load {_load()})', flush=True)
    base = 'before' if args.before else 'reference'
    for label in ('reference', 'compiled'):
        if label == base or label not in report:
            continue
        diff, where = largest_difference(report[base]['quick_runs'], report[label]['quick_runs'])
        ratio = report[base]['quick_cpu'] / report[label]['quick_cpu']
        print(f'{label} vs {base}: quick runs {ratio:.2f}x less CPU; metrics differ by at '
              f'most {diff:.3g} relative ({where})')
        if args.long:
            ratio = report[base]['tuning_cpu_estimate'] / report[label]['tuning_cpu_estimate']
            print(f'{label} vs {base}: full tuning estimate {ratio:.2f}x less CPU')
        if not args.no_cli and 'cli_quick' in report[label] and 'cli_quick' in report[base]:
            a, b = report[base]['cli_quick'], report[label]['cli_quick']
            diff, where = largest_difference(a['summary'], b['summary'])
            print(f'{label} vs {base}: evaluate --quick {a["wall"] / b["wall"]:.2f}x less wall, '
                  f'{a["cpu"] / b["cpu"]:.2f}x less CPU; JSON numbers differ by at most '
                  f'{diff:.3g} relative ({where})')
    report['load_end'] = _load()
    print(f'load {_load()} at the end')
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
