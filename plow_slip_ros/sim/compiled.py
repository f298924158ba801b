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
"""Compiled kernels of the plant step (numba nopython, cached on disk).

The same equations as the numpy reference of :meth:`Plant.frame
<plow_slip_ros.sim.plant.Plant.frame>`, :meth:`Plant.contact
<plow_slip_ros.sim.plant.Plant.contact>` and :meth:`RigidBody.step
<plow_slip_ros.sim.dynamics.RigidBody.step>`, written as loops over the contact elements
instead of batched array products, and Heun's steps between two refreshes of the contact frame
in one call (:meth:`CompiledBody.advance`); :mod:`~plow_slip_ros.sim.backend` selects one or the
other. Only the order of the operations differs (round-off, about 1e-16 relative per sum).

Per element (p_x, p_y) of a patch with heading ψ (c, s = cos ψ, sin ψ), belt speed V_b, travel
e from the patch front, residence time e/max(V_b, V_min) and the lever arms
a_x = s·p_x − c·p_y, a_y = c·p_x + s·p_y (module docstring of :mod:`~plow_slip_ros.sim.plant`)::

    s_x = c·u + s·v + a_x·ω − V_b              s_y = −s·u + c·v + a_y·ω  (+ v'_y − v_y)
    j_x/K_x = s_x·e/(V_b·K_x)                  j_y/K_y = (s_y + ω·e/2)·e/(V_b·K_y)
    r = √((j_x/K_x)² + (j_y/K_y)²)
    t = −(1 − exp(−r))·τ_max·dA/√(s_x² + s_y² + ε²)     (f_x, f_y) = (t·s_x, c_y·t·s_y)
    t = −(1 − exp(−r))·τ_max·dA/r                      (f_x, f_y) = (t·j_x/K_x, c_y·t·j_y/K_y)
    (ΣF_x, ΣF_y, ΣM_z) = Σ (c·f_x − s·f_y, s·f_x + c·f_y, a_x·f_x + a_y·f_y) − rolling

(the first t for the slip-velocity direction, the second for the displacement direction;
rolling = Σ (c, s, a_x)·f·dN). The body's Heun step is that of
:mod:`~plow_slip_ros.sim.dynamics`, the lagged lateral slip of each patch integrated alongside.

Caching: ``cache=True`` with :mod:`plow_slip_ros.numba_cache`'s locator (next to this file when
its folder is writable, else under ``$XDG_CACHE_HOME/plow_slip_ros/numba``;
``NUMBA_CACHE_DIR`` overrides both), as the model's kernels.
"""
from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from plow_slip_ros.numba_cache import register_locator
from plow_slip_ros.sim.dynamics import Body, Rates
from plow_slip_ros.sim.plant import (
    LEFT, MIN_BELT_SPEED, MIN_RELAXATION_SPEED, SLIP_SPEED_EPS, Crawler, Plant)
from plow_slip_ros.sim.soil import (
    CONTACT_LENGTH, COHESION, ROLLING, SHEAR_MODULUS_X, SHEAR_MODULUS_Y, TAN_PHI)

register_locator()
_jit = numba.njit(cache=True, nogil=True, error_model='numpy')   # x/0 -> inf/nan, as numpy

#: Columns of the per-element array of a frame (:func:`frame_kernel`).
(PX, PY, COS, SIN, BELT, TRAVEL, ARM_X, ARM_Y, GAIN_X, GAIN_Y, STRENGTH_AREA,
 ROLLING_LOAD) = range(12)
ELEMENT_COLUMNS = 12
#: Columns of the per-patch constants (:class:`CompiledPlant`).
(P_X, P_Y, P_LENGTH, P_WIDTH, P_SIDE, P_STEERED, P_REF_LOAD) = range(7)
#: Entries of the plant's scalar constants (:class:`CompiledPlant`).
(C_WEIGHT, C_COG_HEIGHT, C_GAUGE, C_FRONT_SHARE, C_DRAFT_HEIGHT, C_WHEELBASE, C_TRACKED,
 C_EXPONENT, C_EXTRA_KY, C_WEIGHT_FRACTION, C_LATERAL, C_BY_DISPLACEMENT, C_SOIL_START,
 C_SOIL_STEP, C_STRENGTH, C_STRENGTH_X0, C_STRENGTH_STEP) = range(17)
