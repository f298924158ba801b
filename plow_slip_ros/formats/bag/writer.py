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
"""Writing a rosbag2 MCAP bag atomically (this package's own writer, rosbags' record layout).

rosbags' record layout and rosbag2 version 9 metadata with the offered QoS; message
definitions and hashes from rosbags' typestore; a fast message path and zstd or lz4 chunk
compression, into a temporary sibling folder that is renamed at the end, so no partial bag is
ever left.
"""
from __future__ import annotations

import os
import struct
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.metadata import (
    TopicWithMessageCount, bagfile_information, dump_yaml, qos_profiles)
from plow_slip_ros.formats.bag.records import (
    CHANNEL_HEAD, CHUNK_HEAD, MAGIC, MESSAGE_RECORD_HEAD, OPLEN, U32, U64, Opcode, encode_record,
    encode_string)
from plow_slip_ros.formats.bag.schema import jazzy_typestore
from plow_slip_ros.formats.files import atomic_path

#: Chunk compressions of the output bag: MCAP's standard ones (rosbags, ``mcap`` and
#: ``ros2 bag`` read both), or none.
COMPRESSIONS = ('zstd', 'lz4', 'none')
CHUNK_BYTES = 1 << 20      # uncompressed MCAP chunk size [B] at which a chunk is closed
_MESSAGE = int(Opcode.MESSAGE)   # the message record's opcode, packed once per message


def compressor(compression: str) -> Callable[[bytes], bytes]:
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


