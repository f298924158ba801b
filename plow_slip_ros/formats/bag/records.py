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
"""MCAP records: the opcodes, the binary layouts and the MCAP string, shared by reader and writer.

An MCAP file is the magic, then records ``opcode (u8) | length (u64) | body`` and the magic
again (https://mcap.dev/spec). Strings are ``u32 length | UTF-8 bytes``; integers little
endian. The reader (:mod:`plow_slip_ros.formats.bag.scanner`) and the writer
(:mod:`plow_slip_ros.formats.bag.writer`) take every layout from here.
"""
from __future__ import annotations

import struct
from enum import IntEnum
from typing import Any

#: The first and last eight bytes of an MCAP file.
MAGIC = b'\x89MCAP0\r\n'


class Opcode(IntEnum):
    """The MCAP record opcodes (0x80 and above are private records, skipped by readers)."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F
    PRIVATE = 0x80


def is_unknown_opcode(op: int) -> bool:
    """True for an opcode neither standard nor private: 0 and 0x10..0x7F (damage)."""
    return op == 0 or 0x10 <= op < Opcode.PRIVATE


#: A record's opcode and body length.
OPLEN = struct.Struct('<BQ')
U16 = struct.Struct('<H')
U32 = struct.Struct('<I')
U64 = struct.Struct('<Q')
#: Chunk body start: message start time, end time, uncompressed size, uncompressed CRC.
CHUNK_HEAD = struct.Struct('<QQQI')
#: Message body start: channel id, sequence, log time, publish time.
MESSAGE_HEAD = struct.Struct('<HIQQ')
#: Message body start read as the message's key: channel id, log time (sequence skipped).
MESSAGE_KEY = struct.Struct('<H4xQ')
#: A whole message record's head: opcode, length, then :data:`MESSAGE_HEAD`.
MESSAGE_RECORD_HEAD = struct.Struct('<BQHIQQ')
#: Channel body start: channel id, schema id.
CHANNEL_HEAD = struct.Struct('<HH')
#: The footer record and its body: opcode, length, summary start, offset start, CRC.
FOOTER = struct.Struct('<BQQQI')
#: A message index entry: log time, offset in the chunk's records.
INDEX_ENTRY = struct.Struct('<QQ')


class MalformedRecord(Exception):
    """A record that does not parse (the scanner turns it into damage)."""


def encode_string(text: str | bytes) -> bytes:
    """The MCAP string: u32 length + UTF-8 bytes."""
    data = text.encode() if isinstance(text, str) else text
    return len(data).to_bytes(4, 'little') + data


def decode_string(buf: bytes, off: int, end: int) -> tuple[str, int]:
    """The MCAP string at ``buf[off:]`` (not past ``end``) and the offset after it.

    Raises:
        MalformedRecord: The length runs past ``end`` or the bytes are not UTF-8.
    """
    if off + 4 > end:
        raise MalformedRecord('string length past the record')
    (n,) = U32.unpack_from(buf, off)
    off += 4
    if off + n > end:
        raise MalformedRecord('string past the record')
    try:
        return buf[off:off + n].decode('utf-8'), off + n
    except UnicodeDecodeError as err:
        raise MalformedRecord('string is not UTF-8') from err


def encode_record(opcode: int, body: bytes) -> bytes:
    """One record: opcode, body length (u64), body."""
    return bytes((opcode,)) + U64.pack(len(body)) + body


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to 40 characters (for one-line error messages)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + '...'