_EPS2 = SLIP_SPEED_EPS ** 2
_NO_LAG = np.zeros(0)


@_jit
def _soil_index(x, start, step, size):
    """Nearest grid point of ``odom`` x: rint((x − x₀)/Δx) clipped to the grid."""
    i = int(np.rint((x - start) / step))
    return min(max(i, 0), size - 1)


@_jit
def _strength(x, values, x0, step):
    """g(x) by linear interpolation, held beyond both ends (StrengthField.factor)."""
    k = min(max((x - x0) / step, 0.0), values.size - 1.0)
    i = min(int(k), values.size - 2)
    frac = k - i
    return values[i] * (1.0 - frac) + values[i + 1] * frac


@_jit
def frame_kernel(x, heading, roll, draft, steering, track_speed, speed_ratio, const, patches,
                 pid, xi_unit, zeta_unit, soil, strength):
    """Everything about the elements that does not depend on the body velocities.

    Normal loads N_left/right = G·(cos α/2 ∓ h·sin α/B) (a wheeled tractor split by the static
    front share x_r/l, D·h_d/(2l) moved from each front to each rear patch), clipped at 0; the
    soil at each element's ``odom`` x at the reference geometry (nearest grid point); patch
    length a = a_ref (crawler) or a_ref·(N/N_ref)^p·c_soil (tyre, soil at the patch centre);
    τ_max = (c + N/(a·b)·tan φ)·g(x); per element dA = a·b/n_e, dN = N/n_e.

    Returns:
        (elements (n, ELEMENT_COLUMNS), patch lateral map (P, 3), rolling resultant (3,),
        patch loads (P,), truth (6,): μ, f and K_x of the left and the right side).
    """
    n_p = patches.shape[0]
    n = pid.shape[0]
    grid_size = soil.shape[1]
    tracked = const[C_TRACKED] > 0.0
    ch, sh = math.cos(heading), math.sin(heading)
    # patch loads (Plant.patch_loads), clipped at zero
    weight = const[C_WEIGHT]
    base = 0.5 * math.cos(roll)
    shift = const[C_COG_HEIGHT] * math.sin(roll) / const[C_GAUGE]
    n_left, n_right = weight * (base - shift), weight * (base + shift)
    loads = np.empty(n_p)
    if tracked:
        loads[0], loads[1] = n_left, n_right
    else:
        share = const[C_FRONT_SHARE]
        transfer = 0.5 * draft * const[C_DRAFT_HEIGHT] / const[C_WHEELBASE]
        loads[0] = share * n_left - transfer
        loads[1] = share * n_right - transfer
        loads[2] = (1.0 - share) * n_left + transfer
        loads[3] = (1.0 - share) * n_right + transfer
    for p in range(n_p):
        loads[p] = max(loads[p], 0.0)
    # patch length, belt speed, heading
    length = np.empty(n_p)
    belt = np.empty(n_p)
    cp = np.empty(n_p)
    sp = np.empty(n_p)
    patch_lateral = np.empty((n_p, 3))
    for p in range(n_p):
        ref = patches[p, P_LENGTH]
        side = int(patches[p, P_SIDE])
        if tracked:
            length[p] = ref
            belt[p] = track_speed * ((1.0 - speed_ratio) if side == LEFT else
                                     (1.0 + speed_ratio))
        else:
            centre = x + ch * patches[p, P_X] - sh * patches[p, P_Y]
            g = soil[side, _soil_index(centre, const[C_SOIL_START], const[C_SOIL_STEP],
                                       grid_size), CONTACT_LENGTH]
            length[p] = (ref * (loads[p] / patches[p, P_REF_LOAD]) ** const[C_EXPONENT]) * g
            belt[p] = track_speed
        psi = steering if patches[p, P_STEERED] > 0.0 else 0.0
        cp[p], sp[p] = math.cos(psi), math.sin(psi)
        patch_lateral[p, 0] = -sp[p]
        patch_lateral[p, 1] = cp[p]
        patch_lateral[p, 2] = cp[p] * patches[p, P_X] + sp[p] * patches[p, P_Y]
    # elements
    el = np.empty((n, ELEMENT_COLUMNS))
    rolling = np.zeros(3)
    fraction = const[C_WEIGHT_FRACTION]
    extra_ky = const[C_EXTRA_KY]
    sums = np.zeros(8)          # strength·dA, f·dN, dN, K_x count-weighted: left, right
    counts = np.zeros(2)
    for i in range(n):
        p = pid[i]
        side = int(patches[p, P_SIDE])
        ref = patches[p, P_LENGTH]
        width = patches[p, P_WIDTH]
        bx = patches[p, P_X] + xi_unit[i] * ref
        by = patches[p, P_Y] + zeta_unit[i] * width
        element_x = x + ch * bx - sh * by
        j = _soil_index(element_x, const[C_SOIL_START], const[C_SOIL_STEP], grid_size)
        area = length[p] * width
        xi = xi_unit[i] * length[p]
        zeta = zeta_unit[i] * width
        c, s = cp[p], sp[p]
        px = patches[p, P_X] + c * xi - s * zeta
        py = patches[p, P_Y] + s * xi + c * zeta
        travel = 0.5 * length[p] - xi
        residence = travel / max(belt[p], MIN_BELT_SPEED)
        tau_max = soil[side, j, COHESION] + (loads[p] / area) * soil[side, j, TAN_PHI]
        if const[C_STRENGTH] > 0.0:
            tau_max = tau_max * _strength(element_x, strength, const[C_STRENGTH_X0],
                                          const[C_STRENGTH_STEP])
        d_load = loads[p] * fraction
        strength_area = tau_max * (area * fraction)
        rolling_load = soil[side, j, ROLLING] * d_load
        arm_x = s * px - c * py
        arm_y = c * px + s * py
        el[i, PX] = px
        el[i, PY] = py
        el[i, COS] = c
        el[i, SIN] = s
        el[i, BELT] = belt[p]
        el[i, TRAVEL] = travel
        el[i, ARM_X] = arm_x
        el[i, ARM_Y] = arm_y
        el[i, GAIN_X] = residence * (1.0 / soil[side, j, SHEAR_MODULUS_X])
        el[i, GAIN_Y] = residence * (1.0 / (soil[side, j, SHEAR_MODULUS_Y] + extra_ky))
        el[i, STRENGTH_AREA] = strength_area
        el[i, ROLLING_LOAD] = rolling_load
        rolling[0] += c * rolling_load
        rolling[1] += s * rolling_load
        rolling[2] += arm_x * rolling_load
        k = 0 if side == LEFT else 1
        sums[k] += strength_area
        sums[2 + k] += rolling_load
        sums[4 + k] += d_load
        sums[6 + k] += soil[side, j, SHEAR_MODULUS_X]
        counts[k] += 1.0
    truth = np.zeros(6)
    for k in range(2):
        if sums[4 + k] > 0.0:
            truth[k] = sums[k] / sums[4 + k]
            truth[2 + k] = sums[2 + k] / sums[4 + k]
        truth[4 + k] = sums[6 + k] / counts[k]
    return el, patch_lateral, rolling, loads, truth


