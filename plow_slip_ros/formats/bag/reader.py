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
"""Reading a bag: the channels, then the messages in log-time order (MCAP, sqlite3, ROS 1).

Reading takes the summary from the ``mcap`` container reader, reads the records itself in file
order (:class:`~plow_slip_ros.formats.bag.scanner.RecordScanner`: chunks decompressed and
CRC-checked) and deserialises with rosbags and the ROS 2 Jazzy typestore (types a bag brings
in its schemas are registered from them). A bag is a rosbag2 folder (``metadata.yaml``,
checked by :func:`~plow_slip_ros.formats.bag.metadata.load_metadata`, + one ``*.mcap``) or a
bare ``.mcap`` file. A truncated MCAP (no summary, or cut inside a record) is read up to the
cut and reported as truncated. Damaged records (see
:class:`~plow_slip_ros.formats.bag.damage.DamageLog`) are skipped and counted per topic, never
dropped silently; ``strict`` makes them (and a truncation) an error.

A rosbag2 folder of the sqlite3 storage (``.db3``) and a ROS 1 ``.bag`` file are read through
rosbags (:class:`~plow_slip_ros.formats.bag.rosbags_source.RosbagsSource`) into the same
stream: topic, log time and the CDR bytes of the ROS 2 message.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Collection, Iterable, Iterator, Mapping

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.damage import DamageLog
from plow_slip_ros.formats.bag.info import BagInfo, RawMessage
from plow_slip_ros.formats.bag.metadata import load_metadata
from plow_slip_ros.formats.bag.records import FOOTER, MAGIC, Opcode
from plow_slip_ros.formats.bag.rosbags_source import RosbagsSource
from plow_slip_ros.formats.bag.scanner import CHUNK_MAX_BYTES, RecordScanner
from plow_slip_ros.formats.bag.schema import jazzy_typestore
from plow_slip_ros.formats.bag.selection import ChannelInfo, ChannelSelection, select_channels

#: The bag files read bare (without a rosbag2 folder): MCAP and ROS 1.
BAG_FILE_SUFFIXES = ('.mcap', '.bag')


class BagReader:
    """A rosbag2 folder (MCAP or sqlite3), a bare ``.mcap`` or a ROS 1 ``.bag``, in log-time order.

    The records are read in file order (chunks decompressed and CRC-checked, their message
    indexes and the summary's statistics checked against what was read); damaged records
    are skipped and logged in :attr:`damage` (see :class:`DamageLog`), or raise a
    :class:`~plow_slip_ros.errors.BagError` with ``strict``, which refuses a truncated file
    as well. A chunk is decompressed only up to the size it declares and only when that is
    at most ``max_chunk_bytes`` (:data:`~plow_slip_ros.formats.bag.scanner.CHUNK_MAX_BYTES`);
    a larger one is damage, refused before it is expanded.
    """

    def __init__(self, path: str | os.PathLike[str], *, strict: bool = False,
                 max_chunk_bytes: int = CHUNK_MAX_BYTES) -> None:
        """Check the path; raise BagError with a one-line reason for anything unreadable."""
        p = Path(path)
        if not p.exists():
            raise BagError(str(p), 'no such file or folder')
        metadata, storage, files = _locate(p)
        self.path = p
        self.metadata = metadata    # the checked metadata.yaml (None for a bare file)
        self.strict = strict
        self.max_chunk_bytes = max_chunk_bytes
        self.damage = DamageLog(str(p), strict)     # of the last raw_messages() read
        self._summary: Any = None
        self._data_end = 0
        self._foreign: RosbagsSource | None = None
        if storage == 'mcap':
            self.mcap_path = files[0]       # the storage file (for every storage)
            self.info = self._scan()
        else:
            self._foreign = RosbagsSource(p, storage, files, max_chunk_bytes=max_chunk_bytes)
            self.mcap_path = self._foreign.file_path
            self.info = self._foreign.info
        if strict and self.info.truncated:
            raise BagError(str(p), f'truncated ({self.info.truncation_note}) (--strict)')

    def _open(self):
        try:
            return open(self.mcap_path, 'rb')
        except OSError as err:
            raise BagError(str(self.path), err.strerror or str(err)) from err

    def _scan(self) -> BagInfo:
        """Read the summary (or stream the records when there is none)."""
        from mcap.reader import make_reader
        with self._open() as f:
            if f.read(8) != MAGIC:
                raise BagError(str(self.path), 'not an MCAP file (bad magic)')
            size = os.fstat(f.fileno()).st_size
            f.seek(0)
            try:
                summary = make_reader(f).get_summary()
            except Exception:  # noqa: BLE001 - any failure here means: no usable summary
                summary = None
            end = 0
            if size >= 8 + FOOTER.size + 8:
                f.seek(size - 8 - FOOTER.size)
                tail = f.read(FOOTER.size + 8)
                op, length, start, _, _ = FOOTER.unpack_from(tail)
                if op == Opcode.FOOTER and length == 20 and tail[-8:] == MAGIC and \
                        8 <= start <= size:
                    end = start
        if summary is not None and summary.channels and end:
            self._summary = summary
            self._data_end = end
            topics, schemas, channels = {}, {}, []
            stats = summary.statistics
            counts = stats.channel_message_counts if stats is not None else {}
            for cid, ch in sorted(summary.channels.items()):
                sc = summary.schemas.get(ch.schema_id)
                if sc is None:
                    continue
                text = sc.data.decode('utf-8', 'replace')
                topics[ch.topic] = sc.name
                schemas[sc.name] = (sc.encoding, text)
                channels.append(ChannelInfo(cid, ch.topic, sc.name, sc.encoding, text,
                                            counts.get(cid)))
            count = stats.message_count if stats is not None else None
            return BagInfo(self.path, self.mcap_path, topics, schemas, count,
                           channels=tuple(channels))
        # no summary: stream what can be read
        self._data_end = size
        return self._stream_scan()

    def _stream_scan(self) -> BagInfo:
        count = 0
        with self._open() as f:
            scan = RecordScanner(f, self._data_end, DamageLog(str(self.path)), None,
                                 max_chunk_bytes=self.max_chunk_bytes)
            for _ in scan.messages():
                count += 1
        topics: dict[str, str] = {}
        schemas: dict[str, tuple[str, str]] = {}
        channels = []
        for cid, (topic, schema_id) in sorted(scan.channels.items()):
            if schema_id in scan.schemas:
                name, enc, text = scan.schemas[schema_id]
                topics[topic] = name
                schemas[name] = (enc, text)
                channels.append(ChannelInfo(cid, topic, name, enc, text,
                                            scan.delivered.get(cid, 0)))
        if not topics:
            raise BagError(str(self.path), 'MCAP file is corrupt or empty (no readable '
                                           'channels)')
        note = f'truncated after {count} messages ({scan.cut})' if scan.cut else \
            'no summary section'
        return BagInfo(self.path, self.mcap_path, topics, schemas, count, truncated=True,
                       truncation_note=note, channels=tuple(channels))

    def select_channels(self, expected: Mapping[str, str], *,
                        output_topics: Collection[str] = (),
                        output_prefixes: tuple[str, ...] = ()) -> ChannelSelection:
        """The channels to read as ``expected`` types, the rest reported.

        :func:`~plow_slip_ros.formats.bag.selection.select_channels` on this bag's channels
        and the ROS 2 Jazzy definitions (the ones the codecs decode); give the result's
        ``channels`` to :meth:`raw_messages`.
        """
        return select_channels(self.info.channels, expected, jazzy_typestore(),
                               output_topics=output_topics, output_prefixes=output_prefixes)

    @property
    def data_bytes(self) -> int:
        """Bytes of the bag's records: the chunks' uncompressed sizes, at least the file's.

        A chunk over ``max_chunk_bytes`` is not read, so its declared size does not count.
        """
        if self._foreign is not None:
            return self._foreign.data_bytes
        size = self.mcap_path.stat().st_size
        if self._summary is not None:
            size = max(size, sum(ci.uncompressed_size for ci in self._summary.chunk_indexes
                                 if ci.uncompressed_size <= self.max_chunk_bytes))
        return size

    REORDER_WINDOW = 4096   # messages held back to put a slightly unordered file in order

    def raw_messages(self, topics: Iterable[str] | None = None, *,
                     damage: DamageLog | None = None,
                     channels: Collection[int] | None = None) -> Iterator[RawMessage]:
        """Messages of ``topics`` (all when None) in log-time order; damage into ``damage``.

        ``channels``: only these channel ids (:meth:`select_channels`), None: all.

        File-order reading with a bounded reorder window (log-time order out): recorders
        write in arrival order, so messages are at most slightly out of log-time order; a
        message displaced by more than the window is a damaged record, not silently
        misplaced. ``damage`` (default: a new log) becomes :attr:`damage`; the summary's
        statistics are checked against what was read at the end of the iteration.
        """
        from bisect import bisect_right
        from collections import deque
        wanted = set(topics) if topics is not None else None
        self.damage = damage = damage if damage is not None else \
            DamageLog(str(self.path), self.strict)
        if self._foreign is not None:
            yield from self._foreign.messages(damage, channels, wanted)
            return
        # the window, sorted by (log time, arrival): a message goes after those of its time
        # or earlier, so the leftmost is the one a heap of (log time, arrival) would pop
        times: deque[int] = deque()
        window: deque[RawMessage] = deque()
        size = self.REORDER_WINDOW
        last = -1
        routes: dict[int, tuple[str, str] | None] = {}     # channel id -> (topic, type)

        def route(scan: RecordScanner, cid: int) -> tuple[str, str] | None:
            """(topic, type) of a channel read, None for one left out."""
            if channels is not None and cid not in channels:
                routes[cid] = None
                return None
            topic, msgtype = scan.channel(cid)
            if wanted is not None and topic not in wanted:
                routes[cid] = None
                return None
            if msgtype:                     # a schema read later would name the type
                routes[cid] = (topic, msgtype)
            return topic, msgtype

        def out_of_order(item: RawMessage) -> None:
            damage.add(item.topic, 1, f'a {item.topic} message is out of log-time order '
                                      f'beyond the reorder window ({self.REORDER_WINDOW} '
                                      'messages)')

        with self._open() as f:
            scan = RecordScanner(f, self._data_end, damage, self._summary,
                                 max_chunk_bytes=self.max_chunk_bytes)
            for batch in scan.batches():
                for (channel_id, log_time), data in batch:
                    where = routes.get(channel_id, False)
                    if where is False:
                        where = route(scan, channel_id)
                    if where is None:
                        continue
                    msg = RawMessage(where[0], where[1], log_time, data)
                    if not times or log_time >= times[-1]:
                        times.append(log_time)
                        window.append(msg)
                    else:
                        i = bisect_right(times, log_time)
                        times.insert(i, log_time)
                        window.insert(i, msg)
                    if len(window) > size:
                        t = times.popleft()
                        item = window.popleft()
                        if t < last:
                            out_of_order(item)
                        else:
                            last = t
                            yield item
            scan.finish()
        while window:
            t = times.popleft()
            item = window.popleft()
            if t < last:
                out_of_order(item)
            else:
                last = t
                yield item

    def deserializer(self):
        """A callable (data, msgtype) -> message using a typestore with the bag's types."""
        store = jazzy_typestore()
        from rosbags.typesys import get_types_from_msg
        extra: dict[str, Any] = {}
        for name, (enc, text) in self.info.schemas.items():
            if name not in store.types and enc == 'ros2msg':
                try:
                    extra.update(get_types_from_msg(text.split('\n====')[0], name))
                except Exception:  # noqa: BLE001 - an unparsable foreign type stays unknown
                    pass
        if extra:
            try:
                store.register(extra)
            except Exception:  # noqa: BLE001
                pass
        known = set(store.types)

        def deserialize(data: bytes, msgtype: str):
            if msgtype not in known:
                raise BagError(str(self.path), f'unknown message type {msgtype}')
            try:
                return store.deserialize_cdr(data, msgtype)
            except Exception as err:  # noqa: BLE001
                raise BagError(str(self.path), f'cannot decode a {msgtype} message '
                                               f'({type(err).__name__})') from err
        return deserialize


def _locate(p: Path) -> tuple[dict[str, Any] | None, str, list[Path]]:
    """(checked metadata.yaml or None, storage, storage files) of a bag path.

    Raises:
        BagError: Not a bag this reader reads (one line).
    """
    if not p.is_dir():
        if p.suffix == '.mcap':
            return None, 'mcap', [p]
        if p.suffix == '.bag':
            return None, 'ros1', [p]
        if p.suffix == '.db3':
            raise BagError(str(p), 'a .db3 file is read with its rosbag2 folder (give the '
                                   'folder that holds it and its metadata.yaml)')
        raise BagError(str(p), 'not a bag (expected a rosbag2 folder, a .mcap or a ROS 1 '
                               '.bag file)')
    meta = p / 'metadata.yaml'
    if not meta.is_file():
        if sorted(p.glob('*.mcap')):
            raise BagError(str(p), 'metadata.yaml is missing (give the .mcap file itself to '
                                   'read it bare)')
        raise BagError(str(p), 'not a rosbag2 folder (no metadata.yaml, no .mcap)')
    info, files = load_metadata(p)
    storage = info.get('storage_identifier') or 'mcap'
    suffix = '.db3' if storage == 'sqlite3' else '.mcap'
    files = files or sorted(p.glob(f'*{suffix}'))
    if not files:
        raise BagError(str(p), f'no {suffix} file in the folder')
    wrong = [f.name for f in files if f.suffix != suffix]
    if wrong:
        raise BagError(str(p), f'storage {storage} but {wrong[0]} is not a {suffix} file')
    if storage == 'mcap' and len(files) > 1:
        raise BagError(str(p), 'split bags (several .mcap files) are not supported')
    return {'rosbag2_bagfile_information': info}, storage, files
