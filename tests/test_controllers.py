"""Controllers: closed-loop behaviour on the paper scenarios, limits, batching, the protocol and validation.

Expected behaviour comes from docs/control_design.md (§3.5 observer bound, §4 baselines, E1) and from
physics, not from this code's own output.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import controllers
import usv_gym
from controllers import base as ctrl_base
from usv_gym import rollout
from usv_gym.metrics import summarize

ALL = controllers.names()
PAPER = ("paper-line", "paper-sine")


class _NoApplied:
    """A controller proxy that hides ``applied()``, so the NDO only sees the controller's own saturated output."""

    def __init__(self, c):
        self._c, self.gains, self.reset = c, c.gains, c.reset

    def __call__(self, *args):
        return self._c(*args)

    @property
    def signals(self):
        return self._c.signals


@pytest.fixture(scope="module")
def paper_runs():
    """Trajectories of every controller on both paper scenarios (computed once per module)."""
    out = {}
    for sc in PAPER:
        env = gym.make("USVPathTracking-v0", scenario=sc)
        for name in ALL:
            out[sc, name] = rollout(env, controllers.make(name, "paper"))
        env.close()
    return out


# ---------------------------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("scenario", PAPER)
def test_aismc_ndo_converges_and_beats_pid(paper_runs, scenario):
    a = summarize(paper_runs[scenario, "aismc-ndo"])
    p = summarize(paper_runs[scenario, "pid"])
    assert a["t_conv"] < 60.0
    assert a["rmse_ss"] < 0.05
    assert a["rmse_ss"] * 5.0 <= p["rmse_ss"]
    assert not paper_runs[scenario, "aismc-ndo"].terminated


@pytest.mark.parametrize("scenario", PAPER)
def test_sign_smc_chatters_far_more(paper_runs, scenario):
    sign = summarize(paper_runs[scenario, "smc-sign"])
    for smooth in ("smc", "aismc-ndo"):
        m = summarize(paper_runs[scenario, smooth])
        assert sign["chattering_u"] > 100.0 * m["chattering_u"]
    # the fixed switching gain ρ1 m11 = τwu* = 1e5 N flips each step: ≥ 1/3 of the 6e5 N range at 20 Hz
    assert sign["chattering_u"] > 0.3 * 20.0 / 3.0


@pytest.mark.parametrize("scenario", PAPER)
def test_ndo_tracks_true_disturbance_within_bound(paper_runs, scenario):
    tr = paper_runs[scenario, "aismc-ndo"]
    g = controllers.make("aismc-ndo").gains
    # §3.5: |d − d̂| ≤ sup|ḋ|/L once the initial transient has died out. Paper disturbance (Section 4):
    # τwu = 1e4 (sin 0.2t + cos 0.5t) ⇒ sup|ḋu| ≤ 1e4 (0.2 + 0.5); τwr = 1e3 (sin 0.5t + cos 0.3t) ⇒ 1e3 (0.5 + 0.3)
    bound_u = 1e4 * (0.2 + 0.5) / g.L_u
    bound_r = 1e3 * (0.5 + 0.3) / g.L_r
    tk = tr.t[:-1]
    ss = tk[1:] >= tr.steady_from
    # d̂ computed at t_k estimates the force felt over [t_{k−1}, t_k] (env info tau_env of step k−1)
    err_u = tr.signals["d_hat_u"][1:] - tr.tau_env[:-1, 0]
    err_r = tr.signals["d_hat_r"][1:] - tr.tau_env[:-1, 2]
    assert np.max(np.abs(err_u[ss])) <= bound_u
    assert np.max(np.abs(err_r[ss])) <= bound_r
    # and it is an estimate, not noise: it explains most of the disturbance's variance
    assert np.var(err_u[ss]) < 0.05 * np.var(tr.tau_env[:-1, 0][ss])


