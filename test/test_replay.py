"""Offline replay (``plow-slip replay``, :func:`plow_slip_ros.tools.replay.replay`) of bags.

* Golden figures of the five shipped bags, with the tolerance of each figure, in
  ``test/data/replay_golden.json``. Regenerate after an intended change of the results with
  ``.venv/bin/python test/test_replay.py --regenerate`` (keeps the stored tolerances).
* Physics that holds whatever the golden numbers: the prediction error is a small part of the
  true curvature, the correction opposes the turn, a symmetric unit gets no correction,
  adaptation helps where the sides differ.
* The output bag (types, copied inputs, frames, stamps, QoS), byte-identical reruns, a bare
  ``.mcap`` like its folder, and every bad input: exit 2, one line, nothing left behind.

Every shipped bag is replayed once per module (``replays``) and the results are shared.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from install_space import executable  # noqa: E402
from cli_in_process import cli  # noqa: E402
from plow_slip_ros.cli.main import main  # noqa: E402
from plow_slip_ros.formats.params_file import config_dir  # noqa: E402
from plow_slip_ros.pipeline.outputs import OUTPUTS, outputs_for  # noqa: E402
from plow_slip_ros.pipeline.ports import PORTS  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
GOLDEN = Path(__file__).resolve().parent / 'data' / 'replay_golden.json'
PLOW_SLIP = executable('plow-slip')
NS = 1_000_000_000                   # [ns/s]
BAG_NAMES = tuple(b['name'] for b in json.loads(
    (BAGS / 'manifest.json').read_text(encoding='utf-8'))['bags'])
#: The topics a simulated bag holds besides the outputs: the node's inputs and the truth.
INPUT_TOPICS = (*(port.bag_topic for port in PORTS), '/truth/state', '/truth/odom')
TURNING = ('crawler_offset_plow', 'wheeled_furrow')       # fixed steering, the unit curves
#: Bags whose left and right soils differ (furrow bottom vs stubble): adaptation must help.
SOIL_DIFFERENCE = ('wheeled_furrow', 'wheeled_soil_change', 'wheeled_draft_step')
CONTROL = {'wheeled': 'steering_angle_correction', 'tracked': 'track_speed_ratio_correction'}
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'

#: Tolerance of a new golden figure, by its name (the first matching prefix wins); the stored
#: ones in the JSON are what the test uses. See the JSON's "_note" for the reasons.
DEFAULT_TOLERANCES = (
    ('config', {'abs': 0, 'rel': 0}),
    ('truth_curvature_rms', {'abs': 1e-12, 'rel': 1e-9}),
    ('last.soil_estimate.updates', {'abs': 0, 'rel': 0}),
    ('last.soil_estimate.', {'abs': 1e-6, 'rel': 1e-6}),
    ('last.', {'abs': 1e-9, 'rel': 1e-6}),
    ('curvature_rms_error', {'abs': 1e-9, 'rel': 1e-6}),
    ('adaptation_off.curvature_rms_error', {'abs': 1e-9, 'rel': 1e-6}),
    ('', {'abs': 0, 'rel': 0}),    # counts: cycles, messages, invalid inputs, topic counts
)


# -- helpers ---------------------------------------------------------------------------------
def typestore():
    """The ROS 2 Jazzy typestore of rosbags."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


TYPESTORE = typestore()


def cli_process(*argv: str) -> subprocess.CompletedProcess:
    """``plow-slip ARGV`` as the user runs it (own process, stderr a pipe)."""
    return subprocess.run([str(PLOW_SLIP), *argv], capture_output=True, text=True,
                          timeout=180, cwd=ROOT)


def replay_json(bag: Path, out: Path, *extra: str) -> dict:
    """Replay ``bag`` into ``out`` with the CLI and return its ``--json`` summary."""
    rc, stdout, stderr = cli('replay', str(bag), '-o', str(out), '--json', *extra)
    assert rc == 0, stderr
    return json.loads(stdout)


def read_bag(path: Path, topics=None, *, decode: bool = True) -> dict[str, list]:
    """``{topic: [(log time ns, message or raw bytes), ...]}`` read with rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, t, raw in reader.messages(connections=conns):
            out.setdefault(conn.topic, []).append(
                (t, reader.deserialize(raw, conn.msgtype) if decode else bytes(raw)))
    return out


def bag_topics(path: Path) -> dict[str, tuple[str, int]]:
    """``{topic: (type, message count)}`` of a bag folder (AnyReader)."""
    from rosbags.highlevel import AnyReader
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}


def figures(summary: dict, out: Path) -> dict:
    """The golden figures of one replay: its summary and the last value of some outputs."""
    fig: dict = {'config': Path(summary['config']).name}
    for key in ('messages', 'cycles', 'valid_cycles', 'curvature_rms_error',
                'truth_curvature_rms'):
        fig[key] = summary[key]
    for key, value in summary['invalid_inputs'].items():
        fig[f'invalid_inputs.{key}'] = value
    for topic, (_, count) in sorted(bag_topics(out).items()):
        if topic.startswith('/plow_slip/') or topic == '/diagnostics':
            fig[f'count.{topic}'] = count
    ns = '/plow_slip/'
    last = {topic: msgs[-1][1] for topic, msgs in read_bag(out, {
        ns + n for n in ('curvature_correction', 'steering_angle_correction',
                         'track_speed_ratio_correction', 'heading_offset', 'slip_state',
                         'soil_estimate')}).items()}
    for name in ('curvature_correction', 'steering_angle_correction',
                 'track_speed_ratio_correction', 'heading_offset'):
        if ns + name in last:              # the control correction of the bag's kind only
            fig[f'last.{name}'] = float(last[ns + name].data)
    fig['last.slip_state.kappa'] = labelled(last[ns + 'slip_state'])['kappa']
    if ns + 'soil_estimate' in last:
        soil = labelled(last[ns + 'soil_estimate'])
        for key in ('lateral_force_bias', 'yaw_moment_bias', 'updates'):
            fig[f'last.soil_estimate.{key}'] = soil[key]
    return fig


def labelled(msg) -> dict[str, float]:
    """A labelled Float64MultiArray (one dimension, the names in its label), as a dict."""
    (dim,) = msg.layout.dim
    assert dim.size == dim.stride == len(msg.data) and msg.layout.data_offset == 0
    return dict(zip(dim.label.split(','), map(float, msg.data)))


def kind_of(summary: dict) -> str:
    """The tractor kind of a replay's parameter file."""
    from plow_slip_ros.formats.params_file import read_parameter_file
    return read_parameter_file(summary['config'])['tractor.kind']


