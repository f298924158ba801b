"""Batch replay throughput on a simulated fleet: 1 against 2 Dask workers.

A fleet of ``--bags`` simulated bags of ``--duration`` s (default 20 x 300 s): two tractors
(the wheeled_furrow and crawler_offset_plow scenarios) on two fields (the scenario's soils, and
a field whose furrow-side rolling resistance is 0.03 higher), seeds 1, 2, ... The bags are
simulated once into ``--dir`` (kept for reruns). Then ``plow_slip_ros.tools.batch.run_batch``
replays them all (no output bags) on a local cluster of 1 and of 2 workers; printed: wall times,
the speed-up, and hours of field data per hour of compute.

    .venv/bin/python bench/fleet.py                      # the full fleet
    .venv/bin/python bench/fleet.py --bags 4 --duration 30
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path


def _make(args: tuple[str, int, float, str]) -> str:
    from plow_slip_ros.sim import get_scenario, simulate
    from plow_slip_ros.sim.soil import FieldSoils, SoilStrip
    name, field, duration, out = args
    sc = get_scenario(name)
    if field == 1:   # the second field: a softer furrow side
        right = sc.soils.right.base
        soils = FieldSoils(sc.soils.left, SoilStrip(replace(
            right, rolling_resistance=right.rolling_resistance + 0.03)))
        sc = replace(sc, soils=soils)
    if not Path(out).exists():
        simulate(sc, duration, int(Path(out).name.split('_')[-1]), out)
    return out


def fleet(n: int, duration: float, where: Path) -> list[str]:
    """Simulate (or reuse) the fleet's bags; their paths."""
    jobs = []
    for i in range(n):
        name = ('wheeled_furrow', 'crawler_offset_plow')[i % 2]
        field = (i // 2) % 2
        jobs.append((name, field, duration,
                     str(where / f'{name}_field{field}_{duration:g}s_{i + 1}')))
    with ProcessPoolExecutor(2) as pool:
        return list(pool.map(_make, jobs))


def main() -> None:
    """Run the benchmark and print its figures."""
    from plow_slip_ros.tools.batch import run_batch
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--bags', type=int, default=20)
    ap.add_argument('--duration', type=float, default=300.0, help='[s] per bag')
    ap.add_argument('--dir', default='/tmp/plow_slip_fleet', help='where the bags are kept')
    args = ap.parse_args()
    where = Path(args.dir)
    where.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    bags = fleet(args.bags, args.duration, where)
    print(f'{len(bags)} bags of {args.duration:g} s ready in {time.perf_counter() - t:.0f} s')
    hours = len(bags) * args.duration / 3600.0
    walls = {}
    for workers in (1, 2):
        out = Path(tempfile.mkdtemp(prefix='fleet-batch-'))
        try:
            report = run_batch(bags, out, workers=workers, write_bags=False, progress=False)
        finally:
            shutil.rmtree(out, ignore_errors=True)
        assert report.errors == 0, report.rows
        walls[workers] = report.wall_time
        print(f'{workers} worker(s): {report.wall_time:.1f} s wall for {hours:.2f} h of field '
              f'data: {hours / (report.wall_time / 3600.0):.0f} h of data per hour of compute')
    print(f'speed-up 2 workers / 1 worker: {walls[1] / walls[2]:.2f}x (target >= 1.7x)')


if __name__ == '__main__':
    main()
