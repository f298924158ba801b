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
"""Online identification of the draft sensitivity: what the tractor needs, per newton of draft.

Recursive least squares with exponential forgetting (docs/model.md §8b) of the slow part of
the need the tractor shows beyond the kinematic control::

    y = LP_Ts(LP_T(c_meas) + first_order(omega/V))   (c_k = -first_order(omega/V))
    D = LP_Ts(max(-F_x, 0))                    (the slow draft, base_link)
    y = a + b (D - D_c) + e,   e ~ N(0, sigma_y^2)

with Ts = ``identification.time_constant``, LP_T the tyres' relaxation lag T = sigma/V of the
residual observer (``observer.relaxation_length``: the yaw rate answers the control lagged so),
D_c the slow draft of the first update (the
regression's centre, kept with the estimate). Per update (at most one per Ts, so that the
samples are about independent), theta = (a, b), h = (1, D - D_c), lambda = exp(-dt_u/T_f)
with dt_u the time since the last update (at most Ts), T_f ``identification.forgetting_time``
and q_a ``identification.offset_rate``, a random walk of the offset: the soil under the tyres
moves the need without the draft (a soil change, the strength's variation along the pass), and
an offset that follows it keeps those moves out of the slope::

    P <- P / lambda + diag(q_a^2 dt_u, 0),  each variance then capped at the prior's P0_ii
    K = P h / (h^T P h + sigma_y^2)
    theta <- theta + K (y - h^T theta),   P <- (I - K h^T) P

The prior (the first update, unless a saved estimate was loaded): a0 = y, b0 = the model's
secant slope (c_ff(D) - c_ff(0)) / D at that draft, P0 = diag(sigma_a^2, sigma_b^2) of
``identification.offset_prior_std`` and ``slope_prior_std``: a weak prior, the data decide.

Gates (no update, nothing forgotten, the estimate kept): speed below ``adaptation.min_speed``,
no measured control, slow draft below ``identification.min_draft`` (the plow out of the
ground: the headland turn is no evidence), the slow need moving faster than
``identification.max_need_rate`` (steady control only), and the slow draft's standard
deviation over ``identification.excitation_time`` (an exponentially weighted variance) below
``identification.min_draft_std`` (no excitation: only a is seen, and the forgetting would wind
up b's variance).

The feed-forward's draft dependence becomes the tractor's, weighted by the confidence
w = clip(1 - sigma_b / sigma_b0, 0, 1) (sigma_b = sqrt(P_bb))::

    c_ff,eff = c_ff(0) + w b D_f

with D_f the cycle's (fast) draft and c_ff(0) the model's feed-forward at zero load: until the
slope is known (w = 0) the feed-forward does not follow the draft at all, so a wrong preset
slope cannot overshoot the plow-in; the residual observer carries the offset a.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from plow_slip_ros.formats.estimate_file import estimate_fields, write_estimate_fields
from plow_slip_ros.pipeline.records import NS


class IdentificationStatus(enum.Enum):
    """What the last cycle of the identification did (its code is the published number)."""

    OFF = 0              # identification.enabled false
    UPDATED = 1          # this cycle updated the estimate
    WAITING = 2          # gates open, the next update is due after identification.time_constant
    SLOW = 3             # below adaptation.min_speed
    NO_CONTROL = 4       # no measured control
    PLOW_OUT = 5         # slow draft below identification.min_draft
    STEERING = 6         # the slow need moves faster than identification.max_need_rate
    NO_EXCITATION = 7    # the slow draft's std below identification.min_draft_std


@dataclass(frozen=True)
class DraftEstimate:
    """The identified need y = a + b (D - D_c), with its covariance; what a field file holds.

    Attributes:
        offset: a [rad or 1], the slow need at D_c.
        slope: b [rad/N or 1/N].
        covariance: P, ((P_aa, P_ab), (P_ab, P_bb)).
        centre: D_c [N].
        prior_slope_std: sigma_b0 [rad/N or 1/N], the prior's (the confidence is relative).
        updates: Updates so far (a loaded estimate keeps its count).
    """

    offset: float
    slope: float
    covariance: tuple[tuple[float, float], tuple[float, float]]
    centre: float
    prior_slope_std: float
    updates: int = 0

    @property
    def slope_std(self) -> float:
        """sigma_b = sqrt(P_bb)."""
        return math.sqrt(max(self.covariance[1][1], 0.0))

    @property
    def offset_std(self) -> float:
        """sigma_a = sqrt(P_aa)."""
        return math.sqrt(max(self.covariance[0][0], 0.0))

    @property
    def confidence(self) -> float:
        """The confidence w = clip(1 - sigma_b / sigma_b0, 0, 1): 0 at the prior, 1 if known."""
        if self.prior_slope_std <= 0.0:
            return 0.0
        return min(max(1.0 - self.slope_std / self.prior_slope_std, 0.0), 1.0)

    def need(self, draft: float) -> float:
        """The need a + b (D - D_c) at the draft D [rad or 1]."""
        return self.offset + self.slope * (draft - self.centre)


@dataclass(frozen=True)
class IdentificationSettings:
    """The identification.* parameters (and adaptation.min_speed), SI units."""

    time_constant: float
    forgetting_time: float
    min_speed: float
    min_draft: float
    max_need_rate: float
    excitation_time: float
    min_draft_std: float
    need_noise: float
    offset_prior_std: float
    slope_prior_std: float
    offset_rate: float = 0.0
    relaxation_length: float = 0.0

    @classmethod
    def of(cls, s: Any) -> IdentificationSettings:
        """From the node settings."""
        return cls(s.identification_time_constant, s.identification_forgetting_time,
                   s.adaptation_min_speed, s.identification_min_draft,
                   s.identification_max_need_rate, s.identification_excitation_time,
                   s.identification_min_draft_std, s.identification_need_noise,
                   s.identification_offset_prior_std, s.identification_slope_prior_std,
                   s.identification_offset_rate, s.observer_relaxation_length)


class DraftIdentifier:
    """The recursive least squares of the module docstring; holds between passes.

    Args:
        estimate: A saved estimate to start from (its covariance is the prior's), or None:
            the prior comes from the model at the first update.
    """

    def __init__(self, estimate: DraftEstimate | None = None) -> None:
        """Start from ``estimate`` (or nothing), with the slow filters empty."""
        self.estimate = estimate
        self.status = IdentificationStatus.OFF
        self._last_ns: int | None = None
        self._draft: float | None = None      # D, slow
        self._need: float | None = None       # y, slow
        self._lagged: float | None = None     # LP_T(c_meas)
        self._need_rate = 0.0                 # dy/dt [unit/s]
        self._mean: float | None = None       # the slow draft's weighted mean and variance
        self._variance = 0.0
        self._update_ns: int | None = None

    def reset_filters(self) -> None:
        """Empty the slow filters (after a gap); the estimate is kept."""
        self._last_ns = self._draft = self._need = self._mean = self._lagged = None
        self._variance = self._need_rate = 0.0

    def _filter(self, stamp_ns: int, draft: float, need: float, s: IdentificationSettings,
                gap: float) -> float:
        """Advance the slow filters to ``stamp_ns``; the interval dt [s] (0 on a restart)."""
        last = self._last_ns
        if last is None or not 0 <= stamp_ns - last <= gap * NS:
            self.reset_filters()
            self._last_ns, self._draft, self._need, self._mean = stamp_ns, draft, need, draft
            return 0.0
        dt = (stamp_ns - last) / NS
        g = 1.0 - math.exp(-dt / s.time_constant)
        old_need = self._need
        assert self._draft is not None and old_need is not None and self._mean is not None
        self._draft += g * (draft - self._draft)
        self._need = old_need + g * (need - old_need)
        self._need_rate = (self._need - old_need) / dt if dt > 0.0 else 0.0
        ge = 1.0 - math.exp(-dt / s.excitation_time)
        deviation = self._draft - self._mean
        self._mean += ge * deviation
        self._variance = (1.0 - ge) * (self._variance + ge * deviation * deviation)
        self._last_ns = stamp_ns
        return dt

    @property
    def slow(self) -> tuple[float, float, float] | None:
        """(slow draft D [N], slow need y, draft std over the window [N]); None before data."""
        if self._draft is None or self._need is None:
            return None
        return self._draft, self._need, math.sqrt(self._variance)

    def update(self, stamp_ns: int, draft: float, control: float | None, kinematic: float,
               speed: float, settings: IdentificationSettings,
               model_slope: Any) -> IdentificationStatus:
        """One cycle at ``stamp_ns``; returns (and keeps) its status.

        Args:
            stamp_ns: the cycle's wrench stamp.
            draft: max(-F_x, 0) of the cycle's filtered wrench [N].
            control: c_meas of the cycle [rad or 1], None without a measured control.
            kinematic: first_order(omega/V) = -c_k [rad or 1].
            speed: |v| at C [m/s].
            settings: the tuning.
            model_slope: callable ``(D) -> b0``, the model's secant slope at the draft D
                (called once, for the prior of the first update).
        """
        s = settings
        if speed < s.min_speed or control is None:
            self.reset_filters()
            self.status = IdentificationStatus.SLOW if speed < s.min_speed \
                else IdentificationStatus.NO_CONTROL
            return self.status
        lagged, last = self._lagged, self._last_ns
        if lagged is None or last is None or s.relaxation_length <= 0.0 or stamp_ns <= last:
            lagged = control
        else:
            lagged += (1.0 - math.exp(-(stamp_ns - last) / NS * speed / s.relaxation_length)) \
                * (control - lagged)
        self._filter(stamp_ns, draft, lagged + kinematic, s,
                     gap=max(5.0 * s.time_constant, 0.5))
        self._lagged = lagged
        d, y, std = self.slow  # type: ignore[misc]
        if d < s.min_draft:
            self.status = IdentificationStatus.PLOW_OUT
        elif abs(self._need_rate) > s.max_need_rate:
            self.status = IdentificationStatus.STEERING
        elif std < s.min_draft_std:
            self.status = IdentificationStatus.NO_EXCITATION
        elif self._update_ns is not None and \
                0 <= stamp_ns - self._update_ns < s.time_constant * NS:
            self.status = IdentificationStatus.WAITING
        else:
            self._rls(stamp_ns, d, y, s, model_slope)
            self.status = IdentificationStatus.UPDATED
        return self.status

    def _rls(self, stamp_ns: int, d: float, y: float, s: IdentificationSettings,
             model_slope: Any) -> None:
        """One update of the module docstring with the sample (D, y)."""
        est = self.estimate
        prior = np.diag((s.offset_prior_std ** 2, s.slope_prior_std ** 2))
        if est is None:
            est = DraftEstimate(float(y), float(model_slope(d)),
                                ((prior[0, 0], 0.0), (0.0, prior[1, 1])), float(d),
                                s.slope_prior_std, 0)
        else:
            prior[1, 1] = max(prior[1, 1], est.prior_slope_std ** 2)
        last = self._update_ns
        elapsed = s.time_constant if last is None or stamp_ns <= last else \
            min((stamp_ns - last) / NS, s.time_constant)
        p = np.array(est.covariance, dtype=float) * math.exp(elapsed / s.forgetting_time)
        p[0, 0] += s.offset_rate ** 2 * elapsed
        for i in range(2):   # the prior bounds each variance (the correlation is kept)
            if p[i, i] > prior[i, i]:
                scale = math.sqrt(prior[i, i] / p[i, i])
                p[i, :] *= scale
                p[:, i] *= scale
        h = np.array((1.0, d - est.centre))
        ph = p @ h
        gain = ph / (float(h @ ph) + s.need_noise ** 2)
        theta = np.array((est.offset, est.slope)) + gain * (y - est.need(d))
        p = p - np.outer(gain, ph)
        p = 0.5 * (p + p.T)
        self.estimate = replace(
            est, offset=float(theta[0]), slope=float(theta[1]),
            covariance=((float(p[0, 0]), float(p[0, 1])), (float(p[1, 0]), float(p[1, 1]))),
            updates=est.updates + 1)
        self._update_ns = stamp_ns

    def feedforward(self, zero_load: float, draft: float) -> float:
        """c_ff,eff = c_ff(0) + w b D_f (module docstring); c_ff(0) without an estimate."""
        est = self.estimate
        if est is None:
            return zero_load
        return zero_load + est.confidence * est.slope * draft


def load_estimate(path: str, control: str) -> DraftEstimate:
    """A saved estimate (:mod:`plow_slip_ros.formats.estimate_file`) for the ``control``.

    Raises:
        ConfigFileError: the file is missing or bad (one line).
    """
    f = estimate_fields(path, control)
    return DraftEstimate(f['offset'], f['slope'], f['covariance'], f['centre'],
                         f['prior_slope_std'], f['updates'])


def save_estimate(path: str, control: str, estimate: DraftEstimate) -> None:
    """Write ``estimate`` as a field file (atomically).

    Raises:
        ConfigFileError: it cannot be written.
    """
    write_estimate_fields(path, control, {
        'offset': estimate.offset, 'slope': estimate.slope,
        'covariance': estimate.covariance, 'centre': estimate.centre,
        'prior_slope_std': estimate.prior_slope_std, 'updates': estimate.updates})
