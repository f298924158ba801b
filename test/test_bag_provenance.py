"""Where a bag's data came from: channels by topic AND type, schemas checked, outputs, bombs.

The attack bags of issue 23, each built in ``tmp_path`` from a 1 s simulated bag, each ending
as a clean replay of the right data, a reported skip, or exit 2 with one line:

- a second ``/hitch/wrench`` channel of type TwistStamped: skipped and reported, the replay
  equal to the one of the bag without it;
- a WrenchStamped schema with torque before force, and one redefined as float32: the channel
  refused as a schema mismatch (not as damage), exit 2 since the wrench is required; on an
  optional input a reported skip;
- a bag that already holds the node's outputs (a replay's output replayed): they are left
  out and said so, the new output equal to the first;
- a zstd bomb (five chunks declaring 200 MB of zeros, 200 kB of file): refused before it is
  expanded; an honest chunk up to the cap still read.
"""
from __future__ import annotations

import contextlib
import io
import json
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from plow_slip_ros.cli.main import main
from plow_slip_ros.formats.bag import BagReader
from plow_slip_ros.formats.bag.records import CHUNK_HEAD, U64, Opcode, encode_record, \
    encode_string
from plow_slip_ros.formats.bag.schema import definition_mismatch, jazzy_typestore
from plow_slip_ros.formats.bag.writer import McapStorage

WRENCH = 'geometry_msgs/msg/WrenchStamped'
NODE_TOPICS = ('/plow_slip/', '/diagnostics')
SEP = '=' * 80 + '\n'


@pytest.fixture(scope='module')
def base(tmp_path_factory) -> Path:
    """A 1 s simulated wheeled bag."""
    from plow_slip_ros.sim import simulate
    out = tmp_path_factory.mktemp('provenance') / 'base'
    simulate('wheeled_furrow', 1.0, 1, out)
    return out


def replay(bag: Path, out: Path, *extra: str) -> tuple[int, dict | None, list[str]]:
    """``plow-slip replay BAG -o OUT --json`` in this process: (rc, summary, stderr lines)."""
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(['replay', str(bag), '-o', str(out), '--json', *extra])
    err = se.getvalue()
    assert 'Traceback' not in err and 'internal error' not in err, err
    lines = err.splitlines()
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith('plow-slip: error: '), err
        assert not out.exists()
        return rc, None, lines
    assert rc == 0, err
    return rc, json.loads(so.getvalue()), lines


@pytest.fixture(scope='module')
def reference(base, tmp_path_factory) -> tuple[dict, Path]:
    """The replay of the base bag: (summary, output bag)."""
    out = tmp_path_factory.mktemp('reference') / 'out'
    rc, summary, lines = replay(base, out)
    assert rc == 0 and lines == []
    return summary, out


def messages(bag: Path, prefixes: tuple[str, ...] = NODE_TOPICS) -> list[tuple]:
    """(topic, type, log time, bytes) of the messages on topics starting with ``prefixes``."""
    return [(m.topic, m.msgtype, m.log_time_ns, m.data)
            for m in BagReader(bag).raw_messages() if m.topic.startswith(prefixes)]


def write_mcap(path: Path, channels, items, bombs: int = 0, bomb_bytes: int = 0) -> Path:
    """A bare MCAP file by :class:`McapStorage`: ``channels`` (id, topic, type, encoding,
    schema text), ``items`` (id, log time, data), then ``bombs`` zstd chunks of
    ``bomb_bytes`` zeros each (declared so in their chunk and in the chunk index)."""
    import zstandard
    store = McapStorage(path, 'zstd')
    schema_ids: dict[tuple[str, str, str], int] = {}
    for cid, topic, msgtype, encoding, text in channels:
        key = (msgtype, encoding, text)
        if key not in schema_ids:
            schema_ids[key] = store.add_schema(msgtype, encoding, text)
        store.add_channel(cid, schema_ids[key], topic, '')
    first = last = 0
    for cid, t, data in items:
        store.write(cid, t, data)
        first, last = first or t, t
    if bombs:
        packer = zstandard.ZstdCompressor(level=19).compressobj()
        block = bytes(1 << 20)
        comp = b''.join(packer.compress(block) for _ in range(bomb_bytes >> 20)) + \
            packer.flush()
        for _ in range(bombs):
            start = store.bio.tell()
            store.bio.write(encode_record(Opcode.CHUNK, CHUNK_HEAD.pack(
                first, last, bomb_bytes, 0) + encode_string('zstd') + U64.pack(len(comp))
                + comp))
            length = store.bio.tell() - start
            store.chunk_indexes.append(encode_record(Opcode.CHUNK_INDEX, struct.pack(
                '<QQQQI', first, last, start, length, 0) + U64.pack(0)
                + encode_string('zstd') + U64.pack(len(comp)) + U64.pack(bomb_bytes)))
    store.close('')
    return path


