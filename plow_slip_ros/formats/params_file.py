"""Reading the ROS parameter YAML presets (``plow_slip: ros__parameters: ...``) and overrides.

The same file serves ``slip_node --ros-args --params-file F`` and the CLI's ``--config F``. Keys
of the model groups (tractor, track, wheels, soil, field, hitch, plow, control) must be known
parameters; other keys are the node's own and are returned separately.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from plow_slip_ros.errors import ConfigFileError, ParameterError
from plow_slip_ros.model.params import PARAMETER_SPECS, Params

MODEL_GROUPS = ('tractor', 'track', 'wheels', 'soil', 'field', 'hitch', 'plow', 'control')
NODE_NAME = 'plow_slip'
PACKAGE = 'plow_slip_ros'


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


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_parameter_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """All parameters of the node's section of a ROS parameter file, flat and dotted.

    Accepts ``plow_slip:``, ``/**:`` or a namespaced ``/ns/plow_slip:`` top key with
    ``ros__parameters:`` below it, or a bare mapping of parameters.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigFileError(str(p), 'no such file')
    try:
        doc = yaml.safe_load(p.read_text(encoding='utf-8'))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        where = getattr(err, 'problem_mark', None)
        line = f' at line {where.line + 1}' if where is not None else ''
        raise ConfigFileError(str(p), f'not valid YAML{line}') from err
    except OSError as err:
        raise ConfigFileError(str(p), err.strerror or str(err)) from err
    if not isinstance(doc, Mapping):
        raise ConfigFileError(str(p), 'expected a mapping of parameters')
    section = None
    for key, value in doc.items():
        if isinstance(value, Mapping) and 'ros__parameters' in value and (
                key in ('/**', NODE_NAME) or str(key).endswith('/' + NODE_NAME)):
            section = value['ros__parameters']
            break
    if section is None:
        section = doc
    if not isinstance(section, Mapping):
        raise ConfigFileError(str(p), 'ros__parameters must be a mapping')
    return _flatten(section)


def split_parameters(flat: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split into (model parameters, the node's own); unknown model names raise."""
    model: dict[str, Any] = {}
    other: dict[str, Any] = {}
    for name, value in flat.items():
        if name.split('.', 1)[0] in MODEL_GROUPS:
            if name not in PARAMETER_SPECS:
                raise ParameterError(name, 'unknown parameter')
            model[name] = value
        else:
            other[name] = value
    return model, other


def load_params(path: str | os.PathLike[str] | None = None,
                overrides: Mapping[str, Any] | None = None) -> Params:
    """Model parameters from a preset file (or the table defaults) plus ``overrides``.

    Raises:
        ConfigFileError: the file is missing or malformed.
        ParameterError: a name is unknown or a value is invalid (file or override).
    """
    values: dict[str, Any] = {}
    if path is not None:
        try:
            values, _ = split_parameters(read_parameter_file(path))
            Params.from_flat(values)
        except ParameterError as err:
            raise ConfigFileError(str(path), str(err)) from err
    values.update(dict(overrides or {}))
    return Params.from_flat(values)


def load_node_config(path: str | os.PathLike[str],
                     overrides: Mapping[str, Any] | None = None) -> tuple[Params, Any]:
    """Model parameters and node settings of one parameter file, then ``overrides``.

    What the node would run with ``--params-file path`` (plus ``-p`` overrides); the bag
    replay, the evaluation and the benchmarks build their processor from it.

    Raises:
        ConfigFileError: the file is missing or malformed, or one of its values is invalid.
        ParameterError: an override is unknown or invalid (it names the parameter).
    """
    from plow_slip_ros.pipeline.settings import Settings
    model, node = split_parameters(read_parameter_file(path))
    try:   # the file's own values first: an error there is the file's
        params, settings = Params.from_flat(model), Settings.from_flat(node)
    except ValueError as err:
        raise ConfigFileError(str(path), str(err)) from err
    model_over, node_over = split_parameters(dict(overrides or {}))
    return (Params.from_flat(model_over, base=params),
            Settings.from_flat(node_over, base=settings))
