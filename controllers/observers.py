"""Nonlinear disturbance observer (Chen-type), docs/control_design.md §3.5; replaces the paper's eqs. 42–47.

Per channel, with the nominal diagonal model m ν̇ = f(ν) + τ + d:

    surge f_u = m22 v r − d11 u,   yaw f_r = (m11 − m22) u v − d33 r,   sway (diagnostic) f_v = −m11 u r − d22 v
    continuous:  d̂ = z + L m ν,  ż = −L z − L (f(ν) + τ + L m ν)   ⇒  d̂̇ = L (d − d̂)
    discrete (trapezoidal in f, exact filter pole a = 1 − e^{−L dt}):
    d̂_k = d̂_{k−1} + a·( m (ν_k − ν_{k−1})/dt − ½(f_k + f_{k−1}) − τ_{k−1} − d̂_{k−1} ),  d̂_0 = 0

τ_{k−1} must be the *applied* (post-actuator) force: the observer keeps the last τ it was told
(:meth:`NDO.applied`), or the controller's own saturated output if nobody tells it otherwise.
d̂ is the lumped disturbance (environment + model error); d̂_v cannot be compensated (no sway
actuator) and is only logged. Estimation error is bounded by sup|ḋ|/L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from usv_gym._numba import compiled
from usv_gym.forces import diagonal_coriolis_damping
from usv_gym.vessels import VesselParams, get_vessel

from .base import GainsBase

__all__ = [
    "NDO",
    "NDOGains",
    "ndo_update_row",
    "NDO_COLS",
    "wave_notch_coefficients",
    "wave_filter_row",
    "pack_wave_filter",
    "NWF_P",
    "wave_filtered_feedback",
    "NWF_S",
    "WAVE_FILTER_RANGES",
    "WAVE_FILTER_DIMS",
]

# state columns: estimates, previous ν, previous f, previous applied τ, initialised flag
O_DU, O_DV, O_DR, O_U, O_V, O_R, O_FU, O_FV, O_FR, O_TU, O_TR, O_INIT = range(12)
NOBS = 12
NDO_COLS = ("d_hat_u", "d_hat_v", "d_hat_r")


@dataclass(frozen=True)
class NDOGains(GainsBase):
    """Observer bandwidths (§3.8). Keep L·dt ≤ 0.5."""

    L_u: float = 5.0  # 1/s, surge
    L_r: float = 2.0  # 1/s, yaw
    L_v: float = 2.0  # 1/s, sway (diagnostic only)

    _RANGES: ClassVar = {n: (0.0, 1e3, True, False) for n in ("L_u", "L_r", "L_v")}
    _DIMS: ClassVar = {"L_u": (0, -1), "L_r": (0, -1), "L_v": (0, -1)}


@compiled
def ndo_update_row(ob, i, m11, m22, m33, d11, d22, d33, L_u, L_v, L_r, u, v, r, dt):
    """Advance row i of the observer state ``ob`` to ν_k = (u, v, r) using its stored ν_{k−1}, f_{k−1}, τ_{k−1}.

    Returns (d̂u [N], d̂v [N], d̂r [N·m]).
    """
    cu, cv, cr, du, dv, dr = diagonal_coriolis_damping(m11, m22, d11, d22, d33, u, v, r)
    fu, fv, fr = -cu - du, -cv - dv, -cr - dr  # f(ν) = −C(ν)ν − D ν of the nominal model (paper eq. 2)
    if ob[i, O_INIT] != 0.0:
        au = 1.0 - math.exp(-L_u * dt)
        av = 1.0 - math.exp(-L_v * dt)
        ar = 1.0 - math.exp(-L_r * dt)
        ob[i, O_DU] += au * (m11 * (u - ob[i, O_U]) / dt - 0.5 * (fu + ob[i, O_FU]) - ob[i, O_TU] - ob[i, O_DU])
        ob[i, O_DV] += av * (m22 * (v - ob[i, O_V]) / dt - 0.5 * (fv + ob[i, O_FV]) - ob[i, O_DV])
        ob[i, O_DR] += ar * (m33 * (r - ob[i, O_R]) / dt - 0.5 * (fr + ob[i, O_FR]) - ob[i, O_TR] - ob[i, O_DR])
    ob[i, O_U], ob[i, O_V], ob[i, O_R] = u, v, r
    ob[i, O_FU], ob[i, O_FV], ob[i, O_FR] = fu, fv, fr
    ob[i, O_INIT] = 1.0
    return ob[i, O_DU], ob[i, O_DV], ob[i, O_DR]


@compiled
def _ndo_update(ob, q, state, tau_prev, dt, out):
    """Batch update. q = (m11, m22, m33, d11, d22, d33, L_u, L_v, L_r); tau_prev (n, 2) or empty."""
    for i in range(ob.shape[0]):
        if tau_prev.shape[0] == ob.shape[0]:
            ob[i, O_TU], ob[i, O_TR] = tau_prev[i, 0], tau_prev[i, 1]
        du, dv, dr = ndo_update_row(
            ob, i, q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], state[i, 3], state[i, 4], state[i, 5], dt
        )
        out[i, 0], out[i, 1], out[i, 2] = du, dv, dr


class NDO:
    """The observer as an object: ``reset(n)``, ``update(state, dt, tau_prev=None) -> d̂ (n, 3)``, ``applied(τ)``.

    :class:`~controllers.aismc_ndo.AISMCNDO` owns one and calls :func:`ndo_update_row` on its
    ``state`` array from inside its own kernel (so no extra Python call per step).
    """

    def __init__(self, vessel: VesselParams | str = "paper", gains: NDOGains | None = None):
        self.vessel = get_vessel(vessel)
        self.gains = gains if gains is not None else NDOGains()
        if not isinstance(self.gains, NDOGains):
            raise ValueError(f"gains must be an NDOGains, got {type(self.gains).__name__}")
        g = self.gains
        self.q = np.array([*self.vessel.nominal_diagonal(), g.L_u, g.L_v, g.L_r])
        self.n = 0
        self.reset(1)

    def reset(self, n: int = 1) -> None:
        n = int(n)
        if n != self.n:
            self.n = n
            self.state = np.zeros((n, NOBS))
            self._out = np.zeros((n, 3))
        self.state[:] = 0.0

    def applied(self, tau) -> None:
        """Record the applied τ = (τu [N], τr [N·m]) of the step just taken ((2,) or (n, 2))."""
        self.state[:, O_TU : O_TR + 1] = np.asarray(tau, dtype=np.float64).reshape(-1, 2)

    def update(self, state, dt: float, tau_prev=None) -> np.ndarray:
        """Feed ν_k (from state (6,)/(n, 6)); returns d̂ = (d̂u [N], d̂v [N], d̂r [N·m]) as (3,)/(n, 3)."""
        st = np.ascontiguousarray(np.asarray(state, dtype=np.float64).reshape(-1, 6))
        tp = (
            np.zeros((0, 2))
            if tau_prev is None
            else np.ascontiguousarray(np.asarray(tau_prev, dtype=np.float64).reshape(-1, 2))
        )
        if st.shape[0] != self.n:
            raise ValueError(f"state must have {self.n} rows after reset({self.n}), got shape {np.shape(state)}")
        _ndo_update(self.state, self.q, st, tp, float(dt), self._out)
        return self._out[0].copy() if np.ndim(state) == 1 else self._out.copy()

    @property
    def estimate(self) -> np.ndarray:
        """Current d̂ (n, 3) view: (d̂u [N], d̂v [N], d̂r [N·m])."""
        return self.state[:, O_DU : O_DR + 1]


# ---- causal wave filter of the feedback (Fossen 2021, §13.4.1: notch filtering of the wave-frequency motion) ----
# packed parameters (3, at offset jp of the controller's p): notch frequency ω_n [rad/s] (0 = off: the measurement
# passes unchanged), zero damping ζ_z, pole damping ζ_p; state (15 columns at offset js of cs): a transposed
# direct-form-II biquad (2 states) per channel x − xd, y − yd, ψ − χ_p (unwrapped), u, v, r, the previous wrapped and
# the unwrapped ψ − χ_p, and an initialised flag
NWF_P = 3
NWF_S = 15
# the gain fields every controller with the filter declares (SMCGains, PIDGains): ranges and SI dimensions
WAVE_FILTER_RANGES = {
    "wave_w": (0.0, math.inf, False, False),
    "wave_zeta": (0.0, 1.0, False, False),
    "wave_zeta_p": (0.0, math.inf, True, False),
}
WAVE_FILTER_DIMS = {"wave_w": (0, -1)}


def pack_wave_filter(p, j, g) -> None:
    """The wave filter's parameters and its channel switches (guidance, heading, surge) of gains ``g`` into
    p[j : j + NWF_P + 3]."""
    p[j], p[j + 1], p[j + 2] = g.wave_w, g.wave_zeta, g.wave_zeta_p
    p[j + NWF_P] = float(g.wave_guidance)
    p[j + NWF_P + 1] = float(g.wave_heading)
    p[j + NWF_P + 2] = float(g.wave_surge)


_WF_PSI_RAW, _WF_PSI_UNW, _WF_INIT = 12, 13, 14


@compiled
def wave_notch_coefficients(w, zeta_z, zeta_p, dt):
    """(b0, b1, b2, a1, a2) of the notch h_n(s) = (s² + 2ζ_z ω_n s + ω_n²)/(s² + 2ζ_p ω_n s + ω_n²) (Fossen 2021,
    eq. 13.57; depth ζ_z/ζ_p at ω_n, unit gain at 0 and ∞) discretised by the bilinear transform prewarped at ω_n
    (so the notch stays at ω_n for any dt < π/ω_n), normalised to a0 = 1."""
    K = w / math.tan(0.5 * w * dt)  # s = K (1 − z⁻¹)/(1 + z⁻¹)
    K2, w2 = K * K, w * w
    a0 = K2 + 2.0 * zeta_p * w * K + w2
    b0 = (K2 + 2.0 * zeta_z * w * K + w2) / a0
    b1 = 2.0 * (w2 - K2) / a0
    b2 = (K2 - 2.0 * zeta_z * w * K + w2) / a0
    a2 = (K2 - 2.0 * zeta_p * w * K + w2) / a0
    return b0, b1, b2, b1, a2  # a1 = b1: the same s⁰ and s² terms above and below


@compiled
def _biquad(cs, i, j, b0, b1, b2, a1, a2, x):
    """One step of the biquad with state cs[i, j], cs[i, j + 1] (transposed direct form II) on input x."""
    y = b0 * x + cs[i, j]
    cs[i, j] = b1 * x - a1 * y + cs[i, j + 1]
    cs[i, j + 1] = b2 * x - a2 * y
    return y


@compiled
def _biquad_hold(cs, i, j, b0, b2, a2, x):
    """Set the biquad's state to its steady state for a constant input x (output x: no start transient)."""
    cs[i, j] = (1.0 - b0) * x
    cs[i, j + 1] = (b2 - a2) * x


