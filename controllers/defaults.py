"""Vessel-specific default gains: the one place where a hull's guidance and inner-loop gains are chosen.

The paper's vessel keeps the paper's design values (the gain dataclasses' own defaults, docs/control_design.md §3.8),
so the paper reproduction is unchanged. Every other hull, a preset or a user's :class:`VesselParams`,
gets gains *derived from its own model* by :func:`design`, in this order:

1. **Limits of the hull** (:func:`hull_limits`): top speed U_top = steady speed at τu_max; top yaw rate
   r_top = steady yaw rate at τr_max (yaw row with v = 0: τr = −(N_r + N_|r|r |r|) r); surge time constant
   T_u = m11 / (∂X/∂u at U_design); yaw time constant T_r = m33 / (−N_r).
2. **Course zero** z of the heading→course response at U (linear sway model, pure yaw moment): a yaw rate
   drives the sway as m22 v̇ = −d22 v − (M11 U − Y_r) r, so χ = ψ + v/U answers
   χ/ψ = (1 + (τ_v − K_β)s)/(1 + τ_v s) with τ_v = m22/d22 and K_β = (M11 U − Y_r)/(d22 U). If
   K_β > τ_v the zero z = d22 U / (M11 U − Y_r − m22 U) is in the right half plane (the course first turns the
   wrong way: CyberShip II); otherwise z = ∞.
3. **Inner loops** (model-based SMC/AISMC: exact first-order error dynamics): yaw-rate gain k2 = 2/T_r,
   capped so that m33·k2·r_top ≤ τr_max; surge gain k1 = 2/T_u, capped likewise with m11·k1·0.5U ≤ τu_max.
   Heading gain kψ = k2/4 (time-scale separation; k2/2 for SMC/AISMC-NDO on a non-minimum-phase hull, which is
   steered mostly by feedforward and needs little heading lag), heading-correction saturation r_sat = r_top/2.
   SMC's integral sliding surfaces s = e + λ∫e (Slotine & Li 1991 §7.1; controllers/smc.py) take λ = k/5 per
   channel, λ1 = 0.4/T_u and λ2 = 0.4/T_r (error poles −k and −λ: the integral, which only has to absorb a slowly
   varying disturbance, is 5 × slower than the reaching law); the same λ is AISMC-NDO's λ⁰ (step 6).
   The paper's vessel keeps λ = 0, the paper's classical SMC.
4. **Guidance** (LOS, ``guidance="los"``): course bandwidth ω_χ = min(ω_ψ, 0.7z) with ω_ψ = (k2/4)/3, lookahead
   Δ = max(U/ω_χ, 2L) (Fossen 2021 §12.4 recommends Δ of 1.5–2.5 L; larger where the hull needs it). On a
   non-minimum-phase hull Δ is the straight-leg value and the kernel schedules Δ(t) = clip(U_d/min(ω_ψ, 0.7 z(v_ss)),
   2L, Δ) on the zero of the turn the path asks for (quadratic sway damping at the turn's steady sway v_ss raises z:
   :func:`controllers.guidance.scheduled_lookahead`). ALOS rate γ = 1/(5 t_χ Δ) (β̂ slower than the course loop,
   t_χ = Δ/U); measured-sideslip share c = 0.66 τ_v/K_β if K_β > τ_v, else 1 (step 2: c K_β/τ_v < 1 keeps the sway
   pole stable); where c < 1 an earth-frame drift estimate ĉ̇ = γ_c (p − p_d) with γ_c = (U/Δ)²/8 (damping ratio
   √2 of the cross-track loop s² + (U/Δ)s + γ_c) takes the current and mean wave drift the measured sideslip no
   longer holds, |ĉ| ≤ 0.5U; ψ̇d includes the rate of the model sideslip feedforward, and β_ff is taken at the path's
   yaw rate averaged over the path ahead with weight e^{−s/τ_p}, τ_p = 0.5/z(U_p) at the path's present speed (a
   preview: the sideslip must lead the curvature on such a hull; extrapolated by 0.5/z at the design speed where no
   path is bound). Below the design speed c is scheduled to hold the loop gain c K_β/τ_v of the design speed
   (``beta_fb_loop``), which grows as the speed falls.
   Along-track closing speed U_a = min(0.5(U_top − U), 0.5U) (the hull must be able to catch up) over Δ_s = U_a/ω_χ
   (the along-track loop at the course bandwidth);
   speed cap u_cap = 0.9 U_top; ψ̇d clip r_max = 0.8 r_top; ψ̈d clip a_max = τr_max/(2 m33).
5. **PID**: the same bandwidths by pole placement (ω_u = k1/2, ω_ψ = 2·(k2/4): its heading loop is the whole
   inner loop; on a non-minimum-phase hull ω_u = k1, since its along-track loop is held at the slow course bandwidth
   and a surge lag becomes along-track error), and half the measured-sideslip share c on a non-minimum-phase hull;
   with ĉ on, no ALOS (its heading integral and ĉ already integrate the course error; a third integrator made the
   calm line oscillate).
6. **AISMC-NDO additions**: observer bandwidths L_u = min(10 k1, 0.25/dt), L_r = min(3 k2, 0.25/dt);
   boundary layers φ1 = 0.02 U, φ2 = 0.02 r_top; nominal switching gains 1 % of the actuator authority per
   unit inertia (ρ1⁰ = 0.01 τu_max/m11, ρ2⁰ = 0.01 τr_max/m33) and caps 10× that; integral and adaptation
   rates in units of the loop bandwidths (λ⁰ = k/5, λ_max = k, γ chosen to reach λ_max in ≈ 10/k at the
   error clips e_u = 0.2U, e_r = 0.2 r_top).

Notes per preset are in docs/controllers.md (numbers printed by ``python -m controllers.defaults``).
:func:`reference_demand` says what a path asks of a hull (steady sideslip, forces; :func:`steady_turn`), so an
infeasible reference is named, not tuned against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from usv_gym.disturbances import design_sea_state
from usv_gym.paths.feasibility import course_zero, design_current, path_demand
from usv_gym.paths.feasibility import steady_turn as _steady_turn
from usv_gym.vessels import VesselParams, get_vessel

__all__ = [
    "HullLimits",
    "hull_limits",
    "design",
    "wave_filter_design",
    "pid_wave_bandwidths",
    "steady_turn",
    "reference_demand",
    "PAPER_VESSEL",
]

PAPER_VESSEL = "djp-monohull"
_DT = 0.05  # s, the control period the observer bandwidth cap assumes (the scenarios' default dt)


@dataclass(frozen=True)
class HullLimits:
    """What a hull can do (SI): the numbers every derived gain comes from."""

    U: float  # m/s, design (cruise) speed
    U_top: float  # m/s, steady speed at τu_max
    r_top: float  # rad/s, steady yaw rate at τr_max (v = 0)
    T_u: float  # s, surge time constant at U
    T_r: float  # s, yaw time constant m33/(−N_r)
    z_course: float  # rad/s, course zero (inf if minimum phase)


# Otter (a full-scale 2 m hull): its sea-state-2 waves (T_p = 7.5 s, ω_p = 0.84 rad/s) move it 0.014–0.027 L RMS at
# wave frequency along a perfectly tracked reference, mostly in surge, above L/32 until 208–234 s of every 234 s
# episode (usv_gym.wave_filter.floor_along_reference; docs/otter.md). The sway part, which no yaw moment cancels,
# settles below L/32 by 231 s on every episode; the surge part needs a thrust loop that rejects the wave band: the
# SMC/AISMC-NDO velocity loop u̇e = −k1 ue leaves |S(iω)| = ω/√(ω² + k1²) of a surge disturbance at ω, so
# |S(iω_p)| ≤ 1/3 asks k1 ≥ √8 ω_p (2.37 1/s; 2/T_u = 1.81 leaves 0.42), within the thrust authority
# τu_max/(m11·0.5U) = 2.92 1/s. The sea state it is designed against is the hull's design sea state
# (usv_gym.disturbances.design_sea_state: the coverage matrix's rough condition, one definition). PID gets the same
# |S(iω_p)| = 1/3 rule on both its loops plus the wave filter on its guidance (pid_wave_bandwidths,
# design(kind="pid"); docs/otter.md, "PID against the wave band"). Other hulls: no such term (CyberShip II's
# Froude-scaled waves move it < 2 mm).
WAVE_BAND_HULLS = frozenset({"otter"})  # hulls whose loops are set against their design sea state's wave band
WAVE_SURGE_GAIN = math.sqrt(8.0)  # k1 / ω_p for |S(iω_p)| = 1/3
WAVE_SENSITIVITY = 1.0 / 3.0  # |S(iω_p)|: the share of a wave-band disturbance a loop may leave (both rules)


def pid_wave_bandwidths(vessel: VesselParams | str, w_p: float) -> tuple[float, float]:
    """PID pole-placement bandwidths (ω_u, ω_ψ) [rad/s] whose loops leave |S(iω_p)| = WAVE_SENSITIVITY of a surge
    force / yaw moment at the wave peak ``w_p`` [rad/s] on the nominal model of ``vessel`` (controllers/pid.py).

    Surge, double pole at ω_u on 1/(m11 s + d11) with PI: S = s(m11 s + d11)/(m11 (s + ω_u)²), so
        |S(iω_p)| = S*  ⇔  ω_u² = ω_p √(ω_p² + (d11/m11)²)/S* − ω_p².
    Heading, triple pole at ω_ψ on 1/(s(m33 s + d33)) with PID: S = s²(m33 s + d33)/(m33 (s + ω_ψ)³), so
        |S(iω_p)| = S*  ⇔  (ω_p² + ω_ψ²)^{3/2} = ω_p² √(ω_p² + (d33/m33)²)/S*
    (Kd_ψ = 3ω_ψ m33 − d33 > 0 assumed: ω_ψ > d33/(3 m33)). Otter, sea state 2 (ω_p = 0.838 rad/s): 1.55 / 1.12 rad/s
    against 0.91 / 1.0 from the hull's time constants, which leave 0.68 / 0.41 of the wave surge / yaw moment."""
    v = get_vessel(vessel)
    m11, _, m33, d11, _, d33 = v.nominal_diagonal()
    w2 = w_p * w_p
    wu = math.sqrt(w_p * math.hypot(w_p, d11 / m11) / WAVE_SENSITIVITY - w2)
    wpsi = math.sqrt((w2 * math.hypot(w_p, d33 / m33) / WAVE_SENSITIVITY) ** (2.0 / 3.0) - w2)
    return wu, wpsi