def test_paper_literal_does_not_converge_on_line(paper_runs):
    m = summarize(paper_runs["paper-line", "paper-literal"])
    assert math.isinf(m["t_conv"])
    assert m["rmse_ss"] > 1.0  # metres off a 32 m hull's path after 100 s (E1)
    a = summarize(paper_runs["paper-line", "aismc-ndo"])
    assert m["rmse_ss"] > 100.0 * a["rmse_ss"]


@pytest.mark.parametrize("name", ALL)
def test_tau_within_limits_in_closed_loop(paper_runs, name):
    for sc in PAPER:
        tr = paper_runs[sc, name]
        assert np.all(np.isfinite(tr.tau))
        assert np.all(np.abs(tr.tau) <= np.asarray(tr.tau_max) * (1 + 1e-12))


def test_ndo_uses_applied_tau_under_actuator_lag():
    """With a 1 s actuator lag the applied τ differs from the command; feeding the NDO the applied τ (§3.0 step 2)
    must give a better disturbance estimate than feeding it the controller's own command."""
    env = gym.make("USVPathTracking-v0", scenario="paper-line", actuator_lag=1.0, horizon=120.0, steady_from=60.0)
    errs = []
    for wrap in (lambda c: c, _NoApplied):
        tr = rollout(env, wrap(controllers.make("aismc-ndo")))
        ss = tr.t[:-1][1:] >= 20.0
        e = tr.signals["d_hat_u"][1:] - tr.tau_env[:-1, 0]
        errs.append(np.sqrt(np.mean(e[ss] ** 2)))
    assert errs[0] < 0.5 * errs[1]


# ---------------------------------------------------------------------------------------------- CyberShip II
def test_aismc_ndo_tracks_cybership2_line():
    v = usv_gym.get_vessel("cybership2")
    env = gym.make("USVPathTracking-v0", scenario="paper-line", vessel="cybership2")
    a = rollout(env, controllers.make("aismc-ndo", v))
    p = rollout(env, controllers.make("pid", v))
    ma, mp = summarize(a), summarize(p)
    assert not a.terminated
    e0 = a.position_error[0]
    assert ma["rmse_ss"] < 0.1 * v.length  # within a tenth of the hull length in the steady window
    assert ma["rmse_ss"] < 0.1 * e0
    assert ma["rmse_ss"] < mp["rmse_ss"]  # the model-based law beats PID (PID's own defaults improved in issue 14)
    assert np.all(np.abs(a.tau) <= np.asarray(v.tau_max) * (1 + 1e-12))


def test_aismc_ndo_tracks_cybership2_sine():
    """Was a strict expected failure: the paper sine scaled by length and speed alone has no steady turn of
    CyberShip II. The preset is now made feasible for the hull (usv_gym.paths.feasible_sine, docs/controllers.md)."""
    v = usv_gym.get_vessel("cybership2")
    env = gym.make("USVPathTracking-v0", scenario="paper-sine", vessel="cybership2")
    m = summarize(rollout(env, controllers.make("aismc-ndo", v)))
    assert m["rmse_ss"] < 0.1 * v.length


def test_cybership2_circle_from_random_start():
    """The steady circle (10 L at 0.6 U) from a random start: the LOS defaults converge below L/32 and keep the
    steady RMSE under 0.05 L (issue 14). The old shared guidance left ≈ 8 L on this circle."""
    v = usv_gym.get_vessel("cybership2")
    env = gym.make(
        "USVPathTracking-v0",
        scenario="paper-line",
        path="circle",
        vessel="cybership2",
        disturbance="none",
        initial_state=None,
        horizon=300.0,
        steady_from=150.0,
    )
    for name in ("smc", "aismc-ndo"):
        tr = rollout(env, controllers.make(name, v), seed=3)
        m = summarize(tr, threshold=v.length / 32)
        assert math.isfinite(m["t_conv"]) and m["rmse_ss"] < 0.05 * v.length, (name, m["rmse_ss"] / v.length)