@_jit
def contact_kernel(el, pid, patch_lateral, rolling, lateral, by_displacement, u, v, w, lag,
                   relax):
    """(ΣF_x, ΣF_y, ΣM_z) [N, N, N·m] of all elements at (u, v, ω) (the module's equations).

    With ``relax`` each element's s_y and j_y/K_y are shifted by v'_y − v_y of its patch
    (``lag`` the lagged lateral slip v'_y, v_y = ``patch_lateral``·(u, v, ω)).
    """
    n_p = patch_lateral.shape[0]
    shift = np.zeros(n_p)
    if relax:
        for p in range(n_p):
            shift[p] = lag[p] - (patch_lateral[p, 0] * u + patch_lateral[p, 1] * v
                                 + patch_lateral[p, 2] * w)
    fx_sum = 0.0
    fy_sum = 0.0
    m_sum = 0.0
    for i in range(el.shape[0]):
        c = el[i, COS]
        s = el[i, SIN]
        sx = c * u + s * v + el[i, ARM_X] * w - el[i, BELT]
        sy = -s * u + c * v + el[i, ARM_Y] * w
        sy_travel = sy + 0.5 * el[i, TRAVEL] * w
        if relax:
            sy += shift[pid[i]]
            sy_travel += shift[pid[i]]
        jx = sx * el[i, GAIN_X]            # j_x/K_x
        jy = sy_travel * el[i, GAIN_Y]     # j_y/K_y
        r = math.sqrt(jx * jx + jy * jy)
        if by_displacement:
            t = math.expm1(-r) * el[i, STRENGTH_AREA] / max(r, 1e-300)
            fx = t * jx
            fy = lateral * (t * jy)
        else:
            t = math.expm1(-r) * el[i, STRENGTH_AREA] / math.sqrt(sx * sx + sy * sy + _EPS2)
            fx = t * sx
            fy = lateral * (t * sy)
        fx_sum += c * fx - s * fy
        fy_sum += s * fx + c * fy
        m_sum += el[i, ARM_X] * fx + el[i, ARM_Y] * fy
    return fx_sum - rolling[0], fy_sum - rolling[1], m_sum - rolling[2]


