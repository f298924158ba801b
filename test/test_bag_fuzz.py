"""Damaged and odd bags: every one ends in one of three outcomes, never a hang or a traceback.

1. exit 0, a complete replay;
2. exit 0, the loss counted (``damaged`` in ``--json``) and one warning line per topic;
3. exit 2, one ``plow-slip: error:`` line;

and nothing left behind but a complete output bag (outcomes 1 and 2). The bags are built in
``tmp_path`` from a 1 s simulated bag, rewritten into small chunks with CRCs (the ``mcap``
writer) so that a byte flip, a cut or a ``metadata.yaml`` mutation hits one chunk of many.
Targeted cases (an opcode hit, a chunk failing its CRC, ``--strict``, ``metadata.yaml``
variants) come first, then seeded Hypothesis cases, then a few as their own processes.
"""
from __future__ import annotations

import contextlib
import io
import itertools
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from install_space import executable  # noqa: E402
from plow_slip_ros.cli.main import main  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PLOW_SLIP = executable('plow-slip')
INPUTS = ('/hitch/wrench', '/odom', '/imu/data', '/joint_states')
OP_CHUNK, OP_MESSAGE = 6, 5
FUZZ = settings(max_examples=10, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


# -- bags ------------------------------------------------------------------------------------
def rechunk(src: Path, dst: Path, *, chunk_size: int, compression: str) -> Path:
    """``src`` (a rosbag2 folder) rewritten by the ``mcap`` writer: small chunks with CRCs."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
    dst.mkdir(parents=True)
    name = f'{dst.name}.mcap'
    with open(next(src.glob('*.mcap')), 'rb') as f, open(dst / name, 'wb') as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(g, chunk_size=chunk_size,
                        compression=getattr(CompressionType, compression.upper()))
        writer.start(profile='ros2', library='test_bag_fuzz')
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                 schemas[c.schema_id], c.metadata)
                    for cid, c in summary.channels.items()}
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[ch.id], msg.log_time, msg.data, msg.publish_time,
                               msg.sequence)
        writer.finish()
    meta = yaml.safe_load((src / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    info['relative_file_paths'] = [name]
    info['files'][0]['path'] = name
    (dst / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    return dst


@pytest.fixture(scope='module')
def base(tmp_path_factory) -> dict[str, Path]:
    """``{'raw': uncompressed small chunks, 'zstd': compressed, 'sim': as simulated}``."""
    from plow_slip_ros.sim import simulate
    root = tmp_path_factory.mktemp('fuzz_base')
    sim = root / 'sim'
    simulate('wheeled_furrow', 1.0, 1, sim)
    return {'sim': sim,
            'raw': rechunk(sim, root / 'raw', chunk_size=10_000, compression='none'),
            'zstd': rechunk(sim, root / 'zstd', chunk_size=10_000, compression='zstd')}


@pytest.fixture(scope='module')
def total(base) -> int:
    """Messages in the base bags."""
    meta = yaml.safe_load((base['sim'] / 'metadata.yaml').read_text())
    return meta['rosbag2_bagfile_information']['message_count']


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """A fresh folder per case (Hypothesis runs many cases in one test)."""
    root = tmp_path_factory.mktemp('fuzz_cases')
    counter = itertools.count()

    def make() -> Path:
        d = root / f'case{next(counter)}'
        d.mkdir()
        return d
    return make


def copy_bag(src: Path, folder: Path) -> tuple[Path, Path]:
    """A copy of the bag folder ``src`` in ``folder``: (bag folder, its .mcap)."""
    bag = folder / 'bag'
    shutil.copytree(src, bag)
    return bag, next(bag.glob('*.mcap'))


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(byte, opcode, length) of the top-level records up to the data end."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        out.append((pos, op, length))
        if op == 0x0F:
            break
        pos += 9 + length
    return out


# -- the three outcomes ------------------------------------------------------------------------
def replay(bag: Path, folder: Path, *extra: str) -> tuple[int, dict | None, list[str], Path]:
    """``plow-slip replay BAG -o folder/out --json`` in this process, the outcome checked."""
    out = folder / 'out'
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(['replay', str(bag), '-o', str(out), '--json', *extra])
    return check_outcome(rc, so.getvalue(), se.getvalue(), out)


def check_outcome(rc: int, stdout: str, stderr: str, out: Path):
    """One of the three outcomes, nothing else; returns (rc, summary, stderr lines, out)."""
    lines = stderr.splitlines()
    assert 'Traceback' not in stderr and 'internal error' not in stderr, stderr
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith('.out.')]
    assert leftovers == [], leftovers
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith('plow-slip: error: '), stderr
        assert stdout == '' and not out.exists()
        return rc, None, lines, out
    assert rc == 0, stderr
    assert all(line.startswith('plow-slip: warning: ') for line in lines), stderr
    summary = json.loads(stdout)
    damaged = summary['damaged']['messages']
    for topic, n in damaged.items():
        assert n > 0 and any(f'damaged {topic} message' in line for line in lines), stderr
    if summary['damaged']['events']:
        assert any('damaged' in line for line in lines), stderr
    if summary['truncated']:
        assert any('truncated' in line for line in lines), stderr
    # a complete output: every message read is in it, with the node's outputs
    from rosbags.highlevel import AnyReader
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert sum(1 for _ in reader.messages()) == sum(counts.values())
    # the node's outputs and the replay's /tf, /tf_static (these bags have none of their own)
    outputs = ('/plow_slip/', '/diagnostics', '/tf')
    copied = sum(n for t, n in counts.items() if not t.startswith(outputs))
    assert copied == summary['messages']
    assert counts.get('/diagnostics', 0) > 0 or summary['duration'] < 1.0
    return rc, summary, lines, out


# -- targeted cases ---------------------------------------------------------------------------
def test_rechunked_bag_replays_clean(base, total, work):
    """The base of every case: many chunks, CRCs, no damage, no warning."""
    data = next(base['raw'].glob('*.mcap')).read_bytes()
    assert sum(op == OP_CHUNK for _, op, _ in records(data)) >= 10
    for kind in ('raw', 'zstd', 'sim'):
        rc, summary, lines, _ = replay(base[kind], work())
        assert rc == 0 and lines == [] and summary['damaged']['events'] == 0
        assert summary['messages'] == total and not summary['truncated']


def flip(path: Path, pos: int, value: int | None = None) -> None:
    data = bytearray(path.read_bytes())
    data[pos] = value if value is not None else data[pos] ^ 0xFF
    path.write_bytes(bytes(data))


def test_chunk_opcode_hit_is_counted_per_topic(base, total, work):
    """A chunk's opcode made unknown: its messages (counted from its message index) are
    lost on their topics, reported; the rest replays; ``--strict``: exit 2."""
    folder = work()
    bag, mcap = copy_bag(base['raw'], folder)
    chunks = [r for r in records(mcap.read_bytes()) if r[1] == OP_CHUNK]
    flip(mcap, chunks[3][0], 0x42)
    rc, summary, lines, _ = replay(bag, folder)
    assert rc == 0
    lost = summary['damaged']['messages']
    assert set(lost) <= set(INPUTS) | {'/truth/state', '/truth/odom'} and lost
    assert summary['messages'] + sum(lost.values()) == total
    assert 'opcode 0x42' in summary['damaged']['notes'][0]
    assert len(lines) == len(lost)
    rc, _, lines, _ = replay(bag, work(), '--strict')
    assert rc == 2 and 'opcode 0x42' in lines[0] and '--strict' in lines[0]


@pytest.mark.parametrize('kind', ('raw', 'zstd'))
def test_flip_inside_a_chunk_fails_its_crc(base, total, work, kind):
    """One byte of a chunk's records flipped: the CRC (or zstd) says so; counted per topic."""
    folder = work()
    bag, mcap = copy_bag(base[kind], folder)
    pos, _, length = [r for r in records(mcap.read_bytes()) if r[1] == OP_CHUNK][5]
    flip(mcap, pos + 9 + length - 100)          # in the chunk's records, near its end
    rc, summary, lines, _ = replay(bag, folder)
    assert rc == 0
    lost = summary['damaged']['messages']
    assert lost and summary['messages'] + sum(lost.values()) == total
    note = summary['damaged']['notes'][0]
    assert 'CRC' in note or 'decompress' in note, note
    assert all('damaged' in line for line in lines) and len(lines) == len(lost)


def test_message_opcode_hit_in_an_uncompressed_bag(base, work, tmp_path):
    """The simulator's bags (rosbags) have no chunk CRC: a message's opcode made unknown in
    an uncompressed one loses exactly that message, counted on its topic (the index)."""
    from plow_slip_ros.sim import simulate
    src = tmp_path / 'plain'
    simulate('wheeled_furrow', 1.0, 1, src, compress=False)
    folder = work()
    bag, mcap = copy_bag(src, folder)
    data = mcap.read_bytes()
    pos = [r for r in records(data) if r[1] == OP_CHUNK][0][0]
    (clen,) = struct.unpack_from('<I', data, pos + 9 + 28)
    off = pos + 9 + 32 + clen + 8           # the chunk's first record
    seen = 0
    while True:
        op, length = struct.unpack_from('<BQ', data, off)
        if op == OP_MESSAGE:
            seen += 1
            if seen == 40:
                break
        off += 9 + length
    flip(mcap, off, 0x42)
    rc, summary, lines, _ = replay(bag, folder)
    assert rc == 0
    lost = summary['damaged']['messages']
    assert sum(lost.values()) == 1
    assert set(lost) <= set(INPUTS) | {'/truth/state', '/truth/odom'}
    assert summary['damaged']['events'] == 1 and len(lines) == 1


def test_truncated_bag_is_replayed_to_the_cut(base, total, work):
    folder = work()
    bag, mcap = copy_bag(base['raw'], folder)
    with open(mcap, 'r+b') as f:
        f.truncate(mcap.stat().st_size // 2)
    rc, summary, lines, _ = replay(bag, folder)
    assert rc == 0 and summary['truncated'] and 10 < summary['messages'] < total
    assert any('truncated' in line for line in lines)
    rc, _, lines, _ = replay(bag, work(), '--strict')
    assert rc == 2 and 'truncated' in lines[0]


META_CASES = {
    'information_not_a_mapping': ('rosbag2_bagfile_information', 5),
    'file_null': ('relative_file_paths', [None]),
    'file_int': ('relative_file_paths', [5]),
    'file_path_int': ('relative_file_paths', [{'path': 7}]),
    'files_not_a_list': ('relative_file_paths', 'raw.mcap'),
    'file_outside': ('relative_file_paths', ['../raw.mcap']),
    'file_absolute': ('relative_file_paths', ['/etc/passwd']),
    'file_absent': ('relative_file_paths', ['absent.mcap']),
    'storage_sqlite': ('storage_identifier', 'sqlite3'),
    'storage_list': ('storage_identifier', ['mcap']),
    'custom_data_list': ('custom_data', ['tracked']),
    'top_level_list': (None, [1, 2]),
    'empty_file': (None, None),
}


@pytest.mark.parametrize('case', sorted(META_CASES))
def test_metadata_variants_are_one_line_errors(base, work, case):
    key, value = META_CASES[case]
    folder = work()
    bag, _ = copy_bag(base['raw'], folder)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    if key is None:
        meta = value
    elif key == 'rosbag2_bagfile_information':
        meta[key] = value
    else:
        meta['rosbag2_bagfile_information'][key] = value
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta) if meta is not None else '')
    rc, _, lines, _ = replay(bag, folder)
    assert rc == 2, lines
    assert 'metadata.yaml' in lines[0] or 'storage' in lines[0], lines
    assert str(bag) in lines[0]


