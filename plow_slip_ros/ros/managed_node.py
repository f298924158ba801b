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
"""``slip_node_managed``: the slip node as a ROS 2 managed (lifecycle) node.

:class:`ManagedSlipNode` is :class:`~plow_slip_ros.ros.node.SlipNode` with rclpy's lifecycle
state machine (``rclpy.lifecycle.LifecycleNodeMixin``: the ``~/change_state``,
``~/get_state``, ``~/get_available_states`` and ``~/get_available_transitions`` services and
``~/transition_event``), for Nav2's lifecycle manager or a launch file's lifecycle events.

- **unconfigured, inactive, finalized**: the input subscriptions and the node's timers are
  gated shut, so no cycle runs and nothing is published, neither the per-cycle outputs nor
  ``/diagnostics``; the command filter forwards every ``cmd_vel_in`` message unchanged, the
  very message, to ``cmd_vel_out`` (a node that rewrites the command must never cut it),
  except a non-finite one, which is refused as the filter refuses it.
- **configure**: the processor is built afresh from the node's current parameters (all state,
  the adaptation included, starts over); **cleanup** does the same and returns to unconfigured.
- **active**: the node works exactly as ``slip_node`` does.
- **deactivate**: back to the gated state; the last cycle's output is forgotten, so the filter
  never adds a correction computed before the pause.

A transition the current state does not have is refused (success = False; rclpy 7 would
raise out of the service). The parameters are checked at start-up as ``slip_node`` checks
them (a bad file, an unknown or invalid value: one line on stderr, exit 2), so a configure
cannot fail on them later.

How it sits on SlipNode: it overrides rclpy's public ``create_subscription``,
``create_publisher`` and ``create_timer`` of the node, which SlipNode calls for its inputs
(the topics of :data:`~plow_slip_ros.pipeline.outputs.INPUT_TOPICS`), ``cmd_vel_in`` /
``cmd_vel_out`` and its timers, and wraps the callbacks in the gate; it replaces SlipNode's
public ``processor`` and clears ``last_output`` / ``last_command``.

Run: ``slip_node_managed --ros-args --params-file config/wheeled.yaml``, then
``configure`` and ``activate`` through ``~/change_state`` (lifecycle_msgs/srv/ChangeState).
"""
from __future__ import annotations

import sys
from typing import Any, Callable, Sequence

from lifecycle_msgs.srv import ChangeState
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from plow_slip_ros.pipeline.command_filter import finite_command
from plow_slip_ros.pipeline.ports import PORTS
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.sinks import Driver
from plow_slip_ros.ros import parameters as ros_params
from plow_slip_ros.ros.node import (
    LOG_THROTTLE, PublisherSink, SlipNode, command_fields, run_node)

#: The relative topics whose subscriptions are gated (the node's inputs).
GATED_INPUTS = frozenset(port.topic for port in PORTS)
COMMAND_IN, COMMAND_OUT = 'cmd_vel_in', 'cmd_vel_out'


def _refusing_unknown_transitions(callback: Callable) -> Callable:
    """``~/change_state`` that answers success = False to a transition the state lacks.

    rclpy 7 (Jazzy) raises RCLError out of the service callback for a transition id that the
    current state does not have (activate while unconfigured, say), which would end the spin;
    the state machine is untouched then, so the request is simply refused.
    """
    def change_state(request: Any, response: Any) -> Any:
        try:
            return callback(request, response)
        except rclpy_implementation.RCLError:
            response.success = False
            return response
    return change_state


