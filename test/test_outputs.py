"""The replay's hand-written CDR payloads deserialise to exactly the node's rclpy messages."""
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import MarkerArray

from plow_slip_ros.ros import convert as conv
from plow_slip_ros.formats.params_file import load_params
from plow_slip_ros.formats.msg_bridge import Bridge
from plow_slip_ros.pipeline.outputs import OUTPUT_TYPES, cycle_payloads
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.settings import Settings

T0 = 1_700_000_000_123_456_789
KINDS = {'geometry_msgs/msg/TwistStamped': TwistStamped, 'std_msgs/msg/Float64': Float64,
         'std_msgs/msg/Float64MultiArray': Float64MultiArray, 'nav_msgs/msg/Path': Path,
         'visualization_msgs/msg/MarkerArray': MarkerArray}


def outputs(preset, n=30, **settings):
    proc = SlipProcessor(load_params(f'config/{preset}.yaml'),
                         Settings(visualization_rate=0.0, **settings))
    result = []
    for i in range(n):
        now = T0 + i * 10_000_000
        proc.on_odom(now, 'odom', 'base_link', 3.0 + 0.02 * i, -1.0, 0.1, 2.0, 0.01, 0.02,
                     received_ns=now)
        fx = -12000.0 if i != 20 else math.nan     # one rejected wrench: a zero output
        proc.on_wrench(now, 'hitch', fx, 300.0, 0.0, 0.0, 0.0, 500.0, received_ns=now)
        result.append((proc, proc.cycle(now)))
    return result


@pytest.mark.parametrize('preset', ['wheeled', 'tracked'])
def test_payloads_equal_the_node_messages(preset):
    seen = set()
    for proc, out in outputs(preset):
        messages = dict(conv.cycle_messages(out, proc.settings))
        payloads = cycle_payloads(out, proc.settings)
        assert [n for n, _ in payloads] == list(messages)
        for name, data in payloads:
            back = deserialize_message(data, KINDS[OUTPUT_TYPES[name]])
            assert back == messages[name], name
            seen.add(name)
    assert seen == set(OUTPUT_TYPES)   # every output was produced and checked


def test_payloads_are_deterministic():
    a = [cycle_payloads(o, p.settings) for p, o in outputs('wheeled', 10)]
    b = [cycle_payloads(o, p.settings) for p, o in outputs('wheeled', 10)]
    assert a == b


def test_bridge_serialises_diagnostics_exactly():
    proc, _ = outputs('wheeled', 5)[-1]
    msg = conv.diagnostics_msg(proc.diagnostics(T0), T0)
    data = Bridge().serialize(msg, 'diagnostic_msgs/msg/DiagnosticArray')
    assert deserialize_message(data, DiagnosticArray) == msg
    assert data == Bridge().serialize(msg, 'diagnostic_msgs/msg/DiagnosticArray')


def test_fast_input_decoders_equal_the_fallback():
    """The replay's hand-written CDR readers give exactly what rosbags + ros_convert give."""
    from plow_slip_ros.formats.bag import BagReader
    from plow_slip_ros.tools.replay import INPUTS, _Decoder
    reader = BagReader('bags/wheeled_furrow')
    fast, slow = _Decoder(reader), reader.deserializer()
    pairs = {'/hitch/wrench': (fast.wrench, conv.wrench_args),
             '/odom': (fast.odom, conv.odom_args), '/imu/data': (fast.imu, conv.imu_args),
             '/joint_states': (fast.joints, conv.joint_args)}
    seen = set()
    for i, m in enumerate(reader.raw_messages(list(INPUTS))):
        if i > 300:
            break
        decode, reference = pairs[m.topic]
        got, want = decode(m.data), reference(slow(m.data, m.msgtype))
        assert [list(v) if isinstance(v, (list, tuple)) else v for v in got] == \
            [list(v) if isinstance(v, (list, tuple)) else v for v in want], m.topic
        seen.add(m.topic)
    assert seen == set(INPUTS)
