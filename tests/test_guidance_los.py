"""LOS guidance on hulls steered by yaw moment alone: drift estimate, scheduled lookahead, feasibility, wave floor.

Expected values come from closed forms (linear sway row, mass–damper response) or from the plant model through an
independent solver, not from the code under test.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import controllers
from controllers.defaults import design, hull_limits, reference_demand, steady_turn
from controllers.guidance import (
    CS_BINV,
    CS_CX,
    CS_CY,
    CS_PREVOK,
    CS_RPREV,
    NCSG,
    NPG,
    GuidanceGains,
    _heun_back,
    guidance_los_row,
    guidance_preview_row,
    pack_guidance,
    scheduled_lookahead,
    steady_sway,
    straight_leg_zero,
    sway_inversion_rate,
    sway_inversion_row,
)
from usv_gym import coverage
from usv_gym._numba import python_body
from usv_gym.disturbances import Current
from usv_gym.evaluation.runner import run_scenario
from usv_gym.forces import coriolis_force, damping_force
from usv_gym.paths import Circle, Line, Sine, feasible_sine, make_path, path_scale
from usv_gym.paths.feasibility import design_current
from usv_gym.rollout import rollout
from usv_gym.scenarios import make_scenario
from usv_gym.vector_env import USVPathTrackingVectorEnv
from usv_gym.vessels import get_vessel


def _circle_in_current(gamma_c: float, gamma_beta_sched: float | None = None):
    """SMC (default gains but γ_c, and the ALOS rate's schedule if given) on CyberShip II's circle preset in a steady
    0.03 m/s current toward +y (no fluctuation), from a start on the circle. Returns ĉ at the end and the mean
    |cross-track error| [m] over the second half of 784 s (1.8 laps)."""
    cur = Current(speed=0.03, direction=math.pi / 2, speed_std=0.0, direction_std=0.0)
    kw = coverage.cell_scenario("cybership2", "circle", "calm")
    kw.update(disturbance=cur, initial_state=(0.0, -12.55 / 0.0392, 0.0, 0.0, 0.0, 0.0), horizon=600.0)
    env = USVPathTrackingVectorEnv(1, autoreset_mode="Disabled", **kw)
    ves = env.vessel
    over = {} if gamma_beta_sched is None else {"gamma_beta_sched": gamma_beta_sched}
    ctl = controllers.make("smc", ves, gamma_c=gamma_c, **over)
    ctl.reset(1)
    _, info = env.reset(seed=[0])
    tmax = np.asarray(ves.tau_max)
    xte = []
    for k in range(env.sim.n_steps):
        a = ctl(info["measurement"], info["reference"], env.dt) / tmax
        _, _, term, _, info = env.step(a)
        assert not term[0]
        if k * env.dt > 0.5 * env.scenario.horizon_s:
            xte.append(abs(info["cross_track_error"][0]))
    env.close()
    return np.array([ctl.cs[0, CS_CX], ctl.cs[0, CS_CY]]), float(np.mean(xte))


def test_drift_estimate_follows_a_current_that_turns_in_the_body_frame():
    # on a circle a fixed current turns with the course: ALOS's constant β̂ cannot hold it, the earth-frame ĉ can.
    # With β̂ at its straight-leg rate (gamma_beta_sched = 0); the default's faster β̂ in the turn takes a share of the
    # current itself (ĉ then points ≈ 45° off), and the two together leave less cross-track error than ĉ alone did
    c_hat, xte_on = _circle_in_current(design("cybership2")["gamma_c"], gamma_beta_sched=0.0)
    _, xte_off = _circle_in_current(0.0, gamma_beta_sched=0.0)
    assert xte_on < 0.7 * xte_off
    _, xte_default = _circle_in_current(design("cybership2")["gamma_c"])
    assert xte_default < xte_on
    # ĉ points along the current (+y) within 30° and has a good part of its speed
    assert abs(math.atan2(c_hat[1], c_hat[0]) - math.pi / 2) < math.radians(30.0)
    assert 0.3 * 0.03 < float(np.hypot(*c_hat)) < 1.5 * 0.03


def test_design_turns_the_drift_estimate_on_only_where_sideslip_is_partly_fed_back():
    cs2, otter = design("cybership2"), design("otter")
    assert cs2["beta_fb"] < 1.0 and cs2["gamma_c"] > 0.0
    assert otter["beta_fb"] == 1.0 and otter["gamma_c"] == 0.0 and otter["z_frac"] == 0.0
    # ζ = √2 for s² + (U/Δ)s + γ_c
    U, d = hull_limits("cybership2").U, cs2["delta"]
    assert (U / d) / (2.0 * math.sqrt(cs2["gamma_c"])) == pytest.approx(math.sqrt(2.0))


def _packed(vessel, **over):
    v = get_vessel(vessel)
    g = GuidanceGains().replace(**{k: x for k, x in design(v).items() if k in GuidanceGains.__dataclass_fields__})
    return v, g.replace(**over), pack_guidance(g.replace(**over), v, 60)[None, :]


def test_scheduled_lookahead_on_a_straight_leg_is_the_linear_course_zero():
    v, g, p = _packed("cybership2")
    U = v.u_design
    z = hull_limits(v).z_course  # d22 U / (M11 U − Y_r − m22 U) of the linear sway row
    expected = min(max(U / min(g.w_psi, g.z_frac * z), g.delta_min), g.delta)
    assert scheduled_lookahead(p, 0, U, 0.0) == pytest.approx(expected, rel=1e-9)


def test_scheduled_lookahead_shortens_in_a_turn_where_quadratic_sway_damping_acts():
    v, g, p = _packed("cybership2")
    U, R = 0.18, 10.0 * v.length  # the circle preset
    r = U / R
    # steady sway of the controller's sway row, solved independently: M11 U r − Y(v, r) = 0 with v < 0
    M11 = float(v.M[0, 0])
    # Y = (Y_v + Y_|v|v |v| + Y_|r|v |r|) v + (Y_r + Y_|v|r |v| + Y_|r|r |r|) r, for v < 0: |v| = −v
    coeffs = [-v.Y_vv, v.Y_v + v.Y_rv * r - v.Y_vr * r, v.Y_r * r + v.Y_rr * r * r - M11 * U * r]
    roots = np.roots(coeffs)
    vs = float(min(x.real for x in roots if abs(x.imag) < 1e-12 and x.real < 0.0))
    d22 = -(v.Y_v - 2.0 * v.Y_vv * vs + v.Y_rv * r)
    yr = v.Y_r - v.Y_vr * vs + 2.0 * v.Y_rr * r
    z = d22 * U / (M11 * U - yr - float(v.M[1, 1]) * U)
    expected = min(max(U / min(g.w_psi, g.z_frac * z), g.delta_min), g.delta)
    got = scheduled_lookahead(p, 0, U, r)
    assert got == pytest.approx(expected, rel=1e-6)
    assert got < 0.6 * scheduled_lookahead(p, 0, U, 0.0)


def test_steady_turn_matches_the_linear_diagonal_closed_form():
    v = get_vessel("paper")  # linear damping, diagonal M, Y_r = N_v = 0
    m11, m22, _, d11, d22, _ = v.nominal_diagonal()
    U, r = 8.0, 0.02
    beta, tu, _ = steady_turn(v, U, r)
    # sway row m11 u r + d22 v = 0 → tan β = −m11 r / d22; surge row −m22 v r + d11 u = τu
    assert math.tan(beta) == pytest.approx(-m11 * r / d22, rel=1e-9)
    u, vv = U * math.cos(beta), U * math.sin(beta)
    assert tu == pytest.approx(-m22 * vv * r + d11 * u, rel=1e-9)
    with pytest.raises(ValueError, match="U must be > 0"):
        steady_turn(v, 0.0, r)


def test_raw_scaled_paper_sine_has_no_steady_turn_on_cybership2():
    # the paper's sine scaled by length and speed alone (0.35 L crest radius at 0.03 m/s): no sideslip below 90°
    # balances CyberShip II's sway row, so the preset cannot be that sine
    raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(get_vessel("cybership2")))
    sine = reference_demand("cybership2", raw.sample(), horizon=392.0, n=120)
    assert not sine["feasible"] and sine["beta_max"] == pytest.approx(0.5 * math.pi)
    circle = reference_demand("cybership2", "circle", horizon=392.0, n=40)
    assert circle["feasible"] and circle["beta_max"] < math.radians(25.0)


@pytest.mark.parametrize("vessel", coverage.VESSELS)
def test_the_paper_sine_preset_is_feasible_on_every_vessel(vessel):
    v = get_vessel(vessel)
    raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(v))
    sine = make_path("paper-sine", v)
    w = raw.y_terms[0][1]
    assert sine.y_terms[0][1] == w  # the period (the scenario's time scale) is kept
    d = reference_demand(v, "paper-sine", horizon=4.0 * math.pi / w, n=1001)  # two periods, finer than the design
    assert d["feasible"] and d["U_max"] <= v.u_design * (1.0 + 1e-9)
    # the course zero of the linear sway row (closed form) at the sine's slowest point is at least twice its frequency
    _, m22, _, _, d22, _ = v.nominal_diagonal()
    U = sine.vx
    den = float(v.M[0, 0]) * U - v.Y_r - m22 * U
    assert den <= 0.0 or d22 * U / den >= 2.0 * w * (1.0 - 1e-6)


def _course_zero_closed_form(v, U):
    """The linear sway row's heading→course zero z = d22 U/(M11 U − Y_r − m22 U) (∞ where minimum phase)."""
    _, m22, _, _, d22, _ = v.nominal_diagonal()
    den = float(v.M[0, 0]) * U - v.Y_r - m22 * U
    return d22 * U / den if den > 0.0 else math.inf


def _yaw_rate_bandwidth(pp, t_end):
    """(mean frequency of r_p = (ẋÿ − ẏẍ)/U² over [0, t_end], mean speed), from the reference on a fine grid: an
    independent evaluation (5 × finer than the library's, ṙ_p by its own differences)."""
    from usv_gym.paths import reference_batch

    t = np.linspace(0.0, t_end, 10001)
    ref = reference_batch(pp, t)
    U = np.hypot(ref[:, 2], ref[:, 3])
    r = (ref[:, 2] * ref[:, 5] - ref[:, 3] * ref[:, 4]) / U**2
    rd = np.diff(r) / np.diff(t)
    return math.sqrt(np.mean(rd**2) / np.var(r)), float(U.mean())


def _span(pp):
    from usv_gym.paths._kernel import PP_BREAKS, PP_NSEG

    return float(pp[PP_BREAKS + int(pp[PP_NSEG])])


@pytest.mark.parametrize("vessel", ["cybership2", "otter", "paper"])
def test_waypoint_and_random_presets_turn_below_half_the_course_zero(vessel):
    # the paper sine's bound (course bandwidth below z/2, Skogestad & Postlethwaite §5.6) for paths whose curvature
    # changes irregularly: the yaw rate's mean frequency at most z/2 at the path's mean speed. Scaled by length and
    # speed alone, CyberShip II's waypoints asked 2.3 × that and its random paths 3.2–3.7 × (seeds 0–2).
    from usv_gym.paths import RandomPath, WaypointSpline

    v = get_vessel(vessel)
    pps = [make_path("waypoints", v).sample()] + [
        make_path("random", v).sample(np.random.default_rng(s), v) for s in range(3)
    ]
    for pp in pps:
        w, U = _yaw_rate_bandwidth(pp, _span(pp))
        assert w <= 0.5 * _course_zero_closed_form(v, U) * 1.01
    pts = np.array([(0, 0), (10, 0), (20, 5), (20, 15), (10, 20), (0, 15), (5, 5), (15, 0)], dtype=float)
    raw = WaypointSpline(tuple(map(tuple, pts * v.length)), speed=0.6 * v.u_design)
    raw_random = RandomPath(hull_feasible=False).sample(np.random.default_rng(0), v)
    if math.isinf(_course_zero_closed_form(v, v.u_design)):  # minimum phase: the presets as they were, bit for bit
        assert make_path("waypoints", v) == raw
        assert np.array_equal(pps[1], raw_random)
    else:  # enlarged about the start, the same waypoints' shape and speed
        wp = np.array(make_path("waypoints", v).waypoints)
        lam = wp[1, 0] / (10.0 * v.length)
        assert lam > 2.0 and np.allclose(wp, pts * v.length * lam, rtol=1e-12, atol=1e-12)
        w_raw, U_raw = _yaw_rate_bandwidth(raw.sample(), _span(raw.sample()))
        assert w_raw > 0.5 * _course_zero_closed_form(v, U_raw)  # the old preset broke the bound


def test_yaw_rate_frequency_closed_forms():
    from usv_gym.paths.feasibility import bandwidth_stretch, yaw_rate_frequency

    # a sine of small slope: r_p = −(Aω²/U) sin ωt, whose mean frequency is ω; a circle turns at a constant rate
    w, U = yaw_rate_frequency(Sine(1.0, 0.1, 0.05).sample(), 2.0 * math.pi / 0.05 * 4)
    assert w == pytest.approx(0.05, rel=1e-3) and U == pytest.approx(1.0, rel=1e-5)
    assert yaw_rate_frequency(Circle(radius=5.0, speed=0.2).sample(), 300.0)[0] == 0.0
    assert bandwidth_stretch("paper", Sine(1.0, 100.0, 0.5).sample(), 100.0) == 1.0  # minimum phase: never
    with pytest.raises(ValueError, match="t_end"):
        yaw_rate_frequency(Circle().sample(), 0.0)


def test_preview_time_follows_the_course_zero_at_the_path_speed():
    # τ_p = 0.5/z(U_p): on a slow sine the preview is the weighted future yaw rate with that τ (quadrature, as in
    # test_path_preview_sees_a_turn_before_it_arrives), with z from the closed form at the sine's speed there
    from scipy.integrate import quad

    v = get_vessel("cybership2")
    U, A, w, dt = 0.15, 3.0, 0.01, 0.05
    k = int(round(2.0 * math.pi / w / dt))
    t0 = k * dt
    pp = Sine(U, A, w).sample()[None, :]
    g = GuidanceGains(guidance="los", path_preview=True, t_preview=9.1, t_preview_z=0.5)
    cs = np.zeros((1, NCSG))
    guidance_preview_row(pp, np.array([k]), dt, pack_guidance(g, v, NPG)[None, :], cs, 0)
    Up = math.hypot(U, A * w)  # the path's speed at the inflection
    tau = 0.5 / _course_zero_closed_form(v, Up)
    assert tau > 2.0 * 9.1  # the design speed's 9.1 s would be far too short here

    def r_p(t):
        yd, ydd = A * w * math.cos(w * t), -A * w * w * math.sin(w * t)
        return U * ydd / (U * U + yd * yd)

    num = quad(lambda s: math.exp(-s / tau) * r_p(t0 + s), 0.0, 4.0 * tau)[0]
    den = quad(lambda s: math.exp(-s / tau), 0.0, 4.0 * tau)[0]
    assert cs[0, CS_RPREV] == pytest.approx(num / den, rel=5e-3)


def test_preview_at_the_path_speed_cuts_the_random_path_error_on_cybership2():
    # the random paths run at 0.5–1 × the design speed, where z is 0.4–1 × its design value: the design speed's
    # τ_p = 0.5/z(U) previews too little of the turn ahead on the slow ones (worst of three seeds)
    # (the averaged-yaw-rate preview, the fallback of the stable inversion: preview_inversion off in both runs)
    seeds = [0, 1, 2]
    avg = {"preview_inversion": False}
    on = coverage.run_group("cybership2", "random", "calm", ["smc"], seeds, gains={"smc": avg})
    off = coverage.run_group("cybership2", "random", "calm", ["smc"], seeds, gains={"smc": {**avg, "t_preview_z": 0.0}})
    assert max(r["rmse_ss_L"] for r in on) < 0.75 * max(r["rmse_ss_L"] for r in off)
    assert design("cybership2")["t_preview_z"] == 0.5 and design("otter")["t_preview_z"] == 0.0


def test_the_paper_sine_is_unchanged_where_it_is_feasible():
    paper = get_vessel("paper")
    assert make_path("paper-sine", paper) == Sine(1.0, 100.0, 0.03)  # bit for bit: results/paper is reproduced
    cs2 = make_path("paper-sine", get_vessel("cybership2"))
    raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(get_vessel("cybership2")))
    assert cs2.vx > 5.0 * raw.vx and cs2.y_terms[0][0] > raw.y_terms[0][0]  # faster, and the amplitude follows
    with pytest.raises(ValueError, match="omega > 0"):
        feasible_sine(paper, 1.0, 100.0, 0.0)


