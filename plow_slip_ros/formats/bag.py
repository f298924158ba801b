"""Reading and writing rosbag2 MCAP bags (no DDS, no rosbag2 C++).

Reading takes the summary from the ``mcap`` container reader, reads the records itself in file
order (chunks decompressed and CRC-checked) and deserialises with rosbags and the ROS 2 Jazzy
typestore (types a bag brings in its schemas are registered from them). A bag is a rosbag2
folder (``metadata.yaml``, checked by :func:`load_metadata`, + one ``*.mcap``) or a bare
``.mcap`` file. A truncated MCAP (no summary, or cut inside a record) is read up to the cut
and reported as truncated. Damaged records (see :class:`DamageLog`) are skipped and counted
per topic, never dropped silently; ``strict`` makes them (and a truncation) an error.

Writing is this module's own (rosbags' record layout and rosbag2 version 9 metadata with the
offered QoS; message definitions and hashes from rosbags' typestore): a fast message path and
zstd or lz4 chunk compression, into a temporary sibling folder that is renamed at the end, so
no partial bag is ever left.
"""
from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import yaml

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.files import atomic_path


#: Largest ``metadata.yaml`` read [bytes] (rosbag2 writes a few kB per topic).
METADATA_MAX_BYTES = 1 << 20
#: Largest chunk decompressed [bytes] (rosbag2 writes chunks of about 1 MB); a larger one
#: is taken for a damaged record.
CHUNK_MAX_BYTES = 1 << 29
#: Where the messages of a damaged record whose topic is unknown are counted.
UNKNOWN_TOPIC = '(unknown topic)'

MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 2, 3, 4, 5, 6, 7
_OP_DATA_END = 0x0F
_OP_PRIVATE = 0x80          # opcodes 0x80.. are private records: skipped, as the spec says
_OPLEN = struct.Struct('<BQ')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_CHUNK_HEAD = struct.Struct('<QQQI')
_MESSAGE_HEAD = struct.Struct('<HIQQ')
_CHANNEL_HEAD = struct.Struct('<HH')
_FOOTER = struct.Struct('<BQQQI')
_INDEX_ENTRY = struct.Struct('<QQ')


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, type, log time [ns] and the CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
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


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + '...'


def load_metadata(folder: Path) -> tuple[dict[str, Any], list[Path]]:
    """The ``rosbag2_bagfile_information`` of ``folder/metadata.yaml`` and its files, checked.

    A safe YAML load of at most :data:`METADATA_MAX_BYTES`. ``relative_file_paths`` (absent:
    the folder's ``*.mcap``) must be file names inside the folder that exist;
    ``storage_identifier`` absent or ``mcap``; ``custom_data`` absent or a mapping.

    Raises:
        BagError: One line saying what is wrong.
    """
    meta = folder / 'metadata.yaml'

    def bad(reason: str) -> BagError:
        return BagError(str(folder), f'metadata.yaml: {reason}')

    try:
        size = meta.stat().st_size
        if size > METADATA_MAX_BYTES:
            raise bad(f'too large ({size} bytes, at most {METADATA_MAX_BYTES})')
        doc = yaml.safe_load(meta.read_bytes().decode('utf-8'))
    except OSError as err:
        raise bad(err.strerror or str(err)) from err
    except UnicodeDecodeError as err:
        raise bad('not UTF-8 text') from err
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        raise bad(f'not valid YAML{where}') from err
    except RecursionError as err:
        raise bad('nested too deeply') from err
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise bad('no rosbag2_bagfile_information mapping')
    storage = info.get('storage_identifier')
    if storage not in (None, 'mcap'):
        raise BagError(str(folder), f'storage {_short(storage)} is not supported (only mcap)')
    custom = info.get('custom_data')
    if custom is not None and not isinstance(custom, dict):
        raise bad(f'custom_data is not a mapping ({_short(custom)})')
    names = info.get('relative_file_paths')
    if names is None:
        names = []
    if not isinstance(names, list):
        raise bad(f'relative_file_paths is not a list ({_short(names)})')
    files = []
    for i, entry in enumerate(names, 1):
        name = entry.get('path') if isinstance(entry, dict) else entry
        if not isinstance(name, str) or not name.strip() or '\x00' in name:
            raise bad(f'relative_file_paths entry {i} is not a file name ({_short(entry)})')
        norm = os.path.normpath(name)
        if os.path.isabs(norm) or norm == '..' or norm.startswith('..' + os.sep):
            raise bad(f'relative_file_paths entry {i} {_short(name)} is outside the bag folder')
        path = folder / norm
        if not path.is_file():
            raise BagError(str(folder), f'the file {_short(name)} named in metadata.yaml is '
                                        'missing')
        files.append(path)
    return info, files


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
            if size >= 8 + _FOOTER.size + 8:
                f.seek(size - 8 - _FOOTER.size)
                tail = f.read(_FOOTER.size + 8)
                op, length, start, _, _ = _FOOTER.unpack_from(tail)
                if op == _OP_FOOTER and length == 20 and tail[-8:] == MAGIC and \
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
            scan = _Scanner(f, self._data_end, DamageLog(str(self.path)), None)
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
            scan = _Scanner(f, self._data_end, damage, self._summary)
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
        store = _typestore()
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


