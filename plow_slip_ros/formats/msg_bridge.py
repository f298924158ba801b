"""Serialise rclpy messages deterministically, through rosbags' CDR serialiser.

rclpy's ``serialize_message`` leaves the CDR padding bytes uninitialised, so the same message
can serialise to different bytes from run to run. A bag replay must be byte-identical, so the
outputs that have no hand-written encoder in :mod:`~plow_slip_ros.formats.cdr`
(markers, diagnostics)
are converted field by field into rosbags' message classes, whose serialiser zeroes padding.
"""
from __future__ import annotations

import re
from typing import Any

import numpy as np

_SEQ = re.compile(r'^sequence<([^,>]+)(?:, *\d+)?>$')
_ARR = re.compile(r'^([a-z0-9_]+)\[(\d+)\]$')
_NUMERIC = {'double': np.float64, 'float': np.float32, 'int8': np.int8, 'uint8': np.uint8,
            'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
            'int64': np.int64, 'uint64': np.uint64, 'octet': np.uint8, 'boolean': np.bool_}


def _rosbags_name(rclpy_type: str) -> str:
    pkg, name = rclpy_type.split('/')
    return f'{pkg}/msg/{name}'


class Bridge:
    """Converts rclpy messages to rosbags messages and serialises them."""

    def __init__(self, store: Any = None) -> None:
        """Use ``store`` or the ROS 2 Jazzy typestore."""
        if store is None:
            from rosbags.typesys import Stores, get_typestore
            store = get_typestore(Stores.ROS2_JAZZY)
        self.store = store

    def convert(self, msg: Any, typename: str) -> Any:
        """The rosbags message equal to the rclpy ``msg`` of type ``pkg/msg/Name``."""
        cls = self.store.types[typename]
        values = {}
        for name, ftype in msg.get_fields_and_field_types().items():
            values[name] = self._value(getattr(msg, name), ftype)
        return cls(**values)

    def _value(self, value: Any, ftype: str) -> Any:
        seq = _SEQ.match(ftype)
        arr = _ARR.match(ftype)
        inner = seq.group(1) if seq else (arr.group(1) if arr else None)
        if inner is not None:
            if inner in _NUMERIC:
                return np.array(value, dtype=_NUMERIC[inner])
            return [self._value(v, inner) for v in value]
        if ftype in ('byte', 'char', 'octet'):
            return value[0] if isinstance(value, (bytes, bytearray)) else int(value)
        if '/' in ftype:
            return self.convert(value, _rosbags_name(ftype))
        return value

    def serialize(self, msg: Any, typename: str) -> bytes:
        """Deterministic CDR bytes of the rclpy ``msg``."""
        return bytes(self.store.serialize_cdr(self.convert(msg, typename), typename))
