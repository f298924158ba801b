"""Parameters: the docs/model.md §12 table, validation at the boundary, presets and YAML files."""
import ast
import dataclasses
import math
import re
from pathlib import Path

import pytest
import yaml

import plow_slip_ros.model
from param_files import BAD_FILES, CONFIG, edited, nested, write_bad
from plow_slip_ros.formats.params_file import (
    MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, WRENCH_SENSOR_PARAMETERS, load_yaml_file,
    missing_parameters, read_parameter_file, required_parameters, split_parameters)
from plow_slip_ros.pipeline.config import load_node_config, load_params
from plow_slip_ros.errors import ConfigFileError, ParameterError, PlowSlipError
from plow_slip_ros.model import GRAVITY, PARAMETER_SPECS, HitchLoad, Params
from plow_slip_ros.pipeline.settings import MAX_PATH_POSES, NODE_PARAMETER_SPECS, Settings

NUMERIC = [n for n, s in PARAMETER_SPECS.items() if s.choices is None]
CHOICE = [n for n, s in PARAMETER_SPECS.items() if s.choices is not None]

# docs/model.md §12, every name the ROS parameters, the YAML files and the CLI share
SPEC_NAMES = {
    'tractor.kind', 'tractor.mass', 'tractor.gauge', 'tractor.cog_height', 'tractor.drive',
    'track.length', 'track.width', 'track.x_offset',
    'wheels.cog_to_front_axle', 'wheels.cog_to_rear_axle', 'wheels.front_load_share',
    'wheels.contact_length', 'wheels.contact_width', 'wheels.contact_length_exponent',
    *(f'soil.{side}.{n}' for side in ('left', 'right') for n in (
        'mu_x', 'mu_y', 'lambda_x', 'lambda_y', 'rolling_resistance',
        'contact_length_factor')),
    'field.furrow_side', 'field.roll', 'hitch.x', 'hitch.y',
    'plow.beta', 'plow.landside_force', 'plow.x', 'plow.y',
}


def _inside(name):
    """A valid value different from the default: halfway towards the upper bound."""
    spec = PARAMETER_SPECS[name]
    if spec.choices is not None:
        return next(c for c in spec.choices if c != spec.default)
    return 0.5 * (spec.default + spec.high)


def test_model_md_names_are_all_specified():
    assert SPEC_NAMES <= set(PARAMETER_SPECS)


def test_defaults_roundtrip():
    flat = Params.defaults().to_flat()
    assert set(flat) == set(PARAMETER_SPECS)
    assert flat == {n: s.default for n, s in PARAMETER_SPECS.items()}
    assert Params.from_flat(flat) == Params.defaults()


@pytest.mark.parametrize('name', list(PARAMETER_SPECS))
def test_every_parameter_roundtrips(name):
    value = _inside(name)
    params = Params.from_flat({name: value})
    flat = params.to_flat()
    assert flat[name] == value
    assert type(flat[name]) is type(PARAMETER_SPECS[name].default)
    assert Params.from_flat(flat) == params
    assert params.replace(**{name: PARAMETER_SPECS[name].default}) == Params.defaults()


def test_params_are_frozen_and_hashable():
    params = Params.defaults()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.tractor = None
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.tractor.mass = 1.0
    assert hash(params) == hash(Params.defaults())


def test_weight_is_mass_times_standard_gravity():
    params = Params.from_flat({'tractor.mass': 5000.0})
    assert GRAVITY == 9.80665
    assert params.tractor.weight == pytest.approx(5000.0 * 9.80665, rel=1e-15)


def _assert_names(excinfo, name):
    assert isinstance(excinfo.value, ValueError)
    assert isinstance(excinfo.value, PlowSlipError)
    assert excinfo.value.name == name
    assert name in str(excinfo.value)


def test_unknown_name():
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({'tractor.weight': 4000.0})
    _assert_names(excinfo, 'tractor.weight')


@pytest.mark.parametrize('name', NUMERIC)
@pytest.mark.parametrize('bad', ['1.0', True, False, None, [1.0], math.nan, math.inf, -math.inf])
def test_numeric_rejects_wrong_type_and_non_finite(name, bad):
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({name: bad})
    _assert_names(excinfo, name)


@pytest.mark.parametrize('name', NUMERIC)
def test_numeric_out_of_range(name):
    spec = PARAMETER_SPECS[name]
    for value in (spec.low - 1e-6 * max(1.0, abs(spec.low)) - 1e-9,
                  spec.high + 1e-6 * max(1.0, abs(spec.high)) + 1e-9):
        with pytest.raises(ParameterError) as excinfo:
            Params.from_flat({name: value})
        _assert_names(excinfo, name)