def test_steady_sway_solves_the_sway_row():
    """β_ff's steady sway satisfies the vessel's own sway equation M11 u r + (D(ν)ν)_y = 0 (VesselParams.D)."""
    from controllers.guidance import steady_sway

    for vessel in ("cybership2", "otter"):
        ves = usv_gym.get_vessel(vessel)
        c = controllers.make("smc", ves)
        for u, r in ((0.3, 0.05), (0.2, -0.1), (1.0, 0.03)):
            vv = steady_sway(c.p, 0, u, r)
            resid = ves.M[0, 0] * u * r + (ves.D((u, vv, r)) @ np.array([u, vv, r]))[1]
            assert abs(resid) < 1e-9 * ves.M[1, 1]


def test_los_guidance_selectable_per_controller_on_paper_vessel():
    """guidance="los" on the paper's vessel (its default is the paper's law): tracks the paper line."""
    env = gym.make("USVPathTracking-v0", scenario="paper-line", disturbance="none")
    tr = rollout(env, controllers.make("smc", "paper", guidance="los"))
    assert summarize(tr)["rmse_ss"] < 0.05 * 32.0
    with pytest.raises(ValueError, match="guidance"):
        controllers.make("smc", "paper", guidance="pure-pursuit")


# ---------------------------------------------------------------------------------------------- limits, batching
def _random_inputs(rng, n, vessel):
    L, U = vessel.length, vessel.u_design
    st = np.column_stack(
        [
            rng.uniform(-50, 50, n) * L,
            rng.uniform(-50, 50, n) * L,
            rng.uniform(-10, 10, n),
            rng.uniform(-2, 2, n) * U,
            rng.uniform(-1, 1, n) * U,
            rng.uniform(-1, 1, n) * U / L,
        ]
    )
    ref = np.column_stack(
        [
            rng.uniform(-50, 50, n) * L,
            rng.uniform(-50, 50, n) * L,
            rng.uniform(-1.5, 1.5, (n, 2)) * U,
            rng.uniform(-0.1, 0.1, (n, 2)) * U,
        ]
    )
    return st, ref


@pytest.mark.parametrize("vessel", ["paper", "cybership2"])
@pytest.mark.parametrize("name", ALL)
def test_tau_finite_and_within_limits_for_random_and_extreme_inputs(name, vessel):
    v = usv_gym.get_vessel(vessel)
    c = controllers.make(name, v)
    rng = np.random.default_rng(1)
    n = 200
    c.reset(n)
    tmax = np.asarray(v.tau_max)
    for _ in range(20):
        st, ref = _random_inputs(rng, n, v)
        st[:5] *= 1e6  # absurd but finite states
        st[5, :] = 0.0
        ref[5, :] = 0.0  # exactly on the reference, at rest (Ug = 0: held heading)
        tau = c(st, ref, 0.05)
        assert tau.shape == (n, 2)
        assert np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= tmax)


@pytest.mark.parametrize("name", ALL)
def test_batch_equals_single(name):
    v = usv_gym.get_vessel("paper")
    rng = np.random.default_rng(2)
    n = 3
    batch = controllers.make(name, v)
    batch.reset(n)
    singles = [controllers.make(name, v) for _ in range(n)]
    st0, ref0 = _random_inputs(rng, n, v)
    for k in range(50):  # a smooth sequence so integrators, adaptive gains and the NDO all evolve
        st = st0 + k * 0.05 * np.column_stack([st0[:, 3], st0[:, 4], st0[:, 5], np.zeros((n, 3))])
        ref = ref0 + k * 0.05 * np.column_stack([ref0[:, 2:4], np.zeros((n, 4))])
        tb = batch(st, ref, 0.05)
        ts = np.array([s(st[i], ref[i], 0.05) for i, s in enumerate(singles)])
        np.testing.assert_allclose(tb, ts, rtol=1e-12, atol=1e-9)
        for key, val in batch.signals.items():
            np.testing.assert_allclose(val, [s.signals[key][0] for s in singles], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["aismc-ndo", "pid"])
