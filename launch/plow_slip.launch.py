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
"""Launch the plow slip node with a parameter preset, a namespace and input remaps.

    ros2 launch plow_slip_ros plow_slip.launch.py preset:=tracked namespace:=tractor1 \
        use_sim_time:=true odom_topic:=/gnss/odom wrench_topic:=/implement/wrench

    ros2 launch plow_slip_ros plow_slip.launch.py command_filter:=twist \
        cmd_vel_in_topic:=/cmd_vel_nav cmd_vel_out_topic:=/cmd_vel_ff

    ros2 launch plow_slip_ros plow_slip.launch.py command_filter:=twist_stamped \
        cmd_vel_in_topic:=/cmd_vel \
        cmd_vel_out_topic:=/ackermann_steering_controller/reference \
        control_joint_right:=front_right_steering_joint \
        control_joint_left:=front_left_steering_joint

``preset`` is a shipped preset (``wheeled``, ``tracked``: share/plow_slip_ros/config) or the
path of a ROS parameter file. The file is checked before the node starts (a bad value stops
the launch with one line naming it) and its node section is passed as parameters, so it
applies under any namespace. The inputs are remapped from the node's relative names
(``hitch/wrench``, ``odom``, ``imu/data``, ``joint_states``); the outputs stay under the node,
``[/<namespace>]/plow_slip/...``. ``command_filter`` (``none``, ``twist``, ``twist_stamped``;
empty: the preset's ``command_filter.type``) turns the command filter on, ``cmd_vel_in_topic``
and ``cmd_vel_out_topic`` remap its two topics (README, "Consumer recipes": Nav2,
ros2_control). ``control_joint_right`` and ``control_joint_left`` (empty: the preset's) set
``control_joints.right/.left``: two front steering joints (wheeled, their Ackermann mean) or
two sprocket joints (crawler, the belt ratio of their velocities). ``managed:=true`` starts
``slip_node_managed`` as a launch_ros LifecycleNode (unconfigured: configure and activate it
with a lifecycle manager or ``~/change_state``). Parameters and topics: README.md and
docs/model.md §12.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'plow_slip_ros'
NODE_NAME = 'plow_slip'
EXECUTABLE = 'slip_node'
MANAGED_EXECUTABLE = 'slip_node_managed'

#: (launch argument, the node's input topic it remaps, description)
INPUT_REMAPS = (
    ('wrench_topic', 'hitch/wrench', 'geometry_msgs/WrenchStamped of the implement on the '
     'tractor'),
    ('odom_topic', 'odom', 'nav_msgs/Odometry: pose in odom, twist in base_link'),
    ('imu_topic', 'imu/data', 'sensor_msgs/Imu (roll, when use_imu_roll)'),
    ('joint_states_topic', 'joint_states', 'sensor_msgs/JointState (steering angle or belt '
     'speed ratio)'),
)
#: (launch argument, the command filter's topic it remaps, description)
COMMAND_REMAPS = (
    ('cmd_vel_in_topic', 'cmd_vel_in', "the tracker's command, into the command filter"),
    ('cmd_vel_out_topic', 'cmd_vel_out', 'the command with the feed-forward added'),
)
COMMAND_FILTER_TYPES = ('none', 'twist', 'twist_stamped')
#: (launch argument, the node parameter it sets when not empty, description)
JOINT_ARGUMENTS = (
    ('control_joint_right', 'control_joints.right', 'the right front steering joint '
     '(wheeled) or right sprocket joint (crawler)'),
    ('control_joint_left', 'control_joints.left', 'the left front steering joint (wheeled) '
     'or left sprocket joint (crawler)'),
)


def preset_parameters(preset: str, overrides: dict | None = None) -> dict:
    """The node's parameters of a preset name or parameter file, checked with ``overrides``.

    Raises:
        plow_slip_ros.errors.PlowSlipError: the file is missing, malformed or has a bad value,
            or an override is bad (e.g. only one of the two control joints).
    """
    from plow_slip_ros.formats.params_file import preset_path, read_parameter_file
    from plow_slip_ros.pipeline.config import load_node_config
    path = preset_path(preset)
    load_node_config(path, overrides)   # every value checked against the parameter tables
    return read_parameter_file(path)


def _node(context, *args, **kwargs):
    preset = LaunchConfiguration('preset').perform(context)
    remaps = [(topic, LaunchConfiguration(arg))
              for arg, topic, _ in INPUT_REMAPS + COMMAND_REMAPS]
    overrides = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                value_type=bool)}
    chosen = {}
    command_filter = LaunchConfiguration('command_filter').perform(context)
    if command_filter:
        chosen['command_filter.type'] = command_filter
    for arg, parameter, _ in JOINT_ARGUMENTS:
        joint = LaunchConfiguration(arg).perform(context)
        if joint:
            chosen[parameter] = joint
    preset_values = preset_parameters(preset, chosen)
    overrides.update(chosen)
    managed = LaunchConfiguration('managed').perform(context) == 'true'
    action, executable = (LifecycleNode, MANAGED_EXECUTABLE) if managed else (Node, EXECUTABLE)
    return [action(
        package=PACKAGE, executable=executable, name=NODE_NAME,
        namespace=LaunchConfiguration('namespace'),
        parameters=[preset_values, overrides],
        remappings=remaps, output='screen', emulate_tty=True)]


def generate_launch_description() -> LaunchDescription:
    """Arguments preset, namespace, use_sim_time, managed, command_filter, remaps, joints."""
    args = [
        DeclareLaunchArgument('preset', default_value='wheeled',
                              description='wheeled, tracked or the path of a parameter file'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node (outputs under '
                                          '<namespace>/plow_slip/)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              choices=['true', 'false'],
                              description='follow /clock (bag replay with plow-slip play '
                                          '--clock)'),
        DeclareLaunchArgument('managed', default_value='false', choices=['true', 'false'],
                              description='the managed (lifecycle) node slip_node_managed: '
                                          'it starts unconfigured, forwarding commands only'),
        DeclareLaunchArgument('command_filter', default_value='',
                              choices=['', *COMMAND_FILTER_TYPES],
                              description='command_filter.type: none, twist or twist_stamped '
                                          "(empty: the preset's)"),
    ]
    args += [DeclareLaunchArgument(arg, default_value=topic, description=f'{topic}: {text}')
             for arg, topic, text in INPUT_REMAPS + COMMAND_REMAPS]
    args += [DeclareLaunchArgument(arg, default_value='', description=f'{parameter}: {text} '
                                   "(empty: the preset's)")
             for arg, parameter, text in JOINT_ARGUMENTS]
    return LaunchDescription([*args, OpaqueFunction(function=_node)])
