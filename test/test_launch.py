"""launch/plow_slip.launch.py: its arguments and remaps (static), and real launches.

The launch runs go through ``launch.LaunchService`` (test/launch_run.py, what ``ros2 launch``
does) in a subprocess, with the real launch and launch_ros: a ROS install's, or the Jazzy
sources of third_party/ that scripts/setup_venv.sh installs into the venv. The package is found
on the ament index: a colcon install space when it is sourced, else a prefix made here whose
``lib/plow_slip_ros`` holds the venv's console scripts. A probe node checks the node's name,
namespace, parameters (its get_parameters service) and remapped topics over DDS, loopback, on
a domain from test/ros_domain.py.
"""
import ast
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from install_space import executable
from ros_domain import allocate

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'plow_slip.launch.py'
NODE_SOURCE = ROOT / 'plow_slip_ros' / 'ros' / 'node.py'
DOMAIN = allocate('test_launch')
RUNNER = Path(__file__).resolve().parent / 'launch_run.py'
ARGUMENTS = {'preset', 'namespace', 'use_sim_time', 'managed', 'command_filter', 'wrench_topic',
             'odom_topic', 'imu_topic', 'joint_states_topic', 'cmd_vel_in_topic',
             'cmd_vel_out_topic', 'control_joint_right', 'control_joint_left'}


def launch_tree():
    """The parsed launch file."""
    return ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))


def declared_arguments(tree):
    """Names given to DeclareLaunchArgument as a string literal, and the tables' arguments."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'DeclareLaunchArgument' \
                and node.args and isinstance(node.args[0], ast.Constant):
            names.add(node.args[0].value)
    return names | {arg for arg, _ in remap_table(tree) + remap_table(tree, 'JOINT_ARGUMENTS')}


def remap_table(tree, table=None):
    """(launch argument, node topic) pairs of INPUT_REMAPS and COMMAND_REMAPS (or ``table``'s)."""
    names = {table} if table else {'INPUT_REMAPS', 'COMMAND_REMAPS'}
    pairs = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', '') in names
                                                for t in node.targets):
            pairs += [(row.elts[0].value, row.elts[1].value) for row in node.value.elts]
    return pairs


def subscribed_topics():
    """Topic names (string literals) of the node's create_subscription calls."""
    topics = set()
    for node in ast.walk(ast.parse(NODE_SOURCE.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'create_subscription' \
                and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant):
            topics.add(node.args[1].value)
    return topics


def test_launch_file_declares_the_arguments():
    tree = launch_tree()
    assert declared_arguments(tree) == ARGUMENTS
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)


def test_every_input_topic_of_the_node_has_a_remap_argument():
    """The launch file remaps the node's inputs (the table) and its other subscriptions."""
    from plow_slip_ros.pipeline.outputs import INPUT_TOPICS
    remapped = {topic for _, topic in remap_table(launch_tree(), 'INPUT_REMAPS')}
    inputs = {topic for topic, _ in INPUT_TOPICS.values()}
    assert remapped == inputs | (subscribed_topics() - {'/clock', 'cmd_vel_in'})
    assert {topic for _, topic in remap_table(launch_tree(), 'COMMAND_REMAPS')} == {
        'cmd_vel_in', 'cmd_vel_out'}


def test_setup_installs_the_launch_file():
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    pairs = [(ast.unparse(t.elts[0]), ast.unparse(t.elts[1])) for t in ast.walk(tree)
             if isinstance(t, ast.Tuple) and len(t.elts) == 2
             and 'launch' in ast.unparse(t.elts[0])]
    assert pairs == [("'share/' + PACKAGE + '/launch'", "glob('launch/*.launch.py')")]


def installed_share():
    """share/plow_slip_ros of the package on the ament index, or None."""
    if importlib.util.find_spec('ament_index_python') is None \
            or not os.environ.get('AMENT_PREFIX_PATH'):
        return None
    from ament_index_python.packages import (get_package_share_directory,
                                             PackageNotFoundError)
    try:
        return Path(get_package_share_directory('plow_slip_ros'))
    except PackageNotFoundError:
        return None


def test_installed_share_has_the_launch_file_and_docs():
    share = installed_share()
    if share is None:
        pytest.skip('plow_slip_ros is not on the ament index (not built by colcon / sourced)')
    for rel in ('launch/plow_slip.launch.py', 'config/wheeled.yaml', 'config/tracked.yaml',
                'docs/model.md', 'docs/foxglove_layout.json', 'package.xml'):
        assert (share / rel).is_file(), rel


def launch_is_importable() -> bool:
    """True when the real launch and launch_ros import (not the repository's launch/ folder)."""
    try:
        from launch import LaunchService  # noqa: F401
        from launch_ros.actions import Node  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope='module')
