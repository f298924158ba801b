"""Every row of the output table, over every codec: the same bytes and the expected fields.

For a set of cycle outputs (valid and invalid, with and without path, markers and soil
estimate, wheeled and tracked) every row of :data:`plow_slip_ros.pipeline.outputs.OUTPUTS`
encodes to bytes that (a) are identical between the codecs, (b) deserialise with rosbags and
(c) with rclpy to the field values expected from the cycle output; the same for the
diagnostics.
"""
import math

import numpy as np
import pytest

from plow_slip_ros.formats.codec import Codec, FastCodec, RosbagsCodec
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.inputs import yaw_quaternion
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, MARKER_NS, NODE_NAMESPACE, OUTPUTS, marker_specs,
    output_names)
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
    """(settings, output) of ``n`` cycles; cycle 20 sees a rejected (NaN) wrench."""
    proc = SlipProcessor(load_params(f'config/{preset}.yaml'), Settings(**settings))
    result = []
    for i in range(n):
        now = T0 + i * 10_000_000
        proc.on_odom(now, 'odom', 'base_link', 3.0 + 0.02 * i, -1.0, *yaw_quaternion(0.1), 2.0,
                     0.01, 0.02, received_ns=now)
        fx = -12000.0 if i != 20 else math.nan
        fy, tz = (0.0, 0.0) if straight else (300.0, 500.0)
        proc.on_wrench(now, 'hitch', fx, fy, 0.0, 0.0, 0.0, tz, received_ns=now)
        result.append((proc.settings, proc.cycle(now)))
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
    outs = [o for _, o in cases]
    assert {o.valid for o in outs} == {True, False}
    for attr in ('path', 'markers', 'soil'):
        assert {getattr(o, attr) is None for o in outs} == {True, False}, attr
    assert {o.track_speed_ratio_correction == 0.0 for o in outs} == {True, False}
    assert {o.steering_angle_correction == 0.0 for o in outs} == {True, False}
    produced = {name for o in outs for name in output_names(o)}
    assert produced == set(OUTPUTS)
    specs = [m for o in outs for m in marker_specs(o)]
    assert {m.action for m in specs} == {0, 2}          # ADD and DELETE markers


def test_every_codec_is_tested():
    assert {type(c) for c in CODECS} == set(Codec.__subclasses__())


def test_table_names_and_topics():
    assert NODE_NAMESPACE == '/plow_slip' and DIAGNOSTICS_TOPIC == '/diagnostics'
    for name, row in OUTPUTS.items():
        assert row.name == name and row.topic == f'/plow_slip/{name}'
        assert row.msgtype.count('/msg/') == 1


# -- expected field values -----------------------------------------------------------------
def header(stamp_ns: int, frame: str) -> dict:
    return {'stamp': {'sec': stamp_ns // NS, 'nanosec': stamp_ns % NS}, 'frame_id': frame}


def vector(x, y, z) -> dict:
    return {'x': x, 'y': y, 'z': z}


def labelled(labels, values) -> dict:
    """One dimension per value: label = field name, size 1, stride 1."""
    return {'layout': {'dim': [{'label': label, 'size': 1, 'stride': 1} for label in labels],
                       'data_offset': 0},
            'data': [float(v) for v in values]}


def f32(value: float) -> float:
    return float(np.float32(value))


def marker(m, stamp_ns: int, frame: str) -> dict:
    return {'header': header(stamp_ns, frame), 'ns': MARKER_NS, 'id': m.id, 'type': m.type,
            'action': m.action,
            'pose': {'position': vector(*m.position),
                     'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
            'scale': vector(*m.scale),
            'color': dict(zip('rgba', (f32(c) for c in m.color))),
            'lifetime': {'sec': 0, 'nanosec': 0}, 'frame_locked': False,
            'points': [vector(*p) for p in m.points], 'colors': [], 'texture_resource': '',
            'texture': {'header': header(0, ''), 'format': '', 'data': []},
            'uv_coordinates': [], 'text': '', 'mesh_resource': '',
            'mesh_file': {'filename': '', 'data': []}, 'mesh_use_embedded_materials': False}


def expected(name: str, out, s) -> dict:
    """The fields of output ``name`` of cycle ``out``, written out from the cycle output."""
    base, odom = s.frames_base_link, s.frames_odom
    if name == 'steering_correction':
        return {'header': header(out.stamp_ns, base), 'twist': {   # a correction: no speed
            'linear': vector(0.0, out.lateral_velocity_correction, 0.0),
            'angular': vector(0.0, 0.0, out.yaw_rate_correction)}}
    if name in ('curvature_correction', 'steering_angle_correction',
                'track_speed_ratio_correction', 'heading_offset'):
        return {'data': getattr(out, name)}
    if name == 'correction_status':
        level = 2 if not out.valid else (1 if out.clamped or out.rate_limited else 0)
        assert (level == 2) == (out.fault != '')
        message = f'{out.failsoft}: {out.fault}' if not out.valid else (
            'active, clamped' if out.clamped else
            'active, rate limited' if out.rate_limited else 'active')
        keys = ('curvature_correction', 'steering_angle_correction',
                'track_speed_ratio_correction', 'heading_offset')
        return {'header': header(out.stamp_ns, ''), 'status': [
            {'level': level, 'name': 'plow_slip', 'message': message,
             'hardware_id': s.diagnostics_hardware_id,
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
        return {'markers': [marker(m, out.stamp_ns, base) for m in specs]}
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
    for s, out in cases:
        for name in output_names(out):
            row = OUTPUTS[name]
            yield name, row.msgtype, row.encode(codec, out, s), expected(name, out, s)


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