def base_channels(bag: Path, replace: dict | None = None):
    """The base bag's channels and messages for :func:`write_mcap`; ``replace``: topic ->
    (type, encoding, text, message transform) for a channel redefined."""
    reader = BagReader(bag)
    replace = replace or {}
    channels, fix = [], {}
    for ch in reader.info.channels:
        msgtype, encoding, text, transform = replace.get(
            ch.topic, (ch.msgtype, ch.encoding, ch.schema, None))
        channels.append((ch.id, ch.topic, msgtype, encoding, text))
        fix[ch.topic] = (ch.id, transform)
    items = []
    for m in reader.raw_messages():
        cid, transform = fix[m.topic]
        items.append((cid, m.log_time_ns, transform(m.data) if transform else m.data))
    return channels, items


def wrench_text() -> str:
    text, _ = jazzy_typestore().generate_msgdef(WRENCH, ros_version=2)
    return text


# -- two channels on one topic -----------------------------------------------------------------
def test_second_channel_of_another_type_is_reported_and_skipped(base, reference, tmp_path):
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    channels, items = base_channels(base)
    cid = max(c[0] for c in channels) + 1
    twist_type = 'geometry_msgs/msg/TwistStamped'
    text, _ = store.generate_msgdef(twist_type, ros_version=2)
    channels.append((cid, '/hitch/wrench', twist_type, 'ros2msg', text))
    wrench_id = next(c[0] for c in channels if c[1] == '/hitch/wrench')
    wrench_times = [t for c, t, _ in items if c == wrench_id]
    for i, t in enumerate(wrench_times):
        msg = T[twist_type](T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](
            t // 10**9, t % 10**9), 'hitch'), T['geometry_msgs/msg/Twist'](
            T['geometry_msgs/msg/Vector3'](1.0e4, 2.0e4, 3.0e4),
            T['geometry_msgs/msg/Vector3'](0.0, 0.0, float(i))))
        items.append((cid, t + 1, bytes(store.serialize_cdr(msg, twist_type))))
    items.sort(key=lambda x: x[1])
    bag = write_mcap(tmp_path / 'two.mcap', channels, items)
    summary_ref, out_ref = reference
    rc, summary, lines = replay(bag, tmp_path / 'out')
    assert rc == 0 and len(lines) == 1
    assert 'TwistStamped' in lines[0] and f'{len(wrench_times)} message(s)' in lines[0]
    assert 'skipped' in lines[0] and 'damaged' not in lines[0]
    assert summary['input_messages'] == summary_ref['input_messages']
    assert summary['accepted_inputs'] == summary_ref['accepted_inputs']
    assert summary['cycles'] == summary_ref['cycles'] > 0
    assert summary['messages'] == summary_ref['messages']
    assert messages(tmp_path / 'out') == messages(out_ref)
    copied = {m[1] for m in messages(tmp_path / 'out', ('/hitch/wrench',))}
    assert copied == {WRENCH}


# -- schemas -----------------------------------------------------------------------------------
def swapped_text() -> str:
    text = wrench_text()
    old = 'geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque'
    assert old in text
    return text.replace(old, 'geometry_msgs/Vector3 torque\ngeometry_msgs/Vector3 force')


def float32_text() -> str:
    text = wrench_text()
    head, vector = text.rsplit(SEP, 1)
    assert vector.startswith('MSG: geometry_msgs/Vector3\n')
    return head + SEP + vector.replace('float64', 'float32')


def test_definition_mismatch_names_the_difference():
    store = jazzy_typestore()
    assert definition_mismatch(store, WRENCH, 'ros2msg', wrench_text()) is None
    assert definition_mismatch(store, WRENCH, 'ros2msg', '') is None
    assert definition_mismatch(store, WRENCH, 'ros2msg', swapped_text()) == \
        "field 1 of geometry_msgs/msg/Wrench is 'torque', expected 'force'"
    assert definition_mismatch(store, WRENCH, 'ros2msg', float32_text()) == \
        'geometry_msgs/msg/Vector3.x is float32, expected float64'
    assert 'does not parse' in definition_mismatch(store, WRENCH, 'ros2msg', 'float64[ x')
    # a recorder's text: comments, relative names, defaults; same wire layout
    commented = ('# a wrench\nstd_msgs/Header header\nWrench wrench  # the wrench\n' + SEP
                 + 'MSG: geometry_msgs/Wrench\nVector3 force\nVector3 torque\n' + SEP
                 + 'MSG: geometry_msgs/Vector3\nfloat64 x 0.0\nfloat64 y\nfloat64 z\n')
    assert definition_mismatch(store, WRENCH, 'ros2msg', commented) is None
    extra = wrench_text().replace('float64 z', 'float64 z\nfloat64 w')
    assert definition_mismatch(store, WRENCH, 'ros2msg', extra) == \
        'geometry_msgs/msg/Vector3 has 4 fields, expected 3'


