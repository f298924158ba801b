"""Matplotlib figures (Agg backend, PNG) of hodographs and trajectories."""
from __future__ import annotations

import os
from typing import Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from plow_slip_ros.formats.files import atomic_path  # noqa: E402
from plow_slip_ros.model.limits import Hodograph  # noqa: E402
from plow_slip_ros.model.trajectory import Path2D  # noqa: E402


def save(fig: plt.Figure, path: str | os.PathLike[str]) -> None:
    """Write ``fig`` as PNG atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format='png', dpi=120, bbox_inches='tight')
    plt.close(fig)


def hodograph_figure(curves: Sequence[tuple[str, Hodograph]], title: str) -> plt.Figure:
    """Polar plot of P_max(theta) in the (P_x, P_y) plane of the force on the tractor."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for label, h in curves:
        ok = np.isfinite(h.p_max)
        th = np.append(h.directions[ok], h.directions[ok][:1])
        pm = np.append(h.p_max[ok], h.p_max[ok][:1]) / 1000.0
        ax.plot(pm * np.cos(th), pm * np.sin(th), '-', label=label)
        i = int(np.nanargmax(np.where(np.cos(h.directions) < 0, h.p_max, np.nan)))
        ax.plot([0, h.p_max[i] / 1000 * np.cos(h.directions[i])],
                [0, h.p_max[i] / 1000 * np.sin(h.directions[i])], ':', lw=0.8)
    tl = curves[0][1].translational_limit / 1000.0
    ax.plot([-tl], [0.0], 'k*', ms=10, label=f'G(mu - f) = {tl:.1f} kN')
    ax.axhline(0, color='0.7', lw=0.5)
    ax.axvline(0, color='0.7', lw=0.5)
    ax.set_xlabel('P_x on the tractor [kN] (negative: draft)')
    ax.set_ylabel('P_y on the tractor [kN] (positive: to the left)')
    ax.set_title(title)
    ax.legend(loc='upper right', fontsize=8)
    ax.grid(True, lw=0.3)
    return fig


def trajectory_figure(paths: Sequence[tuple[str, Path2D]], title: str) -> plt.Figure:
    """Paths of C over the ground (lateral deviation exaggerated by the axis scale)."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, p in paths:
        ax.plot(p.x, p.y, label=label)
    ax.axhline(0, color='0.5', lw=0.6, ls='--')
    ax.set_xlabel('x_c, distance along the intended line [m]')
    ax.set_ylabel('y_c, lateral deviation [m] (+ left)')
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, lw=0.3)
    return fig


def replay_report(series, title: str) -> plt.Figure:
    """The replay report: path with predictions, curvature vs truth, slip, traction margin."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    ax.plot(series.odom_x, series.odom_y, 'k-', lw=1.5, label='measured path (odometry)')
    for i, (_, px, py) in enumerate(series.paths):
        ax.plot(px, py, '-', color='tab:orange', lw=0.8, alpha=0.8,
                label='predicted (uncontrolled), every 5 s' if i == 0 else None)
    ax.set_xlabel('x [m] (odom)')
    ax.set_ylabel('y [m] (odom)')
    ax.set_title('path')
    ax.legend(fontsize=8)
    ax.grid(True, lw=0.3)
    ax = axes[0, 1]
    ax.plot(series.t, series.kappa, '-', lw=1, label='predicted')
    if series.truth_t:
        ax.plot(series.truth_t, series.truth_kappa, '-', lw=0.8, alpha=0.7, label='true')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('curvature [1/m]')
    ax.set_title('curvature: predicted vs true')
    ax.legend(fontsize=8)
    ax.grid(True, lw=0.3)
    ax = axes[1, 0]
    ax.plot(series.t, series.delta, label='longitudinal slip delta')
    ax.plot(series.t, series.nu, label='lateral slip nu')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('slip [1]')
    ax.set_title('slip')
    ax.legend(fontsize=8)
    ax.grid(True, lw=0.3)
    ax = axes[1, 1]
    ax.plot(series.t, series.margin, color='tab:green', label='traction margin')
    ax.set_ylim(0, 1)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('traction margin [1]')
    ax2 = ax.twinx()
    ax2.plot(series.t, series.correction, color='tab:red', lw=0.8, label='correction')
    ax2.set_ylabel('feed-forward correction [rad or 1]')
    ax.set_title('traction margin and feed-forward')
    ax.grid(True, lw=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