def _peak_frequency(v: VesselParams, sea_state: int) -> float:
    """ω_p = 2π/T_p [rad/s] of ``sea_state`` for hull ``v`` (Froude-scaled by the hull's scale, as the env does)."""
    from usv_gym.disturbances import SeaState

    return 2.0 * math.pi / SeaState(int(sea_state)).parts(v, 0.0)[0].tp


def hull_limits(vessel: VesselParams | str) -> HullLimits:
    """The limits of :func:`design` step 1–2 for ``vessel``."""
    v = get_vessel(vessel)
    m11, m22, m33, d11, d22, d33 = v.nominal_diagonal()
    U = v.u_design
    U_top = v.steady_speed(v.tau_max[0])
    # yaw row with v = 0: τr = −(N_r + N_rr |r|) r  →  N_rr r² + N_r r + τr = 0 (both ≤ 0)
    a, b = -v.N_rr, -v.N_r
    tr = v.tau_max[1]
    r_top = tr / b if a == 0.0 else (-b + math.sqrt(b * b + 4.0 * a * tr)) / (2.0 * a)
    dXdu = -v.X_u - 2.0 * v.X_uu * U - 3.0 * v.X_uuu * U * U
    T_u = m11 / dXdu
    T_r = m33 / d33
    return HullLimits(U=U, U_top=U_top, r_top=r_top, T_u=T_u, T_r=T_r, z_course=course_zero(v, U))


