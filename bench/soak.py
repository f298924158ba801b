"""Soak of ``slip_node`` in its own process: missed cycles, memory, CPU, clean exits on SIGINT.

Two phases, each against ``slip_node --ros-args --params-file config/wheeled.yaml -p
cycle.rate:=<rate>`` started as in ``bench/node_latency.py`` (its helpers are imported):

1. soak: for ``--duration`` seconds (default 600) this process feeds the node a 100 Hz hitch
   wrench, 50 Hz odometry, 100 Hz IMU and 50 Hz joint states over DDS on loopback, and every
   ``--param-period`` seconds sets random valid soil parameters (both sides' mu_x, mu_y,
   lambda_x, lambda_y within +-20 % of the preset) through the node's parameter service.
   Every ``~/steering_correction`` header stamp is matched to the wrench stamps due for a
   cycle by the node's rule (``cycle_due``, see ``due_stamps``); a due stamp without its
   correction is a missed cycle (the first 2 s, the start-up, are not counted). RSS
   (``/proc/<pid>/status`` VmRSS) is sampled every 5 s: growth = RSS at the end minus RSS
   after the first minute. CPU: utime + stime over the run as a share of one core.
2. SIGINT: ``--sigint-runs`` times (default 100), start the node, feed it the same traffic
   for 0.3-1.5 s after it came up, send SIGINT while still feeding, and count the exits with
   code 0 and no 'Traceback' on stderr.

Usage: ``.venv/bin/python bench/soak.py [--duration 600] [--sigint-runs 100] [--json]``
(``--duration 0`` or ``--sigint-runs 0`` skips a phase). Exit 0 when every target is met:
0 missed cycles, RSS growth < 5 MB, every SIGINT exit clean.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from node_latency import ROOT, WARMUP, cpu_seconds, due_stamps

WRENCH_RATE = 100.0         # [Hz]; odometry and joint states every 2nd, IMU every wrench
RSS_PERIOD = 5.0            # [s]
FIRST_MINUTE = 60.0         # [s]
RSS_GROWTH_TARGET = 5.0     # [MB]
SOIL_NAMES = ('mu_x', 'mu_y', 'lambda_x', 'lambda_y')


def node_due(sent: list[int], got: set[int], rate: float) -> list[int]:
    """The sent wrench stamps due for a cycle by the node's stamp rule.

    The rule of ``CycleScheduler.cycle_due`` (``due_stamps``) on the stamps, from the last
    stamp the node did cycle on (a correction received), so one missed cycle is counted once
    and does not shift the phase of the rest.
    """
    out: list[int] = []
    last = None
    for s in sent:
        if due_stamps([last, s] if last is not None else [s], rate)[-1] == s:
            out.append(s)
        if s in got:
            last = s
    return out


def capped_count(stderr: str) -> int:
    """Wrench cycles the node's received-clock cap refused (its last 'cycle rate cap' log)."""
    found = re.findall(r'cycle rate cap: (\d+) wrench cycles skipped', stderr)
    return int(found[-1]) if found else 0


