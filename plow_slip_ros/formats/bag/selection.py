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
"""Which channels of a bag a reader reads: chosen by topic AND type, the bag's schema checked.

A bag may hold several channels on one topic (two recorders, a merged bag), a channel whose
type is not the one a topic's consumer decodes, a definition that differs from the one the
codec decodes, or the outputs of a node recorded beside it (``ros2 bag record -a``). A
consumer of a bag gives the types it expects per topic and the topics it will write itself;
:func:`select_channels` keeps the channels it can read and reports every other one, with the
reason (:class:`SkipReason`), so nothing is decoded as what it is not and nothing is dropped
silently.
"""
from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType
from typing import Any

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.schema import definition_mismatch


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a bag.

    Attributes:
        id: Channel id (MCAP channel id, rosbags connection id).
        topic: Topic name.
        msgtype: Message type (ROS 2 spelling, ``pkg/msg/Name``).
        encoding: Schema encoding (``ros2msg``, ``ros2idl``; '' when the bag has none).
        schema: The message definition the bag brings ('' when none).
        message_count: Messages of the channel the bag's index counts (None: unknown).
    """

    id: int
    topic: str
    msgtype: str
    encoding: str
    schema: str
    message_count: int | None = None

    def label(self) -> str:
        """``channel 3 (/topic, pkg/msg/Type)`` for messages."""
        return f'channel {self.id} ({self.topic}, {self.msgtype})'


class SkipReason(Enum):
    """Why a channel is not read."""

    WRONG_TYPE = 'another type than its topic is read as'
    SCHEMA_MISMATCH = 'a definition other than the one decoded'
    NODE_OUTPUT = 'an output of the node, already in the bag'


@dataclass(frozen=True)
class SkippedChannel:
    """A channel left out, and why (:attr:`detail`: the specifics, one phrase)."""

    channel: ChannelInfo
    reason: SkipReason
    detail: str

    def line(self) -> str:
        """One line saying which channel, why, and how many messages that leaves out."""
        ch = self.channel
        n = f'{ch.message_count} message(s)' if ch.message_count is not None else \
            'its messages'
        return f'{ch.label()} skipped, {n}: {self.detail}'


@dataclass(frozen=True)
class ChannelSelection:
    """The channels to read and those left out.

    Attributes:
        channels: Ids of the channels to read.
        topics: Topic -> message type of the channels read (the first channel's type when a
            topic has several of different types, which only a topic nobody decodes may).
        skipped: The channels left out, in id order.
    """

    channels: frozenset[int]
    topics: Mapping[str, str]
    skipped: tuple[SkippedChannel, ...]

    def warnings(self) -> tuple[str, ...]:
        """One line per channel skipped for its type or schema; one for the node's outputs."""
        lines = [s.line() for s in self.skipped if s.reason is not SkipReason.NODE_OUTPUT]
        outputs = sorted({s.channel.topic for s in self.skipped
                          if s.reason is SkipReason.NODE_OUTPUT})
        if outputs:
            names = ', '.join(outputs[:4]) + (f' and {len(outputs) - 4} more'
                                              if len(outputs) > 4 else '')
            lines.append(f"{len(outputs)} topic(s) of the node's outputs already in the bag "
                         f'left out ({names}): the output holds the replay\'s own')
        return tuple(lines)

    def require(self, label: str, topics: Iterable[str], why: str) -> None:
        """Check that every one of ``topics`` has a channel to read.

        Raises:
            BagError: One line naming the missing topics (``why`` they are needed) and the
                channels of theirs that were skipped.
        """
        missing = [t for t in topics if t not in self.topics]
        if not missing:
            return
        notes = ''.join(f'; {s.line()}' for s in self.skipped if s.channel.topic in missing)
        raise BagError(label, f'missing topic(s) {", ".join(missing)} ({why}){notes}')


def select_channels(channels: Iterable[ChannelInfo], expected: Mapping[str, str], store: Any,
                    *, output_topics: Collection[str] = (),
                    output_prefixes: tuple[str, ...] = ()) -> ChannelSelection:
    """The channels a consumer can read, and those it must not.

    Args:
        channels: The bag's channels.
        expected: Topic -> the message type the consumer decodes it as. A channel of such a
            topic is read only when its type is that one (:attr:`SkipReason.WRONG_TYPE`) and
            its definition matches ``store``'s (:func:`definition_mismatch`,
            :attr:`SkipReason.SCHEMA_MISMATCH`); other topics are read whatever their type.
        store: The typestore whose definitions the consumer decodes.
        output_topics: Topics the consumer writes itself: a channel on one of them, or on a
            topic starting with one of ``output_prefixes``, is :attr:`SkipReason.NODE_OUTPUT`.
        output_prefixes: See ``output_topics``.
    """
    read: list[int] = []
    topics: dict[str, str] = {}
    skipped: list[SkippedChannel] = []
    checked: dict[tuple[str, str, str], str | None] = {}
    for ch in sorted(channels, key=lambda c: c.id):
        if ch.topic in output_topics or (output_prefixes and ch.topic.startswith(
                output_prefixes)):
            skipped.append(SkippedChannel(ch, SkipReason.NODE_OUTPUT,
                                          f'{ch.topic} is written by the replay'))
            continue
        want = expected.get(ch.topic)
        if want is not None:
            if ch.msgtype != want:
                skipped.append(SkippedChannel(ch, SkipReason.WRONG_TYPE,
                                              f'{ch.topic} is read as {want}'))
                continue
            key = (ch.msgtype, ch.encoding, ch.schema)
            if key not in checked:
                checked[key] = definition_mismatch(store, ch.msgtype, ch.encoding, ch.schema)
            if checked[key] is not None:
                skipped.append(SkippedChannel(
                    ch, SkipReason.SCHEMA_MISMATCH,
                    f"the bag's schema is not the {want} decoded ({checked[key]})"))
                continue
        read.append(ch.id)
        topics.setdefault(ch.topic, ch.msgtype)
    return ChannelSelection(frozenset(read), MappingProxyType(topics), tuple(skipped))
