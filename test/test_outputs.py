"""Every row of the output table, over every codec: the same bytes and the expected fields.

For a set of cycle outputs (valid and invalid, with and without path, markers and soil
estimate, wheeled and tracked) every row of :data:`plow_slip_ros.pipeline.outputs.OUTPUTS`
that the tractor kind advertises encodes to bytes that (a) are identical between the codecs,
(b) deserialise with rosbags and (c) with rclpy to the field values expected from the cycle
output; the same for the diagnostics and the replay's transforms. A generic consumer reads
the labelled arrays by their layout alone, and pairs the stamped correction with its
validity.
"""
import math

import numpy as np
import pytest

from plow_slip_ros.formats.codec import Codec, FastCodec, RosbagsCodec
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.inputs import yaw_quaternion
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, KINDS, MARKER_NS, NODE_NAMESPACE, OUTPUTS,
    correction_fields, marker_lifetime_ns, marker_specs, output_names, outputs_for)
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import LARGE, NS, SLIP_FIELDS, SOIL_FIELDS, Level
from plow_slip_ros.pipeline.settings import Settings

T0 = 1_700_000_000_123_456_789
CODECS = [FastCodec(), RosbagsCodec()]
CODEC_IDS = [type(c).__name__ for c in CODECS]
SETTINGS = {  # name -> settings of one run of cycles
    'every_cycle': dict(visualization_rate=0.0),
    'throttled': dict(visualization_rate=20.0),
    'no_adaptation': dict(visualization_rate=0.0, adaptation_enabled=False),
}


def cycles(preset: str, settings: dict, n: int = 30, straight: bool = False) -> list:
    """(settings, output, kind) of ``n`` cycles; cycle 20 sees a rejected (NaN) wrench."""
    params = load_params(f'config/{preset}.yaml')
    proc = SlipProcessor(params, Settings(**settings))
    result = []
    for i in range(n):
        now = T0 + i * 10_000_000
        proc.on_odom(now, 'odom', 'base_link', 3.0 + 0.02 * i, -1.0, *yaw_quaternion(0.1), 2.0,
                     0.01, 0.02, received_ns=now)
        fx = -12000.0 if i != 20 else math.nan
        fy, tz = (0.0, 0.0) if straight else (300.0, 500.0)
        proc.on_wrench(now, 'hitch', fx, fy, 0.0, 0.0, 0.0, tz, received_ns=now)
        result.append((proc.settings, proc.cycle(now), params.tractor.kind))
    return result


@pytest.fixture(scope='module')
def cases():
    """Cycle outputs covering every row and variant (checked by the test below)."""
    out = []
    for preset in ('wheeled', 'tracked'):
        for settings in SETTINGS.values():
            out += cycles(preset, settings)
        out += cycles(preset, SETTINGS['every_cycle'], n=3, straight=True)
    return out


def test_cases_cover_every_variant(cases):
    outs = [o for _, o, _ in cases]
    assert {o.valid for o in outs} == {True, False}
    for attr in ('path', 'markers', 'soil'):
        assert {getattr(o, attr) is None for o in outs} == {True, False}, attr
    assert {o.track_speed_ratio_correction == 0.0 for o in outs} == {True, False}
    assert {o.steering_angle_correction == 0.0 for o in outs} == {True, False}
    produced = {name for _, o, kind in cases for name in output_names(o, kind)}
    assert produced == set(OUTPUTS)
    assert {kind for _, _, kind in cases} == set(KINDS)
    specs = [m for o in outs for m in marker_specs(o)]
    assert {m.action for m in specs} == {0, 2}          # ADD and DELETE markers


def test_every_codec_is_tested():
    assert {type(c) for c in CODECS} == set(Codec.__subclasses__())


def test_table_names_and_topics():
    assert NODE_NAMESPACE == '/plow_slip' and DIAGNOSTICS_TOPIC == '/diagnostics'
    for name, row in OUTPUTS.items():
        assert row.name == name and row.topic == f'/plow_slip/{name}'
        assert row.msgtype.count('/msg/') == 1


def test_each_kind_advertises_only_its_control_correction(cases):
    wheeled = {row.name for row in outputs_for('wheeled')}
    tracked = {row.name for row in outputs_for('tracked')}
    assert wheeled ^ tracked == {'steering_angle_correction', 'track_speed_ratio_correction'}
    assert 'track_speed_ratio_correction' not in wheeled
    assert 'steering_angle_correction' not in tracked
    assert wheeled | tracked == set(OUTPUTS)
    for _, out, kind in cases:
        assert set(output_names(out, kind)) <= {row.name for row in outputs_for(kind)}
    with pytest.raises(ValueError, match='hovercraft'):
        outputs_for('hovercraft')


