"""The node's parameter rules are the CLI's: bad files are one line and exit 2, presets keyed
``/**`` serve renamed and namespaced nodes, integers pass for floats, structure is read-only.

ROS domains 230-232 (other test files use others; 233+ overflow the DDS ports); the nodes here
need no discovery.
"""
import os
import signal
import subprocess
import time

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from param_files import BAD_FILES, CONFIG, edited, preset_flat, write_bad  # noqa: E402
from install_space import executable  # noqa: E402
from plow_slip_ros.errors import ConfigFileError, ParameterError  # noqa: E402
from plow_slip_ros.ros import node as node_module  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402
from plow_slip_ros.ros.parameters import READ_ONLY  # noqa: E402
from ros_domain import allocate  # noqa: E402

SLIP_NODE = executable('slip_node')
PLOW_SLIP = executable('plow-slip')
DOMAIN = allocate('test_node_params')
ENV = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
#: the bad files run as their own process (all of them run through main() in-process)
PROCESS_CASES = ['recursive_alias', 'alias_bomb', 'wrong_top_key', 'no_ros_parameters',
                 'unknown_model_key', 'missing_tractor_key', 'horizon_over_spacing',
                 'mixed_list', 'malformed_yaml']


def _one_line_exit_2(proc, culprit):
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, err)
    assert 'Traceback' not in err and len(err.splitlines()) == 1, err
    assert culprit in err, err


# -- the node as a process -------------------------------------------------------------------
@pytest.mark.parametrize('name', PROCESS_CASES)
def test_slip_node_bad_params_file_is_one_line_exit_2(tmp_path, name):
    path, reason = write_bad(tmp_path, name)
    start = time.monotonic()
    p = subprocess.run([str(SLIP_NODE), '--ros-args', '--params-file', str(path)],
                       capture_output=True, text=True, timeout=60, env=ENV)
    _one_line_exit_2(p, reason)
    assert p.stderr.startswith('slip_node: ')
    assert time.monotonic() - start < 30


@pytest.mark.parametrize('name', PROCESS_CASES)
def test_plow_slip_solve_bad_config_is_one_line_exit_2(tmp_path, name):
    path, reason = write_bad(tmp_path, name)
    p = subprocess.run([str(PLOW_SLIP), 'solve', '--config', str(path), '--plow-force',
                        '12000'], capture_output=True, text=True, timeout=60, env=ENV)
    _one_line_exit_2(p, reason)


@pytest.mark.parametrize('argv, culprit', [
    (['--ros-args', '--params-file', '/nonexistent/params.yaml'], 'no such file'),
    ([], 'tractor.mass'),                                      # no file: no silent tractor
    (['--ros-args', '-p', 'tractor.mass:=5000.0'], 'tractor.gauge'),
    (['--ros-args', '-p'], 'cannot start ROS'),                # rcl's own refusal, one line
])
def test_slip_node_without_a_usable_file(argv, culprit):
    p = subprocess.run([str(SLIP_NODE), *argv], capture_output=True, text=True, timeout=60,
                       env=ENV)
    _one_line_exit_2(p, culprit)


def test_slip_node_help():
    p = subprocess.run([str(SLIP_NODE), '--help'], capture_output=True, text=True, timeout=60,
                       env=ENV)
    assert p.returncode == 0 and p.stderr == ''
    for piece in ('usage: slip_node', '--params-file', 'hitch/wrench', 'odom',
                  '~/steering_correction', '/diagnostics', '__node:=', '__ns:='):
        assert piece in p.stdout, piece


def _first_log_line(argv, wanted):
    """Start slip_node, return its first log line containing ``wanted``, stop it."""
    proc = subprocess.Popen([str(SLIP_NODE), *argv], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        line = ''
        while wanted not in line:
            assert time.monotonic() < deadline and proc.poll() is None, line
            line = proc.stdout.readline()
        return line
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0


@pytest.mark.parametrize('remap, logger', [('__node:=slip_left', '[slip_left]'),
                                           ('__ns:=/left', '[left.plow_slip]')])
def test_renamed_and_namespaced_nodes_read_the_wildcard_preset(remap, logger):
    line = _first_log_line(['--ros-args', '--params-file', str(CONFIG / 'tracked.yaml'),
                            '-r', remap], 'tractor of')
    assert logger in line
    assert 'tracked tractor of 6600 kg' in line   # the preset's, not the table's 4000 kg


def test_integers_for_floats_start_the_node(tmp_path):
    path = tmp_path / 'ints.yaml'
    path.write_text(edited(tractor__mass=4100, cycle__rate=20, hitch__x=-1), encoding='utf-8')
    line = _first_log_line(['--ros-args', '--params-file', str(path), '-p',
                            'prediction.horizon:=40'], 'tractor of')
    assert 'wheeled tractor of 4100 kg' in line


# -- main() and the node in-process ----------------------------------------------------------
@pytest.mark.parametrize('name', list(BAD_FILES))
def test_main_refuses_every_bad_file(tmp_path, capfd, monkeypatch, name):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN))
    path, reason = write_bad(tmp_path, name)
    code = node_module.main(['slip_node', '--ros-args', '--params-file', str(path)])
    out, err = capfd.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and reason in err, err
    assert not rclpy.ok()