@pytest.mark.parametrize('name', NUMERIC)
def test_int_is_accepted_and_converted(name):
    spec = PARAMETER_SPECS[name]
    candidates = [v for v in range(math.ceil(spec.low), math.floor(spec.high) + 1)]
    if not candidates:
        pytest.skip('no integer inside the range')
    value = min(candidates, key=lambda v: abs(v - spec.default))
    try:
        params = Params.from_flat({name: value})
    except ParameterError as err:   # an integer that breaks a consistency rule
        assert err.name in ('track.width', 'wheels.contact_width', 'field.roll')
        return
    got = params.to_flat()[name]
    assert type(got) is float
    assert got == float(value)


@pytest.mark.parametrize('name', CHOICE)
@pytest.mark.parametrize('bad', ['', 'Wheeled', 'nonsense', 1, None, True])
def test_choice_rejects_other_values(name, bad):
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({name: bad})
    _assert_names(excinfo, name)


@pytest.mark.parametrize('name', CHOICE)
def test_every_choice_accepted(name):
    for choice in PARAMETER_SPECS[name].choices:
        assert Params.from_flat({name: choice}).to_flat()[name] == choice


def test_consistency_track_wider_than_gauge():
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({'tractor.kind': 'tracked', 'tractor.gauge': 1.0, 'track.width': 1.0})
    _assert_names(excinfo, 'track.width')


def test_consistency_wheel_wider_than_gauge():
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({'tractor.gauge': 1.0, 'wheels.contact_width': 1.2})
    _assert_names(excinfo, 'wheels.contact_width')


def test_consistency_roll_that_tips_over():
    # h sin(alpha)/B >= cos(alpha)/2 unloads the upper side: tan(alpha) >= B/(2h)
    h, b = 2.0, 1.0
    alpha = math.atan(b / (2 * h)) + 1e-3
    with pytest.raises(ParameterError) as excinfo:
        Params.from_flat({'tractor.cog_height': h, 'tractor.gauge': b, 'field.roll': alpha})
    _assert_names(excinfo, 'field.roll')
    Params.from_flat({'tractor.cog_height': h, 'tractor.gauge': b, 'field.roll': alpha - 2e-3})


# -- presets and files ------------------------------------------------------------------------
def test_presets_load(tracked, wheeled, config_dir):
    assert tracked.tractor.kind == 'tracked'
    assert wheeled.tractor.kind == 'wheeled'
    assert tracked.tractor.mass == 6600.0
    assert wheeled.field.roll == pytest.approx(0.105)
    assert wheeled.soil_right.contact_length_factor == pytest.approx(1.15)
    # every key of the files is a model parameter and reaches the Params
    for name, params in (('tracked', tracked), ('wheeled', wheeled)):
        flat, _node_own = split_parameters(read_parameter_file(config_dir / f'{name}.yaml'))
        assert set(flat) <= set(PARAMETER_SPECS)
        assert {n.split('.')[0] for n in flat} >= {'tractor', 'soil', 'field', 'plow'}
        got = params.to_flat()
        for key, value in flat.items():
            assert got[key] == value, key


def test_load_params_overrides(config_dir):
    params = load_params(config_dir / 'wheeled.yaml', {'field.roll': 0.0, 'tractor.mass': 4500})
    assert params.field.roll == 0.0
    assert params.tractor.mass == 4500.0 and type(params.tractor.mass) is float
    assert params.soil_right.mu_x == pytest.approx(0.6)   # the file's value stays


