"""Errors of the physics core (re-exported from the package's single hierarchy)."""
from plow_slip_ros.errors import InputError, ParameterError, PlowSlipError

__all__ = ['InputError', 'ParameterError', 'PlowSlipError']
