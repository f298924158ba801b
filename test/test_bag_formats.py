"""The field's older bags: a rosbag2 sqlite3 (.db3) bag and a ROS 1 .bag replay like the MCAP.

A shipped MCAP bag is converted by ``rosbags-convert`` (the real converter, in its own
process) to a rosbag2 sqlite3 folder and to a ROS 1 bag file; the reader yields the same
stream from both (topic, log time, CDR bytes of the ROS 2 message: the ROS 1 messages are
converted back byte for byte) and the replay writes the same output messages as from the
MCAP bag. Then the bad ones: garbage, a bare .db3, a ROS 1 chunk beyond the cap.
"""
from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from plow_slip_ros.cli.main import main
from plow_slip_ros.formats.bag import BagReader

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / 'bags' / 'wheeled_furrow'


def convert(src: Path, dst: Path, *extra: str) -> Path:
    """``rosbags-convert --src SRC --dst DST`` (the storage from DST's name or ``extra``)."""
    proc = subprocess.run([sys.executable, '-m', 'rosbags.convert', '--src', str(src),
                           '--dst', str(dst), *extra], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return dst


@pytest.fixture(scope='module')
def converted(tmp_path_factory) -> dict[str, Path]:
    """The shipped bag as MCAP (itself), sqlite3 and ROS 1."""
    root = tmp_path_factory.mktemp('formats')
    return {'mcap': SHIPPED,
            'sqlite3': convert(SHIPPED, root / 'furrow_db3', '--dst-storage', 'sqlite3'),
            'ros1': convert(SHIPPED, root / 'furrow.bag')}


def replay(bag: Path, out: Path, *extra: str) -> tuple[int, dict | None, str]:
    """``plow-slip replay BAG -o OUT --json`` in this process: (rc, summary, stderr)."""
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(['replay', str(bag), '-o', str(out), '--json', *extra])
    err = se.getvalue()
    assert 'Traceback' not in err and 'internal error' not in err, err
    return rc, json.loads(so.getvalue()) if rc == 0 else None, err


def stream(bag: Path) -> list[tuple]:
    return [(m.topic, m.msgtype, m.log_time_ns, m.data) for m in BagReader(bag).raw_messages()]


@pytest.fixture(scope='module')
def mcap_replay(converted, tmp_path_factory) -> tuple[dict, list]:
    out = tmp_path_factory.mktemp('mcap_replay') / 'out'
    rc, summary, err = replay(converted['mcap'], out)
    assert rc == 0 and err == ''
    return summary, stream(out)


@pytest.mark.parametrize('storage', ('sqlite3', 'ros1'))
def test_reader_yields_the_mcap_stream(converted, storage):
    """Same channels and types, same messages: the ROS 1 ones converted to the same CDR."""
    mine, theirs = BagReader(converted[storage]), BagReader(converted['mcap'])
    assert mine.info.topics == theirs.info.topics
    assert mine.info.message_count == theirs.info.message_count
    assert [(c.topic, c.msgtype, c.message_count) for c in mine.info.channels] == \
        [(c.topic, c.msgtype, c.message_count) for c in theirs.info.channels]
    assert stream(converted[storage]) == stream(converted['mcap'])
    assert mine.damage.events == 0
    from plow_slip_ros.sim import TRUTH_LABELS
    first = next(iter(mine.raw_messages(['/truth/state'])))
    labels = mine.deserializer()(first.data, first.msgtype).layout.dim[0].label
    assert labels.split(',') == list(TRUTH_LABELS)


@pytest.mark.parametrize('storage', ('sqlite3', 'ros1'))
def test_replay_gives_the_mcap_outputs(converted, mcap_replay, storage, tmp_path):
    summary_ref, out_ref = mcap_replay
    rc, summary, err = replay(converted[storage], tmp_path / 'out')
    assert rc == 0 and err == ''
    for key in ('messages', 'cycles', 'valid_cycles', 'input_messages', 'accepted_inputs',
                'curvature_rms_error', 'damaged', 'warnings'):
        assert summary[key] == summary_ref[key], key
    assert summary['cycles'] > 1000
    assert stream(tmp_path / 'out') == out_ref       # inputs copied and every output


def test_ros1_definitions_become_the_ros2_ones(converted):
    """The ROS 1 WrenchStamped (Header with seq) is read as the ROS 2 one (no seq)."""
    from rosbags.rosbag1 import Reader
    with Reader(converted['ros1']) as r:
        text = next(c.msgdef.data for c in r.connections if c.topic == '/hitch/wrench')
    assert 'uint32 seq' in text
    channel = next(c for c in BagReader(converted['ros1']).info.channels
                   if c.topic == '/hitch/wrench')
    assert channel.encoding == 'ros2msg' and 'seq' not in channel.schema
    assert 'builtin_interfaces/Time stamp' in channel.schema


def test_batch_finds_ros1_files_and_sqlite3_folders(converted, tmp_path):
    import shutil
    from plow_slip_ros.tools.batch import find_bags
    season = tmp_path / 'season'
    season.mkdir()
    shutil.copy(converted['ros1'], season / 'a.bag')
    shutil.copytree(converted['sqlite3'], season / 'b')
    (season / 'notes.txt').write_text('not a bag')
    assert find_bags([season]) == [(season / 'a.bag').resolve(), (season / 'b').resolve()]
    assert find_bags([season / 'a.bag']) == [(season / 'a.bag').resolve()]


def test_ros1_chunk_beyond_the_cap_is_damage_not_expanded(converted, tmp_path):
    """A bz2 ROS 1 bag read with a cap below its chunks' size: the first chunk stops the
    read, every message not read is counted lost on its topic."""
    bag = convert(SHIPPED, tmp_path / 'bz2.bag', '--compress', 'bz2')
    whole = BagReader(bag)
    assert len(list(whole.raw_messages())) == whole.info.message_count
    small = BagReader(bag, max_chunk_bytes=100_000)
    got = list(small.raw_messages())
    assert got == [] and small.damage.total == whole.info.message_count
    assert 'beyond the cap of 100000 bytes' in small.damage.notes[0]


@pytest.mark.parametrize('name, content, words', [
    ('garbage.bag', b'#ROSBAG V2.0\n' + bytes(range(256)) * 20, 'cannot read the ROS 1 bag'),
    ('empty.bag', b'', 'cannot read the ROS 1 bag'),
    ('alone.db3', b'SQLite format 3\x00', 'rosbag2 folder'),
])
def test_bad_foreign_files_are_one_line_errors(tmp_path, name, content, words):
    bag = tmp_path / name
    bag.write_bytes(content)
    rc, _, err = replay(bag, tmp_path / 'out')
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1 and words in lines[0] and str(bag) in lines[0], err
    assert not (tmp_path / 'out').exists()


def test_corrupt_db3_in_its_folder_is_a_one_line_error(converted, tmp_path):
    import shutil
    bag = tmp_path / 'broken'
    shutil.copytree(converted['sqlite3'], bag)
    db3 = next(bag.glob('*.db3'))
    db3.write_bytes(b'SQLite format 3\x00' + bytes(5000))
    rc, _, err = replay(bag, tmp_path / 'out')
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1 and 'sqlite3' in lines[0] and str(bag) in lines[0], err


def test_sqlite3_storage_naming_an_mcap_file_is_refused(tmp_path):
    import shutil
    import yaml
    bag = tmp_path / 'mixed'
    shutil.copytree(SHIPPED, bag)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['storage_identifier'] = 'sqlite3'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    rc, _, err = replay(bag, tmp_path / 'out')
    assert rc == 2 and 'storage sqlite3 but wheeled_furrow.mcap is not a .db3 file' in err
