"""Physics core: the quasi-static slip model of the plowing unit (pure numpy/scipy).

Public API (kept stable): :class:`HitchLoad`, :func:`solve` and the result :class:`SlipState`
(with its :class:`SolverRecord`); plus :class:`Params`, :class:`SlipModel`, the running gear
(:func:`running_gear`), :mod:`limits`, :mod:`trajectory`. The model reads no files: a parameter
file is read by :func:`plow_slip_ros.pipeline.config.load_params`.
"""
from plow_slip_ros.model.contact import Quadrature
from plow_slip_ros.model.equilibrium import SlipModel, SlipState, SolverRecord, model_for, solve
from plow_slip_ros.model.loads import HitchLoad
from plow_slip_ros.model.params import GRAVITY, PARAMETER_SPECS, Params
from plow_slip_ros.model.running_gear import RunningGear, TrackedGear, WheeledGear, running_gear

__all__ = ['GRAVITY', 'HitchLoad', 'PARAMETER_SPECS', 'Params', 'Quadrature', 'RunningGear',
           'SlipModel', 'SlipState', 'SolverRecord', 'TrackedGear', 'WheeledGear', 'model_for',
           'running_gear', 'solve']
