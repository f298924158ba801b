"""Shared fixtures of the core tests: the shipped presets and their symmetric variants."""
from pathlib import Path

import pytest

from plow_slip_ros.pipeline.config import load_params

CONFIG_DIR = Path(__file__).resolve().parent.parent / 'config'
SOIL_FIELDS = ('mu_x', 'mu_y', 'lambda_x', 'lambda_y', 'rolling_resistance',
               'contact_length_factor')


def _symmetric(params):
    """Level ground and the left soil under both sides."""
    values = {f'soil.right.{n}': getattr(params.soil_left, n) for n in SOIL_FIELDS}
    values['field.roll'] = 0.0
    return params.replace(**values)


@pytest.fixture(scope='session')
def config_dir():
    """The shipped ``config/`` folder of the source tree."""
    return CONFIG_DIR


@pytest.fixture(scope='session')
def tracked():
    """The tracked preset (config/tracked.yaml)."""
    return load_params(CONFIG_DIR / 'tracked.yaml')


@pytest.fixture(scope='session')
def wheeled():
    """The wheeled preset (config/wheeled.yaml)."""
    return load_params(CONFIG_DIR / 'wheeled.yaml')


@pytest.fixture(scope='session')
def symmetric_tracked(tracked):
    """Tracked preset on level ground, same soil under both tracks."""
    return _symmetric(tracked)


@pytest.fixture(scope='session')
def symmetric_wheeled(wheeled):
    """Wheeled preset on level ground, the land-side soil under all four wheels."""
    return _symmetric(wheeled)


def _mirror(params, load=None):
    """Mirror tractor, soils and load left-right (docs/model.md §11 row 7).

    Swaps soil.left/right and the furrow side, negates the roll, every lateral coordinate and
    the controls; the load's F_y, y_K and T_z change sign.
    """
    flat = params.to_flat()
    values = {}
    for n in SOIL_FIELDS:
        values[f'soil.left.{n}'] = flat[f'soil.right.{n}']
        values[f'soil.right.{n}'] = flat[f'soil.left.{n}']
    values['field.furrow_side'] = 'left' if flat['field.furrow_side'] == 'right' else 'right'
    for name in ('field.roll', 'hitch.y', 'plow.y', 'control.steering_angle',
                 'control.track_speed_ratio'):
        values[name] = -flat[name]
    mirrored = params.replace(**values)
    if load is None:
        return mirrored
    from plow_slip_ros.model import HitchLoad
    return mirrored, HitchLoad(force=(load.force[0], -load.force[1]),
                               point=(load.point[0], -load.point[1]), torque=-load.torque)


@pytest.fixture(scope='session')
def mirror():
    """Function ``mirror(params, load=None)`` giving the left-right mirror image."""
    return _mirror