def test_swapped_wrench_schema_is_refused_as_a_schema_mismatch(base, tmp_path):
    channels, items = base_channels(base, {'/hitch/wrench': (WRENCH, 'ros2msg', swapped_text(),
                                                             None)})
    bag = write_mcap(tmp_path / 'swapped.mcap', channels, items)
    rc, _, lines = replay(bag, tmp_path / 'out')
    assert rc == 2
    assert 'missing topic(s) /hitch/wrench' in lines[0] and "schema" in lines[0]
    assert "'torque', expected 'force'" in lines[0] and 'damaged' not in lines[0]


def to_float32(data: bytes) -> bytes:
    """A WrenchStamped's CDR with its six float64 as float32 (the redefined layout)."""
    n = len(data) - 48
    head = data[:n].rstrip(b'\x00') + b'\x00'
    head += bytes(-len(head) % 4)
    return head + struct.pack('<6f', *struct.unpack('<6d', data[n:]))


def test_float32_redefinition_is_refused_as_a_schema_mismatch(base, tmp_path):
    channels, items = base_channels(base, {'/hitch/wrench': (WRENCH, 'ros2msg', float32_text(),
                                                             to_float32)})
    bag = write_mcap(tmp_path / 'float32.mcap', channels, items)
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    mine = get_typestore(Stores.EMPTY)
    mine.register(get_types_from_msg(float32_text(), WRENCH))
    first = next(m for m in BagReader(bag).raw_messages(['/hitch/wrench']))
    decoded = mine.deserialize_cdr(first.data, WRENCH)     # the bag is what it says
    assert decoded.wrench.force.x < 0
    rc, _, lines = replay(bag, tmp_path / 'out')
    assert rc == 2 and 'float32, expected float64' in lines[0]
    assert 'damaged' not in lines[0]


def test_schema_mismatch_on_an_optional_input_is_a_reported_skip(base, reference, tmp_path):
    imu = 'sensor_msgs/msg/Imu'
    text, _ = jazzy_typestore().generate_msgdef(imu, ros_version=2)
    bad = text.replace('float64[9] orientation_covariance', 'float64[4] orientation_covariance')
    assert bad != text
    channels, items = base_channels(base, {'/imu/data': (imu, 'ros2msg', bad, None)})
    bag = write_mcap(tmp_path / 'imu.mcap', channels, items)
    rc, summary, lines = replay(bag, tmp_path / 'out')
    assert rc == 0 and len(lines) == 1
    assert '/imu/data' in lines[0] and 'float64[4], expected float64[9]' in lines[0]
    assert '/imu/data' not in summary['input_messages']
    assert summary['damaged']['events'] == 0
    assert summary['messages'] == reference[0]['messages'] - \
        reference[0]['input_messages']['/imu/data']


# -- the node's outputs already in the bag -----------------------------------------------------
def test_outputs_already_in_the_bag_are_left_out_and_said_so(reference, tmp_path):
    summary_ref, out_ref = reference
    rc, summary, lines = replay(out_ref, tmp_path / 'again')
    assert rc == 0 and len(lines) == 1
    assert "of the node's outputs already in the bag left out" in lines[0]
    assert '/diagnostics' in lines[0]
    # the first replay's /tf and /tf_static are now the bag's own: copied (and read) as input
    tf = len(messages(out_ref, ('/tf',)))        # /tf and /tf_static
    assert tf > 0
    assert summary['messages'] == summary_ref['messages'] + tf
    assert summary['cycles'] == summary_ref['cycles']
    assert messages(tmp_path / 'again') == messages(out_ref)
    counts = {}
    for topic, *_ in messages(tmp_path / 'again'):
        counts[topic] = counts.get(topic, 0) + 1
    assert counts['/plow_slip/correction_status'] == summary_ref['cycles']


# -- decompression bounds ----------------------------------------------------------------------
# VmHWM is this process's own peak (ru_maxrss would carry the parent's over fork and exec)
BOMB_SCRIPT = '''
import json, sys
from plow_slip_ros.cli.main import main
rc = main(['replay', sys.argv[1], '-o', sys.argv[2], '--json', *sys.argv[3:]])
with open('/proc/self/status') as f:
    hwm = next(int(line.split()[1]) for line in f if line.startswith('VmHWM:'))
print(json.dumps({'rc': rc, 'maxrss_kb': hwm}), file=sys.stderr)
'''


