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
"""A Foxglove layout for the node's topics under a namespace (``plow-slip foxglove-layout``).

:func:`foxglove_layout` builds the layout (Foxglove's JSON layout format: ``configById`` with
one entry per panel, ``layout`` the split tree of their ids) from the output table
(:data:`~plow_slip_ros.pipeline.outputs.OUTPUTS`): every topic it names is the topic of an
output row of the tractor kind (:func:`~plow_slip_ros.pipeline.outputs.outputs_for`), of an
input, ``/diagnostics``, or the replay's ``/tf`` and ``/tf_static``, resolved as the node
resolves them. The node's ``~/name`` outputs are ``[/<namespace>]/<node name>/<name>``, its
relative inputs (``odom``) ``[/<namespace>]/odom``, ``/diagnostics`` and the transforms are
absolute. A row missing from the table (or not of the kind) is an error here, so the layout
cannot silently show a topic the node does not publish.

Panels: a 3D view in ``frames.odom`` (the predicted path, the odometry and, through
``/tf``, the markers), a 3D view that follows ``frames.base_link`` (the markers), plots of
the curvature, the slip state (``data[i]`` indexed by
:data:`~plow_slip_ros.pipeline.records.SLIP_FIELDS`) and the feed-forward from the stamped
``~/correction`` (``position[i]`` indexed by
:func:`~plow_slip_ros.pipeline.outputs.correction_fields`: the steering angle for a wheeled
tractor, the belt speed ratio for a crawler, the heading offset and ``valid``), and the
diagnostics.
docs/foxglove_layout.json is this layout for no namespace (``plow-slip foxglove-layout -o
docs/foxglove_layout.json``).
"""
from __future__ import annotations

import os
import re
from typing import Any

from plow_slip_ros.errors import InputError
from plow_slip_ros.formats.files import atomic_path, dumps
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.pipeline.outputs import (
    CONTROLS, DIAGNOSTICS_TOPIC, INPUT_TOPICS, OUTPUTS, TF_STATIC_TOPIC, TF_TOPIC,
    correction_fields)
from plow_slip_ros.pipeline.records import SLIP_FIELDS, SOIL_FIELDS
from plow_slip_ros.pipeline.settings import Settings

_TOKEN = r'[A-Za-z_][A-Za-z0-9_]*'
_NAMESPACE = re.compile(rf'^/?({_TOKEN}(/{_TOKEN})*)?$')
_NODE_NAME = re.compile(rf'^{_TOKEN}$')
#: The plots: (panel id, title, [(output name, field name or None: .data, label)]); a field
#: is an index into the output's labelled values (:func:`member`). The feed-forward plot's
#: first row depends on the tractor kind (see :func:`feedforward`).
_SLIP_PLOT = ('Plot!slip_state', 'slip state', [
    ('slip_state', 'delta', 'delta (longitudinal slip)'),
    ('slip_state', 'nu', 'nu (lateral slip)'),
    ('slip_state', 'psi', 'psi (drift angle) [rad]'),
    ('slip_state', 'traction_margin', 'traction_margin'),
])
_CURVATURE_PLOT = ('Plot!curvature', 'curvature [1/m]', [
    ('slip_state', 'kappa', 'kappa (model)'),
    ('curvature_correction', None, 'curvature correction -kappa_slip'),
])
KINDS = tuple(CONTROLS)
_CAMERA = {'perspective': False, 'phi': 0, 'thetaOffset': 90, 'target': [0, 0, 0],
           'targetOffset': [0, 0, 0], 'targetOrientation': [0, 0, 0, 1], 'fovy': 45,
           'near': 0.5, 'far': 5000}
_PUBLISH = {'type': 'point', 'poseTopic': '/move_base_simple/goal',
            'pointTopic': '/clicked_point', 'poseEstimateTopic': '/initialpose'}


