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
"""Matplotlib figures (Agg backend, PNG): hodograph, trajectories, replay report.

Each figure answers one question and carries what it takes to read it alone: a legend for
every line, axis labels with units, equal axes where the figure is a map (a path over the
ground, a force plane), the events marked. ``test_cli.py`` checks the legends and labels.
"""
from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from plow_slip_ros.formats.files import atomic_path  # noqa: E402
from plow_slip_ros.model.limits import Hodograph  # noqa: E402

#: Colours of the series that recur across the figures.
PREDICTED, TRUE, EVENT = 'tab:blue', '0.55', 'tab:red'
#: Width [s] of the moving averages of the replay report (the README's "1 s" figures).
AVERAGE_WINDOW = 1.0


def save(fig: plt.Figure, path: str | os.PathLike[str]) -> None:
    """Write ``fig`` as PNG atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format='png', dpi=120, bbox_inches='tight')
    plt.close(fig)


# -- hodograph ---------------------------------------------------------------------------------
def through_c_direction(point: Sequence[float]) -> float:
    """Direction [rad] of a pull at K whose line of action passes through C (the origin).

    ``atan2(y_K, x_K)``: the force on the tractor points from C towards K (a draft at a K
    behind C pulls backwards); pure draft (π) for K at C itself. Along it
    P_max = G(μ − f).
    """
    x, y = float(point[0]), float(point[1])
    return math.pi if math.hypot(x, y) < 1e-9 else math.atan2(y, x)


def hodograph_figure(curves: Sequence[tuple[str, Hodograph]], title: str) -> plt.Figure:
    """P_max(θ) as closed curves in the (P_x, P_y) plane of the force on the tractor [kN].

    Every curve is the limit of the pull at its load point K over the load direction θ
    (docs/model.md §6); the dotted ray of the same colour is its strongest backward pull.
    The star is G(μ − f), the translational limit, drawn where it holds: on the line of
    action from K through C (:func:`through_c_direction`), on an isotropic curve (with
    μ_y < μ_x the lateral part of that pull meets μ_y: 0.4 % less for the crawler preset).
    Equal axes (a force plane).
    """
    fig, ax = plt.subplots(figsize=(10, 5.5))
    for n, (label, h) in enumerate(curves):
        colour = f'C{n}'
        ok = np.isfinite(h.p_max)
        th = np.append(h.directions[ok], h.directions[ok][:1])
        pm = np.append(h.p_max[ok], h.p_max[ok][:1]) / 1000.0
        ax.plot(pm * np.cos(th), pm * np.sin(th), '-', color=colour, lw=1.4, label=label)
        backward = np.where(np.cos(h.directions) < 0, h.p_max, np.nan)
        if np.any(np.isfinite(backward)):
            i = int(np.nanargmax(backward))
            r, t = h.p_max[i] / 1000.0, h.directions[i]
            ax.plot([0, r * np.cos(t)], [0, r * np.sin(t)], ':', color=colour, lw=1.0,
                    label=f'strongest pull of the {label.split()[0]} curve: {r:.1f} kN at '
                          f'{math.degrees(t) % 360.0:.1f} deg')
    h0 = curves[0][1]
    tl = h0.translational_limit / 1000.0
    t_c = through_c_direction(h0.point)
    ax.plot([tl * math.cos(t_c)], [tl * math.sin(t_c)], 'k*', ms=12,
            label=f'G(mu_x - f) = {tl:.1f} kN: the limit of a pull through C '
                  f'(theta = {math.degrees(t_c) % 360.0:.1f} deg), isotropic soil')
    ax.plot([0.0], [0.0], 'k+', ms=10, label='no load')
    ax.axhline(0, color='0.7', lw=0.5)
    ax.axvline(0, color='0.7', lw=0.5)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('P_x on the tractor [kN] (negative: draft)')
    ax.set_ylabel('P_y on the tractor [kN] (+ to the left)')
    ax.set_title(title)
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)
    ax.grid(True, lw=0.3)
    return fig


# -- trajectories ------------------------------------------------------------------------------
def trajectory_figure(paths: Sequence[tuple], title: str) -> plt.Figure:
    """Paths of C over the ground from the same start pose, equal axes (a map).

    ``paths``: ``(label, Path2D)`` or ``(label, Path2D, SlipState)``. With the state, the
    straight line at its drift angle ψ (y = x tan ψ, dashed, same colour) is drawn: the
    path of pure translation. A path with κ = 0 (line 1: the load line through C) lies on
    it: it does not turn, it crabs sideways at ψ, so it "rises" without any rotation; the
    others bend away from their drift line by κ x² / 2.
    """
    fig, ax = plt.subplots(figsize=(10, 6))
    notes = []
    for n, (label, p, *rest) in enumerate(paths):
        colour = f'C{n}'
        ax.plot(p.x, p.y, '-', color=colour, lw=1.5, label=label)
        state = rest[0] if rest else None
        if state is not None and math.isfinite(state.drift_angle):
            psi = state.drift_angle
            xs = np.array([0.0, float(np.max(p.x))])
            ax.plot(xs, xs * math.tan(psi), '--', color=colour, lw=0.8,
                    label=f'  its drift line: y = x tan(psi), psi = {psi:.4f} rad')
            length = float(np.max(p.x))
            bend = abs(state.curvature) * length ** 2 / 2.0
            if bend < 0.1 * abs(length * math.tan(psi)):   # the drift makes the rise
                notes.append(f'line {label.split()[0]}: kappa = {state.curvature:.1e} 1/m, '
                             'next to no rotation: the unit crabs at the drift angle '
                             f'psi = {psi:.4f} rad,\na straight line that rises by x tan(psi) '
                             f'= {length * math.tan(psi):.2f} m over {length:.0f} m (the '
                             f'rotation adds kappa x^2/2 = {100 * bend:.1f} cm)')
    ax.axhline(0, color='0.5', lw=0.6, ls='-', label='intended line (y = 0)')
    ax.plot([0.0], [0.0], 'ko', ms=4)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x_c, distance along the intended line [m]')
    ax.set_ylabel('y_c, lateral deviation [m] (+ left)')
    ax.set_title(title)
    if notes:
        ax.text(0.01, 0.01, '\n'.join(notes), transform=ax.transAxes, fontsize=8,
                va='bottom', ha='left', bbox={'fc': 'white', 'ec': '0.7', 'alpha': 0.9})
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)
    ax.grid(True, lw=0.3)
    return fig


# -- replay report ---------------------------------------------------------------------------
def moving_average(t: Sequence[float], y: Sequence[float], window: float = AVERAGE_WINDOW
                   ) -> np.ndarray:
    """Centred moving average of ``y`` over ``window`` seconds of ``t`` (uneven samples).

    ȳ(t_i) = mean of y_j over |t_j − t_i| ≤ window / 2 (cumulative sums; O(n log n)).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.size == 0:
        return y
    c = np.concatenate([[0.0], np.cumsum(y)])
    lo = np.searchsorted(t, t - window / 2.0, side='left')
    hi = np.searchsorted(t, t + window / 2.0, side='right')
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def _mark(ax: plt.Axes, events: Mapping[str, float], label: bool = True) -> None:
    for name, t in events.items():
        ax.axvline(t, color=EVENT, lw=1.0, ls='--', label=name if label else None)


