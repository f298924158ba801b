"""Bag replay over DDS: BagPlayer in-process, and a live replay into ``slip_node``.

The live test runs the player (``python -m plow_slip_ros.cli play``) and the node
(``slip_node`` with ``use_sim_time``) as two processes on a private ROS_DOMAIN_ID and listens
to the node from this process. Timeouts only bound the waiting; no wall-clock time is asserted.
"""
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from install_space import executable  # noqa: E402
from plow_slip_ros.formats.bag import BagReader  # noqa: E402
from plow_slip_ros.errors import BagError, InputError  # noqa: E402
from plow_slip_ros.ros.player import BagPlayer, import_message_type  # noqa: E402
from plow_slip_ros.sim import simulate  # noqa: E402
from ros_domain import allocate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / 'bags' / 'wheeled_furrow'
#: Private domains, allocated (test/ros_domain.py): the unit tests' and the live test's.
DOMAIN_UNIT = allocate('test_player')
DOMAIN_LIVE = allocate('test_player_live')
NODE_INPUTS = ('/hitch/wrench', '/odom', '/imu/data', '/joint_states')
RELIABLE_DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """A 3 s wheeled_furrow bag."""
    out = tmp_path_factory.mktemp('player') / 'short'
    simulate('wheeled_furrow', 3.0, 7, out)
    return out


class Ros:
    """A context on one domain, a probe node spun in a background thread."""

    def __init__(self, domain):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.probe = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros_unit():
    ros = Ros(DOMAIN_UNIT)
    yield ros
    ros.close()


def wait_for(predicate, timeout, what, check=None):
    """Wait until predicate() (bounded wait; the duration itself is never asserted)."""
    end = time.monotonic() + timeout
    while not predicate():
        if check is not None:
            check()
        assert time.monotonic() < end, f'timed out waiting for {what}'
        time.sleep(0.02)


def test_import_message_type():
    assert import_message_type('geometry_msgs/msg/WrenchStamped').__name__ == 'WrenchStamped'
    assert import_message_type('std_msgs/Float64') is Float64
    for bad in ('no_such_pkg/msg/Foo', 'std_msgs/msg/NoSuchType', 'std_msgs'):
        with pytest.raises(InputError):
            import_message_type(bad)


def test_player_publishes_every_message_once_with_clock(short_bag, ros_unit):
    reader = BagReader(short_bag)
    expected = {}
    for m in reader.raw_messages():
        expected.setdefault(m.topic, []).append(m.data)
    log_times = sorted({m.log_time_ns for m in reader.raw_messages()})
    received = {t: [] for t in expected}
    clocks = []
    for topic, msgtype in reader.info.topics.items():
        ros_unit.probe.create_subscription(import_message_type(msgtype), topic,
                                           received[topic].append, RELIABLE_DEEP, raw=True)
    ros_unit.probe.create_subscription(Clock, '/clock', clocks.append, RELIABLE_DEEP)
    node = rclpy.create_node('player', context=ros_unit.context)
    try:
        player = BagPlayer(node, reader, rate=4.0, clock=True)
        assert set(player.publishers) == set(expected) and not player.skipped
        assert player.wait_for_subscribers(20.0)
        wait_for(lambda: player.clock_publisher.get_subscription_count() > 0, 20.0, '/clock')
        result = player.play()
        assert not result.stopped and result.passes == 1
        assert dict(result.published) == {t: len(v) for t, v in expected.items()}
        assert result.clock_messages == len(log_times)
        assert (result.first_log_time_ns, result.last_log_time_ns) == (log_times[0],
                                                                       log_times[-1])
        wait_for(lambda: all(len(received[t]) >= len(v) for t, v in expected.items())
                 and len(clocks) >= len(log_times), 20.0, 'every message')
        time.sleep(0.2)                 # nothing more may come (each message exactly once)
        for topic, data in expected.items():
            assert received[topic] == data, topic       # same bytes, same order, once each
        assert [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks] == log_times
        player.destroy()
    finally:
        node.destroy_node()


def test_player_topic_subset_without_clock_as_fast_as_possible(short_bag, ros_unit):
    node = rclpy.create_node('player', context=ros_unit.context)
    try:
        player = BagPlayer(node, short_bag, rate=0.0, topics=['/joint_states'])
        assert list(player.publishers) == ['/joint_states'] and player.clock_publisher is None
        result = player.play()
        assert dict(result.published) == {'/joint_states': 151} and result.clock_messages == 0
        assert node.count_publishers('/clock') == 0
    finally:
        node.destroy_node()