class _Malformed(Exception):
    """A record that does not parse (inside :class:`_Scanner`)."""


def _string(buf: bytes, off: int, end: int) -> tuple[str, int]:
    """A u32-length-prefixed UTF-8 string at ``off``; the offset after it."""
    if off + 4 > end:
        raise _Malformed('string length past the record')
    (n,) = _U32.unpack_from(buf, off)
    off += 4
    if off + n > end:
        raise _Malformed('string past the record')
    try:
        return buf[off:off + n].decode('utf-8'), off + n
    except UnicodeDecodeError as err:
        raise _Malformed('string is not UTF-8') from err


class _Scanner:
    """The records of an MCAP data section in file order, every damage logged.

    :meth:`messages` yields ``(channel id, log time [ns], data)``; schemas and channels met
    (and the summary's, when there is one) are kept. A chunk's messages are held until its
    message indexes are read: a message must sit at an offset and log time its index lists
    (rosbags writes no chunk CRC, so the index is the check of a chunk's structure), and
    what the index lists but the chunk does not hold is lost on the index's topic. Without
    a summary a record running past the end of the file is the cut of a truncated file
    (:attr:`cut`), not damage; with one, reading goes on at the next chunk the summary
    indexes.
    """

    def __init__(self, f: Any, end: int, damage: DamageLog, summary: Any) -> None:
        self.f = f
        self.end = end
        self.damage = damage
        self.summary = summary
        self.channels: dict[int, tuple[str, int]] = {}       # id -> (topic, schema id)
        self.schemas: dict[int, tuple[str, str, str]] = {}   # id -> (name, encoding, text)
        self.delivered: dict[int, int] = {}                  # channel id -> messages read
        self.attributed: dict[int, int] = {}                 # channel id -> counted lost
        self.unattributed = 0       # damaged records whose messages no index counted
        self.cut = ''
        # the last chunk-like record: where, its messages, its index, damaged?
        self._chunk_at = 0
        self._held: list[tuple[int, int, bytes, int]] | None = None
        self._index: dict[int, dict[int, int]] = {}     # channel id -> {offset: log time}
        self._chunk_damaged = False
        self._chunk_starts: list[int] = []
        if summary is not None:
            for cid, ch in summary.channels.items():
                self.channels[cid] = (ch.topic, ch.schema_id)
            for sid, sc in summary.schemas.items():
                self.schemas[sid] = (sc.name, sc.encoding, sc.data.decode('utf-8', 'replace'))
            self._chunk_starts = sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)

    def topic(self, channel_id: int) -> str | None:
        """The topic of a channel id (None: unknown)."""
        ch = self.channels.get(channel_id)
        return ch[0] if ch is not None else None

    def channel(self, channel_id: int) -> tuple[str, str]:
        """(topic, message type) of a known channel id."""
        topic, schema_id = self.channels[channel_id]
        sc = self.schemas.get(schema_id)
        return topic, sc[0] if sc is not None else ''

    def _hold(self, pos: int, held: list | None, damaged_reason: str | None = None) -> None:
        """Start a chunk-like record at ``pos``: its messages (None: damaged)."""
        self._chunk_at = pos
        self._held = held if held is not None else []
        self._index = {}
        self._chunk_damaged = damaged_reason is not None
        if damaged_reason is not None:
            self.damage.add(None, 0, damaged_reason)

    def _release(self) -> Iterator[tuple[int, int, bytes]]:
        """The held chunk's messages that match its index; count the rest."""
        held, index = self._held, self._index
        if held is None:
            return
        self._held = None
        where = f'chunk at byte {self._chunk_at}'
        if self._chunk_damaged and not index:
            self.unattributed += 1
        for cid, t, data, off in held:
            entries = index.get(cid)
            if index and (entries is None or entries.get(off) != t):
                if not any(off in e for e in index.values()):
                    self.damage.add(self.topic(cid), 1, f'{where}: a record at +{off} is '
                                                        "not in the chunk's index")
                continue                    # else counted below, on the index's channel
            if cid not in self.channels:
                self.damage.add(None, 1, f'{where}: a message of unknown channel {cid}')
                continue
            if entries is not None:
                del entries[off]
            self.delivered[cid] = self.delivered.get(cid, 0) + 1
            yield cid, t, data
        for cid, entries in sorted(index.items()):
            if entries:
                topic = self.topic(cid)
                reason = None if self._chunk_damaged else \
                    f'{where}: {len(entries)} {topic} message(s) unreadable'
                self.damage.add(topic, len(entries), reason)
                self.attributed[cid] = self.attributed.get(cid, 0) + len(entries)

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Every readable message of the data section in file order."""
        f = self.f
        pos = 8
        while pos + _OPLEN.size <= self.end:
            f.seek(pos)
            op, length = _OPLEN.unpack(f.read(_OPLEN.size))
            nxt = pos + _OPLEN.size + length
            if nxt > self.end:
                yield from self._release()
                if self.summary is None:
                    self.cut = f'record at byte {pos} cut by the end of the file'
                    break
                resume = next((c for c in self._chunk_starts if c > pos), None)
                self.damage.add(None, 0, f'record at byte {pos} (opcode 0x{op:02x}) runs past '
                                         'the end of the data; ' + (
                                             f'reading on at byte {resume}' if resume
                                             else 'the rest is lost'))
                self.unattributed += 1
                if resume is None:
                    break
                pos = resume
                continue
            if op == _OP_MESSAGE_INDEX:
                self._message_index(f.read(length))
                pos = nxt
                continue
            yield from self._release()
            if op == _OP_DATA_END:
                break
            if op == _OP_CHUNK:
                self._chunk(pos, f.read(length))
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                try:
                    for cid, t, data, _ in self._records(
                            _OPLEN.pack(op, length) + f.read(length), pos):
                        if cid not in self.channels:
                            self.damage.add(None, 1, f'message of unknown channel {cid} at '
                                                     f'byte {pos}')
                            continue
                        self.delivered[cid] = self.delivered.get(cid, 0) + 1
                        yield cid, t, data
                except _Malformed as err:
                    self.damage.add(None, 1, f'record at byte {pos}: {err}')
            elif op == 0 or 0x10 <= op < _OP_PRIVATE:
                # a chunk whose opcode was hit, perhaps: its message indexes count the loss
                self._hold(pos, None, f'unknown record (opcode 0x{op:02x}) at byte {pos}')
            pos = nxt
        yield from self._release()
        if pos + _OPLEN.size > self.end and pos < self.end and self.summary is None:
            self.cut = f'{self.end - pos} bytes of a record at byte {pos}'

    def _message_index(self, body: bytes) -> None:
        """A message index of the held chunk: offset and log time of each message."""
        if self._held is None or len(body) < 6:
            return
        (cid,) = _U16.unpack_from(body, 0)
        (n,) = _U32.unpack_from(body, 2)
        entries = self._index.setdefault(cid, {})
        for i in range(6, min(6 + n, len(body)) - 15, 16):
            t, off = _INDEX_ENTRY.unpack_from(body, i)
            entries[off] = t

    def _chunk(self, pos: int, body: bytes) -> None:
        """Hold the messages of a chunk (none when it is damaged)."""
        where = f'chunk at byte {pos}'
        try:
            _, _, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
            compression, off = _string(body, _CHUNK_HEAD.size, len(body))
            (n,) = _U64.unpack_from(body, off)
            data = body[off + 8:off + 8 + n]
            if off + 8 + n != len(body):
                raise _Malformed('records length does not match the record')
        except (struct.error, _Malformed) as err:
            return self._hold(pos, None, f'{where} is malformed ({err})')
        if size > CHUNK_MAX_BYTES:
            return self._hold(pos, None, f'{where} claims {size} bytes uncompressed')
        try:
            raw = _decompress(compression, data, size)
        except BagError as err:
            raise BagError(self.damage.label, err.reason) from err
        except Exception as err:  # noqa: BLE001 - any failure of the codec is damage
            return self._hold(pos, None, f'{where} does not decompress ({type(err).__name__})')
        if raw is None:
            return self._hold(pos, None, f'{where} has unknown compression '
                                         f'{_short(compression)}')
        if len(raw) != size:
            return self._hold(pos, None, f'{where} decompresses to {len(raw)} bytes, not '
                                         f'{size}')
        if crc and zlib.crc32(raw) != crc:
            return self._hold(pos, None, f'{where} fails its CRC check')
        held: list[tuple[int, int, bytes, int]] = []
        self._hold(pos, held)
        try:
            held.extend(self._records(raw, pos))
        except _Malformed as err:
            self.damage.add(None, 0, f'{where}: {err}; the rest of the chunk is lost')
            self._chunk_damaged = True

    def _records(self, buf: bytes, pos: int) -> Iterator[tuple[int, int, bytes, int]]:
        """Messages ``(channel, log time, data, offset)`` in ``buf``, keeping definitions.

        ``buf``: a chunk's records or one record (``pos``: its byte in the file).
        """
        off = 0
        total = len(buf)
        while off < total:
            if off + _OPLEN.size > total:
                raise _Malformed(f'record at +{off} cut')
            op, length = _OPLEN.unpack_from(buf, off)
            start = off + _OPLEN.size
            end = start + length
            if end > total:
                raise _Malformed(f'record at +{off} runs past its container')
            try:
                if op == _OP_MESSAGE:
                    if length < _MESSAGE_HEAD.size:
                        raise _Malformed(f'message at +{off} too short')
                    cid, _, log_time, _ = _MESSAGE_HEAD.unpack_from(buf, start)
                    yield cid, log_time, buf[start + _MESSAGE_HEAD.size:end], off
                elif op == _OP_SCHEMA:
                    (sid,) = _U16.unpack_from(buf, start)
                    name, o = _string(buf, start + 2, end)
                    enc, o = _string(buf, o, end)
                    (n,) = _U32.unpack_from(buf, o)
                    if o + 4 + n > end:
                        raise _Malformed(f'schema at +{off} past its record')
                    self.schemas[sid] = (name, enc,
                                         buf[o + 4:o + 4 + n].decode('utf-8', 'replace'))
                elif op == _OP_CHANNEL:
                    cid, sid = _CHANNEL_HEAD.unpack_from(buf, start)
                    topic, _ = _string(buf, start + 4, end)
                    self.channels.setdefault(cid, (topic, sid))
                elif op == 0 or 0x10 <= op < _OP_PRIVATE:
                    self.damage.add(None, 0, f'unknown record (opcode 0x{op:02x}) at +{off} '
                                             f'of the record at byte {pos}')
                    self._chunk_damaged = True
            except struct.error as err:
                raise _Malformed(f'record at +{off} is malformed') from err
            off = end

    def finish(self) -> None:
        """Check the summary's message counts against what was read and counted lost."""
        stats = self.summary.statistics if self.summary is not None else None
        counts = stats.channel_message_counts if stats is not None else {}
        if not counts:
            if self.unattributed:
                self.damage.add(None, self.unattributed, None)
            return
        for cid, expected in sorted(counts.items()):
            missing = expected - self.delivered.get(cid, 0) - self.attributed.get(cid, 0)
            if missing > 0:
                topic = self.topic(cid)
                self.damage.add(topic, missing, f'{missing} {topic} message(s) missing against '
                                                "the summary's statistics")