def test_wave_frequency_motion_is_the_mass_damper_response_above_the_cut():
    dt, m, d = 0.05, 80.0, 20.0
    t = np.arange(4000) * dt  # 200 s: whole periods of both components below
    w = 2.0 * math.pi * 25 / (4000 * dt)  # on the FFT grid
    w_low = 2.0 * math.pi * 2 / (4000 * dt)
    f = 10.0 * np.sin(w * t) + 50.0 * np.sin(w_low * t)
    x = coverage.wave_frequency_motion(f, dt, m, d, w_cut=0.5 * w)
    amp = 10.0 / abs(-m * w * w + 1j * w * d)
    # a sinusoid of amplitude A has RMS A/√2 over whole periods; the low component is left out
    assert math.sqrt(2.0) * float(np.sqrt(np.mean(x * x))) == pytest.approx(amp, rel=1e-9)
    with pytest.raises(ValueError, match="force"):
        coverage.wave_frequency_motion([1.0, np.nan, 0.0, 1.0], dt, m, d, 0.1)


def test_otter_sea_state_2_wave_motion_is_the_froude_krylov_share_of_the_particle_motion():
    # beam seas (encounter frequency = wave frequency): Froude–Krylov alone drives the hull with ρ∇ = m times the
    # particle acceleration against the sway inertia m − Y_v̇, so its sway motion is at most m/(m − Y_v̇) of the
    # particle motion, whose RMS is H_s/4 at the surface (damping, spreading and the cut-off only reduce it)
    v = get_vessel("otter")
    fl = coverage.wave_motion_floor("otter", 2, 0.5 * math.pi, periods=150)
    bound = v.m11_rb / float(v.M[1, 1]) * fl["hs"] / 4.0
    assert 0.5 * bound < fl["sway_std"] <= bound
    # head or following seas: the surge motion, which the thrusters can counter, is above L/32 part of the time
    follow = coverage.wave_motion_floor("otter", 2, 0.0, periods=150)
    assert follow["surge_std"] > 5 * follow["sway_std"] and follow["p99"] > follow["L_over_32"]
    # CyberShip II in Froude-scaled sea state 3: the first-order motion is a few millimetres, far inside L/32
    cs2 = coverage.wave_motion_floor("cybership2", 3, 0.5 * math.pi, periods=150)
    assert cs2["p99"] < 0.25 * cs2["L_over_32"]