def test_parallel_kernel_equals_serial(name, monkeypatch):
    v = usv_gym.get_vessel("paper")
    rng = np.random.default_rng(3)
    n = 2 * ctrl_base.PARALLEL_MIN_ROWS
    st, ref = _random_inputs(rng, n, v)
    outs = []
    for threshold in (10**9, 1):
        monkeypatch.setattr(ctrl_base, "PARALLEL_MIN_ROWS", threshold)
        c = controllers.make(name, v)
        c.reset(n)
        for _ in range(5):
            tau = c(st, ref, 0.05)
        outs.append(tau)
    np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.parametrize("name", ALL)
def test_reset_clears_state(name):
    v = usv_gym.get_vessel("paper")
    st, ref = _random_inputs(np.random.default_rng(4), 1, v)
    c = controllers.make(name, v)
    first = [c(st[0], ref[0], 0.05) for _ in range(30)]
    c.reset(1)
    again = [c(st[0], ref[0], 0.05) for _ in range(30)]
    np.testing.assert_array_equal(first, again)


def test_signals_exposed_and_read_only():
    c = controllers.make("aismc-ndo")
    for key in (
        "s1",
        "s2",
        "psi_d",
        "d_hat_u",
        "d_hat_r",
        "d_hat_v",
        "lambda1",
        "lambda2",
        "rho1",
        "rho2",
        "sat_u",
        "sat_r",
    ):
        assert key in c.signals
    with pytest.raises(ValueError):
        c.signals["s1"][0] = 1.0
    c(np.array([40.0, 20.0, 0.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 10.0, 1.0, 0.0, 0.0]), 0.05)
    assert c.signals["sat_u"][0] == 1.0  # 44.7 m behind a 10 m/s target from rest: full thrust
    assert c.signals["s1"][0] < 0.0  # u − αu < 0


def test_shape_errors():
    c = controllers.make("smc")
    with pytest.raises(ValueError, match="reset"):
        c(np.zeros((4, 6)), np.zeros((4, 6)), 0.05)
    with pytest.raises(ValueError, match="dt"):
        c(np.zeros(6), np.zeros(6), 0.0)


# ---------------------------------------------------------------------------------------------- make() and gains
def test_make_unknown_name_lists_valid_names():
    with pytest.raises(ValueError) as exc:
        controllers.make("lqr")
    for name in ALL:
        assert name in str(exc.value)


def test_make_classes_and_overrides():
    assert isinstance(controllers.make("pid"), controllers.PID)
    assert isinstance(controllers.make("smc"), controllers.SMC)
    assert controllers.make("smc-sign").gains.switching == "sign"
    assert controllers.make("smc").gains.switching == "sat"
    assert isinstance(controllers.make("aismc-ndo"), controllers.AISMCNDO)
    assert isinstance(controllers.make("paper-literal"), controllers.PaperLiteral)
    c = controllers.make("aismc-ndo", "paper", k=2.0, C=20.0)
    assert (c.gains.k, c.gains.C) == (2.0, 20.0)
    # the nominal model is the controller's own, independent of the plant
    heavy = usv_gym.DJP_MONOHULL.perturbed(1.2, 1.0, name="heavy")
    assert controllers.make("aismc-ndo", heavy).vessel is heavy


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [
        ("aismc-ndo", "k", -1.0),
        ("aismc-ndo", "L_u", 0.0),
        ("smc", "phi1", 0.0),
        ("pid", "omega_u", float("nan")),
        ("aismc-ndo", "switching", "bang"),
        ("paper-literal", "gamma1", -2.0),
    ],
)
def test_gain_validation_names_parameter_and_value(name, field, value):
    with pytest.raises(ValueError) as exc:
        controllers.make(name, **{field: value})
    msg = str(exc.value)
    assert field in msg and str(value) in msg


