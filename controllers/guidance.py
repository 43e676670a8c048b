"""Shared guidance: the paper's virtual law (eqs. 6, 11) and the heading reference (docs/control_design.md §3.2).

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

from usv_gym._numba import called_row, compiled, inline_row
from usv_gym.paths._kernel import path_eval
from usv_gym.vessels import VesselParams

from .base import GainsBase

__all__ = [
    "GuidanceGains",
    "GUIDANCE_MODES",
    "guidance_row",
    "guidance_los_row",
    "steady_sway",
    "model_surge_extra",
    "model_yaw_extra",
    "wrap",
    "pack_guidance",
    "course_zero",
    "guidance_preview_row",
    "NPG",
    "NCSG",
]

# ---- packed parameters shared by all controllers ---------------------------------------------------
P_K, P_C, P_UMIN, P_BETA_ON, P_BETA_MAX, P_RMAX, P_TD, P_AMAX = range(8)
P_M11, P_M22, P_M33, P_D11, P_D22, P_D33, P_TUMAX, P_TRMAX = range(8, 16)
# LOS manoeuvring guidance (mode 1): lookahead Δ, ALOS rate γ, along-track closing speed and length, speed cap
P_MODE, P_DELTA, P_GAMMA, P_UA, P_DS, P_UCAP = range(16, 22)
# the sway row of the nominal model (steady-sideslip feedforward): M11, Y_v, Y_|v|v, Y_|r|v, Y_r, Y_|v|r, Y_|r|r
P_SW_M11, P_YV, P_YVV, P_YRV, P_YR, P_YVR, P_YRR = range(22, 29)
# the rest of the nominal model the SMC/AISMC laws cancel (all 0 for the paper's linear diagonal vessel):
# nonlinear surge and yaw damping, sway→yaw damping, and the m·x_g + M_A23 Coriolis coupling
P_XUU, P_XUUU, P_NV, P_NVV, P_NRV, P_NVR, P_NRR, P_MXG = range(29, 37)
P_BFB = 37  # share c of the measured sideslip in the LOS compensation (the rest is the model feedforward)
# earth-frame drift (current) estimate of the LOS law: adaptation rate γ_c [1/s²], clip |ĉ| ≤ c_max [m/s]
P_GC, P_CMAX = 38, 39
# lookahead scheduled on the course zero of the turn the path asks for: Δ = clip(U_d/ω_χ, Δ_min, Δ),
# ω_χ = min(ω_ψ, f_z z(v_ss, r_p)) (f_z = 0: a fixed Δ); ω_ψ = the heading loop's course bandwidth [rad/s]
P_DMIN, P_WPSI, P_FZ = 40, 41, 42
P_BDFF = 43  # weight of the model feedforward's rate d/dt[(1 − c) β_ff] in ψ̇d (0 = neglected, 1 = included)
P_TPREV = 44  # s, preview time τ_p of the sideslip feedforward (path preview's weight, or extrapolation r_p + τ_p ṙ_p)
# measured-sideslip share scheduled on the turn: c = min(c_max, g_c τ_v/K_β(U, r_p)) keeps the sway loop gain at g_c
P_BFBL = 45
P_PREV = 46  # 1: the sideslip feedforward from the path preview (guidance_preview_row), where the path is bound
P_TPZ = 47  # -, preview time in units of the course zero at the path's speed: τ_p = f/z(U_p) (0: τ_p = t_preview)
P_PINV = 48  # 1: the preview is the stable inversion of the nominal nonlinear sway row (sway_inversion_row)
P_CGATE = 49  # m/s, the drift whose steady cross-track error c Δ/U_d bounds the drift estimate's gate (0: Δ/4 alone)
P_GSCHED = 50  # -, exponent n: the ALOS rate follows the scheduled lookahead, γ (Δ/Δ_eff)^n (0: γ fixed)
NPG = 51
# ---- controller-state columns shared by all controllers ---------------------------------------------
CS_PSID, CS_ZETA, CS_INIT, CS_BHAT = range(4)  # held ψd [rad], ζ [rad/s], initialised flag, ALOS β̂ [rad]
CS_CX, CS_CY = 4, 5  # earth-frame drift estimate ĉ = (ĉ_x, ĉ_y) [m/s] of the LOS law
CS_BFF = 6  # the last step's model sideslip feedforward (1 − c) β_ff [rad] (for its rate)
CS_RP = 7  # the last step's path yaw rate r_p = κ U_p [rad/s] (for ṙ_p)
# the path preview of this step (guidance_preview_row): the previewed yaw rate r̄_p [rad/s] and a flag (1 = fresh)
CS_RPREV, CS_PREVOK = 8, 9
CS_BINV = 10  # the stable inversion's sideslip β*(t) [rad] of this step (preview_inversion; CS_RPREV then holds r*)
NCSG = 11
PREVIEW_SAMPLES = 24  # samples of the preview integral over [0, PREVIEW_SPAN·τ_p]
PREVIEW_SPAN = 4.0  # × τ_p: the weight e^{−s/τ_p} has fallen to 1.8 % at the end
INVERSION_SAMPLES = 48  # Heun steps of the backward sway integration over [0, INVERSION_SPAN/z]
INVERSION_SPAN = 6.0  # × 1/z (the straight-leg zero, the slowest zero dynamics): the end's error falls by e^{−6}
INVERSION_T_MAX = 1000.0  # s, cap on that horizon (CyberShip II's slowest preset, 0.15 m/s: 6/z = 272 s)
INVERSION_HJ = 1.0  # largest h·J of one backward Heun step (J = ∂β̇/∂β, local; the step is stable below 2)
INVERSION_MAX_STEPS = 4096  # sub-steps in all before the inversion gives up (the averaged preview answers)
INVERSION_DB = 1e-6  # rad, the finite difference of J
INVERSION_TOL = 2e-3  # rad, largest Euler–Heun difference of one step (else split: the path turns within it)
# the preview's weights e^{−s_j/τ_p} at the midpoints s_j = (j + ½)·h, h = PREVIEW_SPAN·τ_p/PREVIEW_SAMPLES: s_j/τ_p
# does not depend on τ_p, so the weights are constants (computed once, not per row and step), normalised to sum 1
_PREVIEW_W = np.exp(-(np.arange(PREVIEW_SAMPLES) + 0.5) * (PREVIEW_SPAN / PREVIEW_SAMPLES))
PREVIEW_WEIGHTS = _PREVIEW_W / _PREVIEW_W.sum()
GUIDANCE_MODES = ("cb", "los")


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
    # --- guidance law: "cb" = the paper's eq. (6) (a constant-bearing law, Breivik & Fossen); "los" = LOS
    # path following with sideslip compensation and along-track speed assignment (see guidance_los_row).
    # The "los" numbers below are for the paper's vessel; other hulls get theirs from controllers.defaults.
    guidance: str = "cb"
    delta: float = 160.0  # m, LOS lookahead distance Δ (course loop bandwidth U/Δ)
    gamma_beta: float = 2e-5  # 1/(m·s), ALOS adaptation rate of the sideslip estimate β̂ (0 = off)
    u_close: float = 3.0  # m/s, along-track closing speed U_a (0 = pure path following at the path speed)
    delta_s: float = 80.0  # m, along-track error at which the closing speed reaches tanh(1)·U_a
    u_cap: float = 13.0  # m/s, cap on the commanded speed (below the hull's top speed)
    beta_fb: float = 1.0  # -, share c of the measured sideslip atan2(v, u) in the LOS compensation (1 = Fossen's)
    gamma_c: float = 0.0  # 1/s², rate of the LOS law's earth-frame drift estimate ĉ̇ = γ_c (p − p_d) (0 = off)
    c_max: float = 1.0  # m/s, clip on |ĉ|
    # LOS lookahead scheduled on the course zero z of the turn the path asks for (see guidance_los_row):
    # Δ_eff = clip(U_d / min(w_psi, z_frac·z), delta_min, delta); z_frac = 0 keeps Δ fixed
    z_frac: float = 0.0  # -, share of the course zero used as course bandwidth (0 = fixed Δ)
    w_psi: float = 1.0  # rad/s, course bandwidth the heading loop allows
    delta_min: float = 1.0  # m, smallest scheduled lookahead
    beta_rate_ff: float = 0.0  # -, weight of d/dt of the model sideslip feedforward in ψ̇d (0 = neglected)
    t_preview: float = 0.0  # s, preview τ_p of the sideslip feedforward (0 = β_ff at the present curvature)
    # measured-sideslip share scheduled on the speed and turn of the path: c = min(beta_fb, beta_fb_loop·τ_v/K_β)
    # with K_β/τ_v = (M11 U − ∂Y/∂r)/(m22 U) at the path's steady turn (see guidance_los_row); 0 = c fixed at beta_fb
    beta_fb_loop: float = 0.0  # -, sway loop gain c K_β/τ_v the schedule holds (< 1: the sway pole stays stable)
    # path preview (stable inversion of the sway's zero dynamics, see guidance_preview_row): β_ff at the path's
    # yaw rate averaged over the next ≈ 4 t_preview s with weight e^{−s/t_preview}; needs the plant's path (bind_path:
    # ClosedLoop and rollout bind it); unbound, β_ff is taken at the extrapolated r_p + t_preview ṙ_p
    path_preview: bool = False
    # the path preview's τ_p in units of the straight-leg course zero at the path's present speed, τ_p = f/z(U_p)
    # (z falls faster than U on CyberShip II: 0.055 rad/s at 0.3 m/s, 0.022 at 0.15); 0 = the constant t_preview
    t_preview_z: float = 0.0
    # the path preview as the stable inversion of the nominal *nonlinear* sway row (sway_inversion_row): the bounded
    # sideslip β*(t) that makes the hull's ground course the path's, integrated backward from the steady turn 6/z ahead;
    # β_ff = β* instead of β_ss at the averaged yaw rate (needs path_preview and a non-minimum-phase course)
    preview_inversion: bool = False
    # the drift estimate integrates only within |p − p_d| ≤ min(Δ/4, c_gate Δ/U_d): the error a drift of c_gate leaves
    # through the cross-track loop ė = −(U_d/Δ) e + c̃ before ĉ has learnt it; a larger error is the LOS approach,
    # whose integral would wind ĉ up to a drift that is not there (math.inf: the gate Δ/4 alone; continuous in c_gate,
    # 0 = a zero gate, ĉ never integrates)
    c_gate: float = math.inf
    # the ALOS rate follows the scheduled lookahead (z_frac > 0): γ_eff = γ (Δ/Δ_eff)^n. Near the path the ALOS loop
    # is ė = −(U/Δ_eff) e − U β̃, β̂̇ = γ e, i.e. s² + (U/Δ_eff) s + γU, whose slow root ≈ γΔ_eff. With γ designed at
    # the straight-leg Δ (γU = (U/Δ)²/5), n = 1 keeps the slow root γΔ at every Δ_eff and n = 2 the damping √5/2
    # (0: γ fixed, whose slow root in a turn at Δ_min is 1/(γ Δ_min), 403 s on CyberShip II; docs/controllers.md)
    gamma_beta_sched: float = 0.0

    _RANGES: ClassVar = {
        "k": (0.0, math.inf, True, False),
        "C": (0.0, math.inf, True, False),
        "beta_max": (0.0, 1.5, False, False),
        "U_min": (0.0, math.inf, True, False),
        "r_max": (0.0, math.inf, True, False),
        "T_d": (0.0, math.inf, True, False),
        "a_max": (0.0, math.inf, True, False),
        "delta": (0.0, math.inf, True, False),
        "gamma_beta": (0.0, math.inf, False, False),
        "u_close": (0.0, math.inf, False, False),
        "delta_s": (0.0, math.inf, True, False),
        "u_cap": (0.0, math.inf, True, False),
        "beta_fb": (0.0, 1.0, False, False),
        "gamma_c": (0.0, math.inf, False, False),
        "c_max": (0.0, math.inf, False, False),
        "z_frac": (0.0, 1.0, False, False),
        "w_psi": (0.0, math.inf, True, False),
        "delta_min": (0.0, math.inf, True, False),
        "beta_rate_ff": (0.0, 1.0, False, False),
        "t_preview": (0.0, math.inf, False, False),
        "beta_fb_loop": (0.0, 1.0, False, True),
        "t_preview_z": (0.0, math.inf, False, False),
        "c_gate": (0.0, math.inf, False, False),  # math.inf allowed (_INF_OK): the gate Δ/4 alone
        "gamma_beta_sched": (0.0, 2.0, False, False),
    }
    # SI dimension (length exponent, time exponent) for scaling to another hull
    _DIMS: ClassVar = {
        "k": (1, -1),
        "C": (2, 0),
        "U_min": (1, -1),
        "r_max": (0, -1),
        "T_d": (0, 1),
        "a_max": (0, -2),
        "delta": (1, 0),
        "gamma_beta": (-1, -1),
        "u_close": (1, -1),
        "delta_s": (1, 0),
        "u_cap": (1, -1),
        "gamma_c": (0, -2),
        "c_max": (1, -1),
        "w_psi": (0, -1),
        "delta_min": (1, 0),
        "t_preview": (0, 1),
        "c_gate": (1, -1),
    }
    _CHOICES: ClassVar = {"guidance": GUIDANCE_MODES}
    _INF_OK: ClassVar = frozenset({"c_gate"})

    def _check(self) -> None:
        # the stable inversion replaces the LOS sideslip feedforward from the path preview: without LOS guidance,
        # sideslip compensation and the preview it would be accepted and never run
        if self.preview_inversion and not (self.guidance == "los" and self.beta_comp and self.path_preview):
            raise ValueError(
                f"{type(self).__name__}.preview_inversion=True needs guidance='los', beta_comp=True and "
                f"path_preview=True, got guidance={self.guidance!r}, beta_comp={self.beta_comp}, "
                f"path_preview={self.path_preview}"
            )


def pack_guidance(g: GuidanceGains, vessel: VesselParams, n_total: int) -> np.ndarray:
    """A parameter vector of length ``n_total`` with the guidance gains and nominal model filled in."""
    p = np.zeros(n_total)
    p[P_K], p[P_C], p[P_UMIN] = g.k, g.C, g.U_min
    p[P_BETA_ON], p[P_BETA_MAX] = float(g.beta_comp), g.beta_max
    p[P_RMAX], p[P_TD], p[P_AMAX] = g.r_max, g.T_d, g.a_max
    p[P_M11 : P_D33 + 1] = vessel.nominal_diagonal()  # m11, m22, m33 [kg, kg, kg·m²]; d11, d22, d33 [kg/s, ., kg·m²/s]
    p[P_TUMAX], p[P_TRMAX] = vessel.tau_max
    p[P_MODE] = float(GUIDANCE_MODES.index(g.guidance))
    p[P_DELTA], p[P_GAMMA], p[P_UA], p[P_DS], p[P_UCAP] = g.delta, g.gamma_beta, g.u_close, g.delta_s, g.u_cap
    p[P_SW_M11] = vessel.M[0, 0]  # kg, the surge inertia in the sway Coriolis term M11·u·r
    p[P_YV], p[P_YVV], p[P_YRV] = vessel.Y_v, vessel.Y_vv, vessel.Y_rv
    p[P_YR], p[P_YVR], p[P_YRR] = vessel.Y_r, vessel.Y_vr, vessel.Y_rr
    p[P_XUU], p[P_XUUU] = vessel.X_uu, vessel.X_uuu
    p[P_NV], p[P_NVV], p[P_NRV], p[P_NVR], p[P_NRR] = vessel.N_v, vessel.N_vv, vessel.N_rv, vessel.N_vr, vessel.N_rr
    p[P_BFB] = g.beta_fb
    p[P_GC], p[P_CMAX] = g.gamma_c, g.c_max
    p[P_DMIN], p[P_WPSI], p[P_FZ] = g.delta_min, g.w_psi, g.z_frac
    p[P_BDFF] = g.beta_rate_ff
    p[P_TPREV] = g.t_preview
    p[P_BFBL] = g.beta_fb_loop
    p[P_PREV] = float(g.path_preview)
    p[P_TPZ] = g.t_preview_z
    p[P_PINV] = float(g.preview_inversion)
    p[P_CGATE] = g.c_gate
    p[P_GSCHED] = g.gamma_beta_sched
    p[P_MXG] = vessel.m23_rb - 0.5 * (vessel.Y_rdot + vessel.N_vdot)  # kg·m, m·x_g + M_A23 (symmetrised)
    return p


@inline_row
def model_surge_extra(p, i, u, v, r):
    """What the nominal surge model adds to the paper's −m22 v r + d11 u (the surge row of C(ν)ν + D(ν)ν,
    Fossen 2021 §6.7; damping of Skjetne et al. 2004 eq. 5) [N]: −(m x_g + M_A23) r² − (X_|u|u |u| + X_uuu u²) u.
    Exactly 0 for the paper's linear diagonal vessel, so its laws are unchanged bit for bit."""
    return -p[i, P_MXG] * r * r - (p[i, P_XUU] * abs(u) + p[i, P_XUUU] * u * u) * u