def _limits(values: Sequence[float], margin: float = 0.08) -> tuple[float, float]:
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = max(hi - lo, 1.0) * margin
    return lo - pad, hi + pad


def replay_report(series, title: str, *, control: str = 'steering_angle',
                  events: Mapping[str, float] | None = None) -> plt.Figure:
    """The replay report: does the node's prediction follow the truth of the bag?

    Panels: the measured path with the predicted paths (equal axes, the scale set by the
    measured path); the predicted curvature over the noisy true one with both 1 s moving
    averages (the quasi-static model predicts the steady curvature); the slips; the soil
    estimate (lumped lateral force F_b and yaw moment M_b, ±1 sd); the traction margin; the
    feed-forward correction. ``events``: label -> bag time [s] (e.g. the soil change), a
    dashed line on every time panel.

    Args:
        series: The :class:`~plow_slip_ros.tools.replay.Series` of the replay.
        title: The figure's title (the bag's name and the preset).
        control: ``steering_angle`` [rad] or ``track_speed_ratio`` [1], the correction's.
        events: Events to mark.
    """
    events = dict(events or {})
    fig, axes = plt.subplots(3, 2, figsize=(13, 12))
    ax = axes[0, 0]
    ax.plot(series.odom_x, series.odom_y, 'k-', lw=1.8, label='measured path (odometry)')
    for i, (_, px, py) in enumerate(series.paths):
        ax.plot(px, py, '-', color='tab:orange', lw=0.8, alpha=0.8,
                label='predicted paths (uncontrolled), every 5 s' if i == 0 else None)
    if series.odom_x:   # the scale of the measured path, not of a stray prediction
        (x0, x1), (y0, y1) = _limits(series.odom_x), _limits(series.odom_y)
        half = max(x1 - x0, y1 - y0) / 2.0
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        for name, t in events.items():
            i = min(int(np.searchsorted(series.odom_t, t)), len(series.odom_x) - 1)
            ax.plot(series.odom_x[i], series.odom_y[i], 'o', color=EVENT, ms=7,
                    label=f'{name} (t = {t:.1f} s)')
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel('x [m] (odom frame)')
    ax.set_ylabel('y [m] (odom frame)')
    ax.set_title('path over the ground (equal axes)')
    ax.legend(fontsize=8, loc='best')
    ax.grid(True, lw=0.3)

    ax = axes[0, 1]
    if series.truth_t:
        ax.plot(series.truth_t, series.truth_kappa, '-', color=TRUE, lw=0.6, alpha=0.8,
                label='true (/truth/state, noisy)')
    ax.plot(series.t, series.kappa, '-', color=PREDICTED, lw=0.9, label='predicted')
    if series.truth_t:
        ax.plot(series.truth_t, moving_average(series.truth_t, series.truth_kappa), '-',
                color='k', lw=1.8, label=f'true, {AVERAGE_WINDOW:g} s average')
    if series.t:
        ax.plot(series.t, moving_average(series.t, series.kappa), '-', color='tab:cyan',
                lw=1.8, label=f'predicted, {AVERAGE_WINDOW:g} s average')
    _mark(ax, events)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('curvature [1/m] (+ left)')
    ax.set_title('curvature: predicted over the truth')
    ax.legend(fontsize=8, loc='best', ncol=2)
    ax.grid(True, lw=0.3)

    ax = axes[1, 0]
    ax.plot(series.t, series.delta, color='tab:blue', label='longitudinal slip delta')
    ax.plot(series.t, series.nu, color='tab:orange', label='lateral slip nu')
    _mark(ax, events)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('slip [1]')
    ax.set_title('slip')
    ax.legend(fontsize=8, loc='best')
    ax.grid(True, lw=0.3)

    ax = axes[1, 1]
    if series.soil_t:
        t = np.asarray(series.soil_t)
        f = np.asarray(series.soil_force) / 1000.0
        fs = np.asarray(series.soil_force_std) / 1000.0
        m = np.asarray(series.soil_moment) / 1000.0
        ms = np.asarray(series.soil_moment_std) / 1000.0
        ax.plot(t, f, color='tab:purple', label='lateral force F_b [kN]')
        ax.fill_between(t, f - fs, f + fs, color='tab:purple', alpha=0.2,
                        label='F_b +- 1 sd')
        ax.plot(t, m, color='tab:brown', label='yaw moment M_b [kN m]')
        ax.fill_between(t, m - ms, m + ms, color='tab:brown', alpha=0.2,
                        label='M_b +- 1 sd')
    else:
        ax.text(0.5, 0.5, 'no soil estimate (adaptation off or never updated)',
                transform=ax.transAxes, ha='center', va='center', fontsize=9)
        ax.plot([], [], color='tab:purple', label='lateral force F_b [kN]')
    _mark(ax, events)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('F_b [kN], M_b [kN m]')
    ax.set_title('soil estimate (online adaptation, lumped at C)')
    ax.legend(fontsize=8, loc='best', ncol=2)
    ax.grid(True, lw=0.3)

    ax = axes[2, 0]
    ax.plot(series.t, series.margin, color='tab:green', label='traction margin')
    _mark(ax, events)
    ax.set_ylim(0, 1)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('traction margin [1] (0: slipping away)')
    ax.set_title('traction margin')
    ax.legend(fontsize=8, loc='best')
    ax.grid(True, lw=0.3)

    ax = axes[2, 1]
    unit = 'rad' if control == 'steering_angle' else '1'
    name = 'steering angle' if control == 'steering_angle' else 'belt speed ratio'
    ax.plot(series.t, series.correction, color='tab:red', lw=0.8,
            label=f'feed-forward {name} correction')
    _mark(ax, events)
    ax.set_xlabel('t [s]')
    ax.set_ylabel(f'{name} correction [{unit}]')
    ax.set_title('feed-forward correction')
    ax.legend(fontsize=8, loc='best')
    ax.grid(True, lw=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
