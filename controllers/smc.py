"""Conventional sliding-mode baseline (docs/control_design.md §4): model-based equivalent control, first-order
surfaces, fixed switching gains from the paper's Assumption-2 bounds, no integral, no adaptation, no NDO.

    s1 = ue ;  τu = m11(α̇u − k1 s1 − ρ1 sw(s1/φ1)) − m22 v r + d11 u
    s2 = re ;  τr = m33(α̇r − k2 s2 − ρ2 sw(s2/φ2)) − (m11 − m22) u v + d33 r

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
Q_KPSI, Q_RSAT, Q_K1, Q_K2, Q_RHO1, Q_RHO2, Q_PHI1, Q_PHI2, Q_SW = range(NPG, NPG + 9)
NP_SMC = NPG + 9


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

    _RANGES: ClassVar = {
        **GuidanceGains._RANGES,
        "k_psi": (0.0, math.inf, True, False),
        "r_sat": (0.0, math.inf, True, False),
        "k1": (0.0, math.inf, False, False),
        "k2": (0.0, math.inf, False, False),
        "rho1": (0.0, math.inf, False, False),
        "rho2": (0.0, math.inf, False, False),
        "phi1": (0.0, math.inf, True, False),
        "phi2": (0.0, math.inf, True, False),
    }
    _DIMS: ClassVar = {
        **GuidanceGains._DIMS,
        "k_psi": (0, -1),
        "r_sat": (0, -1),
        "k1": (0, -1),
        "k2": (0, -1),
        "rho1": (1, -2),
        "rho2": (0, -2),
        "phi1": (1, -1),
        "phi2": (0, -1),
    }
    _CHOICES: ClassVar = {**GuidanceGains._CHOICES, "switching": SWITCHING}


def pack_smc(g: SMCGains, vessel: VesselParams, n_total: int):
    p = pack_guidance(g, vessel, n_total)
    p[Q_KPSI], p[Q_RSAT], p[Q_K1], p[Q_K2] = g.k_psi, g.r_sat, g.k1, g.k2
    p[Q_RHO1], p[Q_RHO2], p[Q_PHI1], p[Q_PHI2] = g.rho1, g.rho2, g.phi1, g.phi2
    p[Q_SW] = float(SWITCHING.index(g.switching))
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
    xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug = guidance_row(
        p, cs, i, dt, x, y, psi, u, v, r, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5]
    )
    psie, ar, ard = yaw_rate_reference(p[i, Q_KPSI], p[i, Q_RSAT], psi, psid, psid_dot, psid_dd, r)
    m11, m22, m33, d11, d33 = p[i, P_M11], p[i, P_M22], p[i, P_M33], p[i, P_D11], p[i, P_D33]
    s1 = u - au  # §4: first-order surfaces
    s2 = r - ar
    # τ = m α̇ + C(ν)ν + D ν − m(k s + ρ sw(s/φ)) on the nominal diagonal model (paper eq. 2)
    cu, cv, cr, du, dv, dr = diagonal_coriolis_damping(m11, m22, d11, p[i, P_D22], d33, u, v, r)
    tu = m11 * (aud - p[i, Q_K1] * s1 - p[i, Q_RHO1] * switch(s1 / p[i, Q_PHI1], p[i, Q_SW])) + cu + du
    tr = m33 * (ard - p[i, Q_K2] * s2 - p[i, Q_RHO2] * switch(s2 / p[i, Q_PHI2], p[i, Q_SW])) + cr + dr
    tu += model_surge_extra(p, i, u, v, r)  # nonlinear / off-diagonal nominal terms (0 on the paper's vessel)
    tr += model_yaw_extra(p, i, u, v, r)
    out[i, 0], out[i, 1], sat_u, sat_r = saturate(tu, tr, p[i, P_TUMAX], p[i, P_TRMAX])
    sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], sig[i, 4] = s1, s2, s1, v - av, s2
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
    NCS = NCSG
    _row = staticmethod(_smc_row)
    _preview_row = staticmethod(guidance_preview_row)  # the LOS path preview (controllers.guidance)
    _kernel = staticmethod(_smc_kernel)
    _kernel_parallel = staticmethod(_smc_kernel_parallel)
    _gains_cls = SMCGains

    def _pack(self):
        return pack_smc(self._gains, self.vessel, NP_SMC)
