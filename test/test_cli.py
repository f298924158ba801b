"""The plow-slip CLI: JSON shapes and every bad-input path (exit 2, one line, no output)."""
import json
import math
import subprocess
import sys

import pytest

from figure_checks import assert_readable
from install_space import executable
from plow_slip_ros.cli.main import main
from ros_domain import allocate

PLOW_SLIP = executable('plow-slip')


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_solve_json_fields(capsys):
    rc, out, err = run(capsys, 'solve', '--plow-force', '12000', '--json', '--feedforward')
    assert rc == 0 and not err
    d = json.loads(out)
    for key in ('status', 'longitudinal_slip', 'lateral_slip', 'yaw_rate_per_speed',
                'curvature', 'radius', 'drift_angle', 'pole', 'side_loads', 'residual_norm'):
        assert key in d
    assert d['status'] == 'ok' and set(d['side_loads']) == {'left', 'right'}
    assert set(d['pole']) == {'x', 'y'}
    assert d['radius'] == pytest.approx(1.0 / d['curvature'], abs=1e-3)   # radius to 1 mm
    ff = d['feedforward']
    assert ff['kind'] == 'steering_angle' and ff['value'] > 0.0   # the unit turns right
    # the heading offset is -psi, psi the drift angle left with the control applied
    _, out, _ = run(capsys, 'solve', '--plow-force', '12000', '--json',
                    '--set', f"control.steering_angle={ff['value']!r}")
    applied = json.loads(out)
    assert abs(applied['drift_angle']) > 1e-4
    assert ff['heading_offset'] == pytest.approx(-applied['drift_angle'], rel=1e-6, abs=1e-9)


def test_solve_straight_has_null_radius_and_pole(capsys):
    rc, out, _ = run(capsys, 'solve', '--config', 'tracked', '--hitch-force', '-10000', '0',
                     '--hitch-point', '-1.3', '0', '--json')
    d = json.loads(out)
    assert rc == 0 and d['radius'] is None and d['pole'] is None
    assert abs(d['yaw_rate_per_speed']) < 1e-12


def test_feedforward_value_fed_back_gives_zero_yaw(capsys):
    _, out, _ = run(capsys, 'solve', '--config', 'tracked', '--plow-force', '15000', '--json',
                    '--feedforward')
    value = json.loads(out)['feedforward']['value']
    _, out, _ = run(capsys, 'solve', '--config', 'tracked', '--plow-force', '15000', '--json',
                    '--set', f'control.track_speed_ratio={value!r}')
    assert abs(json.loads(out)['yaw_rate_per_speed']) < 1e-7


def test_limit_exceeded_exit_1_with_nulls(capsys):
    rc, out, _ = run(capsys, 'solve', '--hitch-force', '-60000', '0', '--json')
    d = json.loads(out)
    assert rc == 1 and d['status'] == 'limit_exceeded' and d['curvature'] is None


def test_hodograph_json(capsys, tmp_path):
    png = tmp_path / 'h.png'
    rc, out, _ = run(capsys, 'hodograph', '--config', 'tracked', '--directions', '12',
                     '--json', '--plot', str(png))
    d = json.loads(out)
    assert rc == 0 and len(d['samples']) == 12 and len(d['point']) == 2
    back = next(s for s in d['samples'] if abs(s['direction'] - math.pi) < 1e-9)
    assert back['p_max'] == pytest.approx(d['translational_limit'], rel=1e-6)
    assert all(s['p_max'] <= d['translational_limit'] * 1.25 for s in d['samples'])
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_trajectory_json(capsys):
    rc, out, _ = run(capsys, 'trajectory', '--plow-force', '12000', '--distance', '10',
                     '--step', '2', '--json')
    d = json.loads(out)
    assert rc == 0 and [p['s'] for p in d['points']] == [0, 2, 4, 6, 8, 10]
    last = d['points'][-1]
    assert last['y'] == pytest.approx(d['curvature'] * 100 / 2 + 10 * d['drift_angle'],
                                      rel=0.05)


