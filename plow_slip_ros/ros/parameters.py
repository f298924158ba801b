"""ROS parameter declarations of the slip node from the model's and the node's tables.

Every model parameter (:data:`plow_slip_ros.model.PARAMETER_SPECS`, docs/model.md §12) and every
node parameter
(:data:`~plow_slip_ros.pipeline.processor.NODE_PARAMETER_SPECS`) becomes a ROS parameter
with a descriptor: its description with the unit, a ``FloatingPointRange`` for the bounds and
the allowed values in ``additional_constraints``. Validation of a set (ranges, consistency of
the whole set) is done by the tables' own checks in :func:`validate`.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.model import PARAMETER_SPECS, Params
from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS, Settings

_TYPES = {bool: ParameterType.PARAMETER_BOOL, float: ParameterType.PARAMETER_DOUBLE,
          str: ParameterType.PARAMETER_STRING}


def descriptor(spec: Any) -> ParameterDescriptor:
    """The ParameterDescriptor of a model or node parameter spec."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(name=spec.name, type=_TYPES[type(spec.default)],
                            description=f'{spec.description}{unit}')
    if spec.choices is not None:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if isinstance(spec.default, float) and spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    return d


def all_specs() -> dict[str, Any]:
    """Model and node parameter specs by name."""
    return {**PARAMETER_SPECS, **NODE_PARAMETER_SPECS}


def declare(node: Node) -> None:
    """Declare every parameter on ``node`` (overrides from --params-file apply here)."""
    node.declare_parameters('', [(name, spec.default, descriptor(spec))
                                 for name, spec in all_specs().items()])


def read(node: Node) -> tuple[Params, Settings]:
    """The node's current model parameters and settings.

    Raises:
        ParameterError: the set is inconsistent (e.g. from the parameter file).
    """
    values = {name: node.get_parameter(name).value for name in all_specs()}
    return build(values)


def build(values: Mapping[str, Any], params: Params | None = None,
          settings: Settings | None = None) -> tuple[Params, Settings]:
    """Model parameters and settings from flat ``values`` over ``params``/``settings``."""
    model = {n: v for n, v in values.items() if n in PARAMETER_SPECS}
    node = {n: v for n, v in values.items() if n in NODE_PARAMETER_SPECS}
    new_params = Params.from_flat(model, base=params) if (model or params is None) else params
    new_settings = Settings.from_flat(node, base=settings)
    return new_params, new_settings


def validate(changes: Iterable[Parameter], params: Params,
             settings: Settings) -> tuple[Params, Settings]:
    """Apply ``changes`` to copies; raise ParameterError with a one-line reason if invalid."""
    values = {}
    for p in changes:
        if p.name not in PARAMETER_SPECS and p.name not in NODE_PARAMETER_SPECS:
            continue  # use_sim_time and the like: rclpy's own
        if p.type_ == Parameter.Type.NOT_SET:
            raise ParameterError(p.name, 'cannot be undeclared')
        values[p.name] = p.value
    return build(values, params, settings)
