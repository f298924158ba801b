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
"""Message definitions: the ROS 2 Jazzy typestore the codecs decode, and a bag's checked on it.

A bag names a type and brings its definition (the MCAP schema: ``ros2msg`` text with its
dependencies after ``====`` lines, or ``ros2idl``). The codecs
(:mod:`plow_slip_ros.formats.codec`) decode the ROS 2 Jazzy definition whatever the bag says,
so a channel whose definition differs (fields swapped, renamed, retyped) would be decoded
wrongly: :func:`definition_mismatch` compares the two, field by field down the nested types.
"""
from __future__ import annotations

from typing import Any

#: Schema encodings whose text :func:`definition_mismatch` parses.
DEFINITION_ENCODINGS = ('ros2msg', 'ros2idl')


def jazzy_typestore() -> Any:
    """A new rosbags typestore of the ROS 2 Jazzy message types."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def parse_definition(msgtype: str, encoding: str, text: str) -> dict[str, Any]:
    """The field definitions of ``text`` (``msgtype`` and the dependencies it brings).

    Returns rosbags' ``{type name: (constants, fields)}``.

    Raises:
        ValueError: The encoding is not one of :data:`DEFINITION_ENCODINGS` or the text does
            not parse.
    """
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    try:
        if encoding == 'ros2msg':
            return dict(get_types_from_msg(text, msgtype))
        if encoding == 'ros2idl':
            types: dict[str, Any] = {}
            sep = '=' * 80 + '\n'
            parts = text.split(sep)[1:] if text.startswith(sep + 'IDL: ') else [text]
            for part in parts:
                types.update(get_types_from_idl(part.split('\n', 1)[1] if part.startswith(
                    'IDL: ') else part))
            return types
    except Exception as err:  # noqa: BLE001 - rosbags' parser raises several kinds
        raise ValueError(f'its {encoding} definition does not parse '
                         f'({type(err).__name__})') from err
    raise ValueError(f'its schema encoding {encoding!r} is not a message definition')


def _describe(desc: Any) -> str:
    """A field descriptor in .msg words: ``float64``, ``geometry_msgs/msg/Vector3[3]``."""
    kind, spec = desc
    name = getattr(kind, 'name', str(kind))
    if name == 'BASE':
        return spec[0] + (f'<={spec[1]}' if spec[1] else '')
    if name == 'NAME':
        return spec
    inner = _describe(spec[0])
    if name == 'ARRAY':
        return f'{inner}[{spec[1]}]'
    return f'{inner}[{"<=" + str(spec[1]) if spec[1] else ""}]'


def _nested(desc: Any) -> str | None:
    """The message type a field holds (itself or as elements), None for a base type."""
    kind, spec = desc
    name = getattr(kind, 'name', str(kind))
    if name == 'NAME':
        return spec
    if name in ('ARRAY', 'SEQUENCE'):
        return _nested(spec[0])
    return None


def definition_mismatch(store: Any, msgtype: str, encoding: str, text: str) -> str | None:
    """How a bag's definition of ``msgtype`` differs from ``store``'s; None when it does not.

    Fields are compared in order by name and type (base type, array length, sequence bound,
    nested type), the nested types recursively as far as the bag defines them (a dependency
    the text leaves out is taken as the store's). Constants are not compared (they are not
    on the wire). An empty definition cannot be checked and is taken as the store's; an
    unparsable one is a mismatch.
    """
    if not text.strip():
        return None
    try:
        theirs = parse_definition(msgtype, encoding, text)
    except ValueError as err:
        return str(err)
    seen: set[str] = set()
    todo = [msgtype]
    while todo:
        name = todo.pop(0)
        if name in seen or name not in theirs or name not in store.fielddefs:
            continue
        seen.add(name)
        mine, bag = store.fielddefs[name][1], theirs[name][1]
        for i, ((want, wdesc), (have, hdesc)) in enumerate(zip(mine, bag), 1):
            if want != have:
                return f'field {i} of {name} is {have!r}, expected {want!r}'
            if _describe(wdesc) != _describe(hdesc):
                return f'{name}.{want} is {_describe(hdesc)}, expected {_describe(wdesc)}'
            nested = _nested(wdesc)
            if nested is not None:
                todo.append(nested)
        if len(mine) != len(bag):
            return f'{name} has {len(bag)} fields, expected {len(mine)}'
    return None
