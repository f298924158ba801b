"""The Foxglove layout (tools/foxglove.py, ``plow-slip foxglove-layout``) against the node.

The layout is built from the output table; these tests check it the other way round: every
topic it names is one the node publishes (or an input of the node, or /diagnostics) under the
namespace asked for, checked on the table and on a live SlipNode's publishers over DDS; every
plotted field exists in the message type, the slip-state indices match SLIP_FIELDS; the 3D
views follow the frames of what they show; docs/foxglove_layout.json is the generated layout.
"""
import json
import os
import re
from pathlib import Path

import pytest

from cli_in_process import cli
from plow_slip_ros.errors import InputError
from plow_slip_ros.formats.files import dumps
from plow_slip_ros.pipeline.outputs import DIAGNOSTICS_TOPIC, INPUT_TOPICS, OUTPUTS
from plow_slip_ros.pipeline.records import SLIP_FIELDS
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.tools.foxglove import (
    foxglove_layout, layout_topics, normalize_namespace, output_topic)
from ros_domain import allocate

ROOT = Path(__file__).resolve().parent.parent
DOCS_LAYOUT = ROOT / 'docs' / 'foxglove_layout.json'
NAMESPACES = {'': '', 'tractor1': '/tractor1', '/fleet/t_2': '/fleet/t_2'}
DOMAIN = allocate('test_foxglove')


def layout_leaves(node):
    """Panel ids at the leaves of a Foxglove layout tree."""
    if isinstance(node, str):
        return [node]
    return layout_leaves(node['first']) + layout_leaves(node['second'])


def node_topics(ns, node_name='plow_slip'):
    """{topic: message type} of what the node publishes (the table) and subscribes to."""
    topics = {f'{ns}/{node_name}/{row.name}': row.msgtype for row in OUTPUTS.values()}
    topics.update({f'{ns}/{topic}': msgtype for topic, msgtype in INPUT_TOPICS.values()})
    topics[DIAGNOSTICS_TOPIC] = 'diagnostic_msgs/msg/DiagnosticArray'
    return topics


def test_docs_layout_is_the_generated_one():
    assert DOCS_LAYOUT.read_text(encoding='utf-8') == dumps(foxglove_layout()) + '\n', \
        'regenerate: plow-slip foxglove-layout -o docs/foxglove_layout.json'


@pytest.mark.parametrize('namespace', sorted(NAMESPACES))
@pytest.mark.parametrize('kind', ['wheeled', 'tracked'])
def test_every_topic_of_the_layout_is_one_of_the_node(namespace, kind):
    ns = NAMESPACES[namespace]
    layout = foxglove_layout(namespace, kind=kind)
    topics = node_topics(ns)
    assert layout_topics(layout) <= set(topics), layout_topics(layout) - set(topics)
    panels = layout['configById']
    assert sorted(layout_leaves(layout['layout'])) == sorted(panels)
    assert {pid.split('!')[0] for pid in panels} == {
        '3D', 'Plot', 'DiagnosticSummary', 'DiagnosticStatusPanel'}
    shown = {}
    for pid, config in panels.items():
        if pid.startswith('3D!'):
            shown.update({t: config['followTf'] for t, c in config['topics'].items()
                          if c.get('visible')})
        elif pid.startswith('Plot!'):
            for path in config['paths']:
                topic, field = re.fullmatch(r'(/[\w/]+)\.(.+)', path['value']).groups()
                index = re.fullmatch(r'data\[(\d+)\]', field)
                if topics[topic] == 'std_msgs/msg/Float64MultiArray':
                    assert topic == f'{ns}/plow_slip/slip_state'
                    assert path['label'].split()[0] == SLIP_FIELDS[int(index.group(1))]
                else:
                    assert field == 'data' and topics[topic] == 'std_msgs/msg/Float64'
                shown[topic] = 'plot'
        else:
            assert config['topicToRender'] == DIAGNOSTICS_TOPIC
    assert shown[f'{ns}/plow_slip/predicted_path'] == 'odom'
    assert shown[f'{ns}/odom'] == 'odom'
    assert shown[f'{ns}/plow_slip/markers'] == 'base_link'
    control = {'wheeled': 'steering_angle_correction',
               'tracked': 'track_speed_ratio_correction'}[kind]
    assert {f'{ns}/plow_slip/{name}' for name in (
        'slip_state', 'curvature_correction', 'heading_offset', control)} <= set(shown)


def test_frames_node_name_and_hardware_id_follow_the_settings():
    settings = Settings.from_flat({'frames.odom': 'map', 'frames.base_link': 'chassis',
                                   'diagnostics.hardware_id': 'hitch_dyno'})
    layout = foxglove_layout('t1', node_name='slip_left', settings=settings)
    panels = layout['configById']
    assert panels['3D!path_map']['followTf'] == 'map'
    assert panels['3D!markers_chassis']['followTf'] == 'chassis'
    assert '/t1/slip_left/markers' in panels['3D!markers_chassis']['topics']
    status = panels['DiagnosticStatusPanel!slip_left']
    assert (status['selectedName'], status['selectedHardwareId']) == (
        'slip_left: solver', 'hitch_dyno')


def test_bad_names_are_refused():
    for bad in ('bad ns', '1st', 'a//b', 'a/', '~/x', 'a-b'):
        with pytest.raises(InputError):
            normalize_namespace(bad)
    with pytest.raises(InputError):
        foxglove_layout(node_name='bad name')
    with pytest.raises(InputError):
        foxglove_layout(kind='hovercraft')
    with pytest.raises(InputError, match='not an output'):
        output_topic('no_such_output')


def test_the_layout_names_what_a_live_node_publishes():
    """A SlipNode in /tractor1 over DDS: the layout's node topics are its publishers."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from plow_slip_ros.formats.params_file import read_parameter_file
    from plow_slip_ros.ros.node import SlipNode
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    flat = read_parameter_file(ROOT / 'config' / 'tracked.yaml')
    node = SlipNode(context=context, parameter_overrides=[Parameter(k, value=v)
                                                          for k, v in flat.items()],
                    cli_args=['--ros-args', '-r', '__ns:=/tractor1'])
    try:
        published = dict(node.get_publisher_names_and_types_by_node('plow_slip', '/tractor1'))
        subscribed = dict(node.get_subscriber_names_and_types_by_node('plow_slip',
                                                                      '/tractor1'))
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    layout = foxglove_layout('tractor1', kind='tracked')
    types = node_topics('/tractor1')
    for topic in layout_topics(layout):
        where = subscribed if topic == '/tractor1/odom' else published
        assert where.get(topic) == [types[topic]], topic


def test_cli_writes_the_layout_for_a_namespace(tmp_path):
    out = tmp_path / 'layout.json'
    rc, stdout, stderr = cli('foxglove-layout', '--namespace', 'tractor1', '--config', 'tracked',
                             '-o', str(out))
    assert (rc, stderr) == (0, '')
    assert json.loads(out.read_text(encoding='utf-8')) == foxglove_layout('tractor1',
                                                                          kind='tracked')
    rc, stdout, _ = cli('foxglove-layout')
    assert rc == 0 and json.loads(stdout) == foxglove_layout()


def test_cli_refuses_a_bad_namespace_in_one_line_without_a_file(tmp_path):
    out = tmp_path / 'layout.json'
    rc, stdout, stderr = cli('foxglove-layout', '--namespace', 'two words', '-o', str(out))
    assert rc == 2 and not out.exists() and not stdout
    assert len(stderr.strip().splitlines()) == 1 and 'namespace' in stderr
