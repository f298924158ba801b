# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""ROS 2 node ``plow_slip``: hitch wrench and odometry in, slip steering feed-forward out.

The node only wires parameters, subscriptions, timers and publishers around
:class:`plow_slip_ros.pipeline.processor.SlipProcessor`, which holds all per-cycle logic, through
the one drive protocol :class:`plow_slip_ros.pipeline.sinks.Driver`: every input is a raw
subscription whose CDR bytes are decoded by :class:`plow_slip_ros.pipeline.decoders.SampleDecoder`
(the bag replay's decoder) and fed to the processor; the output of each cycle goes to the
publishers as the bytes of :data:`plow_slip_ros.pipeline.outputs.OUTPUTS` (the replay's bytes).
A cycle runs after an accepted wrench (at most ``cycle.rate``; ``cycle.source: wrench``) and
on the cycle timer (the watchdog, or every tick with ``cycle.source: timer``).

Time: the cycle timer runs on the node's (ROS) clock; ``/diagnostics`` and a guard timer (at
``cycle.rate``, at most 100 Hz) run on the steady clock (``ClockType.STEADY_TIME``), so a
stopped ``/clock`` neither silences the diagnostics nor freezes the correction (the guard
withdraws it through the fail-soft fade). Every callback passes the steady time to the
processor, which measures the inputs' ages on both clocks; a jump of the ROS clock back by
more than ``time.jump_back_tolerance`` (a rclpy jump callback, and the processor's own check)
restarts the processor on the new time base (:mod:`plow_slip_ros.pipeline.timebase`).

Subscriptions: the rows of :data:`plow_slip_ros.pipeline.ports.PORTS`, relative topics,
volatile, keep last ``qos.<input>.depth``, reliability ``qos.<input>.reliability`` (by
default best effort, depth 50: they match sensor-data publishers and hold the messages of a
0.5 s hold-up at 100 Hz). Publications: the rows of ``OUTPUTS`` that apply to the
tractor kind (:func:`~plow_slip_ros.pipeline.outputs.outputs_for`: a wheeled node has no
``~/track_speed_ratio_correction``, a crawler no ``~/steering_angle_correction``) under
``~/``, ``/diagnostics`` and (with the command filter) ``cmd_vel_out``, all with
``qos.outputs.depth`` and ``qos.outputs.reliability`` (by default reliable, depth 10). The
list below is generated from the tables.

Command filter (``command_filter.type: twist | twist_stamped``; off with ``none``):
``cmd_vel_in`` (``qos.cmd_vel_in.*``: reliable, depth 10 by default) -> ``cmd_vel_out``, forwarded
in the subscription's callback, with the yaw-rate feed-forward added to angular.z, bounded
and ramped; stop and reverse commands pass unchanged, non-finite ones are refused
(:mod:`plow_slip_ros.pipeline.command_filter`); the applied command is also the
adaptation's control input while no joint_states steering is measured.

Run: ``slip_node --ros-args --params-file config/wheeled.yaml`` (``slip_node --help``). The
parameter files are checked under the CLI's rules
(:func:`plow_slip_ros.pipeline.config.load_node_config`); a bad file, an unknown or invalid
parameter or a missing tractor parameter ends the node with one line on stderr and exit code 2.
SIGINT and SIGTERM end :func:`spin_until_shutdown` between callbacks (exit 0, no traceback);
nothing is published once the context is shut down.
"""
from __future__ import annotations

import contextlib
import gc
import os
import re
import signal
import sys
import tempfile
import threading
from typing import Iterator, Sequence

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.signals import uninstall_signal_handlers

from plow_slip_ros.ros import parameters as ros_params
from plow_slip_ros.errors import ConfigFileError, ParameterError, PlowSlipError
from plow_slip_ros.formats.codec import FastCodec
from plow_slip_ros.formats.params_file import check_structure, load_yaml_file
from plow_slip_ros.model import warm_up
from plow_slip_ros.pipeline.command_filter import (
    CommandLimits, FilteredCommand, command_filter_status, filter_command)
from plow_slip_ros.pipeline.config import load_node_config
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.pipeline.decoders import DECODE_ERRORS, SampleDecoder
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, OUTPUTS, outputs_for)
from plow_slip_ros.pipeline.ports import PORTS, InputPort
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import CycleOutput, DiagnosticRecord
from plow_slip_ros.pipeline.scheduler import CATCH_UP, TimerEvent
from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS, Settings
from plow_slip_ros.pipeline.sinks import Driver, encoded
from plow_slip_ros.ros.convert import message_class

LOG_THROTTLE = 5.0  # [s] between repeated fault log lines
#: [s] shortest period of the steady-clock guard (1 / cycle.rate, at most 100 Hz): how late
#: at most it withdraws a correction whose inputs expired while ROS time stands still.
GUARD_PERIOD = 0.01
#: Errors of a publish on a context that is shutting down (ignored then, raised otherwise).
PUBLISH_ERRORS = (rclpy_implementation.RCLError, InvalidHandle)
#: The message types of the command filter, by ``command_filter.type``.
COMMAND_TYPES = {'twist': 'geometry_msgs/msg/Twist',
                 'twist_stamped': 'geometry_msgs/msg/TwistStamped'}
COMMAND_TWIST = message_class(COMMAND_TYPES['twist'])
_RELIABILITY = {'best_effort': ReliabilityPolicy.BEST_EFFORT,
                'reliable': ReliabilityPolicy.RELIABLE}


def input_qos(settings: Settings, name: str) -> QoSProfile:
    """The QoS of the input ``name``: keep last qos.<name>.depth, qos.<name>.reliability."""
    inp = settings.input(name)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=inp.depth,
                      reliability=_RELIABILITY[inp.reliability],
                      durability=DurabilityPolicy.VOLATILE)


def command_qos(settings: Settings) -> QoSProfile:
    """The QoS of ``cmd_vel_in``: keep last qos.cmd_vel_in.depth, its reliability."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=settings.qos_cmd_vel_in_depth,
                      reliability=_RELIABILITY[settings.qos_cmd_vel_in_reliability],
                      durability=DurabilityPolicy.VOLATILE)


def _qos_key(settings: Settings, name: str) -> tuple[int, str]:
    inp = settings.input(name)
    return inp.depth, inp.reliability


def command_fields(msg) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(linear, angular) of a geometry_msgs Twist or TwistStamped."""
    twist = msg.twist if hasattr(msg, 'twist') else msg
    lin, ang = twist.linear, twist.angular
    return (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z)


class PublisherSink:
    """The node's output sink: each output's bytes to its publisher, /diagnostics."""

    def __init__(self, node: SlipNode) -> None:
        """Publish through ``node``'s publishers."""
        self.node = node

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Publish every output of a cycle; log a fault once as it starts and ends."""
        node = self.node
        node.last_output = out
        node.log_time_jump()
        for row, data in encoded(node.codec, out, node.processor.settings, node.kind):
            if not node.send(node.outputs[row.name], data):
                return
        node.log_fault(out)

    def diagnostics(self, now_ns: int, records: tuple[DiagnosticRecord, ...]) -> None:
        """Publish the statuses, with the command filter's."""
        node = self.node
        node.send(node.pub_diag, node.codec.diagnostic_array(
            now_ns, records + node.command_status(now_ns)))


class SlipNode(Node):
    """The slip feed-forward node (see the module docstring)."""

    def __init__(self, params_files: Sequence[str] = (), **kwargs) -> None:
        """Check the parameter files, declare the parameters, build the processor, wire topics.

        Args:
            params_files: the ``--params-file`` files of the process (the node's own
                ``cli_args`` are read too): each is checked as the CLI checks it, for this
                node's name and namespace (rclpy itself ignores unknown keys).
            **kwargs: passed to :class:`rclpy.node.Node`.

        Raises:
            ConfigFileError: a parameter file is malformed, has no section for this node or
                holds an unknown or invalid parameter.
            ParameterError: a value is invalid or a tractor parameter was not given.
        """
        super().__init__(NODE_NAME, **kwargs)
        try:
            for path in [*params_files, *ros_params.params_files(kwargs.get('cli_args') or [])]:
                load_node_config(path, node_name=self.get_name(),
                                 namespace=self.get_namespace(), complete=False)
            ros_params.declare(self)
            params, settings = ros_params.read(self)
        except BaseException:
            self.destroy_node()
            raise
        warm_up()    # the model's compiled kernels, loaded (or compiled) before any input
        self.processor = SlipProcessor(params, settings, name=self.get_name())
        self.decode = SampleDecoder()   # the replay's decoder: the node subscribes raw
        self.driver = Driver(self.processor, PublisherSink(self))
        self._pending: tuple | None = None
        self.add_pre_set_parameters_callback(ros_params.numbers_converted)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        out = QoSProfile(depth=settings.qos_outputs_depth,
                         reliability=_RELIABILITY[settings.qos_outputs_reliability])
        self.codec = FastCodec()     # publishes the very bytes the bag replay writes
        self.kind = params.tractor.kind
        self.outputs = {row.name: self.create_publisher(message_class(row.msgtype),
                                                        f'~/{row.name}', out)
                        for row in outputs_for(self.kind)}
        self.pub_diag = self.create_publisher(message_class(DIAGNOSTICS_TYPE),
                                              DIAGNOSTICS_TOPIC, out)
        self._input_subscriptions: dict[str, object] = {}
        self._make_subscriptions(settings)
        self.last_command: FilteredCommand | None = None
        self._make_command_filter(settings, out)
        self._cycle_timer = None
        self._diag_timer = None
        self._guard_timer = None
        self._jump_handle = None
        self._time_jumps = 0
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_fault = ''
        self.last_output: CycleOutput | None = None
        self._make_timers()
        self.get_logger().info(
            f'{params.tractor.kind} tractor of {params.tractor.mass:g} kg, cycle on '
            f'{settings.cycle_source}, feed-forward {settings.feedforward}')

    # -- time, subscriptions and timers -------------------------------------------------
    def _now(self) -> int:
        """The ROS time now [ns]; the processor is told the steady clock's too."""
        self.processor.set_steady_clock(self.steady_clock.now().nanoseconds)
        return self.get_clock().now().nanoseconds

    def _make_subscriptions(self, settings: Settings, old: Settings | None = None) -> None:
        """(Re)create the input subscriptions whose QoS parameters changed (all at start)."""
        for port in PORTS:
            if old is not None and _qos_key(old, port.name) == _qos_key(settings, port.name):
                continue
            sub = self._input_subscriptions.pop(port.name, None)
            if sub is not None:
                self.destroy_subscription(sub)
            self._input_subscriptions[port.name] = self.create_subscription(
                message_class(port.msgtype), port.topic,
                lambda data, port=port: self._on_input(port, data),
                input_qos(settings, port.name), raw=True)

    def send(self, publisher, data: bytes) -> bool:
        """Publish ``data``; False (nothing sent) once the context is shutting down.

        A SIGINT may shut the context down while a callback runs (rclpy's own handler, or a
        shutdown from another thread): the publish then fails with RCLError or InvalidHandle,
        which is the end of the node, not an error.
        """
        if not self.context.ok():
            return False
        try:
            publisher.publish(data)
        except PUBLISH_ERRORS:
            if self.context.ok():
                raise
            return False
        return True

    def _make_timers(self) -> None:
        """The cycle timer (ROS clock), the diagnostics and guard timers (steady clock)."""
        s = self.processor.settings
        for timer in (self._cycle_timer, self._diag_timer, self._guard_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._cycle_timer = self.create_timer(1.0 / s.cycle_rate, self._on_timer)
        self._diag_timer = self.create_timer(s.diagnostics_period, self._on_diagnostics,
                                             clock=self.steady_clock)
        self._guard_timer = self.create_timer(max(1.0 / s.cycle_rate, GUARD_PERIOD),
                                              self._on_guard, clock=self.steady_clock)
        # a jump back of the ROS clock (or use_sim_time switched): restart at once
        if self._jump_handle is not None:
            self._jump_handle.unregister()
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None,
                          min_backward=Duration(nanoseconds=-round(
                              s.time_jump_back_tolerance * 1e9)),
                          on_clock_change=True),
            post_callback=lambda jump: self._guard_timer.callback())   # (gated as the timer)

    def _on_timer(self) -> None:
        self.driver.timer(TimerEvent.CYCLE, self._now())

    def _on_diagnostics(self) -> None:
        self.driver.timer(TimerEvent.DIAGNOSTICS, self._now())

    def _on_guard(self) -> None:
        """The steady-clock guard: a jump back, a stopped clock, inputs expired."""
        now = self._now()
        out = self.processor.guard(now)
        if out is not None:
            self.driver.sink.cycle(out, now)

    def log_time_jump(self) -> None:
        """Log one line when the processor restarted on a new time base."""
        p = self.processor
        if p.time_jumps != self._time_jumps:
            self._time_jumps = p.time_jumps
            jump = p.clock.jump
            what = jump.describe() if jump is not None else 'time jumped back'
            self.get_logger().warning(
                f'{what}: inputs, filters, observer, fail-soft and scheduler restarted on the '
                'new time base')

    def diagnostics(self, now_ns: int) -> tuple[DiagnosticRecord, ...]:
        """The node's statuses at ``now_ns``: the processor's and the command filter's."""
        return self.processor.diagnostics(now_ns) + self.command_status(now_ns)

    def command_status(self, now_ns: int) -> tuple[DiagnosticRecord, ...]:
        """The command filter's status at ``now_ns`` (none without the filter)."""
        if self._cmd_type is None:
            return ()
        s = self.processor.settings
        return (command_filter_status(
            self.get_name(), s.hardware_id, self.last_command,
            now_ns, s.command_filter_timeout,
            refusal_hold=max(s.command_filter_timeout, s.diagnostics_period)),)

    # -- the command filter -------------------------------------------------------------
    def _make_command_filter(self, settings: Settings, out: QoSProfile) -> None:
        """``cmd_vel_in`` -> ``cmd_vel_out`` of geometry_msgs/Twist or TwistStamped.

        ``cmd_vel_in`` has ``qos.cmd_vel_in.*`` (:func:`command_qos`); ``cmd_vel_out`` has
        the outputs' QoS.
        """
        self._cmd_type = None
        self._cmd_limits: tuple[Settings, CommandLimits] | None = None
        kind = settings.command_filter_type
        if kind == 'none':
            return
        self._cmd_type = message_class(COMMAND_TYPES[kind])
        self.pub_cmd = self.create_publisher(self._cmd_type, 'cmd_vel_out', out)
        self.create_subscription(self._cmd_type, 'cmd_vel_in', self._on_command,
                                 command_qos(settings))

    def _limits(self) -> CommandLimits:
        """The command filter's limits of the current settings (kept until they change)."""
        s = self.processor.settings
        cached = self._cmd_limits
        if cached is None or cached[0] is not s:
            cached = self._cmd_limits = (s, CommandLimits.of(s))
        return cached[1]

    def _on_command(self, msg) -> None:
        """Filter one command and forward it now, in this callback (never from a timer).

        The received message itself goes out: unchanged for a pass-through (bit for bit, the
        header of a TwistStamped included), with angular.z replaced when filtering; a refused
        (non-finite) command is not published at all.
        """
        now = self._now()
        twist = msg.twist if self._cmd_type is not COMMAND_TWIST else msg
        lin, ang = twist.linear, twist.angular
        p = self.processor
        f = filter_command((lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z),
                           self.last_output, p.last_cycle_ns, now, p.settings.timeout_wrench,
                           previous=self.last_command, limits=self._limits())
        self.last_command = f
        if not f.forwarded:
            self.get_logger().error(f'cmd_vel_in: command {f.reason}: not forwarded '
                                    f'({f.refused} refused in all)',
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if f.filtering:
            ang.z = f.angular[2]
        self.send(self.pub_cmd, msg)
        p.on_command(now, f.linear[0], f.angular[2])

    # -- inputs -------------------------------------------------------------------------
    def _on_input(self, port: InputPort, data: bytes) -> None:
        """The CDR bytes of a message of ``port``: decode, feed, publish a cycle if one ran."""
        now = self._now()
        try:
            sample = self.decode(port.msgtype, data)
        except DECODE_ERRORS as err:
            self.get_logger().warning(f'{port.topic}: a message that does not decode as '
                                      f'{port.msgtype} dropped ({err})',
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        p = self.processor
        capped = p.capped
        if self.driver.sample(sample, now) is None and p.capped != capped:
            self.get_logger().warning(
                f'cycle rate cap: {p.capped} wrench cycles skipped in all (wrenches '
                f'received faster than cycle.rate for more than {CATCH_UP} s)',
                throttle_duration_sec=LOG_THROTTLE)

    # -- outputs ------------------------------------------------------------------------
    def log_fault(self, out: CycleOutput) -> None:
        """Log a zero correction's fault as it starts, and the return of valid input."""
        if out.fault and out.fault != self._last_fault:
            self.get_logger().warning(f'zero correction: {out.fault}',
                                      throttle_duration_sec=LOG_THROTTLE)
        elif not out.fault and self._last_fault:
            self.get_logger().info('valid input again: correction active')
        self._last_fault = out.fault

    # -- parameters ---------------------------------------------------------------------
    def _on_set(self, parameters) -> SetParametersResult:
        p = self.processor
        try:
            self._pending = ros_params.validate(parameters, p.params, p.settings)
        except ParameterError as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters) -> None:
        if self._pending is None:
            return
        params, settings = self._pending
        self._pending = None
        old = self.processor.settings
        self.processor.set_params(params=params, settings=settings)
        if (old.cycle_rate, old.diagnostics_period, old.time_jump_back_tolerance) != (
                settings.cycle_rate, settings.diagnostics_period,
                settings.time_jump_back_tolerance):
            self._make_timers()
        self._make_subscriptions(settings, old)
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{q.name}={q.value}' for q in parameters))


def _type_name(msgtype: str) -> str:
    """``geometry_msgs/msg/WrenchStamped`` -> ``geometry_msgs/WrenchStamped``."""
    return msgtype.replace('/msg/', '/')


def interfaces() -> str:
    """The node's subscriptions and publications, from the input and output tables."""
    first = PORTS[0]
    depth = NODE_PARAMETER_SPECS[first.depth_parameter].default
    reliability = NODE_PARAMETER_SPECS[first.reliability_parameter].default
    out_depth = NODE_PARAMETER_SPECS['qos.outputs.depth'].default
    out_reliability = NODE_PARAMETER_SPECS['qos.outputs.reliability'].default
    lines = [f'subscribes (relative; qos.<input>.depth {depth:g}, qos.<input>.reliability '
             f'{reliability}):']
    lines += [f'  {p.topic:<15} {_type_name(p.msgtype):<29} {p.description}' for p in PORTS]
    lines += [f'  {"cmd_vel_in":<15} {"geometry_msgs/Twist[Stamped]":<29} with '
              'command_filter.type twist|twist_stamped (qos.cmd_vel_in.*)',
              f'publishes (qos.outputs.*: {out_reliability}, depth {out_depth:g}):']
    lines += [f'  ~/{row.name:<29} {row.msgtype.rsplit("/", 1)[-1]:<20} {row.description}'
              for row in OUTPUTS.values()]
    lines.append('  (of the two control corrections, only that of the tractor.kind)')
    lines += [f'  {DIAGNOSTICS_TOPIC:<31} {"DiagnosticArray":<20} every diagnostics.period',
              f'  {"cmd_vel_out":<31} {"Twist[Stamped]":<20} cmd_vel_in + the yaw-rate '
              'feed-forward']
    return '\n'.join(lines)


__doc__ = f'{__doc__}\n::\n\n' + '\n'.join(f'    {line}' for line in interfaces().splitlines())

USAGE = f"""usage: slip_node [-h] [--ros-args [--params-file FILE] [-p NAME:=VALUE]
                                  [-r __node:=NAME] [-r __ns:=/NAMESPACE] ...]

The plow slip feed-forward node: hitch wrench and odometry in, slip steering feed-forward out.

{interfaces()}

ROS arguments:
  --params-file FILE     a parameter file, e.g. config/wheeled.yaml or config/tracked.yaml
                         (keyed /** or plow_slip, with ros__parameters); it must give every
                         tractor parameter (tractor.*, wheels.* or track.*, hitch.*, plow.*,
                         wrench_sensor.*): they have no defaults
  -p NAME:=VALUE         override one parameter, e.g. -p cycle.rate:=10.0
  -r __node:=NAME        rename the node; -r __ns:=/NS puts it in a namespace

options:
  -h, --help             show this help and exit

exit codes: 0 stopped (Ctrl-C), 2 bad parameters or parameter file (one line on stderr)"""


def _one_line(err: BaseException) -> str:
    """A one-line message of an rclpy or rcl error (without rcl's source locations)."""
    text = re.sub(r',? at /\S+:\d+', '', str(err))
    return ' '.join(text.split())


@contextlib.contextmanager
def _stderr_kept_back() -> Iterator[list[str]]:
    """Hold back what C code writes on fd 2 (rcl's own log lines); ``[text]`` after exit."""
    out: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):   # no real stderr (embedded): nothing to hold back
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode('utf-8', 'replace'))