@pytest.fixture
def context():
    ctx = Context()
    yield ctx
    ctx.try_shutdown()


def _node(context, *ros_args, files=()):
    rclpy.init(context=context, domain_id=DOMAIN,
               args=['slip_node', '--ros-args', *ros_args])
    return SlipNode(context=context, params_files=[str(f) for f in files])


def test_renamed_node_refuses_a_file_keyed_for_another_name(tmp_path, context):
    path = tmp_path / 'keyed.yaml'
    path.write_text(edited(top='plow_slip'), encoding='utf-8')
    with pytest.raises(ConfigFileError, match='no section for node /slip_left'):
        _node(context, '-r', '__node:=slip_left', '--params-file', str(path), files=[path])


@pytest.mark.parametrize('top, ok', [('/left/plow_slip', True), ('/**/plow_slip', True),
                                     ('/right/plow_slip', False), ('plow_slip', False)])
def test_namespaced_node_reads_its_own_section(tmp_path, context, top, ok):
    path = tmp_path / 'ns.yaml'
    path.write_text(edited(top=top, tractor__mass=4200.0), encoding='utf-8')
    args = ('-r', '__ns:=/left', '--params-file', str(path))
    if not ok:
        with pytest.raises(ConfigFileError, match='no section for node /left/plow_slip'):
            _node(context, *args, files=[path])
        return
    node = _node(context, *args, files=[path])
    try:
        assert node.get_fully_qualified_name() == '/left/plow_slip'
        assert node.processor.params.tractor.mass == 4200.0
    finally:
        node.destroy_node()


def test_cli_args_params_files_are_checked(tmp_path, context):
    path, _ = write_bad(tmp_path, 'unknown_model_key')
    rclpy.init(context=context, domain_id=DOMAIN)
    with pytest.raises(ConfigFileError, match='tractor.colour'):
        SlipNode(context=context, cli_args=['--ros-args', '--params-file', str(path)])


def test_parameter_overrides_must_hold_the_tractor(context):
    rclpy.init(context=context, domain_id=DOMAIN)
    flat = preset_flat('tracked')
    del flat['track.width'], flat['plow.y']
    with pytest.raises(ParameterError) as excinfo:
        SlipNode(context=context,
                 parameter_overrides=[Parameter(k, value=v) for k, v in flat.items()])
    assert 'track.width' in str(excinfo.value) and 'plow.y' in str(excinfo.value)


def test_int_overrides_read_only_and_the_path_cap(context):
    rclpy.init(context=context, domain_id=DOMAIN)
    flat = preset_flat('wheeled')
    flat.update({'tractor.mass': 4100, 'cycle.rate': 25})
    node = SlipNode(context=context,
                    parameter_overrides=[Parameter(k, value=v) for k, v in flat.items()])
    try:
        assert node.processor.params.tractor.mass == 4100.0
        assert node.processor.settings.cycle_rate == 25.0
        assert type(node.processor.settings.cycle_rate) is float
        # an integer at run time too
        assert node.set_parameters([Parameter('tractor.mass', value=4300)])[0].successful
        assert node.processor.params.tractor.mass == 4300.0
        bad = node.set_parameters([Parameter('tractor.mass', value='heavy')])[0]
        # typed: rclpy refuses the type itself (its reason names the types, not the name)
        assert not bad.successful and "expected 'Type.DOUBLE'" in bad.reason
        assert node.processor.params.tractor.mass == 4300.0
        for name in READ_ONLY:
            value = node.get_parameter(name).value
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and 'read-only' in result.reason, name
        assert {'tractor.kind', 'tractor.drive', 'cycle.source', 'frames.odom',
                'frames.base_link', 'frames.hitch', 'frames.imu'} <= set(READ_ONLY)
        cap = node.set_parameters([Parameter('prediction.spacing', value=0.01)])[0]
        assert not cap.successful
        assert 'prediction.horizon' in cap.reason and 'prediction.spacing' in cap.reason
        assert node.processor.settings.prediction_spacing == 0.5
        gone = node.set_parameters([Parameter('hitch.x', Parameter.Type.NOT_SET)])[0]
        assert not gone.successful
        assert node.processor.params.hitch.x == -1.35
    finally:
        node.destroy_node()