def steady_turn(vessel: VesselParams | str, U: float, r: float) -> tuple[float, float, float]:
    """The steady turn of ``vessel`` at ground speed U [m/s] and yaw rate r [rad/s] in calm water: (sideslip β [rad],
    τu [N], τr [N·m]) (:func:`usv_gym.paths.feasibility.steady_turn`, the one solver)."""
    return _steady_turn(vessel, U, r)


def reference_demand(vessel: VesselParams | str, path, horizon: float, n: int = 400, seed: int = 0) -> dict:
    """What a reference path asks of ``vessel``: the steady turn at each of ``n`` times in [0, ``horizon``] s
    (:func:`usv_gym.paths.feasibility.path_demand`: extremes and ``feasible``). ``path`` is a preset name (scaled
    to the vessel as the env scales it, ``"random"`` drawn with ``seed``) or a packed path vector."""
    from usv_gym.paths import make_path

    v = get_vessel(vessel)
    if isinstance(path, str):
        pp = make_path(path, v).sample(np.random.default_rng(seed), v)
    else:
        pp = np.asarray(path, dtype=float)
    return path_demand(v, pp, horizon, n)


def design(vessel: VesselParams | str, kind: str = "model") -> dict[str, float | str]:
    """Every gain :func:`controllers.base.Controller.default_gains` may set, derived from ``vessel``'s model
    (steps 3–6 of the module docstring). Each gain class keeps the names it has. ``kind="pid"``: the PID
    variant (no model in the inner loop, so its heading loop is the slow one: ω_ψ = 2kψ, half the measured
    sideslip share c)."""
    if kind not in ("model", "pid"):
        raise ValueError(f"kind must be 'model' or 'pid', got {kind!r}")
    v = get_vessel(vessel)
    lim = hull_limits(v)
    m11, _, m33, _, _, _ = v.nominal_diagonal()
    tu_max, tr_max = v.tau_max
    U, L = lim.U, v.length
    k2 = min(2.0 / lim.T_r, 2.0 * tr_max / (m33 * lim.r_top))
    k1_hull = min(2.0 / lim.T_u, tu_max / (m11 * 0.5 * U))
    k1 = k1_hull
    if v.name in WAVE_BAND_HULLS:  # Otter: the SMC/AISMC surge loop also rejects the wave surge (see above)
        k1 = min(max(k1, WAVE_SURGE_GAIN * _peak_frequency(v, design_sea_state(v))), tu_max / (m11 * 0.5 * U))
    k_psi = k2 / 4.0
    w_chi = min(k_psi / 3.0, 0.7 * lim.z_course)
    delta = max(U / w_chi, 2.0 * L)
    t_chi = delta / U  # s, course time constant
    u_close = min(0.5 * (lim.U_top - U), 0.5 * U)
    # measured-sideslip share: ψd = χd − c·β_meas closes v → ψd → r → v with loop gain c·K_β/τ_v; c < τ_v/K_β
    # keeps the sway pole in the left half plane (K_β/τ_v = (M11 U − Y_r)/(m22 U), step 2)
    M11 = float(v.M[0, 0])
    kb_tv = (M11 * U - v.Y_r) / (v.nominal_diagonal()[1] * U)
    nmp = kb_tv > 1.0  # the full measured-sideslip loop would be unstable (CyberShip II)
    beta_fb = 0.66 / kb_tv if nmp else 1.0
    if kind == "pid" and nmp:  # the PID heading loop is slower: half the measured share
        beta_fb *= 0.5
    # K_β/τ_v grows as the speed falls (1.48 at 0.3 m/s, 2.1 at 0.15 m/s on CyberShip II), so the guidance schedules
    # c on the reference's speed and turn to hold the design's loop gain c K_β/τ_v, capped at the design-speed c
    beta_fb_loop = beta_fb * kb_tv if nmp else 0.0
    # earth-frame drift estimate (guidance_los_row): needed where the measured sideslip is only partly fed back
    # (c < 1); with c = 1 the measured ground sideslip already holds the current's crab angle. The e/s loop
    # ė = −(U/Δ) e + c̃, ĉ̇ = γ_c e is s² + (U/Δ) s + γ_c: γ_c = (U/Δ)²/8 gives damping ratio √2.
    gamma_c = (U / delta) ** 2 / 8.0 if beta_fb < 1.0 else 0.0
    # ALOS rate. PID with ĉ: off; its heading integral and ĉ already integrate the course error, and a third
    # integrator made CyberShip II's calm line oscillate at ≈ z (period ≈ 120 s, ±0.09 L; docs/controllers.md)
    gamma_beta = 0.0 if kind == "pid" and gamma_c > 0.0 else 1.0 / (5.0 * t_chi * delta)
    g = {
        # guidance
        "guidance": "los",
        "beta_comp": True,
        "beta_max": 0.5,
        "beta_fb": beta_fb,
        "beta_fb_loop": beta_fb_loop,
        "delta": delta,
        "gamma_beta": gamma_beta,  # β̂̇ ≈ γ e: e = Δ would move β̂ by 1 rad in 5 t_χ
        "u_close": u_close,
        "delta_s": max(u_close / w_chi, 0.5 * L),  # along-track loop at the course bandwidth
        "u_cap": 0.9 * lim.U_top,
        "gamma_c": gamma_c,
        "c_max": 0.5 * U,
        # ĉ integrates only the error its design sea state's current (mean + 2σ, usv_gym.paths.feasibility.
        # design_current) leaves through the cross-track loop, V Δ/U_d (CyberShip II: 0.87 m on a straight leg, 0.47 m
        # in a 10 L turn, against Δ/4 = 1.95 / 0.63 m): the approach inside Δ/4 wound ĉ up to 0.0057 m/s in calm
        # water (PID, waypoints, seed 1), which decayed over ≈ 700 s (docs/controllers.md, "Round 5")
        # (math.inf = Δ/4 alone: no drift estimate, or a design sea state without current)
        "c_gate": design_current(v) if gamma_c > 0.0 and design_current(v) > 0.0 else math.inf,
        # lookahead scheduled on the course zero of the path's turn (non-minimum-phase hulls only; Δ above is
        # the straight-leg value, the largest): ω_χ = min(kψ/3, 0.7 z(v_ss)), Δ ≥ 2L
        "z_frac": 0.7 if nmp else 0.0,
        # the ALOS rate follows the scheduled Δ, γ (Δ/Δ_eff)^1.5, between holding the ALOS loop's slow root (exponent 1)
        # and its damping (2): with γ fixed its slow root in a turn at Δ_min is ≈ 400 s, and β̂ could not hold the
        # mean wave drift's sideslip on the random path in sea state 3 (0.22 L; docs/controllers.md, "Round 6")
        "gamma_beta_sched": 1.5 if nmp else 0.0,
        "w_psi": k_psi / 3.0,
        "delta_min": 2.0 * L,
        "beta_rate_ff": 1.0,  # ψ̇d includes the rate of the model sideslip feedforward (no effect where c = 1)
        # preview of the sideslip feedforward over half the zero's time constant (0 on a minimum-phase hull): the path
        # ahead where the closed loop binds it (stable inversion of the sway's zero dynamics), else extrapolated
        "t_preview": 0.5 / lim.z_course if nmp else 0.0,
        "path_preview": nmp,
        # the same rule at the path's present speed, τ_p = 0.5/z(U_p): z falls faster than U (CyberShip II 0.055 rad/s
        # at 0.3 m/s, 0.022 at 0.15 m/s), so a slow path needs a longer preview (t_preview stays the unbound fallback's)
        "t_preview_z": 0.5 if nmp else 0.0,
        # the preview as the stable inversion of the nominal nonlinear sway row (guidance.sway_inversion_row): the
        # bounded sideslip that holds the path's course, integrated backward over 6/z from the steady turn ahead (it
        # replaces β_ss at the averaged yaw rate, whose τ_p = 0.5/z was a compromise between the slow zero at a
        # reversal of curvature and the fast one in a turn; docs/controllers.md, "Round 5")
        "preview_inversion": nmp,
        "U_min": 0.05 * U,
        "r_max": 0.8 * lim.r_top,
        "T_d": max(1.0, 0.5 * lim.T_r),
        "a_max": tr_max / (2.0 * m33),
        # shared heading loop and SMC inner loops
        # heading gain of SMC/AISMC-NDO. On a non-minimum-phase hull the course loop is held below z ≪ kψ/3 and
        # the hull is steered mostly by feedforward (χ̇_p, β_ff and its rate), so the heading must follow ψd with
        # little lag: kψ = k2/2 (lag ψ̇d/kψ halved; measured on CyberShip II, docs/controllers.md)
        "k_psi": 2.0 * k_psi if nmp else k_psi,
        "r_sat": 0.5 * lim.r_top,
        "k1": k1,
        "k2": k2,
        "phi1": 0.02 * U,
        "phi2": 0.02 * lim.r_top,
        # PID
        # surge: a double pole at k1/2 (the hull's 2/T_u rule; the Otter's PID is raised against the wave band
        # below); on a non-minimum-phase hull at k1, SMC's surge pole. There the along-track loop runs at the course
        # bandwidth ω_χ ≤ 0.7z (Δ_s = U_a/ω_χ), so a surge lag δu leaves s ≈ δu/ω_χ of along-track error (CyberShip
        # II's sine, PID at k1/2: 0.053 L along-track of 0.056 L; docs/controllers.md)
        "omega_u": k1_hull if kind == "pid" and nmp else 0.5 * k1_hull,
        "omega_psi": 2.0 * k_psi if kind == "pid" else k_psi,
    }
    if kind == "pid" and v.name in WAVE_BAND_HULLS:
        # Otter: PID has no observer, so its loops and its guidance meet the wave band directly. Both loops leave at
        # most 1/3 of the wave-peak disturbance (the SMC surge rule above, pid_wave_bandwidths; ω_u capped at the
        # thrust authority Kp_u·0.5U ≤ τu_max), and the guidance sees the causal wave filter (wave_filter_design:
        # guidance only). Each alone passes no more rough cells; together line and circle (docs/otter.md, "PID against
        # the wave band").
        wu, wpsi = pid_wave_bandwidths(v, _peak_frequency(v, design_sea_state(v)))
        wu_cap = (tu_max / (0.5 * U) + v.nominal_diagonal()[3]) / (2.0 * m11)
        g["omega_u"] = max(g["omega_u"], min(wu, wu_cap))
        g["omega_psi"] = max(g["omega_psi"], wpsi)
        g.update(wave_filter_design(v, design_sea_state(v)))
    rho1 = 0.01 * tu_max / m11
    rho2 = 0.01 * tr_max / m33
    e_u, e_r = 0.2 * U, 0.2 * lim.r_top
    lmax = 0.25 / _DT
    g_aismc = {
        "rho1": rho1,
        "rho2": rho2,
        "rho1_max": 10.0 * rho1,
        "rho2_max": 10.0 * rho2,
        "gamma_rho1": 0.2 * k1,
        "gamma_rho2": 0.2 * k2,
        "sigma_rho1": 0.04 * k1,
        "sigma_rho2": 0.04 * k2,
        "lam1": k1 / 5.0,  # also SMC's fixed integral-surface gain λ1 (step 3)
        "lam1_max": k1,
        "gamma_lam1": k1 * k1 / (10.0 * e_u * e_u),
        "e_u": e_u,
        "lam2": k2 / 5.0,  # also SMC's λ2
        "lam2_max": k2,
        "gamma_lam2": k2 * k2 / (10.0 * e_r * e_r),
        "e_r": e_r,
        "sigma_lam": 0.2 * min(k1, k2),
        "L_u": min(10.0 * k1, lmax),
        "L_r": min(3.0 * k2, lmax),
        "L_v": min(3.0 * k2, lmax),
    }
    g.update(g_aismc)
    return g