def _bag_with_unknown_type(path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg('float64 x', 'no_such_pkg/msg/Thing'))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        thing = writer.add_connection('/thing', 'no_such_pkg/msg/Thing', typestore=ts)
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        for i in range(3):
            writer.write(thing, 10 + i, bytes(ts.serialize_cdr(
                ts.types['no_such_pkg/msg/Thing'](x=float(i)), 'no_such_pkg/msg/Thing')))
            writer.write(chatter, 11 + i, bytes(ts.serialize_cdr(
                ts.types['std_msgs/msg/String'](data=f'hi {i}'), 'std_msgs/msg/String')))
    return path


def test_player_skips_types_not_importable(tmp_path, ros_unit):
    bag = _bag_with_unknown_type(tmp_path / 'mixed')
    node = rclpy.create_node('player', context=ros_unit.context)
    try:
        player = BagPlayer(node, bag, rate=0.0)
        assert dict(player.skipped) == {'/thing': 'no_such_pkg/msg/Thing'}
        assert list(player.publishers) == ['/chatter']
        assert dict(player.play().published) == {'/chatter': 3}
        with pytest.raises(InputError, match='no playable topic'):
            BagPlayer(node, bag, topics=['/thing'])
    finally:
        node.destroy_node()
    proc = subprocess.run([sys.executable, '-m', 'plow_slip_ros.cli', 'play', str(bag),
                           '--rate', '0'], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_UNIT)))
    assert proc.returncode == 0, proc.stderr
    skips = [ln for ln in proc.stderr.splitlines() if 'skipping' in ln]
    assert len(skips) == 1 and '/thing (no_such_pkg/msg/Thing)' in skips[0], proc.stderr
    assert 'published 3 messages' in proc.stdout


def test_player_loop_and_stop(short_bag, ros_unit):
    node = rclpy.create_node('player', context=ros_unit.context)
    try:
        player = BagPlayer(node, short_bag, rate=0.0, topics=['/odom'], loop=True)
        calls = []

        def stop():
            calls.append(1)
            return len(calls) > 151 * 2 + 10     # stop early in the third pass
        result = player.play(should_stop=stop)
        assert result.stopped and result.passes == 2
        assert result.published['/odom'] == 151 * 2 + 10
    finally:
        node.destroy_node()


def test_player_bad_input(short_bag, tmp_path, ros_unit):
    node = rclpy.create_node('player', context=ros_unit.context)
    try:
        for rate in (-1.0, float('nan'), float('inf')):
            with pytest.raises(InputError, match='rate'):
                BagPlayer(node, short_bag, rate=rate)
        with pytest.raises(InputError, match='/nope not in the bag'):
            BagPlayer(node, short_bag, topics=['/odom', '/nope'])
        with pytest.raises(BagError):
            BagPlayer(node, tmp_path / 'missing')
        (tmp_path / 'bad.mcap').write_bytes(b'not an mcap file')
        with pytest.raises(BagError, match='bad magic'):
            BagPlayer(node, tmp_path / 'bad.mcap')
    finally:
        node.destroy_node()


@pytest.mark.parametrize('extra, words', [
    (['--rate', '-2'], '--rate'),
    (['--topics', '/nope'], 'not in the bag'),
])
def test_play_command_bad_input(short_bag, extra, words):
    proc = subprocess.run([sys.executable, '-m', 'plow_slip_ros.cli', 'play',
                           str(short_bag), *extra], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_UNIT)))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr


def test_play_command_missing_bag(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'plow_slip_ros.cli', 'play',
                           str(tmp_path / 'none')], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f'plow-slip: error: bag {tmp_path / "none"}: no such file or folder']