def test_unknown_gain_rejected():
    with pytest.raises(ValueError, match="valid"):
        controllers.make("pid", not_a_gain=1.0)


def test_pid_pole_placement_matches_design_note():
    si = controllers.PIDGains().si(usv_gym.get_vessel("paper"))
    # docs/control_design.md §4 lists these SI gains for ωu = 0.5, ωψ = 0.3 rad/s on the paper's vessel
    assert si["Kp_u"] == pytest.approx(9.85e4, rel=1e-3)
    assert si["Ki_u"] == pytest.approx(3.0e4, rel=1e-3)
    assert si["Kd_psi"] == pytest.approx(4.92e7, rel=2e-3)
    assert si["Kp_psi"] == pytest.approx(1.72e7, rel=2e-3)
    assert si["Ki_psi"] == pytest.approx(1.72e6, rel=2e-3)


def test_guidance_is_shared_and_matches_paper_eq6():
    """At ψ = 0, αu = g1 = ẋd − k xe/W and αv = g2 (eq. 6), for every controller that exposes them."""
    st = np.array([40.0, 20.0, 0.0, 0.0, 0.0, 0.0])
    ref = np.array([0.0, 0.0, 10.0, 1.0, 0.0, 0.0])
    W = math.sqrt(40.0**2 + 20.0**2 + 5.0)
    for name in ALL:
        c = controllers.make(name)
        c(st, ref, 0.05)
        assert c.signals["alpha_u"][0] == pytest.approx(10.0 - 40.0 / W)
        assert c.signals["alpha_v"][0] == pytest.approx(1.0 - 20.0 / W)


def test_ndo_class_estimates_constant_disturbance():
    """The observer on its own: a constant surge force on a vessel at steady speed is recovered (§3.5)."""
    v = usv_gym.get_vessel("paper")
    ndo = controllers.NDO(v)
    from usv_gym.dynamics import rk4_step

    x = np.array([0.0, 0.0, 0.0, 5.0, 0.0, 0.0])
    tau = np.array([1.0e5, 0.0])
    d = 2.0e4  # N, an unmodelled constant surge force, applied as extra thrust to the plant only
    for k in range(200):
        est = ndo.update(x, 0.05, tau_prev=tau if k else None)
        x, _ = rk4_step(v, x, (tau[0] + d, tau[1]), k * 0.05, 0.05)
    assert est[0] == pytest.approx(d, rel=1e-3)
    assert abs(est[2]) < 1.0


# ------------------------------------------------------------------------------ SMC: integral sliding surface
def _otter_on_line(**override):
    """One step of SMC on the Otter 0.3 m behind and 0.2 m beside a reference moving along x at 0.8 m/s."""
    c = controllers.make("smc", "otter", **override)
    st = np.array([-0.3, 0.2, 0.05, 0.75, 0.01, 0.0])
    ref = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    return c, st, ref