def launch_env(tmp_path_factory):
    """The environment of a launch: the package on the ament index, the test's DDS domain.

    A sourced colcon install of the package is used as it is; otherwise a prefix is made with
    the ament index marker, ``share/plow_slip_ros/{config,launch}`` and the venv's console
    scripts in ``lib/plow_slip_ros`` (where launch_ros looks for executables).
    """
    if not launch_is_importable():
        pytest.skip('launch / launch_ros are not importable: scripts/setup_venv.sh installs '
                    'them from third_party/ (or source a ROS 2 Jazzy install)')
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    if installed_share() is None:
        prefix = tmp_path_factory.mktemp('ament_prefix')
        index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
        index.mkdir(parents=True)
        (index / 'plow_slip_ros').write_text('')
        share = prefix / 'share' / 'plow_slip_ros'
        share.mkdir()
        for folder in ('config', 'launch'):
            (share / folder).symlink_to(ROOT / folder)
        lib = prefix / 'lib' / 'plow_slip_ros'
        lib.mkdir(parents=True)
        for script in ('slip_node', 'slip_node_managed'):
            if executable(script).is_file():
                (lib / script).symlink_to(executable(script))
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(
            p for p in (str(prefix), os.environ.get('AMENT_PREFIX_PATH', '')) if p)
    return env


def start_launch(env, *arguments):
    """``ros2 launch`` of the launch file with ``arguments``, as a subprocess."""
    return subprocess.Popen([sys.executable, str(RUNNER), str(LAUNCH_FILE), *arguments],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def stop(proc):
    """SIGINT the launch (it stops its node) and wait; its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stdout.read()


def wait_for(predicate, timeout, what, proc):
    """Poll ``predicate`` until true; fail when ``proc`` exits or after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            pytest.fail(f'the launch exited early ({proc.returncode}):\n{proc.stdout.read()}')
        if predicate():
            return
        time.sleep(0.2)
    pytest.fail(f'timed out waiting for {what}:\n{stop(proc)}')


@pytest.fixture
def probe():
    """A probe node on the test's domain, in its own context."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = rclpy.create_node('launch_probe', context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def get_parameters(probe, node, names):
    """{name: value} of ``names`` from the node's ``get_parameters`` service."""
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    client = probe.create_client(GetParameters, f'{node}/get_parameters')
    try:
        assert client.wait_for_service(timeout_sec=30.0), f'{node}/get_parameters'
        future = client.call_async(GetParameters.Request(names=list(names)))
        executor = SingleThreadedExecutor(context=probe.context)
        executor.add_node(probe)
        rclpy.spin_until_future_complete(probe, future, executor=executor, timeout_sec=30.0)
        executor.remove_node(probe)
        assert future.done(), 'get_parameters did not answer'
        return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}
    finally:
        probe.destroy_client(client)


def endpoints(probe, name, namespace):
    """({subscribed topic: types}, {published topic: types}) of a node."""
    subs = dict(probe.get_subscriber_names_and_types_by_node(name, namespace))
    pubs = dict(probe.get_publisher_names_and_types_by_node(name, namespace))
    return subs, pubs


def test_launch_runs_the_node_with_namespace_parameters_and_remaps(launch_env, probe):
    from plow_slip_ros.formats.params_file import preset_path, read_parameter_file
    proc = start_launch(launch_env, 'preset:=tracked', 'namespace:=tractor1',
                        'use_sim_time:=false', 'odom_topic:=/gnss/odom',
                        'wrench_topic:=/implement/wrench', 'command_filter:=twist_stamped',
                        'cmd_vel_in_topic:=/cmd_vel_nav', 'cmd_vel_out_topic:=/cmd_vel_ff')
    try:
        wait_for(lambda: ('plow_slip', '/tractor1') in probe.get_node_names_and_namespaces(),
                 60.0, 'the node /tractor1/plow_slip', proc)
        wanted_subs = {'/gnss/odom', '/implement/wrench', '/tractor1/imu/data',
                       '/tractor1/joint_states', '/cmd_vel_nav'}
        wanted_pubs = {'/tractor1/plow_slip/curvature_correction', '/cmd_vel_ff',
                       '/tractor1/plow_slip/steering_correction'}
        wait_for(lambda: wanted_subs <= set(endpoints(probe, 'plow_slip', '/tractor1')[0])
                 and wanted_pubs <= set(endpoints(probe, 'plow_slip', '/tractor1')[1]),
                 30.0, 'the remapped topics', proc)
        subs, pubs = endpoints(probe, 'plow_slip', '/tractor1')
        assert subs['/cmd_vel_nav'] == ['geometry_msgs/msg/TwistStamped']
        assert pubs['/cmd_vel_ff'] == ['geometry_msgs/msg/TwistStamped']
        assert subs['/implement/wrench'] == ['geometry_msgs/msg/WrenchStamped']
        assert not {'/odom', '/hitch/wrench', '/tractor1/odom', '/cmd_vel_in'} & set(subs)
        preset = read_parameter_file(preset_path('tracked'))
        names = ['tractor.kind', 'tractor.mass', 'track.length', 'command_filter.type',
                 'use_sim_time']
        values = get_parameters(probe, '/tractor1/plow_slip', names)
        assert values == {'tractor.kind': 'tracked', 'tractor.mass': preset['tractor.mass'],
                          'track.length': preset['track.length'],
                          'command_filter.type': 'twist_stamped', 'use_sim_time': False}
    finally:
        output = stop(proc)
    assert proc.returncode == 0, output


