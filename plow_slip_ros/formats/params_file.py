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
"""Reading the ROS parameter YAML presets (``/**: ros__parameters: ...``) and overrides.

The same file serves ``slip_node --ros-args --params-file F`` and the CLI's ``--config F``, under
the same rules, so a file either runs in both or is refused by both with one line:

- the YAML is read by a bounded loader (:class:`ParameterFileLoader`): at most
  :data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH` levels and :data:`MAX_NODES` nodes, and no aliases
  (ROS 2's own parser, rcl_yaml_param_parser, refuses them too), so a recursive alias or an
  alias bomb ends in a :class:`~plow_slip_ros.errors.ConfigFileError` at once;
- every top-level key is a node key with a ``ros__parameters`` mapping below it, and one of them
  must match the node: ``/**``, the node name (``plow_slip``), ``/NS/plow_slip``, with the
  ``*``/``**`` wildcards of rcl; matching sections are merged, ``/**`` first;
- keys of the model groups (tractor, track, wheels, soil, field, hitch, plow, control) must be
  known parameters; other keys are the node's own and are returned separately;
- the tractor's own parameters (:func:`required_parameters`: mass, geometry, mounting) have no
  silent defaults: a file without one of them is refused.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from plow_slip_ros.errors import ConfigFileError, ParameterError
from plow_slip_ros.model.params import PARAMETER_SPECS

MODEL_GROUPS = ('tractor', 'track', 'wheels', 'soil', 'field', 'hitch', 'plow', 'control')
NODE_NAME = 'plow_slip'
PACKAGE = 'plow_slip_ros'
ROS_PARAMETERS = 'ros__parameters'

MAX_FILE_BYTES = 1 << 20   # [byte] largest parameter file read (the presets are ~6 KiB)
MAX_DEPTH = 32             # [1] deepest nesting of mappings and sequences
MAX_NODES = 100_000        # [1] most YAML nodes (scalars, sequences, mappings) in one file

#: Groups of the tractor's own parameters: no silent defaults (:func:`required_parameters`).
TRACTOR_GROUPS = ('tractor', 'hitch', 'plow')
#: The running gear group each ``tractor.kind`` requires.
RUNNING_GEAR_GROUPS = {'wheeled': 'wheels', 'tracked': 'track'}
#: The node's wrench sensor mounting (``pipeline.settings.NODE_PARAMETER_SPECS``): required too.
WRENCH_SENSOR_PARAMETERS = ('wrench_sensor.x', 'wrench_sensor.y', 'wrench_sensor.yaw',
                            'wrench_sensor.kind')

#: The node's own parameters whose names lie in a model group (``pipeline.settings``).
NODE_PARAMETERS_IN_MODEL_GROUPS = ('tractor.cog.x', 'tractor.cog.y')


def config_dir() -> Path:
    """The shipped ``config/`` folder: the installed share directory, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE)) / 'config'
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - not on AMENT_PREFIX_PATH: fall back to the tree
        pass
    return Path(__file__).resolve().parents[2] / 'config'


def preset_path(name: str) -> Path:
    """Path of a shipped preset by name (``wheeled``, ``tracked``) or the path itself."""
    candidate = Path(name)
    if candidate.suffix in ('.yaml', '.yml') or os.sep in name:
        return candidate
    return config_dir() / f'{name}.yaml'


# -- the bounded YAML loader -----------------------------------------------------------------
class YamlLimitError(yaml.YAMLError):
    """A YAML document exceeds a limit of :class:`ParameterFileLoader` (a one-line reason)."""


class ParameterFileLoader(yaml.SafeLoader):
    """A SafeLoader that refuses aliases and bounds the nesting depth and the node count.

    The composer is the only recursive stage of PyYAML, so counting there bounds the work of
    the constructor too: without aliases the document is a tree of at most :data:`MAX_NODES`
    nodes, :data:`MAX_DEPTH` deep.
    """

    def __init__(self, stream: Any) -> None:
        """Start counting for one stream."""
        super().__init__(stream)
        self.depth = 0
        self.nodes = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 - PyYAML API
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise YamlLimitError(f'aliases (*name) are not supported (ROS 2 refuses them '
                                 f'too) at line {mark.line + 1}')
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise YamlLimitError(f'more than {MAX_NODES} YAML nodes')
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise YamlLimitError(f'nested deeper than {MAX_DEPTH} levels at line '
                                     f'{mark.line + 1}')
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