def test_measured_sideslip_share_above_the_sway_stability_bound_breaks_the_circle():
    # ψd = χd − c·atan(v/u) closes v → ψd → r → v with loop gain c·K_β/τ_v = c (M11 U − Y_r)/(m22 U): above 1 the
    # sway pole is unstable. On the circle preset (0.6 U = 0.18 m/s) c = 1.2/(K_β/τ_v) must fail, the default pass.
    v = get_vessel("cybership2")
    U = 0.6 * v.u_design
    kb_tv = (float(v.M[0, 0]) * U - v.Y_r) / (float(v.M[1, 1]) * U)
    assert design(v)["beta_fb"] * kb_tv < 1.0
    ok = coverage.run_group("cybership2", "circle", "calm", ["smc"], [0])[0]
    over = {"beta_fb": 1.2 / kb_tv, "beta_fb_loop": 0.0}  # a fixed share (no schedule) above the bound
    bad = coverage.run_group("cybership2", "circle", "calm", ["smc"], [0], gains={"smc": over})[0]
    assert coverage.passes(ok) and not coverage.passes(bad)
    assert bad["rmse_ss_L"] > 3.0 * ok["rmse_ss_L"]
    with pytest.raises(ValueError, match="not in controllers"):
        coverage.run_group("cybership2", "circle", "calm", ["smc"], [0], gains={"pid": {}})