def test_metadata_missing_keys_fall_back_to_the_folder(base, total, work):
    """No relative_file_paths, no duration, no custom_data: the folder's one .mcap."""
    folder = work()
    bag, _ = copy_bag(base['raw'], folder)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    rc, summary, lines, _ = replay(bag, folder)
    assert rc == 0 and lines == [] and summary['messages'] == total


def test_huge_or_binary_metadata(base, work):
    folder = work()
    bag, _ = copy_bag(base['raw'], folder)
    (bag / 'metadata.yaml').write_bytes(b'a: [' * 400_000)
    rc, _, lines, _ = replay(bag, folder)
    assert rc == 2 and 'metadata.yaml' in lines[0]
    (bag / 'metadata.yaml').write_bytes(b'\xff\xfe' * 10)
    rc, _, lines, _ = replay(bag, work())
    assert rc == 2 and 'UTF-8' in lines[0]
    (bag / 'metadata.yaml').write_bytes(b'x' * (2 << 20))
    rc, _, lines, _ = replay(bag, work())
    assert rc == 2 and 'too large' in lines[0]


# -- seeded fuzzing ---------------------------------------------------------------------------
@seed(12)
@FUZZ
@given(kind=st.sampled_from(('raw', 'zstd')),
       flips=st.lists(st.tuples(st.integers(8, 2**31), st.integers(1, 255)), min_size=1,
                      max_size=4))