def rss_mb(pid: int) -> float:
    """Resident set size of ``pid`` [MB]."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f'no VmRSS for {pid}')


class Feeder:
    """A probe node in a private context that feeds the node and listens to its corrections."""

    def __init__(self, domain: int, reliable: bool = False) -> None:
        """Create the context, the probe, the publishers and the correction subscription."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import Imu, JointState

        from plow_slip_ros.ros.convert import to_time
        self.to_time = to_time
        self.types = {'wrench': WrenchStamped, 'odom': Odometry, 'imu': Imu,
                      'joints': JointState}
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.probe = rclpy.create_node('soak_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe)
        self.received: list[int] = []
        self.probe.create_subscription(TwistStamped, '/plow_slip/steering_correction',
                                       self._on_twist, QoSProfile(depth=1000))
        self.node_counts: dict[str, int] = {}     # wrench.accepted etc. of the last diagnostics
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                       QoSProfile(depth=10))
        sensor = QoSProfile(depth=50) if reliable else qos_profile_sensor_data
        self.pubs = {'wrench': self.probe.create_publisher(WrenchStamped, '/hitch/wrench',
                                                           sensor),
                     'odom': self.probe.create_publisher(Odometry, '/odom', sensor),
                     'imu': self.probe.create_publisher(Imu, '/imu/data', sensor),
                     'joints': self.probe.create_publisher(JointState, '/joint_states', sensor)}
        self.params = AsyncParameterClient(self.probe, 'plow_slip')
        self.sent: list[int] = []
        self.i = 0
        self.start = time.monotonic()

    def _on_twist(self, msg) -> None:
        self.received.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key.endswith(('.accepted', '.discarded')):
                    self.node_counts[kv.key] = int(kv.value)

    def connected(self) -> bool:
        """True when the node subscribes to every input and publishes its correction."""
        return all(p.get_subscription_count() for p in self.pubs.values()) and \
            self.probe.count_publishers('/plow_slip/steering_correction') > 0

    def now_ns(self) -> int:
        """The probe's clock [ns]."""
        return self.probe.get_clock().now().nanoseconds

    def restart_clock(self) -> None:
        """Start the publication schedule now."""
        self.start, self.i = time.monotonic(), 0

    def pump(self, until) -> None:
        """Publish on schedule and spin until ``until()`` is true."""
        period = 1.0 / WRENCH_RATE
        while not until():
            t_next = self.start + self.i * period
            while (wait := t_next - time.monotonic()) > 0:
                self.executor.spin_once(timeout_sec=min(wait, 0.02))
                if until():
                    return
            self.publish(self.i, t_next - self.start)
            self.i += 1

    def publish(self, i: int, t: float) -> None:
        """The messages of tick ``i`` at ``t`` [s], stamped with the probe clock."""
        stamp = self.to_time(self.now_ns())
        if i % 2 == 0:
            o = self.types['odom']()
            o.header.stamp, o.header.frame_id, o.child_frame_id = stamp, 'odom', 'base_link'
            o.pose.pose.position.x = 2.0 * t
            o.pose.pose.orientation.w = 1.0
            o.twist.twist.linear.x = 2.0
            self.pubs['odom'].publish(o)
            j = self.types['joints']()
            j.header.stamp = stamp
            j.name, j.position = ['front_steering_joint'], [0.02 * math.sin(0.3 * t)]
            self.pubs['joints'].publish(j)
        imu = self.types['imu']()
        imu.header.stamp, imu.header.frame_id = stamp, 'imu_link'
        imu.orientation.w = 1.0
        self.pubs['imu'].publish(imu)
        w = self.types['wrench']()
        w.header.stamp, w.header.frame_id = stamp, 'hitch'
        w.wrench.force.x = -12000.0 + 800.0 * math.sin(2 * math.pi * 0.5 * t)
        w.wrench.force.y = 300.0 * math.sin(2 * math.pi * 0.2 * t)
        self.pubs['wrench'].publish(w)
        self.sent.append(stamp.sec * 10**9 + stamp.nanosec)

    def set_random_soil(self, rng: random.Random, preset: dict) -> None:
        """Set the soil parameters of both sides to random values within +-20 % of the preset."""
        from rclpy.parameter import Parameter
        from plow_slip_ros.model import PARAMETER_SPECS
        values = []
        for side in ('left', 'right'):
            for name in SOIL_NAMES:
                key = f'soil.{side}.{name}'
                spec = PARAMETER_SPECS[key]
                v = preset[key] * rng.uniform(0.8, 1.2)
                values.append(Parameter(key, value=min(max(v, spec.low), spec.high)))
        self.params.set_parameters(values)

    def close(self) -> None:
        """Destroy the probe and shut the context down."""
        self.executor.shutdown()
        self.probe.destroy_node()
        self.rclpy.shutdown(context=self.context)