def test_feedforward_preview_cuts_the_waypoint_error_on_cybership2():
    # the zero dynamics of a non-minimum-phase course response run unstable forward in time: the sideslip must
    # start to change before the curvature does. Preview by τ_p = 0.5/z (defaults) against none:
    tp = design("cybership2")["t_preview"]
    assert tp == pytest.approx(0.5 / hull_limits("cybership2").z_course) and design("otter")["t_preview"] == 0.0
    on = coverage.run_group("cybership2", "waypoints", "calm", ["smc"], [0])[0]
    none = {"t_preview": 0.0, "path_preview": False, "preview_inversion": False}  # (the inversion needs no τ_p)
    off = coverage.run_group("cybership2", "waypoints", "calm", ["smc"], [0], gains={"smc": none})[0]
    assert on["rmse_ss_L"] < 0.75 * off["rmse_ss_L"]


def test_path_preview_of_a_circle_is_its_yaw_rate_and_runs_only_where_switched_on():
    # constant curvature: the exponentially weighted future yaw rate is U/R exactly; a line previews 0
    v = get_vessel("cybership2")
    g = GuidanceGains(guidance="los", path_preview=True, t_preview=9.0)
    p = pack_guidance(g, v, NPG)[None, :]
    pp = np.stack([Circle(radius=12.0, speed=0.2).sample(), Line((0.0, 0.0), (0.3, 0.0)).sample()])
    p = np.repeat(p, 2, axis=0)
    cs = np.zeros((2, NCSG))
    guidance_preview_row(pp, np.array([37, 5]), 0.05, p, cs, 0)
    guidance_preview_row(pp, np.array([37, 5]), 0.05, p, cs, 1)
    assert cs[0, CS_RPREV] == pytest.approx(0.2 / 12.0, rel=1e-12) and cs[0, CS_PREVOK] == 1.0
    assert cs[1, CS_RPREV] == 0.0 and cs[1, CS_PREVOK] == 1.0
    off = np.zeros((1, NCSG))
    guidance_preview_row(
        pp, np.array([37]), 0.05, pack_guidance(g.replace(path_preview=False), v, NPG)[None, :], off, 0
    )
    assert off[0, CS_PREVOK] == 0.0


def test_path_preview_sees_a_turn_before_it_arrives():
    # at the sine's inflection (r_p = 0, turning right next) the preview is the weighted future yaw rate, computed
    # here independently by quadrature of the analytic r_p(t) = U κ(t) with the same weight e^{−s/τ} on [0, 4τ]
    from scipy.integrate import quad

    v = get_vessel("cybership2")
    U, A, w, tau, dt = 0.25, 3.0, 0.03, 9.0, 0.05
    k = int(round(2.0 * math.pi / w / dt))  # one period on: the inflection at ωt = 2π
    t0 = k * dt
    pp = Sine(U, A, w).sample()[None, :]
    p = pack_guidance(GuidanceGains(guidance="los", path_preview=True, t_preview=tau), v, NPG)[None, :]
    cs = np.zeros((1, NCSG))
    guidance_preview_row(pp, np.array([k]), dt, p, cs, 0)

    def r_p(t):  # ẋ = U, ẏ = Aω cos ωt, ÿ = −Aω² sin ωt
        yd, ydd = A * w * math.cos(w * t), -A * w * w * math.sin(w * t)
        return U * ydd / (U * U + yd * yd)

    num = quad(lambda s: math.exp(-s / tau) * r_p(t0 + s), 0.0, 4.0 * tau)[0]
    den = quad(lambda s: math.exp(-s / tau), 0.0, 4.0 * tau)[0]
    assert cs[0, CS_RPREV] < 0.0 and abs(r_p(t0)) < 0.01 * abs(cs[0, CS_RPREV])  # r_p ≈ 0 now, the turn ahead
    assert cs[0, CS_RPREV] == pytest.approx(num / den, rel=5e-3)  # 24-point midpoint rule