def test_zstd_bomb_is_refused_before_it_is_expanded(base, reference, tmp_path):
    """Five chunks of 200 MB of zeros (about 40 kB each compressed): each is damage by its
    declared size, not expanded; the honest rest replays. Peak RSS is that of a normal
    replay (about 130 MB here, against 343 MB and 11 minutes before the bound)."""
    channels, items = base_channels(base)
    bag = write_mcap(tmp_path / 'bomb.mcap', channels, items, bombs=5, bomb_bytes=200 << 20)
    assert bag.stat().st_size < 1_000_000
    proc = subprocess.run([sys.executable, '-c', BOMB_SCRIPT, str(bag), str(tmp_path / 'out')],
                          capture_output=True, text=True, timeout=300)
    *warnings, last = proc.stderr.splitlines()
    result = json.loads(last)
    assert result['rc'] == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary['damaged']['events'] == 5
    assert all('more than the cap' in n and 'not expanded' in n
               for n in summary['damaged']['notes'])
    assert warnings and all(w.startswith('plow-slip: warning: ') for w in warnings)
    assert summary['messages'] == reference[0]['messages']
    assert messages(tmp_path / 'out') == messages(reference[1])
    assert result['maxrss_kb'] < 300_000, result


def test_chunk_at_the_cap_is_read_and_one_byte_more_is_refused(base, tmp_path):
    """The cap is on the declared uncompressed size: a chunk exactly at it is read whole."""
    channels, items = base_channels(base)
    bag = write_mcap(tmp_path / 'one_chunk.mcap', channels, items[:300])
    (size,) = [ci.uncompressed_size for ci in _chunk_indexes(bag)]
    ok = BagReader(bag, max_chunk_bytes=size)
    assert len(list(ok.raw_messages())) == 300 and ok.damage.events == 0
    small = BagReader(bag, max_chunk_bytes=size - 1)
    assert list(small.raw_messages()) == [] and small.damage.total == 300
    assert small.data_bytes == bag.stat().st_size
    assert small.damage.notes == [f'chunk at byte {_chunk_indexes(bag)[0].chunk_start_offset} '
                                  f'claims {size} bytes uncompressed, more than the cap of '
                                  f'{size - 1} (not expanded)']


def _chunk_indexes(path: Path):
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        return make_reader(f).get_summary().chunk_indexes


def test_chunk_declaring_less_than_its_frame_is_not_expanded(base, tmp_path):
    """A chunk that declares 1 kB but whose zstd frame holds 50 MB: decompression stops one
    byte past the declared size (the one-shot decompress would allocate the frame's 50 MB)."""
    import tracemalloc
    from plow_slip_ros.formats.bag.scanner import decompress
    import zstandard
    frame = zstandard.ZstdCompressor().compress(bytes(50 << 20))
    tracemalloc.start()
    try:
        out = decompress('zstd', frame, 1000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(out) == 1001 and peak < 5 << 20
    import lz4.frame
    frame = lz4.frame.compress(bytes(50 << 20))
    tracemalloc.start()
    try:
        out = decompress('lz4', frame, 1000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(out) == 1001 and peak < 5 << 20


def test_honest_chunk_just_under_the_real_cap_replays_whole(base, reference, tmp_path):
    """A 64 MiB - 300 kB message (a big point cloud, say) in a chunk of its own plus half the
    bag, 66.9 MB uncompressed, just under CHUNK_MAX_BYTES: read whole, nothing damaged."""
    import numpy as np
    from plow_slip_ros.formats.bag import CHUNK_MAX_BYTES
    store = jazzy_typestore()
    T = store.types
    msgtype = 'std_msgs/msg/UInt8MultiArray'
    channels, items = base_channels(base)
    cid = max(c[0] for c in channels) + 1
    channels.append((cid, '/camera/raw', msgtype, 'ros2msg',
                     store.generate_msgdef(msgtype, ros_version=2)[0]))
    payload = (np.arange((64 << 20) - (300 << 10)) % 251).astype(np.uint8)
    data = bytes(store.serialize_cdr(T[msgtype](T['std_msgs/msg/MultiArrayLayout']([], 0),
                                                payload), msgtype))
    del payload
    middle = len(items) // 2
    items.insert(middle, (cid, items[middle][1], data))
    del data
    bag = write_mcap(tmp_path / 'big.mcap', channels, items)
    largest = max(ci.uncompressed_size for ci in _chunk_indexes(bag))
    assert CHUNK_MAX_BYTES - (1 << 20) < largest <= CHUNK_MAX_BYTES
    proc = subprocess.run([sys.executable, '-c', BOMB_SCRIPT, str(bag), str(tmp_path / 'out'),
                           '--outputs-only'], capture_output=True, text=True, timeout=300)
    result = json.loads(proc.stderr.splitlines()[-1])
    assert result['rc'] == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary['damaged']['events'] == 0 and proc.stderr.count('\n') == 1
    assert summary['messages'] == reference[0]['messages'] + 1
    assert summary['cycles'] == reference[0]['cycles']