def test_launch_defaults_wheeled_without_namespace_or_filter(launch_env, probe):
    proc = start_launch(launch_env)
    try:
        wait_for(lambda: ('plow_slip', '/') in probe.get_node_names_and_namespaces(),
                 60.0, 'the node /plow_slip', proc)
        values = get_parameters(probe, '/plow_slip', ['tractor.kind', 'command_filter.type',
                                                      'control_joints.right',
                                                      'control_joints.left'])
        assert values == {'tractor.kind': 'wheeled', 'command_filter.type': 'none',
                          'control_joints.right': '', 'control_joints.left': ''}
        subs, _ = endpoints(probe, 'plow_slip', '/')
        assert '/cmd_vel_in' not in subs and '/cmd_vel_nav' not in subs
    finally:
        output = stop(proc)
    assert proc.returncode == 0, output


def test_launch_the_ros2_control_recipe(launch_env, probe):
    """README's ros2_control recipe: TwistStamped to the controller's reference, two joints."""
    proc = start_launch(launch_env, 'namespace:=rc', 'command_filter:=twist_stamped',
                        'cmd_vel_in_topic:=/cmd_vel',
                        'cmd_vel_out_topic:=/ackermann_steering_controller/reference',
                        'joint_states_topic:=/joint_states',
                        'control_joint_right:=front_right_steering_joint',
                        'control_joint_left:=front_left_steering_joint')
    reference = '/ackermann_steering_controller/reference'
    try:
        wait_for(lambda: ('plow_slip', '/rc') in probe.get_node_names_and_namespaces(),
                 60.0, 'the node /rc/plow_slip', proc)
        wait_for(lambda: {'/cmd_vel', '/joint_states'} <= set(endpoints(probe, 'plow_slip',
                                                                        '/rc')[0])
                 and reference in endpoints(probe, 'plow_slip', '/rc')[1],
                 30.0, 'the remapped topics', proc)
        subs, pubs = endpoints(probe, 'plow_slip', '/rc')
        assert subs['/cmd_vel'] == ['geometry_msgs/msg/TwistStamped']
        assert pubs[reference] == ['geometry_msgs/msg/TwistStamped']
        assert subs['/joint_states'] == ['sensor_msgs/msg/JointState']
        values = get_parameters(probe, '/rc/plow_slip', ['control_joints.right',
                                                         'control_joints.left',
                                                         'steering_joint'])
        assert values == {'control_joints.right': 'front_right_steering_joint',
                          'control_joints.left': 'front_left_steering_joint',
                          'steering_joint': 'front_steering_joint'}
    finally:
        output = stop(proc)
    assert proc.returncode == 0, output


def test_launch_with_a_bad_preset_fails_naming_the_file(launch_env, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plow_slip:\n  ros__parameters:\n    tractor:\n      mass: -5.0\n')
    proc = subprocess.run([sys.executable, str(RUNNER), str(LAUNCH_FILE), f'preset:={bad}'],
                          env=launch_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert 'bad.yaml' in proc.stdout + proc.stderr
    assert 'cannot import' not in proc.stdout + proc.stderr


def test_launch_refuses_one_control_joint_naming_the_other(launch_env):
    proc = subprocess.run([sys.executable, str(RUNNER), str(LAUNCH_FILE),
                           'control_joint_right:=front_right_steering_joint'], env=launch_env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert 'control_joints.left' in proc.stdout + proc.stderr
    assert 'Traceback' not in proc.stdout + proc.stderr


def test_launch_refuses_an_unknown_command_filter_type(launch_env):
    proc = subprocess.run([sys.executable, str(RUNNER), str(LAUNCH_FILE),
                           'command_filter:=ackermann'], env=launch_env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode != 0
    assert 'ackermann' in proc.stdout + proc.stderr


def test_launch_managed_starts_the_lifecycle_node_unconfigured(launch_env, probe):
    import rclpy
    from lifecycle_msgs.srv import GetState
    from rclpy.executors import SingleThreadedExecutor
    proc = start_launch(launch_env, 'managed:=true', 'namespace:=m1',
                        'command_filter:=twist')
    client = probe.create_client(GetState, '/m1/plow_slip/get_state')
    try:
        wait_for(lambda: ('plow_slip', '/m1') in probe.get_node_names_and_namespaces(),
                 60.0, 'the node /m1/plow_slip', proc)
        wait_for(client.service_is_ready, 30.0, 'its get_state service', proc)
        future = client.call_async(GetState.Request())
        executor = SingleThreadedExecutor(context=probe.context)
        executor.add_node(probe)
        rclpy.spin_until_future_complete(probe, future, executor=executor, timeout_sec=30.0)
        executor.remove_node(probe)
        assert future.result().current_state.label == 'unconfigured'
        values = get_parameters(probe, '/m1/plow_slip', ['tractor.kind', 'command_filter.type'])
        assert values == {'tractor.kind': 'wheeled', 'command_filter.type': 'twist'}
    finally:
        probe.destroy_client(client)
        output = stop(proc)
    assert proc.returncode == 0, output