def start_node(domain: int, cycle_rate: float, stderr,
               reliable: bool = False) -> subprocess.Popen:
    """``slip_node`` with the wheeled preset and ``cycle.rate`` in its own process."""
    qos = [a for name in ('wrench', 'odom', 'imu', 'joint_states')
           for a in ('-p', f'qos.{name}.reliability:=reliable')] if reliable else []
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return subprocess.Popen([str(Path(sys.executable).parent / 'slip_node'), '--ros-args',
                             '--params-file', str(ROOT / 'config' / 'wheeled.yaml'),
                             '-p', f'cycle.rate:={float(cycle_rate)}', *qos],
                            env=env, stdout=subprocess.DEVNULL, stderr=stderr)


def wait_up(feeder: Feeder, node: subprocess.Popen, timeout: float = 60.0) -> None:
    """Spin until the node is connected; raise when it died or took too long."""
    end = time.monotonic() + timeout
    while not feeder.connected():
        if time.monotonic() > end or node.poll() is not None:
            raise RuntimeError(f'slip_node did not come up (exit {node.poll()})')
        feeder.executor.spin_once(timeout_sec=0.05)


def stop_node(node: subprocess.Popen, feeder: Feeder | None = None,
              timeout: float = 20.0) -> int:
    """SIGINT the node (feeding on meanwhile when ``feeder``), return its exit code."""
    node.send_signal(signal.SIGINT)
    end = time.monotonic() + timeout
    if feeder is not None:
        feeder.pump(lambda: node.poll() is not None or time.monotonic() > end)
    try:
        return node.wait(timeout=max(0.1, end - time.monotonic()))
    except subprocess.TimeoutExpired:
        node.kill()
        node.wait()
        return -9


def soak(duration: float, domain: int, cycle_rate: float, param_period: float,
         seed: int, reliable: bool = False) -> dict:
    """Phase 1 (see the module docstring)."""
    from plow_slip_ros.formats.params_file import read_parameter_file
    preset = read_parameter_file(ROOT / 'config' / 'wheeled.yaml')
    rng = random.Random(seed)
    feeder = Feeder(domain, reliable)
    with tempfile.TemporaryFile() as err:
        node = start_node(domain, cycle_rate, err, reliable)
        rss: list[tuple[float, float]] = []
        changes = 0
        try:
            wait_up(feeder, node)
            feeder.restart_clock()
            cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
            next_rss = next_param = wall0
            end = wall0 + duration
            while (now := time.monotonic()) < end:
                if now >= next_rss:
                    rss.append((now - wall0, rss_mb(node.pid)))
                    next_rss += RSS_PERIOD
                if param_period > 0 and now >= next_param:
                    if now > wall0:
                        feeder.set_random_soil(rng, preset)
                        changes += 1
                    next_param += param_period
                step = min(next_rss, next_param if param_period > 0 else end, end)
                feeder.pump(lambda: time.monotonic() >= step)
            cpu1, wall1 = cpu_seconds(node.pid), time.monotonic()
            rss.append((wall1 - wall0, rss_mb(node.pid)))
            while time.monotonic() < wall1 + 2.5:     # no more input: drain the corrections
                feeder.executor.spin_once(timeout_sec=0.05)
        finally:
            code = stop_node(node)
            feeder.close()
        err.seek(0)
        stderr = err.read().decode(errors='replace')
    got, sent = set(feeder.received), set(feeder.sent)
    first = min((t for t in feeder.received if t in sent),
                default=feeder.sent[0] if feeder.sent else 0)
    counted = feeder.sent[0] + int(WARMUP * 1e9) if feeder.sent else 0
    due = [t for t in node_due([t for t in feeder.sent if t >= first], got, cycle_rate)
           if t >= counted]
    missed = [t for t in due if t not in got]
    after_first_minute = [m for t, m in rss if t >= FIRST_MINUTE]
    base = after_first_minute[0] if after_first_minute else rss[0][1]
    return {
        'duration_s': duration, 'cycle_rate_hz': cycle_rate, 'inputs_reliable': reliable,
        'wrench_sent': len(feeder.sent),
        'cycles_due': len(due), 'corrections_received': len(feeder.received),
        'missed_cycles': len(missed),
        'wrench_accepted_by_node': feeder.node_counts.get('wrench.accepted', -1),
        'wrench_discarded_by_node': feeder.node_counts.get('wrench.discarded', -1),
        'wrench_lost_in_transport': len(feeder.sent) - feeder.node_counts.get(
            'wrench.accepted', 0) - feeder.node_counts.get('wrench.discarded', 0),
        'cycles_refused_by_rate_cap': capped_count(stderr),
        'missed_at_s': [round((t - feeder.sent[0]) / 1e9, 2) for t in missed[:20]],
        'parameter_changes': changes,
        'rss_start_mb': rss[0][1], 'rss_after_first_minute_mb': base,
        'rss_end_mb': rss[-1][1], 'rss_max_mb': max(m for _, m in rss),
        'rss_growth_after_first_minute_mb': rss[-1][1] - base,
        'node_cpu_share_of_one_core': (cpu1 - cpu0) / (wall1 - wall0),
        'soak_exit_code': code, 'soak_traceback': 'Traceback' in stderr,
        'rss_series_mb': [(round(t, 1), round(m, 2)) for t, m in rss],
    }


