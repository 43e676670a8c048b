"""Shared guidance: the paper's virtual law (eqs. 6, 11) and the heading reference (CONTROL_DESIGN §3.2).

Every controller calls :func:`guidance_row` (one njit device function), so PID, SMC, AISMC-NDO and
the paper's literal law differ only in their inner loops.

Packed layout: the first ``NPG`` entries of every controller's parameter vector ``p`` are the
guidance gains and the nominal diagonal model (``P_*`` below); the first ``NCSG`` columns of every
controller's state array ``cs`` are the heading-reference state (``CS_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from usv_gym.vessels import VesselParams

from .base import GainsBase

__all__ = ["GuidanceGains", "guidance_row", "guidance_defaults", "wrap", "pack_guidance", "NPG", "NCSG"]

# ---- packed parameters shared by all controllers ---------------------------------------------------
P_K, P_C, P_UMIN, P_BETA_ON, P_BETA_MAX, P_RMAX, P_TD, P_AMAX = range(8)
P_M11, P_M22, P_M33, P_D11, P_D22, P_D33, P_TUMAX, P_TRMAX = range(8, 16)
NPG = 16
# ---- controller-state columns shared by all controllers ---------------------------------------------
CS_PSID, CS_ZETA, CS_INIT = range(3)  # held ψd [rad], dirty-derivative state ζ [rad/s], initialised flag
NCSG = 3


@dataclass(frozen=True)
class GuidanceGains(GainsBase):
    """Guidance (paper eq. 6) and heading-reference (§3.2) parameters. Defaults: the paper's vessel (§3.8)."""

    k: float = 1.0  # m/s, closing speed of the virtual law far from the path (paper §4)
    C: float = 5.0  # m², smoothing constant: near the path the error decays at k/√C [1/s] (paper §4)
    beta_comp: bool = True  # sideslip compensation ψd = χd − β (removes the steady sway error on curves)
    beta_max: float = 0.35  # rad, clip on the compensated sideslip
    U_min: float = 0.2  # m/s, below this desired speed ψd is held
    r_max: float = 0.2  # rad/s, clip on the analytic ψ̇d
    T_d: float = 1.0  # s, dirty-derivative time constant for ψ̈d
    a_max: float = 0.03  # rad/s², clip on ψ̈d

    _RANGES: ClassVar = {
        "k": (0.0, math.inf, True, False),
        "C": (0.0, math.inf, True, False),
        "beta_max": (0.0, 1.5, False, False),
        "U_min": (0.0, math.inf, True, False),
        "r_max": (0.0, math.inf, True, False),
        "T_d": (0.0, math.inf, True, False),
        "a_max": (0.0, math.inf, True, False),
    }
    # SI dimension (length exponent, time exponent) for scaling to another hull
    _DIMS: ClassVar = {"k": (1, -1), "C": (2, 0), "U_min": (1, -1), "r_max": (0, -1), "T_d": (0, 1), "a_max": (0, -2)}


# CyberShip II (L = 1.255 m, U = 0.3 m/s): the paper's guidance scaled by L/L_p and (L/L_p)/(U/U_p) keeps
# k = 0.03 m/s, but two changes were needed (verified on paper-line/paper-sine with vessel="cybership2"):
# * its sway is almost undamped for small v (Y_v = −0.89 kg/s against m22 = 33.8 kg) and strongly driven by
#   the yaw rate (v̇ ≈ −(m u + 7.25) r / m22, from Y_r = −7.25), so a heading change first turns the
#   velocity the *other* way (course gain 1 − (m u + 7.25)/(m22 u) < 0 below ≈ 0.9 m/s). Sideslip
#   compensation ψd = χd − β then closes a positive loop v → ψd → r → v and limit-cycles: off.
# * the guidance bandwidth k/√C must be far below that non-minimum-phase sway response: 0.02 rad/s.
CS2_GUIDANCE = {"beta_comp": False, "C": (0.03 / 0.02) ** 2}


def guidance_defaults(vessel: VesselParams) -> dict:
    """Guidance overrides on top of the dimensionally scaled paper defaults, per vessel preset."""
    return dict(CS2_GUIDANCE) if vessel.name == "cybership2" else {}


