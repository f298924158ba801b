"""launch/plow_slip.launch.py: its arguments and remaps (static), and a real ``ros2 launch``.

The launch run needs ROS 2's launch (``launch_ros``, ``ros2 launch``), which has no PyPI
wheels for Jazzy: it runs on a real ROS install with the package built by colcon and the
workspace sourced, and is skipped with the reason otherwise. DDS domains 210-214, loopback.
"""
import ast
import importlib.util
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_domain import allocate

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'plow_slip.launch.py'
NODE_SOURCE = ROOT / 'plow_slip_ros' / 'ros' / 'node.py'
DOMAIN = allocate('test_launch')
ARGUMENTS = {'preset', 'namespace', 'use_sim_time', 'wrench_topic', 'odom_topic', 'imu_topic',
             'joint_states_topic'}


def launch_tree():
    """The parsed launch file."""
    return ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))


def declared_arguments(tree):
    """Names given to DeclareLaunchArgument as a string literal, and the remap table's."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'DeclareLaunchArgument' \
                and node.args and isinstance(node.args[0], ast.Constant):
            names.add(node.args[0].value)
    return names | {arg for arg, _ in remap_table(tree)}


def remap_table(tree):
    """(launch argument, node topic) pairs of INPUT_REMAPS."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', '') == 'INPUT_REMAPS'
                                                for t in node.targets):
            return [(row.elts[0].value, row.elts[1].value) for row in node.value.elts]
    return []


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
    remapped = {topic for _, topic in remap_table(launch_tree())}
    inputs = {topic for topic, _ in INPUT_TOPICS.values()}
    assert remapped == inputs | (subscribed_topics() - {'/clock', 'cmd_vel_in'})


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


def ros2_launch():
    """The argv prefix of ``ros2 launch``, or a skip with the reason."""
    if importlib.util.find_spec('launch_ros') is None:
        pytest.skip('launch_ros is not importable (ROS 2 launch has no PyPI wheels for Jazzy; '
                    'runs on a real ROS install)')
    ros2 = shutil.which('ros2')
    if ros2 is None:
        pytest.skip('the ros2 command (ros2cli, ros2launch) is not on PATH')
    if installed_share() is None:
        pytest.skip('plow_slip_ros is not installed on the ament index (colcon build; '
                    'source install/setup.bash)')
    return [ros2, 'launch', 'plow_slip_ros', 'plow_slip.launch.py']


def wait_for(predicate, timeout, what, proc):
    """Poll ``predicate`` until true; fail when ``proc`` exits or after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            pytest.fail(f'ros2 launch exited early ({proc.returncode}):\n{proc.stdout.read()}')
        if predicate():
            return
        time.sleep(0.2)
    pytest.fail(f'timed out waiting for {what}')


def test_launch_starts_the_node_with_namespace_and_remaps():
    argv = ros2_launch() + ['preset:=tracked', 'namespace:=tractor1', 'use_sim_time:=false',
                            'odom_topic:=/gnss/odom', 'wrench_topic:=/implement/wrench']
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    probe = rclpy.create_node('launch_probe', context=context)
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        wait_for(lambda: ('plow_slip', '/tractor1') in probe.get_node_names_and_namespaces(),
                 60.0, 'the node /tractor1/plow_slip', proc)

        def topics():
            return {name for name, _ in probe.get_subscriber_names_and_types_by_node(
                'plow_slip', '/tractor1')}
        wait_for(lambda: {'/gnss/odom', '/implement/wrench', '/tractor1/imu/data',
                          '/tractor1/joint_states'} <= topics(), 30.0, 'the remapped inputs',
                 proc)
        publishers = {name for name, _ in probe.get_publisher_names_and_types_by_node(
            'plow_slip', '/tractor1')}
        assert '/tractor1/plow_slip/curvature_correction' in publishers
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)


def test_launch_with_a_bad_preset_fails_naming_the_file(tmp_path):
    argv = ros2_launch()
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plow_slip:\n  ros__parameters:\n    tractor:\n      mass: -5.0\n')
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(argv + [f'preset:={bad}'], env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    assert 'bad.yaml' in proc.stdout + proc.stderr