class McapStorage:
    """An MCAP file in rosbags' record layout with a fast message path and chunk compression.

    Schemas and channels go into the chunk open when they are added and into the summary;
    each chunk has one message index per channel; the summary holds the statistics, the
    chunk indexes and the ``rosbag2`` metadata record's index. A message costs one ``struct``
    pack and a few list appends.
    """

    def __init__(self, path: Path, compression: str) -> None:
        """Create ``path`` (it must not exist) and write the magic and the header record."""
        self.compression = '' if compression == 'none' else compression
        self._compress = compressor(compression)
        self.bio = path.open('xb')
        from importlib.metadata import version
        library = f'rosbags-{version("rosbags")}'
        self.bio.write(MAGIC + encode_record(
            Opcode.HEADER, encode_string('ros2') + encode_string(library)))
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
        self._messages: list[int] = []      # flat (channel, log time, offset) per message

    def _append(self, data: bytes) -> None:
        self._parts.append(data)
        self._size += len(data)

    def add_schema(self, name: str, encoding: str, text: str) -> int:
        """Add a schema (message type); returns its id."""
        sid = len(self.schemas) + 1
        rec = encode_record(Opcode.SCHEMA, sid.to_bytes(2, 'little') + encode_string(name)
                            + encode_string(encoding) + encode_string(text))
        self.schemas.append(rec)
        self._append(rec)
        return sid

    def add_channel(self, cid: int, sid: int, topic: str, qos: str) -> None:
        """Add a channel (CDR) with its offered QoS profiles (YAML text) as metadata."""
        meta = encode_string('offered_qos_profiles') + encode_string(qos)
        rec = encode_record(Opcode.CHANNEL, CHANNEL_HEAD.pack(cid, sid) + encode_string(topic)
                            + encode_string('cdr') + U32.pack(len(meta)) + meta)
        self.channels.append(rec)
        self.channel_stats[cid] = 0
        self._append(rec)

    def write(self, cid: int, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message (log and publish time ``timestamp``)."""
        size = self._size
        self._messages += (cid, timestamp, size)
        self._parts += (MESSAGE_RECORD_HEAD.pack(_MESSAGE, 22 + len(data), cid, 0,
                                                 timestamp, timestamp), data)
        size += 31 + len(data)
        self._size = size
        if size > CHUNK_BYTES:
            self._close_chunk()

    def _chunk_indexes(self) -> tuple[int, int, list[tuple[int, bytes]]]:
        """The open chunk's start and end time and its message indexes, counted.

        One index per channel in the order of the channels' first messages, its entries
        (log time, offset) in the order written; the messages are added to
        :attr:`channel_stats`.
        """
        if not self._messages:
            return 2 ** 63 - 1, 0, []
        table = np.array(self._messages, dtype=np.uint64).reshape(-1, 3)
        cids, first, counts = np.unique(table[:, 0], return_index=True, return_counts=True)
        indexes = []
        for i in np.argsort(first):
            cid = int(cids[i])
            self.channel_stats[cid] += int(counts[i])
            pairs = np.ascontiguousarray(table[table[:, 0] == cid, 1:], dtype='<u8')
            indexes.append((cid, pairs.tobytes()))
        return int(table[:, 1].min()), int(table[:, 1].max()), indexes

    def _close_chunk(self) -> None:
        raw = b''.join(self._parts)
        compressed = self._compress(raw)
        chunk_first, chunk_last, indexes = self._chunk_indexes()
        head = CHUNK_HEAD.pack(chunk_first, chunk_last, len(raw), 0) + \
            encode_string(self.compression) + U64.pack(len(compressed))
        bio = self.bio
        chunk_start = bio.tell()
        # encode_record(Opcode.CHUNK, head + compressed), without copying the records
        bio.write(OPLEN.pack(Opcode.CHUNK, len(head) + len(compressed)) + head)
        bio.write(compressed)
        chunk_end = bio.tell()
        offsets = []
        for cid, pairs in indexes:
            offsets.append(struct.pack('<HQ', cid, bio.tell()))
            bio.write(encode_record(Opcode.MESSAGE_INDEX,
                                    struct.pack('<HI', cid, len(pairs)) + pairs))
        offsets_raw = b''.join(offsets)
        self.chunk_indexes.append(encode_record(Opcode.CHUNK_INDEX, struct.pack(
            '<QQQQI', chunk_first, chunk_last, chunk_start,
            chunk_end - chunk_start, len(offsets_raw)) + offsets_raw + U64.pack(
            bio.tell() - chunk_end) + encode_string(self.compression) + struct.pack(
            '<QQ', len(compressed), len(raw))))
        if indexes:
            self.start = min(self.start, chunk_first)
            self.end = max(self.end, chunk_last)
        self._new_chunk()

    def flush(self) -> None:
        """Close the open chunk (if anything is in it): the counts and times are then whole."""
        if self._size:
            self._close_chunk()

    def close(self, metadata: str) -> None:
        """Last chunk, the rosbag2 metadata record, the summary section and the footer."""
        self.flush()
        bio = self.bio
        metadata_start = bio.tell()
        sub = encode_string('serialized_metadata') + encode_string(metadata)
        bio.write(encode_record(Opcode.METADATA,
                                encode_string('rosbag2') + U32.pack(len(sub)) + sub))
        metadata_end = bio.tell()
        bio.write(encode_record(Opcode.DATA_END, bytes(4)))      # data end, no crc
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
        bio.write(encode_record(Opcode.METADATA_INDEX, struct.pack(
            '<QQ', metadata_start, metadata_end - metadata_start) + encode_string('rosbag2')))
        statistics_start = bio.tell()
        stats = b''.join(struct.pack('<HQ', cid, n) for cid, n in sorted(
            self.channel_stats.items()))
        count = sum(self.channel_stats.values())
        bio.write(encode_record(Opcode.STATISTICS, struct.pack(
            '<QHIIIIQQI', count, len(self.schemas), len(self.channels), 0, 1,
            len(self.chunk_indexes), self.start if count else 0, self.end, len(stats))
            + stats))
        offsets_start = bio.tell()
        groups = ((Opcode.SCHEMA, schema_start, channel_start),
                  (Opcode.CHANNEL, channel_start, chunk_start),
                  (Opcode.CHUNK_INDEX, chunk_start, metadata_index_start),
                  (Opcode.METADATA_INDEX, metadata_index_start, statistics_start),
                  (Opcode.STATISTICS, statistics_start, offsets_start))
        for opcode, begin, stop in groups:
            if begin != stop:
                bio.write(encode_record(Opcode.SUMMARY_OFFSET,
                                        struct.pack('<BQQ', opcode, begin, stop - begin)))
        bio.write(encode_record(Opcode.FOOTER,
                                struct.pack('<QQI', summary_start, offsets_start, 0)))
        bio.write(MAGIC)
        bio.close()

    def abort(self) -> None:
        """Close the file without a summary (the temporary folder is removed anyway)."""
        self.bio.close()


@dataclass(frozen=True)
class Connection:
    """A topic of the output bag."""

    cid: int
    topic: str
    msgtype: str
    digest: str          # RIHS01 type hash ('' for a type the typestore does not know)


class BagWriter:
    """Write a rosbag2 MCAP folder (version 9 metadata, offered QoS) atomically.

    Use as a context manager. The MCAP file is :class:`McapStorage`, its chunks compressed
    with ``compression`` (one of :data:`COMPRESSIONS`, zstd by default); ``metadata.yaml``
    says no compression, as rosbag2 does for chunk compression. Message definitions and type
    hashes come from the ROS 2 Jazzy typestore, or from ``schemas`` (type -> (encoding,
    text), e.g. :attr:`~plow_slip_ros.formats.bag.reader.BagInfo.schemas` of a bag being
    copied) for a type it lacks.
    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 compression: str = 'zstd',
                 schemas: dict[str, tuple[str, str]] | None = None,
                 transient_local: Collection[str] = ()) -> None:
        """Refuse an existing path unless ``overwrite``, or an unknown compression.

        ``transient_local``: the topics offered transient local (latched, e.g.
        ``/tf_static``); every other topic is offered volatile.
        """
        self.path = Path(path)
        if compression not in COMPRESSIONS:
            raise BagError(str(self.path), f'unknown compression {compression!r} (one of '
                                           f'{", ".join(COMPRESSIONS)})')
        if self.path.exists() and not overwrite:
            raise BagError(str(self.path), 'output exists already (remove it or choose '
                                           'another name)')
        self.compression = compression
        self.store = jazzy_typestore()
        self._schemas = dict(schemas or {})
        self._ctx = None
        self._storage: McapStorage | None = None
        self._conns: dict[tuple[str, str], Connection] = {}   # (topic, type) ->
        self._cids: dict[tuple[str, str], int] = {}           # (topic, type) -> channel id
        self._types: dict[str, int] = {}        # msgtype -> schema id
        self._tmp: Path | None = None
        self._qos_v9 = None
        self._qos_text = ''
        self._latched = frozenset(transient_local)
        self._latched_v9 = None
        self._latched_text = ''

    def __enter__(self) -> BagWriter:
        """Open the temporary bag."""
        from rosbags.rosbag2.metadata import dump_qos_v9
        self._ctx = atomic_path(self.path, directory=True)
        tmp = self._ctx.__enter__()
        try:   # an interrupt here must not leave the temporary (``with`` calls no __exit__)
            tmp.mkdir(mode=0o755)
            self._tmp = tmp
            self._qos_v9 = dump_qos_v9(qos_profiles())
            self._qos_text = dump_yaml(self._qos_v9).strip()
            self._latched_v9 = dump_qos_v9(qos_profiles(transient_local=True))
            self._latched_text = dump_yaml(self._latched_v9).strip()
            self._storage = McapStorage(tmp / f'{tmp.name}.mcap', self.compression)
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
        storage = self._storage
        storage.flush()
        counts = storage.channel_stats
        topics: list[TopicWithMessageCount] = [
            {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': (
                                    self._latched_v9 if c.topic in self._latched
                                    else self._qos_v9),
                                'type_description_hash': c.digest},
             'message_count': counts[c.cid]}
            for c in self._conns.values()]
        info = bagfile_information(name, topics, storage.start, storage.end)
        storage.close(dump_yaml(info).strip())
        (self._tmp / 'metadata.yaml').write_text(
            dump_yaml({'rosbag2_bagfile_information': info}), encoding='utf-8')

    def connection(self, topic: str, msgtype: str, msgdef: str | None = None) -> Connection:
        """The connection of ``topic`` and ``msgtype`` (created on first use).

        One channel per topic and type: a topic of two types (a bag being copied may have
        that) gets two channels, never one type's messages under the other's schema.
        """
        conn = self._conns.get((topic, msgtype))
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
            conn = Connection(len(self._conns) + 1, topic, msgtype, digest)
            self._storage.add_channel(conn.cid, sid, topic, self._latched_text
                                      if topic in self._latched else self._qos_text)
            self._conns[topic, msgtype] = conn
            self._cids[topic, msgtype] = conn.cid
        return conn

    def write_raw(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Copy a serialised message."""
        cid = self._cids.get((topic, msgtype))
        if cid is None:
            cid = self.connection(topic, msgtype).cid
        self._storage.write(cid, log_time_ns, data)  # type: ignore[union-attr]

    def write(self, topic: str, msgtype: str, log_time_ns: int, msg: Any) -> None:
        """Serialise and write a rosbags message object."""
        self.write_raw(topic, msgtype, log_time_ns,
                       bytes(self.store.serialize_cdr(msg, msgtype)))
