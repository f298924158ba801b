"""Reading a rosbag2 MCAP bag: the channels, then the messages in log-time order.

Reading takes the summary from the ``mcap`` container reader, reads the records itself in file
order (:class:`~plow_slip_ros.formats.bag.scanner.RecordScanner`: chunks decompressed and
CRC-checked) and deserialises with rosbags and the ROS 2 Jazzy typestore (types a bag brings
in its schemas are registered from them). A bag is a rosbag2 folder (``metadata.yaml``,
checked by :func:`~plow_slip_ros.formats.bag.metadata.load_metadata`, + one ``*.mcap``) or a
bare ``.mcap`` file. A truncated MCAP (no summary, or cut inside a record) is read up to the
cut and reported as truncated. Damaged records (see
:class:`~plow_slip_ros.formats.bag.damage.DamageLog`) are skipped and counted per topic, never
dropped silently; ``strict`` makes them (and a truncation) an error.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.damage import DamageLog
from plow_slip_ros.formats.bag.metadata import load_metadata
from plow_slip_ros.formats.bag.records import FOOTER, MAGIC, Opcode
from plow_slip_ros.formats.bag.scanner import RecordScanner
from plow_slip_ros.formats.bag.schema import jazzy_typestore


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, type, log time [ns] and the CDR bytes."""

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


class BagReader:
    """A rosbag2 MCAP folder or a bare ``.mcap`` file, read in log-time order.

    The records are read in file order (chunks decompressed and CRC-checked, their message
    indexes and the summary's statistics checked against what was read); damaged records
    are skipped and logged in :attr:`damage` (see :class:`DamageLog`), or raise a
    :class:`~plow_slip_ros.errors.BagError` with ``strict``, which refuses a truncated file
    as well.
    """

    def __init__(self, path: str | os.PathLike[str], *, strict: bool = False) -> None:
        """Check the path; raise BagError with a one-line reason for anything unreadable."""
        p = Path(path)
        if not p.exists():
            raise BagError(str(p), 'no such file or folder')
        metadata = None
        if p.is_dir():
            meta = p / 'metadata.yaml'
            mcaps = sorted(p.glob('*.mcap'))
            if not meta.is_file():
                if mcaps:
                    raise BagError(str(p), 'metadata.yaml is missing (give the .mcap file '
                                           'itself to read it bare)')
                raise BagError(str(p), 'not a rosbag2 folder (no metadata.yaml, no .mcap)')
            info, files = load_metadata(p)
            metadata = {'rosbag2_bagfile_information': info}
            files = files or mcaps
            if not files:
                raise BagError(str(p), 'no .mcap file in the folder')
            if len(files) > 1:
                raise BagError(str(p), 'split bags (several .mcap files) are not supported')
            mcap_path = files[0]
        else:
            if p.suffix != '.mcap':
                raise BagError(str(p), 'not a bag (expected a rosbag2 folder or a .mcap file)')
            mcap_path = p
        self.path = p
        self.mcap_path = mcap_path
        self.metadata = metadata    # the checked metadata.yaml (None for a bare .mcap)
        self.strict = strict
        self.damage = DamageLog(str(p), strict)     # of the last raw_messages() read
        self._summary: Any = None
        self._data_end = 0
        self.info = self._scan()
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
            topics, schemas = {}, {}
            for ch in summary.channels.values():
                sc = summary.schemas.get(ch.schema_id)
                if sc is None:
                    continue
                topics[ch.topic] = sc.name
                schemas[sc.name] = (sc.encoding, sc.data.decode('utf-8', 'replace'))
            count = summary.statistics.message_count if summary.statistics else None
            return BagInfo(self.path, self.mcap_path, topics, schemas, count)
        # no summary: stream what can be read
        self._data_end = size
        topics, schemas, count, note = self._stream_scan()
        return BagInfo(self.path, self.mcap_path, topics, schemas, count, truncated=True,
                       truncation_note=note)

    def _stream_scan(self) -> tuple[dict[str, str], dict[str, tuple[str, str]], int, str]:
        count = 0
        with self._open() as f:
            scan = RecordScanner(f, self._data_end, DamageLog(str(self.path)), None)
            for _ in scan.messages():
                count += 1
        topics: dict[str, str] = {}
        schemas: dict[str, tuple[str, str]] = {}
        for topic, schema_id in scan.channels.values():
            if schema_id in scan.schemas:
                name, enc, text = scan.schemas[schema_id]
                topics[topic] = name
                schemas[name] = (enc, text)
        if not topics:
            raise BagError(str(self.path), 'MCAP file is corrupt or empty (no readable '
                                           'channels)')
        note = f'truncated after {count} messages ({scan.cut})' if scan.cut else \
            'no summary section'
        return topics, schemas, count, note

    @property
    def data_bytes(self) -> int:
        """Bytes of the bag's records: the chunks' uncompressed sizes, at least the file's."""
        size = self.mcap_path.stat().st_size
        if self._summary is not None:
            size = max(size, sum(ci.uncompressed_size for ci in self._summary.chunk_indexes))
        return size

    REORDER_WINDOW = 4096   # messages held back to put a slightly unordered file in order

    def raw_messages(self, topics: Iterable[str] | None = None, *,
                     damage: DamageLog | None = None) -> Iterator[RawMessage]:
        """Messages of ``topics`` (all when None) in log-time order; damage into ``damage``.

        File-order reading with a bounded reorder heap (log-time order out): recorders
        write in arrival order, so messages are at most slightly out of log-time order; a
        message displaced by more than the window is a damaged record, not silently
        misplaced. ``damage`` (default: a new log) becomes :attr:`damage`; the summary's
        statistics are checked against what was read at the end of the iteration.
        """
        import heapq
        wanted = set(topics) if topics is not None else None
        self.damage = damage = damage if damage is not None else \
            DamageLog(str(self.path), self.strict)
        heap: list[tuple[int, int, RawMessage]] = []
        last = -1
        seq = 0

        def in_order(item: RawMessage) -> bool:
            nonlocal last
            if item.log_time_ns < last:
                damage.add(item.topic, 1, f'a {item.topic} message is out of log-time order '
                                          f'beyond the reorder window ({self.REORDER_WINDOW} '
                                          'messages)')
                return False
            last = item.log_time_ns
            return True

        with self._open() as f:
            scan = RecordScanner(f, self._data_end, damage, self._summary)
            for channel_id, log_time, data in scan.messages():
                topic, msgtype = scan.channel(channel_id)
                if wanted is not None and topic not in wanted:
                    continue
                heapq.heappush(heap, (log_time, seq, RawMessage(topic, msgtype, log_time,
                                                                data)))
                seq += 1
                if len(heap) > self.REORDER_WINDOW:
                    item = heapq.heappop(heap)[2]
                    if in_order(item):
                        yield item
            scan.finish()
        while heap:
            item = heapq.heappop(heap)[2]
            if in_order(item):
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
