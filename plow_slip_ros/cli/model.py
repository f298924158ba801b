# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""Model commands of ``plow-slip``: ``solve``, ``hodograph`` and ``trajectory``.

Exit codes: 0 done, 1 the model found no equilibrium (``solve``, ``trajectory``; the status
is in the output), 2 bad input.

A one-shot command solves a handful of loads, so it runs the numpy reference kernels unless
``PLOW_SLIP_KERNELS`` says otherwise: loading numba and the compiled kernels costs about 0.5 s,
more than the solves themselves (both agree to 1e-12, ``test/test_kernels.py``).
"""
from __future__ import annotations

import argparse
import math
import os
from typing import Any

from plow_slip_ros.cli.common import (
    EXIT_NO_EQUILIBRIUM, EXIT_OK, Command, add_load, add_params, load_from_args,
    params_from_args, user_path)
from plow_slip_ros.errors import InputError
from plow_slip_ros.model.backend import KERNELS_VARIABLE


#: Decimals of the printed slip state in SI units: the solver stops at a residual of 1e-9 G
#: (``SlipModel.solve``'s ``tol``), which resolves the slips [1], angles [rad] and
#: k [1/m] to about 1e-10 (measured against tol = 1e-14 on both presets); lengths [m] to 1 mm,
#: forces [N] to 1 N.
DECIMALS = 9
LENGTH_DECIMALS = 3
#: The unit of every number of ``solve --json`` (SI; "1": dimensionless).
UNITS: dict[str, str] = {
    'longitudinal_slip': '1', 'lateral_slip': '1', 'yaw_rate_per_speed': '1/m',
    'curvature': '1/m', 'radius': 'm', 'drift_angle': 'rad', 'pole': 'm', 'side_loads': 'N',
    'traction_margin': '1', 'residual_norm': '1 (|residual| / G)',
    'feedforward.value': 'rad (steering_angle) or 1 (track_speed_ratio)',
    'feedforward.heading_offset': 'rad', 'feedforward.yaw_rate_per_speed': '1/m'}
#: The unit of the feed-forward's value per kind.
FEEDFORWARD_UNITS = {'steering_angle': 'rad', 'track_speed_ratio': '1'}


def _round(value: float | None, decimals: int = DECIMALS) -> float | None:
    """``value`` rounded to ``decimals`` (what the solver resolves); None if not finite."""
    from plow_slip_ros.formats.files import finite_or_none
    value = finite_or_none(value)
    return None if value is None else round(float(value), decimals) + 0.0   # no -0.0


def state_to_dict(state) -> dict[str, Any]:
    """The JSON object of ``plow-slip solve`` for one state (SI units, see :data:`UNITS`)."""
    pole = state.pole
    return {
        'status': state.status,
        'message': state.message,
        'longitudinal_slip': _round(state.longitudinal_slip),
        'lateral_slip': _round(state.lateral_slip),
        'yaw_rate_per_speed': _round(state.yaw_rate_per_speed),
        'curvature': _round(state.curvature),
        'radius': _round(state.radius, LENGTH_DECIMALS),
        'drift_angle': _round(state.drift_angle),
        'pole': None if pole is None else {'x': _round(pole[0], LENGTH_DECIMALS),
                                           'y': _round(pole[1], LENGTH_DECIMALS)},
        'side_loads': {k: _round(v, 0) for k, v in state.side_loads.items()},
        'traction_margin': _round(state.traction_margin),
        'residual_norm': float(f'{state.solver.residual_norm:.2e}')
        if state.solver and math.isfinite(state.solver.residual_norm) else None,
        'nfev': state.solver.nfev if state.solver else 0,
    }


def feedforward_dict(params, load) -> dict[str, Any]:
    """The ``"feedforward"`` object of ``solve --json`` (docs/model.md §8), SI units."""
    from plow_slip_ros.model import model_for
    from plow_slip_ros.model.steering import exact_feedforward
    ff = exact_feedforward(model_for(params), load)
    unit = FEEDFORWARD_UNITS.get(ff.kind, '1')
    if not ff.success:
        return {'kind': ff.kind, 'unit': unit, 'value': None, 'heading_offset': None,
                'status': ff.state.status, 'message': ff.state.message}
    return {'kind': ff.kind, 'unit': unit, 'value': _round(ff.value),
            'heading_offset': _round(ff.heading_offset), 'status': ff.state.status,
            'yaw_rate_per_speed': _round(ff.state.yaw_rate_per_speed)}


def _fmt(value: float | None, unit: str, decimals: int = DECIMALS) -> str:
    """``value`` with its unit, at the printed resolution ('-' for None)."""
    if value is None:
        return '-'
    text = f'{value:.{decimals}f}'
    return f'{text} {unit}' if unit != '1' else text


# -- solve -------------------------------------------------------------------------------
def cmd_solve(args: argparse.Namespace) -> int:
    """Solve the equilibrium for one load and print the slip state.

    Text and JSON give the same numbers in the same (SI) units: slips [1], angles [rad],
    k and curvature [1/m], lengths [m], loads [N]; ``--json`` names them in ``"units"``.
    """
    os.environ.setdefault(KERNELS_VARIABLE, 'reference')   # see the module's docstring
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.model import solve
    params = params_from_args(args)
    load = load_from_args(args, params)
    state = solve(params, load)
    out = state_to_dict(state)
    if args.feedforward:
        out['feedforward'] = feedforward_dict(params, load)
    out['units'] = {k: v for k, v in UNITS.items()
                    if args.feedforward or not k.startswith('feedforward.')}
    if args.json:
        print(dumps(out))
    else:
        print(f'status               {state.status} ({state.message})')
        if state.success:
            rad = 'inf (straight)' if out['radius'] is None else \
                _fmt(out['radius'], 'm', LENGTH_DECIMALS)
            pole = out['pole']
            print(f"longitudinal slip    {_fmt(out['longitudinal_slip'], '1')}")
            print(f"lateral slip         {_fmt(out['lateral_slip'], '1')}")
            print(f"yaw rate per speed   {_fmt(out['yaw_rate_per_speed'], '1/m')}")
            print(f"curvature            {_fmt(out['curvature'], '1/m')}  (radius {rad})")
            print(f"drift angle          {_fmt(out['drift_angle'], 'rad')}")
            print('pole                 ' + ('none (straight)' if pole is None else
                                             f"({pole['x']:.3f}, {pole['y']:.3f}) m"))
            print(f"traction margin      {_fmt(out['traction_margin'], '1')}")
        print('side loads           ' + ', '.join(f'{k} {v:.0f} N'
                                                  for k, v in out['side_loads'].items()))
        if args.feedforward:
            ff = out['feedforward']
            print(f"feed-forward         {ff['kind']} {_fmt(ff['value'], ff['unit'])}, "
                  f"heading offset {_fmt(ff['heading_offset'], 'rad')} ({ff['status']})")
    return EXIT_OK if state.success else EXIT_NO_EQUILIBRIUM


def _solve_arguments(p: argparse.ArgumentParser) -> None:
    add_params(p)
    add_load(p)
    p.add_argument('--feedforward', action='store_true',
                   help='also solve for the control that cancels the yaw (docs/model.md §8)')
    p.add_argument('--json', action='store_true')


# -- hodograph ---------------------------------------------------------------------------
def cmd_hodograph(args: argparse.Namespace) -> int:
    """Limit shear force over load directions (docs/model.md §6)."""
    os.environ.setdefault(KERNELS_VARIABLE, 'reference')   # see the module's docstring
    from plow_slip_ros.formats.files import dumps, finite_or_none
    from plow_slip_ros.model.limits import LimitAnalysis
    params = params_from_args(args)
    if args.directions < 4 or args.directions > 3600:
        raise InputError('--directions must be between 4 and 3600')
    point = tuple(args.point) if args.point else (params.hitch.x, params.hitch.y)
    if not all(math.isfinite(v) for v in point):
        raise InputError('--point must be finite')
    h = LimitAnalysis(params).hodograph(point, args.directions)
    if args.plot:
        from plow_slip_ros.tools import plots
        with user_path('--plot', args.plot):
            plots.save(plots.hodograph_figure([('P_max', h)], f'Hodograph, K = {point} m'),
                       args.plot)
    out = {'point': list(h.point), 'translational_limit': h.translational_limit,
           'samples': [{'direction': float(t), 'p_max': finite_or_none(p)}
                       for t, p in zip(h.directions, h.p_max)]}
    if args.json:
        print(dumps(out))
    else:
        print(f'load point K = ({point[0]:.3f}, {point[1]:.3f}) m; translational limit '
              f'G(mu - f) = {h.translational_limit:.0f} N')
        for t, p in zip(h.directions, h.p_max):
            print(f'{math.degrees(t):8.2f} deg  {p:10.0f} N')
    return EXIT_OK


def _hodograph_arguments(p: argparse.ArgumentParser) -> None:
    add_params(p)
    p.add_argument('--point', nargs=2, type=float, metavar=('X', 'Y'),
                   help='load point K [m] (default: the hitch point)')
    p.add_argument('--directions', type=int, default=72, metavar='N',
                   help='load directions, 4..3600 [72]')
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', metavar='FILE', help='write a PNG')


# -- trajectory --------------------------------------------------------------------------
def cmd_trajectory(args: argparse.Namespace) -> int:
    """Path of C at the constant slip state of one load (docs/model.md §7)."""
    os.environ.setdefault(KERNELS_VARIABLE, 'reference')   # see the module's docstring
    from plow_slip_ros.formats.files import dumps, finite_or_none as fin
    from plow_slip_ros.model import solve
    from plow_slip_ros.model.trajectory import Pose2D, predict_path
    params = params_from_args(args)
    if not (args.distance > 0 and math.isfinite(args.distance) and args.step > 0
            and args.distance / args.step <= 1e6):
        raise InputError('--distance must be > 0 and --step > 0 (at most 1e6 points)')
    state = solve(params, load_from_args(args, params))
    out = state_to_dict(state)
    if not state.success:
        out['points'] = []
        print(dumps(out) if args.json else f'status {state.status}: {state.message}')
        return EXIT_NO_EQUILIBRIUM
    path = predict_path(state, Pose2D(), args.distance, args.step)
    if args.plot:
        from plow_slip_ros.tools import plots
        with user_path('--plot', args.plot):
            plots.save(plots.trajectory_figure(
                [(f'kappa = {state.curvature:.5f} 1/m', path, state)],
                'Predicted uncontrolled path'),
                args.plot)
    out['points'] = [{'s': fin(s), 'x': fin(x), 'y': fin(y), 'theta': fin(t)}
                     for s, x, y, t in zip(path.s, path.x, path.y, path.theta)]
    if args.json:
        print(dumps(out))
    else:
        print(f"curvature {_fmt(out['curvature'], '1/m')}, drift angle "
              f"{_fmt(out['drift_angle'], 'rad')}")
        for s, x, y in zip(path.s, path.x, path.y):
            print(f'{s:8.2f} m  x {x:9.3f}  y {y:9.4f}')
    return EXIT_OK


def _trajectory_arguments(p: argparse.ArgumentParser) -> None:
    add_params(p)
    add_load(p)
    p.add_argument('--distance', type=float, default=50.0, metavar='D', help='travel [m] [50]')
    p.add_argument('--step', type=float, default=1.0, metavar='S', help='point spacing [m] [1]')
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', metavar='FILE', help='write a PNG')


SOLVE = Command('solve', 'slip state for one load', _solve_arguments, cmd_solve)
HODOGRAPH = Command('hodograph', 'limit shear force over load directions',
                    _hodograph_arguments, cmd_hodograph)
TRAJECTORY = Command('trajectory', 'predicted path at a constant load', _trajectory_arguments,
                     cmd_trajectory)
