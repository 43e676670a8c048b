"""AISMC-NDO: adaptive integral sliding-mode control with a nonlinear disturbance observer,
docs/control_design.md §3 (the corrected, implementable form of the paper's eqs. 13–21 and 40–47).

Per control step (§3.0): NDO update with (ν_{k−1}, τ_{k−1} applied, ν_k) → guidance (§3.2) → surge law
(§3.3) and yaw law (§3.4) → saturation → integrators and adaptive gains advanced only on channels that
did not saturate (conditional integration = anti-windup).

Surge (§3.3), normalised gains (paper SI gains: k1_SI = m11 k1, d̂1 = m11 ρ1):
    ue = u − αu,  s1 = ue + λ1 ∫ue
    λ̇1 = γλ1 min(ue², e_u²) − σλ (λ1 − λ1⁰),  λ1 ∈ [0, λ1_max]
    ρ̇1 = γρ1 |s1| − σρ1 (ρ1 − ρ1⁰),            ρ1 ∈ [0, ρ1_max]
    τu = m11(α̇u − λ1 ue − λ̇1 ∫ue − k1 s1 − ρ1 sat(s1/φ1)) − m22 v r + d11 u − d̂u
Yaw (§3.4): the same on re = r − αr with αr from the heading backstepping, and
    τr = m33(α̇r − λ2 re − λ̇2 ∫re − k2 s2 − ρ2 sat(s2/φ2)) − (m11 − m22) u v + d33 r − d̂r

Stability is practical (UUB, §3.7), not fixed-time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from usv_gym._numba import compiled, inline_row
from usv_gym.forces import diagonal_coriolis_damping

from .base import Controller, compile_pair, guard_row, saturate
from .guidance import (
    NCSG,
    NPG,
    P_D11,
    P_D22,
    P_D33,
    P_M11,
    P_M22,
    P_M33,
    P_TRMAX,
    P_TUMAX,
    guidance_preview_row,
    guidance_row,
    model_surge_extra,
    model_yaw_extra,
    pack_guidance,
)
from .observers import NDO, NWF_P, NWF_S, O_TR, O_TU, NDOGains, ndo_update_row, pack_wave_filter, wave_filtered_feedback
from .smc import SWITCHING, SMCGains, switch, yaw_rate_reference

__all__ = ["AISMCNDO", "AISMCGains"]

(
    A_KPSI,
    A_RSAT,
    A_K1,
    A_K2,
    A_PHI1,
    A_PHI2,
    A_SW,
    A_LAM10,
    A_LAM1MAX,
    A_GL1,
    A_SIGL,
    A_EU,
    A_RHO10,
    A_RHO1MAX,
    A_GR1,
    A_SR1,
    A_LAM20,
    A_LAM2MAX,
    A_GL2,
    A_ER,
    A_RHO20,
    A_RHO2MAX,
    A_GR2,
    A_SR2,
    A_LU,
    A_LV,
    A_LR,
    A_NDO,
    A_ADAPT,
    A_INT,
) = range(NPG, NPG + 30)
A_WF = NPG + 30  # the wave filter's NWF_P parameters and its three channel switches (as in controllers.smc)
NP_AISMC = A_WF + NWF_P + 3
# controller state after the heading block
C_IU, C_IR, C_LAM1, C_LAM2, C_RHO1, C_RHO2 = range(NCSG, NCSG + 6)
C_WF = NCSG + 6  # the wave filter's NWF_S state columns
NCS_AISMC = C_WF + NWF_S

AISMC_SIGNALS = (
    "s1",
    "s2",
    "ue",
    "ve",
    "re",
    "psi_d",
    "psi_e",
    "alpha_u",
    "alpha_v",
    "alpha_r",
    "d_hat_u",
    "d_hat_v",
    "d_hat_r",
    "lambda1",
    "lambda2",
    "rho1",
    "rho2",
    "sat_u",
    "sat_r",
    "W",
    "Ug",
    "fault",
)


@dataclass(frozen=True)
class AISMCGains(SMCGains):
    """AISMC-NDO gains (§3.8), normalised per unit mass / inertia. Defaults: the paper's vessel.

    ``rho1``/``rho2`` are the nominal (initial, leakage target) switching gains ρ⁰; ``ndo``, ``adapt``
    and ``integral`` switch the three additions off for ablation (§6.1)."""

    rho1: float = 0.01  # m/s², ρ1⁰
    rho2: float = 1e-4  # rad/s², ρ2⁰
    # surge integral surface and adaptation
    lam1: float = 0.1  # 1/s, λ1⁰
    lam1_max: float = 0.5  # 1/s
    gamma_lam1: float = 0.05  # s/m², adaptation rate of λ1 (λ̇1 [1/s²] = γ·ue²)
    sigma_lam: float = 0.1  # 1/s, leakage of λ1, λ2 towards λ⁰
    e_u: float = 1.0  # m/s, clip on |ue| in the λ1 law (E7: bounded growth)
    rho1_max: float = 0.5  # m/s²
    gamma_rho1: float = 0.2  # 1/s, ρ̇1 = γρ1 |s1| − …
    sigma_rho1: float = 0.02  # 1/s, leakage of ρ1 towards ρ1⁰
    # yaw integral surface and adaptation
    lam2: float = 0.05  # 1/s, λ2⁰
    lam2_max: float = 0.3  # 1/s
    gamma_lam2: float = 2.0  # s/rad², adaptation rate of λ2
    e_r: float = 0.05  # rad/s, clip on |re| in the λ2 law
    rho2_max: float = 0.01  # rad/s²
    gamma_rho2: float = 0.01  # 1/s
    sigma_rho2: float = 0.02  # 1/s
    # observer (§3.5)
    L_u: float = 5.0  # 1/s
    L_r: float = 2.0  # 1/s
    L_v: float = 2.0  # 1/s (diagnostic d̂v only)
    # ablation switches
    ndo: bool = True  # compensate −d̂ (the observer always runs and is logged)
    adapt: bool = True  # adapt λ and ρ (else held at λ⁰, ρ⁰)
    integral: bool = True  # integral surfaces (else s = ue, s = re)

    _RANGES: ClassVar = {
        **SMCGains._RANGES,
        "lam1": (0.0, math.inf, False, False),
        "lam1_max": (0.0, math.inf, False, False),
        "gamma_lam1": (0.0, math.inf, False, False),
        "sigma_lam": (0.0, math.inf, False, False),
        "e_u": (0.0, math.inf, True, False),
        "rho1_max": (0.0, math.inf, False, False),
        "gamma_rho1": (0.0, math.inf, False, False),
        "sigma_rho1": (0.0, math.inf, False, False),
        "lam2": (0.0, math.inf, False, False),
        "lam2_max": (0.0, math.inf, False, False),
        "gamma_lam2": (0.0, math.inf, False, False),
        "e_r": (0.0, math.inf, True, False),
        "rho2_max": (0.0, math.inf, False, False),
        "gamma_rho2": (0.0, math.inf, False, False),
        "sigma_rho2": (0.0, math.inf, False, False),
        "L_u": (0.0, 1e3, True, False),
        "L_r": (0.0, 1e3, True, False),
        "L_v": (0.0, 1e3, True, False),
    }
    _DIMS: ClassVar = {
        **SMCGains._DIMS,
        "lam1": (0, -1),
        "lam1_max": (0, -1),
        "gamma_lam1": (-2, 1),
        "sigma_lam": (0, -1),
        "e_u": (1, -1),
        "rho1_max": (1, -2),
        "gamma_rho1": (0, -1),
        "sigma_rho1": (0, -1),
        "lam2": (0, -1),
        "lam2_max": (0, -1),
        "gamma_lam2": (0, 1),
        "e_r": (0, -1),
        "rho2_max": (0, -2),
        "gamma_rho2": (0, -1),
        "sigma_rho2": (0, -1),
        "L_u": (0, -1),
        "L_r": (0, -1),
        "L_v": (0, -1),
    }

    def _check(self) -> None:
        super()._check()
        for lo, hi in (("lam1", "lam1_max"), ("lam2", "lam2_max"), ("rho1", "rho1_max"), ("rho2", "rho2_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"AISMCGains.{lo} must be in [0, {hi} = {getattr(self, hi)}], got {getattr(self, lo)}")

    @property
    def ndo_gains(self) -> NDOGains:
        return NDOGains(L_u=self.L_u, L_r=self.L_r, L_v=self.L_v)


def _project(x, xdot, lo, hi):
    """ẋ with the projection onto [lo, hi] (no drift outward at a bound)."""
    if (x >= hi and xdot > 0.0) or (x <= lo and xdot < 0.0):
        return 0.0
    return xdot


_project = compiled(_project)


def _aismc_row(state, ref, dt, p, cs, ob, out, sig, i):
    guard_row(p, cs, ob, sig, i)  # 1. a non-finite internal state is reset ("fault" = 1)
    x, y, psi, u, v, r = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
    m11, m22, m33, d11, d22, d33 = p[i, P_M11], p[i, P_M22], p[i, P_M33], p[i, P_D11], p[i, P_D22], p[i, P_D33]
    # 2. observer with (ν_{k−1}, τ_{k−1} applied, ν_k)  (§3.5)
    dhu, dhv, dhr = ndo_update_row(ob, i, m11, m22, m33, d11, d22, d33, p[i, A_LU], p[i, A_LV], p[i, A_LR], u, v, r, dt)
    # 3. guidance and heading reference (§3.2), heading backstepping (§3.4), on the wave-filtered measurement where
    # its channel switch is on (controllers.observers.wave_filtered_feedback; the identity while the filter is off)
    gx, gy, gp, gu, gv, gr, hp, hr, hu = wave_filtered_feedback(
        p, cs, i, A_WF, C_WF, dt, x, y, psi, u, v, r, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3]
    )
    xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug = guidance_row(
        p, cs, i, dt, gx, gy, gp, gu, gv, gr, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5]
    )
    psie, ar, ard = yaw_rate_reference(p[i, A_KPSI], p[i, A_RSAT], hp, psid, psid_dot, psid_dd, hr)
    integ = p[i, A_INT] != 0.0
    adapt = p[i, A_ADAPT] != 0.0
    comp = p[i, A_NDO] != 0.0
    # 4a. surge ISMC (§3.3)
    ue = hu - au
    Iu = cs[i, C_IU] if integ else 0.0
    lam1, rho1 = cs[i, C_LAM1], cs[i, C_RHO1]
    s1 = ue + lam1 * Iu
    lam1_dot, rho1_dot = 0.0, 0.0
    if adapt:
        lam1_dot = _project(
            lam1,
            p[i, A_GL1] * min(ue * ue, p[i, A_EU] ** 2) - p[i, A_SIGL] * (lam1 - p[i, A_LAM10]),
            0.0,
            p[i, A_LAM1MAX],
        )
        rho1_dot = _project(rho1, p[i, A_GR1] * abs(s1) - p[i, A_SR1] * (rho1 - p[i, A_RHO10]), 0.0, p[i, A_RHO1MAX])
    v1 = aud - lam1 * ue - lam1_dot * Iu - p[i, A_K1] * s1 - rho1 * switch(s1 / p[i, A_PHI1], p[i, A_SW])
    # τ = m v + C(ν)ν + D ν − d̂ on the nominal diagonal model (paper eq. 2)
    cu, cv, cr, du, dv, dr = diagonal_coriolis_damping(m11, m22, d11, d22, d33, u, v, r)
    tu = m11 * v1 + cu + du - (dhu if comp else 0.0)
    tu += model_surge_extra(p, i, u, v, r)  # nonlinear / off-diagonal nominal terms (0 on the paper's vessel)
    # 4b. yaw-rate ISMC (§3.4)
    re = hr - ar
    Ir = cs[i, C_IR] if integ else 0.0
    lam2, rho2 = cs[i, C_LAM2], cs[i, C_RHO2]
    s2 = re + lam2 * Ir
    lam2_dot, rho2_dot = 0.0, 0.0
    if adapt:
        lam2_dot = _project(
            lam2,
            p[i, A_GL2] * min(re * re, p[i, A_ER] ** 2) - p[i, A_SIGL] * (lam2 - p[i, A_LAM20]),
            0.0,
            p[i, A_LAM2MAX],
        )
        rho2_dot = _project(rho2, p[i, A_GR2] * abs(s2) - p[i, A_SR2] * (rho2 - p[i, A_RHO20]), 0.0, p[i, A_RHO2MAX])
    v2 = ard - lam2 * re - lam2_dot * Ir - p[i, A_K2] * s2 - rho2 * switch(s2 / p[i, A_PHI2], p[i, A_SW])
    tr = m33 * v2 + cr + dr - (dhr if comp else 0.0)
    tr += model_yaw_extra(p, i, u, v, r)
    # 5. saturation; a non-finite command (never for finite input) becomes 0
    tu, tr, sat_u, sat_r = saturate(tu, tr, p[i, P_TUMAX], p[i, P_TRMAX])
    out[i, 0], out[i, 1] = tu, tr
    ob[i, O_TU], ob[i, O_TR] = tu, tr  # assumed applied unless applied() says otherwise
    # 6. conditional integration: freeze a saturated channel's integrator and adaptive gains
    if not sat_u:
        if integ:
            cs[i, C_IU] = Iu + dt * ue
        cs[i, C_LAM1] = min(max(lam1 + dt * lam1_dot, 0.0), p[i, A_LAM1MAX])
        cs[i, C_RHO1] = min(max(rho1 + dt * rho1_dot, 0.0), p[i, A_RHO1MAX])
    if not sat_r:
        if integ:
            cs[i, C_IR] = Ir + dt * re
        cs[i, C_LAM2] = min(max(lam2 + dt * lam2_dot, 0.0), p[i, A_LAM2MAX])
        cs[i, C_RHO2] = min(max(rho2 + dt * rho2_dot, 0.0), p[i, A_RHO2MAX])
    sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], sig[i, 4] = s1, s2, ue, v - av, re
    sig[i, 5], sig[i, 6], sig[i, 7], sig[i, 8], sig[i, 9] = psid, psie, au, av, ar
    sig[i, 10], sig[i, 11], sig[i, 12] = dhu, dhv, dhr
    sig[i, 13], sig[i, 14], sig[i, 15], sig[i, 16] = lam1, lam2, rho1, rho2
    sig[i, 17], sig[i, 18], sig[i, 19], sig[i, 20] = (1.0 if sat_u else 0.0), (1.0 if sat_r else 0.0), W, Ug


_aismc_row, _aismc_kernel, _aismc_kernel_parallel = compile_pair(_aismc_row)


@inline_row
def _aismc_applied_row(ob, tau, i):
    """Row i's applied (post-actuator) τ for the NDO's next update (§3.0 step 2); :meth:`AISMCNDO.applied`."""
    ob[i, O_TU], ob[i, O_TR] = tau[i, 0], tau[i, 1]


class AISMCNDO(Controller):
    """AISMC-NDO (§3) on the shared guidance, with its own :class:`~controllers.observers.NDO`."""

    name = "aismc-ndo"
    SIGNALS = AISMC_SIGNALS
    NCS = NCS_AISMC
    _row = staticmethod(_aismc_row)
    _preview_row = staticmethod(guidance_preview_row)  # the LOS path preview (controllers.guidance)
    _kernel = staticmethod(_aismc_kernel)
    _kernel_parallel = staticmethod(_aismc_kernel_parallel)
    _applied_row = staticmethod(_aismc_applied_row)
    _gains_cls = AISMCGains

    def _pack(self) -> np.ndarray:
        g: AISMCGains = self._gains
        p = pack_guidance(g, self.vessel, NP_AISMC)
        vals = {
            A_KPSI: g.k_psi,
            A_RSAT: g.r_sat,
            A_K1: g.k1,
            A_K2: g.k2,
            A_PHI1: g.phi1,
            A_PHI2: g.phi2,
            A_SW: float(SWITCHING.index(g.switching)),
            A_LAM10: g.lam1,
            A_LAM1MAX: g.lam1_max,
            A_GL1: g.gamma_lam1,
            A_SIGL: g.sigma_lam,
            A_EU: g.e_u,
            A_RHO10: g.rho1,
            A_RHO1MAX: g.rho1_max,
            A_GR1: g.gamma_rho1,
            A_SR1: g.sigma_rho1,
            A_LAM20: g.lam2,
            A_LAM2MAX: g.lam2_max,
            A_GL2: g.gamma_lam2,
            A_ER: g.e_r,
            A_RHO20: g.rho2,
            A_RHO2MAX: g.rho2_max,
            A_GR2: g.gamma_rho2,
            A_SR2: g.sigma_rho2,
            A_LU: g.L_u,
            A_LV: g.L_v,
            A_LR: g.L_r,
            A_NDO: float(g.ndo),
            A_ADAPT: float(g.adapt),
            A_INT: float(g.integral),
        }
        for j, val in vals.items():
            p[j] = val
        pack_wave_filter(p, A_WF, g)
        return p

    def _alloc_extra(self, n: int) -> None:
        if not hasattr(self, "ndo") or self.ndo.gains != self._gains.ndo_gains:
            self.ndo = NDO(self.vessel, self._gains.ndo_gains)
        self.ndo.reset(n)
        self.obs = self.ndo.state  # the kernel updates the observer in place

    def _init_state(self, cs0) -> None:
        g: AISMCGains = self._gains
        cs0[C_LAM1], cs0[C_LAM2] = g.lam1, g.lam2
        cs0[C_RHO1], cs0[C_RHO2] = g.rho1, g.rho2

    def applied(self, tau) -> None:
        """The applied (post-actuator) τ of the step just taken, (2,) or (n, 2): fed to the NDO (§3.0 step 2)."""
        t = np.asarray(tau, dtype=np.float64)
        if t.ndim == 1:
            self.obs[:, O_TU] = t[0]
            self.obs[:, O_TR] = t[1]
        else:
            self.obs[:, O_TU : O_TR + 1] = t