def pack_guidance(g: GuidanceGains, vessel: VesselParams, n_total: int) -> np.ndarray:
    """A parameter vector of length ``n_total`` with the guidance gains and nominal model filled in."""
    p = np.zeros(n_total)
    p[P_K], p[P_C], p[P_UMIN] = g.k, g.C, g.U_min
    p[P_BETA_ON], p[P_BETA_MAX] = float(g.beta_comp), g.beta_max
    p[P_RMAX], p[P_TD], p[P_AMAX] = g.r_max, g.T_d, g.a_max
    p[P_M11 : P_D33 + 1] = vessel.nominal_diagonal()  # m11, m22, m33 [kg, kg, kg·m²]; d11, d22, d33 [kg/s, ., kg·m²/s]
    p[P_TUMAX], p[P_TRMAX] = vessel.tau_max
    return p


@njit(cache=True, error_model="numpy")
def wrap(a):
    """Angle to (−π, π]."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi)) if (a <= -math.pi or a > math.pi) else a


@njit(cache=True, error_model="numpy")
def clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True, error_model="numpy")
def guidance_row(p, cs, i, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd, axd, ayd):
    """Virtual law and heading reference for row i; updates the heading state ``cs[i, CS_*]``.

    Returns (xe, ye, W, αu, αv, α̇u, α̇v, ψd, ψ̇d, ψ̈d, Ug).
    """
    k, C = p[i, P_K], p[i, P_C]
    xe, ye = x - xd, y - yd  # (3)
    W2 = xe * xe + ye * ye + C
    W = math.sqrt(W2)
    W3 = W2 * W
    g1 = vxd - k * xe / W  # earth-frame desired velocity g (6)
    g2 = vyd - k * ye / W
    c, s = math.cos(psi), math.sin(psi)
    xed = u * c - v * s - vxd  # (4), measured ν
    yed = u * s + v * c - vyd
    F1 = axd - k * ((ye * ye + C) * xed - xe * ye * yed) / W3  # F = ġ (11)
    F2 = ayd - k * ((xe * xe + C) * yed - xe * ye * xed) / W3
    au = c * g1 + s * g2  # [αu, αv] = R1ᵀ(ψ) g (6)
    av = -s * g1 + c * g2
    aud = r * av + (c * F1 + s * F2)  # (11)
    avd = -r * au + (-s * F1 + c * F2)
    Ug = math.sqrt(g1 * g1 + g2 * g2)
    init = cs[i, CS_INIT] != 0.0
    if Ug > p[i, P_UMIN]:
        beta = 0.0
        if p[i, P_BETA_ON] != 0.0:  # ψd = χd − β puts αv = v at ψ = ψd (§3.2)
            sb = math.sin(p[i, P_BETA_MAX])
            beta = math.asin(clip(v / Ug, -sb, sb))
        psid = wrap(math.atan2(g2, g1) - beta)
        # analytic ψ̇d = d/dt atan2(g2, g1) with ġ = F (β̇ neglected); never a filtered ψd (E12)
        psid_dot = clip((g1 * F2 - g2 * F1) / (Ug * Ug), -p[i, P_RMAX], p[i, P_RMAX])
    else:
        psid = cs[i, CS_PSID] if init else psi  # hold
        psid_dot = 0.0
    zeta = cs[i, CS_ZETA] if init else psid_dot
    Td = p[i, P_TD]
    psid_dd = clip((psid_dot - zeta) / Td, -p[i, P_AMAX], p[i, P_AMAX])  # dirty derivative for ψ̈d
    # ζ ← ζ + (1 − e^{−dt/T_d})(ψ̇d − ζ): the exact pole of the design's ζ̇ = (ψ̇d − ζ)/T_d (stable for any dt)
    cs[i, CS_ZETA] = zeta + (1.0 - math.exp(-dt / Td)) * (psid_dot - zeta)
    cs[i, CS_PSID] = psid
    cs[i, CS_INIT] = 1.0
    return xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug
