"""Physics core: the quasi-static slip model of the plowing unit (pure numpy/scipy).

Public API (kept stable): :func:`load_params`, :class:`HitchLoad`, :func:`solve` and the
result :class:`SlipState`; plus :class:`Params`, :class:`SlipModel`, :mod:`limits`,
:mod:`trajectory`.
"""
from plow_slip_ros.model.contact import Quadrature
from plow_slip_ros.model.equilibrium import SlipModel, SlipState, model_for, solve
from plow_slip_ros.model.loads import HitchLoad
from plow_slip_ros.model.params import GRAVITY, PARAMETER_SPECS, Params


def load_params(path, overrides=None) -> Params:
    """Read a ROS parameter YAML preset and apply ``overrides`` ({name: value}).

    The file reading lives in :mod:`~plow_slip_ros.formats.params_file`; re-exported because
    users script the model through this one namespace.
    """
    from plow_slip_ros.formats.params_file import load_params as _load
    return _load(path, overrides)


__all__ = ['GRAVITY', 'HitchLoad', 'PARAMETER_SPECS', 'Params', 'Quadrature', 'SlipModel',
           'SlipState', 'load_params', 'model_for', 'solve']