def test_fuzz_byte_flips(base, work, kind, flips):
    folder = work()
    bag, mcap = copy_bag(base[kind], folder)
    data = bytearray(mcap.read_bytes())
    for where, xor in flips:
        data[where % len(data)] ^= xor
    mcap.write_bytes(bytes(data))
    replay(bag, folder)


@seed(13)
@FUZZ
@given(kind=st.sampled_from(('raw', 'zstd', 'sim')), cut=st.floats(0.0, 1.0),
       flip=st.one_of(st.none(), st.floats(0.0, 1.0, exclude_max=True)))
def test_fuzz_truncations(base, work, kind, cut, flip):
    folder = work()
    bag, mcap = copy_bag(base[kind], folder)
    data = bytearray(mcap.read_bytes())
    if flip is not None:
        data[int(flip * len(data))] ^= 0x5A
    mcap.write_bytes(bytes(data[:int(cut * len(data))]))
    replay(bag, folder)


KEYS = ('relative_file_paths', 'storage_identifier', 'custom_data', 'duration', 'files',
        'starting_time', 'message_count', 'topics_with_message_count', 'version')
VALUES = st.one_of(
    st.none(), st.integers(-5, 2**40), st.booleans(), st.text(max_size=12),
    st.sampled_from(['raw.mcap', '../raw.mcap', '/etc/passwd', 'absent.mcap', '', 'mcap',
                     'sqlite3', 'raw.mcap/..', './raw.mcap']),
    st.lists(st.one_of(st.none(), st.integers(), st.text(max_size=8),
                       st.sampled_from(['raw.mcap', '../x.mcap']),
                       st.dictionaries(st.sampled_from(['path', 'x']),
                                       st.one_of(st.integers(), st.text(max_size=8)),
                                       max_size=2)), max_size=3),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3))