# -- expected field values -----------------------------------------------------------------
def header(stamp_ns: int, frame: str) -> dict:
    return {'stamp': {'sec': stamp_ns // NS, 'nanosec': stamp_ns % NS}, 'frame_id': frame}


def vector(x, y, z) -> dict:
    return {'x': x, 'y': y, 'z': z}


def labelled(labels, values) -> dict:
    """One dimension: label = the field names joined by commas, size = stride = N."""
    n = len(labels)
    return {'layout': {'dim': [{'label': ','.join(labels), 'size': n, 'stride': n}],
                       'data_offset': 0},
            'data': [float(v) for v in values]}


def f32(value: float) -> float:
    return float(np.float32(value))


def marker(m, stamp_ns: int, frame: str, lifetime_ns: int) -> dict:
    return {'header': header(stamp_ns, frame), 'ns': MARKER_NS, 'id': m.id, 'type': m.type,
            'action': m.action,
            'pose': {'position': vector(*m.position),
                     'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
            'scale': vector(*m.scale),
            'color': dict(zip('rgba', (f32(c) for c in m.color))),
            'lifetime': {'sec': lifetime_ns // NS, 'nanosec': lifetime_ns % NS},
            'frame_locked': False,
            'points': [vector(*p) for p in m.points], 'colors': [], 'texture_resource': '',
            'texture': {'header': header(0, ''), 'format': '', 'data': []},
            'uv_coordinates': [], 'text': '', 'mesh_resource': '',
            'mesh_file': {'filename': '', 'data': []}, 'mesh_use_embedded_materials': False}


def expected(name: str, out, s, kind: str) -> dict:
    """The fields of output ``name`` of cycle ``out``, written out from the cycle output."""
    base, odom = s.frames_base_link, s.frames_odom
    level = 2 if not out.valid else (1 if out.clamped or out.rate_limited else 0)
    if name == 'correction':
        control = {'wheeled': 'steering_angle_correction',
                   'tracked': 'track_speed_ratio_correction'}[kind]
        names = ['curvature_correction', control, 'heading_offset', 'yaw_rate_correction',
                 'lateral_velocity_correction', 'valid', 'level']
        values = [getattr(out, n) for n in names[:5]] + [float(out.valid), float(level)]
        return {'header': header(out.stamp_ns, base), 'name': names, 'position': values,
                'velocity': [], 'effort': []}
    if name == 'steering_correction':
        return {'header': header(out.stamp_ns, base), 'twist': {   # a correction: no speed
            'linear': vector(0.0, out.lateral_velocity_correction, 0.0),
            'angular': vector(0.0, 0.0, out.yaw_rate_correction)}}
    if name in ('curvature_correction', 'steering_angle_correction',
                'track_speed_ratio_correction', 'heading_offset'):
        return {'data': getattr(out, name)}
    if name == 'correction_status':
        assert (level == 2) == (out.fault != '')
        message = f'{out.failsoft}: {out.fault}' if not out.valid else (
            'active, clamped' if out.clamped else
            'active, rate limited' if out.rate_limited else 'active')
        keys = ('curvature_correction', 'steering_angle_correction',
                'track_speed_ratio_correction', 'heading_offset')
        return {'header': header(out.stamp_ns, ''), 'status': [
            {'level': level, 'name': 'plow_slip', 'message': message,
             'hardware_id': s.diagnostics_hardware_id or s.frames_hitch,
             'values': [{'key': k, 'value': repr(getattr(out, k))} for k in keys] +
             [{'key': 'valid', 'value': 'true' if out.valid else 'false'}]}]}
    if name == 'slip_state':
        unsolved = {'rho': LARGE, 'pole_y': LARGE}    # straight, zero state
        values = [unsolved.get(f, 0.0) if out.slip is None else getattr(out.slip, f)
                  for f in SLIP_FIELDS]
        return labelled(SLIP_FIELDS, values)
    if name == 'soil_estimate':
        return labelled(SOIL_FIELDS, [float(getattr(out.soil, f)) for f in SOIL_FIELDS])
    if name == 'predicted_path':
        p = out.path
        return {'header': header(out.stamp_ns, odom), 'poses': [
            {'header': header(out.stamp_ns, odom),
             'pose': {'position': vector(float(x), float(y), 0.0), 'orientation': {
                 'x': 0.0, 'y': 0.0, 'z': pytest.approx(math.sin(th / 2), abs=1e-15),
                 'w': pytest.approx(math.cos(th / 2), abs=1e-15)}}}
            for x, y, th in zip(p.x, p.y, p.theta)]}
    if name == 'markers':
        md = out.markers
        specs = marker_specs(out)
        # marker 0 is the hitch force arrow from the hitch point, 0.3 m up
        assert specs[0].points[0] == (md.hitch_point[0], md.hitch_point[1], 0.3)
        assert len(specs) == 3 + len(md.side_forces)
        life = marker_lifetime_ns(s)
        assert life == round(3e9 / min(s.cycle_rate, s.visualization_rate or s.cycle_rate))
        return {'markers': [marker(m, out.stamp_ns, base, life) for m in specs]}
    raise AssertionError(f'no expectation for output {name}')


def assert_fields(msg, want, where: str = 'msg') -> None:
    """``msg`` (rosbags or rclpy) has the nested field values ``want``."""
    if isinstance(want, dict):
        for key, value in want.items():
            assert_fields(getattr(msg, key), value, f'{where}.{key}')
    elif isinstance(want, list):
        got = list(msg)
        assert len(got) == len(want), f'{where}: {len(got)} items, expected {len(want)}'
        for i, (g, w) in enumerate(zip(got, want)):
            assert_fields(g, w, f'{where}[{i}]')
    else:
        if isinstance(msg, bytes) and len(msg) == 1:    # rclpy's byte fields
            msg = msg[0]
        assert msg == want, f'{where}: {msg!r} != {want!r}'


def encoded(codec, cases):
    """(name, msgtype, bytes, expected fields) of every output of every case."""
    for s, out, kind in cases:
        for name in output_names(out, kind):
            row = OUTPUTS[name]
            yield name, row.msgtype, row.encode(codec, out, s, kind), expected(name, out, s, kind)


def diagnostics_cases():
    """(stamp, records) with OK, WARN and STALE statuses and key-value lists."""
    result = []
    for preset in ('wheeled', 'tracked'):
        proc = SlipProcessor(load_params(f'config/{preset}.yaml'), Settings())
        result.append((T0, proc.diagnostics(T0)))                       # nothing received
        proc = SlipProcessor(load_params(f'config/{preset}.yaml'), Settings())
        for i in range(21):
            now = T0 + i * 10_000_000
            proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *yaw_quaternion(0.0), 2.0, 0.0, 0.0,
                         received_ns=now)
            proc.on_wrench(now, 'hitch', -12000.0 if i != 20 else math.nan, 300.0, 0.0,
                           0.0, 0.0, 500.0, received_ns=now)
            proc.cycle(now)
        result.append((now, proc.diagnostics(now)))
        result.append((now + 3 * NS, proc.diagnostics(now + 3 * NS)))   # stale inputs
    result.append((T0, ()))
    levels = {r.level for _, records in result for r in records}
    assert levels >= {Level.OK, Level.WARN, Level.STALE}
    return result


def expected_diagnostics(stamp: int, records) -> dict:
    return {'header': header(stamp, ''), 'status': [
        {'level': int(r.level), 'name': r.name, 'message': r.message,
         'hardware_id': r.hardware_id,
         'values': [{'key': k, 'value': v} for k, v in r.values]} for r in records]}


# -- (a) the codecs agree to the byte ----------------------------------------------------
def test_codecs_write_identical_bytes(cases):
    fast, reference = CODECS
    for (name, _, a, _), (_, _, b, _) in zip(encoded(fast, cases), encoded(reference, cases)):
        assert a == b, name
    for stamp, records in diagnostics_cases():
        assert fast.diagnostic_array(stamp, records) == \
            reference.diagnostic_array(stamp, records)


@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_encoding_is_deterministic(codec, cases):
    first = [(t, data) for _, t, data, _ in encoded(codec, cases)]
    assert first == [(t, data) for _, t, data, _ in encoded(codec, cases)]
    # the cycle outputs are padded to 4 bytes; a DiagnosticArray is not (rosbags' bytes)
    assert all((len(data) % 4 == 0 or t == DIAGNOSTICS_TYPE) and
               data[:4] == b'\x00\x01\x00\x00' for t, data in first)


# -- (b) rosbags reads the expected fields -------------------------------------------------
@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_rosbags_reads_the_expected_fields(codec, cases):
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    for name, msgtype, data, want in encoded(codec, cases):
        assert_fields(store.deserialize_cdr(data, msgtype), want, name)
    for stamp, records in diagnostics_cases():
        msg = store.deserialize_cdr(codec.diagnostic_array(stamp, records), DIAGNOSTICS_TYPE)
        assert_fields(msg, expected_diagnostics(stamp, records), 'diagnostics')


# -- (c) rclpy reads the expected fields ---------------------------------------------------
@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_rclpy_reads_the_expected_fields(codec, cases):
    serialization = pytest.importorskip('rclpy.serialization')
    from plow_slip_ros.ros.player import import_message_type
    for name, msgtype, data, want in encoded(codec, cases):
        msg = serialization.deserialize_message(data, import_message_type(msgtype))
        assert_fields(msg, want, name)
    cls = import_message_type(DIAGNOSTICS_TYPE)
    for stamp, records in diagnostics_cases():
        msg = serialization.deserialize_message(codec.diagnostic_array(stamp, records), cls)
        assert_fields(msg, expected_diagnostics(stamp, records), 'diagnostics')


# -- (d) a generic consumer: the layout alone, the correction's stamp and validity together --
def generic_read(msg) -> dict[str, float]:
    """A Float64MultiArray read by its layout alone: reshape ``data`` by the dimensions.

    numpy reshapes ``data[data_offset:]`` into ``[dim.size ...]``; a one-dimensional layout
    gives N values, whose names are ``dim[0].label`` split at the commas.
    """
    layout = msg.layout
    shape = [d.size for d in layout.dim]
    values = np.asarray(msg.data, dtype=float)[layout.data_offset:].reshape(shape)
    assert values.shape == (len(msg.data),) == (layout.dim[0].stride,)
    names = layout.dim[0].label.split(',')
    assert len(names) == len(values)
    return dict(zip(names, values.tolist()))


@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_a_generic_consumer_reads_the_labelled_arrays(codec, cases):
    serialization = pytest.importorskip('rclpy.serialization')
    from std_msgs.msg import Float64MultiArray
    seen = set()
    for s, out, kind in cases:
        for name in {'slip_state', 'soil_estimate'} & set(output_names(out, kind)):
            data = OUTPUTS[name].encode(codec, out, s, kind)
            got = generic_read(serialization.deserialize_message(data, Float64MultiArray))
            if name == 'slip_state':
                assert list(got) == list(SLIP_FIELDS)
                assert list(got.values()) == list(out.slip_array)
            else:
                assert list(got) == list(SOIL_FIELDS)
                assert got['yaw_moment_bias'] == out.soil.yaw_moment_bias
            seen.add(name)
    assert seen == {'slip_state', 'soil_estimate'}


@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_labelled_arrays_are_generic_over_the_field_list(codec):
    """Any field list (a longer soil estimate, say): one dimension of its length."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    for n in (0, 1, 2, 9, 23):
        labels = [f'field_{i}' for i in range(n)]
        msg = store.deserialize_cdr(codec.labelled_array(labels, np.arange(n) * 0.5),
                                    'std_msgs/msg/Float64MultiArray')
        assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [(','.join(labels), n, n)]
        assert msg.data.tolist() == (np.arange(n) * 0.5).tolist()
    for bad in (['a,b', 'c'], ['', 'x']):
        with pytest.raises(ValueError, match='comma'):
            codec.labelled_array(bad, [1.0, 2.0])
    with pytest.raises(ValueError, match='labels'):
        codec.labelled_array(['a'], [1.0, 2.0])


@pytest.mark.parametrize('codec', CODECS, ids=CODEC_IDS)
def test_the_correction_carries_its_stamp_and_validity(codec, cases):
    """~/correction by name: the value, valid and level of ~/correction_status, one stamp."""
    serialization = pytest.importorskip('rclpy.serialization')
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    levels = set()
    for s, out, kind in cases:
        msg = serialization.deserialize_message(
            OUTPUTS['correction'].encode(codec, out, s, kind), JointState)
        status = serialization.deserialize_message(
            OUTPUTS['correction_status'].encode(codec, out, s, kind), DiagnosticArray)
        assert msg.header.stamp == status.header.stamp
        assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == out.stamp_ns
        named = dict(zip(msg.name, msg.position))
        assert tuple(msg.name) == correction_fields(kind)
        assert named['valid'] == (1.0 if out.valid else 0.0)
        assert named['level'] == status.status[0].level[0]
        control = {'wheeled': 'steering_angle_correction',
                   'tracked': 'track_speed_ratio_correction'}[kind]
        assert named[control] == getattr(out, control)
        other = ({'steering_angle_correction', 'track_speed_ratio_correction'} - {control})
        assert not other & set(named)
        levels.add(named['level'])
    assert levels >= {0.0, 2.0}      # valid and fault cycles both seen


# -- the replay's transforms ---------------------------------------------------------------
def test_transforms_over_both_codecs():
    """/tf of an odometry sample and /tf_static of the mounting: same bytes, the right poses."""
    from rosbags.typesys import Stores, get_typestore
    from plow_slip_ros.pipeline.inputs import OdomSample
    from plow_slip_ros.pipeline.outputs import TF_TYPE, mounting_transform, odometry_transform
    store = get_typestore(Stores.ROS2_JAZZY)
    s = Settings.from_flat({'wrench_sensor.x': -1.5, 'wrench_sensor.y': 0.2,
                            'wrench_sensor.yaw': 0.1, 'frames.hitch': 'dyno'})
    sample = OdomSample(T0, 'odom', 'base_link', 12.5, -3.0, yaw_quaternion(0.4), 2.0, 0.0, 0.1)
    odom = odometry_transform(sample, s)
    mount = mounting_transform(s, T0)
    assert odometry_transform(OdomSample(T0, 'map', 'base_link', 0.0, 0.0, yaw_quaternion(0.0),
                                         0.0, 0.0, 0.0), s) is None   # other frame: no move
    data = [c.tf_message([odom, mount]) for c in CODECS]
    assert data[0] == data[1] and len(data[0]) % 4 == 0
    msg = store.deserialize_cdr(data[0], TF_TYPE)
    a, b = msg.transforms
    assert (a.header.frame_id, a.child_frame_id, b.header.frame_id, b.child_frame_id) == (
        'odom', 'base_link', 'base_link', 'dyno')
    assert a.header.stamp.sec * NS + a.header.stamp.nanosec == T0
    assert (a.transform.translation.x, a.transform.translation.y) == (12.5, -3.0)
    assert (a.transform.rotation.z, a.transform.rotation.w) == yaw_quaternion(0.4)[2:]
    assert (b.transform.translation.x, b.transform.translation.y) == (-1.5, 0.2)
    assert b.transform.rotation.z == pytest.approx(math.sin(0.05), abs=1e-15)
    assert CODECS[0].tf_message([]) == CODECS[1].tf_message([])


# -- the fast codec's cached layouts ---------------------------------------------------------
@pytest.mark.parametrize('length', range(1, 10))
def test_cached_layouts_equal_the_reference_at_every_alignment(length):
    """Frame ids and namespaces of every length modulo 8: the fast codec's layouts (built once
    per frame, per namespace and per starting offset) give the reference's bytes, for arrays
    whose items start at every alignment."""
    from plow_slip_ros.formats.codec import MarkerSpec, TransformSpec
    fast, reference = CODECS
    frame, ns = 'f' * length, 'n' * (10 - length)
    markers = [MarkerSpec(i, 4 if i % 2 else 0, i % 3 and 2, (0.5 * i, -1.0, 0.25),
                          (0.1, 0.2, 0.3), (1.0, 0.5, 0.0, 1.0),
                          tuple((0.1 * j, -0.2 * j, 0.0) for j in range(i % 4)))
               for i in range(5)]
    transforms = [TransformSpec(T0 + i, frame[:1 + i % length], 'c' * (1 + i), (1.0, 2.0, 0.0),
                                yaw_quaternion(0.1 * i)) for i in range(3)]
    xs = np.linspace(0.0, 3.0, 7)
    for n in (0, 1, 2, 7):
        assert fast.path(T0, frame, xs[:n], -xs[:n], 0.1 * xs[:n]) == \
            reference.path(T0, frame, xs[:n], -xs[:n], 0.1 * xs[:n]), n
    for k in range(len(markers) + 1):
        assert fast.marker_array(T0, frame, ns, markers[:k], 3 * NS + 7) == \
            reference.marker_array(T0, frame, ns, markers[:k], 3 * NS + 7), k
    for k in range(len(transforms) + 1):
        assert fast.tf_message(transforms[:k]) == reference.tf_message(transforms[:k]), k
    names = tuple('j' * (1 + i) for i in range(length % 4))
    assert fast.joint_state(T0, frame, names, [0.5] * len(names)) == \
        reference.joint_state(T0, frame, names, [0.5] * len(names))
    assert fast.twist_stamped(T0, frame, (1.0, -2.0, 0.0), (0.0, 0.0, 0.3)) == \
        reference.twist_stamped(T0, frame, (1.0, -2.0, 0.0), (0.0, 0.0, 0.3))
    records = [r for _, rs in diagnostics_cases() for r in rs][:length]
    assert fast.diagnostic_array(T0, records) == reference.diagnostic_array(T0, records)