def _decompress(compression: str, data: bytes, size: int) -> bytes | None:
    """A chunk's records; None for an unknown compression."""
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError as err:
            raise BagError('', 'lz4-compressed chunks need the lz4 package') from err
        return lz4.frame.decompress(data)
    return None


def qos_profiles(reliable: bool = True, depth: int = 10) -> list:
    """Offered QoS of one connection for metadata.yaml (what ``ros2 bag play`` reads)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    inf = QosTime(9223372036, 854775807)
    rel = QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT
    return [Qos(QosHistory.KEEP_LAST, depth, rel, QosDurability.VOLATILE, inf, inf,
                QosLiveliness.AUTOMATIC, inf, False)]


#: Chunk compressions of the output bag: MCAP's standard ones (rosbags, ``mcap`` and
#: ``ros2 bag`` read both), or none.
COMPRESSIONS = ('zstd', 'lz4', 'none')
CHUNK_BYTES = 1 << 20      # uncompressed MCAP chunk size [B] at which a chunk is closed

_MESSAGE_RECORD_HEAD = struct.Struct('<BQHIQQ')   # opcode, length, channel, sequence, 2 times


def _compressor(compression: str) -> Callable[[bytes], bytes]:
    """The chunk compressor of ``compression`` (zstd level 3, lz4 frame default)."""
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdCompressor(level=3).compress
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.compress
    if compression == 'none':
        return bytes
    raise BagError('', f'unknown compression {compression!r} (one of {", ".join(COMPRESSIONS)})')


def _encode_string(text: str | bytes) -> bytes:
    """u32 length + UTF-8 bytes (the MCAP string)."""
    data = text.encode() if isinstance(text, str) else text
    return len(data).to_bytes(4, 'little') + data


def _record(opcode: int, body: bytes) -> bytes:
    return bytes((opcode,)) + _U64.pack(len(body)) + body


class _McapStorage:
    """An MCAP file in rosbags' record layout with a fast message path and chunk compression.

    Schemas and channels go into the chunk open when they are added and into the summary;
    each chunk has one message index per channel; the summary holds the statistics, the
    chunk indexes and the ``rosbag2`` metadata record's index. A message costs one ``struct``
    pack and a few list appends.
    """

    def __init__(self, path: Path, compression: str) -> None:
        self.compression = '' if compression == 'none' else compression
        self._compress = _compressor(compression)
        self.bio = path.open('xb')
        from importlib.metadata import version
        self.bio.write(b'\x89MCAP0\r\n' + _record(0x01, _encode_string('ros2') + _encode_string(
            f'rosbags-{version("rosbags")}')))
        self.schemas: list[bytes] = []
        self.channels: list[bytes] = []
        self.channel_stats: dict[int, int] = {}
        self.chunk_indexes: list[bytes] = []
        self.start = 2 ** 63 - 1
        self.end = 0
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[int]] = {}    # channel -> flat (time, offset) pairs
        self._chunk_start = 2 ** 63 - 1
        self._chunk_end = 0

    def _append(self, data: bytes) -> None:
        self._parts.append(data)
        self._size += len(data)

    def add_schema(self, name: str, encoding: str, text: str) -> int:
        """Add a schema (message type); returns its id."""
        sid = len(self.schemas) + 1
        rec = _record(0x03, sid.to_bytes(2, 'little') + _encode_string(name)
                      + _encode_string(encoding) + _encode_string(text))
        self.schemas.append(rec)
        self._append(rec)
        return sid

    def add_channel(self, cid: int, sid: int, topic: str, qos: str) -> None:
        """Add a channel (CDR) with its offered QoS profiles (YAML text) as metadata."""
        meta = _encode_string('offered_qos_profiles') + _encode_string(qos)
        rec = _record(0x04, cid.to_bytes(2, 'little') + sid.to_bytes(2, 'little')
                      + _encode_string(topic) + _encode_string('cdr')
                      + len(meta).to_bytes(4, 'little') + meta)
        self.channels.append(rec)
        self.channel_stats[cid] = 0
        self._append(rec)

    def write(self, cid: int, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message (log and publish time ``timestamp``)."""
        index = self._index.get(cid)
        if index is None:
            index = self._index[cid] = []
        index += (timestamp, self._size)
        self._parts += (_MESSAGE_RECORD_HEAD.pack(0x05, 22 + len(data), cid, 0, timestamp,
                                                  timestamp), data)
        self._size += 31 + len(data)
        self.channel_stats[cid] += 1
        if timestamp < self._chunk_start:
            self._chunk_start = timestamp
        if timestamp > self._chunk_end:
            self._chunk_end = timestamp
        if self._size > CHUNK_BYTES:
            self._close_chunk()

    def _close_chunk(self) -> None:
        raw = b''.join(self._parts)
        compressed = self._compress(raw)
        head = struct.pack('<QQQI', self._chunk_start, self._chunk_end, len(raw), 0) + \
            _encode_string(self.compression) + _U64.pack(len(compressed))
        chunk_start = self.bio.tell()
        self.bio.write(_record(0x06, head + compressed))
        chunk_end = self.bio.tell()
        offsets = []
        for cid, flat in self._index.items():
            offsets.append(struct.pack('<HQ', cid, self.bio.tell()))
            pairs = struct.pack(f'<{len(flat)}Q', *flat)
            self.bio.write(_record(0x07, struct.pack('<HI', cid, len(pairs)) + pairs))
        offsets_raw = b''.join(offsets)
        self.chunk_indexes.append(_record(0x08, struct.pack(
            '<QQQQI', self._chunk_start, self._chunk_end, chunk_start,
            chunk_end - chunk_start, len(offsets_raw)) + offsets_raw + _U64.pack(
            self.bio.tell() - chunk_end) + _encode_string(self.compression) + struct.pack(
            '<QQ', len(compressed), len(raw))))
        if self._index:
            self.start = min(self.start, self._chunk_start)
            self.end = max(self.end, self._chunk_end)
        self._new_chunk()

    def close(self, metadata: str) -> None:
        """Last chunk, the rosbag2 metadata record, the summary section and the footer."""
        if self._size:
            self._close_chunk()
        bio = self.bio
        metadata_start = bio.tell()
        sub = _encode_string('serialized_metadata') + _encode_string(metadata)
        bio.write(_record(0x0C, _encode_string('rosbag2') + len(sub).to_bytes(4, 'little') + sub))
        metadata_end = bio.tell()
        bio.write(_record(0x0F, bytes(4)))      # data end, no crc
        summary_start = schema_start = bio.tell()
        for rec in self.schemas:
            bio.write(rec)
        channel_start = bio.tell()
        for rec in self.channels:
            bio.write(rec)
        chunk_start = bio.tell()
        for rec in self.chunk_indexes:
            bio.write(rec)
        metadata_index_start = bio.tell()
        bio.write(_record(0x0D, struct.pack('<QQ', metadata_start, metadata_end - metadata_start)
                          + _encode_string('rosbag2')))
        statistics_start = bio.tell()
        stats = b''.join(struct.pack('<HQ', cid, n) for cid, n in sorted(
            self.channel_stats.items()))
        count = sum(self.channel_stats.values())
        bio.write(_record(0x0B, struct.pack(
            '<QHIIIIQQI', count, len(self.schemas), len(self.channels), 0, 1,
            len(self.chunk_indexes), self.start if count else 0, self.end, len(stats))
            + stats))
        offsets_start = bio.tell()
        for opcode, begin, stop in ((0x03, schema_start, channel_start),
                                    (0x04, channel_start, chunk_start),
                                    (0x08, chunk_start, metadata_index_start),
                                    (0x0D, metadata_index_start, statistics_start),
                                    (0x0B, statistics_start, offsets_start)):
            if begin != stop:
                bio.write(_record(0x0E, struct.pack('<BQQ', opcode, begin, stop - begin)))
        bio.write(_record(0x02, struct.pack('<QQI', summary_start, offsets_start, 0)))
        bio.write(b'\x89MCAP0\r\n')
        bio.close()

    def abort(self) -> None:
        """Close the file without a summary (the temporary folder is removed anyway)."""
        self.bio.close()


