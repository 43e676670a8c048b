"""Closed-form physics of the 3-DOF model and agreement of RK4 with an adaptive reference solver."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from usv_gym.disturbances import Composite, Current, PaperSinusoid, Wind
from usv_gym.dynamics import rk4_step, state_derivative
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, VesselParams

from .conftest import run_actions


def _independent_rhs(vessel, X, tau, nu_c=(0.0, 0.0)):
    """Fossen (2021) §10.3 written out with M_RB and M_A kept apart, independently of the kernel's lumped form:
    M ν̇ = τ − C_RB(ν)ν − C_A(ν_r)ν_r − D(ν_r)ν_r + M_A ν̇_c, ν̇_c = (r v_c, −r u_c, 0)."""
    x, y, psi, u, v, r = X
    nu = np.array([u, v, r])
    nur = nu - np.array([nu_c[0], nu_c[1], 0.0])
    m = vessel.M_RB
    crb = np.array(
        [[0, 0, -(m[1, 1] * v + m[1, 2] * r)], [0, 0, m[0, 0] * u], [m[1, 1] * v + m[1, 2] * r, -m[0, 0] * u, 0]]
    )
    ur, vr = nur[0], nur[1]
    ca = np.array(
        [
            [0, 0, vessel.Y_vdot * vr + 0.5 * (vessel.N_vdot + vessel.Y_rdot) * r],
            [0, 0, -vessel.X_udot * ur],
            [-vessel.Y_vdot * vr - 0.5 * (vessel.N_vdot + vessel.Y_rdot) * r, vessel.X_udot * ur, 0],
        ]
    )
    nudot_c = np.array([r * nu_c[1], -r * nu_c[0], 0.0])
    f = np.array([tau[0], 0.0, tau[1]]) - crb @ nu - ca @ nur - vessel.D(nur) @ nur + vessel.M_A @ nudot_c
    nudot = np.linalg.solve(vessel.M, f)
    return np.array([u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi), r, *nudot])


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2], ids=lambda v: v.name)
def test_derivative_matches_models_md(vessel):
    rng = np.random.default_rng(1)
    U = vessel.u_design
    for _ in range(20):
        X = np.array(
            [*rng.normal(0, 10, 2), rng.uniform(-3, 3), *(rng.normal(0, U, 2)), rng.normal(0, U / vessel.length)]
        )
        tau = rng.uniform(-1, 1, 2) * vessel.tau_max
        np.testing.assert_allclose(
            state_derivative(vessel, X, tau), _independent_rhs(vessel, X, tau), rtol=1e-10, atol=1e-12
        )


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2], ids=lambda v: v.name)
def test_current_enters_as_fossen_10_3_including_added_mass_of_the_turning_current(vessel):
    # A constant current across the heading on a turning vessel (r ≠ 0), so that M_A ν̇_c ≠ 0 and C_RB(ν) ≠ C_RB(ν_r).
    V = 0.4 * vessel.u_design
    dist = Current(speed=V, direction=0.3 + math.pi / 2, speed_std=0.0, direction_std=0.0)
    dp = dist.sample(np.random.default_rng(0), vessel)
    U, L = vessel.u_design, vessel.length
    X = np.array([0.0, 0.0, 0.5, 0.8 * U, 0.1 * U, 0.3 * U / L])
    beta = 0.3 + math.pi / 2
    nu_c = (V * math.cos(beta - 0.5), V * math.sin(beta - 0.5))
    tau = (0.5 * vessel.tau_max[0], 0.1 * vessel.tau_max[1])
    np.testing.assert_allclose(
        state_derivative(vessel, X, tau, 0.0, dp), _independent_rhs(vessel, X, tau, nu_c), rtol=1e-10, atol=1e-12
    )


def test_surge_step_response_is_first_order(make_env):
    v = DJP_MONOHULL
    m11, _, _, d11, _, _ = v.nominal_diagonal()
    env = make_env(disturbance="none", horizon=60.0)
    a = 0.5
    _, _, infos = run_actions(env, [np.array([a, 0.0])] * 600, options={"initial_state": [0, 0, 0, 0, 0, 0]})
    t = np.array([i["t"] for i in infos])
    u = np.array([i["state"][3] for i in infos])
    expected = a * v.tau_max[0] / d11 * (1 - np.exp(-d11 * t / m11))  # τ/d11 with time constant m11/d11
    np.testing.assert_allclose(u, expected, rtol=1e-7, atol=1e-9)
    assert np.all(np.array([i["state"][4:] for i in infos]) == 0.0)


def test_yaw_rate_decays_exponentially(make_env):
    _, _, m33, _, _, d33 = DJP_MONOHULL.nominal_diagonal()
    env = make_env(disturbance="none")
    _, _, infos = run_actions(env, [np.zeros(2)] * 400, options={"initial_state": [0, 0, 0, 0, 0, 0.2]})
    t = np.array([i["t"] for i in infos])
    r = np.array([i["state"][5] for i in infos])
    np.testing.assert_allclose(r, 0.2 * np.exp(-d33 * t / m33), rtol=1e-8)


@pytest.mark.parametrize("vessel", ["paper", "cybership2"])
def test_rest_stays_at_rest(make_env, vessel):
    env = make_env(vessel=vessel, disturbance="none", horizon=50.0)
    _, _, infos = run_actions(env, [np.zeros(2)] * 200, options={"initial_state": [3, -2, 0.7, 0, 0, 0]})
    assert all(np.array_equal(i["state"], [3, -2, 0.7, 0, 0, 0]) for i in infos)


def test_rotating_initial_heading_rotates_trajectory(make_env):
    rng = np.random.default_rng(3)
    actions = [rng.uniform(-1, 1, 2) for _ in range(300)]
    theta = 1.1
    runs = []
    for psi0 in (0.0, theta):
        env = make_env(vessel="cybership2", disturbance="none", horizon=100.0, lost_distance=1e6)
        _, _, infos = run_actions(env, actions, options={"initial_state": [1.0, 2.0, psi0, 0.1, 0.0, 0.0]})
        runs.append(np.array([i["state"] for i in infos]))
    a, b = runs
    R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    np.testing.assert_allclose(b[:, :2] - [1.0, 2.0], (a[:, :2] - [1.0, 2.0]) @ R.T, atol=1e-9)
    np.testing.assert_allclose(b[:, 2], a[:, 2] + theta, atol=1e-12)
    np.testing.assert_allclose(b[:, 3:], a[:, 3:], atol=1e-12)


def test_cybership2_reaches_nonlinear_steady_speed():
    tau_u = 1.2
    X = np.zeros(6)
    for k in range(4000):  # 200 s at dt = 0.05 s; the slowest surge time constant is ≈ 35 s
        X, _ = rk4_step(CYBERSHIP2, X, (tau_u, 0.0), k * 0.05, 0.05)
    u_ss = CYBERSHIP2.steady_speed(tau_u)
    # the steady speed solves τu = d(u)·u with d(u) = −X_u − X_|u|u |u| − X_uuu u²
    assert abs(CYBERSHIP2.surge_damping_force(u_ss) - tau_u) < 1e-10
    assert X[3] == pytest.approx(u_ss, rel=1e-6)
    assert np.all(X[4:] == 0.0)


def test_rk4_agrees_with_solve_ivp():
    vessel = CYBERSHIP2
    dist = Composite(
        (
            PaperSinusoid(amplitudes=(0.3, 0.1, 0.05), time_scale=0.5),
            Wind(speed=2.0, direction=1.0),
            Current(speed=0.1, direction=-0.5),
        )
    )
    dp = dist.sample(np.random.default_rng(7), vessel)
    tau = (1.0, 0.3)
    X0 = np.array([0.0, 0.0, 0.2, 0.2, 0.0, 0.0])
    dt, n = 0.02, 1000
    X = X0.copy()
    for k in range(n):
        X, _ = rk4_step(vessel, X, tau, k * dt, dt, dp)
    sol = solve_ivp(
        lambda t, y: state_derivative(vessel, y, tau, t, dp), (0, n * dt), X0, rtol=1e-11, atol=1e-12, method="DOP853"
    )
    np.testing.assert_allclose(X, sol.y[:, -1], rtol=1e-7, atol=1e-8)


def test_vessel_validation_names_parameter():
    with pytest.raises(ValueError, match="m11_rb"):
        DJP_MONOHULL.replace(m11_rb=-1.0)
    with pytest.raises(ValueError, match="X_u"):
        DJP_MONOHULL.replace(X_u=5.0)
    with pytest.raises(ValueError, match="tau_max"):
        DJP_MONOHULL.replace(tau_max=(1.0, -2.0))
    with pytest.raises(ValueError, match="vessel must be"):
        from usv_gym.vessels import get_vessel

        get_vessel("titanic")
    assert isinstance(DJP_MONOHULL.perturbed(1.1, 0.9), VesselParams)


def test_rk4_rejects_bad_dt():
    with pytest.raises(ValueError, match="dt"):
        rk4_step(DJP_MONOHULL, np.zeros(6), (0, 0), 0.0, 0.0)


def _paper_row():
    from usv_gym.dynamics import pack_vessel

    return pack_vessel(DJP_MONOHULL)[None, :]


def test_the_diagonal_linear_model_is_recognised_and_any_coupling_or_nonlinear_term_refused():
    from usv_gym import layout
    from usv_gym.dynamics import _diagonal_linear, pack_vessel
    from usv_gym.vessels import VESSELS

    assert _diagonal_linear(_paper_row(), 0)
    for name, vessel in VESSELS.items():  # the paper's plant is diagonal and linear; CyberShip II and the Otter not
        assert _diagonal_linear(pack_vessel(vessel)[None, :], 0) == (name in ("paper", "djp-monohull"))
    m = layout.VP_MINV
    dropped = [m + 1, m + 2, m + 3, m + 5, m + 6, m + 7, layout.VP_M23]
    dropped += [getattr(layout, f"VP_{c}") for c in ("X_UU", "X_UUU", "Y_VV", "Y_RV", "Y_R", "Y_VR", "Y_RR")]
    dropped += [getattr(layout, f"VP_{c}") for c in ("N_V", "N_VV", "N_RV", "N_VR", "N_RR")]
    for k in dropped:
        for value in (-1e-300, 2.0, np.nan):
            vp = _paper_row().copy()
            vp[0, k] = value
            assert not _diagonal_linear(vp, 0), (k, value)


def test_every_parameter_the_fast_path_accepts_changes_it_as_it_changes_the_general_path():
    """Derived from the data, not from _diagonal_linear's list: each of the packed row's fields is set in turn to a
    value it does not have; wherever the fast path still accepts the row, its derivatives must equal the general
    path's. A coefficient added to the general C(ν)ν, D(ν)ν or M⁻¹ but not to the fast path's checks would be
    dropped silently for a diagonal-M vessel: this fails then."""
    from usv_gym.disturbances import make_disturbance
    from usv_gym.disturbances._kernel import ENV_SCRATCH, prepare_step
    from usv_gym.dynamics import NVP, _diagonal_linear, derivatives_at

    base = _paper_row()
    dp = make_disturbance("current", DJP_MONOHULL, sea_state=3).sample(np.random.default_rng(2), DJP_MONOHULL)
    dp = dp[None, :]
    rng = np.random.default_rng(1)
    accepted = 0
    for k in range(NVP):
        vp = base.copy()
        vp[0, k] = 0.37 * (abs(vp[0, k]) + 1.0)
        if not _diagonal_linear(vp, 0):
            continue
        accepted += 1
        for _ in range(20):
            x, y, psi = rng.uniform(-100, 100, 3)
            u, v, r = 3.0 * rng.standard_normal(3)
            out = []
            for lin in (True, False):
                scratch = np.zeros((1, ENV_SCRATCH))
                prepare_step(dp, scratch, vp, 0, 1.0, 0.025, x, y, psi)
                args = (x, y, math.cos(psi), math.sin(psi), u, v, r, 1e4, 1e4, lin)
                out.append(derivatives_at(vp, dp, scratch, 0, 1.025, 1, *args))
            assert out[0] == out[1], k
    assert accepted >= 10  # the kept coefficients (M's diagonal, X_u, Y_v, N_r, ...) and the unused fields


@pytest.mark.parametrize("disturbance", ["paper", "current"])
def test_the_diagonal_linear_forces_equal_the_general_ones(disturbance):
    # derivatives_at with lin=True drops the terms whose coefficients are 0: equal numbers to the general path
    # (compared with ==, so a zero's sign may differ: 0 · r is −0.0 for r < 0 in the general sum, not in the fast one)
    # (the current exercises C(ν)ν, D(ν)ν at both ν_r and ν and the current's force report).
    from usv_gym.disturbances import make_disturbance
    from usv_gym.disturbances._kernel import ENV_SCRATCH, prepare_step
    from usv_gym.dynamics import _forces, derivatives_at

    vp = _paper_row()
    dp = make_disturbance(disturbance, DJP_MONOHULL, sea_state=3).sample(np.random.default_rng(2), DJP_MONOHULL)
    dp = dp[None, :]
    rng = np.random.default_rng(3)
    for _ in range(300):
        x, y, psi = rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(-4, 4)
        u, v, r = rng.choice([0.0, 1.0, 10.0]) * rng.standard_normal(3)
        assert _forces(vp, 0, True, u, v, r) == _forces(vp, 0, False, u, v, r)
        t = rng.uniform(0.0, 300.0)
        tau_u, tau_r = rng.uniform(-3e5, 3e5), rng.uniform(-2e6, 2e6)
        out = []
        for lin in (True, False):
            scratch = np.zeros((1, ENV_SCRATCH))
            prepare_step(dp, scratch, vp, 0, t, 0.025, x, y, psi)
            args = (x, y, math.cos(psi), math.sin(psi), u, v, r, tau_u, tau_r, lin)
            out.append(derivatives_at(vp, dp, scratch, 0, t + 0.025, 1, *args))
        assert out[0] == out[1]
