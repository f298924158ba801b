"""The Foxglove layout (tools/foxglove.py, ``plow-slip foxglove-layout``) against the node.

The layout is built from the output table; these tests check it the other way round: every
topic it names is one the node publishes (or an input of the node, or /diagnostics) under the
namespace asked for (only the outputs of the tractor kind), checked on the table, on a live
SlipNode's publishers over DDS and, for the replay's /tf and /tf_static, on a replayed bag;
every plotted field exists in the message type, the slip-state and correction indices match
their field lists; the 3D views follow the frames of what they show;
docs/foxglove_layout.json is the generated layout.
"""
import json
import os
import re
from pathlib import Path

import pytest

from cli_in_process import cli
from plow_slip_ros.errors import InputError
from plow_slip_ros.formats.files import dumps
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, INPUT_TOPICS, TF_STATIC_TOPIC, TF_TOPIC, TF_TYPE, correction_fields,
    outputs_for)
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


#: What the bag replay writes besides the node's topics (the node publishes no TF).
REPLAY_TOPICS = {TF_TOPIC: TF_TYPE, TF_STATIC_TOPIC: TF_TYPE}


def node_topics(ns, node_name='plow_slip', kind='wheeled'):
    """{topic: message type} of what a ``kind`` node publishes and subscribes to (+ replay)."""
    topics = {f'{ns}/{node_name}/{row.name}': row.msgtype for row in outputs_for(kind)}
    topics.update({f'{ns}/{topic}': msgtype for topic, msgtype in INPUT_TOPICS.values()})
    topics[DIAGNOSTICS_TOPIC] = 'diagnostic_msgs/msg/DiagnosticArray'
    topics.update(REPLAY_TOPICS)
    return topics


def test_docs_layout_is_the_generated_one():
    assert DOCS_LAYOUT.read_text(encoding='utf-8') == dumps(foxglove_layout()) + '\n', \
        'regenerate: plow-slip foxglove-layout -o docs/foxglove_layout.json'


@pytest.mark.parametrize('namespace', sorted(NAMESPACES))
@pytest.mark.parametrize('kind', ['wheeled', 'tracked'])
def test_every_topic_of_the_layout_is_one_of_the_node(namespace, kind):
    ns = NAMESPACES[namespace]
    layout = foxglove_layout(namespace, kind=kind)
    topics = node_topics(ns, kind=kind)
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
                index = re.fullmatch(r'(data|position)\[(\d+)\]', field)
                if topics[topic] == 'std_msgs/msg/Float64MultiArray':
                    assert topic == f'{ns}/plow_slip/slip_state'
                    assert path['label'].split()[0] == SLIP_FIELDS[int(index.group(2))]
                elif topics[topic] == 'sensor_msgs/msg/JointState':
                    assert topic == f'{ns}/plow_slip/correction' and index.group(1) == 'position'
                    name = correction_fields(kind)[int(index.group(2))]
                    assert name.replace('_', ' ') in path['label']
                    assert path['timestampMethod'] == 'headerStamp'
                else:
                    assert field == 'data' and topics[topic] == 'std_msgs/msg/Float64'
                shown[topic] = 'plot'
        else:
            assert config['topicToRender'] == DIAGNOSTICS_TOPIC
    assert shown[f'{ns}/plow_slip/predicted_path'] == 'odom'
    assert shown[f'{ns}/odom'] == 'odom'
    assert shown[f'{ns}/plow_slip/markers'] in ('base_link', 'odom')   # both views, via /tf
    assert shown[TF_TOPIC] == shown[TF_STATIC_TOPIC] == 'odom'
    assert {f'{ns}/plow_slip/{name}' for name in (
        'slip_state', 'curvature_correction', 'correction')} <= set(shown)
    labels = [p['label'] for c in panels.values() for p in c.get('paths', [])]
    control = {'wheeled': 'steering angle', 'tracked': 'track speed ratio'}[kind]
    assert any(label.startswith(control) for label in labels)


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
    types = node_topics('/tractor1', kind='tracked')
    assert '/tractor1/plow_slip/steering_angle_correction' not in published   # a crawler
    for topic in layout_topics(layout) - set(REPLAY_TOPICS):
        where = subscribed if topic == '/tractor1/odom' else published
        assert where.get(topic) == [types[topic]], topic


def test_the_layout_names_what_a_replayed_bag_holds(tmp_path):
    """Every topic of the layout (no namespace) is in a replayed bag, with its type: /tf too."""
    from rosbags.highlevel import AnyReader
    from plow_slip_ros.sim import simulate
    bag = tmp_path / 'short'
    simulate('crawler_offset_plow', 2.0, 3, bag)
    rc, _, stderr = cli('replay', str(bag), '-o', str(tmp_path / 'out'))
    assert rc == 0, stderr
    with AnyReader([tmp_path / 'out']) as reader:
        held = {c.topic: c.msgtype for c in reader.connections}
    layout = foxglove_layout(kind='tracked')
    assert {t: held.get(t) for t in layout_topics(layout)} == {
        t: node_topics('', kind='tracked')[t] for t in layout_topics(layout)}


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
