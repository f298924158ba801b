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
"""The paper's Fig. 4 and Fig. 5 analogues and a check of each of its qualitative claims.

``paper_figures(out_dir)`` writes ``fig4_hodograph.png``, ``fig5_trajectories.png`` and
``paper_claims.json`` (each claim with the figures that support or refute it).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.optimize import minimize_scalar

from plow_slip_ros.formats.params_file import preset_path
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.formats.files import atomic_path, dumps
from plow_slip_ros.model import HitchLoad, Params, solve
from plow_slip_ros.model.limits import LimitAnalysis
from plow_slip_ros.model.trajectory import Pose2D, predict_path

FIG5_DISTANCE = 50.0    # [m] travel shown in Fig. 5
FIG4_DIRECTIONS = 360   # load directions of the Fig. 4 polygon (1 deg apart)
WHEELED_PLOW = 12000.0  # [N] plow resultant P of the wheeled preset (3 x 35 cm, ~22 cm deep)
TRACKED_PLOW = 15000.0  # [N] plow resultant P of the tracked preset (4 x 35 cm)


def _same_soils(params: Params) -> Params:
    """Both sides on the land-side soil, no tilt: only the plow's offset remains."""
    land = 'left' if params.field.furrow_side == 'right' else 'right'
    furrow = 'right' if land == 'left' else 'left'
    values = {f'soil.{furrow}.{k}': v for k, v in
              ((n.split('.')[-1], v) for n, v in params.to_flat().items()
               if n.startswith(f'soil.{land}.'))}
    values['field.roll'] = 0.0
    return params.replace(**values)


def fig5_cases(wheeled: Params) -> dict[str, tuple[Params, HitchLoad]]:
    """The four lines of Fig. 5 for the wheeled preset."""
    same = _same_soils(wheeled)
    central = wheeled.replace(**{'plow.y': 0.0})
    p = WHEELED_PLOW
    beta = wheeled.plow.beta
    # line 1: a load whose line of action passes through C (lateral part kept): translation
    through_c = HitchLoad(force=(-p * math.cos(beta), 0.3 * p * math.sin(beta)), point=(0.0, 0.0))
    return {
        '1 translational slip (load line through C)': (same, through_c),
        '2 plow offset only (same soil, no tilt)': (same, HitchLoad.plow(same, p)),
        '3 soil and tilt difference only (central plow)': (central, HitchLoad.plow(central, p)),
        '4 both (wheeled preset)': (wheeled, HitchLoad.plow(wheeled, p)),
    }


def _kappa(params: Params, load: HitchLoad) -> float:
    state = solve(params, load)
    return state.curvature if state.success else math.nan


