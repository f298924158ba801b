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
"""Bag commands of ``plow-slip``: ``simulate`` (write a simulated bag) and ``play`` (replay one).

``simulate`` is the simulator's one command line. Exit codes: 0 done (``play``: also on
Ctrl-C, SIGTERM or SIGHUP), 2 bad input (one line on stderr, no traceback, no partial output);
``simulate``: 130 / 143 / 129 on SIGINT / SIGTERM / SIGHUP, nothing left behind
(:mod:`plow_slip_ros.cli.signals`).
"""
from __future__ import annotations

import argparse
import math
import re
import sys

from plow_slip_ros.cli.common import EXIT_OK, Command, user_path
from plow_slip_ros.cli.signals import terminate_as_interrupt
from plow_slip_ros.errors import InputError

#: Longest line of ``simulate --list`` [characters].
_LIST_WIDTH = 150
#: Default seed of ``simulate`` (the shipped bags use it, see bags/manifest.json).
DEFAULT_SEED = 1


def _summary_line(description: str, width: int) -> str:
    """The first sentence of a description without its parentheses, cut to ``width``."""
    text = ' '.join(description.split())
    while True:
        shorter = re.sub(r'\s*\([^()]*\)', '', text)
        if shorter == text:
            break
        text = shorter
    sentence, sep, _ = text.partition('. ')
    sentence = sentence + ('.' if sep else '')
    if len(sentence) <= width:
        return sentence
    cut = sentence[:width - 3].rsplit(' ', 1)[0]
    return cut.rstrip(',;:(') + '...'


# -- simulate ---------------------------------------------------------------------------------
def cmd_simulate(args: argparse.Namespace) -> int:
    """Write a simulated bag (``--list``: print the scenarios)."""
    from plow_slip_ros.sim import SCENARIOS, get_scenario, simulate
    if args.list:
        width = max(len(n) for n in SCENARIOS)
        for name, sc in SCENARIOS.items():
            line = _summary_line(sc.description, _LIST_WIDTH - width - 2)
            print(f'{name:<{width}}  {line}')
        return EXIT_OK
    if args.scenario is None or args.out is None:
        raise InputError('give --scenario NAME and -o BAG (or --list)')
    if not (math.isfinite(args.duration) and args.duration > 0.0):
        raise InputError(f'--duration must be > 0 s, got {args.duration:g}')
    if args.seed < 0:
        raise InputError(f'--seed must be >= 0, got {args.seed}')
    scenario = get_scenario(args.scenario)
    with terminate_as_interrupt(), user_path('-o', args.out):
        s = simulate(scenario, args.duration, args.seed, args.out,
                     compress=not args.no_compress)
    print(f'{s.path}: {s.scenario} {s.duration:g} s seed {s.seed}, '
          f'{sum(s.message_counts.values())} messages, {s.bag_bytes / 1e6:.2f} MB; '
          f'mean curvature {s.mean_curvature:+.4f} 1/m, mean slip '
          f'{s.mean_longitudinal_slip:.3f}')
    return EXIT_OK


def _simulate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--scenario', metavar='NAME', help='scenario name (see --list)')
    p.add_argument('--duration', type=float, default=60.0, metavar='S',
                   help='simulated time [s] (default 60)')
    p.add_argument('--seed', type=int, default=DEFAULT_SEED, metavar='N',
                   help=f'random seed >= 0 (default {DEFAULT_SEED})')
    p.add_argument('-o', '--out', metavar='BAG', help='bag folder to create (must not exist)')
    p.add_argument('--no-compress', action='store_true',
                   help='do not zstd-compress the MCAP chunks')
    p.add_argument('--list', action='store_true', help='list the scenarios and exit')


# -- play -------------------------------------------------------------------------------------
def _play(args: argparse.Namespace) -> int:
    """Play the bag over DDS (:func:`plow_slip_ros.ros.player.play_bag`), reporting on stdout."""
    from plow_slip_ros.formats.bag import BagReader
    from plow_slip_ros.ros.player import play_bag
    reader = BagReader(args.bag)            # BagError before any DDS set-up
    if reader.info.truncated:
        print(f'plow-slip play: warning: {reader.info.truncation_note}; playing what can be '
              'read', file=sys.stderr)

    def report(line: str, warning: bool = False) -> None:
        print(line, file=sys.stderr if warning else sys.stdout, flush=True)

    play_bag(reader, label=str(args.bag), rate=args.rate, clock=args.clock, topics=args.topics,
             loop=args.loop, wait_for_subscribers=args.wait_for_subscribers, report=report)
    return EXIT_OK


def cmd_play(args: argparse.Namespace) -> int:
    """Publish a bag's messages over DDS in log-time order (exit 0 at the end or on a signal)."""
    if not (math.isfinite(args.rate) and args.rate >= 0.0):
        raise InputError(f'--rate must be > 0 (0: as fast as possible), got {args.rate:g}')
    if not (math.isfinite(args.wait_for_subscribers) and args.wait_for_subscribers >= 0):
        raise InputError('--wait-for-subscribers must be >= 0 s')
    try:
        with terminate_as_interrupt():
            return _play(args)
    except KeyboardInterrupt:
        return EXIT_OK


def _play_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', metavar='BAG',
                   help='rosbag2 folder (MCAP, sqlite3), .mcap or ROS 1 .bag')
    p.add_argument('--rate', type=float, default=1.0, metavar='R',
                   help='speed factor (default 1; 0: as fast as possible)')
    p.add_argument('--clock', action='store_true',
                   help='also publish /clock with the log time (for use_sim_time)')
    p.add_argument('--topics', nargs='+', metavar='T', help='play only these topics')
    p.add_argument('--loop', action='store_true', help='start again at the end of the bag')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds for a subscriber on every topic (default 0)')


SIMULATE = Command(
    'simulate', 'write a simulated field bag (rosbag2 MCAP folder)', _simulate_arguments,
    cmd_simulate, description='Simulate a scenario and write a rosbag2 MCAP bag folder (never '
                              'overwrites; nothing is left behind on failure).')
PLAY = Command(
    'play', 'publish a bag over DDS (like ros2 bag play)', _play_arguments, cmd_play,
    description='Publish the messages of a rosbag2 MCAP bag on their recorded topics and '
                'types (reliable, depth 10), paced by log time / rate. Exit 0 at the end or '
                'on Ctrl-C.')
