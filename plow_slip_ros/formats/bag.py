"""Reading and writing rosbag2 MCAP bags (no DDS, no rosbag2 C++).

Reading uses the ``mcap`` container reader and rosbags' CDR deserialisation with the ROS 2
Jazzy typestore (types a bag brings in its schemas are registered from them). A bag is a
rosbag2 folder (``metadata.yaml`` + ``*.mcap``) or a bare ``.mcap`` file. A truncated MCAP
(no summary, or cut inside a record) is read up to the cut and reported as truncated.

Writing is this module's own (rosbags' record layout and rosbag2 version 9 metadata with the
offered QoS; message definitions and hashes from rosbags' typestore): a fast message path and
zstd or lz4 chunk compression, into a temporary sibling folder that is renamed at the end, so
no partial bag is ever left.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import yaml

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.files import atomic_path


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


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


class BagReader:
    """A rosbag2 MCAP folder or a bare ``.mcap`` file, read in log-time order."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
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
            try:
                metadata = yaml.safe_load(meta.read_text(encoding='utf-8'))
                info = metadata['rosbag2_bagfile_information']
                files = [f['path'] if isinstance(f, dict) else f
                         for f in info.get('relative_file_paths') or []]
            except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as err:
                raise BagError(str(p), f'metadata.yaml is malformed ({type(err).__name__})') \
                    from err
            if info.get('storage_identifier') not in ('mcap', None):
                raise BagError(str(p), f"storage {info.get('storage_identifier')!r} is not "
                                       'supported (only mcap)')
            files = [p / f for f in files] or mcaps
            if not files or not files[0].is_file():
                raise BagError(str(p), 'the .mcap file named in metadata.yaml is missing')
            if len(files) > 1:
                raise BagError(str(p), 'split bags (several .mcap files) are not supported')
            mcap_path = files[0]
        else:
            if p.suffix != '.mcap':
                raise BagError(str(p), 'not a bag (expected a rosbag2 folder or a .mcap file)')
            mcap_path = p
        self.path = p
        self.mcap_path = mcap_path
        self.metadata = metadata    # the parsed metadata.yaml (None for a bare .mcap)
        self.info = self._scan()

    def _open(self):
        try:
            return open(self.mcap_path, 'rb')
        except OSError as err:
            raise BagError(str(self.path), err.strerror or str(err)) from err

    def _scan(self) -> BagInfo:
        """Read the summary (or stream the records when there is none)."""
        from mcap.reader import make_reader
        with self._open() as f:
            head = f.read(8)
            if head != b'\x89MCAP0\r\n':
                raise BagError(str(self.path), 'not an MCAP file (bad magic)')
            f.seek(0)
            try:
                summary = make_reader(f).get_summary()
            except Exception:  # noqa: BLE001 - any failure here means: no usable summary
                summary = None
        if summary is not None and summary.channels:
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
        topics, schemas, count, note = self._stream_scan()
        return BagInfo(self.path, self.mcap_path, topics, schemas, count, truncated=True,
                       truncation_note=note)

    def _stream_records(self) -> Iterator[Any]:
        from mcap.stream_reader import StreamReader
        with self._open() as f:
            yield from StreamReader(f, skip_magic=False, emit_chunks=False).records

    def _stream_scan(self) -> tuple[dict[str, str], dict[str, tuple[str, str]], int, str]:
        from mcap.records import Channel, Message, Schema
        topics: dict[str, str] = {}
        schemas: dict[str, tuple[str, str]] = {}
        sch: dict[int, Schema] = {}
        count = 0
        note = 'no summary section'
        try:
            for rec in self._stream_records():
                if isinstance(rec, Schema):
                    sch[rec.id] = rec
                elif isinstance(rec, Channel) and rec.schema_id in sch:
                    s = sch[rec.schema_id]
                    topics[rec.topic] = s.name
                    schemas[s.name] = (s.encoding, s.data.decode('utf-8', 'replace'))
                elif isinstance(rec, Message):
                    count += 1
        except Exception as err:  # noqa: BLE001 - the cut point of a truncated file
            note = f'truncated after {count} messages ({type(err).__name__})'
        if not topics:
            raise BagError(str(self.path), 'MCAP file is corrupt or empty (no readable '
                                           'channels)')
        return topics, schemas, count, note

    def raw_messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Messages of ``topics`` (all when None) in log-time order."""
        wanted = set(topics) if topics is not None else None
        if not self.info.truncated:
            yield from self._ordered(wanted)
            return
        from mcap.records import Channel, Message, Schema
        chans: dict[int, tuple[str, str]] = {}
        sch: dict[int, str] = {}
        out: list[RawMessage] = []
        try:
            for rec in self._stream_records():
                if isinstance(rec, Schema):
                    sch[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    chans[rec.id] = (rec.topic, sch.get(rec.schema_id, ''))
                elif isinstance(rec, Message) and rec.channel_id in chans:
                    topic, mtype = chans[rec.channel_id]
                    if wanted is None or topic in wanted:
                        out.append(RawMessage(topic, mtype, rec.log_time, rec.data))
        except Exception:  # noqa: BLE001 - stop at the cut
            pass
        out.sort(key=lambda m: m.log_time_ns)
        yield from out

    REORDER_WINDOW = 4096   # messages held back to put a slightly unordered file in order

    def _ordered(self, wanted: set[str] | None) -> Iterator[RawMessage]:
        """File-order reading with a bounded reorder heap (log-time order out).

        Recorders write in arrival order, so messages are at most slightly out of log-time
        order; a message displaced by more than the window is reported, not silently misplaced.
        """
        import heapq
        from mcap.reader import make_reader
        heap: list[tuple[int, int, RawMessage]] = []
        last = -1
        seq = 0
        with self._open() as f:
            try:
                for sc, ch, msg in make_reader(f).iter_messages(
                        topics=list(wanted) if wanted is not None else None,
                        log_time_order=False):
                    heapq.heappush(heap, (msg.log_time, seq, RawMessage(
                        ch.topic, sc.name if sc else '', msg.log_time, msg.data)))
                    seq += 1
                    if len(heap) > self.REORDER_WINDOW:
                        t, _, item = heapq.heappop(heap)
                        if t < last:
                            raise BagError(str(self.path), 'messages are out of log-time '
                                                           'order beyond the reorder window')
                        last = t
                        yield item
            except BagError:
                raise
            except GeneratorExit:
                raise
            except Exception as err:  # noqa: BLE001
                raise BagError(str(self.path), f'corrupt MCAP data ({type(err).__name__}: '
                                               f'{err})') from err
        while heap:
            yield heapq.heappop(heap)[2]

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

_MESSAGE_HEAD = struct.Struct('<BQHIQQ')   # opcode, record length, channel, sequence, 2 times
_U64 = struct.Struct('<Q')


def _compressor(compression: str) -> Callable[[bytes], bytes]:
    """The chunk compressor of ``compression`` (zstd level 3, lz4 frame default)."""
    if compression == 'zstd':
        try:
            from compression import zstd  # Python >= 3.14
        except ImportError:
            from backports import zstd  # type: ignore[no-redef]
        return zstd.compress
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.compress
    if compression == 'none':
        return bytes
    raise BagError('', f'unknown compression {compression!r} (one of {", ".join(COMPRESSIONS)})')


def _string(text: str | bytes) -> bytes:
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
        self.bio.write(b'\x89MCAP0\r\n' + _record(0x01, _string('ros2') + _string(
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
        rec = _record(0x03, sid.to_bytes(2, 'little') + _string(name) + _string(encoding)
                      + _string(text))
        self.schemas.append(rec)
        self._append(rec)
        return sid

    def add_channel(self, cid: int, sid: int, topic: str, qos: str) -> None:
        """Add a channel (CDR) with its offered QoS profiles (YAML text) as metadata."""
        meta = _string('offered_qos_profiles') + _string(qos)
        rec = _record(0x04, cid.to_bytes(2, 'little') + sid.to_bytes(2, 'little')
                      + _string(topic) + _string('cdr') + len(meta).to_bytes(4, 'little')
                      + meta)
        self.channels.append(rec)
        self.channel_stats[cid] = 0
        self._append(rec)

    def write(self, cid: int, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message (log and publish time ``timestamp``)."""
        index = self._index.get(cid)
        if index is None:
            index = self._index[cid] = []
        index += (timestamp, self._size)
        self._parts += (_MESSAGE_HEAD.pack(0x05, 22 + len(data), cid, 0, timestamp,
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
            _string(self.compression) + _U64.pack(len(compressed))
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
            self.bio.tell() - chunk_end) + _string(self.compression) + struct.pack(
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
        sub = _string('serialized_metadata') + _string(metadata)
        bio.write(_record(0x0C, _string('rosbag2') + len(sub).to_bytes(4, 'little') + sub))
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
                          + _string('rosbag2')))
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
        tmp.mkdir(mode=0o755)
        self._tmp = tmp
        self._qos_v9 = dump_qos_v9(qos_profiles())
        self._qos_text = _yaml(self._qos_v9).strip()
        self._storage = _McapStorage(tmp / f'{tmp.name}.mcap', self.compression)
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
    try:
        custom = meta['rosbag2_bagfile_information'].get('custom_data') or {}
    except (KeyError, TypeError, AttributeError):
        custom = {}
    return 'tracked' if custom.get(KIND_KEY) == 'tracked' else 'wheeled'