def paper_claims(tracked: Params, wheeled: Params) -> list[dict[str, Any]]:
    """Evaluate each qualitative claim of the paper with the presets."""
    claims = []
    # 1. P_max = G(mu - f) only for a line through C
    la = LimitAnalysis(tracked)
    on_axis = (tracked.plow.x, 0.0)
    through = la.limit_load(on_axis, math.pi)[0].p_max
    others = [la.limit_load(on_axis, math.pi + d)[0].p_max for d in np.radians([5, 10, 20, 45])]
    off = (tracked.plow.x, tracked.plow.y)
    theta_c = math.atan2(off[1], off[0])  # the load line from K through C, pulling back
    thetas = theta_c + np.radians(np.linspace(-30, 30, 61))
    pm = [la.limit_load(off, float(t))[0].p_max for t in thetas]
    i = int(np.nanargmax(pm))
    claims.append({
        'claim': 'P_max = G(mu - f) only when the line of action passes through C',
        'translational_limit_N': la.translational_limit,
        'p_max_through_C_N': through,
        'p_max_lines_5_10_20_45deg_off_N': others,
        'off_axis_point': off,
        'off_axis_best_direction_deg': math.degrees(float(thetas[i])),
        'line_through_C_direction_deg': math.degrees(theta_c),
        'reproduced': bool(abs(through - la.translational_limit) < 1e-3 * through
                           and all(o < through for o in others)
                           and abs(thetas[i] - theta_c) <= math.radians(1.01)),
    })
    # 2. anisotropy lowers and rotates the hodograph
    iso = tracked.replace(**{'soil.left.mu_y': tracked.soil_left.mu_x,
                             'soil.right.mu_y': tracked.soil_right.mu_x})
    h_iso = LimitAnalysis(iso).hodograph(off, 72)
    h_an = LimitAnalysis(tracked).hodograph(off, 72)

    def weakest_deg(params: Params, lo: float, hi: float) -> float:
        """Direction of the smallest P_max in (lo, hi) [deg], by bounded minimisation."""
        analysis = LimitAnalysis(params)
        res = minimize_scalar(lambda t: analysis.limit_load(off, t)[0].p_max,
                              bounds=(lo, hi), method='bounded', options={'xatol': 1e-4})
        return math.degrees(float(res.x))

    rot = [weakest_deg(iso, 0.3, math.pi - 0.3), weakest_deg(tracked, 0.3, math.pi - 0.3)]
    lowered = bool(np.nanmean(h_an.p_max) < np.nanmean(h_iso.p_max))
    claims.append({
        'claim': 'anisotropy (mu_y < mu_x) lowers the hodograph and rotates it',
        'rotation_deg': rot[1] - rot[0],
        'mu_x': tracked.soil_left.mu_x, 'mu_y': tracked.soil_left.mu_y,
        'mean_p_max_isotropic_N': float(np.nanmean(h_iso.p_max)),
        'mean_p_max_anisotropic_N': float(np.nanmean(h_an.p_max)),
        'lateral_p_max_isotropic_N': float(h_iso.p_max[18]),
        'lateral_p_max_anisotropic_N': float(h_an.p_max[18]),
        'weakest_direction_left_isotropic_deg': rot[0],
        'weakest_direction_left_anisotropic_deg': rot[1],
        'weakest_direction_right_isotropic_deg': weakest_deg(iso, math.pi + 0.3,
                                                             2 * math.pi - 0.3),
        'weakest_direction_right_anisotropic_deg': weakest_deg(tracked, math.pi + 0.3,
                                                               2 * math.pi - 0.3),
        'reproduced': ('partly: lowered, rotation below 1 deg' if lowered and abs(rot[1] - rot[0])
                       < 1.0 else lowered),
        'note': 'the rotation is read from the directions of the weakest lines of action '
                '(minimum P_max on each side) for the off-axis plow point; the strongest '
                'pull stays on the line through C (claim 1)',
    })
    # 3. deviation grows quadratically with distance
    state = solve(wheeled, HitchLoad.plow(wheeled, WHEELED_PLOW))
    path = predict_path(state, Pose2D(), 20.0, 1.0)
    dev = path.y - path.x * math.tan(state.drift_angle)
    ratio = float(dev[-1] / (state.curvature * path.x[-1] ** 2 / 2))
    claims.append({
        'claim': 'lateral deviation grows quadratically with distance (rotational slip)',
        'curvature_per_m': state.curvature, 'deviation_at_20m_m': float(path.y[-1]),
        'deviation_over_kappa_x2_half': ratio,
        'reproduced': bool(abs(ratio - 1) < 0.05),
    })
    # 4. slips towards the plowed field whatever the sign of y_K
    rows = {}
    for name, prm, p in (('tracked', tracked, TRACKED_PLOW), ('wheeled', wheeled, WHEELED_PLOW)):
        y = abs(prm.plow.y)
        for sign in (-1, 1):
            q = prm.replace(**{'plow.y': sign * y})
            rows[f'{name}_y_K={sign * y:+.2f}'] = _kappa(q, HitchLoad.plow(q, p))
    towards = -1.0 if wheeled.field.furrow_side == 'right' else 1.0
    # the same with a landside that takes only half of the lateral part P sin(beta)
    partial = {}
    for name, prm, p in (('tracked', tracked, TRACKED_PLOW), ('wheeled', wheeled, WHEELED_PLOW)):
        y = abs(prm.plow.y)
        for sign in (-1, 1):
            q = prm.replace(**{'plow.y': sign * y, 'plow.landside_force':
                               0.5 * p * math.sin(prm.plow.beta)})
            partial[f'{name}_y_K={sign * y:+.2f}'] = _kappa(q, HitchLoad.plow(q, p))
    claims.append({
        'claim': 'the tractor slips towards the plowed field whatever the sign of y_K',
        'curvature_per_m': rows,
        'curvature_per_m_landside_half_of_lateral': partial,
        'plowed_field_side': wheeled.field.furrow_side,
        'reproduced': bool(all(np.sign(v) == towards for v in rows.values())),
        'reproduced_with_half_landside': bool(all(np.sign(v) == towards
                                                  for v in partial.values())),
        'note': 'with the landside sized to P sin(beta) only the offset draft remains and the '
                'tractor turns towards the side of y_K (exactly antisymmetric for the tracked '
                'unit); when the landside leaves part of the lateral force, that force acts '
                'behind C and turns the tractor towards the plowed field for either sign',
    })
    # 5. soil difference matters more than the plow offset (wheeled)
    cases = fig5_cases(wheeled)
    k_plow = _kappa(*cases['2 plow offset only (same soil, no tilt)'])
    k_soil = _kappa(*cases['3 soil and tilt difference only (central plow)'])
    claims.append({
        'claim': 'for the wheeled unit the soil difference between the sides matters more than '
                 'the plow offset',
        'curvature_plow_offset_only_per_m': k_plow, 'curvature_soil_only_per_m': k_soil,
        'reproduced': bool(abs(k_soil) > abs(k_plow)),
    })
    return claims