@_jit
def _kinematic_lateral(patch_lateral, u, v, w):
    out = np.empty(patch_lateral.shape[0])
    for p in range(out.size):
        out[p] = patch_lateral[p, 0] * u + patch_lateral[p, 1] * v + patch_lateral[p, 2] * w
    return out


@_jit
def advance_kernel(el, pid, patch_lateral, rolling, lateral, by_displacement, state, rates,
                   ext, lag, relax, sigma, mass, inertia, dt, count, move):
    """``count`` Heun steps of the rigid body on a held frame and external load.

    ``state`` = (x, y, θ, u, v, ω), ``rates`` = (u̇, v̇, ω̇) at ``state``. Per step
    (:meth:`RigidBody.step <plow_slip_ros.sim.dynamics.RigidBody.step>`): predictor
    z₂ = z + h·ż(z), corrector z' = z + h/2·(ż(z) + ż(z₂)); with ``relax`` the lagged slip
    d(v'_y)/dt = (max(|u|, u_min)/σ)·(v_y − v'_y) by Heun alongside; ``move=False`` holds
    the pose. The rates of the next step come from the contact at the new state.

    Returns:
        (state after the steps (6,), lag after the steps).
    """
    ex, ey, em = ext[0], ext[1], ext[2]
    x, y, th, u, v, w = state[0], state[1], state[2], state[3], state[4], state[5]
    du1, dv1, dw1 = rates[0], rates[1], rates[2]
    lag = lag.copy()
    for step in range(count):
        if step > 0:
            cx, cy, cm = contact_kernel(el, pid, patch_lateral, rolling, lateral,
                                        by_displacement, u, v, w, lag, relax)
            du1 = (cx + ex) / mass + v * w
            dv1 = (cy + ey) / mass - u * w
            dw1 = (cm + em) / inertia
        u2, v2, w2 = u + dt * du1, v + dt * dv1, w + dt * dw1
        if relax:
            rate = max(abs(u), MIN_RELAXATION_SPEED) / sigma
            dl1 = rate * (_kinematic_lateral(patch_lateral, u, v, w) - lag)
            lag2 = lag + dt * dl1
            cx, cy, cm = contact_kernel(el, pid, patch_lateral, rolling, lateral,
                                        by_displacement, u2, v2, w2, lag2, relax)
            lag = lag + 0.5 * dt * (dl1 + rate * (_kinematic_lateral(patch_lateral, u2, v2, w2)
                                                  - lag2))
        else:
            cx, cy, cm = contact_kernel(el, pid, patch_lateral, rolling, lateral,
                                        by_displacement, u2, v2, w2, lag, relax)
        if move:
            cth, sth = math.cos(th), math.sin(th)
            dx1, dy1 = u * cth - v * sth, u * sth + v * cth
            th2 = th + dt * w
            cth2, sth2 = math.cos(th2), math.sin(th2)
            x += 0.5 * dt * (dx1 + u2 * cth2 - v2 * sth2)
            y += 0.5 * dt * (dy1 + u2 * sth2 + v2 * cth2)
            th += 0.5 * dt * (w + w2)
        u += 0.5 * dt * (du1 + (cx + ex) / mass + v2 * w2)
        v += 0.5 * dt * (dv1 + (cy + ey) / mass - u2 * w2)
        w += 0.5 * dt * (dw1 + (cm + em) / inertia)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = x, y, th, u, v, w
    return out, lag


