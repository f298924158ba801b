"""Input-to-correction latency, missed cycles and CPU share of ``slip_node`` in its own process.

The node is started as ``slip_node --ros-args --params-file config/wheeled.yaml``; this
process feeds it a 100 Hz hitch wrench and 50 Hz odometry over DDS on loopback and matches
each ``~/steering_correction`` header stamp to the stamp of the wrench that produced it.
The node cycles on wrench messages at up to ``cycle.rate`` (``--cycle-rate``, default the
preset's 20 Hz; 100 makes every wrench a cycle); the wrench stamps due for a cycle are worked
out with the node's own rule (``CycleScheduler.cycle_due``), and a due wrench without its
correction is a missed cycle. CPU share: utime + stime of the node from
``/proc/<pid>/stat`` over the measured interval, as a fraction of one core.

Command latency: the node runs the command filter (``command_filter.type:
twist_stamped``); a stand-in tracker publishes a TwistStamped on ``cmd_vel_in`` every 5th
wrench tick (20 Hz, reliable, depth 10) stamped with its clock; the filter forwards the header
unchanged, so the arrival of ``cmd_vel_out`` minus the stamp is the latency through the node
(cmd_vel_in publish -> cmd_vel_out receipt: two DDS hops and the filter), p50 / p99 / max
(target p99 < 20 ms on an idle machine); commands never forwarded are counted as lost.

Usage: ``.venv/bin/python bench/node_latency.py [--duration 60] [--cycle-rate HZ] [--json]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
WRENCH_RATE = 100.0  # [Hz]
ODOM_EVERY = 2       # odometry at 50 Hz
WARMUP = 2.0         # [s] fed but not counted
COMMAND_EVERY = 5    # a tracker command every 5th wrench: 20 Hz


def cpu_seconds(pid: int) -> float:
    """CPU time (utime + stime) of ``pid`` [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def due_stamps(stamps: list[int], rate: float) -> list[int]:
    """The stamps on which the node runs a cycle (the rule of ``CycleScheduler.cycle_due``)."""
    out: list[int] = []
    last = None
    for s in stamps:
        if last is None or s < last or s - last >= 0.9 * 1e9 / rate:
            out.append(s)
            last = s
    return out


def run(duration: float, domain: int, cycle_rate: float | None = None) -> dict:
    """Start the node, feed it for ``duration`` seconds, return the figures."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    from plow_slip_ros.ros.convert import to_time

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    extra = ['-p', f'cycle.rate:={float(cycle_rate)}'] if cycle_rate else []
    extra += ['-p', 'command_filter.type:=twist_stamped']
    node = subprocess.Popen([str(Path(sys.executable).parent / 'slip_node'), '--ros-args',
                             '--params-file', str(ROOT / 'config' / 'wheeled.yaml'), *extra],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node('latency_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    received: dict[int, int] = {}

    def on_twist(msg: TwistStamped) -> None:
        now = probe.get_clock().now().nanoseconds
        received[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = now

    probe.create_subscription(TwistStamped, '/plow_slip/steering_correction', on_twist,
                              QoSProfile(depth=100))
    command_out: dict[int, int] = {}

    def on_command(msg: TwistStamped) -> None:
        command_out[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = \
            probe.get_clock().now().nanoseconds

    probe.create_subscription(TwistStamped, '/cmd_vel_out', on_command, QoSProfile(depth=100))
    pub_c = probe.create_publisher(TwistStamped, '/cmd_vel_in', QoSProfile(depth=10))
    commands: list[int] = []
    pub_w = probe.create_publisher(WrenchStamped, '/hitch/wrench', qos_profile_sensor_data)
    pub_o = probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
    try:
        end = time.monotonic() + 30.0
        while not (pub_w.get_subscription_count() and pub_o.get_subscription_count()
                   and probe.count_publishers('/plow_slip/steering_correction')
                   and pub_c.get_subscription_count()
                   and probe.count_publishers('/cmd_vel_out')):
            if time.monotonic() > end or node.poll() is not None:
                raise RuntimeError('slip_node did not come up')
            executor.spin_once(timeout_sec=0.05)
        sent: list[int] = []
        every: list[int] = []
        period = 1.0 / WRENCH_RATE
        start = time.monotonic()
        cpu0 = wall0 = None
        i = 0
        while True:
            t_next = start + i * period
            elapsed = t_next - start
            if elapsed >= WARMUP + duration:
                break
            if cpu0 is None and elapsed >= WARMUP:
                cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
            while (wait := t_next - time.monotonic()) > 0:
                executor.spin_once(timeout_sec=wait)
            stamp = probe.get_clock().now().nanoseconds
            if i % ODOM_EVERY == 0:
                o = Odometry()
                o.header.stamp = to_time(stamp)
                o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
                o.pose.pose.position.x = 2.0 * elapsed
                o.pose.pose.orientation.w = 1.0
                o.twist.twist.linear.x = 2.0
                pub_o.publish(o)
            w = WrenchStamped()
            w.header.stamp = to_time(stamp)
            w.header.frame_id = 'hitch'
            w.wrench.force.x = -12000.0 + 800.0 * math.sin(2 * math.pi * 0.5 * elapsed)
            w.wrench.force.y = 300.0 * math.sin(2 * math.pi * 0.2 * elapsed)
            pub_w.publish(w)
            every.append(stamp)
            if i % COMMAND_EVERY == 0:
                c = TwistStamped()
                now = probe.get_clock().now().nanoseconds
                c.header.stamp, c.header.frame_id = to_time(now), 'base_link'
                c.twist.linear.x, c.twist.angular.z = 2.0, 0.01
                pub_c.publish(c)
                if elapsed >= WARMUP:
                    commands.append(now)
            if elapsed >= WARMUP:
                sent.append(stamp)
            i += 1
        cpu1, wall1 = cpu_seconds(node.pid), time.monotonic()
        drain = time.monotonic() + 1.0
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.shutdown(context=context)
        node.send_signal(signal.SIGINT)
        try:
            code = node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            node.kill()
            code = node.wait()
    rate = cycle_rate if cycle_rate else _preset_rate()
    # the node's cycle phase starts at the first wrench it cycled on (discovery may drop the
    # first messages): align the rule there
    first = min((t for t in received if t in set(every)), default=every[0] if every else 0)
    due = set(due_stamps([t for t in every if t >= first], rate)) & set(sent)
    latencies = np.array([received[s] - s for s in sorted(due) if s in received]) / 1e6  # [ms]
    cmd = np.array([command_out[t] - t for t in commands if t in command_out]) / 1e6   # [ms]
    return {
        'duration_s': duration, 'cycle_rate_hz': rate, 'wrench_sent': len(sent),
        'cycles_due': len(due), 'corrections_matched': len(latencies),
        'missed_cycles': len(due) - len(latencies),
        'latency_p50_ms': float(np.percentile(latencies, 50)) if len(latencies) else None,
        'latency_p99_ms': float(np.percentile(latencies, 99)) if len(latencies) else None,
        'latency_max_ms': float(latencies.max()) if len(latencies) else None,
        'commands_sent': len(commands), 'commands_lost': len(commands) - len(cmd),
        'command_latency_p50_ms': float(np.percentile(cmd, 50)) if len(cmd) else None,
        'command_latency_p99_ms': float(np.percentile(cmd, 99)) if len(cmd) else None,
        'command_latency_max_ms': float(cmd.max()) if len(cmd) else None,
        'load_average': [round(x, 2) for x in os.getloadavg()],
        'node_cpu_share_of_one_core': (cpu1 - cpu0) / (wall1 - wall0),
        'node_exit_code': code,
    }


def _preset_rate() -> float:
    from plow_slip_ros.formats.params_file import read_parameter_file
    return float(read_parameter_file(ROOT / 'config' / 'wheeled.yaml')['cycle.rate'])


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='measured seconds')
    parser.add_argument('--domain', type=int, default=200 + os.getpid() % 30,
                        help='ROS_DOMAIN_ID for the run')
    parser.add_argument('--cycle-rate', type=float, default=None,
                        help="the node's cycle.rate [Hz] (default: the preset's)")
    parser.add_argument('--json', action='store_true', help='print JSON only')
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be > 0')
    result = run(args.duration, args.domain, args.cycle_rate)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        width = max(len(k) for k in result)
        for key, value in result.items():
            shown = f'{value:.3f}' if isinstance(value, float) else str(value)
            print(f'{key:<{width}}  {shown}')
        print(json.dumps(result))
    return 0 if result['missed_cycles'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