def test_smc_integral_surface_adds_its_equivalent_control_and_integrates_only_unsaturated():
    # s = e + λ∫e (Slotine & Li 1991 §7.1): with ∫e = 0 on the first step the law differs from the classical one
    # only by the equivalent-control term −m λ e (ṡ = ė + λ e); on the next step s = e + λ·dt·e_prev
    ves = usv_gym.get_vessel("otter")
    m11, _, m33, *_ = ves.nominal_diagonal()
    lam1, lam2, dt = 0.3, 0.2, 0.05
    c0, st, ref = _otter_on_line(lam1=0.0, lam2=0.0)
    c1, _, _ = _otter_on_line(lam1=lam1, lam2=lam2)
    t0, t1 = c0(st, ref, dt), c1(st, ref, dt)
    ue, re = c1.signals["ue"][0], c1.signals["re"][0]
    assert abs(ue) > 1e-3 and abs(re) > 1e-3
    assert c1.signals["sat_u"][0] == 0.0 and c1.signals["sat_r"][0] == 0.0
    np.testing.assert_allclose(t1 - t0, [-m11 * lam1 * ue, -m33 * lam2 * re], rtol=1e-9, atol=1e-12)
    assert c0.signals["s1"][0] == c0.signals["ue"][0]  # λ = 0: the classical surface s = e
    c1(st, ref, dt)
    assert c1.signals["s1"][0] == pytest.approx(c1.signals["ue"][0] + lam1 * dt * ue, rel=1e-12)
    assert c1.signals["s2"][0] == pytest.approx(c1.signals["re"][0] + lam2 * dt * re, rel=1e-12)
    # a saturated channel does not integrate (anti-windup): far behind the reference τu is at its limit
    cs, st_far, _ = _otter_on_line(lam1=lam1, lam2=lam2)
    st_far[0] = -50.0
    for _ in range(5):
        cs(st_far, ref, dt)
    assert cs.signals["sat_u"][0] == 1.0 and cs.signals["s1"][0] == cs.signals["ue"][0]
    # the paper's vessel keeps the paper's classical SMC (its comparison baseline)
    g = controllers.make("smc", "paper").gains
    assert g.lam1 == 0.0 and g.lam2 == 0.0
    with pytest.raises(ValueError, match="lam1"):
        controllers.make("smc", "otter", lam1=-0.1)


def _smc_in_steady_current(path: str, **override):
    """SMC on the Otter's ``path`` in a steady 0.1 m/s current across the x axis (sea state 2's mean current,
    no fluctuation), from rest on the path's start: (steady-window RMSE [m], steady-window max error [m], L)."""
    from usv_gym import coverage
    from usv_gym.disturbances import Current

    cur = Current(speed=0.1, direction=math.pi / 2, speed_std=0.0, direction_std=0.0)
    kw = coverage.cell_scenario("otter", path, "calm")
    kw.update(disturbance=cur, initial_state=(0.0, 0.0, 0.0, 0.8, 0.0, 0.0))
    env = gym.make("USVPathTracking-v0", **kw)
    tr = rollout(env, controllers.make("smc", "otter", **override), seed=0)
    env.close()
    ss = tr.t >= tr.steady_from
    return summarize(tr)["rmse_ss"], float(tr.position_error[ss].max()), env.unwrapped.vessel.length


def test_smc_converges_in_a_steady_current_on_the_otter():
    # a non-vanishing disturbance leaves the classical SMC a steady offset (on the line it ends up trapped metres
    # off); the integral surface absorbs it: the error stays far below L/32 on the line and shrinks on the circle
    _, emax_i, L = _smc_in_steady_current("paper-line")
    assert emax_i < 0.1 * L / 32.0
    rmse_0, _, _ = _smc_in_steady_current("paper-line", lam1=0.0, lam2=0.0)
    assert rmse_0 > 10.0 * L / 32.0
    rmse_ci, _, _ = _smc_in_steady_current("circle")
    rmse_c0, _, _ = _smc_in_steady_current("circle", lam1=0.0, lam2=0.0)
    assert rmse_ci < 0.05 * L and rmse_ci < 0.5 * rmse_c0


# ---- causal wave filter of the feedback (controllers.observers.wave_filter_row) -----------------------------------
def _notch_run(sig_x, dt, w, zz, zp, ref_x=None, psi=None):
    """Filter the x channel (and ψ) of a recorded series through wave_filter_row; the reference moves along x."""
    from controllers.observers import NWF_S, wave_filter_row

    n = len(sig_x)
    p = np.array([[w, zz, zp]])
    cs = np.zeros((1, NWF_S))
    ref_x = np.zeros(n) if ref_x is None else ref_x
    psi = np.zeros(n) if psi is None else psi
    out = np.empty((n, 2))
    for k in range(n):
        st = (sig_x[k], 0.0, psi[k], 0.0, 0.0, 0.0)
        xf, _, pf, _, _, _ = wave_filter_row(p, cs, 0, 0, 0, dt, *st, ref_x[k], 0.0, 1.0, 0.0)
        out[k] = xf, pf
    return out


