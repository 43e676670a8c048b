"""Conventional sliding-mode baseline (docs/control_design.md §4): model-based equivalent control, first-order
surfaces, fixed switching gains from the paper's Assumption-2 bounds, no adaptation, no NDO.

    s1 = ue + λ1 ∫ue ;  τu = m11(α̇u − λ1 ue − k1 s1 − ρ1 sw(s1/φ1)) − m22 v r + d11 u
    s2 = re + λ2 ∫re ;  τr = m33(α̇r − λ2 re − k2 s2 − ρ2 sw(s2/φ2)) − (m11 − m22) u v + d33 r

λ = 0 (the paper's vessel, the paper's comparison) is the classical first-order surface s = ue: under a
non-vanishing disturbance d (current, wind, mean wave drift) it leaves the boundary-layer offset
ue = d/(m(k + ρ/φ)), which the guidance turns into a steady position error. λ > 0 is the integral sliding
surface of Slotine & Li (1991, *Applied Nonlinear Control*, §7.1, s = (d/dt + λ)ⁿ ∫ẽ with n = 1; also
Utkin & Shi 1996): on s = 0 the error obeys ė = −λ e, and a constant d is absorbed by ∫e (steady e = 0), so
the reaching dynamics ṡ = −k s (from ṡ = ė + λ e) give the error poles −k and −λ. Other hulls take
λ = k/5 (controllers/defaults.py). The integrators use conditional integration (frozen while saturated).

``switching="sat"`` is "SMC (sat)" (same chattering mitigation as AISMC-NDO); ``"sign"`` is the
classical law ("SMC (sign)"), which chatters. The heading loop (ψe → αr) is shared with AISMC-NDO.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from usv_gym._numba import compiled
from usv_gym.forces import diagonal_coriolis_damping
from usv_gym.vessels import VesselParams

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
    GuidanceGains,
    guidance_preview_row,
    guidance_row,
    model_surge_extra,
    model_yaw_extra,
    pack_guidance,
    wrap,
)
from .observers import NWF_P, NWF_S, WAVE_FILTER_DIMS, WAVE_FILTER_RANGES, pack_wave_filter, wave_filtered_feedback

__all__ = ["SMC", "SMCGains", "switch", "yaw_rate_reference", "SWITCHING"]

SWITCHING = ("sat", "sign", "tanh")


@compiled
def switch(z, mode):
    """sw(z): 0 = sat(z) = clip(z, −1, 1), 1 = sign(z), 2 = tanh(z) (§3.6)."""
    if mode == 0.0:
        return min(max(z, -1.0), 1.0)
    if mode == 1.0:
        return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
    return math.tanh(z)


@compiled
def yaw_rate_reference(k_psi, r_sat, psi, psid, psid_dot, psid_dd, r):
    """Backstepping on the heading error (§3.4): returns (ψe, αr, α̇r).

    αr = ψ̇d − r_sat·tanh(kψ ψe / r_sat) ≈ ψ̇d − kψ ψe, saturated so a large heading error asks for at
    most r_sat of extra yaw rate."""
    psie = wrap(psi - psid)
    th = math.tanh(k_psi * psie / r_sat)
    ar = psid_dot - r_sat * th
    ard = psid_dd - k_psi * (1.0 - th * th) * (r - psid_dot)
    return psie, ar, ard


# packed parameters after the guidance block
Q_KPSI, Q_RSAT, Q_K1, Q_K2, Q_RHO1, Q_RHO2, Q_PHI1, Q_PHI2, Q_SW, Q_LAM1, Q_LAM2 = range(NPG, NPG + 11)
Q_WF = NPG + 11  # the wave filter's NWF_P parameters (controllers.observers.wave_filter_row)
Q_WFG, Q_WFH, Q_WFS = Q_WF + NWF_P, Q_WF + NWF_P + 1, Q_WF + NWF_P + 2  # filtered: guidance, heading, surge
NP_SMC = Q_WFS + 1
# controller state after the heading block: the integrals ∫ue [m], ∫re [rad] of the integral surfaces
S_IU, S_IR = NCSG, NCSG + 1
S_WF = NCSG + 2  # the wave filter's NWF_S state columns
NCS_SMC = S_WF + NWF_S


@dataclass(frozen=True)
class SMCGains(GuidanceGains):
    """Conventional SMC gains (§4), normalised per unit mass / inertia. Defaults: the paper's vessel."""

    k_psi: float = 0.5  # 1/s, heading-error gain of αr
    r_sat: float = 0.15  # rad/s, saturation of the heading correction in αr
    k1: float = 0.5  # 1/s, surge reaching gain (SI gain m11·k1)
    k2: float = 0.8  # 1/s, yaw-rate reaching gain (SI gain m33·k2)
    rho1: float = 1e5 / 1.2e5  # m/s², switching gain = τwu*/m11 (paper's Assumption-2 bound)
    rho2: float = 1e3 / 6.36e7  # rad/s², switching gain = τwr*/m33
    phi1: float = 0.05  # m/s, surge boundary layer (sat/tanh only)
    phi2: float = 0.005  # rad/s, yaw-rate boundary layer (sat/tanh only)
    switching: str = "sat"  # "sat" (boundary layer), "sign" (classical), "tanh"
    # integral sliding surfaces s = e + λ∫e (0 = the classical surfaces s = e: the paper's SMC)
    lam1: float = 0.0  # 1/s, surge integral gain λ1
    lam2: float = 0.0  # 1/s, yaw-rate integral gain λ2
    # causal wave filter of the feedback (controllers.observers.wave_filtered_feedback; 0 = off, the paper's SMC)
    wave_w: float = 0.0  # rad/s, notch frequency ω_n (the wave peak frequency of the hull's sea state)
    wave_zeta: float = 0.1  # -, notch zero damping ζ_z (depth ζ_z/ζ_p at ω_n)
    wave_zeta_p: float = 0.5  # -, notch pole damping ζ_p (width)
    wave_guidance: bool = True  # the guidance sees the filtered (x, y, ψ, u, v, r)
    wave_heading: bool = True  # the heading backstepping and the yaw-rate error see the filtered ψ, r
    wave_surge: bool = False  # the surge error sees the filtered u

    _RANGES: ClassVar = {
        **GuidanceGains._RANGES,
        **WAVE_FILTER_RANGES,
        "k_psi": (0.0, math.inf, True, False),
        "r_sat": (0.0, math.inf, True, False),
        "k1": (0.0, math.inf, False, False),
        "k2": (0.0, math.inf, False, False),
        "rho1": (0.0, math.inf, False, False),
        "rho2": (0.0, math.inf, False, False),
        "phi1": (0.0, math.inf, True, False),
        "phi2": (0.0, math.inf, True, False),
        "lam1": (0.0, math.inf, False, False),
        "lam2": (0.0, math.inf, False, False),
    }
    _DIMS: ClassVar = {
        **GuidanceGains._DIMS,
        **WAVE_FILTER_DIMS,
        "k_psi": (0, -1),
        "r_sat": (0, -1),
        "k1": (0, -1),
        "k2": (0, -1),
        "rho1": (1, -2),
        "rho2": (0, -2),
        "phi1": (1, -1),
        "phi2": (0, -1),
        "lam1": (0, -1),
        "lam2": (0, -1),
    }
    _CHOICES: ClassVar = {**GuidanceGains._CHOICES, "switching": SWITCHING}


