"""rosbag2 bags: reading (damage-tolerant) and writing (atomic), split as mcap and rosbags do.

The modules, bottom up:

- :mod:`~plow_slip_ros.formats.bag.records`: MCAP opcodes (:class:`Opcode`), the binary
  layouts and the MCAP string;
- :mod:`~plow_slip_ros.formats.bag.damage`: :class:`DamageLog`, the messages lost per topic;
- :mod:`~plow_slip_ros.formats.bag.metadata`: rosbag2's ``metadata.yaml`` as TypedDicts,
  its checked load and its dump;
- :mod:`~plow_slip_ros.formats.bag.schema`: message definitions;
- :mod:`~plow_slip_ros.formats.bag.scanner`: the damage-tolerant MCAP record scanner;
- :mod:`~plow_slip_ros.formats.bag.reader`: :class:`BagReader`;
- :mod:`~plow_slip_ros.formats.bag.writer`: :class:`BagWriter`.

This module re-exports the public API, so ``from plow_slip_ros.formats.bag import BagReader``
keeps working.
"""
from plow_slip_ros.formats.bag.damage import UNKNOWN_TOPIC, DamageLog
from plow_slip_ros.formats.bag.metadata import (
    METADATA_MAX_BYTES, BagfileInformation, load_metadata, qos_profiles)
from plow_slip_ros.formats.bag.reader import BagInfo, BagReader, RawMessage
from plow_slip_ros.formats.bag.records import MAGIC, Opcode
from plow_slip_ros.formats.bag.scanner import CHUNK_MAX_BYTES
from plow_slip_ros.formats.bag.writer import CHUNK_BYTES, COMPRESSIONS, BagWriter

__all__ = ['CHUNK_BYTES', 'CHUNK_MAX_BYTES', 'COMPRESSIONS', 'MAGIC', 'METADATA_MAX_BYTES',
           'UNKNOWN_TOPIC', 'BagInfo', 'BagReader', 'BagWriter', 'BagfileInformation',
           'DamageLog', 'Opcode', 'RawMessage', 'load_metadata', 'qos_profiles']