def test_path_preview_is_the_same_in_the_fused_loop_the_python_loop_and_rollout():
    # the one closed loop: the fused kernel reads the plant's step counters, the Python form the controller's own
    kw = coverage.cell_scenario("cybership2", "random", "calm")
    kw["horizon"] = 40.0
    sc = make_scenario(kw.pop("scenario"), **kw)
    make = {"smc": controllers.make, "wrapped": lambda nm, v: _Wrapped(controllers.make("smc", v))}
    fused = run_scenario(sc, ["smc"], [3], make=lambda nm, v: make["smc"](nm, v))
    python = run_scenario(sc, ["wrapped"], [3], make=lambda nm, v: make["wrapped"](nm, v))
    np.testing.assert_array_equal(fused.epos, python.epos)
    np.testing.assert_array_equal(fused.state, python.state)
    env = gym.make("USVPathTracking-v0", scenario=sc)
    tr = rollout(env, controllers.make("smc", sc.vessel_params), seed=3)
    np.testing.assert_allclose(tr.position_error[: fused.epos.shape[0]], fused.epos[:, 0], rtol=0, atol=1e-9)
    # and it is on: without the path the guidance extrapolates, and the run differs
    unbound = run_scenario(sc, ["nobind"], [3], make=lambda nm, v: _Wrapped(controllers.make("smc", v), bind=False))
    assert not np.array_equal(unbound.epos, fused.epos)


class _Wrapped:
    """A Python controller (not fused): a compiled controller called through plain Python."""

    def __init__(self, inner, bind=True):
        self.inner = inner
        if not bind:
            self.bind_path = None

    gains = property(lambda self: self.inner.gains)
    signals = property(lambda self: self.inner.signals)

    def reset(self, n=1):
        self.inner.reset(n)

    def bind_path(self, pp):
        self.inner.bind_path(pp)

    def __call__(self, meas, ref, dt):
        return self.inner(meas, ref, dt)

    def applied(self, tau):
        self.inner.applied(tau)


def test_path_preview_cuts_the_random_path_error_on_cybership2():
    # the path ahead (stable inversion of the sway's zero dynamics) against the extrapolation of the present yaw rate
    # (worst of three seeds: on the feasible random paths the extrapolation wins on seed 0, 0.023 against 0.027 L)
    on = coverage.run_group("cybership2", "random", "calm", ["smc"], [0, 1, 2])
    off = coverage.run_group(
        "cybership2",
        "random",
        "calm",
        ["smc"],
        [0, 1, 2],
        gains={"smc": {"path_preview": False, "preview_inversion": False}},
    )
    assert max(r["rmse_ss_L"] for r in on) < 0.8 * max(r["rmse_ss_L"] for r in off)
    assert design("cybership2")["path_preview"] and not design("otter")["path_preview"]


def test_sideslip_share_scheduled_on_speed_keeps_a_slow_sine_from_oscillating():
    # at 0.15 m/s (half the design speed) K_β/τ_v is 2.1: the design-speed share c = 0.45 gives a loop gain of 0.95
    # and the sway rings; scheduled, c K_β/τ_v stays at the design's 0.66
    v = get_vessel("cybership2")
    U, w = 0.15, 0.0229
    kb_tv = (float(v.M[0, 0]) * U - v.Y_r) / (float(v.M[1, 1]) * U)
    assert design(v)["beta_fb"] * kb_tv > 0.9
    slow = Sine(U, U * U / (w * w * 8.0 * v.length), w)  # crest radius 8 L
    on = coverage.run_group("cybership2", slow, "calm", ["smc"], [0])[0]
    off = coverage.run_group("cybership2", slow, "calm", ["smc"], [0], gains={"smc": {"beta_fb_loop": 0.0}})[0]
    assert on["rmse_ss_L"] < 0.7 * off["rmse_ss_L"]
    with pytest.raises(ValueError, match="beta_fb_loop"):
        GuidanceGains(beta_fb_loop=1.0)


def _inversion_gains(v):
    return pack_guidance(
        GuidanceGains(guidance="los", path_preview=True, t_preview=9.1, preview_inversion=True), v, NPG
    )


_SWAY_POINTS = [(0.25, 0.0, 0.004, 0.05), (0.3, 0.002, -0.01, -0.2), (0.15, -0.001, 0.0, 0.1), (0.2, 0.0, 0.02, -0.05)]


@pytest.mark.parametrize("U, Udot, r_p, beta", [*_SWAY_POINTS, (0.28, 0.0, -0.003, 0.0)])
def test_sway_inversion_rate_balances_the_plants_sway_row(U, Udot, r_p, beta):
    # the zero dynamics' rate: with ψ = χ_p − β and r = r_p − β̇ the plant's own sway row (usv_gym.forces: C(ν)ν and
    # D(ν)ν with every nonlinear term) holds with no sway force, M22 v̇ + [C(ν)ν + D(ν)ν]_2 = 0 (M23 ṙ neglected)
    v = get_vessel("cybership2")
    p = _inversion_gains(v)[None, :]
    bdot, r = sway_inversion_rate(p, 0, U, Udot, r_p, beta)
    assert r == pytest.approx(r_p - bdot, abs=1e-15)
    u, vv = U * math.cos(beta), U * math.sin(beta)
    vdot = Udot * math.sin(beta) + U * math.cos(beta) * bdot
    M = v.M
    sway = python_body(coriolis_force)(M[0, 0], M[1, 1], v.M23_sym, u, vv, r)[1]
    sway += python_body(damping_force)(*v._damping_coefficients(), u, vv, r)[1]
    assert M[1, 1] * vdot + sway == pytest.approx(0.0, abs=1e-12)


