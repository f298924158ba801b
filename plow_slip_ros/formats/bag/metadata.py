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
"""rosbag2's ``metadata.yaml``: its fields as TypedDicts, the checked load, the dump.

rosbag2 writes ``rosbag2_bagfile_information`` (version 9 here) beside the storage files;
:func:`load_metadata` reads one safely and checks what the reader relies on,
:func:`bagfile_information` builds the one the writer writes, :func:`dump_yaml` is the YAML
both it and the MCAP metadata record use.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TypedDict

import yaml

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag.records import short_repr

#: Largest ``metadata.yaml`` read [bytes] (rosbag2 writes a few kB per topic).
METADATA_MAX_BYTES = 1 << 20
#: The rosbag2 storage plugins read: MCAP (this package's scanner) and sqlite3 (rosbags).
STORAGES = ('mcap', 'sqlite3')


class Nanoseconds(TypedDict):
    """``duration``: a span [ns]."""

    nanoseconds: int


class TimePoint(TypedDict):
    """``starting_time``: a time [ns since the Unix epoch]."""

    nanoseconds_since_epoch: int


class TopicMetadata(TypedDict, total=False):
    """One topic: name, type, serialisation, offered QoS (version 9: a list), type hash."""

    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: Any
    type_description_hash: str


class TopicWithMessageCount(TypedDict):
    """A topic and how many messages it has."""

    topic_metadata: TopicMetadata
    message_count: int


class FileInformation(TypedDict):
    """One storage file: path, start, duration, messages."""

    path: str
    starting_time: TimePoint
    duration: Nanoseconds
    message_count: int


class BagfileInformation(TypedDict, total=False):
    """``rosbag2_bagfile_information``: every key optional on reading (checked where used)."""

    version: int
    storage_identifier: str
    relative_file_paths: list[str]
    duration: Nanoseconds
    starting_time: TimePoint
    message_count: int
    topics_with_message_count: list[TopicWithMessageCount]
    compression_format: str
    compression_mode: str
    files: list[FileInformation]
    custom_data: dict[str, str] | None
    ros_distro: str


def load_metadata(folder: Path) -> tuple[dict[str, Any], list[Path]]:
    """The ``rosbag2_bagfile_information`` of ``folder/metadata.yaml`` and its files, checked.

    A safe YAML load of at most :data:`METADATA_MAX_BYTES`. ``relative_file_paths`` (absent:
    the folder's storage files) must be file names inside the folder that exist;
    ``storage_identifier`` absent (``mcap``) or one of :data:`STORAGES`; ``custom_data``
    absent or a mapping.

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
    if storage not in (None, *STORAGES):
        raise BagError(str(folder), f'storage {short_repr(storage)} is not supported (one of '
                                    f'{", ".join(STORAGES)})')
    custom = info.get('custom_data')
    if custom is not None and not isinstance(custom, dict):
        raise bad(f'custom_data is not a mapping ({short_repr(custom)})')
    names = info.get('relative_file_paths')
    if names is None:
        names = []
    if not isinstance(names, list):
        raise bad(f'relative_file_paths is not a list ({short_repr(names)})')
    files = []
    for i, entry in enumerate(names, 1):
        name = entry.get('path') if isinstance(entry, dict) else entry
        if not isinstance(name, str) or not name.strip() or '\x00' in name:
            raise bad(f'relative_file_paths entry {i} is not a file name ({short_repr(entry)})')
        norm = os.path.normpath(name)
        if os.path.isabs(norm) or norm == '..' or norm.startswith('..' + os.sep):
            raise bad(f'relative_file_paths entry {i} {short_repr(name)} is outside the bag '
                      'folder')
        path = folder / norm
        if not path.is_file():
            raise BagError(str(folder), f'the file {short_repr(name)} named in metadata.yaml is '
                                        'missing')
        files.append(path)
    return info, files


def qos_profiles(reliable: bool = True, depth: int = 10, transient_local: bool = False) -> list:
    """Offered QoS of one connection for metadata.yaml (what ``ros2 bag play`` reads).

    ``transient_local``: a latched topic such as ``/tf_static`` (tf2's listeners subscribe
    transient local and do not match a volatile publisher).
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    inf = QosTime(9223372036, 854775807)
    rel = QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT
    durability = QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE
    return [Qos(QosHistory.KEEP_LAST, depth, rel, durability, inf, inf,
                QosLiveliness.AUTOMATIC, inf, False)]


class SafeBlockDumper(getattr(yaml, 'CSafeDumper', yaml.SafeDumper)):  # type: ignore[misc]
    """Safe YAML (libyaml's emitter when PyYAML has it) that writes repeated values out."""

    def ignore_aliases(self, data: Any) -> bool:
        """No anchors and aliases: every topic lists its own QoS."""
        return True


def dump_yaml(data: Any) -> str:
    """Block-style YAML, keys sorted."""
    return yaml.dump(data, Dumper=SafeBlockDumper, default_flow_style=False, width=1000)


def bagfile_information(file_name: str, topics: list[TopicWithMessageCount], start_ns: int,
                        end_ns: int) -> BagfileInformation:
    """The ``rosbag2_bagfile_information`` of a one-file MCAP bag the writer made.

    ``start_ns``, ``end_ns``: first and last log time; the duration is ``end - start``, and
    start and duration are 0 for a bag without messages. Chunk compression is not rosbag2's
    file or message compression, so ``compression_format`` is empty (as rosbag2 writes it).
    """
    count = sum(t['message_count'] for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start) if count else 0
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': topics,
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': None,
        'ros_distro': 'rosbags',
    }
