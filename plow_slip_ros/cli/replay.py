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
"""``plow-slip replay``: the command layer over :func:`plow_slip_ros.tools.replay.replay`.

Exit 0 with the summary (a truncated or damaged bag: its readable part, one warning line per
damaged topic and per input topic of which nothing was accepted on stderr; ``--json`` has
the counts under ``damaged``); 2 with one line for a bag that cannot be replayed, or with
``--strict`` for any damage; 130/143/129 on SIGINT/SIGTERM/SIGHUP. Nothing is left at the
output on any failure.
"""
from __future__ import annotations

import argparse
import math
import sys

from plow_slip_ros.cli.common import EXIT_OK, Command, add_overrides, parse_overrides, user_path
from plow_slip_ros.cli.signals import terminate_as_interrupt
from plow_slip_ros.errors import InputError


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay a bag through the node's processing into an output bag."""
    with terminate_as_interrupt():
        return _replay(args)


def _replay(args: argparse.Namespace) -> int:
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_node_config, preset_for_bag
    from plow_slip_ros.tools.replay import Series, replay
    if not (math.isfinite(args.max_output_factor) and args.max_output_factor > 0):
        raise InputError(f'--max-output-factor must be > 0, got {args.max_output_factor:g}')
    config = args.config or preset_for_bag(args.bag)
    path = preset_path(config)
    params, settings = load_node_config(path, parse_overrides(args.set))
    series = Series()
    with user_path('-o', args.output):
        summary = replay(args.bag, args.output, params, settings, series=series,
                         strict=args.strict, max_output_factor=args.max_output_factor,
                         compression=args.compression, outputs_only=args.outputs_only)
    if args.report:
        from pathlib import Path

        from plow_slip_ros.tools import plots
        name = Path(str(args.bag).rstrip('/')).name
        preset = config if args.config is None else Path(str(config)).name
        control = 'steering_angle' if params.tractor.kind == 'wheeled' else \
            'track_speed_ratio'
        with user_path('--report', args.report):
            plots.save(plots.replay_report(
                series, f'replay of {name}: {params.tractor.kind} tractor, preset {preset}',
                control=control, events=bag_events(args.bag, series)), args.report)
    if summary.truncated:
        print(f'plow-slip: warning: {args.bag} is truncated ({summary.truncation_note}); '
              f'replayed the readable part: {summary.messages} messages', file=sys.stderr)
    for line in summary.warnings:
        print(f'plow-slip: warning: {args.bag}: {line}', file=sys.stderr)
    if args.json:
        out = summary.as_dict()
        out['config'] = str(path)
        out['real_time_factor'] = summary.duration / summary.wall_time \
            if summary.wall_time > 0 else None
        print(dumps(out))
    else:
        err = summary.curvature_rms_error
        print(f'replayed {summary.messages} messages, {summary.duration:.1f} s of bag in '
              f'{summary.wall_time:.2f} s: {summary.cycles} cycles ({summary.valid_cycles} '
              f'valid) -> {args.output}')
        if err is not None:
            print(f'curvature RMS error against truth {err:.5f} 1/m (true curvature RMS '
                  f'{summary.truth_curvature_rms:.5f} 1/m)')
        if args.report:
            print(f'report {args.report}')
    return EXIT_OK


#: Bag metadata key of the simulated scenario's name (written by the simulator).
SCENARIO_KEY = 'plow_slip_ros.sim.scenario'


def bag_events(bag: str, series) -> dict[str, float]:
    """The soil changes and draft steps of a simulated bag: label -> bag time [s].

    A bag written by ``plow-slip simulate`` names its scenario in its metadata; the
    scenario's soil changes and depth changes are at an ``odom`` x [m]; the time is the
    first odometry sample at or past that x. A bag without a scenario (a field recording)
    has none (its soil changes are unknown).
    """
    from plow_slip_ros.formats.bag import BagReader
    from plow_slip_ros.sim import get_scenario
    meta = BagReader(bag).metadata or {}
    custom = meta.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    try:
        sc = get_scenario(str(custom.get(SCENARIO_KEY)))
    except ValueError:
        return {}
    marks = [(c.x_start, 'soil change') for strip in (sc.soils.left, sc.soils.right)
             for c in strip.changes]
    marks += [(c.x_start, 'draft step') for c in getattr(sc.plow, 'depth_changes', ())]
    out: dict[str, float] = {}
    x = series.odom_x
    for x_start, what in sorted(marks):
        i = next((i for i, v in enumerate(x) if v >= x_start), None)
        if i is not None:
            out[f'{what} (x = {x_start:g} m)'] = float(series.odom_t[i])
    return out


def _replay_arguments(p: argparse.ArgumentParser) -> None:
    from plow_slip_ros.formats.bag import COMPRESSIONS
    from plow_slip_ros.tools.replay import MAX_OUTPUT_FACTOR, OUTPUT_ALLOWANCE_BYTES
    p.add_argument('bag', metavar='BAG',
                   help='rosbag2 folder (MCAP, sqlite3), .mcap or ROS 1 .bag')
    p.add_argument('-o', '--output', required=True, help='output bag folder (must not exist)')
    p.add_argument('--config', metavar='F', help='parameter file or preset (default: the '
                   "bag's tractor kind from its metadata, else wheeled)")
    add_overrides(p, 'override a model or node parameter, e.g. --set adaptation.enabled=false')
    p.add_argument('--report', metavar='FILE.png', help='write a PNG report')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.add_argument('--strict', action='store_true',
                   help='refuse a damaged or truncated bag (default: skip and count the '
                        'damaged records, replay the rest)')
    p.add_argument('--max-output-factor', type=float, default=MAX_OUTPUT_FACTOR, metavar='F',
                   help='refuse to write more than F times the input bag (uncompressed) + '
                        f'{OUTPUT_ALLOWANCE_BYTES / 1e6:g} MB [{MAX_OUTPUT_FACTOR:g}]')
    p.add_argument('--outputs-only', action='store_true',
                   help="leave the bag's own topics out of the output (only the node's)")
    p.add_argument('--compression', choices=COMPRESSIONS, default='zstd',
                   help='MCAP chunk compression of the output [zstd]')


REPLAY = Command(
    'replay', 'replay a field bag through the node processing', _replay_arguments, cmd_replay,
    description="Feed a bag (rosbag2 MCAP or sqlite3, bare .mcap, ROS 1 .bag) through the "
                "node's processing on the bag's clock; write the inputs (unless "
                "--outputs-only) and every node output into a new bag with compressed MCAP "
                "chunks.")
