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
"""The damage log of a bag read: the messages lost per topic and why, never dropped silently."""
from __future__ import annotations

from typing import Any

from plow_slip_ros.errors import BagError

#: Where the messages of a damaged record whose topic is unknown are counted.
UNKNOWN_TOPIC = '(unknown topic)'


class DamageLog:
    """The damaged records met while reading a bag: messages lost per topic, and why.

    A record is damaged when its chunk does not decompress, has the wrong size or fails its
    CRC; when its opcode is unknown or its length runs past the data; when it is malformed
    or names an unknown channel; when it lies out of log-time order beyond the reorder
    window; and (the replay adds these) when its payload does not decode as its topic's type.
    The messages of a damaged chunk are counted per topic from the chunk's message index,
    else from the summary statistics, else as one record of :data:`UNKNOWN_TOPIC`. With
    ``strict`` the first damage raises :class:`~plow_slip_ros.errors.BagError` instead.
    """

    #: Reasons kept (the count of events goes on).
    MAX_NOTES = 10

    def __init__(self, label: str, strict: bool = False) -> None:
        """An empty log of the bag ``label``."""
        self.label = label
        self.strict = strict
        self.lost: dict[str, int] = {}      # topic -> messages lost
        self.reasons: dict[str, str] = {}   # topic -> the first reason of its losses
        self.notes: list[str] = []          # the first MAX_NOTES reasons
        self.events = 0                     # damaged records met
        self._reason = ''

    def add(self, topic: str | None, count: int, reason: str | None) -> None:
        """``count`` messages of ``topic`` (None: unknown) lost; ``reason`` a new event.

        ``reason`` None adds messages to an event already logged (a damaged chunk's).

        Raises:
            BagError: ``strict`` and this is damage.
        """
        if self.strict:
            raise BagError(self.label, f'damaged: {reason or f"{count} {topic} message(s)"} '
                                       '(--strict)')
        if reason is not None:
            self.events += 1
            self._reason = reason
            if len(self.notes) < self.MAX_NOTES:
                self.notes.append(reason)
        if count > 0:
            key = topic or UNKNOWN_TOPIC
            self.lost[key] = self.lost.get(key, 0) + count
            self.reasons.setdefault(key, self._reason)

    @property
    def total(self) -> int:
        """Messages lost on all topics."""
        return sum(self.lost.values())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{'messages': {topic: n}, 'events': n, 'notes': [...], ...}``."""
        return {'messages': dict(sorted(self.lost.items())), 'events': self.events,
                'notes': list(self.notes), 'reasons': dict(sorted(self.reasons.items()))}