def test_sway_inversion_of_a_circle_is_its_steady_turn():
    # constant speed and curvature: the bounded solution of the zero dynamics is their fixed point, the steady turn
    # (usv_gym.paths.feasibility.steady_turn: brentq on the plant's full force model)
    v = get_vessel("cybership2")
    U, R = 0.18, 12.55
    pp = Circle(radius=R, speed=U).sample()[None, :]
    cs = np.zeros((1, NCSG))
    guidance_preview_row(pp, np.array([400]), 0.05, _inversion_gains(v)[None, :], cs, 0)
    beta_ss = steady_turn(v, U, U / R)[0]
    assert cs[0, CS_PREVOK] == 2.0
    assert cs[0, CS_BINV] == pytest.approx(beta_ss, rel=1e-6) and cs[0, CS_RPREV] == pytest.approx(U / R, rel=1e-6)


def test_backward_sweep_from_off_the_steady_turn_converges_to_it():
    # the backward sweep of the zero dynamics is contracting: started 0.3 rad off the circle's steady turn at t + T
    # (T = 6/z), it reaches the steady turn (brentq on the plant's full force model) by t
    v = get_vessel("cybership2")
    U, R = 0.18, 12.55
    pp = Circle(radius=R, speed=U).sample()[None, :]
    p = _inversion_gains(v)[None, :]
    z = straight_leg_zero(p, 0, U)
    T, t = 6.0 / z, 20.0
    beta_ss = steady_turn(v, U, U / R)[0]
    for b0 in (beta_ss + 0.3, beta_ss - 0.3):
        beta = b0
        for j in range(48, 0, -1):
            beta = _heun_back(pp, p, 0, t + (j - 1) * T / 48, T / 48, 1, beta, U, 0.0, U / R)[0]
        assert beta == pytest.approx(beta_ss, rel=1e-6)


def _sharp_sine(U=0.25, A=1.0, w=0.2):
    # x = U t, y = A sin ωt: ground speed S, Ṡ and course rate r_p = κ S (slope up to 0.8, |r_p| up to 0.16 rad/s)
    def speed_turn(t):
        vy, ay = A * w * math.cos(w * t), -A * w * w * math.sin(w * t)
        S = math.hypot(U, vy)
        return S, vy * ay / S, U * ay / (S * S)

    return Sine(U, A, w).sample()[None, :], speed_turn


@pytest.mark.parametrize("k", [2000, 2111, 2185, 2407, 2444, 2555])
def test_sway_inversion_on_a_sharp_sine_matches_a_fine_backward_integration(k):
    # the oracle: the same zero dynamics (the rate's balance of the plant's sway row is tested above) integrated
    # backward with LSODA at rtol 1e-11 from the same steady turn at t + 6/z. 48 fixed Heun steps of h = 2.9 s over
    # a sine of period 31 s missed it by up to 0.05 rad; split where the path turns within a step, ≤ 1e-3 rad
    from scipy.integrate import solve_ivp

    v = get_vessel("cybership2")
    p = _inversion_gains(v)[None, :]
    pp, speed_turn = _sharp_sine()
    dt = 0.05
    t0 = k * dt
    cs = np.zeros((1, NCSG))
    guidance_preview_row(pp, np.array([k]), dt, p, cs, 0)
    T = 6.0 / straight_leg_zero(p, 0, speed_turn(t0)[0])
    S1, _, r1 = speed_turn(t0 + T)
    b1 = math.atan2(steady_sway(p, 0, S1, r1), S1)
    rate = python_body(sway_inversion_rate)
    sol = solve_ivp(lambda t, b: [rate(p, 0, *speed_turn(t), b[0])[0]], (t0 + T, t0), [b1], rtol=1e-11, atol=1e-12,
                    method="LSODA")  # fmt: skip
    assert cs[0, CS_PREVOK] == 2.0
    assert abs(sol.y[0, -1]) > 0.04
    assert cs[0, CS_BINV] == pytest.approx(sol.y[0, -1], abs=1e-3)


@pytest.mark.parametrize("z", [1e-4, 1e-6])
def test_sway_inversion_with_a_tiny_zero_stays_bounded(z):
    # a horizon of 6/z with 48 steps of h·J ≫ 2 made backward Heun explode (β* = −1323 rad at z = 1e-4, 1.5e5 rad at
    # 1e-6): now the horizon is capped and the steps split on the local slope, so on the circle β* is its steady turn
    v = get_vessel("cybership2")
    U, R = 0.18, 12.55
    pp = Circle(radius=R, speed=U).sample()[None, :]
    cs = np.zeros((1, NCSG))
    ok = sway_inversion_row(pp, _inversion_gains(v)[None, :], cs, 0, 20.0, z)
    assert ok and cs[0, CS_PREVOK] == 2.0
    assert cs[0, CS_BINV] == pytest.approx(steady_turn(v, U, U / R)[0], rel=1e-6)


def test_sway_inversion_that_is_not_finite_falls_back_to_the_averaged_preview():
    # a non-finite model (here Y_v = NaN) makes β* NaN: the inversion reports failure and writes nothing, and the
    # preview row answers with the averaged preview (flag 1) instead of a NaN β* (clip(NaN) is NaN)
    v = get_vessel("cybership2")
    U, R = 0.18, 12.55
    pp = Circle(radius=R, speed=U).sample()[None, :]
    p = _inversion_gains(v)[None, :].copy()
    p[0, 23] = math.nan  # P_YV
    cs = np.zeros((1, NCSG))
    assert not sway_inversion_row(pp, p, cs, 0, 20.0, 0.05)
    assert not cs.any()
    guidance_preview_row(pp, np.array([400]), 0.05, p, cs, 0)
    assert cs[0, CS_PREVOK] == 1.0 and cs[0, CS_RPREV] == pytest.approx(U / R, rel=1e-9)


