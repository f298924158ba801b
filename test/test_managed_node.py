"""The managed (lifecycle) slip node over real DDS: its transitions through lifecycle_msgs.

A probe node drives ``ManagedSlipNode`` (renamed ``managed_slip``, command filter ``twist``)
through configure, activate, deactivate, cleanup, activate again and shutdown by calling its
``~/change_state`` service and reading ``~/get_state``, while it publishes a valid wrench and
odometry at ~50 Hz and a stand-in tracker's Twist on ``cmd_vel_in`` (the rig of
test/dds_probe.py; every phase counts its commands and waits on conditions, and what the
node published before a transition is delivered before the next phase is observed). While
the node is not active, every finite command comes back on ``cmd_vel_out`` unchanged, field
for field (a non-finite one is refused), and nothing else of the node is heard (no per-cycle
output of the outputs table, no /diagnostics status of the node); while active, the outputs
flow and the commands carry the feed-forward. Plus the executable's --help and its exit code
on a bad parameter file.
"""
import math
import os
import subprocess

import pytest

from dds_probe import ProbeRig, as_tuple, slip_parameters
from install_space import executable
from ros_domain import allocate

from diagnostic_msgs.msg import DiagnosticArray  # noqa: I100
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

from plow_slip_ros.pipeline.outputs import OUTPUTS
from plow_slip_ros.ros.managed_node import ManagedSlipNode
from plow_slip_ros.ros.player import import_message_type

DOMAIN = allocate('test_managed_node')
NAME = 'managed_slip'
COMMANDS = 30        # tracker commands per observed state (counted, not timed)


class Rig(ProbeRig):
    """The managed node and a probe (sensors, tracker, lifecycle client) on one executor."""

    def __init__(self):
        params = slip_parameters({
            'command_filter.type': 'twist', 'diagnostics.period': 0.2,
            'timeout.wrench': 1.0, 'timeout.odom': 2.0, 'cycle.rate': 50.0,
            'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
            'visualization.rate': 10.0, 'adaptation.enabled': False})
        super().__init__(DOMAIN, lambda context: ManagedSlipNode(
            context=context, parameter_overrides=params,
            cli_args=['--ros-args', '-r', f'__node:={NAME}']), probe_name='lifecycle_probe')
        self.heard: dict[str, list] = {
            name: self.listen(import_message_type(row.msgtype), f'/{NAME}/{name}')
            for name, row in OUTPUTS.items()}
        self.diagnostics = self.listen(DiagnosticArray, '/diagnostics')
        self.change = self.probe.create_client(ChangeState, f'/{NAME}/change_state')
        self.get = self.probe.create_client(GetState, f'/{NAME}/get_state')
        self.wait_connected('/cmd_vel_out', f'/{NAME}/curvature_correction', '/diagnostics',
                            *(f'/{NAME}/{name}' for name in OUTPUTS))
        self.spin_until(lambda: self.change.service_is_ready() and
                        self.get.service_is_ready(), what='the lifecycle services')

    def call(self, client, request):
        future = client.call_async(request)
        self.spin_until(future.done, what='a service response')
        return future.result()

    def transition(self, transition_id):
        """Request a transition; True when the node accepted it."""
        return self.call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success

    def state(self):
        return self.call(self.get, GetState.Request()).current_state.label

    def lists(self):
        return (self.out, self.diagnostics, *self.heard.values())

    def clear(self):
        """Deliver what the node published before (acknowledged, taken), then forget it."""
        self.drain([*self.node.outputs.values(), self.node.pub_diag, self.node.pub_cmd],
                   self.lists())
        for heard in self.lists():
            heard.clear()
        self.sent.clear()

    def traffic(self, until=lambda: True):
        """Sensors at ~50 Hz and tracker commands at ~20 Hz: COMMANDS of them and until
        ``until()``; then everything delivered."""
        self.spin_until(lambda: len(self.sent) >= COMMANDS and until(), sensors=True,
                        commands=True, what='the traffic of a state')
        self.drain([*self.node.outputs.values(), self.node.pub_diag, self.node.pub_cmd],
                   self.lists())

    def node_statuses(self):
        return [s for msg in self.diagnostics for s in msg.status
                if s.name.startswith(f'{NAME}:')]

    def outputs_heard(self):
        return {name for name, heard in self.heard.items() if heard}


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


