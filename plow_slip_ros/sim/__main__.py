"""Command line: ``python -m plow_slip_ros.sim SCENARIO --out DIR [--duration S] [--seed N]``.

Exit codes: 0 written, 2 bad input (unknown scenario, bad numbers, existing output), 1 other
simulator errors.
"""
from __future__ import annotations

import argparse
import sys

from plow_slip_ros.sim.bag import simulate
from plow_slip_ros.sim.errors import SimError
from plow_slip_ros.sim.scenarios import SCENARIOS, scenario_names


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, write one bag, print a one-line summary; return the exit code."""
    parser = argparse.ArgumentParser(
        prog='python -m plow_slip_ros.sim',
        description='Write a simulated plowing bag (rosbag2, MCAP).')
    parser.add_argument('scenario', nargs='?', help='one of: ' + ', '.join(scenario_names()))
    parser.add_argument('--out', help='bag folder to create (must not exist)')
    parser.add_argument('--duration', type=float, default=60.0, help='simulated time [s]')
    parser.add_argument('--seed', type=int, default=0, help='random seed (>= 0)')
    parser.add_argument('--list', action='store_true', help='list the scenarios and exit')
    args = parser.parse_args(argv)
    if args.list:
        for name, sc in SCENARIOS.items():
            print(f'{name}: {sc.description}')
        return 0
    if args.scenario is None or args.out is None:
        parser.error('SCENARIO and --out are required (or --list)')
    try:
        s = simulate(args.scenario, args.duration, args.seed, args.out)
    except (ValueError, FileExistsError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    except SimError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    print(f'{s.path}: {s.scenario} {s.duration:g} s seed {s.seed}, '
          f'{sum(s.message_counts.values())} messages, {s.bag_bytes / 1e6:.1f} MB, '
          f'{s.wall_time:.1f} s; mean curvature {s.mean_curvature:+.4f} 1/m, '
          f'mean slip {s.mean_longitudinal_slip:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