def tolerance(key: str) -> dict:
    """The default tolerance of a new golden figure."""
    return next(dict(tol) for prefix, tol in DEFAULT_TOLERANCES if key.startswith(prefix))


def mismatches(expected: dict, got: dict) -> list[str]:
    """Figures outside |got - value| <= abs + rel |value| (strings and None: equal)."""
    bad = []
    for key, spec in expected.items():
        if key not in got:
            bad.append(f'{key}: missing')
            continue
        value, actual = spec['value'], got[key]
        if isinstance(value, (str, type(None))) or isinstance(actual, (str, type(None))):
            ok = value == actual
        else:
            ok = math.isfinite(actual) and abs(actual - value) <= spec['abs'] + spec['rel'] * abs(
                value)
        if not ok:
            bad.append(f'{key}: expected {value!r} (abs {spec["abs"]}, rel {spec["rel"]}), '
                       f'got {actual!r}')
    bad += [f'{key}: not in the golden file' for key in got if key not in expected]
    return bad


def replay_everything(root: Path) -> tuple[dict, dict]:
    """Replay every shipped bag (default preset) and the soil-difference bags without
    adaptation into ``root``: ({name: (summary, out)}, {name: (summary, out)})."""
    on, off = {}, {}
    for name in BAG_NAMES:
        out = root / 'on' / name
        on[name] = (replay_json(BAGS / name, out), out)
    for name in SOIL_DIFFERENCE:
        out = root / 'off' / name
        off[name] = (replay_json(BAGS / name, out, '--set', 'adaptation.enabled=false'), out)
    return on, off


def no_output_left(out: Path) -> list[str]:
    """What a failed replay left at ``out`` or as a temporary beside it (should be [])."""
    left = [str(out)] if out.exists() else []
    if out.parent.is_dir():
        left += [p.name for p in out.parent.iterdir() if p.name.startswith(f'.{out.name}.')]
    return left


# -- fixtures --------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def golden():
    """The golden file."""
    return json.loads(GOLDEN.read_text(encoding='utf-8'))


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Every shipped bag replayed once with its default preset (and, for the soil-difference
    bags, once more with adaptation off)."""
    return replay_everything(tmp_path_factory.mktemp('replays'))


@pytest.fixture(scope='module')
def replays(runs):
    """``{bag name: (summary, output folder)}`` with the default preset."""
    return runs[0]


@pytest.fixture(scope='module')
def replays_off(runs):
    """``{bag name: (summary, output folder)}`` with ``adaptation.enabled=false``."""
    return runs[1]


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """A 4 s simulated wheeled_furrow bag."""
    from plow_slip_ros.sim import simulate
    out = tmp_path_factory.mktemp('short') / 'short'
    simulate('wheeled_furrow', 4.0, 3, out)
    return out


# -- golden figures --------------------------------------------------------------------------
def test_golden_file_covers_every_shipped_bag(golden):
    assert set(golden['bags']) == set(BAG_NAMES)
    for name, figs in golden['bags'].items():
        for key, spec in figs.items():
            assert set(spec) == {'value', 'abs', 'rel'}, (name, key)
            assert spec['abs'] >= 0 and spec['rel'] >= 0, (name, key)


@pytest.mark.parametrize('name', BAG_NAMES)
def test_golden_figures(replays, golden, name):
    summary, out = replays[name]
    expected = {k: v for k, v in golden['bags'][name].items()
                if not k.startswith('adaptation_off.')}
    assert mismatches(expected, figures(summary, out)) == []


def test_default_preset_follows_the_bag_kind(replays):
    for name, (summary, _) in replays.items():
        kind = 'tracked' if name.startswith('crawler') else 'wheeled'
        assert Path(summary['config']) == config_dir() / f'{kind}.yaml', name


# -- physics, independent of the golden numbers ----------------------------------------------
def series(out: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(log time [s], value) of a Float64 output."""
    msgs = read_bag(out, {f'/plow_slip/{name}'})[f'/plow_slip/{name}']
    return (np.array([t for t, _ in msgs]) / NS, np.array([m.data for _, m in msgs]))