def pack_smc(g: SMCGains, vessel: VesselParams, n_total: int):
    p = pack_guidance(g, vessel, n_total)
    p[Q_KPSI], p[Q_RSAT], p[Q_K1], p[Q_K2] = g.k_psi, g.r_sat, g.k1, g.k2
    p[Q_RHO1], p[Q_RHO2], p[Q_PHI1], p[Q_PHI2] = g.rho1, g.rho2, g.phi1, g.phi2
    p[Q_SW] = float(SWITCHING.index(g.switching))
    p[Q_LAM1], p[Q_LAM2] = g.lam1, g.lam2
    pack_wave_filter(p, Q_WF, g)
    return p


SMC_SIGNALS = (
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
    "rho1",
    "rho2",
    "sat_u",
    "sat_r",
    "W",
    "Ug",
    "fault",
)


def _smc_row(state, ref, dt, p, cs, ob, out, sig, i):
    guard_row(p, cs, ob, sig, i)  # a non-finite internal state is reset ("fault" = 1)
    x, y, psi, u, v, r = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
    # wave-filtered measurement (the identity while the filter is off); each channel switch picks raw or filtered
    gx, gy, gp, gu, gv, gr, hp, hr, hu = wave_filtered_feedback(
        p, cs, i, Q_WF, S_WF, dt, x, y, psi, u, v, r, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3]
    )
    xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug = guidance_row(
        p, cs, i, dt, gx, gy, gp, gu, gv, gr, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5]
    )
    psie, ar, ard = yaw_rate_reference(p[i, Q_KPSI], p[i, Q_RSAT], hp, psid, psid_dot, psid_dd, hr)
    m11, m22, m33, d11, d33 = p[i, P_M11], p[i, P_M22], p[i, P_M33], p[i, P_D11], p[i, P_D33]
    lam1, lam2 = p[i, Q_LAM1], p[i, Q_LAM2]
    ue = hu - au
    re = hr - ar
    # surfaces s = e + λ∫e; λ = 0 keeps the classical s = e and its law bit for bit (the paper's SMC)
    s1, v1 = ue, aud
    if lam1 != 0.0:
        s1 = ue + lam1 * cs[i, S_IU]
        v1 = aud - lam1 * ue  # ṡ = ė + λ e: the equivalent control cancels λ e
    s2, v2 = re, ard
    if lam2 != 0.0:
        s2 = re + lam2 * cs[i, S_IR]
        v2 = ard - lam2 * re
    # τ = m α̇ + C(ν)ν + D ν − m(k s + ρ sw(s/φ)) on the nominal diagonal model (paper eq. 2)
    cu, cv, cr, du, dv, dr = diagonal_coriolis_damping(m11, m22, d11, p[i, P_D22], d33, u, v, r)
    tu = m11 * (v1 - p[i, Q_K1] * s1 - p[i, Q_RHO1] * switch(s1 / p[i, Q_PHI1], p[i, Q_SW])) + cu + du
    tr = m33 * (v2 - p[i, Q_K2] * s2 - p[i, Q_RHO2] * switch(s2 / p[i, Q_PHI2], p[i, Q_SW])) + cr + dr
    tu += model_surge_extra(p, i, u, v, r)  # nonlinear / off-diagonal nominal terms (0 on the paper's vessel)
    tr += model_yaw_extra(p, i, u, v, r)
    out[i, 0], out[i, 1], sat_u, sat_r = saturate(tu, tr, p[i, P_TUMAX], p[i, P_TRMAX])
    if lam1 != 0.0 and not sat_u:  # conditional integration (anti-windup), as in AISMC-NDO
        cs[i, S_IU] += dt * ue
    if lam2 != 0.0 and not sat_r:
        cs[i, S_IR] += dt * re
    sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], sig[i, 4] = s1, s2, ue, v - av, re
    sig[i, 5], sig[i, 6], sig[i, 7], sig[i, 8], sig[i, 9] = psid, psie, au, av, ar
    sig[i, 10], sig[i, 11], sig[i, 12], sig[i, 13] = (
        p[i, Q_RHO1],
        p[i, Q_RHO2],
        (1.0 if sat_u else 0.0),
        (1.0 if sat_r else 0.0),
    )
    sig[i, 14], sig[i, 15] = W, Ug


_smc_row, _smc_kernel, _smc_kernel_parallel = compile_pair(_smc_row)


class SMC(Controller):
    """Conventional SMC (§4) on the shared guidance. ``SMC(vessel, SMCGains(switching="sign"))`` is SMC-sign."""

    name = "smc"
    SIGNALS = SMC_SIGNALS
    NCS = NCS_SMC
    _row = staticmethod(_smc_row)
    _preview_row = staticmethod(guidance_preview_row)  # the LOS path preview (controllers.guidance)
    _kernel = staticmethod(_smc_kernel)
    _kernel_parallel = staticmethod(_smc_kernel_parallel)
    _gains_cls = SMCGains

    def _pack(self):
        return pack_smc(self._gains, self.vessel, NP_SMC)