@pytest.mark.parametrize('argv, needle', [
    (['solve', '--plow-force', '1', '--set', 'tractor.mas=3'], 'tractor.mas'),
    (['solve', '--plow-force', '1', '--set', 'tractor.mass=abc'], 'tractor.mass'),
    (['solve', '--plow-force', '1', '--set', 'tractor.mass=-5'], 'tractor.mass'),
    (['solve', '--plow-force', '1', '--set', 'tractor.kind=boat'], 'tractor.kind'),
    (['solve', '--plow-force', '1', '--set', 'novalue'], 'NAME=VALUE'),
    (['solve', '--plow-force', 'nan'], 'plow force'),
    (['solve', '--plow-force', '-3'], 'plow force'),
    (['solve', '--hitch-force', 'a', 'b'], 'invalid float'),
    (['solve'], 'give the load'),
    (['solve', '--plow-force', '1', '--hitch-force', '1', '1'], 'not both'),
    (['solve', '--config', 'nope.yaml', '--plow-force', '1'], 'nope.yaml'),
    (['hodograph', '--directions', '2'], '--directions'),
    (['trajectory', '--plow-force', '1', '--step', '0'], '--distance'),
    (['frobnicate'], 'invalid choice'),
])
def test_bad_input_one_line_exit_2(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert err.startswith('plow-slip')
    assert 'Traceback' not in err


def test_malformed_config_file(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plow_slip:\n  ros__parameters:\n    tractor: [1, 2\n')
    rc, _, err = run(capsys, 'solve', '--config', str(bad), '--plow-force', '1')
    assert rc == 2 and str(bad) in err and len(err.strip().splitlines()) == 1
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('plow_slip:\n  ros__parameters:\n    tractor:\n      mass: heavy\n')
    rc, _, err = run(capsys, 'solve', '--config', str(wrong), '--plow-force', '1')
    assert rc == 2 and 'tractor.mass' in err


def test_plot_failure_leaves_no_file(capsys, tmp_path):
    target = tmp_path / 'missing_dir' / 'sub' / 'h.png'
    target.parent.parent.mkdir()
    target.parent.write_text('a file where a folder is needed')
    rc, _, err = run(capsys, 'hodograph', '--directions', '8', '--plot', str(target))
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert not target.exists()


def test_bad_output_paths_are_bad_input(capsys, tmp_path):
    """An OSError on a path the user named is exit 2, one line naming the path."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    for argv in (['paper-figures', '--out', str(blocker / 'figs')],
                 ['trajectory', '--plow-force', '12000', '--distance', '4', '--plot',
                  str(blocker / 't.png')],
                 ['simulate', '--scenario', 'symmetric_control', '--duration', '0.2', '-o',
                  str(blocker / 'bag')]):
        rc, _, err = run(capsys, *argv)
        assert rc == 2, (argv, err)
        assert err.startswith('plow-slip: error: ') and err.count('\n') == 1, err
        assert str(blocker) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a_file']


def test_internal_error_is_exit_1_one_line(capsys, monkeypatch):
    """A bare ValueError from the core is a bug, not bad input: exit 1, no traceback."""
    import plow_slip_ros.model

    def broken(*args, **kwargs):
        raise ValueError('an internal inconsistency')
    monkeypatch.setattr(plow_slip_ros.model, 'solve', broken)
    rc, out, err = run(capsys, 'solve', '--plow-force', '12000')
    assert rc == 1 and out == ''
    assert err.splitlines() == ['plow-slip: internal error: ValueError: an internal '
                                'inconsistency (run with --debug for the traceback)']
    rc, _, err = run(capsys, '--debug', 'solve', '--plow-force', '12000')
    assert rc == 1
    assert err.startswith('Traceback (most recent call last):') and 'def broken' not in err
    assert 'in broken' in err
    assert err.splitlines()[-1] == ('plow-slip: internal error: ValueError: an internal '
                                    'inconsistency')


def test_debug_shows_the_traceback_of_an_input_error(capsys):
    rc, _, err = run(capsys, '--debug', 'solve', '--plow-force', '-3')
    assert rc == 2 and 'Traceback (most recent call last):' in err
    assert err.splitlines()[-1].startswith('plow-slip: error: ') and 'plow force' in err


def test_help_exits_0(capsys):
    rc, out, _ = run(capsys, '--help')
    assert rc == 0
    for name in ('solve', 'hodograph', 'trajectory', 'paper-figures', 'demo', 'simulate',
                 'play', 'replay', 'evaluate', 'node'):
        assert name in out


def test_python_m_cli_is_plow_slip():
    p = subprocess.run([sys.executable, '-m', 'plow_slip_ros.cli', 'simulate', '--list'],
                       capture_output=True, text=True, timeout=120)
    q = subprocess.run([str(PLOW_SLIP), 'simulate', '--list'], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == q.returncode == 0 and p.stdout == q.stdout and p.stdout
    bad = subprocess.run([sys.executable, '-m', 'plow_slip_ros.cli', 'frobnicate'],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize('argv', [['solve', '--set', 'x.y=1', '--plow-force', '1'],
                                  ['solve', '--hitch-force', 'x', '1'],
                                  ['replay', '/nonexistent/bag', '-o', '/tmp/never']])
def test_subprocess_never_prints_a_traceback(argv):
    p = subprocess.run([str(PLOW_SLIP), *argv], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert 'Traceback' not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_node_subcommand_passes_ros_args_and_exits_cleanly(tmp_path):
    import os
    import signal
    import time
    env = dict(os.environ, ROS_DOMAIN_ID=str(allocate('test_cli')),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    p = subprocess.Popen([str(PLOW_SLIP), 'node', '--ros-args', '--params-file',
                          'config/wheeled.yaml', '-p', 'cycle.rate:=10.0'],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        line = ''
        while 'wheeled tractor' not in line:
            assert time.monotonic() < deadline and p.poll() is None, line
            line = p.stdout.readline()
    finally:
        p.send_signal(signal.SIGINT)
    assert p.wait(timeout=20) == 0


def test_replay_progress_bar_only_on_a_terminal(tmp_path):
    """On a pseudo-terminal the replay draws a progress bar on stderr; piped, it is quiet."""
    import os
    import pty
    from plow_slip_ros.sim import simulate
    bag = tmp_path / 'bag'
    simulate('symmetric_control', 3.0, 1, bag)
    piped = subprocess.run([str(PLOW_SLIP), 'replay', str(bag), '-o', str(tmp_path / 'a')],
                           capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0 and 'replay [' not in piped.stderr
    pid, fd = pty.fork()
    if pid == 0:   # the child: stdin/stdout/stderr are the pseudo-terminal
        os.execv(str(PLOW_SLIP), [str(PLOW_SLIP), 'replay', str(bag), '-o',
                                  str(tmp_path / 'b')])
    chunks = []
    while True:
        try:
            data = os.read(fd, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    _, status = os.waitpid(pid, 0)
    text = b''.join(chunks).decode('utf-8', 'replace')
    assert os.WEXITSTATUS(status) == 0
    assert 'replay [' in text and '100.0 %' in text


def test_scenario_list_is_the_simulators():
    """The parser's light scenario table is the simulator's and the evaluation's."""
    from plow_slip_ros.cli.scenario_list import DEFAULT_SCENARIOS, SCENARIO_NAMES
    from plow_slip_ros.sim import scenario_names
    from plow_slip_ros.tools.evaluate import DEFAULT_SCENARIOS as EVALUATED
    assert SCENARIO_NAMES == scenario_names()
    assert DEFAULT_SCENARIOS == EVALUATED


@pytest.mark.parametrize('argv', [['--help'], ['solve', '--plow-force', '12000'],
                                  ['evaluate', '--help'], ['demo', '--help']])
def test_start_up_imports_no_simulator(argv):
    """``--help`` and ``solve`` do not import the simulator, scipy or the replay tools."""
    code = ('import sys\nfrom plow_slip_ros.cli.main import main\n'
            f'rc = main({argv!r})\n'
            "heavy = sorted(m for m in ('plow_slip_ros.sim.scenarios', 'scipy', 'matplotlib',"
            " 'numba',"
            " 'plow_slip_ros.tools.replay', 'plow_slip_ros.tools.evaluate')"
            " if m in sys.modules)\n"
            "print('HEAVY', heavy, rc)\n")
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=120)
    last = p.stdout.strip().splitlines()[-1]
    assert last == 'HEAVY [] 0', (last, p.stderr)


def test_help_of_a_command_lists_its_options(capsys):
    """The lazy parser still builds the called command in full."""
    rc, out, _ = run(capsys, 'evaluate', '--help')
    assert rc == 0 and '--retune' in out and 'field_crawler_offset_plow' in out


@pytest.mark.parametrize('config, force', [('wheeled', '12000'), ('tracked', '15000')])
def test_solve_text_and_json_agree_in_si_units(capsys, config, force):
    """Every number of the text is the JSON's, with its SI unit, at 9 decimals at most."""
    import re
    argv = ('solve', '--config', config, '--plow-force', force, '--feedforward')
    _, text, _ = run(capsys, *argv)
    _, out, _ = run(capsys, *argv, '--json')
    d = json.loads(out)
    assert 'deg' not in text
    units = d['units']
    assert units['drift_angle'] == 'rad' and units['feedforward.heading_offset'] == 'rad'
    assert d['feedforward']['unit'] == ('rad' if config == 'wheeled' else '1')
    lines = {line[:21].strip(): line[21:] for line in text.splitlines()}
    assert lines['drift angle'] == f"{d['drift_angle']:.9f} rad"
    assert lines['yaw rate per speed'] == f"{d['yaw_rate_per_speed']:.9f} 1/m"
    assert lines['longitudinal slip'] == f"{d['longitudinal_slip']:.9f}"
    ff = d['feedforward']
    unit = ' rad' if ff['unit'] == 'rad' else ''
    assert lines['feed-forward'].startswith(f"{ff['kind']} {ff['value']:.9f}{unit}, heading "
                                            f"offset {ff['heading_offset']:.9f} rad")
    for key in ('longitudinal_slip', 'lateral_slip', 'yaw_rate_per_speed', 'drift_angle'):
        assert d[key] == round(d[key], 9)
    assert all(len(m) <= 9 for m in re.findall(r'\.(\d+)', text))


# -- figures: each with its legend, its labels and units ------------------------------------
def test_hodograph_figure_has_the_star_on_the_curve_and_a_legend():
    import math as m
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.model.limits import LimitAnalysis
    from plow_slip_ros.pipeline.config import load_params
    from plow_slip_ros.tools import plots
    tracked = load_params(preset_path('tracked'))
    params = tracked.replace(**{'soil.left.mu_y': tracked.soil_left.mu_x,   # isotropic
                                'soil.right.mu_y': tracked.soil_right.mu_x})
    point = (params.plow.x, params.plow.y)
    h = LimitAnalysis(params).hodograph(point, 36)
    fig = plots.hodograph_figure([('isotropic', h)], 'test')
    assert_readable(fig)
    ax = fig.axes[0]
    star = next(line for line in ax.get_lines() if line.get_marker() == '*')
    x, y = star.get_xdata()[0], star.get_ydata()[0]
    t_c = m.atan2(point[1], point[0])   # from C towards K: a pull backwards
    assert m.atan2(y, x) == pytest.approx(t_c)    # on the line of action through C
    assert m.hypot(x, y) == pytest.approx(h.translational_limit / 1000.0)
    # the limit along that direction is the translational limit (the star is on the
    # isotropic curve; an anisotropic soil is 0.4 % weaker there: the lateral part meets mu_y)
    p_max = LimitAnalysis(params).limit_load(point, t_c)[0].p_max
    assert p_max == pytest.approx(h.translational_limit, rel=1e-3)
    assert ax.get_aspect() == 1.0
    plots.plt.close(fig)


def test_trajectory_figure_explains_the_straight_line_one():
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.model import solve
    from plow_slip_ros.model.trajectory import Pose2D, predict_path
    from plow_slip_ros.pipeline.config import load_params
    from plow_slip_ros.tools import plots
    from plow_slip_ros.tools.paper_claims import fig5_cases
    paths = []
    for label, (prm, load) in fig5_cases(load_params(preset_path('wheeled'))).items():
        state = solve(prm, load)
        paths.append((label, predict_path(state, Pose2D(), 50.0, 1.0), state))
    fig = plots.trajectory_figure(paths, 'test')
    assert_readable(fig)
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert any('crabs at the drift angle' in t.get_text() for t in ax.texts)
    labels = ax.get_legend_handles_labels()[1]
    assert sum('drift line' in label for label in labels) == len(paths)
    plots.plt.close(fig)


def test_replay_report_is_readable_and_marks_the_soil_change(tmp_path):
    from pathlib import Path
    from plow_slip_ros.cli.replay import bag_events
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_node_config
    from plow_slip_ros.tools import plots
    from plow_slip_ros.tools.replay import Series, replay
    bag = Path(__file__).resolve().parent.parent / 'bags' / 'wheeled_soil_change'
    params, settings = load_node_config(preset_path('wheeled'), {})
    series = Series()
    replay(bag, None, params, settings, series=series)
    events = bag_events(str(bag), series)
    assert list(events) == ['soil change (x = 50 m)']
    t = events['soil change (x = 50 m)']
    i = next(i for i, x in enumerate(series.odom_x) if x >= 50.0)
    assert t == series.odom_t[i] and 15.0 < t < 40.0
    assert series.soil_t and len(series.soil_force) == len(series.soil_t)
    fig = plots.replay_report(series, 'replay of wheeled_soil_change', events=events)
    assert_readable(fig)
    path_ax = fig.axes[0]
    assert path_ax.get_aspect() == 1.0
    # the scale is the measured path's, whatever a prediction does
    lo, hi = path_ax.get_xlim()
    assert lo <= min(series.odom_x) and hi >= max(series.odom_x)
    assert hi - lo < 1.3 * (max(series.odom_x) - min(series.odom_x)) + 2.0
    titles = [ax.get_title() for ax in fig.axes]
    assert any('soil estimate' in t for t in titles)
    for ax in fig.axes[1:]:   # every time panel marks the soil change
        assert any(line.get_xdata()[0] == t for line in ax.get_lines()
                   if line.get_linestyle() == '--' and len(line.get_xdata()) == 2)
    plots.plt.close(fig)


def test_moving_average_known_answer():
    from plow_slip_ros.tools.plots import moving_average
    t = [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]
    y = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    avg = moving_average(t, y, 1.0)   # |t_j - t_i| <= 0.5
    assert avg.tolist() == pytest.approx([1.0, 1.5, 2.0, 3.0, 3.5, 4.0])


# -- the README's generated parts ---------------------------------------------------------
@pytest.mark.parametrize('part', ['synopsis', 'node-parameters'])
def test_readme_part_is_the_codes(part):
    """README.md holds the synopsis and the node parameter table the code makes now
    (``python -m plow_slip_ros.cli.docs --write README.md`` after a change)."""
    from pathlib import Path
    from plow_slip_ros.cli import docs
    text = (Path(__file__).resolve().parent.parent / 'README.md').read_text(encoding='utf-8')
    assert docs.current(text, part) == docs.render(part)


def test_synopsis_has_every_command_and_option():
    from plow_slip_ros.cli import docs
    from plow_slip_ros.cli.main import COMMANDS, build_parser
    text = docs.synopsis()
    parser = build_parser()
    sub = next(a for a in parser._actions if hasattr(a, 'choices') and a.choices)
    for command in COMMANDS:
        assert f'plow-slip {command.name} ' in text
        if command.name == 'node':
            continue
        for action in sub.choices[command.name]._actions:
            for option in action.option_strings:
                if option not in ('-h', '--help'):
                    assert option in text, (command.name, option)
    for name in ('batch', 'calibrate', 'demo', '--quick-tuning', '--retune', '--tuning-length'):
        assert name in text


def test_parameter_table_has_every_node_parameter_and_every_qos_is_read_only():
    from plow_slip_ros.cli import docs
    from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS
    from plow_slip_ros.ros.parameters import READ_ONLY
    rows = {line.split('|')[1].strip().strip('`'): line.split('|')
            for line in docs.node_parameter_table().splitlines()[2:]}
    assert list(rows) == list(NODE_PARAMETER_SPECS)
    for name, cells in rows.items():
        assert (cells[6].strip() == 'yes') == (name in READ_ONLY)
        if name.startswith('qos.'):
            assert cells[6].strip() == 'yes', name
    presets = docs.preset_keys('wheeled') & docs.preset_keys('tracked')
    absent = [n for n in NODE_PARAMETER_SPECS if n not in presets]
    assert absent and all(rows[n][5].strip() == '-' for n in absent)


def test_progress_bar_on_a_terminal_and_one_line_elsewhere():
    import io
    from plow_slip_ros.cli.progress import Bar
    tty = io.StringIO()
    with Bar('evaluation', stream=tty, tty=True) as bar:
        for done in range(1, 5):
            bar(done, 4)
    text = tty.getvalue()
    assert text.startswith('\revaluation [') and '4/4 runs' in text and text.endswith('\n')
    assert '#' * 30 in text
    plain = io.StringIO()
    with Bar('evaluation', stream=plain, tty=False) as bar:
        for done in range(1, 5):
            bar(done, 4)
    lines = plain.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith('evaluation: 4 runs in ')
    assert '\r' not in plain.getvalue()
