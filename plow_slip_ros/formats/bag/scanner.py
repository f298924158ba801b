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
"""The damage-tolerant MCAP scanner: the records of a data section in file order.

:class:`RecordScanner` reads an MCAP file's records itself (not through the ``mcap``
library's reader, which stops at the first bad record): chunks are decompressed (bounded by
the size they declare and by :data:`CHUNK_MAX_BYTES`) and CRC-checked, their messages checked
against the chunk's message indexes, and every damaged record is logged in a
:class:`~plow_slip_ros.formats.bag.damage.DamageLog` and skipped.
"""
from __future__ import annotations

import struct
import zlib
from itertools import chain, repeat
from typing import Any, Iterable, Iterator

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.damage import DamageLog
from plow_slip_ros.formats.bag.records import (
    CHANNEL_HEAD, CHUNK_HEAD, MESSAGE_KEY, OPLEN, U16, U32, U64, MalformedRecord,
    Opcode, decode_string, is_unknown_opcode, short_repr)

#: Largest chunk decompressed [bytes]: rosbag2 writes chunks of about 1 MB, a message larger
#: than that gets a chunk of its own (a camera image, a point cloud: some MB). A chunk that
#: declares more is damage (a decompression bomb, or a broken size), refused before it is
#: expanded; no chunk is ever expanded beyond the size it declares.
CHUNK_MAX_BYTES = 1 << 26
#: Unknown records in one chunk after which the rest of it is taken for garbage (a chunk of
#: zeros is millions of empty records of opcode 0).
MAX_UNKNOWN_RECORDS = 16


