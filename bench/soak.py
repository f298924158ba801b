"""Soak of ``slip_node`` in its own process: cycles, loss, command latency, memory, SIGINT.

Missed cycles, transport loss, command latency, memory, CPU, clean exits on SIGINT.

Two phases, each against ``slip_node --ros-args --params-file config/wheeled.yaml -p
cycle.rate:=<rate> -p command_filter.type:=twist_stamped`` started as in
``bench/node_latency.py`` (its helpers are imported):

1. soak, once per ``--cycle-rate`` (default 20 and 100): for ``--duration`` seconds (default
   600) this process feeds the node a 100 Hz hitch wrench, 50 Hz odometry, 100 Hz IMU and
   50 Hz joint states over DDS on loopback, a 20 Hz stand-in tracker's TwistStamped on
   ``cmd_vel_in`` (reliable, depth 10, as Nav2's), and every ``--param-period`` seconds sets
   random valid soil parameters (both sides' mu_x, mu_y, lambda_x, lambda_y within +-20 % of
   the preset) through the node's parameter service. The wrench stamps due for a cycle are
   worked out with the node's rule (``cycle_due``, see ``due_stamps``) on every wrench sent;
   each opens a cycle window up to the next, and a window without a ``~/steering_correction``
   whose header stamp lies in it is a missed cycle (``missed_windows``; the first 2 s, the
   start-up, are not counted). Transport loss: wrenches sent minus those the node counted
   (accepted + discarded, its /diagnostics). Command latency: the tracker stamps each command
   with its clock when it publishes it; the filter forwards the header unchanged, so the
   arrival of ``cmd_vel_out`` minus that stamp is the tracker-to-base latency through the
   node (two DDS hops and the filter); p50 / p99 / max, commands lost (sent, never out), and
   how many carried the feed-forward. RSS (``/proc/<pid>/status`` VmRSS) is sampled every
   5 s: growth = RSS at the end minus RSS after the first minute (minus the first sample when
   the run is shorter; ``rss_growth_from_s`` says which). CPU: utime + stime over the run as
   a share of one core. The load average (``os.getloadavg``) at the start and the end of
   each run is in the result.
2. SIGINT: ``--sigint-runs`` times (default 100), start the node, feed it the same traffic
   for 0.3-1.5 s after it came up, send SIGINT while still feeding, and count the exits with
   code 0 and no 'Traceback' on stderr.

``--busy-core`` keeps one core busy for the whole run with a CPU-burning child process
(``while True: pass``), killed when the bench ends, by SIGINT or SIGTERM too (and by the
kernel if the bench dies: PR_SET_PDEATHSIG). ``--node-cpu N`` pins the node to CPU N
(``taskset -c N``; the burner then runs on the other CPUs: the node has a core of its own);
``--node-fifo PRIO`` runs it SCHED_FIFO (``chrt -f PRIO``, real-time priority: the closest
to a real-time executor an rclpy node gets); ``--node-param NAME:=VALUE`` (repeatable)
passes more node parameters, e.g. ``qos.cmd_vel_in.depth:=50``.

Usage: ``.venv/bin/python bench/soak.py [--duration 600] [--cycle-rate 20 100] [--busy-core]
[--node-cpu 1] [--sigint-runs 100] [--json]`` (``--duration 0`` or ``--sigint-runs 0`` skips
a phase). Exit 0 when every target is met: 0 missed cycles, RSS growth < 5 MB, every SIGINT
exit clean, command latency p99 < 20 ms.
"""
from __future__ import annotations

import argparse
import bisect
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

import numpy as np

from node_latency import ROOT, WARMUP, cpu_seconds, due_stamps

WRENCH_RATE = 100.0         # [Hz]; odometry and joint states every 2nd, IMU every wrench
RSS_PERIOD = 5.0            # [s]
FIRST_MINUTE = 60.0         # [s]
RSS_GROWTH_TARGET = 5.0     # [MB]
COMMAND_EVERY = 5           # a tracker command every 5th wrench tick: 20 Hz
COMMAND_P99_TARGET = 20.0   # [ms]
COMMAND_YAW_RATE = 0.01     # [rad/s] the tracker's angular.z (the out's differs when corrected)
SOIL_NAMES = ('mu_x', 'mu_y', 'lambda_x', 'lambda_y')