def paper_figures(out_dir: str | Path, *, tracked: Params | None = None,
                  wheeled: Params | None = None,
                  progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Write Fig. 4, Fig. 5 and the claims into ``out_dir``; returns the claims summary.

    ``progress(done, total)`` is told after each of the three parts (Fig. 4, Fig. 5, the
    claims).
    """
    from plow_slip_ros.tools import plots

    def step(done: int) -> None:
        if progress is not None:
            progress(done, 3)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tracked = tracked or load_params(preset_path('tracked'))
    wheeled = wheeled or load_params(preset_path('wheeled'))
    step(0)
    point = (tracked.plow.x, tracked.plow.y)
    iso = tracked.replace(**{'soil.left.mu_y': tracked.soil_left.mu_x,
                             'soil.right.mu_y': tracked.soil_right.mu_x})
    curves = [(f'isotropic mu_x = mu_y = {tracked.soil_left.mu_x}',
               LimitAnalysis(iso).hodograph(point, FIG4_DIRECTIONS)),
              (f'anisotropic mu_x = {tracked.soil_left.mu_x}, mu_y = {tracked.soil_left.mu_y}',
               LimitAnalysis(tracked).hodograph(point, FIG4_DIRECTIONS))]
    plots.save(plots.hodograph_figure(
        curves, f'Fig. 4 analogue: limit shear force, crawler, K = ({point[0]}, {point[1]}) m'),
        out / 'fig4_hodograph.png')
    step(1)
    paths = []
    for label, (prm, load) in fig5_cases(wheeled).items():
        state = solve(prm, load)
        if state.success:
            paths.append((f'{label}: kappa = {state.curvature:.4f} 1/m',
                          predict_path(state, Pose2D(), FIG5_DISTANCE, 0.5), state))
    plots.save(plots.trajectory_figure(
        paths, 'Fig. 5 analogue: uncontrolled paths of the wheeled plowing unit'),
        out / 'fig5_trajectories.png')
    step(2)
    claims = paper_claims(tracked, wheeled)
    with atomic_path(out / 'paper_claims.json') as tmp:
        tmp.write_text(dumps(claims) + '\n', encoding='utf-8')
    step(3)
    return {'figures': [str(out / 'fig4_hodograph.png'), str(out / 'fig5_trajectories.png')],
            'claims': claims}
