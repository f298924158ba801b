"""The shipped bags in ``bags/``: present, readable, reproducible from bags/manifest.json.

Also the bad-input paths of ``plow-slip simulate``: exit 2, one line on stderr, nothing left.
"""
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from plow_slip_ros.cli.main import main as run_command
from plow_slip_ros.formats.bag import BagReader
from plow_slip_ros.sim import TOPICS, TRUTH_LABELS, scenario_names

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
MANIFEST = json.loads((BAGS / 'manifest.json').read_text(encoding='utf-8'))
ENTRIES = {e['name']: e for e in MANIFEST['bags']}
EXPECTED_TOPICS = {t.name: t.msgtype for t in TOPICS}


def _sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _mcap_name(entry):
    return next(n for n in entry['files'] if n.endswith('.mcap'))


def test_manifest_covers_every_scenario():
    """Every scenario but the field ones (long evaluation passes, no bag) ships a bag."""
    from plow_slip_ros.sim.scenarios import FIELD_SCENARIOS
    assert set(ENTRIES) == set(scenario_names()) - set(FIELD_SCENARIOS)
    assert FIELD_SCENARIOS and not set(ENTRIES) & set(FIELD_SCENARIOS)
    for name, entry in ENTRIES.items():
        assert entry['scenario'] == name and entry['path'] == f'bags/{name}'
        assert set(entry['files']) == {f'{name}.mcap', 'metadata.yaml'}


def test_total_size_is_small():
    total = sum(p.stat().st_size for p in BAGS.rglob('*') if p.is_file())
    assert total < 15e6


@pytest.mark.parametrize('name', sorted(ENTRIES))
def test_shipped_bag_matches_manifest(name):
    entry = ENTRIES[name]
    folder = ROOT / entry['path']
    assert sorted(p.name for p in folder.iterdir()) == sorted(entry['files'])
    for fname, info in entry['files'].items():
        assert (folder / fname).stat().st_size == info['bytes']
        assert _sha256(folder / fname) == info['sha256'], fname


@pytest.mark.parametrize('name', sorted(ENTRIES))
def test_shipped_bag_opens_with_bagreader(name):
    entry = ENTRIES[name]
    reader = BagReader(ROOT / entry['path'])
    assert not reader.info.truncated
    assert reader.info.topics == EXPECTED_TOPICS == entry['topics']
    assert reader.info.message_count == entry['message_count']
    first = next(iter(reader.raw_messages(['/truth/state'])))
    labels = reader.deserializer()(first.data, first.msgtype).layout.dim[0].label
    assert labels.split(',') == list(TRUTH_LABELS)


@pytest.mark.parametrize('name', sorted(ENTRIES))
def test_shipped_bag_opens_with_rosbags_anyreader(name):
    entry = ENTRIES[name]
    with AnyReader([ROOT / entry['path']]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == EXPECTED_TOPICS
        assert reader.message_count == entry['message_count']
        assert math.isclose((reader.end_time - reader.start_time) * 1e-9,
                            entry['duration'], abs_tol=0.02)
        conn = next(c for c in reader.connections if c.topic == '/hitch/wrench')
        _, stamp, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert msg.header.frame_id == 'hitch' and msg.wrench.force.x < 0.0
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp


def _numbers(msg, out):
    """Every number of a decoded message, depth first (strings and names compared apart)."""
    if hasattr(msg, '__dataclass_fields__'):
        for name in msg.__dataclass_fields__:
            _numbers(getattr(msg, name), out)
    elif isinstance(msg, (list, tuple)):
        for item in msg:
            _numbers(item, out)
    elif isinstance(msg, np.ndarray):
        out.extend(msg.astype(float).ravel().tolist())
    elif isinstance(msg, (bool, int, float)):
        out.append(float(msg))
    else:
        out.append(msg)
    return out


def _same_messages(mine, shipped):
    """Same topics, stamps and types, each number equal to 1e-9 relative, 1e-12 absolute.

    numpy's float64 sin, cos and exp take a different SIMD path per CPU (AVX-512 or AVX2),
    which changes the last bit of some values; anything beyond that is a real change.
    """
    ra, rb = BagReader(mine), BagReader(shipped)
    a, b = list(ra.raw_messages()), list(rb.raw_messages())
    decode = ra.deserializer()
    assert len(a) == len(b)
    for x, y in zip(a, b):
        where = (x.topic, x.log_time_ns)
        assert (x.topic, x.log_time_ns, x.msgtype) == (y.topic, y.log_time_ns, y.msgtype)
        if x.data == y.data:
            continue
        na = _numbers(decode(x.data, x.msgtype), [])
        nb = _numbers(decode(y.data, y.msgtype), [])
        assert len(na) == len(nb), where
        for va, vb in zip(na, nb):
            if isinstance(va, float) and isinstance(vb, float):
                assert math.isclose(va, vb, rel_tol=1e-9, abs_tol=1e-12), (*where, va, vb)
            else:
                assert va == vb, (*where, va, vb)


@pytest.mark.parametrize('name', sorted(ENTRIES))
def test_regenerated_bag_is_the_shipped_one(name, tmp_path, capsys):
    """The manifest's command rebuilds the same bag (metadata.yaml has no wall time).

    Bit-identical on a CPU with the generator's SIMD extensions; elsewhere the same
    messages to the last bits of numpy's vectorised transcendental functions.
    """
    entry = ENTRIES[name]
    out = tmp_path / name                   # same folder name: metadata.yaml names the .mcap
    argv = ['simulate', '--scenario', entry['scenario'], '--duration', str(entry['duration']),
            '--seed', str(entry['seed']), '-o', str(out)]
    if not entry['compress']:
        argv.append('--no-compress')
    assert run_command(argv) == 0
    assert capsys.readouterr().err == ''
    generator = MANIFEST['generator']
    for fname, info in entry['files'].items():
        mine, shipped = out / fname, ROOT / entry['path'] / fname
        if mine.read_bytes() == shipped.read_bytes():
            assert _sha256(mine) == info['sha256']
        elif fname.endswith('.mcap'):
            _same_messages(out, ROOT / entry['path'])
        else:
            raise AssertionError(f'{fname} differs from the shipped one (shipped with '
                                 f'{generator})')
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]     # no temporary left


