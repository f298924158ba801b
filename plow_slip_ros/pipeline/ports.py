"""THE input table of the node: one row per input, read by every part that touches an input.

:data:`PORTS` has one :class:`InputPort` per input, in the order of the diagnostics: its name,
its topic (relative to the node's namespace; a bag holds it under ``/``), its message type, the
frozen sample it decodes to, whether a fault of it zeroes the correction, and the node
parameters named after it (``timeout.<name>``, ``qos.<name>.depth``, ``qos.<name>.reliability``,
``input.<name>.expected_rate``). The processor keeps one stream per row, the settings table
declares the parameters of each row, the node subscribes to each row's topic, the replay and
the batch read each row's topic from a bag, and the launch file remaps them. Each input topic
is spelled here only (the simulator keeps its own table, pinned against this one by a test).

Decoding is :mod:`plow_slip_ros.pipeline.decoders` (one decoder per message type).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from plow_slip_ros.pipeline.inputs import ImuSample, JointStateSample, OdomSample, WrenchSample

WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
IMU_TYPE = 'sensor_msgs/msg/Imu'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'

Sample = WrenchSample | OdomSample | ImuSample | JointStateSample


@dataclass(frozen=True)
class InputPort:
    """One input of the node.

    Attributes:
        name: the input's name, the key of its stream and of its parameters.
        topic: the topic relative to the node's namespace (``/<topic>`` in a bag).
        msgtype: the ROS message type (``pkg/msg/Name``).
        sample: the frozen sample class a message of it decodes to.
        description: what the node takes from it (``slip_node --help``).
        required: a fault of it (missing, stale, rejected) zeroes the correction.
        required_by: the bool node parameter that makes it required in the diagnostics
            (``None``: only ``required`` decides).
    """

    name: str
    topic: str
    msgtype: str
    sample: type
    description: str
    required: bool = False
    required_by: str | None = None

    @property
    def bag_topic(self) -> str:
        """The topic under ``/``, as a bag (and the simulator) records it."""
        return f'/{self.topic}'

    @property
    def timeout_parameter(self) -> str:
        """The node parameter of its time-out [s]."""
        return f'timeout.{self.name}'

    @property
    def depth_parameter(self) -> str:
        """The node parameter of its subscription's history depth."""
        return f'qos.{self.name}.depth'

    @property
    def reliability_parameter(self) -> str:
        """The node parameter of its subscription's reliability."""
        return f'qos.{self.name}.reliability'

    @property
    def expected_rate_parameter(self) -> str:
        """The node parameter of its expected rate [Hz] (0: not monitored)."""
        return f'input.{self.name}.expected_rate'

    @property
    def parameters(self) -> tuple[str, ...]:
        """Every node parameter named after this input."""
        return (self.timeout_parameter, self.depth_parameter, self.reliability_parameter,
                self.expected_rate_parameter)

    def is_required(self, settings: Any) -> bool:
        """Required in the diagnostics under ``settings`` (``required`` or ``required_by``)."""
        return self.required or (self.required_by is not None and
                                 bool(settings.get(self.required_by)))


WRENCH = InputPort('wrench', 'hitch/wrench', WRENCH_TYPE, WrenchSample,
                   'hitch load (its frame: frames.hitch)', required=True)
ODOM = InputPort('odom', 'odom', ODOMETRY_TYPE, OdomSample, 'speed, yaw rate and pose',
                 required=True)
IMU = InputPort('imu', 'imu/data', IMU_TYPE, ImuSample, 'roll (with use_imu_roll)',
                required_by='use_imu_roll')
JOINT_STATES = InputPort('joint_states', 'joint_states', JOINT_STATE_TYPE, JointStateSample,
                         'the applied control (steering_joint, or control_joints.*)')

#: THE input table, in the order of the diagnostics.
PORTS: tuple[InputPort, ...] = (WRENCH, ODOM, IMU, JOINT_STATES)
#: The rows by name, by bag topic and by sample class.
BY_NAME: Mapping[str, InputPort] = MappingProxyType({p.name: p for p in PORTS})
BY_BAG_TOPIC: Mapping[str, InputPort] = MappingProxyType({p.bag_topic: p for p in PORTS})
BY_SAMPLE: Mapping[type, InputPort] = MappingProxyType({p.sample: p for p in PORTS})


def port_of(sample: Sample) -> InputPort:
    """The row of a sample (by its class)."""
    return BY_SAMPLE[type(sample)]
