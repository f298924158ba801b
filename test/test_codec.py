"""The input decoders of both codecs agree; the fast one falls back; the replay needs no ROS."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats import cdr
from plow_slip_ros.formats.bag import BagReader
from plow_slip_ros.formats.codec import FastCodec, RosbagsCodec
from plow_slip_ros.tools.replay import INPUTS

ROOT = Path(__file__).resolve().parents[1]
BAGS = sorted(p for p in (ROOT / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
READERS = {  # input topic -> (fast CDR reader, codec decoder name)
    '/hitch/wrench': (cdr.wrench_stamped, 'wrench'),
    '/odom': (cdr.odometry, 'odom'),
    '/imu/data': (cdr.imu, 'imu'),
    '/joint_states': (cdr.joint_state, 'joints'),
}
ROS_PACKAGES = ('rclpy', 'builtin_interfaces', 'std_msgs', 'geometry_msgs', 'nav_msgs',
                'sensor_msgs', 'diagnostic_msgs', 'visualization_msgs', 'rcl_interfaces')


def assert_same_args(got: tuple, want: tuple, where: str) -> None:
    """Same arity, same strings and stamps, same numbers (NaN equal to NaN)."""
    assert len(got) == len(want), where
    for g, w in zip(got, want):
        if isinstance(w, (str, int)) and not isinstance(w, bool):
            assert type(g) is type(w) and g == w, where
        elif isinstance(w, list) and all(isinstance(v, str) for v in w):
            assert g == w, where                     # joint names
        else:
            np.testing.assert_equal(np.asarray(g, dtype=float), np.asarray(w, dtype=float),
                                    err_msg=where)


def test_bags_are_shipped():
    assert len(BAGS) >= 5


@pytest.mark.parametrize('bag', BAGS, ids=[b.name for b in BAGS])
def test_codecs_decode_the_shipped_inputs_alike(bag):
    """Every input message of every shipped bag: FastCodec (its fast path) == RosbagsCodec."""
    reader = BagReader(bag)
    fast, reference = FastCodec(), RosbagsCodec()
    seen = set()
    for m in reader.raw_messages(list(INPUTS)):
        read, decoder = READERS[m.topic]
        read(m.data)                        # the fast path reads it (no fallback)
        assert_same_args(getattr(fast, decoder)(m.data), getattr(reference, decoder)(m.data),
                         m.topic)
        seen.add(m.topic)
    assert {'/hitch/wrench', '/odom'} <= seen


def first_messages(bag: Path) -> dict:
    """The first message of every input topic of ``bag``: {topic: (msgtype, bytes)}."""
    found = {}
    for m in BagReader(bag).raw_messages(list(INPUTS)):
        found.setdefault(m.topic, (m.msgtype, m.data))
        if len(found) == len(INPUTS):
            break
    return found


def test_fast_codec_falls_back_on_big_endian_payloads():
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    fast = FastCodec()
    found = first_messages(ROOT / 'bags' / 'wheeled_furrow')
    assert set(found) == set(INPUTS)
    for topic, (msgtype, little) in found.items():
        read, decoder = READERS[topic]
        big = bytes(store.serialize_cdr(store.deserialize_cdr(little, msgtype), msgtype,
                                        little_endian=False))
        with pytest.raises(cdr.CdrError):
            read(big)
        assert_same_args(getattr(fast, decoder)(big), getattr(fast, decoder)(little), topic)


def test_malformed_payload_raises_the_fallbacks_error():
    bag = ROOT / 'bags' / 'wheeled_furrow'
    reader = BagReader(bag)
    codec = FastCodec(RosbagsCodec(deserialize=reader.deserializer()))
    for decoder in ('wrench', 'odom', 'imu', 'joints'):
        with pytest.raises(BagError, match='cannot decode'):
            getattr(codec, decoder)(b'\x00\x01\x00\x00\x07\x00')


NO_ROS_SCRIPT = '''
import json, sys
ROS = set(json.loads(sys.argv[1]))
def ros_modules():
    return sorted(m for m in sys.modules if m.split('.')[0] in ROS)
import plow_slip_ros.tools.replay as replay
after_import = ros_modules()
from plow_slip_ros.formats.bag import BagReader
from plow_slip_ros.formats.params_file import preset_path
from plow_slip_ros.pipeline.config import load_node_config
from plow_slip_ros.sim import simulate
simulate('wheeled_furrow', 3.0, 5, sys.argv[2] + '/in')
params, settings = load_node_config(preset_path('wheeled'))
summary = replay.replay(sys.argv[2] + '/in', sys.argv[2] + '/out', params, settings,
                        progress=False)
topics = BagReader(sys.argv[2] + '/out').info.topics
print(json.dumps({'after_import': after_import, 'after_replay': ros_modules(),
                  'cycles': summary.cycles, 'topics': sorted(topics)}))
'''


def test_replay_imports_no_ros(tmp_path):
    """Importing the replay and replaying a simulated bag load no rclpy / message package."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, '-c', NO_ROS_SCRIPT, json.dumps(ROS_PACKAGES),
                           str(tmp_path)], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result['after_import'] == []
    assert result['after_replay'] == []
    assert result['cycles'] > 0
    assert {'/diagnostics', '/plow_slip/markers', '/plow_slip/steering_correction'} <= \
        set(result['topics'])
