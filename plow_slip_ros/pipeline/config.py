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
"""The node's configuration from a parameter file: model parameters and node settings.

:func:`load_node_config` reads one ROS parameter file as the node would with
``--params-file`` (the file format and its checks: :mod:`plow_slip_ros.formats.params_file`)
and builds both the model's :class:`~plow_slip_ros.model.Params` and the node's
:class:`~plow_slip_ros.pipeline.settings.Settings`; :func:`load_params` is the model half.
The CLI, the replay, the evaluation, the benchmarks and the node read their files here.
"""
from __future__ import annotations

import os
from typing import Any, Mapping

from plow_slip_ros.errors import ConfigFileError
from plow_slip_ros.formats.params_file import (
    NODE_NAME, missing_parameters, missing_reason, read_parameter_file, split_parameters)
from plow_slip_ros.model.params import Params
from plow_slip_ros.pipeline.settings import Settings


def _complete(path: str | os.PathLike[str], flat: Mapping[str, Any]) -> None:
    missing = missing_parameters(flat)
    if missing:
        raise ConfigFileError(str(path), missing_reason(missing))


def load_params(path: str | os.PathLike[str] | None = None,
                overrides: Mapping[str, Any] | None = None,
                node_name: str = NODE_NAME) -> Params:
    """Model parameters from a complete parameter file (or the table defaults) + ``overrides``.

    The whole file is checked as the node would check it (:func:`load_node_config`, its
    node parameters too), so a file the CLI runs with also starts the node.

    Raises:
        ConfigFileError: the file is missing, malformed, lacks a tractor parameter, or one of
            its values is invalid.
        ParameterError: an override is unknown or invalid.
    """
    params = load_node_config(path, node_name=node_name)[0] if path is not None else None
    return Params.from_flat(dict(overrides or {}), base=params)


def load_node_config(path: str | os.PathLike[str],
                     overrides: Mapping[str, Any] | None = None, *,
                     node_name: str = NODE_NAME, namespace: str | None = None,
                     complete: bool = True) -> tuple[Params, Settings]:
    """Model parameters and node settings of one parameter file, then ``overrides``.

    What the node would run with ``--params-file path`` (plus ``-p`` overrides); the bag
    replay, the evaluation and the benchmarks build their processor from it, and the node
    checks each of its files with it.

    Args:
        path: the parameter file.
        overrides: flat parameter values applied after the file.
        node_name: the node whose sections are read.
        namespace: the node's namespace (None: any).
        complete: require every :func:`required_parameters` in the file (the node, which
            may split its parameters over several files, checks the union instead).

    Raises:
        ConfigFileError: the file is missing or malformed, one of its values is invalid, or
            (``complete``) it lacks a tractor parameter.
        ParameterError: an override is unknown or invalid (it names the parameter).
    """
    flat = read_parameter_file(path, node_name, namespace)
    try:   # the file's own values first: an error there is the file's
        model, node = split_parameters(flat)
        params, settings = Params.from_flat(model), Settings.from_flat(node)
    except ValueError as err:
        raise ConfigFileError(str(path), str(err)) from err
    if complete:
        _complete(path, flat)
    model_over, node_over = split_parameters(dict(overrides or {}))
    return (Params.from_flat(model_over, base=params),
            Settings.from_flat(node_over, base=settings))


#: The ``custom_data`` key of metadata.yaml where the simulator writes the tractor kind
#: (:mod:`plow_slip_ros.sim.bag`; a test pins the two together).
KIND_KEY = 'plow_slip_ros.sim.kind'


def preset_for_bag(path: str | os.PathLike[str]) -> str:
    """The preset matching a bag's tractor kind from its metadata: tracked, else wheeled.

    The simulator writes the kind into ``custom_data`` (:data:`KIND_KEY`); a bag without it
    (a field recording, a bare ``.mcap``) gets the wheeled preset.

    Raises:
        BagError: The bag cannot be read.
    """
    from plow_slip_ros.formats.bag import BagReader
    meta = BagReader(path).metadata or {}
    custom = meta.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    return 'tracked' if custom.get(KIND_KEY) == 'tracked' else 'wheeled'