def missed_windows(sent: list[int], got: set[int], rate: float) -> tuple[list[int], list[int]]:
    """The due stamps of ``sent`` and those whose cycle window holds no correction.

    Due: the rule of ``CycleScheduler.cycle_due`` (``due_stamps``: a stamp at least 0.9 /
    rate after the last due one) on every sent stamp. A due stamp d_i opens the window
    [d_i, d_i+1); it is missed when no correction carries a stamp in it. A correction on
    another wrench of the window (the node got a later one, or re-phased after a wrench lost
    on the way) is the window's cycle: lost wrenches are counted apart, as transport loss.
    """
    due = due_stamps(sent, rate)
    got_sorted = sorted(got)
    missed = []
    for i, d in enumerate(due):
        end = due[i + 1] if i + 1 < len(due) else d + int(1e9 / rate)
        k = bisect.bisect_left(got_sorted, d)
        if k >= len(got_sorted) or got_sorted[k] >= end:
            missed.append(d)
    return due, missed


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
        self.twist_stamped = TwistStamped
        self.pub_cmd = self.probe.create_publisher(TwistStamped, '/cmd_vel_in',
                                                   QoSProfile(depth=10))
        self.commands_sent: list[int] = []
        self.command_out: dict[int, tuple[int, bool]] = {}   # stamp -> (arrival, corrected)
        self.probe.create_subscription(TwistStamped, '/cmd_vel_out', self._on_command_out,
                                       QoSProfile(depth=1000))
        self.sent: list[int] = []
        self.i = 0
        self.start = time.monotonic()

    def _on_twist(self, msg) -> None:
        self.received.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)

    def _on_command_out(self, msg) -> None:
        now = self.now_ns()
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.command_out[stamp] = (now, msg.twist.angular.z != COMMAND_YAW_RATE)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key.endswith(('.accepted', '.discarded')):
                    self.node_counts[kv.key] = int(kv.value)

    def connected(self) -> bool:
        """True when the node subscribes to every input and publishes its correction."""
        return all(p.get_subscription_count() for p in self.pubs.values()) and \
            self.probe.count_publishers('/plow_slip/steering_correction') > 0 and \
            self.pub_cmd.get_subscription_count() > 0 and \
            self.probe.count_publishers('/cmd_vel_out') > 0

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
        if i % COMMAND_EVERY == 0:
            c = self.twist_stamped()
            now = self.now_ns()
            c.header.stamp, c.header.frame_id = self.to_time(now), 'base_link'
            c.twist.linear.x, c.twist.angular.z = 2.0, COMMAND_YAW_RATE
            self.pub_cmd.publish(c)
            self.commands_sent.append(now)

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


