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
"""``plow-slip batch``: the command layer over :func:`plow_slip_ros.tools.batch.run_batch`."""
from __future__ import annotations

import argparse
import sys

from plow_slip_ros.cli.common import (
    EXIT_BAD_INPUT, EXIT_OK, Command, add_overrides, parse_overrides)


def cmd_batch(args: argparse.Namespace) -> int:
    """Replay many bags on a Dask cluster into one summary table; exit 2 if any bag failed."""
    from plow_slip_ros.tools.batch import SEGMENTS_FILE, SUMMARY_FILE, run_batch
    report = run_batch(args.bags, args.output, config=args.config,
                       overrides=parse_overrides(args.set), workers=args.workers,
                       scheduler=args.scheduler, write_bags=not args.no_bags)
    print(f'{report.bags} bags ({report.ran} replayed, {report.skipped} already done, '
          f'{report.errors} errors) in {report.wall_time:.1f} s -> '
          f'{report.outdir / SUMMARY_FILE}, {report.outdir / SEGMENTS_FILE}')
    for row in report.rows:
        if row['status'] != 'ok':
            print(f"{row['status']}: {row['bag']}: {row['error']}")
        elif row.get('worker_deaths'):
            print(f"note: {row['bag']}: a worker process died on it; it ran again")
    if report.errors:
        again = f', {report.failed} to retry on the next run' if report.failed else ''
        print(f'plow-slip: error: {report.errors} of {report.bags} bags failed{again}',
              file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def _batch_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bags', nargs='+', metavar='BAG_OR_DIR',
                   help='rosbag2 folders, .mcap or ROS 1 .bag files, or folders to '
                        'search for them')
    p.add_argument('-o', '--output', required=True, metavar='OUTDIR',
                   help='output folder: summary.parquet, segments.parquet, results/, bags/')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--workers', type=int, metavar='N',
                   help='worker processes of a local Dask cluster (default: the CPU count)')
    g.add_argument('--scheduler', metavar='ADDRESS',
                   help='an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (the workers '
                        'must see the bags and OUTDIR under the same paths)')
    p.add_argument('--no-bags', action='store_true', help='write no output bags')
    p.add_argument('--config', metavar='F', help="parameter file or preset for every bag "
                   "(default: each bag's tractor kind from its metadata, else wheeled)")
    add_overrides(p, 'override a model or node parameter, e.g. --set adaptation.enabled=false')


BATCH = Command(
    'batch', 'replay many bags on a Dask cluster into one summary table', _batch_arguments,
    cmd_batch,
    description='Replay every bag (a folder argument: the bags below it) as one task on a '
                'Dask distributed cluster; write OUTDIR/summary.parquet (one row per bag, '
                "status 'ok', 'error' or 'failed') and OUTDIR/segments.parquet (every 10 s). A "
                "rerun skips the bags whose results are complete; 'failed' bags (an OS error, "
                'a worker process that died twice) are tried again. Exit 2 when any bag '
                'failed. One batch at a time per OUTDIR.')