@pytest.mark.parametrize('argv, words', [
    (['--scenario', 'no_such_scenario'], 'unknown scenario'),
    (['--scenario', 'wheeled_furrow', '--duration', '-5'], 'duration'),
    (['--scenario', 'wheeled_furrow', '--duration', '0'], 'duration'),
    (['--scenario', 'wheeled_furrow', '--duration', 'nan'], 'duration'),
    (['--scenario', 'wheeled_furrow', '--duration', '1e9'], 'duration'),
    (['--scenario', 'wheeled_furrow', '--seed', '-1'], 'seed'),
    ([], '--scenario'),
])
def test_simulate_bad_input(argv, words, tmp_path, capsys):
    out = tmp_path / 'bag'
    rc = run_command(['simulate', *argv, '-o', str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert 'Traceback' not in err
    assert list(tmp_path.iterdir()) == []


def test_simulate_refuses_existing_output(tmp_path, capsys):
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    rc = run_command(['simulate', '--scenario', 'symmetric_control', '--duration', '1',
                      '-o', str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and 'exists' in err
    assert [p.name for p in tmp_path.iterdir()] == ['bag']
    assert [p.name for p in out.iterdir()] == ['keep.txt'] and \
        (out / 'keep.txt').read_text() == 'mine'


def test_simulate_list(capsys):
    assert run_command(['simulate', '--list']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == list(scenario_names())
    assert all(len(ln.split(maxsplit=1)) == 2 for ln in lines)


def test_simulate_short_uncompressed(tmp_path, capsys):
    out = tmp_path / 'short'
    assert run_command(['simulate', '--scenario', 'wheeled_furrow', '--duration', '0.5',
                        '--no-compress', '-o', str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    reader = BagReader(out)
    assert reader.info.topics == EXPECTED_TOPICS
    assert reader.info.message_count == 2 * 51 + 4 * 26


def test_default_seed_is_the_shipped_bags_seed(tmp_path, capsys):
    """``simulate`` without --seed writes what the manifest's seed writes."""
    seeds = {e['seed'] for e in ENTRIES.values()}
    assert len(seeds) == 1
    argv = ['simulate', '--scenario', 'wheeled_furrow', '--duration', '0.5', '-o']
    assert run_command([*argv, str(tmp_path / 'a' / 'bag')]) == 0
    assert run_command([*argv, str(tmp_path / 'b' / 'bag'), '--seed', str(*seeds)]) == 0
    assert run_command([*argv, str(tmp_path / 'c' / 'bag'), '--seed', '7']) == 0
    mcap = [(tmp_path / d / 'bag' / 'bag.mcap').read_bytes() for d in 'abc']
    assert mcap[0] == mcap[1] != mcap[2]
    assert f'seed {seeds.pop()},' in capsys.readouterr().out.splitlines()[0]


@pytest.mark.parametrize('name', sorted(ENTRIES))
def test_preset_for_bag_is_the_scenario_kind(name):
    from plow_slip_ros.pipeline.config import preset_for_bag
    from plow_slip_ros.sim import get_scenario
    assert preset_for_bag(ROOT / ENTRIES[name]['path']) == get_scenario(name).kind


@pytest.mark.parametrize('scenario', ('crawler_offset_plow', 'wheeled_furrow'))
def test_kind_key_is_the_one_the_simulator_writes(scenario, tmp_path):
    """``pipeline.config.KIND_KEY`` is the ``custom_data`` key sim/bag.py writes the kind to."""
    from plow_slip_ros.formats.bag import BagReader
    from plow_slip_ros.pipeline.config import KIND_KEY, preset_for_bag
    from plow_slip_ros.sim import get_scenario, simulate
    out = tmp_path / 'bag'
    simulate(scenario, 0.2, 1, out)
    custom = BagReader(out).metadata['rosbag2_bagfile_information']['custom_data']
    kind = get_scenario(scenario).kind
    assert custom[KIND_KEY] == kind
    assert preset_for_bag(out) == kind
    assert {'tracked', 'wheeled'} == {get_scenario(n).kind for n in ENTRIES}