def normalize_namespace(namespace: str) -> str:
    """``''`` or ``'/a/b'``: the node's namespace as rcl resolves it (``'a/b'`` -> ``'/a/b'``).

    Raises:
        InputError: not a ROS namespace (tokens of letters, digits and ``_``, not starting
            with a digit, separated by single ``/``).
    """
    if not _NAMESPACE.match(namespace):
        raise InputError(f'namespace {namespace!r} is not a ROS namespace (e.g. tractor1 or '
                         '/fleet/tractor1)')
    stripped = namespace.strip('/')
    return f'/{stripped}' if stripped else ''


def output_topic(name: str, namespace: str = '', node_name: str = NODE_NAME,
                 kind: str | None = None) -> str:
    """The absolute topic of the output row ``name`` (``~/name``) of a node.

    Raises:
        InputError: ``name`` is not a row of the output table (or not one a ``kind`` node
            advertises, when ``kind`` is given).
    """
    if name not in OUTPUTS:
        raise InputError(f'{name!r} is not an output of the node (pipeline/outputs.py)')
    if kind is not None and not OUTPUTS[name].applies(kind):
        raise InputError(f'{name!r} is not an output of a {kind} node (pipeline/outputs.py)')
    return f'{normalize_namespace(namespace)}/{node_name}/{OUTPUTS[name].name}'


def input_topic(name: str, namespace: str = '') -> str:
    """The absolute topic of the input ``name`` (a relative name) under ``namespace``."""
    return f'{normalize_namespace(namespace)}/{INPUT_TOPICS[name][0]}'


def feedforward(kind: str) -> tuple[str, str, list[tuple[str, str | None, str]]]:
    """The feed-forward plot of a tractor kind, from the stamped ``~/correction``.

    Its control's correction, the heading offset and ``valid`` (1 or 0), plotted at their
    header stamps.
    """
    control = {'steering_angle': 'steering angle correction [rad]',
               'track_speed_ratio': 'track speed ratio correction [1]'}[CONTROLS[kind]]
    return ('Plot!feedforward', 'feed-forward', [
        ('correction', f'{CONTROLS[kind]}_correction', control),
        ('correction', 'heading_offset', 'heading offset [rad]'),
        ('correction', 'valid', 'valid (1 or 0)'),
    ])


def member(name: str, field: str | None, kind: str) -> str:
    """The message path of ``field`` in output ``name``: ``data``, ``data[i]``, ``position[i]``.

    Raises:
        ValueError: ``field`` is not one of the output's labelled values.
    """
    if field is None:
        return 'data'
    if name == 'correction':
        return f'position[{correction_fields(kind).index(field)}]'
    fields = {'slip_state': SLIP_FIELDS, 'soil_estimate': SOIL_FIELDS}[name]
    return f'data[{fields.index(field)}]'


def _plot(title: str, rows, namespace: str, node_name: str, kind: str) -> dict[str, Any]:
    paths = []
    for name, field, label in rows:
        topic = output_topic(name, namespace, node_name, kind)
        stamped = 'headerStamp' if name == 'correction' else 'receiveTime'
        paths.append({'value': f'{topic}.{member(name, field, kind)}', 'label': label,
                      'enabled': True, 'timestampMethod': stamped})
    return {'title': title, 'paths': paths, 'showXAxisLabels': True, 'showYAxisLabels': True,
            'showLegend': True, 'legendDisplay': 'floating', 'showPlotValuesInLegend': True,
            'isSynced': True, 'xAxisVal': 'timestamp', 'sidebarDimension': 240}


def _view(frame: str, follow: str, distance: float, topics: dict[str, Any],
          layers: dict[str, Any]) -> dict[str, Any]:
    return {'followTf': frame, 'followMode': follow,
            'cameraState': {'distance': distance, **_CAMERA},
            'scene': {'enableStats': False}, 'transforms': {}, 'layers': layers,
            'topics': topics, 'publish': dict(_PUBLISH), 'imageMode': {}}