class PackedFrame:
    """A contact frame of the compiled path: the packed element data and the frame's truth.

    ``elements`` (n × :data:`ELEMENT_COLUMNS`), ``patch_lateral`` (patches × 3), ``rolling``
    (3,) and, as on a :class:`~plow_slip_ros.sim.plant.ContactFrame`, ``patch_loads``,
    ``mu_side``, ``f_side`` and ``k_side``.
    """

    __slots__ = ('elements', 'patch_lateral', 'rolling', 'patch_loads', 'mu_side', 'f_side',
                 'k_side')


class CompiledBody:
    """The rigid body of :class:`~plow_slip_ros.sim.dynamics.RigidBody` on compiled kernels.

    The same interface (:meth:`frame`, :meth:`initial_lag`, :meth:`rates`, :meth:`advance`);
    the plant's constants are packed once.

    Args:
        plant: The contact model (its layout, soils and strength field).
        dt: Step h [s].
    """

    def __init__(self, plant: Plant, dt: float) -> None:
        """Pack the plant's constants for the kernels."""
        v = plant.vehicle
        self.plant = plant
        self.dt = dt
        self.mass = v.mass
        self.inertia = v.yaw_inertia
        self.sigma = v.relaxation_length
        self.relax = self.sigma > 0.0
        tracked = isinstance(v, Crawler)
        self.patches = np.ascontiguousarray(np.stack(
            [plant.patch_x, plant.patch_y, plant.patch_length_ref, plant.patch_width,
             plant.patch_side.astype(float), plant.patch_steered.astype(float),
             plant.reference_loads], axis=1))
        self.pid = np.ascontiguousarray(plant.pid, dtype=np.int64)
        self.xi_unit = np.ascontiguousarray(plant.xi_unit, dtype=float)
        self.zeta_unit = np.ascontiguousarray(plant.zeta_unit, dtype=float)
        self.soil = np.array(plant.soil_map.grid, dtype=float, order='C')
        strength = plant.strength
        self.strength = (np.zeros(2) if strength is None
                         else np.ascontiguousarray(strength.values, dtype=float))
        const = np.zeros(17)
        const[C_WEIGHT] = v.weight
        const[C_COG_HEIGHT] = v.cog_height
        const[C_GAUGE] = v.gauge
        if not tracked:
            const[C_FRONT_SHARE] = v.front_load_share
            const[C_WHEELBASE] = v.wheelbase
            const[C_EXPONENT] = v.contact_length_exponent
        else:
            const[C_WHEELBASE] = 1.0
        const[C_DRAFT_HEIGHT] = plant.draft_height
        const[C_TRACKED] = 1.0 if tracked else 0.0
        const[C_EXTRA_KY] = plant.extra_ky
        const[C_WEIGHT_FRACTION] = plant.weight_fraction
        const[C_LATERAL] = plant.lateral
        const[C_BY_DISPLACEMENT] = 1.0 if plant.by_displacement else 0.0
        const[C_SOIL_START] = plant.soil_map.start
        const[C_SOIL_STEP] = plant.soil_map.step
        if strength is not None:
            const[C_STRENGTH] = 1.0
            const[C_STRENGTH_X0] = strength.x0
            const[C_STRENGTH_STEP] = strength.step
        self.const = const
        self.lateral = float(plant.lateral)
        self.by_displacement = bool(plant.by_displacement)

    def frame(self, x: float, y: float, heading: float, roll: float, draft: float,
              steering: float, track_speed: float, speed_ratio: float) -> PackedFrame:
        """The packed :meth:`~plow_slip_ros.sim.plant.Plant.frame` (the same arguments)."""
        el, lateral, rolling, loads, truth = frame_kernel(
            float(x), float(heading), float(roll), float(draft), float(steering),
            float(track_speed), float(speed_ratio), self.const, self.patches, self.pid,
            self.xi_unit, self.zeta_unit, self.soil, self.strength)
        f = PackedFrame()
        f.elements, f.patch_lateral, f.rolling, f.patch_loads = el, lateral, rolling, loads
        f.mu_side = (float(truth[0]), float(truth[1]))
        f.f_side = (float(truth[2]), float(truth[3]))
        f.k_side = (float(truth[4]), float(truth[5]))
        return f

    def initial_lag(self, frame: PackedFrame, u: float, v: float, w: float) -> Any:
        """The lagged lateral slip of every patch at rest on its kinematic value (or None)."""
        return frame.patch_lateral @ np.array((u, v, w)) if self.relax else None

    def forces(self, frame: PackedFrame, u: float, v: float, w: float,
               lag: Any) -> tuple[float, float, float]:
        """The contact resultants (C_x, C_y, C_z) at (u, v, ω), lagged slip if any."""
        return contact_kernel(frame.elements, self.pid, frame.patch_lateral, frame.rolling,
                              self.lateral, self.by_displacement, float(u), float(v),
                              float(w), _NO_LAG if lag is None else lag, lag is not None)

    def rates(self, frame: PackedFrame, body: Body, ext: tuple[float, float, float],
              lag: Any) -> Rates:
        """The accelerations of :meth:`RigidBody.rates` at ``body``."""
        u, v, w = body.u, body.v, body.w
        cx, cy, cm = self.forces(frame, u, v, w, lag)
        ex, ey, em = ext
        return Rates((cx + ex) / self.mass + v * w, (cy + ey) / self.mass - u * w,
                     (cm + em) / self.inertia, cx, cy, cm)

    def advance(self, frame: PackedFrame, body: Body, rates: Rates,
                ext: tuple[float, float, float], lag: Any, count: int,
                move: bool = True) -> tuple[Body, Any]:
        """``count`` Heun steps from ``body`` (its ``rates`` known) on the held frame."""
        state = np.array((body.x, body.y, body.heading, body.u, body.v, body.w))
        out, new_lag = advance_kernel(
            frame.elements, self.pid, frame.patch_lateral, frame.rolling, self.lateral,
            self.by_displacement, state, np.array((rates.du, rates.dv, rates.dw)),
            np.array((float(ext[0]), float(ext[1]), float(ext[2]))),
            _NO_LAG if lag is None else lag, self.relax, self.sigma, self.mass,
            self.inertia, self.dt, int(count), bool(move))
        return (Body(float(out[0]), float(out[1]), float(out[2]), float(out[3]),
                     float(out[4]), float(out[5])), None if lag is None else new_lag)