def spin_until_shutdown(node: Node, *, poll: float = 0.1) -> None:
    """Spin ``node`` until SIGINT or SIGTERM (or a shutdown of its context), then return.

    rclpy's own signal handler shuts the context down from the handler, possibly while a
    timer callback publishes (RCLError 'publisher's context is invalid'). It is replaced
    here by one that only sets a flag: the loop ends between callbacks and the caller
    destroys the node and shuts down. Before spinning, the objects of the start-up are moved
    out of the garbage collector's reach (``gc.freeze``), so a full collection does not walk
    the model and the message modules while wrenches queue up.
    """
    stop = threading.Event()

    def request_stop(signum, frame) -> None:
        stop.set()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        uninstall_signal_handlers()
        previous = {sig: signal.signal(sig, request_stop)
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    gc.collect()
    gc.freeze()
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=poll)
    except ExternalShutdownException:
        pass
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``slip_node`` (and ``plow-slip node``); returns the exit code."""
    return run_node(SlipNode, 'slip_node', USAGE, args)


def run_node(node_class: type[Node], program: str, usage: str,
             args: list[str] | None = None) -> int:
    """Check the parameter files, start ROS, spin ``node_class`` until shut down.

    The one entry point of ``slip_node`` and ``slip_node_managed``: ``--help`` prints
    ``usage``; a bad parameter file or parameter is one line on stderr naming ``program`` and
    exit 2; Ctrl-C or SIGTERM exit 0.
    """
    argv = list(sys.argv if args is None else args)
    if {'-h', '--help'} & set(ros_params.non_ros_arguments(argv[1:])):
        print(usage)
        return 0
    files = ros_params.params_files(argv)
    try:   # before rcl reads them: the bounded loader, the layout rcl requires
        for path in files:
            check_structure(load_yaml_file(path), path)
    except ConfigFileError as err:
        print(f'{program}: {err}', file=sys.stderr)
        return 2
    try:
        with _stderr_kept_back() as held:
            rclpy.init(args=argv)
    except Exception as err:  # noqa: BLE001 - rclpy's RCLError is private: a file rcl refuses
        print(f'{program}: cannot start ROS: {_one_line(err)}', file=sys.stderr)
        return 2
    sys.stderr.write(''.join(held))
    node = None
    code = 0
    try:
        node = node_class(params_files=files)
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (PlowSlipError, ParameterException) as err:
        print(f'{program}: {_one_line(err)}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
