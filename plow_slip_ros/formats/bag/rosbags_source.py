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
"""The field's older bags through rosbags: rosbag2 sqlite3 (``.db3``) and ROS 1 (``.bag``).

:class:`RosbagsSource` reads them with ``rosbags.rosbag2.Reader`` and ``rosbags.rosbag1.Reader``
and yields the same stream as the MCAP reader: (topic, log time, CDR bytes of the ROS 2
message). A sqlite3 bag holds CDR already. A ROS 1 bag is converted message by message with
rosbags' ``ros1_to_cdr``, on a typestore of the bag's own definitions (``rosbags.rosbag1``
names the types the ROS 2 way, ``geometry_msgs/msg/WrenchStamped``) with the ROS 2
``std_msgs/msg/Header`` (no ``seq``: rosbags drops it), so geometry_msgs/WrenchStamped,
nav_msgs/Odometry, sensor_msgs/Imu, sensor_msgs/JointState, geometry_msgs/Twist(Stamped)
become their ROS 2 counterparts byte for byte. Each channel's definition is given the ROS 2
way (``ros2msg``), so the schema check of
:func:`~plow_slip_ros.formats.bag.selection.select_channels` applies to both formats: a ROS 1
type whose layout is not the ROS 2 one is refused as a schema mismatch.

ROS 1 chunks (bz2, lz4) are decompressed at most to
:data:`~plow_slip_ros.formats.bag.scanner.CHUNK_MAX_BYTES` (rosbags alone would expand them
whole); a larger chunk, a message that does not convert and a read that fails midway are
damage (:class:`~plow_slip_ros.formats.bag.damage.DamageLog`).
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.damage import DamageLog
from plow_slip_ros.formats.bag.info import BagInfo, RawMessage
from plow_slip_ros.formats.bag.scanner import CHUNK_MAX_BYTES
from plow_slip_ros.formats.bag.schema import jazzy_typestore
from plow_slip_ros.formats.bag.selection import ChannelInfo

#: The storages read here: rosbag2's sqlite3 plugin and ROS 1 bag files (version 2.0).
FOREIGN_STORAGES = ('sqlite3', 'ros1')
#: ROS 2 types whose definitions a ROS 1 bag's typestore takes from ROS 2 Jazzy.
ROS2_BUILTINS = ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time',
                 'builtin_interfaces/msg/Duration')


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


class ChunkTooLarge(Exception):
    """A ROS 1 chunk expands beyond the cap (raised inside rosbags' reader)."""


def bounded(decompress_to: Callable[[bytes, int], bytes], cap: int) -> Callable[[bytes], bytes]:
    """A ROS 1 chunk decompressor that refuses to expand beyond ``cap`` bytes.

    ``decompress_to(data, limit)`` decompresses at most ``limit`` bytes.
    """
    def decompress(data: bytes) -> bytes:
        out = decompress_to(data, cap + 1)
        if len(out) > cap:
            raise ChunkTooLarge(f'a chunk expands beyond the cap of {cap} bytes (not '
                                'expanded)')
        return out
    return decompress


def _bz2_to(data: bytes, limit: int) -> bytes:
    import bz2
    return bz2.BZ2Decompressor().decompress(data, max_length=limit)


def _lz4_to(data: bytes, limit: int) -> bytes:
    import lz4.frame
    return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit)