def foxglove_layout(namespace: str = '', node_name: str = NODE_NAME, kind: str = 'wheeled',
                    settings: Settings | None = None) -> dict[str, Any]:
    """The Foxglove layout of a node named ``node_name`` in ``namespace``.

    Args:
        namespace: the node's namespace (``''``: none; ``tractor1`` and ``/tractor1`` alike).
        node_name: the node's name (``-r __node:=NAME``).
        kind: ``wheeled`` or ``tracked``: which control correction is plotted.
        settings: the node settings whose ``frames.*`` and ``diagnostics.hardware_id`` the
            views use (default: the defaults).

    Raises:
        InputError: a bad namespace, node name or kind.
    """
    ns = normalize_namespace(namespace)
    if not _NODE_NAME.match(node_name):
        raise InputError(f'node name {node_name!r} is not a ROS node name')
    if kind not in KINDS:
        raise InputError(f'kind {kind!r} is not one of {", ".join(KINDS)}')
    s = settings if settings is not None else Settings()
    odom, base = s.frames_odom, s.frames_base_link
    grid = {'layerId': 'foxglove.Grid', 'instanceId': f'grid-{odom}', 'label': 'Grid',
            'visible': True, 'frameLocked': True, 'size': 100, 'divisions': 50,
            'lineWidth': 1, 'color': '#248eff40', 'position': [0, 0, 0],
            'rotation': [0, 0, 0], 'order': 1}
    path_topics = {
        output_topic('predicted_path', ns, node_name): {
            'visible': True, 'lineWidth': 0.1, 'gradient': ['#f5a623ff', '#f5a62340']},
        input_topic('odom', ns): {'visible': True},
        output_topic('markers', ns, node_name): {'visible': True},
        TF_TOPIC: {'visible': True},
        TF_STATIC_TOPIC: {'visible': True},
    }
    config: dict[str, Any] = {
        f'3D!path_{odom}': _view(odom, 'follow-none', 40, path_topics,
                                 {f'grid-{odom}': grid}),
        f'3D!markers_{base}': _view(base, 'follow-pose', 15, {
            output_topic('markers', ns, node_name): {'visible': True}}, {}),
    }
    plots = (_CURVATURE_PLOT, _SLIP_PLOT, feedforward(kind))
    for pid, title, rows in plots:
        config[pid] = _plot(title, rows, ns, node_name, kind)
    config[f'DiagnosticSummary!{node_name}'] = {
        'minLevel': 0, 'pinnedIds': [], 'hardwareIdFilter': '',
        'topicToRender': DIAGNOSTICS_TOPIC, 'sortByLevel': True}
    config[f'DiagnosticStatusPanel!{node_name}'] = {
        'topicToRender': DIAGNOSTICS_TOPIC, 'selectedName': f'{node_name}: solver',
        'collapsedSections': [], 'selectedHardwareId': s.hardware_id}
    tree = {
        'direction': 'row',
        'first': {'direction': 'column', 'first': f'3D!path_{odom}',
                  'second': f'3D!markers_{base}', 'splitPercentage': 60},
        'second': {
            'direction': 'column',
            'first': {'direction': 'column', 'first': plots[0][0],
                      'second': {'direction': 'column', 'first': plots[1][0],
                                 'second': plots[2][0]},
                      'splitPercentage': 34},
            'second': {'direction': 'row', 'first': f'DiagnosticSummary!{node_name}',
                       'second': f'DiagnosticStatusPanel!{node_name}'},
            'splitPercentage': 70},
        'splitPercentage': 55,
    }
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': tree}


def layout_topics(layout: dict[str, Any]) -> set[str]:
    """Every topic a layout names: 3D topics, plot paths' topics, diagnostics panels'."""
    topics = set()
    for pid, config in layout['configById'].items():
        topics |= set(config.get('topics', {}))
        topics |= {p['value'].split('.', 1)[0] for p in config.get('paths', [])}
        if 'topicToRender' in config:
            topics.add(config['topicToRender'])
    return topics


def write_layout(path: str | os.PathLike[str], layout: dict[str, Any]) -> None:
    """Write ``layout`` as JSON (2-space indent, a final newline), atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(dumps(layout) + '\n', encoding='utf-8')