def load_yaml_file(path: str | os.PathLike[str]) -> Any:
    """The one YAML document of a parameter file, read under the loader's limits.

    Raises:
        ConfigFileError: missing, unreadable, too large, not YAML, more than one document,
            an alias, too deep or too many nodes.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigFileError(str(p), 'no such file')
    try:
        with p.open('rb') as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ConfigFileError(str(p), err.strerror or str(err)) from err
    if len(data) > MAX_FILE_BYTES:
        raise ConfigFileError(str(p), f'larger than {MAX_FILE_BYTES} bytes')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ConfigFileError(str(p), f'not UTF-8 text (byte {err.start})') from err
    loader = None
    try:
        loader = ParameterFileLoader(text)   # the reader checks the characters here
        return loader.get_single_data()
    except YamlLimitError as err:
        raise ConfigFileError(str(p), str(err)) from err
    except yaml.YAMLError as err:
        where = getattr(err, 'problem_mark', None)
        line = f' at line {where.line + 1}' if where is not None else ''
        raise ConfigFileError(str(p), f'not valid YAML{line}') from err
    except (ValueError, TypeError, OverflowError, RecursionError) as err:
        # a scalar PyYAML cannot build (a 5000-digit integer, 2001-13-45 as a date)
        raise ConfigFileError(str(p), f'a value cannot be read: {_clip(err)}') from err
    finally:
        if loader is not None:
            loader.dispose()


def _clip(err: BaseException, width: int = 80) -> str:
    text = ' '.join(str(err).split())
    return text if len(text) <= width else text[:width - 3] + '...'


def _show(key: Any) -> str:
    return repr(key) if not isinstance(key, str) or len(key) <= 40 else repr(key[:37] + '...')


# -- key rules ---------------------------------------------------------------------------------
def _key_pattern(key: str) -> re.Pattern[str]:
    """The rcl meaning of a node key: ``*`` one name token, ``**`` any number of them."""
    fqn = key if key.startswith('/') else '/' + key
    out = ''
    for token in fqn.strip('/').split('/'):
        if token == '**':
            out += r'(/[^/]+)*'
        else:
            out += '/' + '[^/]+'.join(re.escape(part) for part in token.split('*'))
    return re.compile(out or '/')


def node_key_matches(key: Any, node_name: str = NODE_NAME, namespace: str | None = None) -> bool:
    """Whether the top-level ``key`` of a parameter file applies to the node.

    With ``namespace`` None (the CLI: no node), any namespace is accepted: ``plow_slip``,
    ``/ns/plow_slip``, ``/**``, ``/**/plow_slip``; with a namespace (the node), the key must
    match the fully qualified name as rcl matches it.
    """
    if not isinstance(key, str) or not key.strip('/'):
        return False
    if namespace is None:   # the last token names the node; any namespace before it
        last = key.strip('/').split('/')[-1]
        return last == '**' or bool(_key_pattern(last).fullmatch('/' + node_name))
    ns = namespace.strip('/')
    return bool(_key_pattern(key).fullmatch(f'/{ns}/{node_name}' if ns else f'/{node_name}'))


def _flatten(tree: Mapping[Any, Any], where: str, prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if not isinstance(key, (str, int, float, bool)):
            raise ConfigFileError(where, f'parameter name {_show(key)} under {prefix or "/"} '
                                         f'is not a name')
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            if not value:
                raise ConfigFileError(where, f'{name}: an empty mapping holds no value')
            flat.update(_flatten(value, where, name + '.'))
        else:
            flat[name] = _check_value(name, value, where)
    return flat


def _check_value(name: str, value: Any, where: str) -> Any:
    """The value rules rcl applies: a scalar, or a non-empty list of one scalar type."""
    scalar = (bool, int, float, str)
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if not value or len(kinds) != 1 or not kinds <= set(scalar):
            raise ConfigFileError(where, f'{name}: a list must hold values of one type '
                                         f'(true/false, integers, numbers or strings)')
        return value
    if value is None:
        raise ConfigFileError(where, f'{name} has no value')
    if not isinstance(value, scalar):
        raise ConfigFileError(where, f'{name}: {type(value).__name__} values are not '
                                     f'parameters (quote it to make it a string)')
    return value


def check_structure(doc: Any, where: str) -> Mapping[Any, Any]:
    """Check the ROS parameter file layout: ``NODE_KEY: {ros__parameters: {...}}`` only.

    What rcl requires of every section, whichever node it is for: the values are scalars or
    lists of one scalar type, none is null, no mapping is empty.

    Raises:
        ConfigFileError: the document is not a mapping of node keys to ``ros__parameters``,
            or a value breaks the rules above.
    """
    expected = (f"expected a top-level node key ('/**' or '{NODE_NAME}') with a "
                f'{ROS_PARAMETERS} mapping below it')
    if not isinstance(doc, Mapping) or not doc:
        found = 'an empty file' if doc is None else f'a {type(doc).__name__}'
        raise ConfigFileError(where, f'found {found}; {expected}')
    for key, value in doc.items():
        if not isinstance(value, Mapping) or ROS_PARAMETERS not in value:
            inner = (f'keys {", ".join(_show(k) for k in list(value)[:5])}'
                     if isinstance(value, Mapping) else f'a {type(value).__name__}')
            raise ConfigFileError(where, f'top-level key {_show(key)} holds {inner}, not '
                                         f'{ROS_PARAMETERS}; {expected}')
        extra = [k for k in value if k != ROS_PARAMETERS]
        if extra:
            raise ConfigFileError(where, f'{_show(key)}: only {ROS_PARAMETERS} may be below a '
                                         f'node key, found {_show(extra[0])}')
        if not isinstance(value[ROS_PARAMETERS], Mapping):
            raise ConfigFileError(where, f'{_show(key)}: {ROS_PARAMETERS} must be a mapping')
        _flatten(value[ROS_PARAMETERS], where)   # the value rules, for every node's section
    return doc


def read_parameter_file(path: str | os.PathLike[str], node_name: str = NODE_NAME,
                        namespace: str | None = None) -> dict[str, Any]:
    """All parameters of the node's sections of a ROS parameter file, flat and dotted.

    Args:
        path: the YAML file.
        node_name: the node's name (``plow_slip``; another one under ``-r __node:=NAME``).
        namespace: the node's namespace; None accepts the node in any namespace.

    Raises:
        ConfigFileError: the file is unsafe or malformed (see the module docstring), or no
            top-level key matches the node.
    """
    where = str(path)
    doc = check_structure(load_yaml_file(path), where)
    matching = [k for k in doc if node_key_matches(k, node_name, namespace)]
    if not matching:
        fqn = node_name if namespace is None else (
            f'/{namespace.strip("/")}/{node_name}'.replace('//', '/'))
        raise ConfigFileError(where, f'no section for node {fqn}: found top-level key(s) '
                                     f'{", ".join(_show(k) for k in list(doc)[:5])}; expected '
                                     f"'/**' or '{node_name}' (or '/NAMESPACE/{node_name}') "
                                     f'with {ROS_PARAMETERS} below it')
    flat: dict[str, Any] = {}
    for key in sorted(matching, key=lambda k: k != '/**'):   # the wildcard first (stable)
        flat.update(_flatten(doc[key][ROS_PARAMETERS], where))
    return flat


def split_parameters(flat: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split into (model parameters, the node's own); unknown model names raise."""
    model: dict[str, Any] = {}
    other: dict[str, Any] = {}
    unknown = []
    for name, value in flat.items():
        if name.split('.', 1)[0] in MODEL_GROUPS and \
                name not in NODE_PARAMETERS_IN_MODEL_GROUPS:
            if name not in PARAMETER_SPECS:
                unknown.append(name)
            model[name] = value
        else:
            other[name] = value
    if unknown:
        raise ParameterError(', '.join(unknown), 'unknown parameter' + (
            's' if len(unknown) > 1 else ''))
    return model, other


