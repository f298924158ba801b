"""Input decoders: the fast path equals the reference, the fallback works; no ROS in a replay."""
import dataclasses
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
from plow_slip_ros.formats.codec import RosbagsCodec
from plow_slip_ros.pipeline.decoders import DECODERS, SampleDecoder
from plow_slip_ros.pipeline.ports import BY_BAG_TOPIC, PORTS

ROOT = Path(__file__).resolve().parents[1]
BAGS = sorted(p for p in (ROOT / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
INPUT_TOPICS = [p.bag_topic for p in PORTS]
ROS_PACKAGES = ('rclpy', 'builtin_interfaces', 'std_msgs', 'geometry_msgs', 'nav_msgs',
                'sensor_msgs', 'diagnostic_msgs', 'visualization_msgs', 'rcl_interfaces')


def assert_same_sample(got, want, where: str) -> None:
    """Same class, same strings and stamps (and their types), same numbers (NaN equal NaN)."""
    assert type(got) is type(want), where
    for f in dataclasses.fields(want):
        g, w = getattr(got, f.name), getattr(want, f.name)
        if isinstance(w, (str, int)) and not isinstance(w, bool):
            assert type(g) is type(w) and g == w, f'{where}: {f.name}'
        elif isinstance(w, tuple) and all(isinstance(v, str) for v in w) and w:
            assert g == w, f'{where}: {f.name}'           # joint names
        else:
            np.testing.assert_equal(np.asarray(g, dtype=float), np.asarray(w, dtype=float),
                                    err_msg=f'{where}: {f.name}')


def test_bags_are_shipped():
    assert len(BAGS) >= 5


def test_one_decoder_per_input_type_into_its_sample():
    assert sorted(DECODERS) == sorted(p.msgtype for p in PORTS)
    found = first_messages(ROOT / 'bags' / 'wheeled_furrow')
    decode = SampleDecoder()
    for topic, (msgtype, data) in found.items():
        assert type(decode(msgtype, data)) is BY_BAG_TOPIC[topic].sample, topic


@pytest.mark.parametrize('bag', BAGS, ids=[b.name for b in BAGS])
def test_decoders_decode_the_shipped_inputs_alike(bag):
    """Every input message of every shipped bag: the fast path == the reference's message."""
    reader = BagReader(bag)
    reference = RosbagsCodec()
    seen = set()
    for m in reader.raw_messages(INPUT_TOPICS):
        decoder = DECODERS[m.msgtype]
        fast = decoder.fast(m.data)          # the fast path reads it (no fallback)
        assert_same_sample(fast, decoder.of_message(reference.deserialize(m.data, m.msgtype)),
                           m.topic)
        seen.add(m.topic)
    assert {'/hitch/wrench', '/odom'} <= seen


def first_messages(bag: Path) -> dict:
    """The first message of every input topic of ``bag``: {topic: (msgtype, bytes)}."""
    found = {}
    for m in BagReader(bag).raw_messages(INPUT_TOPICS):
        found.setdefault(m.topic, (m.msgtype, m.data))
        if len(found) == len(INPUT_TOPICS):
            break
    return found


def test_decoder_falls_back_on_big_endian_payloads():
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    decode = SampleDecoder()
    found = first_messages(ROOT / 'bags' / 'wheeled_furrow')
    assert set(found) == set(INPUT_TOPICS)
    for topic, (msgtype, little) in found.items():
        big = bytes(store.serialize_cdr(store.deserialize_cdr(little, msgtype), msgtype,
                                        little_endian=False))
        with pytest.raises(cdr.CdrError):
            DECODERS[msgtype].fast(big)
        assert_same_sample(decode(msgtype, big), decode(msgtype, little), topic)


def test_malformed_payload_raises_the_references_error():
    bag = ROOT / 'bags' / 'wheeled_furrow'
    reader = BagReader(bag)
    decode = SampleDecoder(reader.deserializer())
    for msgtype in DECODERS:
        with pytest.raises(BagError, match='cannot decode'):
            decode(msgtype, b'\x00\x01\x00\x00\x07\x00')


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