class RecordScanner:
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

    def __init__(self, f: Any, end: int, damage: DamageLog, summary: Any, *,
                 max_chunk_bytes: int = CHUNK_MAX_BYTES) -> None:
        """Scan the open file ``f`` up to byte ``end``; ``summary``: the ``mcap`` one or None.

        A chunk declaring more than ``max_chunk_bytes`` uncompressed is damage, not expanded.
        """
        self.f = f
        self.max_chunk_bytes = max_chunk_bytes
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
        # a sound chunk's messages before they are checked: offset -> (channel id, log time)
        # and the payloads in the same order (see _release)
        self._keys: dict[int, tuple[int, int]] = {}
        self._datas: list[bytes] = []
        self._index: dict[int, dict[int, int]] = {}     # channel id -> {offset: log time}
        self._entries = 0           # entries of the held chunk's message indexes
        self._zstd: Any = None      # the zstd decompressor, made on first use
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
        self._keys = {}
        self._datas = []
        self._index = {}
        self._entries = 0
        self._chunk_damaged = damaged_reason is not None
        if damaged_reason is not None:
            self.damage.add(None, 0, damaged_reason)

    def _release(self) -> Iterable[tuple[tuple[int, int], bytes]]:
        """The held chunk's messages ``((channel, log time), data)`` that match its index.

        What does not match is counted. The common case, a sound chunk whose message indexes
        list exactly its messages (every offset once, at its log time, on its channel) of
        known channels, is checked by comparing two dicts and delivers every message;
        anything else takes the message-by-message check (:meth:`_check`).
        """
        held, index = self._held, self._index
        if held is None:
            return []
        self._held = None
        keys = self._keys
        if keys and not held and not self._chunk_damaged and self._entries == len(keys) \
                and index.keys() <= self.channels.keys():
            listed = {}
            for cid, entries in index.items():
                listed.update(zip(entries, zip(repeat(cid), entries.values())))
            if listed == keys:
                delivered = self.delivered
                for cid, entries in index.items():
                    delivered[cid] = delivered.get(cid, 0) + len(entries)
                return zip(keys.values(), self._datas)
        if keys:
            held.extend((cid, t, data, off) for (off, (cid, t)), data in
                        zip(keys.items(), self._datas))
        return self._check(held, index)

    def _check(self, held: list[tuple[int, int, bytes, int]],
               index: dict[int, dict[int, int]]) -> Iterator[tuple[tuple[int, int], bytes]]:
        """The messages of ``held`` that match ``index``, one by one; count the rest."""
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
            yield (cid, t), data
        for cid, entries in sorted(index.items()):
            if entries:
                topic = self.topic(cid)
                reason = None if self._chunk_damaged else \
                    f'{where}: {len(entries)} {topic} message(s) unreadable'
                self.damage.add(topic, len(entries), reason)
                self.attributed[cid] = self.attributed.get(cid, 0) + len(entries)

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Every readable message ``(channel id, log time, data)``, in file order."""
        for (cid, t), data in chain.from_iterable(self.batches()):
            yield cid, t, data

    def batches(self) -> Iterator[Iterable[tuple[tuple[int, int], bytes]]]:
        """:meth:`messages` a chunk at a time, as ``((channel id, log time), data)``.

        Iterate each batch whole before the next is read: its damage is counted while it is
        iterated.
        """
        f = self.f
        pos = 8
        while pos + OPLEN.size <= self.end:
            f.seek(pos)
            op, length = OPLEN.unpack(f.read(OPLEN.size))
            nxt = pos + OPLEN.size + length
            if nxt > self.end:
                yield self._release()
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
            if op == Opcode.MESSAGE_INDEX:
                self._message_index(f.read(length))
                pos = nxt
                continue
            if self._held is not None:
                yield self._release()
            if op == Opcode.DATA_END:
                break
            if op == Opcode.CHUNK:
                self._chunk(pos, f.read(length))
            elif op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                yield self._single(pos, OPLEN.pack(op, length) + f.read(length))
            elif is_unknown_opcode(op):
                # a chunk whose opcode was hit, perhaps: its message indexes count the loss
                self._hold(pos, None, f'unknown record (opcode 0x{op:02x}) at byte {pos}')
            pos = nxt
        yield self._release()
        if pos + OPLEN.size > self.end and pos < self.end and self.summary is None:
            self.cut = f'{self.end - pos} bytes of a record at byte {pos}'

    def _single(self, pos: int, record: bytes) -> list[tuple[tuple[int, int], bytes]]:
        """The message of a record outside any chunk (none for a schema or a channel)."""
        keys: dict[int, tuple[int, int]] = {}
        datas: list[bytes] = []
        try:
            self._records(record, pos, keys, datas)
        except MalformedRecord as err:
            self.damage.add(None, 1, f'record at byte {pos}: {err}')
        out = []
        for key, data in zip(keys.values(), datas):
            cid = key[0]
            if cid not in self.channels:
                self.damage.add(None, 1, f'message of unknown channel {cid} at byte {pos}')
                continue
            self.delivered[cid] = self.delivered.get(cid, 0) + 1
            out.append((key, data))
        return out

    def _message_index(self, body: bytes) -> None:
        """A message index of the held chunk: offset and log time of each message."""
        if self._held is None or len(body) < 6:
            return
        (cid,) = U16.unpack_from(body, 0)
        (n,) = U32.unpack_from(body, 2)
        entries = self._index.setdefault(cid, {})
        count = (min(6 + n, len(body)) - 6) // 16     # whole entries in the record
        if count > 0:
            flat = struct.unpack_from(f'<{2 * count}Q', body, 6)    # (log time, offset)...
            entries.update(zip(flat[1::2], flat[0::2]))
            self._entries += count

    def _chunk(self, pos: int, body: bytes) -> None:
        """Hold the messages of a chunk (none when it is damaged)."""
        where = f'chunk at byte {pos}'
        try:
            _, _, size, crc = CHUNK_HEAD.unpack_from(body, 0)
            compression, off = decode_string(body, CHUNK_HEAD.size, len(body))
            (n,) = U64.unpack_from(body, off)
            data = body[off + 8:off + 8 + n]
            if off + 8 + n != len(body):
                raise MalformedRecord('records length does not match the record')
        except (struct.error, MalformedRecord) as err:
            return self._hold(pos, None, f'{where} is malformed ({err})')
        if size > self.max_chunk_bytes:
            return self._hold(pos, None, f'{where} claims {size} bytes uncompressed, more '
                                         f'than the cap of {self.max_chunk_bytes} (not '
                                         'expanded)')
        try:
            raw = self._decompress(compression, data, size)
        except BagError as err:
            raise BagError(self.damage.label, err.reason) from err
        except Exception as err:  # noqa: BLE001 - any failure of the codec is damage
            return self._hold(pos, None, f'{where} does not decompress ({type(err).__name__})')
        if raw is None:
            return self._hold(pos, None, f'{where} has unknown compression '
                                         f'{short_repr(compression)}')
        if len(raw) != size:
            return self._hold(pos, None, f'{where} decompresses to {len(raw)} bytes, not '
                                         f'{size}')
        if crc and zlib.crc32(raw) != crc:
            return self._hold(pos, None, f'{where} fails its CRC check')
        self._hold(pos, [])
        try:
            self._records(raw, pos, self._keys, self._datas)
        except MalformedRecord as err:
            self.damage.add(None, 0, f'{where}: {err}; the rest of the chunk is lost')
            self._chunk_damaged = True

    def _decompress(self, compression: str, data: bytes, size: int) -> bytes | None:
        """:func:`decompress`, in one call when the zstd frame declares the chunk's size.

        The one-shot decompression allocates the size the frame declares, which is then the
        chunk's, checked against the cap; any other frame takes the bounded stream.
        """
        if compression == 'zstd':
            import zstandard
            if zstandard.frame_content_size(data) == size:
                if self._zstd is None:
                    self._zstd = zstandard.ZstdDecompressor()
                return self._zstd.decompress(data)
        return decompress(compression, data, size)

    def _records(self, buf: bytes, pos: int, keys: dict[int, tuple[int, int]],
                 datas: list[bytes]) -> None:
        """The messages in ``buf`` into ``keys`` (offset -> (channel, log time)) and ``datas``.

        ``buf``: a chunk's records or one record (``pos``: its byte in the file); schemas and
        channels are kept. The messages before a malformed record stay in ``keys`` and
        ``datas``.

        Raises:
            MalformedRecord: a record does not parse (the rest of ``buf`` is not read).
        """
        off = 0
        total = len(buf)
        unknown = 0
        oplen = OPLEN.unpack_from
        message_key = MESSAGE_KEY.unpack_from
        append = datas.append
        while off < total:
            if off + 9 > total:
                raise MalformedRecord(f'record at +{off} cut')
            op, length = oplen(buf, off)
            start = off + 9
            end = start + length
            if end > total:
                raise MalformedRecord(f'record at +{off} runs past its container')
            if op == 5 and length >= 22:            # a message: the hot path
                keys[off] = message_key(buf, start)
                append(buf[start + 22:end])
                off = end
                continue
            try:
                if op == Opcode.MESSAGE:
                    raise MalformedRecord(f'message at +{off} too short')
                if op == Opcode.SCHEMA:
                    (sid,) = U16.unpack_from(buf, start)
                    name, o = decode_string(buf, start + 2, end)
                    enc, o = decode_string(buf, o, end)
                    (n,) = U32.unpack_from(buf, o)
                    if o + 4 + n > end:
                        raise MalformedRecord(f'schema at +{off} past its record')
                    self.schemas[sid] = (name, enc,
                                         buf[o + 4:o + 4 + n].decode('utf-8', 'replace'))
                elif op == Opcode.CHANNEL:
                    cid, sid = CHANNEL_HEAD.unpack_from(buf, start)
                    topic, _ = decode_string(buf, start + 4, end)
                    self.channels.setdefault(cid, (topic, sid))
                elif is_unknown_opcode(op):
                    unknown += 1
                    if unknown > MAX_UNKNOWN_RECORDS:
                        raise MalformedRecord(f'more than {MAX_UNKNOWN_RECORDS} unknown '
                                              f'records (at +{off}): not MCAP records')
                    self.damage.add(None, 0, f'unknown record (opcode 0x{op:02x}) at +{off} '
                                             f'of the record at byte {pos}')
                    self._chunk_damaged = True
            except struct.error as err:
                raise MalformedRecord(f'record at +{off} is malformed') from err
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


def decompress(compression: str, data: bytes, size: int) -> bytes | None:
    """A chunk's records, at most ``size + 1`` bytes of them; None for an unknown compression.

    Decompression stops one byte past the size the chunk declares (a longer result is
    damage, said by its length), whatever the compressed frame claims: zstd's one-shot
    ``decompress`` allocates the frame's own content size, so a stream reader is used.
    """
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        reader = zstandard.ZstdDecompressor().stream_reader(data)
        parts: list[bytes] = []
        got = 0
        while got <= size:
            part = reader.read(size + 1 - got)
            if not part:
                break
            parts.append(part)
            got += len(part)
        return b''.join(parts)
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError as err:
            raise BagError('', 'lz4-compressed chunks need the lz4 package') from err
        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    return None