def required_parameters(kind: Any) -> tuple[str, ...]:
    """The tractor's own parameters, which have no silent defaults, for ``tractor.kind``.

    Every key under ``tractor.``, ``hitch.``, ``plow.``, the running gear's group of the kind
    (``wheels.`` or ``track.``; none for an unknown kind) and ``wrench_sensor.``.
    """
    groups = TRACTOR_GROUPS + ((RUNNING_GEAR_GROUPS[kind],) if kind in RUNNING_GEAR_GROUPS
                               else ())
    return tuple(n for n in PARAMETER_SPECS if n.split('.', 1)[0] in groups) + \
        WRENCH_SENSOR_PARAMETERS


def missing_parameters(present: Mapping[str, Any] | Iterable[str],
                       kind: Any = None) -> list[str]:
    """The :func:`required_parameters` not in ``present`` (the kind from it unless given)."""
    names = set(present)
    if kind is None and isinstance(present, Mapping):
        kind = present.get('tractor.kind')
    return [n for n in required_parameters(kind) if n not in names]


def missing_reason(missing: Iterable[str]) -> str:
    """The one-line reason for missing tractor parameters."""
    names = list(missing)
    return (f'missing the tractor parameter{"s" if len(names) > 1 else ""} '
            f'{", ".join(names)} (no defaults for mass, geometry and mounting: see '
            f'config/wheeled.yaml)')
