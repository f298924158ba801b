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
"""``plow-slip node``: the ROS 2 node (``slip_node``); what follows ``node`` goes to ROS."""
from __future__ import annotations

import argparse

from plow_slip_ros.cli.common import EXIT_OK, Command


def cmd_node(args: argparse.Namespace) -> int:
    """Run the ROS 2 node (arguments after ``node`` go to ROS, e.g. --ros-args ...)."""
    from plow_slip_ros.ros.node import main as node_main
    return node_main(['slip_node', *args.ros_args]) or EXIT_OK


def _node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('ros_args', nargs=argparse.REMAINDER)


NODE = Command('node', 'run the ROS 2 node (slip_node)', _node_arguments, cmd_node)