def _die_with_parent() -> None:
    """In a child before exec: the kernel sends it SIGKILL when this process dies."""
    import ctypes
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class BusyCore:
    """A CPU-burning child process (``while True: pass``) for the life of a ``with`` block.

    Killed on exit of the block, by an exception (KeyboardInterrupt of SIGINT or of
    SIGTERM, see :func:`main`) too, and by the kernel if this process dies first.
    ``cpus``: the CPUs it may run on (None: any).
    """

    def __init__(self, enabled: bool, cpus: set[int] | None = None) -> None:
        """Burn one core while in the block when ``enabled``."""
        self.enabled, self.cpus = enabled, cpus
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> BusyCore:
        """Start the burner."""
        if self.enabled:
            cpus = self.cpus

            def setup() -> None:
                _die_with_parent()
                if cpus:
                    os.sched_setaffinity(0, cpus)
            self.proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                         preexec_fn=setup)
        return self

    def __exit__(self, *exc) -> None:
        """Kill the burner and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        if self.proc is not None:
            self.proc.wait()


def start_node(domain: int, cycle_rate: float, stderr, reliable: bool = False,
               node_cpu: int | None = None, node_params: tuple[str, ...] = (),
               node_fifo: int | None = None) -> subprocess.Popen:
    """``slip_node`` with the wheeled preset, ``cycle.rate`` and the command filter.

    ``node_cpu``: pin it to that CPU; ``node_params``: more ``NAME:=VALUE`` parameters;
    ``node_fifo``: run it SCHED_FIFO at that priority (``chrt -f``).
    """
    qos = [a for name in ('wrench', 'odom', 'imu', 'joint_states')
           for a in ('-p', f'qos.{name}.reliability:=reliable')] if reliable else []
    extra = [a for p in node_params for a in ('-p', p)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    def setup() -> None:
        _die_with_parent()
        if node_cpu is not None:
            os.sched_setaffinity(0, {node_cpu})
        if node_fifo is not None:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(node_fifo))
    return subprocess.Popen([str(Path(sys.executable).parent / 'slip_node'), '--ros-args',
                             '--params-file', str(ROOT / 'config' / 'wheeled.yaml'),
                             '-p', f'cycle.rate:={float(cycle_rate)}',
                             '-p', 'command_filter.type:=twist_stamped', *qos, *extra],
                            env=env, stdout=subprocess.DEVNULL, stderr=stderr,
                            preexec_fn=setup)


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


def percentiles(values_ms: list[float]) -> dict:
    """p50, p99 and max of ``values_ms`` [ms] (None when empty)."""
    if not values_ms:
        return {'p50': None, 'p99': None, 'max': None}
    v = np.asarray(values_ms)
    return {'p50': float(np.percentile(v, 50)), 'p99': float(np.percentile(v, 99)),
            'max': float(v.max())}


def soak(duration: float, domain: int, cycle_rate: float, param_period: float,
         seed: int, reliable: bool = False, node_cpu: int | None = None,
         node_params: tuple[str, ...] = (), node_fifo: int | None = None) -> dict:
    """Phase 1 (see the module docstring)."""
    from plow_slip_ros.formats.params_file import read_parameter_file
    preset = read_parameter_file(ROOT / 'config' / 'wheeled.yaml')
    rng = random.Random(seed)
    feeder = Feeder(domain, reliable)
    load_start = os.getloadavg()
    with tempfile.TemporaryFile() as err:
        node = start_node(domain, cycle_rate, err, reliable, node_cpu, node_params,
                          node_fifo)
        rss: list[tuple[float, float]] = []
        changes = 0
        try:
            wait_up(feeder, node)
            feeder.restart_clock()
            cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
            counted_ns = feeder.now_ns() + int(WARMUP * 1e9)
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
    due, missed = missed_windows([t for t in feeder.sent if t >= first], got, cycle_rate)
    due = [t for t in due if t >= counted]
    missed = [t for t in missed if t >= counted]
    # the first sample after the first minute (the last one is the end: not a base)
    after_first_minute = [(t, m) for t, m in rss[:-1] if t >= FIRST_MINUTE]
    base_t, base = after_first_minute[0] if after_first_minute else rss[0]
    commands = [t for t in feeder.commands_sent if t >= counted_ns]
    outs = [feeder.command_out[t] for t in commands if t in feeder.command_out]
    latency = percentiles([(arrival - t) / 1e6 for t in commands
                           if (arrival := feeder.command_out.get(t, (None,))[0]) is not None])
    return {
        'duration_s': duration, 'cycle_rate_hz': cycle_rate, 'inputs_reliable': reliable,
        'node_cpu': node_cpu, 'node_fifo': node_fifo, 'node_params': list(node_params),
        'load_average_start': [round(x, 2) for x in load_start],
        'load_average_end': [round(x, 2) for x in os.getloadavg()],
        'commands_sent': len(commands), 'commands_out': len(outs),
        'commands_lost': len(commands) - len(outs),
        'commands_with_correction': sum(1 for _, corrected in outs if corrected),
        'command_latency_p50_ms': latency['p50'], 'command_latency_p99_ms': latency['p99'],
        'command_latency_max_ms': latency['max'],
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
        'rss_growth_from_s': round(base_t, 1),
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


def _print_table(result: dict) -> None:
    width = max(len(k) for k in result)
    for key, value in result.items():
        if key == 'rss_series_mb':
            continue
        shown = f'{value:.3f}' if isinstance(value, float) else str(value)
        print(f'{key:<{width}}  {shown}')


def _ok(run: dict) -> bool:
    p99 = run.get('command_latency_p99_ms')
    return run.get('missed_cycles', 0) == 0 and \
        run.get('rss_growth_after_first_minute_mb', 0.0) < RSS_GROWTH_TARGET and \
        (p99 is None or p99 < COMMAND_P99_TARGET) and \
        run.get('sigint_clean_exits', 0) == run.get('sigint_runs', 0)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


def main(argv: list[str] | None = None) -> int:
    """Run the phases and print a table per run (or JSON: {'runs': [...], 'sigint': ...})."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, help='soak seconds (0: skip)')
    parser.add_argument('--sigint-runs', type=int, default=100, help='SIGINT runs (0: skip)')
    parser.add_argument('--cycle-rate', type=float, nargs='+', default=[20.0, 100.0],
                        help="the node's cycle.rate, one soak per value (default 20 100)")
    parser.add_argument('--param-period', type=float, default=3.0,
                        help='seconds between random soil parameter changes (0: none)')
    parser.add_argument('--domain', type=int, default=200 + os.getpid() % 10,
                        help='ROS_DOMAIN_ID for the run')
    parser.add_argument('--seed', type=int, default=12)
    parser.add_argument('--reliable', action='store_true',
                        help='reliable input publishers and qos.<input>.reliability:=reliable')
    parser.add_argument('--busy-core', action='store_true',
                        help='keep one core busy with a CPU-burning child for the run')
    parser.add_argument('--node-cpu', type=int, default=None, metavar='N',
                        help='pin the node to CPU N (the burner then runs on the others)')
    parser.add_argument('--node-fifo', type=int, default=None, metavar='PRIO',
                        help='run the node SCHED_FIFO at PRIO (chrt -f; needs CAP_SYS_NICE)')
    parser.add_argument('--node-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='one more node parameter (repeatable)')
    parser.add_argument('--json', action='store_true', help='print JSON only')
    args = parser.parse_args(argv)
    if args.duration < 0 or args.sigint_runs < 0:
        parser.error('--duration and --sigint-runs must be >= 0')
    cpus = os.sched_getaffinity(0)
    if args.node_cpu is not None and args.node_cpu not in cpus:
        parser.error(f'--node-cpu {args.node_cpu}: not one of the CPUs {sorted(cpus)}')
    if any(':=' not in p for p in args.node_param):
        parser.error('--node-param takes NAME:=VALUE')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    signal.signal(signal.SIGTERM, _raise_interrupt)     # the burner is killed on SIGTERM too
    others = (cpus - {args.node_cpu}) or None if args.node_cpu is not None else None
    runs: list[dict] = []
    sigint: dict = {}
    with BusyCore(args.busy_core, others):
        if args.duration > 0:
            for rate in args.cycle_rate:
                run = soak(args.duration, args.domain, rate, args.param_period, args.seed,
                           args.reliable, args.node_cpu, tuple(args.node_param),
                           args.node_fifo)
                run['busy_core'] = args.busy_core
                runs.append(run)
                if not args.json:
                    _print_table(run)
                    print()
        if args.sigint_runs > 0:
            sigint = sigint_loop(args.sigint_runs, args.domain, args.cycle_rate[0], args.seed)
            if not args.json:
                _print_table(sigint)
    if args.json:
        print(json.dumps({'runs': runs, 'sigint': sigint}, indent=2))
    ok = all(_ok(r) for r in runs) and _ok(sigint)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
