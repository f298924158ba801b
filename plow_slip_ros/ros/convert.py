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
"""rclpy's side of the messages: the message classes by type name, and Time stamps.

The inputs arrive as CDR bytes (raw subscriptions) and are decoded by the ROS-free
:mod:`plow_slip_ros.pipeline.decoders`, as in the bag replay; the outputs are published as
the CDR bytes of :data:`plow_slip_ros.pipeline.outputs.OUTPUTS` (no rclpy message is built
for them). rclpy still needs each topic's message class (its type support).
"""
from __future__ import annotations

import importlib
from typing import Any

from builtin_interfaces.msg import Time

from plow_slip_ros.errors import InputError
from plow_slip_ros.formats.cdr import NS

__all__ = ['message_class', 'to_time']


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name such as ``'geometry_msgs/msg/WrenchStamped'``.

    Raises:
        InputError: The name is malformed or the type is not importable.
    """
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise InputError(f'malformed message type name {msgtype!r}')
    package, kind, name = parts
    try:
        module = importlib.import_module(f'{package}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise InputError(f'message type {msgtype} is not importable in rclpy') from err


def to_time(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS)
    return Time(sec=sec, nanosec=nanosec)