@compiled
def wave_filter_row(p, cs, i, jp, js, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd):
    """The wave-filtered measurement (x, y, ψ, u, v, r) of row i, each channel through the notch at ω_n = p[i, jp]
    (:func:`wave_notch_coefficients`, ζ_z = p[i, jp + 1], ζ_p = p[i, jp + 2]), state in cs[i, js : js + NWF_S].

    A causal wave filter keeps the first-order (wave-frequency) motion out of the feedback, so the control does not
    spend thrust and yaw moment answering it (Fossen 2021, §13.4 "wave filtering"; Balchen et al. 1976 by a Kalman
    filter, here the notch form). A notch passes a constant unchanged but lags a ramp by 2(ζ_p − ζ_z)/ω_n × its slope
    (0.76 m at 0.8 m/s with ω_n = 0.84 rad/s, ζ_p = 0.5, ζ_z = 0.1), so the channels that ramp are filtered as
    deviations from the reference, which ramps with them: the position as p − p_d (the reference (xd, yd) at the same
    instant), the heading as ψ − χ_p (unwrapped; χ_p = atan2(ẏd, ẋd), the path course); the velocities as they are.
    The first call after a reset starts each filter at its steady state for the present value. ω_n = 0: the
    measurement unchanged (bit for bit) and the state untouched."""
    w = p[i, jp]
    if not w > 0.0:
        return x, y, psi, u, v, r
    b0, b1, b2, a1, a2 = wave_notch_coefficients(w, p[i, jp + 1], p[i, jp + 2], dt)
    chip = math.atan2(vyd, vxd)
    d = psi - chip
    d -= 2.0 * math.pi * math.floor((d + math.pi) / (2.0 * math.pi))  # ψ − χ_p in [−π, π)
    if cs[i, js + _WF_INIT] == 0.0:
        cs[i, js + _WF_PSI_RAW] = d
        cs[i, js + _WF_PSI_UNW] = d
        for c, val in enumerate((x - xd, y - yd, d, u, v, r)):
            _biquad_hold(cs, i, js + 2 * c, b0, b2, a2, val)
        cs[i, js + _WF_INIT] = 1.0
    dd = d - cs[i, js + _WF_PSI_RAW]  # unwrap ψ − χ_p: its step taken the short way round
    dd -= 2.0 * math.pi * math.floor((dd + math.pi) / (2.0 * math.pi))
    du = cs[i, js + _WF_PSI_UNW] + dd
    cs[i, js + _WF_PSI_RAW] = d
    cs[i, js + _WF_PSI_UNW] = du
    xf = xd + _biquad(cs, i, js, b0, b1, b2, a1, a2, x - xd)
    yf = yd + _biquad(cs, i, js + 2, b0, b1, b2, a1, a2, y - yd)
    pf = chip + _biquad(cs, i, js + 4, b0, b1, b2, a1, a2, du)
    uf = _biquad(cs, i, js + 6, b0, b1, b2, a1, a2, u)
    vf = _biquad(cs, i, js + 8, b0, b1, b2, a1, a2, v)
    rf = _biquad(cs, i, js + 10, b0, b1, b2, a1, a2, r)
    pf -= 2.0 * math.pi * math.floor((pf + math.pi) / (2.0 * math.pi))
    return xf, yf, pf, uf, vf, rf


@compiled
def wave_filtered_feedback(p, cs, i, jp, js, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd):
    """The feedback each loop of a controller sees: (x, y, ψ, u, v, r) for the guidance, (ψ, r) for the heading loop
    and u for the surge loop, each the wave-filtered measurement (:func:`wave_filter_row`, parameters at jp, state at
    js) where its channel switch p[i, jp + NWF_P + 0 / 1 / 2] is on (:func:`pack_wave_filter`), else the raw one.
    The filter's state advances whichever channels use it."""
    xf, yf, pf, uf, vf, rf = wave_filter_row(p, cs, i, jp, js, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd)
    jw = jp + NWF_P
    if p[i, jw] != 0.0:
        gx, gy, gp, gu, gv, gr = xf, yf, pf, uf, vf, rf
    else:
        gx, gy, gp, gu, gv, gr = x, y, psi, u, v, r
    hp, hr = (pf, rf) if p[i, jw + 1] != 0.0 else (psi, r)
    hu = uf if p[i, jw + 2] != 0.0 else u
    return gx, gy, gp, gu, gv, gr, hp, hr, hu