def test_the_model_reads_no_files():
    """File reading lives in formats/: model/ imports only model/, errors and numba_cache.

    (numba_cache says where numba keeps the compiled kernels: compile infrastructure that the
    model's and the simulator's kernels share, no parameter or data file.)
    """
    assert not hasattr(plow_slip_ros.model, 'load_params')
    folder = Path(plow_slip_ros.model.__file__).parent
    outside = []
    for path in sorted(folder.glob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            inside = ('plow_slip_ros.model', 'plow_slip_ros.errors', 'plow_slip_ros.numba_cache')
            outside += [f'{path.name}: {n}' for n in names if n.startswith('plow_slip_ros')
                        and not n.startswith(inside)]
    assert not outside


def test_bad_override_is_a_parameter_error(config_dir):
    with pytest.raises(ParameterError) as excinfo:
        load_params(config_dir / 'tracked.yaml', {'tractor.mass': 'heavy'})
    _assert_names(excinfo, 'tractor.mass')
    with pytest.raises(ParameterError) as excinfo:
        load_params(config_dir / 'tracked.yaml', {'tractor.colour': 'red'})
    _assert_names(excinfo, 'tractor.colour')


def _write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    return path


def test_yaml_int_for_float_is_converted(tmp_path):
    path = _write(tmp_path, edited(tractor__mass=5000, tractor__gauge=2, hitch__x=-1,
                                   cycle__rate=20))
    assert read_parameter_file(path)['tractor.mass'] == 5000   # the file holds an int
    assert type(read_parameter_file(path)['tractor.mass']) is int
    params, settings = load_node_config(path)
    assert type(params.tractor.mass) is float and params.tractor.mass == 5000.0
    assert type(params.tractor.gauge) is float and params.tractor.gauge == 2.0
    assert params.hitch.x == -1.0
    assert type(settings.cycle_rate) is float and settings.cycle_rate == 20.0
    assert load_params(path) == params


@pytest.mark.parametrize('top', ['plow_slip', '/plow_slip', '/**', '/tractor1/plow_slip',
                                 '/**/plow_slip', '/*/plow_slip', 'plow_*'])
def test_yaml_top_keys(tmp_path, top):
    path = _write(tmp_path, edited(top=top, tractor__mass=4100.0))
    assert load_params(path).tractor.mass == 4100.0


@pytest.mark.parametrize('top', ['/**', 'slip_left', '/slip_left'])
def test_yaml_top_keys_of_a_renamed_node(tmp_path, top):
    path = _write(tmp_path, edited(top=top, tractor__mass=4100.0))
    assert load_params(path, node_name='slip_left').tractor.mass == 4100.0


def test_yaml_top_keys_in_a_namespace(tmp_path):
    left = _write(tmp_path, edited(top='/left/plow_slip'), 'left.yaml')
    assert read_parameter_file(left, namespace='/left')['tractor.mass'] == 4000.0
    for namespace in ('/', '/right'):
        with pytest.raises(ConfigFileError, match='no section for node'):
            read_parameter_file(left, namespace=namespace)
    for path in (CONFIG / 'wheeled.yaml', CONFIG / 'tracked.yaml'):
        for namespace in ('/', '/left', '/a/b'):
            assert read_parameter_file(path, namespace=namespace) == read_parameter_file(path)
    with pytest.raises(ConfigFileError, match='no section for node /left/slip_left'):
        read_parameter_file(left, node_name='slip_left', namespace='/left')


def test_sections_merge_wildcard_first(tmp_path):
    text = (f'plow_slip:\n  ros__parameters:\n    tractor:\n      mass: 4300.0\n'
            f'{edited()}other_node:\n  ros__parameters:\n    tractor:\n      mass: 1.0\n')
    assert load_params(_write(tmp_path, text)).tractor.mass == 4300.0


def test_the_presets_are_complete_and_keyed_for_every_node(config_dir):
    for name in ('wheeled', 'tracked'):
        doc = yaml.safe_load((config_dir / f'{name}.yaml').read_text())
        assert list(doc) == ['/**']
        flat = read_parameter_file(config_dir / f'{name}.yaml')
        assert missing_parameters(flat) == []
        assert set(required_parameters(name)) <= set(flat)


def test_required_parameters():
    groups = {'tractor', 'hitch', 'plow', 'wrench_sensor'}
    for kind, gear, other in (('wheeled', 'wheels', 'track'), ('tracked', 'track', 'wheels')):
        names = required_parameters(kind)
        assert {n.split('.')[0] for n in names} == groups | {gear}
        assert set(names) >= {n for n in PARAMETER_SPECS if n.split('.')[0] in groups | {gear}}
        assert not any(n.startswith(other + '.') for n in names)
    assert set(WRENCH_SENSOR_PARAMETERS) == {n for n in NODE_PARAMETER_SPECS
                                             if n.startswith('wrench_sensor.')}
    assert {n.split('.')[0] for n in required_parameters(None)} == groups
    assert 'tractor.kind' in missing_parameters({})


def test_without_a_file_the_table_defaults_are_explicit():
    """Only a program that passes no file gets the table defaults; a file must be complete."""
    assert load_params() == Params.defaults()
    assert load_params(None, {}) == Params.defaults()


def test_missing_file(tmp_path):
    path = tmp_path / 'nowhere.yaml'
    with pytest.raises(ConfigFileError) as excinfo:
        load_params(path)
    assert str(path) in str(excinfo.value)
    assert isinstance(excinfo.value, PlowSlipError)


@pytest.mark.parametrize('text', [
    '/**:\n  ros__parameters:\n    tractor: [mass: 1\n',   # unclosed flow sequence
    'a: b: c\n',
    'key: "unterminated\n',
    '\tkind: tracked\n',
    '/**:\n  ros__parameters:\n    a: 1\n---\n/**:\n  ros__parameters:\n    a: 2\n',
])
def test_malformed_yaml(tmp_path, text):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigFileError) as excinfo:
        load_params(path)
    assert str(path) in str(excinfo.value)


