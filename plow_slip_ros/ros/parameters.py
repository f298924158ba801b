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
"""ROS parameter declarations of the slip node from the model's and the node's tables.

Every model parameter (:data:`plow_slip_ros.model.PARAMETER_SPECS`, docs/model.md §12) and every
node parameter
(:data:`~plow_slip_ros.pipeline.settings.NODE_PARAMETER_SPECS`) becomes a ROS parameter
with a descriptor: its description with the unit, a ``FloatingPointRange`` for the bounds and
the allowed values in ``additional_constraints``. Validation of a set (ranges, consistency of
the whole set) is done by the tables' own checks in :func:`validate`.

The rules match the CLI's (:mod:`plow_slip_ros.formats.params_file`):

- every parameter is declared with its type: a double for a number, an integer for a count
  (the QoS depths, ``adaptation.gate_persistence``), a string, a bool. rclpy refuses a value
  of another type (``Wrong parameter type``), also an integer for a double, which is what
  ``ros2 param set /plow_slip cycle.rate 5`` sends and what ``rate: 20`` in a YAML file
  gives. So a whole number for a double is converted: at declaration (:func:`declare`
  re-declares it with the value as a float) and at a set (:func:`numbers_converted`, the
  node's pre-set callback); an integral double for an integer likewise. Anything else of
  the wrong type is refused by rclpy with its one-line reason;
- the tractor's own parameters (:func:`~plow_slip_ros.formats.params_file.required_parameters`)
  are declared without a default (typed, not set): :func:`read` refuses a node that was not
  given them;
- the structural parameters (:data:`READ_ONLY`) cannot change at run time.
"""
from __future__ import annotations

from typing import Any, Iterable, Iterator, Mapping, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType)
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.formats.params_file import missing_parameters, required_parameters
from plow_slip_ros.model import PARAMETER_SPECS, Params
from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS, Settings

_TYPES = {bool: ParameterType.PARAMETER_BOOL, float: ParameterType.PARAMETER_DOUBLE,
          int: ParameterType.PARAMETER_INTEGER, str: ParameterType.PARAMETER_STRING}

#: Parameters fixed for the node's life: what the node is, how it cycles, its frames.
READ_ONLY = ('tractor.kind', 'tractor.drive', 'cycle.source', 'command_filter.type',
             'identification.estimate_file',   # read once at start (a bad file: exit 2)
             *(n for n in NODE_PARAMETER_SPECS if n.startswith(('frames.', 'qos.'))))


def descriptor(spec: Any) -> ParameterDescriptor:
    """The typed ParameterDescriptor of a model or node parameter spec.

    Its type is the default's (:data:`_TYPES`), a ``FloatingPointRange`` or ``IntegerRange``
    holds the bounds, ``additional_constraints`` the allowed strings.
    """
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(name=spec.name, description=f'{spec.description}{unit}',
                            read_only=spec.name in READ_ONLY, type=_TYPES[spec.kind])
    if spec.choices is not None:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.low is not None and spec.high is not None:
        if spec.kind is float:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
        elif spec.kind is int:
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                            step=1)]
    return d


def all_specs() -> dict[str, Any]:
    """Model and node parameter specs by name."""
    return {**PARAMETER_SPECS, **NODE_PARAMETER_SPECS}


def converted(spec: Any, value: Any) -> Any:
    """``value`` as the spec's number type: an int for a double, an integral float for an int.

    Anything else is returned unchanged (rclpy then refuses its type, the tables' checks its
    value).
    """
    if isinstance(value, bool):
        return value
    if spec.kind is float and isinstance(value, int):
        return float(value)
    if spec.kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _declare(node: Node, name: str, spec: Any, required: bool) -> None:
    """Declare one typed parameter; a whole number given for a double is taken as a float.

    rclpy offers no way to read an override before declaring, so on its type error the
    parameter is declared dynamically typed to read the override, undeclared, and declared
    typed again with the converted value (overrides ignored).
    """
    d = descriptor(spec)
    value = Parameter.Type(d.type) if required else spec.default
    try:
        node.declare_parameter(name, value, d)
        return
    except InvalidParameterTypeException:
        if spec.kind not in (float, int):
            raise
    given = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True)).value
    node.undeclare_parameter(name)
    fixed = converted(spec, given)
    if type(fixed) is not spec.kind:
        what = 'a whole number' if spec.kind is int else 'a number'
        raise ParameterError(name, f'must be {what} [{spec.unit}], got {given!r}')
    node.declare_parameter(name, fixed, descriptor(spec), ignore_override=True)


def declare(node: Node) -> None:
    """Declare every parameter on ``node`` (overrides from --params-file apply here).

    ``tractor.kind`` first: it decides which running gear group is required. Required
    parameters get no default, so an unset one stays not set for :func:`read` to report.
    """
    specs = all_specs()
    _declare(node, 'tractor.kind', specs['tractor.kind'], required=True)
    required = set(required_parameters(_value(node, 'tractor.kind')))
    for name, spec in specs.items():
        if name != 'tractor.kind':
            _declare(node, name, spec, required=name in required)


def _value(node: Node, name: str) -> Any:
    """The parameter's value, None when it is typed but not set."""
    try:
        p = node.get_parameter(name)
    except ParameterUninitializedException:
        return None
    return None if p.type_ == Parameter.Type.NOT_SET else p.value


def numbers_converted(parameters: Sequence[Parameter]) -> list[Parameter]:
    """The node's pre-set callback: a whole number for a double parameter as a double.

    ``ros2 param set /plow_slip cycle.rate 5`` sends an integer, which rclpy would refuse
    for a double (``Wrong parameter type``); an integral double for an integer parameter
    becomes an integer. Other parameters pass unchanged.
    """
    specs = all_specs()
    out = []
    for p in parameters:
        spec = specs.get(p.name)
        if spec is not None and p.type_ != Parameter.Type.NOT_SET:
            value = converted(spec, p.value)
            if value is not p.value:
                p = Parameter(p.name, value=value)
        out.append(p)
    return out


def read(node: Node) -> tuple[Params, Settings]:
    """The node's current model parameters and settings.

    Raises:
        ParameterError: a value is invalid, the set is inconsistent, or a tractor parameter
            was not given (it names them all).
    """
    values = {}
    for name in all_specs():
        value = _value(node, name)
        if value is not None:
            values[name] = value
    params, settings = build(values)
    missing = missing_parameters(values)
    if missing:
        raise ParameterError(', '.join(missing), (
            "not set, and the tractor's mass, geometry and mounting have no defaults: give "
            'them with --params-file (e.g. config/wheeled.yaml)'))
    return params, settings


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


def _ros_sections(argv: Sequence[str]) -> Iterator[tuple[bool, str]]:
    """(inside ``--ros-args``, argument) for each argument (``--`` ends a ROS section)."""
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif inside and arg == '--':
            inside = False
        else:
            yield inside, arg


def params_files(argv: Sequence[str]) -> list[str]:
    """The files of every ``--params-file FILE`` inside the ``--ros-args`` sections of argv."""
    files = []
    args = list(_ros_sections(argv))
    for i, (inside, arg) in enumerate(args):
        if inside and arg == '--params-file' and i + 1 < len(args) and args[i + 1][0]:
            files.append(args[i + 1][1])
    return files


def non_ros_arguments(argv: Sequence[str]) -> list[str]:
    """The arguments of argv outside the ``--ros-args`` sections."""
    return [arg for inside, arg in _ros_sections(argv) if not inside]
