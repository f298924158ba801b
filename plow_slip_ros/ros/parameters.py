"""ROS parameter declarations of the slip node from the model's and the node's tables.

Every model parameter (:data:`plow_slip_ros.model.PARAMETER_SPECS`, docs/model.md §12) and every
node parameter
(:data:`~plow_slip_ros.pipeline.settings.NODE_PARAMETER_SPECS`) becomes a ROS parameter
with a descriptor: its description with the unit, a ``FloatingPointRange`` for the bounds and
the allowed values in ``additional_constraints``. Validation of a set (ranges, consistency of
the whole set) is done by the tables' own checks in :func:`validate`.

The rules match the CLI's (:mod:`plow_slip_ros.formats.params_file`):

- numbers are declared with ``dynamic_typing``, so an integer in the YAML (``rate: 20``) is
  accepted where a float is expected; the tables' checks convert and bound it;
- the tractor's own parameters (:func:`~plow_slip_ros.formats.params_file.required_parameters`)
  are declared without a default: :func:`read` refuses a node that was not given them;
- the structural parameters (:data:`READ_ONLY`) cannot change at run time.
"""
from __future__ import annotations

from typing import Any, Iterable, Iterator, Mapping, Sequence

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.formats.params_file import missing_parameters, required_parameters
from plow_slip_ros.model import PARAMETER_SPECS, Params
from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS, Settings

_TYPES = {bool: ParameterType.PARAMETER_BOOL, float: ParameterType.PARAMETER_DOUBLE,
          str: ParameterType.PARAMETER_STRING}

#: Parameters fixed for the node's life: what the node is, how it cycles, its frames.
READ_ONLY = ('tractor.kind', 'tractor.drive', 'cycle.source', 'command_filter.type',
             'identification.estimate_file',   # read once at start (a bad file: exit 2)
             *(n for n in NODE_PARAMETER_SPECS if n.startswith(('frames.', 'qos.'))))


def descriptor(spec: Any, required: bool = False) -> ParameterDescriptor:
    """The ParameterDescriptor of a model or node parameter spec.

    Numbers and ``required`` parameters (declared without a value) are dynamically typed: the
    tables' checks, not rclpy's, decide which values are valid.
    """
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(name=spec.name, description=f'{spec.description}{unit}',
                            read_only=spec.name in READ_ONLY)
    if required or isinstance(spec.default, float):
        d.dynamic_typing = True
    else:
        d.type = _TYPES[type(spec.default)]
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
    """Declare every parameter on ``node`` (overrides from --params-file apply here).

    ``tractor.kind`` first: it decides which running gear group is required. Required
    parameters get no default, so an unset one stays ``NOT_SET`` for :func:`read` to report.
    """
    specs = all_specs()
    node.declare_parameters('', [('tractor.kind', None,
                                  descriptor(specs['tractor.kind'], required=True))])
    required = set(required_parameters(node.get_parameter('tractor.kind').value))
    node.declare_parameters('', [
        (name, None if name in required else spec.default,
         descriptor(spec, required=name in required))
        for name, spec in specs.items() if name != 'tractor.kind'])


def read(node: Node) -> tuple[Params, Settings]:
    """The node's current model parameters and settings.

    Raises:
        ParameterError: a value is invalid, the set is inconsistent, or a tractor parameter
            was not given (it names them all).
    """
    values = {}
    for name in all_specs():
        p = node.get_parameter(name)
        if p.type_ != Parameter.Type.NOT_SET:
            values[name] = p.value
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