class RosbagsSource:
    """A rosbag2 sqlite3 folder or a ROS 1 ``.bag`` file, read through rosbags.

    Attributes:
        info: The bag's topics, schemas (ROS 2 definitions) and channels.
        file_path: The storage file (the first ``.db3`` of a folder).
    """

    def __init__(self, path: Path, storage: str, files: list[Path], *,
                 max_chunk_bytes: int = CHUNK_MAX_BYTES) -> None:
        """Open the bag once to read its connections.

        Raises:
            BagError: rosbags cannot open it (one line).
        """
        if storage not in FOREIGN_STORAGES:
            raise BagError(str(path), f'storage {storage!r} is not read by rosbags here')
        self.path = path
        self.storage = storage
        self.files = files
        self.file_path = files[0] if files else path
        self.max_chunk_bytes = max_chunk_bytes
        self._convert: dict[str, Callable[[bytes], bytes]] = {}
        with contextlib.closing(self._reader()) as reader:
            self.info = self._info(reader)

    def _reader(self) -> Any:
        """A rosbags reader of the bag, opened."""
        from rosbags.rosbag1 import Reader as Reader1
        from rosbags.rosbag2 import Reader as Reader2
        try:
            reader = Reader1(self.path) if self.storage == 'ros1' else Reader2(self.path)
            reader.open()
        except Exception as err:  # noqa: BLE001 - rosbags, sqlite3 and OS errors alike
            kind = 'ROS 1 bag' if self.storage == 'ros1' else 'rosbag2 sqlite3 bag'
            raise BagError(str(self.path), f'cannot read the {kind}: {_one_line(err)}') \
                from err
        if self.storage == 'ros1':
            self._bound_chunks(reader)
        return reader

    def _bound_chunks(self, reader: Any) -> None:
        """Replace rosbags' chunk decompressors by ones bounded by the cap."""
        from rosbags.rosbag1.reader import Compression, decompressors
        kinds = {id(decompressors[Compression.BZ2.value]): _bz2_to,
                 id(decompressors[Compression.LZ4.value]): _lz4_to}
        for pos, chunk in list(reader.chunks.items()):
            to = kinds.get(id(chunk.decompressor))
            if to is not None:
                reader.chunks[pos] = chunk._replace(
                    decompressor=bounded(to, self.max_chunk_bytes))
            elif chunk.datasize > self.max_chunk_bytes:
                reader.chunks[pos] = chunk._replace(decompressor=bounded(
                    lambda data, limit: data[:limit], self.max_chunk_bytes))

    def _info(self, reader: Any) -> BagInfo:
        """Topics, schemas and channels; for ROS 1 the converters to ROS 2 CDR."""
        store = self._ros1_store(reader) if self.storage == 'ros1' else None
        topics: dict[str, str] = {}
        schemas: dict[str, tuple[str, str]] = {}
        channels = []
        for conn in reader.connections:
            if store is not None:
                encoding = 'ros2msg'
                text = store.generate_msgdef(conn.msgtype, ros_version=2)[0]
                if conn.msgtype not in self._convert:
                    self._convert[conn.msgtype] = _ros1_converter(store, conn.msgtype)
            else:
                fmt = getattr(conn.msgdef.format, 'name', '')
                encoding = {'MSG': 'ros2msg', 'IDL': 'ros2idl'}.get(fmt, '')
                text = conn.msgdef.data if encoding else ''
            topics.setdefault(conn.topic, conn.msgtype)
            schemas.setdefault(conn.msgtype, (encoding or 'ros2msg', text))
            channels.append(ChannelInfo(conn.id, conn.topic, conn.msgtype, encoding, text,
                                        conn.msgcount))
        if not channels:
            raise BagError(str(self.path), 'the bag has no topics')
        channels.sort(key=lambda c: c.id)
        return BagInfo(self.path, self.file_path, topics, schemas, reader.message_count,
                       channels=tuple(channels))

    def _ros1_store(self, reader: Any) -> Any:
        """The bag's own definitions, with ROS 2's Header, time and duration."""
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
        types: dict[str, Any] = {}
        for conn in reader.connections:
            try:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except Exception as err:  # noqa: BLE001 - rosbags' parser raises several kinds
                raise BagError(str(self.path), f'the ROS 1 definition of {conn.msgtype} does '
                                               f'not parse ({_one_line(err)})') from err
        jazzy = jazzy_typestore()
        for name in ROS2_BUILTINS:
            types[name] = jazzy.fielddefs[name]
        store = get_typestore(Stores.EMPTY)
        try:
            store.register(types)
        except Exception as err:  # noqa: BLE001
            raise BagError(str(self.path), 'the ROS 1 definitions do not register '
                                           f'({_one_line(err)})') from err
        return store

    @property
    def data_bytes(self) -> int:
        """Bytes of the storage files."""
        return sum(f.stat().st_size for f in self.files) if self.files else \
            os.stat(self.path).st_size

    def messages(self, damage: DamageLog, channels: Collection[int] | None,
                 topics: Collection[str] | None) -> Iterator[RawMessage]:
        """The messages in log-time order as ROS 2 CDR; damage into ``damage``."""
        with contextlib.closing(self._reader()) as reader:
            conns = [c for c in reader.connections
                     if (channels is None or c.id in channels)
                     and (topics is None or c.topic in topics)]
            if not conns:
                return
            stream = reader.messages(connections=conns)
            seen = dict.fromkeys((c.id for c in conns), 0)
            while True:
                try:
                    conn, t, data = next(stream)
                except StopIteration:
                    return
                except Exception as err:  # noqa: BLE001 - a failing read ends the bag
                    damage.add(None, 0, f'reading stopped: {_one_line(err)}')
                    for c in conns:     # the rest is lost, counted on its topics
                        damage.add(c.topic, max(0, c.msgcount - seen[c.id]), None)
                    return
                seen[conn.id] += 1
                convert = self._convert.get(conn.msgtype)
                if convert is not None:
                    try:
                        data = convert(data)
                    except Exception as err:  # noqa: BLE001 - any failure is this message's
                        damage.add(conn.topic, 1, f'a {conn.topic} message does not convert '
                                                  f'from ROS 1 ({type(err).__name__})')
                        continue
                yield RawMessage(conn.topic, conn.msgtype, t, bytes(data))


def _ros1_converter(store: Any, msgtype: str) -> Callable[[bytes], bytes]:
    """ROS 1 bytes -> ROS 2 CDR (little endian) of ``msgtype`` on ``store``."""
    def convert(data: bytes) -> bytes:
        return store.ros1_to_cdr(data, msgtype)
    return convert