def test_wave_notch_cuts_the_peak_frequency_and_passes_the_course_band():
    # h_n(s) = (s² + 2ζ_z ω s + ω²)/(s² + 2ζ_p ω s + ω²): |h_n(iω_n)| = ζ_z/ζ_p; far below ω_n |h_n| → 1
    dt, w, zz, zp = 0.05, 0.84, 0.1, 0.5
    t = np.arange(int(400.0 / dt)) * dt
    last = t > 200.0  # after the transient
    at_peak = _notch_run(np.sin(w * t), dt, w, zz, zp)[:, 0]
    assert np.ptp(at_peak[last]) / 2.0 == pytest.approx(zz / zp, rel=0.02)
    slow = 0.05 * w  # a course-loop frequency
    low = _notch_run(np.sin(slow * t), dt, w, zz, zp)[:, 0]
    H = complex(w * w - slow**2, 2 * zz * w * slow) / complex(w * w - slow**2, 2 * zp * w * slow)
    assert np.ptp(low[last]) / 2.0 == pytest.approx(abs(H), rel=0.01)
    assert abs(H) > 0.99


def test_wave_filter_has_no_lag_on_a_moving_reference_and_unwraps_the_heading():
    # the position is filtered as p − p_d: a hull 0.3 m off a reference moving at 0.8 m/s comes out exactly there
    # (a notch on the raw ramp would lag it by 2(ζ_p − ζ_z)/ω_n · 0.8 m/s = 0.76 m)
    dt = 0.05
    t = np.arange(2000) * dt
    xd = 0.8 * t
    out = _notch_run(xd + 0.3, dt, 0.84, 0.1, 0.5, ref_x=xd)
    np.testing.assert_allclose(out[:, 0] - xd, 0.3, atol=1e-9)
    # a heading turning steadily through ±π (the path course χ_p = 0 here): no jump of 2π in the filtered heading
    psi = np.arctan2(np.sin(0.3 * t), np.cos(0.3 * t))
    pf = _notch_run(np.zeros_like(t), dt, 0.84, 0.1, 0.5, psi=psi)[:, 1]
    step = np.angle(np.exp(1j * np.diff(pf)))
    assert np.max(np.abs(step)) < 0.3 * dt * 1.5  # never more than the true rate allows
    assert np.max(np.abs(np.diff(pf))) > 6.0  # it does wrap (returned in [−π, π))


def test_wave_filter_off_is_the_identity_and_off_by_default():
    from controllers.observers import NWF_S, wave_filter_row

    cs = np.zeros((1, NWF_S))
    vals = (1.234, -5.6, 3.1, 0.8, -0.02, 0.11)
    assert wave_filter_row(np.zeros((1, 3)), cs, 0, 0, 0, 0.05, *vals, 1.0, 2.0, 0.3, 0.4) == vals
    assert not cs.any()  # the state is untouched
    for vessel in ("djp-monohull", "cybership2", "otter"):
        for name in ("pid", "smc", "aismc-ndo"):
            if (name, vessel) != ("pid", "otter"):  # on by default there (test_otter_pid_loops_leave_a_third...)
                assert controllers.make(name, vessel).gains.wave_w == 0.0