@pytest.mark.parametrize('text', ['- 1\n- 2\n', '42\n', '', '/**:\n  ros__parameters: 3\n'])
def test_yaml_not_a_mapping(tmp_path, text):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigFileError) as excinfo:
        load_params(path)
    assert str(path) in str(excinfo.value)


def test_not_utf8(tmp_path):
    path = tmp_path / 'latin1.yaml'
    path.write_bytes(edited().encode() + b'# caf\xe9\n')
    with pytest.raises(ConfigFileError, match='not UTF-8'):
        load_params(path)


@pytest.mark.parametrize('name', list(BAD_FILES))
def test_bad_files_are_one_line_config_file_errors(tmp_path, name):
    """Every bad file kind: a ConfigFileError naming the file and the reason, on one line."""
    path, reason = write_bad(tmp_path, name)
    for read in (load_params, load_node_config):
        with pytest.raises(ConfigFileError) as excinfo:
            read(path)
        message = str(excinfo.value)
        assert message.startswith(f'config file {path}: ')
        assert reason in message, message
        assert '\n' not in message and len(message) < 400 + len(str(path))


@pytest.mark.parametrize('name', ['recursive_alias', 'alias_bomb', 'too_deep', 'too_large'])
def test_unsafe_yaml_is_refused_by_the_loader_itself(tmp_path, name):
    path, reason = write_bad(tmp_path, name)
    with pytest.raises(ConfigFileError, match=reason):
        load_yaml_file(path)


def test_loader_limits_are_the_documented_ones(tmp_path):
    ok = _write(tmp_path, nested(MAX_DEPTH - 4), 'ok.yaml')
    assert read_parameter_file(ok)
    deep = _write(tmp_path, nested(MAX_DEPTH), 'deep.yaml')
    with pytest.raises(ConfigFileError, match='deeper than'):
        load_yaml_file(deep)
    many = _write(tmp_path, '[' + ', '.join(['1'] * (MAX_NODES + 1)) + ']\n', 'many.yaml')
    assert many.stat().st_size < MAX_FILE_BYTES
    with pytest.raises(ConfigFileError, match=f'more than {MAX_NODES} YAML nodes'):
        load_yaml_file(many)
    exact = _write(tmp_path, '# ' + 'x' * (MAX_FILE_BYTES - 3) + '\n' + '42\n', 'big.yaml')
    with pytest.raises(ConfigFileError, match='larger than'):
        load_yaml_file(exact)


def test_invalid_value_in_file_names_path_and_parameter(tmp_path):
    path = _write(tmp_path, edited(tractor__mass=-5.0))
    with pytest.raises(ConfigFileError) as excinfo:
        load_params(path)
    assert str(path) in str(excinfo.value)
    assert 'tractor.mass' in str(excinfo.value)


def test_unknown_names_in_file_are_all_named(tmp_path):
    path = _write(tmp_path, edited(soil__left__friction=0.5, tractor__colour=1.0))
    with pytest.raises(ConfigFileError) as excinfo:
        load_params(path)
    assert str(path) in str(excinfo.value)
    assert 'soil.left.friction' in str(excinfo.value)
    assert 'tractor.colour' in str(excinfo.value)


def test_missing_tractor_parameters_are_all_named(tmp_path):
    drop = ['tractor.mass', 'wheels.contact_length', 'plow.x', 'wrench_sensor.x']
    path = _write(tmp_path, edited(drop=drop))
    with pytest.raises(ConfigFileError) as excinfo:
        load_node_config(path)
    assert all(name in str(excinfo.value) for name in drop)
    # the other running gear's group and the soil are not the tractor's own: defaults stand
    assert load_params(_write(tmp_path, edited(drop=['soil.left.mu_x']), 'soil.yaml'))
    assert load_node_config(path, complete=False)[0].tractor.mass == Params.defaults(
    ).tractor.mass