def test_preview_inversion_needs_no_preview_time_and_refuses_what_it_cannot_do():
    # the inversion does not use τ_p: with t_preview = t_preview_z = 0 it still runs (it returned before it)
    v = get_vessel("cybership2")
    U, R = 0.18, 12.55
    pp = Circle(radius=R, speed=U).sample()[None, :]
    g = GuidanceGains(guidance="los", path_preview=True, t_preview=0.0, preview_inversion=True)
    cs = np.zeros((1, NCSG))
    guidance_preview_row(pp, np.array([400]), 0.05, pack_guidance(g, v, NPG)[None, :], cs, 0)
    assert cs[0, CS_PREVOK] == 2.0 and cs[0, CS_BINV] == pytest.approx(steady_turn(v, U, U / R)[0], rel=1e-6)
    # combinations in which it would be accepted and never run
    for bad in ({"path_preview": False}, {"guidance": "cb"}, {"beta_comp": False}):
        with pytest.raises(ValueError, match="preview_inversion=True needs guidance='los', beta_comp=True and path_p"):
            controllers.make("smc", "cybership2", **bad)
        with pytest.raises(ValueError, match="preview_inversion"):
            g.replace(**bad)
    for name in ("pid", "smc", "aismc-ndo"):
        controllers.make(name, "cybership2", path_preview=False, preview_inversion=False)  # allowed
        controllers.make(name, "otter", guidance="cb")  # the Otter has no inversion


def test_sway_inversion_on_a_linear_hull_is_the_closed_form_stable_inversion():
    # linear sway damping, a sine of small slope (U ≈ const, small sideslip): m22 v̇ = Y_v v + Y_r r − M11 U r with
    # ψ = χ − β has the zero dynamics β̇ = z β + (K/a) r_p, K = M11 U − Y_r, a = K − m22 U, z = −Y_v U/a > 0, whose
    # bounded solution is β(t) = −(K/a) ∫_0^∞ e^{−z s} r_p(t + s) ds (quadrature of the analytic r_p here)
    import dataclasses

    from scipy.integrate import quad

    v = dataclasses.replace(get_vessel("cybership2"), Y_vv=0.0, Y_rv=0.0, Y_vr=0.0, Y_rr=0.0)
    U, A, w, dt = 0.25, 0.5, 0.03, 0.05
    M11, m22 = float(v.M[0, 0]), float(v.M[1, 1])
    K = M11 * U - v.Y_r
    a = K - m22 * U
    z = -v.Y_v * U / a
    p = _inversion_gains(v)[None, :]

    def r_p(t):  # ẋ = U, ẏ = Aω cos ωt, ÿ = −Aω² sin ωt
        yd, ydd = A * w * math.cos(w * t), -A * w * w * math.sin(w * t)
        return U * ydd / (U * U + yd * yd)

    pp = Sine(U, A, w).sample()[None, :]
    for k in (2000, 2600, 3100):
        cs = np.zeros((1, NCSG))
        guidance_preview_row(pp, np.array([k]), dt, p, cs, 0)
        t0 = k * dt
        ref = -(K / a) * quad(lambda s, t0=t0: math.exp(-z * s) * r_p(t0 + s), 0.0, 20.0 / z, limit=200)[0]
        assert abs(ref) > 0.01  # a sideslip worth comparing (rad)
        assert cs[0, CS_BINV] == pytest.approx(ref, rel=0.01)  # 0.3–0.4 %: small angles, U ≈ const


def test_stable_inversion_converges_the_random_path_on_cybership2():
    # seed 0's random path ends in a reversal of curvature, where the sway passes through v = 0 and its course zero is
    # the lowest: β_ss at the yaw rate averaged over τ_p = 0.5/z (the fallback) ends above L/32 for every controller;
    # the nonlinear stable inversion (the bounded sideslip that holds the path's course) converges all three
    names = ["pid", "smc", "aismc-ndo"]
    on = coverage.run_group("cybership2", "random", "calm", names, [0])
    off = coverage.run_group(
        "cybership2", "random", "calm", names, [0], gains={nm: {"preview_inversion": False} for nm in names}
    )
    assert all(coverage.passes(r) for r in on), [(r["controller"], r["rmse_ss_L"], r["t_conv"]) for r in on]
    assert not any(r["converged"] for r in off)
    assert design("cybership2")["preview_inversion"] and not design("otter")["preview_inversion"]
    assert not design("djp-monohull")["preview_inversion"]


def _steady_cross_track(U, Delta, V):
    # the error a constant drift V across the path leaves through the LOS cross-track loop ė = U sin(−atan(e/Δ)) + V
    # (ĉ = 0), integrated to its steady state (independent of the gate's closed form V Δ/U)
    from scipy.integrate import solve_ivp

    sol = solve_ivp(
        lambda _, e: [-U * math.sin(math.atan(e[0] / Delta)) + V], (0.0, 60.0 * Delta / U), [0.0], rtol=1e-10
    )
    return float(sol.y[0, -1])


@pytest.mark.parametrize("offset", [0.5, 1.2, 2.3])  # m across a straight leg: inside both gates, between, outside both
def test_drift_estimate_integrates_only_the_error_its_design_current_leaves(offset):
    # straight leg at the design speed: Δ = Δ_max (the schedule's straight-leg value), U_d = U_p (no along-track error);
    # the gate is the steady error the design sea state's current (mean + 2σ) leaves across the path (≈ V Δ/U_d for
    # V ≪ U_d), below the old Δ/4 = 1.95 m
    v, g, _ = _packed("cybership2")
    U, dt = v.u_design, 0.05
    gate_v = _steady_cross_track(U, g.delta, design_current(v))
    assert g.c_gate == design_current(v) and 0.8 < gate_v < 1.2 < 0.25 * g.delta < 2.3  # 0.87 m against 1.95 m
    moved = {}
    for c_gate in (g.c_gate, math.inf):
        pp = pack_guidance(g.replace(c_gate=c_gate), v, NPG)[None, :]
        cs = np.zeros((1, NCSG))
        cs[0, 2] = 1.0  # CS_INIT: a running row, ĉ = 0
        guidance_los_row(pp, cs, 0, dt, 0.0, offset, 0.0, U, 0.0, 0.0, 0.0, 0.0, U, 0.0, 0.0, 0.0)
        moved[c_gate] = cs[0, CS_CY]
    assert (moved[g.c_gate] != 0.0) == (offset <= gate_v)
    assert (moved[math.inf] != 0.0) == (offset <= 0.25 * g.delta)
    if offset <= gate_v:
        assert moved[g.c_gate] == pytest.approx(dt * g.gamma_c * offset, rel=1e-12)  # ĉ̇ = γ_c (p − p_d)