@seed(14)
@FUZZ
@given(edits=st.lists(st.tuples(st.sampled_from(KEYS), st.one_of(st.just('<delete>'), VALUES)),
                      min_size=1, max_size=3),
       splice=st.one_of(st.none(), st.tuples(st.floats(0.0, 1.0), st.binary(max_size=6))))
def test_fuzz_metadata(base, work, edits, splice):
    folder = work()
    bag, _ = copy_bag(base['raw'], folder)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    for key, value in edits:
        if value == '<delete>':
            info.pop(key, None)
        else:
            info[key] = value
    text = yaml.safe_dump(meta).encode()
    if splice is not None:
        at = int(splice[0] * len(text))
        text = text[:at] + splice[1] + text[at:]
    (bag / 'metadata.yaml').write_bytes(text)
    replay(bag, folder)


# -- as their own processes -------------------------------------------------------------------
def run_process(bag: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(PLOW_SLIP), 'replay', str(bag), '-o', str(out), '--json',
                           *extra], capture_output=True, text=True, timeout=180, cwd=ROOT)


@pytest.mark.parametrize('strict', (False, True))
def test_damaged_bag_in_its_own_process(base, work, strict):
    folder = work()
    bag, mcap = copy_bag(base['zstd'], folder)
    pos, _, length = [r for r in records(mcap.read_bytes()) if r[1] == OP_CHUNK][2]
    flip(mcap, pos + 9 + length // 2)
    extra = ('--strict',) if strict else ()
    proc = run_process(bag, folder / 'out', *extra)
    rc, summary, lines, _ = check_outcome(proc.returncode, proc.stdout, proc.stderr,
                                          folder / 'out')
    assert rc == (2 if strict else 0)
    if not strict:
        assert summary['damaged']['messages'] and lines


def test_garbage_metadata_in_its_own_process(base, work):
    folder = work()
    bag, _ = copy_bag(base['raw'], folder)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  relative_file_paths:'
                                       ' [{path: 7}]\n')
    proc = run_process(bag, folder / 'out')
    rc, _, lines, _ = check_outcome(proc.returncode, proc.stdout, proc.stderr, folder / 'out')
    assert rc == 2 and 'relative_file_paths' in lines[0]