def test_wave_filter_design_for_the_otter():
    from controllers.defaults import wave_filter_design

    g = wave_filter_design("otter", 2)
    assert g["wave_w"] == pytest.approx(2.0 * math.pi / 7.5)  # sea state 2, T_p = 7.5 s (Bales 1983)
    # the notch's phase lag at the course bandwidth U/Δ: arg h_n(iω_χ) ≈ −10°
    w, zz, zp = g["wave_w"], g["wave_zeta"], g["wave_zeta_p"]
    wc = usv_gym.get_vessel("otter").u_design / controllers.make("smc", "otter").gains.delta
    H = complex(w * w - wc**2, 2 * zz * w * wc) / complex(w * w - wc**2, 2 * zp * w * wc)
    assert math.degrees(np.angle(H)) == pytest.approx(-10.0, abs=1.0)
    assert g["wave_guidance"] and not g["wave_heading"] and not g["wave_surge"]
    with pytest.raises(ValueError, match="sea_state"):
        wave_filter_design("otter", sea_state=0)
    with pytest.raises(ValueError, match="paper"):
        wave_filter_design("djp-monohull", 2)
    with pytest.raises(ValueError, match="wave_zeta"):
        controllers.make("smc", "otter", wave_zeta=1.5)


def test_wave_filter_keeps_the_wave_motion_out_of_the_otter_heading_command():
    # Otter, sea state 2, line, seed 0: with the guidance on the wave-filtered state the heading command ψd carries
    # far less wave-frequency motion (above 0.3 ω_p) and PID spends less yaw moment at wave frequency
    from controllers.defaults import wave_filter_design
    from usv_gym import coverage
    from usv_gym.evaluation.runner import run_scenario
    from usv_gym.scenarios import make_scenario
    from usv_gym.wave_filter import split

    kw = coverage.cell_scenario("otter", "paper-line", "rough")
    sc = make_scenario(kw.pop("scenario"), **kw)
    res = []
    for g in ({"wave_w": 0.0}, wave_filter_design("otter", 2)):  # PID's Otter default has it on: off, then on
        run = run_scenario(sc, ["pid"], [0], make=lambda n, v, g=g: controllers.make(n, v, **g))
        ss = run.t[1:] >= sc.steady_from_s
        w_cut = 0.3 * 2.0 * math.pi / 7.5
        psid_wf = split(np.unwrap(run.signals[0]["psi_d"]), run.dt, w_cut)[1]
        tr_wf = split(run.tau[:, 0, 1], run.dt, w_cut)[1]
        res.append((psid_wf[ss].std(), tr_wf[ss].std()))
    (p0, t0), (p1, t1) = res
    assert p1 < 0.7 * p0  # measured 0.55
    assert t1 < 0.85 * t0  # measured 0.76


def test_otter_pid_loops_leave_a_third_of_the_wave_peak_disturbance():
    # PID on the Otter (no observer): the surge PI and heading PID, closed on the nominal linear model, leave at most
    # 1/3 of a surge force / yaw moment at the sea-state-2 peak ω_p = 2π/7.5 s (the SMC surge rule), the guidance sees
    # the causal wave filter, and the loops stay those of the hull's time constants elsewhere
    from controllers.defaults import wave_filter_design

    v = usv_gym.vessels.get_vessel("otter")
    m11, _, m33, d11, _, d33 = v.nominal_diagonal()
    g = controllers.make("pid", "otter").gains
    si = g.si(v)
    s = 1j * 2.0 * math.pi / 7.5
    S_u = 1.0 / (1.0 + (si["Kp_u"] + si["Ki_u"] / s) / (m11 * s + d11))
    S_psi = 1.0 / (1.0 + (si["Kp_psi"] + si["Ki_psi"] / s + si["Kd_psi"] * s) / (s * (m33 * s + d33)))
    assert abs(S_u) == pytest.approx(1.0 / 3.0, rel=1e-6)
    assert abs(S_psi) == pytest.approx(1.0 / 3.0, rel=1e-6)
    assert si["Kp_u"] * 0.5 * v.u_design <= v.tau_max[0]  # a 0.5U surge error stays inside the thrust box
    wf = wave_filter_design("otter", 2)
    assert {k: getattr(g, k) for k in wf} == wf
    for other in ("smc", "aismc-ndo"):  # the model-based controllers keep the raw measurement
        assert controllers.make(other, "otter").gains.wave_w == 0.0
    assert controllers.make("pid", "cybership2").gains.wave_w == 0.0