class ManagedSlipNode(LifecycleNodeMixin, SlipNode):
    """The slip node with a lifecycle: outputs only while active (see the module docstring)."""

    def __init__(self, params_files: Sequence[str] = (), **kwargs: Any) -> None:
        """Build the SlipNode (unconfigured: gated), then the lifecycle state machine.

        Args:
            params_files: as for :class:`~plow_slip_ros.ros.node.SlipNode`.
            **kwargs: passed to :class:`rclpy.node.Node`.

        Raises:
            ConfigFileError: a parameter file is malformed or holds an invalid parameter.
            ParameterError: a value is invalid or a tractor parameter was not given.
        """
        self.active = False
        self._command_out = None
        SlipNode.__init__(self, params_files=params_files, **kwargs)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        for service in self.services:
            if service.srv_type is ChangeState:
                service.callback = _refusing_unknown_transitions(service.callback)

    # -- the gate, around the entities SlipNode creates ---------------------------------------
    def create_subscription(self, msg_type, topic: str, callback: Callable, *args, **kwargs):
        """Node.create_subscription; inputs run only while active, commands always pass."""
        if topic in GATED_INPUTS:
            callback = self._gated(callback)
        elif topic == COMMAND_IN:
            callback = self._command_gate(callback)
        return super().create_subscription(msg_type, topic, callback, *args, **kwargs)

    def create_publisher(self, msg_type, topic: str, *args, **kwargs):
        """Node.create_publisher; remembers ``cmd_vel_out`` for the pass-through."""
        publisher = super().create_publisher(msg_type, topic, *args, **kwargs)
        if topic == COMMAND_OUT:
            self._command_out = publisher
        return publisher

    def create_timer(self, timer_period_sec: float, callback: Callable, *args, **kwargs):
        """Node.create_timer; the node's timers (cycle, diagnostics) fire only while active."""
        return super().create_timer(timer_period_sec, self._gated(callback), *args, **kwargs)

    def _gated(self, callback: Callable) -> Callable:
        def gated(*args: Any) -> None:
            if self.active:
                callback(*args)
        return gated

    def _command_gate(self, callback: Callable) -> Callable:
        def command(msg: Any) -> None:
            if self.active:
                callback(msg)
            elif self._command_out is not None and self.context.ok():
                if finite_command(*command_fields(msg)):
                    self._command_out.publish(msg)      # unchanged, the very message
                else:                                   # never forwarded (the filter's rule)
                    self.get_logger().error('cmd_vel_in: a non-finite command refused: not '
                                            'forwarded', throttle_duration_sec=LOG_THROTTLE)
        return command

    def _reset(self) -> None:
        """A fresh processor from the current parameters; the last outputs forgotten."""
        params, settings = ros_params.read(self)
        self.processor = SlipProcessor(params, settings, name=self.get_name())
        self.driver = Driver(self.processor, PublisherSink(self))
        self.last_output = None
        self.last_command = None

    # -- transitions ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Unconfigured -> inactive: the processor built afresh from the parameters."""
        self._reset()
        self.get_logger().info('configured (inactive: commands pass unchanged)')
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Inactive -> active: inputs, cycles, outputs and the command filter run."""
        self.active = True
        self.get_logger().info('active')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Active -> inactive: gated again, the last cycle forgotten."""
        self.active = False
        self.last_output = None
        self.get_logger().info('inactive: commands pass unchanged')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Inactive -> unconfigured: the processor's state dropped."""
        self._reset()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Any state -> finalized: gated for good."""
        self.active = False
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """An error in a transition: gated, back to unconfigured."""
        self.active = False
        self.last_output = None
        return TransitionCallbackReturn.SUCCESS


USAGE = """usage: slip_node_managed [-h] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]

The plow slip node as a managed (lifecycle) node: the same topics and parameters as slip_node
(slip_node --help). It starts unconfigured; configure and activate it through ~/change_state
(lifecycle_msgs/srv/ChangeState), e.g. with Nav2's lifecycle manager. Until it is active it
publishes nothing but cmd_vel_out, the cmd_vel_in commands forwarded unchanged.

exit codes: 0 stopped (Ctrl-C), 2 bad parameters or parameter file (one line on stderr)"""


def main(args: list[str] | None = None) -> int:
    """Entry point of ``slip_node_managed``; returns the exit code."""
    return run_node(ManagedSlipNode, 'slip_node_managed', USAGE, args)


if __name__ == '__main__':
    sys.exit(main())
