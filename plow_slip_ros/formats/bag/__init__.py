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
"""Bags: reading (damage-tolerant; MCAP, sqlite3, ROS 1) and writing (atomic MCAP).

The modules, bottom up:

- :mod:`~plow_slip_ros.formats.bag.records`: MCAP opcodes (:class:`Opcode`), the binary
  layouts and the MCAP string;
- :mod:`~plow_slip_ros.formats.bag.damage`: :class:`DamageLog`, the messages lost per topic;
- :mod:`~plow_slip_ros.formats.bag.metadata`: rosbag2's ``metadata.yaml`` as TypedDicts,
  its checked load and its dump;
- :mod:`~plow_slip_ros.formats.bag.schema`: message definitions;
- :mod:`~plow_slip_ros.formats.bag.selection`: which channels are read (topic and type, the
  schema checked, the node's outputs left out);
- :mod:`~plow_slip_ros.formats.bag.scanner`: the damage-tolerant MCAP record scanner;
- :mod:`~plow_slip_ros.formats.bag.info`: :class:`BagInfo`, :class:`RawMessage`;
- :mod:`~plow_slip_ros.formats.bag.rosbags_source`: rosbag2 sqlite3 and ROS 1 bags through
  rosbags, as the same stream;
- :mod:`~plow_slip_ros.formats.bag.reader`: :class:`BagReader`;
- :mod:`~plow_slip_ros.formats.bag.writer`: :class:`BagWriter`.

This module re-exports the public API, so ``from plow_slip_ros.formats.bag import BagReader``
keeps working.
"""
from plow_slip_ros.formats.bag.damage import UNKNOWN_TOPIC, DamageLog
from plow_slip_ros.formats.bag.metadata import (
    METADATA_MAX_BYTES, BagfileInformation, load_metadata, qos_profiles)
from plow_slip_ros.formats.bag.reader import (
    BAG_FILE_SUFFIXES, BagInfo, BagReader, RawMessage)
from plow_slip_ros.formats.bag.records import MAGIC, Opcode
from plow_slip_ros.formats.bag.scanner import CHUNK_MAX_BYTES
from plow_slip_ros.formats.bag.writer import CHUNK_BYTES, COMPRESSIONS, BagWriter

__all__ = ['BAG_FILE_SUFFIXES', 'CHUNK_BYTES', 'CHUNK_MAX_BYTES', 'COMPRESSIONS', 'MAGIC',
           'METADATA_MAX_BYTES', 'UNKNOWN_TOPIC', 'BagInfo', 'BagReader', 'BagWriter',
           'BagfileInformation', 'DamageLog', 'Opcode', 'RawMessage', 'load_metadata',
           'qos_profiles']
