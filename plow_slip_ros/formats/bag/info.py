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
"""What a bag reader yields: the bag's summary (:class:`BagInfo`) and its messages."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from plow_slip_ros.formats.bag.selection import ChannelInfo


class RawMessage(NamedTuple):
    """One message as stored: topic, type, log time [ns] and the CDR bytes.

    A named tuple (a record made per message: a tuple is built in one call, a frozen
    dataclass sets its fields one by one).
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds."""

    path: Path
    mcap_path: Path
    topics: dict[str, str]                        # topic -> message type
    schemas: dict[str, tuple[str, str]]           # message type -> (encoding, text)
    message_count: int | None
    truncated: bool = False
    truncation_note: str = ''
    qos: dict[str, str] = field(default_factory=dict)
    channels: tuple[ChannelInfo, ...] = ()        # every channel, in id order