@dataclass(frozen=True)
class _Connection:
    """A topic of the output bag."""

    cid: int
    topic: str
    msgtype: str
    digest: str          # RIHS01 type hash ('' for a type the typestore does not know)


class _Dumper(getattr(yaml, 'CSafeDumper', yaml.SafeDumper)):  # type: ignore[misc]
    """Safe YAML (libyaml's emitter when PyYAML has it) that writes repeated values out."""

    def ignore_aliases(self, data: Any) -> bool:
        """No anchors and aliases: every topic lists its own QoS."""
        return True


def _yaml(data: Any) -> str:
    """Block-style YAML, keys sorted."""
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False, width=1000)


class BagWriter:
    """Write a rosbag2 MCAP folder (version 9 metadata, offered QoS) atomically.

    Use as a context manager. The MCAP file is :class:`_McapStorage`, its chunks compressed
    with ``compression`` (one of :data:`COMPRESSIONS`, zstd by default); ``metadata.yaml``
    says no compression, as rosbag2 does for chunk compression. Message definitions and type
    hashes come from the ROS 2 Jazzy typestore, or from ``schemas`` (type -> (encoding,
    text), e.g. :attr:`BagInfo.schemas` of a bag being copied) for a type it lacks.
    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 compression: str = 'zstd',
                 schemas: dict[str, tuple[str, str]] | None = None) -> None:
        """Refuse an existing path unless ``overwrite``, or an unknown compression."""
        self.path = Path(path)
        if compression not in COMPRESSIONS:
            raise BagError(str(self.path), f'unknown compression {compression!r} (one of '
                                           f'{", ".join(COMPRESSIONS)})')
        if self.path.exists() and not overwrite:
            raise BagError(str(self.path), 'output exists already (remove it or choose '
                                           'another name)')
        self.compression = compression
        self.store = _typestore()
        self._schemas = dict(schemas or {})
        self._ctx = None
        self._storage: _McapStorage | None = None
        self._conns: dict[str, _Connection] = {}
        self._types: dict[str, int] = {}        # msgtype -> schema id
        self._counts: dict[int, int] = {}
        self._start = 2 ** 63 - 1
        self._end = 0
        self._tmp: Path | None = None
        self._qos_v9 = None
        self._qos_text = ''

    def __enter__(self) -> BagWriter:
        """Open the temporary bag."""
        from rosbags.rosbag2.metadata import dump_qos_v9
        self._ctx = atomic_path(self.path, directory=True)
        tmp = self._ctx.__enter__()
        try:   # an interrupt here must not leave the temporary (``with`` calls no __exit__)
            tmp.mkdir(mode=0o755)
            self._tmp = tmp
            self._qos_v9 = dump_qos_v9(qos_profiles())
            self._qos_text = _yaml(self._qos_v9).strip()
            self._storage = _McapStorage(tmp / f'{tmp.name}.mcap', self.compression)
        except BaseException as err:
            if self._storage is not None:
                self._storage.abort()
            self._ctx.__exit__(type(err), err, err.__traceback__)
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Close; rename into place only on success."""
        try:
            if exc_type is None:
                self._close()
            elif self._storage is not None:
                self._storage.abort()
        finally:
            self._ctx.__exit__(exc_type, exc, tb)

    def _close(self) -> None:
        assert self._storage is not None and self._tmp is not None
        name = f'{self._tmp.name}.mcap'
        count = sum(self._counts.values())
        start = self._start if count else 0
        duration = max(0, self._end - start) if count else 0
        info = {
            'version': 9,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': self._qos_v9,
                                    'type_description_hash': c.digest},
                 'message_count': self._counts[c.cid]}
                for c in self._conns.values()],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': None,
            'ros_distro': 'rosbags',
        }
        self._storage.close(_yaml(info).strip())
        (self._tmp / 'metadata.yaml').write_text(
            _yaml({'rosbag2_bagfile_information': info}), encoding='utf-8')

    def connection(self, topic: str, msgtype: str, msgdef: str | None = None) -> _Connection:
        """The connection of ``topic`` (created on first use)."""
        conn = self._conns.get(topic)
        if conn is None:
            assert self._storage is not None, 'BagWriter used outside its with block'
            digest = ''
            if msgtype in self.store.types:
                text, _ = self.store.generate_msgdef(msgtype, ros_version=2)
                digest = self.store.hash_rihs01(msgtype)
                encoding = 'ros2msg'
            else:
                encoding, text = self._schemas.get(msgtype, ('ros2msg', msgdef or ''))
                if msgdef is not None:
                    text = msgdef
            sid = self._types.get(msgtype)
            if sid is None:
                sid = self._types[msgtype] = self._storage.add_schema(msgtype, encoding, text)
            conn = _Connection(len(self._conns) + 1, topic, msgtype, digest)
            self._storage.add_channel(conn.cid, sid, topic, self._qos_text)
            self._conns[topic] = conn
            self._counts[conn.cid] = 0
        return conn

    def write_raw(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Copy a serialised message."""
        conn = self._conns.get(topic)
        cid = (conn if conn is not None else self.connection(topic, msgtype)).cid
        self._storage.write(cid, log_time_ns, data)  # type: ignore[union-attr]
        self._counts[cid] += 1
        if log_time_ns < self._start:
            self._start = log_time_ns
        if log_time_ns > self._end:
            self._end = log_time_ns

    def write(self, topic: str, msgtype: str, log_time_ns: int, msg: Any) -> None:
        """Serialise and write a rosbags message object."""
        self.write_raw(topic, msgtype, log_time_ns,
                       bytes(self.store.serialize_cdr(msg, msgtype)))


#: The ``custom_data`` key of metadata.yaml where the simulator writes the tractor kind.
KIND_KEY = 'plow_slip_ros.sim.kind'


def preset_for_bag(path: str | os.PathLike[str]) -> str:
    """The preset matching a bag's tractor kind from its metadata: tracked, else wheeled.

    The simulator writes the kind into ``custom_data`` (:data:`KIND_KEY`); a bag without it
    (a field recording, a bare ``.mcap``) gets the wheeled preset.

    Raises:
        BagError: The bag cannot be read.
    """
    meta = BagReader(path).metadata or {}
    custom = meta.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    return 'tracked' if custom.get(KIND_KEY) == 'tracked' else 'wheeled'