WORKING = {'steering_correction', 'curvature_correction', 'slip_state', 'correction_status'}


def assert_passive(rig):
    """Nothing but the commands, unchanged and in order."""
    rig.clear()
    rig.traffic()
    assert len(rig.sent) >= COMMANDS
    assert [as_tuple(t) for t in rig.out] == [as_tuple(t) for t in rig.sent]
    assert rig.outputs_heard() == set()
    assert rig.node_statuses() == []


def assert_working(rig):
    """The outputs flow, diagnostics too, and the commands carry the feed-forward."""
    rig.clear()
    rig.traffic(lambda: WORKING <= rig.outputs_heard() and rig.node_statuses() != [] and any(
        o.angular.z != s.angular.z for o, s in zip(rig.out, rig.sent)))
    assert WORKING <= rig.outputs_heard()
    assert rig.node_statuses()
    assert len(rig.out) == len(rig.sent)
    changed = [o for o, s in zip(rig.out, rig.sent) if o.angular.z != s.angular.z]
    assert changed, 'no command carried the feed-forward'
    assert all(o.linear.x == s.linear.x and o.linear.y == s.linear.y
               for o, s in zip(rig.out, rig.sent))


def test_unconfigured_it_only_forwards_commands(rig):
    assert rig.state() == 'unconfigured'
    assert not rig.node.active
    assert_passive(rig)


def test_inactive_a_non_finite_command_is_refused_too(rig):
    assert not rig.node.active
    rig.clear()
    rig.send_command(2.0, math.nan)
    rig.send_command(math.inf, 0.0)
    rig.send_command(2.0, 0.01)
    rig.drain([rig.node.pub_cmd], rig.lists())
    assert [as_tuple(t) for t in rig.out] == [as_tuple(rig.sent[2])]


def test_activate_before_configure_is_refused(rig):
    assert not rig.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == 'unconfigured'


def test_configured_it_is_inactive_and_still_only_forwards(rig):
    before = rig.node.processor
    assert rig.transition(Transition.TRANSITION_CONFIGURE)
    assert rig.state() == 'inactive'
    assert rig.node.processor is not before          # built afresh from the parameters
    assert_passive(rig)


def test_active_it_works_as_slip_node(rig):
    assert rig.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == 'active'
    assert_working(rig)


def test_deactivated_it_forwards_again_and_forgets_the_last_cycle(rig):
    assert rig.transition(Transition.TRANSITION_DEACTIVATE)
    assert rig.state() == 'inactive'
    assert rig.node.last_output is None
    assert_passive(rig)


def test_cleanup_then_configure_and_activate_again(rig):
    before = rig.node.processor
    assert rig.transition(Transition.TRANSITION_CLEANUP)
    assert rig.state() == 'unconfigured'
    assert rig.node.processor is not before and rig.node.last_output is None
    assert_passive(rig)
    assert rig.transition(Transition.TRANSITION_CONFIGURE)
    assert rig.transition(Transition.TRANSITION_ACTIVATE)
    assert_working(rig)


def test_shutdown_finalizes_and_forwards(rig):
    assert rig.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert rig.state() == 'finalized'
    assert rig.call(rig.get, GetState.Request()).current_state.id == State.PRIMARY_STATE_FINALIZED
    assert_passive(rig)


def test_the_executable_helps_and_refuses_a_bad_file(tmp_path):
    exe = executable('slip_node_managed')
    if not exe.is_file():
        pytest.skip('slip_node_managed is not installed (pip install -e . again)')
    done = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and 'change_state' in done.stdout
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plow_slip:\n  ros__parameters:\n    tractor: [1, 2\n')
    done = subprocess.run([str(exe), '--ros-args', '--params-file', str(bad)],
                          capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)))
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and 'bad.yaml' in done.stderr
    assert 'Traceback' not in done.stderr