def truth_curvature(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(log time [s], true curvature [1/m]) from /truth/state."""
    msgs = read_bag(bag, {'/truth/state'})['/truth/state']
    index = msgs[0][1].layout.dim[0].label.split(',').index('curvature')
    return (np.array([t for t, _ in msgs]) / NS, np.array([m.data[index] for _, m in msgs]))


@pytest.mark.parametrize('name', TURNING)
def test_prediction_error_is_small_against_the_turn(replays, name):
    """Fixed steering, the unit curves at ~0.02 1/m: the error is below 15 % of it (~7-8 %)."""
    summary = replays[name][0]
    assert summary['valid_cycles'] >= 0.99 * summary['cycles']
    assert summary['truth_curvature_rms'] > 0.01
    assert summary['curvature_rms_error'] < 0.15 * summary['truth_curvature_rms']


@pytest.mark.parametrize('name', TURNING)
def test_correction_opposes_the_turn(replays, name):
    """The slip turns the unit (true curvature < 0: right); the correction asks for the
    opposite curvature and the control (+ left for both kinds) has the same sign."""
    summary, out = replays[name]
    truth = truth_curvature(BAGS / name)[1].mean()
    correction = series(out, 'curvature_correction')[1]
    kind = 'tracked' if Path(summary['config']).stem == 'tracked' else 'wheeled'
    control = series(out, CONTROL[kind])[1]
    assert abs(truth) > 0.01
    assert np.sign(correction.mean()) == -np.sign(truth)
    assert np.mean(np.sign(correction) == -np.sign(truth)) > 0.99
    # zero steering: the correction cancels the whole slip curvature
    assert abs(correction.mean() + truth) < 0.1 * abs(truth)
    assert np.sign(control.mean()) == np.sign(correction.mean())


def test_symmetric_bag_gets_no_correction(replays):
    """Mirror-symmetric unit driving straight: corrections are noise around zero, a tenth of
    what the turning bags get (~0.02 1/m, ~0.06 rad); the adaptation removes the preset's
    furrow asymmetry."""
    out = replays['symmetric_control'][1]
    t, kappa = series(out, 'curvature_correction')
    delta = series(out, 'steering_angle_correction')[1]
    assert abs(kappa.mean()) < 5e-4
    assert np.sqrt(np.mean(kappa ** 2)) < 2e-3
    assert np.abs(kappa).max() < 5e-3
    assert abs(delta.mean()) < 1e-3
    assert np.abs(delta).max() < 0.015
    assert '/plow_slip/track_speed_ratio_correction' not in bag_topics(out)   # wheeled


def test_symmetric_model_on_symmetric_bag(tmp_path, symmetric_wheeled):
    """The same with a symmetric model (level, one soil) and no adaptation: the model alone
    predicts no turn from a central plow's wrench."""
    from plow_slip_ros.formats.params_file import read_parameter_file, split_parameters
    from plow_slip_ros.pipeline.settings import Settings
    from plow_slip_ros.tools.replay import replay
    node = split_parameters(read_parameter_file(ROOT / 'config' / 'wheeled.yaml'))[1]
    node['adaptation.enabled'] = False
    out = tmp_path / 'sym'
    summary = replay(BAGS / 'symmetric_control', out, symmetric_wheeled,
                     Settings.from_flat(node), progress=False)
    assert summary.valid_cycles >= 0.99 * summary.cycles
    kappa = series(out, 'curvature_correction')[1]
    assert abs(kappa.mean()) < 2e-4
    assert np.sqrt(np.mean(kappa ** 2)) < 2e-3
    assert summary.curvature_rms_error < 2e-3


def test_adaptation_helps_where_the_soils_differ(replays, replays_off, golden):
    """Observed (on / off RMS curvature error): furrow 0.67, draft step 0.67, soil change
    0.35. Required: on <= 0.8 off on every soil-difference bag, on <= 0.5 off where the soil
    changes in the bag; the off figures are golden too."""
    for name in SOIL_DIFFERENCE:
        on, off = replays[name][0], replays_off[name][0]
        spec = {'adaptation_off.curvature_rms_error':
                golden['bags'][name]['adaptation_off.curvature_rms_error']}
        assert mismatches(spec, {'adaptation_off.curvature_rms_error':
                                 off['curvature_rms_error']}) == [], name
        assert on['cycles'] == off['cycles'], name
        assert on['curvature_rms_error'] <= 0.8 * off['curvature_rms_error'], name
    soil = replays['wheeled_soil_change'][0], replays_off['wheeled_soil_change'][0]
    assert soil[0]['curvature_rms_error'] <= 0.5 * soil[1]['curvature_rms_error']


def test_soil_estimate_only_with_adaptation(replays, replays_off):
    assert '/plow_slip/soil_estimate' in bag_topics(replays['wheeled_furrow'][1])
    topics = bag_topics(replays_off['wheeled_furrow'][1])
    assert '/plow_slip/soil_estimate' not in topics
    assert {row.topic for row in outputs_for('wheeled') if row.name != 'soil_estimate'} <= \
        set(topics)


# -- the output bag --------------------------------------------------------------------------
@pytest.mark.parametrize('name', BAG_NAMES)
def test_output_topics_and_types(replays, name):
    """The outputs of the bag's tractor kind (only its control correction), /tf, /tf_static."""
    topics = bag_topics(replays[name][1])
    kind = kind_of(replays[name][0])
    rows = outputs_for(kind)
    for row in rows:
        assert topics[row.topic][0] == row.msgtype, row.name
        assert topics[row.topic][1] > 0, row.name
    other = {'wheeled': 'track_speed_ratio_correction',
             'tracked': 'steering_angle_correction'}[kind]
    assert f'/plow_slip/{other}' not in topics
    assert topics['/diagnostics'][0] == 'diagnostic_msgs/msg/DiagnosticArray'
    assert topics['/diagnostics'][1] >= 59       # 1 s period over 60 s
    source = bag_topics(BAGS / name)
    assert topics['/tf'] == ('tf2_msgs/msg/TFMessage', source['/odom'][1])   # one per odom
    assert topics['/tf_static'] == ('tf2_msgs/msg/TFMessage', 1)
    assert {t: topics[t] for t in source} == source
    assert set(topics) == set(source) | {row.topic for row in rows} | {
        '/diagnostics', '/tf', '/tf_static'}


@pytest.mark.parametrize('name', ('crawler_offset_plow', 'wheeled_furrow'))
def test_tf_follows_the_odometry_and_the_mounting(replays, name):
    """/tf is odom -> base_link at each odometry message; /tf_static the sensor mounting."""
    import math as m
    from plow_slip_ros.formats.params_file import read_parameter_file
    summary, out = replays[name]
    flat = read_parameter_file(summary['config'])
    msgs = read_bag(out, {'/tf', '/tf_static', '/odom'})
    odom = msgs['/odom']
    assert len(msgs['/tf']) == len(odom)
    for (t_tf, tf), (t_odom, o) in zip(msgs['/tf'], odom):
        (tr,) = tf.transforms
        assert t_tf == t_odom and tr.header.stamp == o.header.stamp
        assert (tr.header.frame_id, tr.child_frame_id) == (
            flat['frames.odom'], flat['frames.base_link'])
        p, q = o.pose.pose.position, o.pose.pose.orientation
        assert (tr.transform.translation.x, tr.transform.translation.y,
                tr.transform.translation.z) == (p.x, p.y, 0.0)
        assert (tr.transform.rotation.z, tr.transform.rotation.w) == (q.z, q.w)
    ((t_static, static),) = msgs['/tf_static']
    (mount,) = static.transforms
    assert t_static == min(t for t, _ in odom + msgs['/tf'])
    assert (mount.header.frame_id, mount.child_frame_id) == (
        flat['frames.base_link'], flat['frames.hitch'])
    assert (mount.transform.translation.x, mount.transform.translation.y) == (
        flat['wrench_sensor.x'], flat['wrench_sensor.y'])
    assert mount.transform.rotation.z == pytest.approx(m.sin(flat['wrench_sensor.yaw'] / 2),
                                                       abs=1e-15)
    markers = read_bag(out, {'/plow_slip/markers'})['/plow_slip/markers']
    life = markers[0][1].markers[0].lifetime        # a few marker periods, not forever
    assert life.sec * NS + life.nanosec == round(3 * NS / min(
        flat.get('cycle.rate', 20.0), flat.get('visualization.rate', 10.0) or 1e9))


@pytest.mark.parametrize('name', BAG_NAMES)
def test_no_shipped_replay_reports_a_rate_drop(replays, name):
    """The default input.*.expected_rate: monitored (a rate shown) but no false WARN."""
    msgs = read_bag(replays[name][1], {'/diagnostics'})['/diagnostics']
    inputs = [s for _, m in msgs for s in m.status if s.name == 'plow_slip: inputs']
    assert len(inputs) >= 59
    assert not [s.message for s in inputs if 'rate' in s.message]
    shown = {kv.key for s in inputs for kv in s.values if kv.key.endswith('.rate')}
    assert shown == {f'{p.name}.rate' for p in PORTS}


def test_a_real_rate_drop_is_reported_with_the_defaults():
    """A 5 Hz wrench WARNs against the default 20 Hz; an IMU never received does not."""
    from plow_slip_ros.pipeline.config import load_params
    from plow_slip_ros.pipeline.inputs import yaw_quaternion
    from plow_slip_ros.pipeline.processor import SlipProcessor
    from plow_slip_ros.pipeline.settings import Settings
    proc = SlipProcessor(load_params(str(ROOT / 'config' / 'wheeled.yaml')), Settings())
    t0 = 1_700_000_000 * NS
    messages = []
    for i in range(301):                        # 3 s: odometry at 100 Hz, wrench at 5 Hz
        now = t0 + i * NS // 100
        proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *yaw_quaternion(0.0), 2.0, 0.0, 0.0,
                     received_ns=now)
        if i % 20 == 0:
            proc.on_wrench(now, 'hitch', -12000.0, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        if i % 100 == 0:
            messages.append(proc.diagnostics(now)[0].message)
    assert 'wrench rate 5.0 Hz below 0.8 x the expected 20 Hz' in messages[-1]
    assert 'odom rate' not in messages[-1] and 'imu' not in messages[-1]


@pytest.mark.parametrize('name', BAG_NAMES)
def test_inputs_copied_byte_for_byte(replays, name):
    source = read_bag(BAGS / name, INPUT_TOPICS, decode=False)
    copied = read_bag(replays[name][1], INPUT_TOPICS, decode=False)
    assert set(source) == set(INPUT_TOPICS)
    for topic in INPUT_TOPICS:
        assert len(copied[topic]) == len(source[topic]), topic
        assert copied[topic] == source[topic], topic


@pytest.mark.parametrize('name', ('crawler_offset_plow', 'wheeled_soil_change'))
def test_output_frames_and_stamps(replays, name):
    """Stamped outputs carry the preset's frames; every stamp and log time lies in the bag."""
    from plow_slip_ros.formats.params_file import read_parameter_file
    summary, out = replays[name]
    flat = read_parameter_file(summary['config'])
    info = yaml.safe_load((BAGS / name / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    start = info['starting_time']['nanoseconds_since_epoch']
    end = start + info['duration']['nanoseconds']
    msgs = read_bag(out, {f'/plow_slip/{n}' for n in OUTPUTS} | {'/diagnostics'})

    def stamp(header) -> int:
        return header.stamp.sec * NS + header.stamp.nanosec

    headers = []
    for topic, items in msgs.items():
        for t, msg in items:
            assert start <= t <= end, topic
            if topic == '/plow_slip/steering_correction':
                headers.append((topic, msg.header, flat['frames.base_link']))
            elif topic == '/plow_slip/predicted_path':
                headers.append((topic, msg.header, flat['frames.odom']))
                headers += [(topic, p.header, flat['frames.odom']) for p in msg.poses]
            elif topic == '/plow_slip/markers':
                headers += [(topic, m.header, flat['frames.base_link']) for m in msg.markers]
            elif topic == '/diagnostics':   # diagnostic_updater convention: no frame
                assert start <= stamp(msg.header) <= end
    assert {topic for topic, _, _ in headers} == {
        '/plow_slip/steering_correction', '/plow_slip/predicted_path', '/plow_slip/markers'}
    for topic, header, frame in headers:
        assert header.frame_id == frame != '', topic
        assert start <= stamp(header) <= end, topic


@pytest.mark.parametrize('name', ('crawler_offset_plow', 'wheeled_furrow'))
def test_output_metadata_has_qos_and_counts(replays, name):
    out = replays[name][1]
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['storage_identifier'] == 'mcap'
    counts = {t: c for t, (_, c) in bag_topics(out).items()}
    listed = {}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        listed[meta['name']] = entry['message_count']
        qos = meta['offered_qos_profiles']
        assert isinstance(qos, list) and qos, meta['name']
        assert {'reliability', 'durability', 'history', 'depth'} <= set(qos[0]), meta['name']
        # tf2 listens to /tf_static transient local: a volatile offer would not match
        assert qos[0]['durability'] == (
            'transient_local' if meta['name'] == '/tf_static' else 'volatile'), meta['name']
    assert listed == counts
    assert info['message_count'] == sum(counts.values())


# -- determinism, bare .mcap -----------------------------------------------------------------
def test_replay_is_byte_identical(replays, tmp_path):
    name = 'wheeled_furrow'
    first = replays[name][1]
    second = tmp_path / name                      # same folder name: same .mcap name
    replay_json(BAGS / name, second)
    assert sorted(p.name for p in second.iterdir()) == sorted(p.name for p in first.iterdir())
    for part in (f'{name}.mcap', 'metadata.yaml'):
        assert (second / part).read_bytes() == (first / part).read_bytes(), part


def mcap_summary_and_messages(mcap: Path) -> tuple[object, list]:
    """The MCAP summary and every message ((topic, log time, data)) by the ``mcap`` reader."""
    from mcap.reader import make_reader
    with open(mcap, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages()]
    return summary, msgs


@pytest.mark.parametrize('compression', ('zstd', 'lz4'))
def test_compressed_output_reads_with_rosbags_and_mcap(short_bag, tmp_path, compression):
    out = tmp_path / 'out'
    args = () if compression == 'zstd' else ('--compression', compression)   # zstd: default
    replay_json(short_bag, out, *args)
    summary, msgs = mcap_summary_and_messages(out / 'out.mcap')
    assert summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {compression}
    assert all(c.compressed_size < c.uncompressed_size for c in summary.chunk_indexes)
    decoded = read_bag(out)                 # rosbags: every message deserialises
    by_topic: dict[str, list] = {}
    for topic, t, data in msgs:
        by_topic.setdefault(topic, []).append((t, data))
    assert {t: len(v) for t, v in decoded.items()} == {t: len(v) for t, v in by_topic.items()}
    assert sum(map(len, decoded.values())) == summary.statistics.message_count
    raw = read_bag(out, decode=False)
    for topic, items in by_topic.items():          # both readers see the same bytes
        assert sorted(items) == sorted(raw[topic]), topic
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(msgs)


def test_outputs_only_leaves_the_inputs_out(short_bag, tmp_path):
    full, lean = tmp_path / 'full', tmp_path / 'lean'
    a = replay_json(short_bag, full)
    b = replay_json(short_bag, lean, '--outputs-only', '--compression', 'none')
    same = ('output', 'wall_time', 'real_time_factor', 'output_bytes')
    assert {k: v for k, v in a.items() if k not in same} == {
        k: v for k, v in b.items() if k not in same}
    lean_msgs = read_bag(lean, decode=False)
    assert not set(lean_msgs) & set(INPUT_TOPICS)
    assert set(lean_msgs) == set(read_bag(full, decode=False)) - set(INPUT_TOPICS)
    full_msgs = read_bag(full, lean_msgs, decode=False)
    assert lean_msgs == full_msgs               # the same outputs, byte for byte


def test_unknown_compression_is_refused(short_bag, tmp_path, capsys):
    rc = main(['replay', str(short_bag), '-o', str(tmp_path / 'out'), '--compression', 'gz'])
    assert rc == 2
    assert 'gz' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_bare_mcap_replays_like_its_folder(replays, tmp_path):
    name = 'wheeled_furrow'                       # wheeled: the default without metadata too
    bare = tmp_path / 'bare' / f'{name}.mcap'
    bare.parent.mkdir()
    shutil.copyfile(BAGS / name / f'{name}.mcap', bare)
    out = tmp_path / name
    summary = replay_json(bare, out)
    folder_summary, folder_out = replays[name]
    same = ('bag', 'output', 'wall_time', 'real_time_factor')
    assert {k: v for k, v in summary.items() if k not in same} == {
        k: v for k, v in folder_summary.items() if k not in same}
    assert (out / f'{name}.mcap').read_bytes() == (folder_out / f'{name}.mcap').read_bytes()


# -- report and JSON -------------------------------------------------------------------------
def test_report_png_and_json(short_bag, tmp_path, capsys):
    report = tmp_path / 'report.png'
    rc = main(['replay', str(short_bag), '-o', str(tmp_path / 'out'), '--report', str(report),
               '--json'])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert captured.err == ''
    data = report.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    summary = json.loads(captured.out)
    assert Path(summary['config']).name == 'wheeled.yaml'
    assert summary['real_time_factor'] > 0
    assert summary['truncated'] is False
    assert summary['duration'] == pytest.approx(4.0, abs=0.05)
    assert summary['cycles'] > 0 and summary['messages'] > 0


def test_plain_text_summary(short_bag, tmp_path, capsys):
    rc = main(['replay', str(short_bag), '-o', str(tmp_path / 'out')])
    captured = capsys.readouterr()
    assert rc == 0 and captured.err == ''
    assert 'cycles' in captured.out and 'curvature RMS error' in captured.out


# -- bad input -------------------------------------------------------------------------------
def write_bag(path: Path, topics: dict[str, tuple[str, list]]) -> Path:
    """A rosbag2 MCAP folder from ``{topic: (type, [(log time ns, message), ...])}``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    records = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (msgtype, msgs) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            records += [(t, topic, conn, TYPESTORE.serialize_cdr(m, msgtype)) for t, m in msgs]
        for t, _, conn, data in sorted(records, key=lambda r: r[:2]):
            writer.write(conn, t, data)
    return path


def _header(t: int, frame: str):
    types = TYPESTORE.types
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=t // NS, nanosec=t % NS),
        frame_id=frame)


def _wrenches(n: int = 20) -> list:
    types = TYPESTORE.types
    vec = types['geometry_msgs/msg/Vector3']
    t0 = 1_700_000_000 * NS     # [ns]
    out = []
    for i in range(n):
        t = t0 + i * NS // 100   # 100 Hz
        wrench = types['geometry_msgs/msg/Wrench'](force=vec(x=-12e3, y=0.0, z=0.0),
                                                   torque=vec(x=0.0, y=0.0, z=0.0))
        out.append((t, types['geometry_msgs/msg/WrenchStamped'](header=_header(t, 'hitch'),
                                                                wrench=wrench)))
    return out


def case_missing_path(tmp: Path):
    bag = tmp / 'no_such_bag'
    return [str(bag)], str(bag)


def case_folder_without_bag(tmp: Path):
    bag = tmp / 'empty'
    bag.mkdir()
    (bag / 'notes.txt').write_text('not a bag\n')
    return [str(bag)], str(bag)


def case_mcap_without_metadata(tmp: Path):
    bag = tmp / 'nometa'
    bag.mkdir()
    shutil.copyfile(BAGS / 'wheeled_furrow' / 'wheeled_furrow.mcap', bag / 'nometa.mcap')
    return [str(bag)], str(bag)


def case_garbage_mcap(tmp: Path):
    bag = tmp / 'garbage.mcap'
    bag.write_bytes(np.random.default_rng(5).bytes(50_000))
    return [str(bag)], str(bag)


def case_magic_then_garbage(tmp: Path):
    bag = tmp / 'magic'
    shutil.copytree(BAGS / 'wheeled_furrow', bag)
    mcap = bag / 'wheeled_furrow.mcap'
    mcap.write_bytes(b'\x89MCAP0\r\n' + np.random.default_rng(6).bytes(50_000))
    return [str(bag)], str(bag)


def case_not_a_bag_file(tmp: Path):
    bag = tmp / 'bag.db3'
    bag.write_bytes(b'SQLite format 3\x00')
    return [str(bag)], str(bag)


def case_odom_wrong_type(tmp: Path):
    text = TYPESTORE.types['std_msgs/msg/String']
    wrench = _wrenches()
    bag = write_bag(tmp / 'odom_string', {
        '/hitch/wrench': ('geometry_msgs/msg/WrenchStamped', wrench),
        '/odom': ('std_msgs/msg/String', [(t, text(data='not odometry')) for t, _ in wrench])})
    return [str(bag)], str(bag)


def case_missing_odom(tmp: Path):
    bag = write_bag(tmp / 'no_odom', {
        '/hitch/wrench': ('geometry_msgs/msg/WrenchStamped', _wrenches())})
    return [str(bag)], str(bag)


def case_no_messages(tmp: Path):
    bag = write_bag(tmp / 'silent', {'/hitch/wrench': ('geometry_msgs/msg/WrenchStamped', []),
                                     '/odom': ('nav_msgs/msg/Odometry', [])})
    return [str(bag)], str(bag)


def case_unknown_model_parameter(tmp: Path):
    return [str(BAGS / 'symmetric_control'), '--set', 'soil.left.stickiness=1'], \
        'soil.left.stickiness'


def case_unknown_node_parameter(tmp: Path):
    return [str(BAGS / 'symmetric_control'), '--set', 'cycle.speed=3'], 'cycle.speed'


def case_override_out_of_range(tmp: Path):
    return [str(BAGS / 'symmetric_control'), '--set', 'tractor.mass=-5'], 'tractor.mass'


def case_malformed_config(tmp: Path):
    config = tmp / 'broken.yaml'
    config.write_text('plow_slip:\n  ros__parameters:\n    tractor: [kind, wheeled\n')
    return [str(BAGS / 'symmetric_control'), '--config', str(config)], str(config)


def case_config_not_a_mapping(tmp: Path):
    config = tmp / 'list.yaml'
    config.write_text('- 1\n- 2\n')
    return [str(BAGS / 'symmetric_control'), '--config', str(config)], str(config)


BAD_CASES = [case_missing_path, case_folder_without_bag, case_mcap_without_metadata,
             case_garbage_mcap, case_magic_then_garbage,
             case_not_a_bag_file, case_odom_wrong_type, case_missing_odom, case_no_messages,
             case_unknown_model_parameter, case_unknown_node_parameter,
             case_override_out_of_range, case_malformed_config, case_config_not_a_mapping]


@pytest.mark.parametrize('case', BAD_CASES, ids=lambda c: c.__name__[5:])
def test_bad_input(tmp_path, case):
    """Own process: exit 2, one ``plow-slip: error:`` line naming the culprit, no traceback,
    no output and no temporary left."""
    args, culprit = case(tmp_path)
    out = tmp_path / 'results' / 'out'
    proc = cli_process('replay', *args, '-o', str(out))
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('plow-slip: error: ')
    assert culprit in lines[0]
    assert 'Traceback' not in proc.stderr and proc.stdout == ''
    assert no_output_left(out) == []


def test_bad_override_is_not_blamed_on_the_preset(tmp_path, capsys):
    """``--set tractor.mass=-5``: the value from the command line is out of range, the
    preset file is fine; the line must name the override, not ``config file .../wheeled.yaml``
    (``plow-slip solve`` does: ``parameter tractor.mass: -5.0 is outside ...``)."""
    rc = main(['replay', str(BAGS / 'symmetric_control'), '-o', str(tmp_path / 'out'),
               '--set', 'tractor.mass=-5'])
    line = capsys.readouterr().err.strip()
    assert rc == 2
    assert line.startswith('plow-slip: error: parameter tractor.mass: ')
    assert 'config file' not in line and 'wheeled.yaml' not in line


def test_existing_output_is_refused_and_kept(tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('mine\n')
    proc = cli_process('replay', str(BAGS / 'symmetric_control'), '-o', str(out))
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith('plow-slip: error: ') and str(out) in lines[0]
    assert 'Traceback' not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt']
    assert (out / 'keep.txt').read_text() == 'mine\n'
    assert [p.name for p in tmp_path.iterdir()] == ['out']


def test_bad_input_in_process_raises_nothing(tmp_path, capsys):
    """The same through ``main()``: a return code, not an exception."""
    out = tmp_path / 'out'
    rc = main(['replay', str(tmp_path / 'missing'), '-o', str(out)])
    captured = capsys.readouterr()
    assert rc == 2 and len(captured.err.splitlines()) == 1
    assert str(tmp_path / 'missing') in captured.err
    assert no_output_left(out) == []


def test_truncated_mcap_replays_the_readable_part(tmp_path):
    """A copy cut at half its size: exit 0, one warning line, ``truncated: true``, and the
    copied inputs are a prefix of the original's (whole chunks before the cut)."""
    name = 'wheeled_furrow'
    bag = tmp_path / 'cut'
    shutil.copytree(BAGS / name, bag)
    mcap = bag / f'{name}.mcap'
    with open(mcap, 'r+b') as f:
        f.truncate(mcap.stat().st_size // 2)
    out = tmp_path / 'out'
    proc = cli_process('replay', str(bag), '-o', str(out), '--json')
    lines = proc.stderr.splitlines()
    assert proc.returncode == 0, proc.stderr
    assert len(lines) == 1 and lines[0].startswith('plow-slip: warning: '), proc.stderr
    assert str(bag) in lines[0] and 'truncated' in lines[0]
    summary = json.loads(proc.stdout)
    assert summary['truncated'] is True and summary['truncation_note']
    full = read_bag(BAGS / name, INPUT_TOPICS, decode=False)
    total = sum(len(v) for v in full.values())
    assert 0.3 * total < summary['messages'] < 0.7 * total
    assert 0.3 * 60 < summary['duration'] < 0.7 * 60
    assert summary['cycles'] > 0.3 * 1200 and summary['valid_cycles'] > 0
    copied = read_bag(out, INPUT_TOPICS, decode=False)
    assert sum(len(v) for v in copied.values()) == summary['messages']
    for topic, msgs in copied.items():
        assert msgs == full[topic][:len(msgs)], topic
    assert '/plow_slip/curvature_correction' in bag_topics(out)


def scrambled_copy(tmp: Path) -> Path:
    """The shipped wheeled_furrow bag with 2000 bytes in the middle scrambled (a chunk)."""
    bag = tmp / 'scrambled'
    shutil.copytree(BAGS / 'wheeled_furrow', bag)
    mcap = bag / 'wheeled_furrow.mcap'
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 2000] = bytes(b ^ 0x5A for b in data[middle:middle + 2000])
    mcap.write_bytes(bytes(data))
    return bag


def test_corrupt_chunk_is_skipped_counted_and_reported(tmp_path):
    """Summary intact, a chunk scrambled: its messages are counted per topic (its message
    index), the rest replays; one warning per topic; ``--strict``: exit 2, nothing left."""
    bag = scrambled_copy(tmp_path)
    out = tmp_path / 'out'
    proc = cli_process('replay', str(bag), '-o', str(out), '--json')
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    lost = summary['damaged']['messages']
    assert set(lost) >= {'/hitch/wrench', '/odom', '/truth/state'}, lost
    assert summary['messages'] + sum(lost.values()) == 24006
    lines = proc.stderr.splitlines()
    assert len(lines) == len(lost) and 'Traceback' not in proc.stderr
    for topic, n in lost.items():
        assert any(line.startswith('plow-slip: warning: ') and f'{n} damaged {topic} ' in line
                   for line in lines), proc.stderr
    assert summary['valid_cycles'] > 1000
    strict = tmp_path / 'strict'
    proc = cli_process('replay', str(bag), '-o', str(strict), '--strict')
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and '--strict' in lines[0], proc.stderr
    assert no_output_left(strict) == []


def _odometry(t: int):
    types = TYPESTORE.types
    vec = types['geometry_msgs/msg/Vector3']
    point = types['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=0.0)
    quat = types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = types['geometry_msgs/msg/PoseWithCovariance'](
        pose=types['geometry_msgs/msg/Pose'](position=point, orientation=quat),
        covariance=np.zeros(36))
    twist = types['geometry_msgs/msg/TwistWithCovariance'](
        twist=types['geometry_msgs/msg/Twist'](linear=vec(x=2.0, y=0.0, z=0.0),
                                               angular=vec(x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36))
    return types['nav_msgs/msg/Odometry'](header=_header(t, 'odom'), child_frame_id='base_link',
                                          pose=pose, twist=twist)


def write_raw_bag(path: Path, topics: dict[str, tuple[str, list]]) -> Path:
    """A rosbag2 MCAP folder from ``{topic: (declared type, [(log time ns, bytes), ...])}``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    records = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (msgtype, msgs) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            records += [(t, topic, conn, data) for t, data in msgs]
        for t, _, conn, data in sorted(records, key=lambda r: r[:2]):
            writer.write(conn, t, data)
    return path


def test_odometry_payload_on_the_wrench_topic_is_damage(tmp_path):
    """Odometry bytes on a channel declared WrenchStamped: not read as a wrench (the fast
    decoder and rosbags both refuse the size), counted as damaged, one warning line."""
    odom = [(t, bytes(TYPESTORE.serialize_cdr(_odometry(t), 'nav_msgs/msg/Odometry')))
            for t, _ in _wrenches(40)]
    bag = write_raw_bag(tmp_path / 'swapped', {
        '/hitch/wrench': ('geometry_msgs/msg/WrenchStamped', odom),
        '/odom': ('nav_msgs/msg/Odometry', odom)})
    rc, stdout, stderr = cli('replay', str(bag), '-o', str(tmp_path / 'out'), '--json')
    assert rc == 0, stderr
    summary = json.loads(stdout)
    assert summary['damaged']['messages'] == {'/hitch/wrench': 40}
    assert summary['input_messages']['/hitch/wrench'] == 0
    assert summary['accepted_inputs']['/odom'] == 40
    lines = stderr.splitlines()
    assert len(lines) == 1 and 'damaged /hitch/wrench' in lines[0] and 'WrenchStamped' in \
        lines[0]
    rc, _, stderr = cli('replay', str(bag), '-o', str(tmp_path / 'strict'), '--strict')
    assert rc == 2 and '--strict' in stderr and not (tmp_path / 'strict').exists()


def test_input_never_accepted_is_reported(tmp_path):
    """Every wrench in the wrong frame: the replay says so (stderr and summary)."""
    types = TYPESTORE.types
    wrench = [(t, types['geometry_msgs/msg/WrenchStamped'](header=_header(t, 'elsewhere'),
                                                           wrench=m.wrench))
              for t, m in _wrenches(30)]
    odom = [(t, _odometry(t)) for t, _ in _wrenches(30)]
    bag = write_bag(tmp_path / 'frames', {
        '/hitch/wrench': ('geometry_msgs/msg/WrenchStamped', wrench),
        '/odom': ('nav_msgs/msg/Odometry', odom)})
    rc, stdout, stderr = cli('replay', str(bag), '-o', str(tmp_path / 'out'), '--json')
    assert rc == 0, stderr
    summary = json.loads(stdout)
    assert summary['input_messages']['/hitch/wrench'] == 30
    assert summary['accepted_inputs']['/hitch/wrench'] == 0
    assert summary['damaged']['events'] == 0 and summary['valid_cycles'] == 0
    lines = stderr.splitlines()
    assert len(lines) == 1 and '30 /hitch/wrench' in lines[0] and 'accepted' in lines[0]
    assert any('accepted' in w for w in summary['warnings'])


def test_a_year_long_silence_is_not_walked_tick_by_tick(tmp_path, short_bag):
    """The last message a year after the others: the replay ends, its output stays the
    size of the bag's (the gap gives one horizon of watchdog cycles and diagnostics, not
    a year of them), and the outputs right after the silence began say the inputs stopped."""
    from plow_slip_ros.formats.bag import BagReader
    from plow_slip_ros.pipeline.settings import Settings
    from plow_slip_ros.tools.replay import gap_horizon_ns
    msgs = list(BagReader(short_bag).raw_messages())
    year = 365 * 24 * 3600 * NS
    last = msgs[-1].log_time_ns
    far = next(m for m in msgs if m.topic == '/hitch/wrench')
    streams: dict[str, tuple[str, list]] = {}
    for m in msgs:
        streams.setdefault(m.topic, (m.msgtype, []))[1].append((m.log_time_ns, m.data))
    streams['/hitch/wrench'][1].append((last + year, far.data))
    bag = write_raw_bag(tmp_path / 'year', streams)
    plain = replay_json(short_bag, tmp_path / 'plain')
    summary = replay_json(bag, tmp_path / 'out')
    assert summary['skipped_timer_ticks'] > 0.9 * year / (NS / Settings().cycle_rate)
    assert summary['output_bytes'] < plain['output_bytes'] + 200_000
    horizon = gap_horizon_ns(Settings())
    diag = [t for t, _ in read_bag(tmp_path / 'out', ['/diagnostics'], decode=False)
            ['/diagnostics']]
    in_gap = [t for t in diag if last < t < last + year]
    assert in_gap and max(in_gap) <= last + horizon
    assert min(in_gap) < last + 2 * NS
    out_sizes = sum(p.stat().st_size for p in (tmp_path / 'out').iterdir())
    assert out_sizes < 3 * sum(p.stat().st_size for p in (tmp_path / 'plain').iterdir())


def test_emulated_timers_skip_silent_gaps_on_their_grid():
    from plow_slip_ros.pipeline.scheduler import EmulatedTimers
    walk = EmulatedTimers(50, 1000)
    skip = EmulatedTimers(50, 1000, gap_horizon_ns=3000)
    for timers in (walk, skip):
        timers.start(0)
    near = [list(t.until(2000)) for t in (walk, skip)]
    assert near[0] == near[1] and len(near[0]) == 40 + 2
    assert [e for e in near[0] if e[0] == 'diagnostics'] == [('diagnostics', 1000),
                                                             ('diagnostics', 2000)]
    ticks = [tick for _, tick in near[0]]
    assert ticks == sorted(ticks)
    end = 10**12 + 7
    far = list(skip.until(end))
    assert far and max(tick for _, tick in far) <= 2000 + 3000
    assert skip.next_cycle_ns % 50 == 0 and skip.next_cycle_ns >= end
    assert skip.next_diagnostics_ns % 1000 == 0 and skip.next_diagnostics_ns >= end
    # every tick of (0, end] is either yielded or counted as skipped
    assert len(near[1]) + len(far) + skip.skipped == end // 50 + end // 1000
    # after the jump the timers go on as usual
    assert [e for e, _ in skip.until(end + 1000)].count('cycle') == 20


def test_output_size_guard(tmp_path, short_bag, wheeled):
    """An output beyond its limit is refused, nothing is left; the option is checked."""
    from plow_slip_ros.errors import BagError
    from plow_slip_ros.pipeline.settings import Settings
    from plow_slip_ros.tools.replay import replay
    out = tmp_path / 'out'
    with pytest.raises(BagError, match='--max-output-factor'):
        replay(short_bag, out, wheeled, Settings(), max_output_factor=1.0,
               output_allowance_bytes=0)
    assert no_output_left(out) == []
    rc, _, stderr = cli('replay', str(short_bag), '-o', str(out), '--max-output-factor', '0')
    assert rc == 2 and len(stderr.splitlines()) == 1 and '--max-output-factor' in stderr
    assert no_output_left(out) == []


# -- regeneration ----------------------------------------------------------------------------
def golden_text(note: list[str], bags: dict) -> str:
    """The golden file: the note, then one line per figure (diffs stay readable)."""
    lines = ['{', '  "_note": [']
    lines += [f'    {json.dumps(line)},' for line in note]
    if note:
        lines[-1] = lines[-1][:-1]
    lines += ['  ],', '  "bags": {']
    for i, (name, figs) in enumerate(bags.items()):
        lines.append(f'    {json.dumps(name)}: {{')
        rows = [f'      {json.dumps(key)}: {json.dumps(spec)}' for key, spec in figs.items()]
        lines.append(',\n'.join(rows))
        lines.append('    }' + (',' if i < len(bags) - 1 else ''))
    lines += ['  }', '}']
    return '\n'.join(lines) + '\n'


def regenerate() -> None:
    """Rewrite the golden values from fresh replays; keep the stored tolerances and note."""
    old = json.loads(GOLDEN.read_text(encoding='utf-8')) if GOLDEN.exists() else {}
    with tempfile.TemporaryDirectory() as tmp:
        on, off = replay_everything(Path(tmp))
        bags = {}
        for name in BAG_NAMES:
            figs = figures(*on[name])
            if name in off:
                figs['adaptation_off.curvature_rms_error'] = off[name][0][
                    'curvature_rms_error']
            kept = old.get('bags', {}).get(name, {})
            bags[name] = {}
            for key, value in figs.items():
                tol = kept.get(key, tolerance(key))
                bags[name][key] = {'value': value, 'abs': tol['abs'], 'rel': tol['rel']}
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(golden_text(old.get('_note', []), bags), encoding='utf-8')
    print(f'wrote {GOLDEN}')


if __name__ == '__main__':
    if sys.argv[1:] != ['--regenerate']:
        sys.exit('usage: python test/test_replay.py --regenerate')
    regenerate()


def test_the_simulators_topic_table_matches_the_input_table():
    """sim/ keeps its own topics (it imports nothing of the pipeline): the same as PORTS."""
    from plow_slip_ros.sim.bag import TOPICS
    from plow_slip_ros.tools.replay import TRUTH_TOPIC
    sim = {t.name: t.msgtype for t in TOPICS}
    for port in PORTS:
        assert sim.get(port.bag_topic) == port.msgtype, port.name
    assert TRUTH_TOPIC in sim