# The guidance's feedback through a causal wave filter (controllers.observers.wave_filter_row): designed for the Otter,
# measured, and applied by default to the Otter's PID only (docs/otter.md, "A causal wave filter", "PID against the
# wave band"). The Otter is a full-scale 2 m hull, so
# its sea-state-2 waves (T_p = 7.5 s, ω_p = 0.84 rad/s) sit between its course loop (ω_χ = U/Δ = 0.17 rad/s) and its
# yaw loops (k2 = 2 rad/s): only the outer loop can be kept from answering the first-order wave motion; the inner loops
# are faster than it and keep the raw measurement (filtering ψ and r there costs phase inside the loop and breaks it:
# 0.05–0.14 L on every rough Otter path). With the guidance filtered the rough circle passes for PID and AISMC-NDO,
# but the rough waypoints (AISMC-NDO) and random path (PID) then end above L/32 on one seed: 21 of 30 either way.
# With PID's loops at |S(iω_p)| = 1/3 (pid_wave_bandwidths) the filter on PID's guidance passes the rough line and
# circle and loses nothing (66 of 90 cells, 64 without): the Otter's PID default.
WAVE_NOTCH_DEPTH = 0.1  # ζ_z (ζ_z/ζ_p ≈ 0.2 at ω_n: −14 dB; Fossen 2021 §13.4.1 takes ζ_z ≈ 0.1)
WAVE_PHASE_AT_COURSE = math.radians(10.0)  # rad, the notch's phase lag allowed at the course bandwidth