def sigint_loop(runs: int, domain: int, cycle_rate: float, seed: int) -> dict:
    """Phase 2 (see the module docstring)."""
    rng = random.Random(seed)
    feeder = Feeder(domain)
    clean = 0
    failures: list[str] = []
    try:
        for k in range(runs):
            with tempfile.TemporaryFile() as err:
                node = start_node(domain, cycle_rate, err)
                try:
                    wait_up(feeder, node)
                    feeder.restart_clock()
                    hold = time.monotonic() + rng.uniform(0.3, 1.5)
                    feeder.pump(lambda: time.monotonic() >= hold)
                finally:
                    code = stop_node(node, feeder)
                err.seek(0)
                stderr = err.read().decode(errors='replace')
            if code == 0 and 'Traceback' not in stderr:
                clean += 1
            else:
                tail = stderr.strip().splitlines()[-1:] or ['']
                failures.append(f'run {k}: exit {code}: {tail[0][:200]}')
    finally:
        feeder.close()
    return {'sigint_runs': runs, 'sigint_clean_exits': clean, 'sigint_failures': failures}


def main(argv: list[str] | None = None) -> int:
    """Run the phases and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, help='soak seconds (0: skip)')
    parser.add_argument('--sigint-runs', type=int, default=100, help='SIGINT runs (0: skip)')
    parser.add_argument('--cycle-rate', type=float, default=100.0, help="the node's cycle.rate")
    parser.add_argument('--param-period', type=float, default=3.0,
                        help='seconds between random soil parameter changes (0: none)')
    parser.add_argument('--domain', type=int, default=200 + os.getpid() % 10,
                        help='ROS_DOMAIN_ID for the run')
    parser.add_argument('--seed', type=int, default=12)
    parser.add_argument('--reliable', action='store_true',
                        help='reliable input publishers and qos.<input>.reliability:=reliable')
    parser.add_argument('--json', action='store_true', help='print JSON only')
    args = parser.parse_args(argv)
    if args.duration < 0 or args.sigint_runs < 0:
        parser.error('--duration and --sigint-runs must be >= 0')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    result: dict = {}
    if args.duration > 0:
        result.update(soak(args.duration, args.domain, args.cycle_rate, args.param_period,
                           args.seed, args.reliable))
    if args.sigint_runs > 0:
        result.update(sigint_loop(args.sigint_runs, args.domain, args.cycle_rate, args.seed))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        width = max(len(k) for k in result)
        for key, value in result.items():
            if key == 'rss_series_mb':
                continue
            shown = f'{value:.3f}' if isinstance(value, float) else str(value)
            print(f'{key:<{width}}  {shown}')
    ok = result.get('missed_cycles', 0) == 0 and \
        result.get('rss_growth_after_first_minute_mb', 0.0) < RSS_GROWTH_TARGET and \
        result.get('sigint_clean_exits', 0) == result.get('sigint_runs', 0)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
