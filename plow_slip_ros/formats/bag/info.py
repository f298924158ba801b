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