def test_drift_estimate_gate_is_continuous_in_c_gate_and_off_at_inf():
    # c_gate → 0 closes the gate (ĉ never integrates), c_gate = inf is the gate Δ/4 alone, and a c_gate between moves
    # the gate continuously: no value of c_gate switches to another rule
    v, g, _ = _packed("cybership2")
    U, dt, offset = v.u_design, 0.05, 0.3
    moved = {}
    for c_gate in (0.0, 1e-9, 0.5 * offset * U / g.delta, 2.0 * offset * U / g.delta, 1e9, math.inf):
        cs = np.zeros((1, NCSG))
        cs[0, 2] = 1.0
        guidance_los_row(pack_guidance(g.replace(c_gate=c_gate), v, NPG)[None, :], cs, 0, dt, 0.0, offset, 0.0, U,
                         0.0, 0.0, 0.0, 0.0, U, 0.0, 0.0, 0.0)  # fmt: skip
        moved[c_gate] = cs[0, CS_CY] != 0.0
    assert list(moved.values()) == [False, False, False, True, True, True]
    for bad in (-0.01, math.nan, -math.inf):
        with pytest.raises(ValueError, match="c_gate"):
            GuidanceGains(c_gate=bad)
    assert GuidanceGains().c_gate == math.inf
    assert design("otter")["c_gate"] == math.inf and design("djp-monohull")["c_gate"] == math.inf  # no ĉ there


def test_drift_estimate_gate_keeps_pid_from_winding_up_on_the_waypoints_approach():
    # PID on CyberShip II's waypoints, seed 1 (calm water, no drift at all): with the gate Δ/4 alone ĉ integrated the
    # approach (0.2–0.9 L off for 100 s) up to 0.0057 m/s and the fake drift left ≈ 0.04 L across the path to the end
    on = coverage.run_group("cybership2", "waypoints", "calm", ["pid"], [1])
    off = coverage.run_group("cybership2", "waypoints", "calm", ["pid"], [1], gains={"pid": {"c_gate": math.inf}})
    assert coverage.passes(on[0]) and not off[0]["converged"]


@pytest.mark.parametrize("r_p", [0.0, 0.01, 0.03])  # rad/s: a straight leg (Δ_eff = Δ), a gentle and a tight turn
def test_alos_rate_follows_the_scheduled_lookahead(r_p):
    # near the path the ALOS loop is s² + (U/Δ_eff) s + γU (slow root ≈ γΔ_eff): with γ fixed at the straight-leg
    # design, β̂ is ≈ Δ/Δ_eff times slower in a turn; the default scales γ by (Δ/Δ_eff)^n, n = gamma_beta_sched
    v, g, _ = _packed("cybership2")
    U, dt, e = v.u_design, 0.05, 0.1
    moved = {}
    for n in (g.gamma_beta_sched, 0.0):
        p = pack_guidance(g.replace(gamma_beta_sched=n), v, NPG)[None, :]
        cs = np.zeros((1, NCSG))
        cs[0, 2] = 1.0  # CS_INIT: a running row, β̂ = 0, ĉ = 0
        # reference at the origin heading +x at U, turning at r_p (ÿ_d = U r_p); the hull e = 0.1 m to its left
        guidance_los_row(p, cs, 0, dt, 0.0, e, 0.0, U, 0.0, 0.0, 0.0, 0.0, U, 0.0, 0.0, U * r_p)
        moved[n] = cs[0, 3]  # CS_BHAT
    d_eff = scheduled_lookahead(pack_guidance(g, v, NPG)[None, :], 0, U, r_p)
    rate = g.gamma_beta * d_eff * e / math.hypot(d_eff, e)  # β̂̇ = γ Δ e / √(Δ² + (e + Δβ̂)²) at β̂ = 0
    assert moved[0.0] == pytest.approx(dt * rate, rel=1e-9)
    assert moved[g.gamma_beta_sched] == pytest.approx(dt * rate * (g.delta / d_eff) ** g.gamma_beta_sched, rel=1e-9)
    assert (moved[g.gamma_beta_sched] > 1.5 * moved[0.0]) == (r_p > 0.0)  # Δ_eff < Δ in both turns
    assert g.gamma_beta_sched == 1.5
    assert design("otter")["gamma_beta_sched"] == 0.0 and design("djp-monohull")["gamma_beta_sched"] == 0.0


def test_alos_rate_on_the_scheduled_lookahead_holds_the_random_path_in_sea_state_3():
    # CyberShip II's random path, sea state 3, seed 0 (the worst): the mean wave drift's sway force (≈ 0.05–0.2 N in the
    # body frame, turning with the heading) swings the sideslip ±12° at a 36–40 s period; β̂ with γ fixed (slow root
    # ≈ 400 s at Δ_min) cannot hold it: 0.22 L, over the 0.15 L limit; with γ (Δ/Δ_eff)^1.5 ≤ 0.15 L
    names = ["smc", "aismc-ndo"]
    on = coverage.run_group("cybership2", "random", "rough", names, [0])
    assert all(r["rmse_ss_L"] <= coverage.RMSE_LIMIT["rough"] for r in on), [r["rmse_ss_L"] for r in on]
    off = coverage.run_group(
        "cybership2", "random", "rough", names, [0], gains={c: {"gamma_beta_sched": 0.0} for c in names}
    )
    assert all(r["rmse_ss_L"] > coverage.RMSE_LIMIT["rough"] for r in off), [r["rmse_ss_L"] for r in off]