def test_horizon_over_spacing_is_capped():
    assert Settings().prediction_horizon / Settings().prediction_spacing <= MAX_PATH_POSES
    at_cap = Settings.from_flat({'prediction.horizon': MAX_PATH_POSES * 0.25,
                                 'prediction.spacing': 0.25})
    assert at_cap.prediction_horizon == 500.0
    with pytest.raises(ParameterError) as excinfo:
        Settings.from_flat({'prediction.horizon': 1000.0, 'prediction.spacing': 0.01})
    assert 'prediction.horizon' in str(excinfo.value)
    assert 'prediction.spacing' in str(excinfo.value)
    with pytest.raises(ParameterError):
        Settings(prediction_horizon=100.0, prediction_spacing=0.01)
    with pytest.raises(ParameterError):   # a change of one of them against the other
        Settings.from_flat({'prediction.spacing': 0.01}, base=Settings())


def test_range_messages_print_short_numbers():
    for value in (10.0 ** 300, 10 ** 300, 10 ** 400, -1e-300, 123456.789123):
        with pytest.raises(ParameterError) as excinfo:
            Params.from_flat({'tractor.mass': value})
        message = str(excinfo.value)
        assert len(message) < 120 and not re.search(r'\d{12}', message), message


def test_directory_is_not_a_file(tmp_path):
    with pytest.raises(ConfigFileError):
        load_params(tmp_path)


# -- loads (docs/model.md §1) ---------------------------------------------------------------------
def test_hitch_moment_about_c():
    load = HitchLoad(force=(-10000.0, 700.0), point=(-1.5, -0.3), torque=50.0)
    assert load.moment_about_c == pytest.approx(-1.5 * 700.0 - (-0.3) * (-10000.0) + 50.0)


@pytest.mark.parametrize('force, point, torque', [
    ((math.nan, 0.0), (0.0, 0.0), 0.0), ((0.0, 0.0), (math.inf, 0.0), 0.0),
    ((0.0, 0.0), (0.0, 0.0), math.nan), (('a', 0.0), (0.0, 0.0), 0.0),
    ((1.0,), (0.0, 0.0), 0.0), ((0.0, 0.0), None, 0.0)])
def test_hitch_load_rejects_bad_input(force, point, torque):
    from plow_slip_ros.errors import InputError
    with pytest.raises(InputError):
        HitchLoad(force=force, point=point, torque=torque)


@pytest.mark.parametrize('furrow, sign', [('right', 1.0), ('left', -1.0)])
def test_plow_force(furrow, sign):
    beta, r_o, p = 0.3, 500.0, 12000.0
    params = Params.from_flat({'plow.beta': beta, 'plow.landside_force': r_o,
                               'field.furrow_side': furrow, 'plow.x': -2.5, 'plow.y': -0.25})
    load = HitchLoad.plow(params, p)
    assert load.force[0] == pytest.approx(-p * math.cos(beta))
    assert load.force[1] == pytest.approx(sign * (p * math.sin(beta) - r_o))
    assert load.point == (-2.5, -0.25)
    sized = HitchLoad.plow(params.replace(**{'plow.landside_force': -1.0}), p)
    assert sized.force[1] == pytest.approx(0.0, abs=1e-9)
    assert sized.force[0] == pytest.approx(-p * math.cos(beta))


@pytest.mark.parametrize('bad', [-1.0, math.nan, math.inf])
def test_plow_force_rejects_bad_resultant(bad):
    from plow_slip_ros.errors import InputError
    with pytest.raises(InputError):
        HitchLoad.plow(Params.defaults(), bad)


def test_errors_cross_a_process_boundary():
    """A worker's ParameterError/ConfigFileError/BagError reaches the parent as itself
    (concurrent.futures pickles it; a custom __init__ without __reduce__ breaks the pool)."""
    import pickle
    from plow_slip_ros.errors import BagError, ConfigFileError, InputError
    from plow_slip_ros.sim.errors import BagExistsError, UnknownScenarioError
    for err in (ParameterError('observer.time_constant', 'above 60'),
                ConfigFileError('/a/b.yaml', 'no such file'), BagError('/bag', 'truncated'),
                InputError('bad load'), UnknownScenarioError('nope', ['b', 'a']),
                BagExistsError('/out/bag')):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err) and back.args == err.args
