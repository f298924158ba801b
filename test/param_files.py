"""Parameter files for the tests: the shipped presets edited, and one table of bad files.

:data:`BAD_FILES` serves every route that reads a parameter file (the loader, the CLI, the
node as a process), so each kind of bad file is refused the same way everywhere.
"""
from pathlib import Path

import yaml

from plow_slip_ros.formats.params_file import read_parameter_file

CONFIG = Path(__file__).resolve().parent.parent / 'config'


def preset_flat(name='wheeled'):
    """The flat parameters of a shipped preset."""
    return read_parameter_file(CONFIG / f'{name}.yaml')


def nest(flat):
    """``{'a.b': 1}`` -> ``{'a': {'b': 1}}``."""
    tree = {}
    for name, value in flat.items():
        *groups, leaf = name.split('.')
        node = tree
        for g in groups:
            node = node.setdefault(g, {})
        node[leaf] = value
    return tree


def params_text(flat, top='/**'):
    """A ROS parameter file of ``flat`` under the top-level key ``top``."""
    return yaml.safe_dump({top: {'ros__parameters': nest(flat)}}, sort_keys=False)


def edited(name='wheeled', drop=(), top='/**', **changes):
    """The text of a preset with keys dropped and values changed (``a__b`` for ``a.b``)."""
    flat = preset_flat(name)
    for key in drop:
        del flat[key]
    flat.update({k.replace('__', '.'): v for k, v in changes.items()})
    return params_text(flat, top)


def alias_bomb(levels=9, fan=9):
    """Billion laughs: ``fan ** levels`` strings from a few hundred bytes of aliases."""
    lines = ['/**:', '  ros__parameters:', '    l0: &l0 [lol]']
    for i in range(1, levels + 1):
        lines.append(f'    l{i}: &l{i} [' + ', '.join([f'*l{i - 1}'] * fan) + ']')
    return '\n'.join(lines) + '\n'


def nested(depth):
    """A mapping ``depth`` levels deep under ros__parameters."""
    return '/**:\n  ros__parameters:\n' + ''.join(
        '  ' * (i + 2) + f'k{i}:\n' for i in range(depth)) + '  ' * (depth + 2) + 'x: 1\n'


#: name -> (file text, a piece of the one-line reason)
BAD_FILES = {
    'recursive_alias': ('/**:\n  ros__parameters:\n    a: &a {b: *a}\n', 'alias'),
    'alias_bomb': (alias_bomb(), 'alias'),
    'merge_key_alias': ('/**:\n  ros__parameters:\n    a: &a {x: 1}\n    b: {<<: *a}\n',
                        'alias'),
    'too_deep': (nested(40), 'deeper than'),
    'too_large': ('# ' + 'x' * (1 << 20) + '\n' + edited(), 'larger than'),
    'wrong_top_key': (edited(top='other_node'), 'no section for node'),
    'renamed_top_key': (edited(top='plow_slip_left'), 'no section for node'),
    'no_ros_parameters': ('plow_slip:\n  tractor:\n    mass: 4000.0\n', 'ros__parameters'),
    'bare_mapping': ('tractor:\n  mass: 4200.0\n', 'ros__parameters'),
    'extra_top_key': (edited() + 'notes: hello\n', 'ros__parameters'),
    'ros_parameters_not_a_mapping': ('/**:\n  ros__parameters: 3\n', 'must be a mapping'),
    'unknown_model_key': (edited(tractor__colour=1.0), 'tractor.colour'),
    'unknown_soil_key': (edited(soil__left__friction=0.5), 'soil.left.friction'),
    'unknown_node_key': (edited(cycle__speed=3.0), 'cycle.speed'),
    'missing_tractor_key': (edited(drop=['tractor.cog_height']), 'tractor.cog_height'),
    'missing_kind': (edited(drop=['tractor.kind']), 'tractor.kind'),
    'missing_wheels_key': (edited(drop=['wheels.contact_width']), 'wheels.contact_width'),
    'missing_track_key': (edited('tracked', drop=['track.length']), 'track.length'),
    'missing_hitch_key': (edited(drop=['hitch.x']), 'hitch.x'),
    'missing_plow_key': (edited(drop=['plow.landside_force']), 'plow.landside_force'),
    'missing_wrench_sensor_key': (edited(drop=['wrench_sensor.yaw']), 'wrench_sensor.yaw'),
    'value_out_of_range': (edited(tractor__mass=-5.0), 'tractor.mass'),
    'huge_number': (edited(tractor__mass=10 ** 400), 'tractor.mass'),
    'horizon_over_spacing': (edited(prediction__horizon=1000.0, prediction__spacing=0.01),
                             'prediction.spacing'),
    'mixed_list': ('/**:\n  ros__parameters:\n    a: [1, x]\n', 'one type'),
    'null_value': (edited(tractor__mass=None), 'tractor.mass'),
    'malformed_yaml': ('/**:\n  ros__parameters:\n    tractor: [1, 2\n', 'not valid YAML'),
    'empty_file': ('', 'empty file'),
    'a_list': ('- 1\n- 2\n', 'list'),
}


def write_bad(tmp_path, name):
    """Write ``BAD_FILES[name]`` to ``tmp_path/NAME.yaml``: (path, the reason's piece)."""
    text, reason = BAD_FILES[name]
    path = tmp_path / f'{name}.yaml'
    path.write_text(text, encoding='utf-8')
    return path, reason