@inline_row
def model_yaw_extra(p, i, u, v, r):
    """What the nominal yaw model adds to the paper's −(m11 − m22) u v + d33 r [N·m]:
    (m x_g + M_A23) u r − (N_v + N_|v|v |v| + N_|r|v |r|) v − (N_|v|r |v| + N_|r|r |r|) r. 0 for the paper's vessel."""
    av, ar = abs(v), abs(r)
    nv = p[i, P_NV] + p[i, P_NVV] * av + p[i, P_NRV] * ar
    return p[i, P_MXG] * u * r - nv * v - (p[i, P_NVR] * av + p[i, P_NRR] * ar) * r


@compiled
def wrap(a):
    """Angle to (−π, π]."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi)) if (a <= -math.pi or a > math.pi) else a


@compiled
def clip(x, lo, hi):
    return min(max(x, lo), hi)


@compiled
def guidance_row(p, cs, i, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd, axd, ayd):
    """Virtual law and heading reference for row i; updates the heading state ``cs[i, CS_*]``.

    Returns (xe, ye, W, αu, αv, α̇u, α̇v, ψd, ψ̇d, ψ̈d, Ug). With ``guidance="los"`` (p[P_MODE] = 1) the
    LOS manoeuvring law :func:`guidance_los_row` answers instead.
    """
    if p[i, P_MODE] == 1.0:
        return guidance_los_row(p, cs, i, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd, axd, ayd)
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


@compiled
def steady_sway(p, i, u, r):
    """Steady sway velocity v [m/s] of the nominal hull in a steady turn at surge u [m/s] and yaw rate r [rad/s].

    The sway row of M ν̇ + C(ν)ν + D(ν)ν = τ with v̇ = ṙ = 0 and no sway force (Fossen 2021, §6.7;
    damping of Skjetne et al. 2004, eq. 5):
    M11 u r − (Y_v + Y_|v|v |v| + Y_|r|v |r|) v − (Y_r + Y_|v|r |v| + Y_|r|r |r|) r = 0,
    increasing in v for a hull with positive sway damping: bisection on |v| ≤ max(|u|, 0.01) (45° of sideslip).
    """
    m11 = p[i, P_SW_M11]
    ar = abs(r)
    hi = max(abs(u), 0.01)
    lo = -hi
    for _ in range(40):
        v = 0.5 * (lo + hi)
        av = abs(v)
        f = (
            m11 * u * r
            - (p[i, P_YV] + p[i, P_YVV] * av + p[i, P_YRV] * ar) * v
            - (p[i, P_YR] + p[i, P_YVR] * av + p[i, P_YRR] * ar) * r
        )
        if f > 0.0:
            hi = v
        else:
            lo = v
    return 0.5 * (lo + hi)


@compiled
def scheduled_lookahead(p, i, U, r):
    """LOS lookahead Δ [m] for a turn at speed U [m/s] and yaw rate r [rad/s] of the path.

    The heading→course response of a hull steered by yaw moment alone has the zero
    z = d22 U / (M11 U − Y_r' − m22 U) (controllers.defaults, step 2), here with the damping derivatives of
    the steady turn: d22 = −∂Y/∂v = −(Y_v + 2 Y_|v|v |v| + Y_|r|v |r|), Y_r' = ∂Y/∂r = Y_r + Y_|v|r |v| + 2 Y_|r|r |r|,
    at v = the steady sway of that turn (:func:`steady_sway`). Nearly undamped sway on a straight leg puts z
    low (CyberShip II: 0.055 rad/s at 0.3 m/s) and the quadratic damping of the sideslip in a turn raises it
    (≈ 0.15 rad/s in a 10 L turn), so the course loop may be faster in the turn: Δ = U/ω_χ with
    ω_χ = min(ω_ψ, f_z z), clipped to [Δ_min, Δ]."""
    w = min(p[i, P_WPSI], p[i, P_FZ] * course_zero(p, i, U, r))
    return clip(U / w, p[i, P_DMIN], p[i, P_DELTA])


@compiled
def course_zero(p, i, U, r):
    """The zero z [rad/s] of the heading→course response of the nominal hull (steered by yaw moment alone) in a
    steady turn at speed U [m/s] and yaw rate r [rad/s]: z = d22 U / (M11 U − Y_r' − m22 U) (controllers.defaults,
    step 2) with the damping derivatives of that turn, d22 = −∂Y/∂v = −(Y_v + 2 Y_|v|v |v| + Y_|r|v |r|) and
    Y_r' = ∂Y/∂r = Y_r + Y_|v|r |v| + 2 Y_|r|r |r| at v = its steady sway (:func:`steady_sway`); ∞ where the
    course is minimum phase."""
    v = steady_sway(p, i, U, r)
    av, ar = abs(v), abs(r)
    d22 = -(p[i, P_YV] + 2.0 * p[i, P_YVV] * av + p[i, P_YRV] * ar)
    yr = p[i, P_YR] + p[i, P_YVR] * av + 2.0 * p[i, P_YRR] * ar
    den = p[i, P_SW_M11] * U - yr - p[i, P_M22] * U
    if den > 0.0 and d22 > 0.0:
        return d22 * U / den
    return math.inf


@compiled
def sway_inversion_rate(p, i, U, Udot, rp, beta):
    """(β̇ [rad/s], r [rad/s]) of a hull of the nominal model whose ground velocity follows the path (speed U [m/s],
    U̇ [m/s²], course rate r_p = κU [rad/s]) at sideslip β [rad]: ψ = χ_p − β, so r = r_p − β̇, and the sway row
    (no sway force; the nominal nonlinear damping of :func:`steady_sway`, M23 ṙ neglected)

        m22 v̇ + M11 u r − (Y_v + Y_|v|v |v| + Y_|r|v |r|) v − (Y_r + Y_|v|r |v| + Y_|r|r |r|) r = 0,
        u = U cos β, v = U sin β, v̇ = U̇ sin β + U cos β (r_p − r),

    is c0 + a r + b |r| r − Y_|r|v |r| v = 0 with c0 = m22 (U cos β r_p + U̇ sin β) − (Y_v + Y_|v|v |v|) v,
    a = (M11 − m22) U cos β − Y_r − Y_|v|r |v| (> 0 where the course is non-minimum phase: the zero's denominator)
    and b = −Y_|r|r ≥ 0: monotone in r, so r has the sign of −c0 and is the root of that branch's quadratic
    (written without cancellation). Where the branch has no positive slope (a minimum-phase course) β̇ = 0."""
    cb, sb = math.cos(beta), math.sin(beta)
    v = U * sb
    av = abs(v)
    m22 = p[i, P_M22]
    c0 = m22 * (U * cb * rp + Udot * sb) - (p[i, P_YV] + p[i, P_YVV] * av) * v
    a = (p[i, P_SW_M11] - m22) * U * cb - p[i, P_YR] - p[i, P_YVR] * av
    b = -p[i, P_YRR]
    if not (abs(c0) < math.inf and abs(a) < math.inf and abs(b) < math.inf):  # a non-finite model or state
        return math.nan, math.nan
    if c0 <= 0.0:  # r ≥ 0: b r² + (a − Y_|r|v v) r + c0 = 0
        A = a - p[i, P_YRV] * v
        den = A + math.sqrt(max(A * A - 4.0 * b * c0, 0.0))
    else:  # r < 0: b r² − (a + Y_|r|v v) r − c0 = 0
        A = a + p[i, P_YRV] * v
        den = A + math.sqrt(max(A * A + 4.0 * b * c0, 0.0))
    if not (A > 0.0 and den > 0.0):
        return 0.0, rp
    r = -2.0 * c0 / den
    return rp - r, r


@compiled
def _path_speed_turn(pp, i, t):
    """(U [m/s], U̇ [m/s²], r_p = κU [rad/s]) of row i's path at time t [s]."""
    _, _, vx, vy, ax, ay = path_eval(pp, i, t)
    U2 = vx * vx + vy * vy
    if U2 <= 1e-18:
        return 0.0, 0.0, 0.0
    U = math.sqrt(U2)
    return U, (vx * ax + vy * ay) / U, (vx * ay - vy * ax) / U2


@compiled
def straight_leg_zero(p, i, U):
    """The straight-leg course zero z [rad/s] at speed U [m/s] (v = 0, r = 0: linear sway damping d22 = −Y_v),
    z = d22 U/(M11 U − Y_r − m22 U) (controllers.defaults, step 2; :func:`course_zero` at r = 0); ∞ where the course
    is minimum phase. The one copy the preview's numba rows use (the Python layer: usv_gym.paths.feasibility)."""
    den = p[i, P_SW_M11] * U - p[i, P_YR] - p[i, P_M22] * U
    return -p[i, P_YV] * U / den if den > 0.0 else math.inf


@compiled
def _heun_back(pp, p, i, tlo, h, m, beta, U1, Ud1, r1):
    """β at tlo from β at tlo + h [s] by m backward Heun steps of the zero dynamics (:func:`sway_inversion_rate`),
    (U1, U̇1, r1) the path's at tlo + h; and the sum of the steps' Euler–Heun differences ½ h_s |k2 − k1| [rad]."""
    hs = h / m
    err = 0.0
    for q in range(m, 0, -1):
        U0, Ud0, r0 = _path_speed_turn(pp, i, tlo + (q - 1) * hs)
        k1 = sway_inversion_rate(p, i, U1, Ud1, r1, beta)[0] if U1 > 0.0 else 0.0
        bp = beta - hs * k1
        k2 = sway_inversion_rate(p, i, U0, Ud0, r0, bp)[0] if U0 > 0.0 else 0.0
        beta = beta - 0.5 * hs * (k1 + k2)
        err += 0.5 * hs * abs(k2 - k1)
        U1, Ud1, r1 = U0, Ud0, r0
    return beta, err


@compiled
def sway_inversion_row(pp, p, cs, i, t, z):
    """The stable inversion of the nominal nonlinear sway row along row i's path (Devasia, Chen & Paden 1996): the
    bounded sideslip β*(t) [rad] with which the hull's ground course is the path's, into ``cs[i, CS_BINV]``, its yaw
    rate r* = r_p − β̇* into ``cs[i, CS_RPREV]`` (flag CS_PREVOK = 2). Returns False (and writes nothing) where no
    trustworthy β* exists: then the caller falls back to the averaged preview.

    The zero dynamics β̇ = f(β, t) (:func:`sway_inversion_rate`) are unstable forward in time at the local course zero,
    which the quadratic sway damping raises in a turn and which is lowest, z = the straight-leg zero at the path's
    present speed, where the sideslip passes through 0 (a reversal of curvature). Integrated *backward* they are
    stable: from the steady turn at t + T, T = min(INVERSION_SPAN/z, INVERSION_T_MAX), to t (Heun, INVERSION_SAMPLES
    steps), the end's error has fallen by e^{−zT} = 0.25 % or more (over 4/z, 1.8 %, it missed the linear closed form
    by 2.7 %). Backward Heun is stable only for h·J < 2 with J = ∂f/∂β the *local* rate (5–17× the straight-leg z in
    a turn), and accurate for h·J ≲ 1: each step is split into ⌈h·J/INVERSION_HJ⌉ sub-steps, J by a finite
    difference at the step's start; beyond INVERSION_MAX_STEPS sub-steps in all, or a β* that is not finite or not
    inside ±π/2, the inversion gives up. The linear, constant-speed limit of this is the preview of
    :func:`guidance_preview_row` with τ_p = 1/z (β_ss at the yaw rate averaged with weight z e^{−zs}); the nonlinear
    form takes the local z of each point ahead (larger in a turn, smallest at a reversal) and the path's U̇.

    The terminal condition is the nominal steady turn of :func:`steady_sway` at surge U (the rate's own fixed point
    has u = U cos β: a relative difference of β²/2 ≤ 1.2 % at β_max = 0.5, damped by e^{−zT} before it reaches t)."""
    T = min(INVERSION_SPAN / z, INVERSION_T_MAX)
    h = T / INVERSION_SAMPLES
    U1, Ud1, r1 = _path_speed_turn(pp, i, t + T)
    beta = math.atan2(steady_sway(p, i, max(U1, 1e-6), r1), max(U1, 1e-6)) if U1 > 0.0 else 0.0
    steps = 0
    for j in range(INVERSION_SAMPLES, 0, -1):
        # sub-steps from the local rate's slope J = ∂f/∂β at the step's start (1 where h·J ≤ INVERSION_HJ)
        m = 1
        if U1 > 0.0:
            f0 = sway_inversion_rate(p, i, U1, Ud1, r1, beta)[0]
            jac = (sway_inversion_rate(p, i, U1, Ud1, r1, beta + INVERSION_DB)[0] - f0) / INVERSION_DB
            hj = h * abs(jac)
            if not hj <= INVERSION_HJ * INVERSION_MAX_STEPS:  # also NaN
                return False
            if hj > INVERSION_HJ:
                m = int(math.ceil(hj / INVERSION_HJ))
        tlo = t + (j - 1) * h
        b1, err = _heun_back(pp, p, i, tlo, h, m, beta, U1, Ud1, r1)
        if not err <= INVERSION_TOL:  # the path's turn changes within the step: the Euler–Heun difference ∝ h²/m
            if not err <= INVERSION_TOL * INVERSION_MAX_STEPS:  # also NaN
                return False
            m = int(math.ceil(m * err / INVERSION_TOL))
            if steps + m > INVERSION_MAX_STEPS:
                return False
            b1, err = _heun_back(pp, p, i, tlo, h, m, beta, U1, Ud1, r1)
        steps += m
        if steps > INVERSION_MAX_STEPS:
            return False
        beta = b1
        U1, Ud1, r1 = _path_speed_turn(pp, i, tlo)
    bd, r = sway_inversion_rate(p, i, U1, Ud1, r1, beta) if U1 > 0.0 else (0.0, r1)
    if not (abs(beta) < 0.5 * math.pi and abs(r) < math.inf):  # also NaN
        return False
    cs[i, CS_BINV] = beta
    cs[i, CS_RPREV] = r
    cs[i, CS_PREVOK] = 2.0
    return True


@called_row
def guidance_preview_row(pp, k, dt, p, cs, i):
    """The path preview of row i (before its control step; ``pp``/``k`` the plant rows' paths and step counters,
    the reference is at t = k[i]·dt): the path's yaw rate averaged over the future,
    r̄_p(t) = ∫ e^{−s/τ_p} r_p(t + s) ds / ∫ e^{−s/τ_p} ds over [0, 4τ_p], into ``cs[i, CS_RPREV]`` (flag
    CS_PREVOK); the guidance takes the sideslip feedforward β_ff at r̄_p instead of at r_p + τ_p ṙ_p.

    Why: with the course held on χ_d (r = χ̇_d − β̇), the linear sway row m22 U β̇ = −d22 U β − K r
    (K = M11 U − Y_r) gives β̇ = z β + g χ̇_d with z = d22 U/(K − m22 U) > 0 on a hull whose course answers the
    wrong way first: the sideslip that keeps the course is unstable forward in time. Its bounded solution (stable
    inversion, Devasia, Chen & Paden 1996) is non-causal, β(t) = −g ∫_0^∞ e^{−z s} χ̇_d(t + s) ds: the steady
    sideslip −K r/(d22 U) averaged over the future with weight z e^{−z s}, built before the curvature arrives.
    The weight's time constant is τ_p: ``t_preview``, or with ``t_preview_z`` = f > 0, f/z(U_p) with z the straight-leg
    course zero at the path's present speed (CyberShip II: f = 0.5, 9.1 s at 0.3 m/s, 23 s at 0.15 m/s; see
    docs/controllers.md for the measured alternatives). The weights themselves are constants (PREVIEW_WEIGHTS).
    No-op unless ``path_preview`` is on with LOS guidance and sideslip compensation; the stable inversion
    (``preview_inversion``) needs no τ_p, the averaged preview (its fallback) τ_p > 0."""
    tp = p[i, P_TPREV]
    if p[i, P_MODE] != 1.0 or p[i, P_PREV] == 0.0 or p[i, P_BETA_ON] == 0.0:
        return
    t = k[i] * dt
    if p[i, P_PINV] != 0.0:  # the nonlinear stable inversion over 6/z of the straight-leg zero (needs no τ_p)
        _, _, vx, vy, _, _ = path_eval(pp, i, t)
        z = straight_leg_zero(p, i, math.sqrt(vx * vx + vy * vy))
        if z > 0.0 and z < math.inf and sway_inversion_row(pp, p, cs, i, t, z):
            return
    if p[i, P_TPZ] > 0.0:  # τ_p = f/z at the path's present speed (the stable inversion's own time scale, 1/z)
        _, _, vx, vy, _, _ = path_eval(pp, i, t)
        z = straight_leg_zero(p, i, math.sqrt(vx * vx + vy * vy))
        if z > 0.0 and z < math.inf:
            tp = p[i, P_TPZ] / z
    if not tp > 0.0:  # no averaged preview (τ_p = 0): β_ff at the present curvature
        return
    h = PREVIEW_SPAN * tp / PREVIEW_SAMPLES
    rbar = 0.0
    for j in range(PREVIEW_SAMPLES):  # midpoint rule, normalised weights (PREVIEW_WEIGHTS)
        _, _, vx, vy, ax, ay = path_eval(pp, i, t + (j + 0.5) * h)
        U2 = vx * vx + vy * vy
        if U2 > 1e-18:
            rbar += PREVIEW_WEIGHTS[j] * (vx * ay - vy * ax) / U2  # r_p = κ U_p
    cs[i, CS_RPREV] = rbar
    cs[i, CS_PREVOK] = 1.0


@compiled
def guidance_los_row(p, cs, i, dt, x, y, psi, u, v, r, xd, yd, vxd, vyd, axd, ayd):
    """LOS manoeuvring guidance (``guidance="los"``) for row i: the same outputs as :func:`guidance_row`.

    Errors in the path-tangential (Serret–Frenet) frame of the reference point p_d(t) (Fossen 2021, §12.4;
    Breivik & Fossen 2004): course χ_p = atan2(ẏd, ẋd), speed U_p, curvature κ = (ẋd ÿd − ẏd ẍd)/U_p³,
    (s, e) = R(χ_p)ᵀ(p − p_d): along-track s (> 0 ahead of the reference), cross-track e (> 0 to the left).

    * Geometric task (path following): ψd = χ_w − β_ff − β̂  (LOS with sideslip compensation, Fossen 2021
      eq. 12.104), χ_w = χ_los = χ_p − atan(e/Δ) without a drift estimate; with one (γ_c > 0) χ_w is the course
      through the water that makes χ_los good over ground against the earth-frame drift ĉ (see the code). Δ is
      fixed, or scheduled on the course zero of the path's turn (:func:`scheduled_lookahead`, z_frac > 0).
      β_ff = atan2(v_ss, u) is the nominal hull's steady sideslip in the turn the path asks for (r = κ U_p;
      :func:`steady_sway`; with t_preview = τ_p at r_p + τ_p ṙ_p): a feedforward from the *reference*, blended
      with a share c of the measured
      sideslip. That matters on hulls whose course answers a heading change the wrong way first (CyberShip II:
      sway almost undamped and driven by the yaw rate), where ψd = χd − atan(v/u) closes the positive loop
      v → ψd → r → v (c < τ_v/K_β keeps it stable). What the model misses (mismatch) is left to the
      adaptive estimate β̂ of ALOS (Fossen, Pettersen & Galeazzi 2015): β̂̇ = γ Δ e / √(Δ² + (e + Δβ̂)²),
      integrated only within |e| ≤ Δ/4 (no wind-up on the approach).
    * Dynamic task (speed assignment, Skjetne, Fossen & Kokotović 2004): the commanded speed
      U_d = U_p − U_a tanh(s/Δ_s), capped at u_cap, closes the along-track error, so the vessel also tracks
      the time-parameterised reference; U_a = 0 is pure path following at the path speed.

    The surge reference is αu = U_w cos(β_ff + β̂) (the body-frame part of a speed U_w through the water at
    that sideslip; U_w = U_d without ĉ) plus the body-frame ĉ at ψd, αv = v_ss (plus ĉ likewise); ψ̇d is
    analytic (with ė from the measured velocity; the rate of (1 − c)β_ff by a backward difference if
    beta_rate_ff > 0) and ψ̈d the dirty derivative of §3.2.
    Returns (s, e, W, αu, αv, α̇u, α̇v, ψd, ψ̇d, ψ̈d, U_d) with W = √(s² + e²).
    """
    Up = math.sqrt(vxd * vxd + vyd * vyd)
    init = cs[i, CS_INIT] != 0.0
    if Up < 1e-9:  # a parked reference: hold the heading, no speed
        psid = cs[i, CS_PSID] if init else psi
        cs[i, CS_PSID] = psid
        cs[i, CS_ZETA] = 0.0
        cs[i, CS_INIT] = 1.0
        return x - xd, y - yd, math.hypot(x - xd, y - yd), 0.0, 0.0, 0.0, 0.0, psid, 0.0, 0.0, 0.0
    cp, sp = vxd / Up, vyd / Up
    chip = math.atan2(vyd, vxd)
    kappa = (vxd * ayd - vyd * axd) / (Up * Up * Up)
    Upd = (vxd * axd + vyd * ayd) / Up  # U̇_p
    chipd = kappa * Up  # χ̇_p
    dx, dy = x - xd, y - yd
    s = cp * dx + sp * dy
    e = -sp * dx + cp * dy
    c, sn = math.cos(psi), math.sin(psi)
    ddx = u * c - v * sn - vxd  # ṗ − ṗd from the measured ν
    ddy = u * sn + v * c - vyd
    sdot = cp * ddx + sp * ddy + chipd * e  # d/dt of R(χ_p)ᵀ(p − p_d)
    edot = -sp * ddx + cp * ddy - chipd * s
    Delta = p[i, P_DELTA]
    gamma = p[i, P_GAMMA]
    # dynamic task: speed assignment
    Ua, Ds = p[i, P_UA], p[i, P_DS]
    th = math.tanh(s / Ds)
    Ud = min(max(Up - Ua * th, 0.0), p[i, P_UCAP])
    Ud_dot = Upd - Ua * (1.0 - th * th) * sdot / Ds
    if Ud <= 0.0 or Ud >= p[i, P_UCAP]:
        Ud_dot = 0.0
    if p[i, P_FZ] > 0.0 and p[i, P_BETA_ON] != 0.0:
        Delta = scheduled_lookahead(p, i, max(Ud, 1e-6), chipd)
        if p[i, P_GSCHED] != 0.0:  # the ALOS rate on the scheduled Δ (GuidanceGains.gamma_beta_sched)
            gamma *= (p[i, P_DELTA] / Delta) ** p[i, P_GSCHED]
    # geometric task: the LOS course over ground (Fossen 2021 eq. 12.104 without the sideslip terms)
    chil = chip - math.atan(e / Delta)
    chil_dot = chipd - Delta * edot / (Delta * Delta + e * e)
    # earth-frame drift estimate ĉ (indirect adaptive ILOS in the spirit of Fossen & Lekkas 2017): the hull
    # must make good w = U_d (cos χ_los, sin χ_los) − ĉ through the water. With ė = U_d sin(χ_los − χ_p) + n_pᵀ c̃
    # and ṡ likewise along t_p, V = ½(s² + e²) + c̃ᵀc̃/(2γ_c) gives ĉ̇ = γ_c (p − p_d). A drift fixed in the earth
    # frame (current, mean wave drift) turns in the body frame on a curve: β̂ of ALOS cannot follow it, ĉ can.
    gc = p[i, P_GC]
    chiw, chiw_dot, Uw, Uw_dot = chil, chil_dot, Ud, Ud_dot
    cx = cs[i, CS_CX] if init else 0.0
    cy = cs[i, CS_CY] if init else 0.0
    cx_dot = 0.0
    cy_dot = 0.0
    ucb = 0.0  # ĉ in the body frame at the measured heading [m/s]
    vcb = 0.0
    if gc > 0.0:
        gate = 0.25 * Delta  # no integration while approaching (anti-windup)
        if p[i, P_CGATE] < math.inf:  # nor beyond the error the design drift leaves, c_gate Δ/U_d (GuidanceGains)
            gate = min(gate, p[i, P_CGATE] * Delta / max(Ud, 1e-6))
        if dx * dx + dy * dy <= gate * gate:
            cx_dot, cy_dot = gc * dx, gc * dy
        cl, sl = math.cos(chil), math.sin(chil)
        wx, wy = Ud * cl - cx, Ud * sl - cy
        Uw = math.sqrt(wx * wx + wy * wy)
        if Uw > 1e-9:
            wxd = Ud_dot * cl - Ud * sl * chil_dot - cx_dot
            wyd = Ud_dot * sl + Ud * cl * chil_dot - cy_dot
            chiw = math.atan2(wy, wx)
            chiw_dot = (wx * wyd - wy * wxd) / (Uw * Uw)
            Uw_dot = (wx * wxd + wy * wyd) / Uw
        else:
            Uw_dot = 0.0
        ucb, vcb = c * cx + sn * cy, -sn * cx + c * cy
    # sideslip through the water: model feedforward, measured share, ALOS
    bmax = p[i, P_BETA_MAX]
    bhat = cs[i, CS_BHAT] if init else 0.0
    bff = 0.0
    vss = 0.0
    rp = chipd
    bhat_dot = 0.0
    if p[i, P_BETA_ON] != 0.0:
        uref = max(Uw, 1e-6)
        # preview: on a non-minimum-phase hull the sideslip must start to change before the curvature does (the
        # zero dynamics are unstable forward in time), so β_ff is taken at the path's yaw rate extrapolated by τ_p
        if p[i, P_TPREV] > 0.0:
            rdot = (chipd - cs[i, CS_RP]) / dt if init else 0.0
            cs[i, CS_RP] = chipd
            rp = chipd + p[i, P_TPREV] * rdot
        inverted = cs[i, CS_PREVOK] == 2.0  # this step's stable inversion β* (sway_inversion_row)
        if cs[i, CS_PREVOK] != 0.0:  # the path preview of this step (guidance_preview_row), where the path is bound
            rp = cs[i, CS_RPREV]
            cs[i, CS_PREVOK] = 0.0
        if inverted:
            bff = clip(cs[i, CS_BINV], -bmax, bmax)
            vss = uref * math.tan(bff)
        else:
            vss = steady_sway(p, i, uref, rp)
            bff = clip(math.atan2(vss, uref), -bmax, bmax)
        bhat_dot = gamma * Delta * e / math.sqrt(Delta * Delta + (e + Delta * bhat) ** 2)
        if (bhat >= bmax and bhat_dot > 0.0) or (bhat <= -bmax and bhat_dot < 0.0) or abs(e) > 0.25 * Delta:
            bhat_dot = 0.0  # projection onto |β̂| ≤ β_max; no integration while approaching (anti-windup)
    cfb = p[i, P_BFB]
    if p[i, P_BFBL] > 0.0 and p[i, P_BETA_ON] != 0.0:
        # the loop v → ψd → r → v closed by the measured share has gain c K_β/τ_v = c (M11 U − ∂Y/∂r)/(m22 U)
        # (controllers.defaults, step 2), which grows as the speed falls (CyberShip II: 1.48 at 0.3 m/s, 2.1 at
        # 0.15 m/s): c is scheduled on the reference's speed and turn so that the gain stays at beta_fb_loop
        uref = max(Uw, 1e-6)
        yr = p[i, P_YR] + p[i, P_YVR] * abs(vss) + 2.0 * p[i, P_YRR] * abs(rp)
        kb_tv = (p[i, P_SW_M11] * uref - yr) / (p[i, P_M22] * uref)
        if kb_tv > 0.0:
            cfb = min(cfb, p[i, P_BFBL] / kb_tv)
    if cfb > 0.0 and p[i, P_BETA_ON] != 0.0:  # measured sideslip, partly: c < τ_v/K_β keeps the sway pole stable
        ur, vr = u - ucb, v - vcb  # relative to the estimated drift
        bff_model = (1.0 - cfb) * bff
        bff = bff_model + cfb * clip(math.atan2(vr, max(abs(ur), 1e-6)), -bmax, bmax)
    else:
        bff_model = bff
    # rate of the model feedforward (a function of the reference only, so smooth): backward difference
    bff_dot = 0.0
    if p[i, P_BDFF] > 0.0:
        if init:
            bff_dot = p[i, P_BDFF] * (bff_model - cs[i, CS_BFF]) / dt
        cs[i, CS_BFF] = bff_model
    beta = bff + bhat
    psid = wrap(chiw - beta)
    psid_dot = clip(chiw_dot - bhat_dot - bff_dot, -p[i, P_RMAX], p[i, P_RMAX])
    zeta = cs[i, CS_ZETA] if init else psid_dot
    Td = p[i, P_TD]
    psid_dd = clip((psid_dot - zeta) / Td, -p[i, P_AMAX], p[i, P_AMAX])
    cs[i, CS_ZETA] = zeta + (1.0 - math.exp(-dt / Td)) * (psid_dot - zeta)
    cs[i, CS_PSID] = psid
    cs[i, CS_BHAT] = clip(bhat + dt * bhat_dot, -bmax, bmax)
    if gc > 0.0:  # ĉ ← ĉ + dt ĉ̇, projected onto |ĉ| ≤ c_max
        cx, cy = cx + dt * cx_dot, cy + dt * cy_dot
        cn = math.sqrt(cx * cx + cy * cy)
        if cn > p[i, P_CMAX]:
            cx, cy = cx * p[i, P_CMAX] / cn, cy * p[i, P_CMAX] / cn
        cs[i, CS_CX], cs[i, CS_CY] = cx, cy
    cs[i, CS_INIT] = 1.0
    cb = math.cos(beta)
    au, av, aud = Uw * cb, vss, Uw_dot * cb
    if gc > 0.0:  # the body-frame ground velocity at ψ = ψd: water velocity plus R(ψd)ᵀ ĉ
        cd, sd = math.cos(psid), math.sin(psid)
        au += cd * cx + sd * cy
        av += -sd * cx + cd * cy
        aud += psid_dot * (-sd * cx + cd * cy) + cd * cx_dot + sd * cy_dot
    return s, e, math.sqrt(s * s + e * e), au, av, aud, 0.0, psid, psid_dot, psid_dd, Ud