def _start(argv, domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    return subprocess.Popen(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _stop(proc):
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _stamp(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def _first_pass(items):
    """The items (stamp first) up to the loop's restart (a stamp 5 s before the latest).

    (A fault cycle of the watchdog is stamped with the clock, the next wrench cycle with its
    wrench's stamp, a little earlier: that is no restart.)
    """
    out, latest = [], None
    for item in items:
        if latest is not None and item[0] < latest - 5 * 10**9:
            break
        latest = item[0] if latest is None else max(latest, item[0])
        out.append(item)
    return out


def test_live_replay_into_slip_node():
    """Player and node as processes; wheeled_furrow turns right, so the correction is > 0.

    Judged on the cycles of the bag's first pass that the node itself calls valid (its
    stamped ``~/correction_status`` OK): on a loaded host the node may fall behind the played
    clock and fault stale input for a while (a correct zero correction, not a wrong sign).
    """
    reader = BagReader(SHIPPED)
    times = [m.log_time_ns for m in reader.raw_messages(['/hitch/wrench'])]
    bag_start, bag_end = times[0], times[-1]
    ros = Ros(DOMAIN_LIVE)
    node = player = None
    twists, curvatures, statuses = [], [], []

    def on_status(msg):
        st = msg.status[0]
        values = {kv.key: kv.value for kv in st.values}
        statuses.append((_stamp(msg.header), st.level, values.get('curvature_correction')))
    ros.probe.create_subscription(TwistStamped, '/plow_slip/steering_correction',
                                  twists.append, RELIABLE_DEEP)
    ros.probe.create_subscription(Float64, '/plow_slip/curvature_correction',
                                  lambda m: curvatures.append(m.data), RELIABLE_DEEP)
    ros.probe.create_subscription(DiagnosticArray, '/plow_slip/correction_status',
                                  on_status, RELIABLE_DEEP)
    settled = bag_start + 12 * 10**9              # [ns] sim time 12 s into the bag

    def valid_settled():
        return [s for s in _first_pass(list(statuses))
                if s[0] > settled and s[1] == DiagnosticStatus.OK]

    def alive():
        for proc in (node, player):
            if proc is not None and proc.poll() is not None:
                pytest.fail(f'{proc.args[0]} exited early:\n{proc.stdout.read()}')
    try:
        node = _start([str(executable('slip_node')), '--ros-args', '--params-file',
                       str(ROOT / 'config' / 'wheeled.yaml'), '-p', 'use_sim_time:=true',
                       # a node held up on a loaded host must not fault stale input: the test
                       # is on the live path and the sign, not on time-outs
                       *(a for name in ('wrench', 'odom', 'imu', 'joint_states')
                         for a in ('-p', f'timeout.{name}:=5.0'))],
                      DOMAIN_LIVE)
        wait_for(lambda: ros.probe.count_publishers('/plow_slip/correction_status') > 0
                 and ros.probe.count_subscribers('/hitch/wrench') > 0, 120.0, 'the node',
                 alive)
        player = _start([sys.executable, '-m', 'plow_slip_ros.cli', 'play', str(SHIPPED),
                         '--clock', '--rate', '0.5', '--loop', '--wait-for-subscribers', '60',
                         '--topics', *NODE_INPUTS], DOMAIN_LIVE)
        wait_for(lambda: len(valid_settled()) >= 50, 600.0,
                 'valid corrections 12 s into the bag', alive)
        player.send_signal(signal.SIGINT)
        assert player.wait(timeout=120) == 0, player.stdout.read()
        node.send_signal(signal.SIGINT)
        assert node.wait(timeout=120) == 0, node.stdout.read()
    finally:
        for proc in (node, player):
            if proc is not None:
                _stop(proc)
        ros.close()
    assert twists and curvatures
    for t in twists:
        stamp = _stamp(t.header)
        assert bag_start <= stamp <= bag_end                         # sim time, not wall time
        assert t.header.frame_id == 'base_link'
        assert math.isfinite(t.twist.angular.z) and math.isfinite(t.twist.linear.x)
    assert all(math.isfinite(c) for c in curvatures)
    late = [(stamp, float(c)) for stamp, level, c in _first_pass(statuses)
            if stamp > bag_start + 5 * 10**9 and level == DiagnosticStatus.OK]
    assert len(late) >= 50 and all(c > 0.0 for _, c in late), min(c for _, c in late)
    # the yaw-rate feed-forward has the curvature's sign at forward speed
    valid = {stamp for stamp, _ in late}
    first = _first_pass([(_stamp(t.header), t) for t in twists])
    signs = [t.twist.angular.z > 0.0 for stamp, t in first if stamp in valid]
    assert len(signs) >= 50 and all(signs)