def wave_filter_design(vessel: VesselParams | str, sea_state: int) -> dict[str, float | bool]:
    """Wave-filter gains for ``vessel`` (pass them to :func:`controllers.make` as overrides): the notch at the peak
    frequency ω_p of ``sea_state`` (the Otter's rough sea state in the coverage matrix is 2), ζ_z = WAVE_NOTCH_DEPTH,
    and the widest notch whose phase lag at the course bandwidth ω_χ = U/Δ of :func:`design`, ≈ 2(ζ_p − ζ_z) ω_χ/ω_n
    for ω_χ ≪ ω_n, is WAVE_PHASE_AT_COURSE: ζ_p = ζ_z + φ ω_n/(2 ω_χ), at most 1 (Otter: ω_n = 0.838 rad/s,
    ω_χ = 0.167 rad/s, ζ_p = 0.54). Only the guidance sees the filtered state; the inner loops keep the raw one."""
    v = get_vessel(vessel)
    if v.name == PAPER_VESSEL:
        raise ValueError("wave_filter_design: the paper's vessel keeps the paper's controllers (no wave filter)")
    if isinstance(sea_state, bool) or not isinstance(sea_state, (int, np.integer)) or not 1 <= sea_state <= 6:
        raise ValueError(f"sea_state must be an integer in [1, 6] (a sea state with waves), got {sea_state!r}")
    w_n = _peak_frequency(v, sea_state)
    w_chi = v.u_design / float(design(v)["delta"])  # rad/s, the course loop's bandwidth U/Δ
    return {
        "wave_w": w_n,
        "wave_zeta": WAVE_NOTCH_DEPTH,
        "wave_zeta_p": min(WAVE_NOTCH_DEPTH + WAVE_PHASE_AT_COURSE * w_n / (2.0 * w_chi), 1.0),
        "wave_guidance": True,
        "wave_heading": False,
        "wave_surge": False,
    }


if __name__ == "__main__":  # pragma: no cover - a printout for docs/controllers.md
    from usv_gym.vessels import VESSELS

    for name in sorted(set(VESSELS) - {"paper"}):
        print(name, hull_limits(name))
        for k, val in design(name).items():
            print(f"    {k} = {val:.4g}" if isinstance(val, float) else f"    {k} = {val}")
