"""The simulator's physics against numbers and formulas this project did not produce.

Each test names its source. Reference models are written here from the published equations and
parameter tables (never from this package's code), and every comparison could fail.
"""

import math

import numpy as np
import pytest
from scipy import integrate, special

from usv_gym.disturbances import SEA_STATE_TABLE, Current, SeaState, Waves, Wind, jonswap, pack_waves, wave_fields
from usv_gym.disturbances._kernel import DP_CUR, DP_WIND, ENV_SCRATCH, NC, NG, NW, W_OM, W_P, W_PH, env_forces
from usv_gym.dynamics import pack_vessel, rk4_batch, state_derivative
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, OTTER

VESSELS = [DJP_MONOHULL, CYBERSHIP2]
G, RHO_W, RHO_A = 9.81, 1025.0, 1.226

# ---- published parameters --------------------------------------------------------------------------
# CyberShip II: Skjetne, Smogeli & Fossen (2004), "Modeling, identification, and adaptive maneuvering of
# CyberShip II", Modeling, Identification and Control 25(1), Tables 1–4 (23 parameters).
CS2 = dict(
    m=23.8, Iz=1.76, xg=0.046, Xud=-2.0, Yvd=-10.0, Yrd=0.0, Nvd=0.0, Nrd=-1.0,
    Xu=-0.72253, Xuu=-1.32742, Xuuu=-5.86643, Yv=-0.88965, Yvv=-36.47287, Yrv=-0.805, Yr=-7.250,
    Yvr=-0.845, Yrr=-3.450, Nv=0.03130, Nvv=3.95645, Nrv=0.130, Nr=-1.900, Nvr=0.080, Nrr=-0.750,
)  # fmt: skip
# Do, Jiang & Pan (2004), Automatica 40(6), "monohull ship": lumped M and linear D (the paper's eq. (2)).
DJP = dict(m11=1.2e5, m22=1.779e5, m33=6.36e7, d11=2.15e4, d22=1.47e5, d33=8.02e6)


def _cs2_published_nudot(nu, tau3, nu_c=(0.0, 0.0), params=None):
    """ν̇ of CyberShip II from Skjetne et al. (2004), eqs. (1)–(5), with an irrotational current per
    Fossen (2021), §10.3: M_RB ν̇ + C_RB(ν)ν + M_A ν̇_r + C_A(ν_r)ν_r + D(ν_r)ν_r = τ, ν̇_r = ν̇ − ν̇_c,
    ν̇_c = (r v_c, −r u_c, 0). Solved as (M_RB + M_A) ν̇ = τ − C_RB(ν)ν − C_A(ν_r)ν_r − D(ν_r)ν_r + M_A ν̇_c."""
    p = CS2 if params is None else params
    u, v, r = nu
    ur, vr = u - nu_c[0], v - nu_c[1]
    m, xg = p["m"], p["xg"]
    Mrb = np.array([[m, 0, 0], [0, m, m * xg], [0, m * xg, p["Iz"]]])
    Ma = -np.array([[p["Xud"], 0, 0], [0, p["Yvd"], p["Yrd"]], [0, p["Nvd"], p["Nrd"]]])
    Crb = np.array([[0, 0, -m * (xg * r + v)], [0, 0, m * u], [m * (xg * r + v), -m * u, 0]])
    c13 = p["Yvd"] * vr + 0.5 * (p["Nvd"] + p["Yrd"]) * r
    Ca = np.array([[0, 0, c13], [0, 0, -p["Xud"] * ur], [-c13, p["Xud"] * ur, 0]])
    aur, avr, ar = abs(ur), abs(vr), abs(r)
    D = -np.array(
        [
            [p["Xu"] + p["Xuu"] * aur + p["Xuuu"] * ur * ur, 0, 0],
            [0, p["Yv"] + p["Yvv"] * avr + p["Yrv"] * ar, p["Yr"] + p["Yvr"] * avr + p["Yrr"] * ar],
            [0, p["Nv"] + p["Nvv"] * avr + p["Nrv"] * ar, p["Nr"] + p["Nvr"] * avr + p["Nrr"] * ar],
        ]
    )
    nur = np.array([ur, vr, r])
    nudot_c = np.array([r * nu_c[1], -r * nu_c[0], 0.0])
    rhs = tau3 - Crb @ np.asarray(nu) - Ca @ nur - D @ nur + Ma @ nudot_c
    return np.linalg.solve(Mrb + Ma, rhs)


def _random_state(rng, vessel):
    U, L = vessel.u_design, vessel.length
    return np.array([*rng.normal(0, 10, 2), rng.uniform(-3, 3), *rng.normal(0, U, 2), rng.normal(0, U / L)])


def test_cybership2_derivative_equals_published_model():
    """Skjetne et al. (2004): the kernel's ν̇ equals the published model at 500 random states and inputs."""
    rng = np.random.default_rng(11)
    for _ in range(500):
        X = _random_state(rng, CYBERSHIP2)
        tau = rng.uniform(-1, 1, 2) * CYBERSHIP2.tau_max
        got = state_derivative(CYBERSHIP2, X, tau)
        want = _cs2_published_nudot(X[3:], np.array([tau[0], 0.0, tau[1]]))
        np.testing.assert_allclose(got[3:], want, rtol=1e-11, atol=1e-13)
        c, s = math.cos(X[2]), math.sin(X[2])
        np.testing.assert_allclose(got[:3], [c * X[3] - s * X[4], s * X[3] + c * X[4], X[5]], rtol=1e-14)


def test_cybership2_in_a_current_equals_fossen_10_3():
    """Fossen (2021) §10.3 with M_RB, M_A kept apart (the M_A ν̇_c term included) on the published CyberShip II."""
    rng = np.random.default_rng(12)
    for _ in range(200):
        V, beta = rng.uniform(0.05, 0.3), rng.uniform(-math.pi, math.pi)
        dp = Current(speed=V, direction=beta, speed_std=0.0, direction_std=0.0).sample(rng, CYBERSHIP2)
        X = _random_state(rng, CYBERSHIP2)
        tau = rng.uniform(-1, 1, 2) * CYBERSHIP2.tau_max
        nu_c = (V * math.cos(beta - X[2]), V * math.sin(beta - X[2]))
        want = _cs2_published_nudot(X[3:], np.array([tau[0], 0.0, tau[1]]), nu_c)
        np.testing.assert_allclose(state_derivative(CYBERSHIP2, X, tau, 0.0, dp)[3:], want, rtol=1e-9, atol=1e-12)


def test_paper_vessel_calm_water_equals_do_jiang_pan_eq2():
    """Do, Jiang & Pan (2004) / the paper's eq. (2): M ν̇ + C(ν)ν + Dν = τ with the lumped diagonal M and
    C(ν)ν = (−m22 v r, m11 u r, (m22 − m11) u v)."""
    p = DJP
    rng = np.random.default_rng(13)
    for _ in range(200):
        X = _random_state(rng, DJP_MONOHULL)
        tau = rng.uniform(-1, 1, 2) * DJP_MONOHULL.tau_max
        u, v, r = X[3:]
        want = [
            (tau[0] + p["m22"] * v * r - p["d11"] * u) / p["m11"],
            (-p["m11"] * u * r - p["d22"] * v) / p["m22"],
            (tau[1] - (p["m22"] - p["m11"]) * u * v - p["d33"] * r) / p["m33"],
        ]
        np.testing.assert_allclose(state_derivative(DJP_MONOHULL, X, tau)[3:], want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("m", [0.7 * DJP["m11"], DJP["m11"]])
def test_paper_vessel_split_into_rigid_body_and_added_mass_does_not_matter(m):
    """Any physical split of the lumped M (M_RB = diag(m, m, I_z), M_A the rest) gives the same motion,
    in a current too: evaluate Fossen (2021) §10.3 with that split, independently of the kernel."""
    p = DJP
    Mrb = np.diag([m, m, 0.6 * p["m33"]])
    Ma = np.diag([p["m11"], p["m22"], p["m33"]]) - Mrb
    rng = np.random.default_rng(14)
    for _ in range(100):
        V, beta = rng.uniform(0.2, 1.0), rng.uniform(-math.pi, math.pi)
        dp = Current(speed=V, direction=beta, speed_std=0.0, direction_std=0.0).sample(rng, DJP_MONOHULL)
        X = _random_state(rng, DJP_MONOHULL)
        tau = rng.uniform(-1, 1, 2) * DJP_MONOHULL.tau_max
        u, v, r = X[3:]
        uc, vc = V * math.cos(beta - X[2]), V * math.sin(beta - X[2])
        ur, vr = u - uc, v - vc
        crb = np.array([-Mrb[1, 1] * v * r, Mrb[0, 0] * u * r, 0.0])  # m11_rb = m22_rb: no u v moment
        ca = np.array([-Ma[1, 1] * vr * r, Ma[0, 0] * ur * r, (Ma[1, 1] - Ma[0, 0]) * ur * vr])
        d = np.array([p["d11"] * ur, p["d22"] * vr, p["d33"] * r])
        rhs = np.array([tau[0], 0.0, tau[1]]) - crb - ca - d + Ma @ np.array([r * vc, -r * uc, 0.0])
        want = np.linalg.solve(Mrb + Ma, rhs)
        np.testing.assert_allclose(state_derivative(DJP_MONOHULL, X, tau, 0.0, dp)[3:], want, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("vessel", VESSELS, ids=lambda v: v.name)
def test_reported_environmental_force_is_what_a_ground_velocity_model_needs(vessel):
    """τ_env (the force an ideal observer of M ν̇ + C(ν)ν + D(ν)ν = τ + τ_env estimates) in a current, with
    M, C, D from the published models ([SSF04] for CyberShip II, [DJP04] eq. (2) for the paper vessel)
    and ν̇ from the kernel: τ_env = M ν̇ + C(ν)ν + D(ν)ν − τ."""
    from usv_gym.dynamics import derivatives

    rng = np.random.default_rng(15)
    vp, scratch = pack_vessel(vessel)[None, :], np.zeros((1, ENV_SCRATCH))
    for _ in range(50):
        V, beta = rng.uniform(0.1, 0.4) * vessel.u_design, rng.uniform(-math.pi, math.pi)
        dp = Current(speed=V, direction=beta, speed_std=0.0, direction_std=0.0).sample(rng, vessel)
        X = _random_state(rng, vessel)
        tau = rng.uniform(-1, 1, 2) * vessel.tau_max
        out = derivatives(vp, dp[None, :], scratch, 0, 0.0, *X, *tau)
        nudot, tau_env = np.array(out[3:6]), np.array(out[6:9])
        tau3 = np.array([tau[0], 0.0, tau[1]])
        if vessel is CYBERSHIP2:
            p = CS2
            M = np.array([[p["m"] - p["Xud"], 0, 0], [0, p["m"] - p["Yvd"], p["m"] * p["xg"] - p["Yrd"]],
                          [0, p["m"] * p["xg"] - p["Nvd"], p["Iz"] - p["Nrd"]]])  # fmt: skip
            calm = _cs2_published_nudot(X[3:], tau3)  # M⁻¹(τ − C(ν)ν − D(ν)ν)
            want = M @ (nudot - calm)
        else:
            p, (u, v, r) = DJP, X[3:]
            c_d = np.array([-p["m22"] * v * r + p["d11"] * u, p["m11"] * u * r + p["d22"] * v,
                            (p["m22"] - p["m11"]) * u * v + p["d33"] * r])  # fmt: skip
            want = np.diag([p["m11"], p["m22"], p["m33"]]) @ nudot + c_d - tau3
        np.testing.assert_allclose(tau_env, want, rtol=1e-8, atol=1e-9 * np.abs(tau3).max())


def test_rigid_body_must_be_physical():
    with pytest.raises(ValueError, match="m22_rb must equal m11_rb"):
        DJP_MONOHULL.replace(m22_rb=1.779e5)


# ---- Galilean invariance (Fossen 2021, Property 10.1) ------------------------------------------------


def _simulate(vessel, X0, tau, dt, n, dp=None):
    """n RK4 steps of length dt [s] from X0 under constant τ; returns the (n + 1, 6) trajectory."""
    st = np.array(X0, dtype=float).reshape(1, 6)
    vp = pack_vessel(vessel)[None, :]
    dpp = (np.zeros_like(SeaState(0).sample(None, vessel)) if dp is None else dp)[None, :]
    ta, te = np.array(tau, dtype=float).reshape(1, 2), np.zeros((1, 3))
    out = [st[0].copy()]
    for k in range(n):
        rk4_batch(st, ta, np.array([k * dt]), dt, vp, dpp, te)
        out.append(st[0].copy())
    return np.array(out)


# (vessel, dt [s], steps, current speed [m/s]): 300 s on the paper vessel, 120 s on CyberShip II
GALILEO = [(DJP_MONOHULL, 0.1, 3000, 0.5), (CYBERSHIP2, 0.05, 2400, 0.1)]


@pytest.mark.parametrize(("vessel", "dt", "n", "V"), GALILEO, ids=lambda x: getattr(x, "name", ""))
def test_motion_relative_to_a_constant_current_is_the_calm_water_motion(vessel, dt, n, V):
    """Fossen (2021), Property 10.1: in a constant irrotational current V_c, η(t) = η_calm(t) + V_c t and
    ν_r(t) = ν_calm(t), for a turning vessel with the current across its heading (to 1e-6 L)."""
    L, U = vessel.length, vessel.u_design
    psi0, beta = 0.3, 0.3 + math.pi / 2  # current on the beam at the start; the vessel then turns through it
    tau = (0.4 * vessel.tau_max[0], 0.3 * vessel.tau_max[1])
    nu_r0 = np.array([0.8 * U, 0.05 * U, 0.2 * U / L])
    calm = _simulate(vessel, [0.0, 0.0, psi0, *nu_r0], tau, dt, n)
    assert abs(calm[-1, 2] - psi0) > math.pi  # it really turns (more than half a circle)
    dp = Current(speed=V, direction=beta, speed_std=0.0, direction_std=0.0).sample(np.random.default_rng(0), vessel)
    nu_c0 = V * np.array([math.cos(beta - psi0), math.sin(beta - psi0), 0.0])
    cur = _simulate(vessel, [0.0, 0.0, psi0, *(nu_r0 + nu_c0)], tau, dt, n, dp)
    t = dt * np.arange(n + 1)
    drift = V * np.stack([np.cos(beta) * t, np.sin(beta) * t], axis=1)
    np.testing.assert_allclose(cur[:, :2] - drift, calm[:, :2], rtol=0, atol=1e-6 * L)
    np.testing.assert_allclose(cur[:, 2], calm[:, 2], rtol=0, atol=1e-9)
    psi = cur[:, 2]
    nu_c = V * np.stack([np.cos(beta - psi), np.sin(beta - psi)], axis=1)
    np.testing.assert_allclose(cur[:, 3:5] - nu_c, calm[:, 3:5], rtol=0, atol=1e-7 * U)


@pytest.mark.parametrize("vessel", VESSELS, ids=lambda v: v.name)
def test_vessel_drifting_with_the_water_keeps_its_heading(vessel):
    """ν_r = 0 in a constant current: no force, so the vessel drifts with the water, heading unchanged
    (the old paper-vessel model turned it with a spurious (m11 − m22) u v moment)."""
    V, beta, psi0 = 0.3 * vessel.u_design, 1.0, 0.2  # current 46° off the bow
    dp = Current(speed=V, direction=beta, speed_std=0.0, direction_std=0.0).sample(np.random.default_rng(0), vessel)
    X0 = [5.0, -3.0, psi0, V * math.cos(beta - psi0), V * math.sin(beta - psi0), 0.0]
    dt = 0.1 if vessel is DJP_MONOHULL else 0.02
    traj = _simulate(vessel, X0, (0.0, 0.0), dt, 1500, dp)
    assert np.max(np.abs(traj[:, 2] - psi0)) < 1e-12
    assert np.max(np.abs(traj[:, 5])) < 1e-14
    t = dt * 1500
    np.testing.assert_allclose(traj[-1, :2], [5.0 + V * math.cos(beta) * t, -3.0 + V * math.sin(beta) * t], atol=1e-9)


# ---- waves ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("hs", "tp", "gamma"), [(2.5, 8.0, 3.3), (3.25, 9.7, 1.0), (0.02, 1.1, 2.0)])
def test_jonswap_shape_equals_wavespectra(hs, tp, gamma):
    """JONSWAP against `wavespectra` (Hasselmann et al. 1973, scaled to 4√m0 = H_s): same spectrum to 0.5 %
    of its peak. wavespectra's E(f) [m²/Hz] is converted to S(ω) = E(f)/(2π)."""
    wsf = pytest.importorskip("wavespectra.construct.frequency")
    fp = 1.0 / tp
    f = np.linspace(0.3 * fp, 6.0 * fp, 3000)
    ours = jonswap(2 * math.pi * f, hs, tp, gamma)
    theirs = np.asarray(wsf.jonswap(freq=f, fp=fp, gamma=gamma, hs=hs)) / (2 * math.pi)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=5e-3 * theirs.max())
    assert 4 * math.sqrt(integrate.trapezoid(ours, 2 * math.pi * f)) == pytest.approx(hs, rel=5e-3)


def test_wave_amplitudes_realise_the_significant_height():
    """The realisation's elevation variance Σ a_j²/2 is (H_s/4)² (definition of H_s = 4√m0). The amplitudes
    are recovered from the stored pressure factor P = ρ g a (1 − e^{−kT})/k (depth integral of ρ g a e^{kz})."""
    for vessel in VESSELS:
        dp = Waves(hs=2.0 * vessel.scale, tp=8.0 * math.sqrt(vessel.scale)).sample(np.random.default_rng(4), vessel)
        w = wave_fields(dp).T
        P, om, k = w[:, 0], w[:, 1], w[:, 2]
        np.testing.assert_allclose(k, om**2 / G, rtol=1e-14)  # deep-water dispersion
        a = P * k / (RHO_W * G * (1 - np.exp(-k * vessel.draft)))
        assert 0.5 * np.sum(a**2) == pytest.approx((2.0 * vessel.scale / 4) ** 2, rel=1e-12)


def _single_component(vessel, a, omega, beta, phase):
    """A wave disturbance vector with one component of amplitude a [m], ω [rad/s], direction β [rad]."""
    dp = Waves(hs=1.0, tp=8.0, spreading=0.0, direction=beta).sample(np.random.default_rng(0), vessel)
    k = omega**2 / G
    P = np.zeros(NW)
    P[0] = RHO_W * G * a * (1 - math.exp(-k * vessel.draft)) / k  # the others have P = 0, no drift
    pack_waves(dp, P, omega, k, beta, phase, 0.0)
    return dp


def _froude_krylov_by_quadrature(vessel, a, omega, beta, phase, t, x, y, psi, n=48):
    """−∮ p n dS over the four vertical faces of each hull's box L × b × T (b the beam of one hull; two hulls at
    y = ±spacing/2 for a catamaran), p = ρ g a e^{kz} cos θ the undisturbed linear wave pressure (Airy), by
    Gauss–Legendre quadrature, times C_b = ∇/(n L b T) with ∇ = m/ρ (the model's hull: boxes holding the
    displaced volume; or the vessel's declared wave_block_coefficient); body axes x forward, y starboard."""
    k = omega**2 / G
    L, T = vessel.length, vessel.draft
    b = vessel.hull_beam if vessel.hulls == 2 else vessel.beam
    centres = (-0.5 * vessel.hull_spacing, 0.5 * vessel.hull_spacing) if vessel.hulls == 2 else (0.0,)
    gx, gw = np.polynomial.legendre.leggauss(n)
    z = -T / 2 * (gx + 1)  # depth nodes on [−T, 0]
    wz = T / 2 * gw
    c, s = math.cos(psi), math.sin(psi)

    def pressure(xb, yb):  # (n along, n depth)
        xe = x + c * xb - s * yb
        ye = y + s * xb + c * yb
        th = omega * t - k * (xe * math.cos(beta) + ye * math.sin(beta)) + phase
        return RHO_W * G * a * np.exp(k * z)[None, :] * np.cos(th)[:, None]

    X = Y = N = 0.0
    for yc in centres:
        for side in (1.0, -1.0):
            yb = yc + b / 2 * gx  # bow (side = +1, normal +x) and stern faces
            f = -side * (pressure(np.full(n, side * L / 2), yb) * wz[None, :]).sum(1) * (b / 2 * gw)
            X += f.sum()
            N += -(yb * f).sum()  # N = x F_y − y F_x
            xb = L / 2 * gx  # starboard (side = +1, normal +y) and port faces
            f = -side * (pressure(xb, np.full(n, yc + side * b / 2)) * wz[None, :]).sum(1) * (L / 2 * gw)
            Y += f.sum()
            N += (xb * f).sum()
    cb = vessel.wave_block_coefficient or (vessel.m11_rb / RHO_W) / (len(centres) * L * b * T)  # a declared override
    return cb * np.array([X, Y, N])


FK_VESSELS = [*VESSELS, DJP_MONOHULL.replace(name="djp-physical", wave_block_coefficient=0.0), OTTER]


@pytest.mark.parametrize("vessel", FK_VESSELS, ids=lambda v: v.name)
def test_froude_krylov_force_equals_pressure_integration(vessel):
    """The hull Froude–Krylov force and moment (kernel) equal a direct quadrature of the incident
    wave pressure over the hulls (Faltinsen 1990, §3: the Froude–Krylov force is −∫ p n dS)."""
    rng = np.random.default_rng(21)
    sc = math.sqrt(vessel.scale)
    vp = pack_vessel(vessel)[None, :]
    scratch = np.zeros((1, ENV_SCRATCH))
    for _ in range(20):
        a, omega = 0.5 * vessel.scale, rng.uniform(0.4, 1.6) / sc
        if vessel.hulls == 2:  # a small craft: waves as short as 1.3 L, where the hulls' interference matters
            omega = rng.uniform(0.4, 5.0)
        beta, phase, psi = rng.uniform(-math.pi, math.pi, 3)
        t, x, y = rng.uniform(0, 100) * sc, *rng.normal(0, 20 * vessel.length, 2)
        dp = _single_component(vessel, a, omega, beta, phase)
        got = np.array(env_forces(dp[None, :], scratch, vp, 0, t, x, y, psi, 0.0, 0.0)[:3])
        want = _froude_krylov_by_quadrature(vessel, a, omega, beta, phase, t, x, y, psi)
        scale = RHO_W * G * a * vessel.length * vessel.draft
        np.testing.assert_allclose(got[:2], want[:2], rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(got[2], want[2], rtol=0, atol=1e-9 * scale * vessel.length)


@pytest.mark.parametrize("vessel", FK_VESSELS, ids=lambda v: v.name)
def test_froude_krylov_near_head_and_beam_seas(vessel):
    """As above where one of the hull's half wavenumber products ½ k L cos μ, ½ k b sin μ is tiny (the
    kernel's series branch of sin z / z): waves from 0°, 180°, 90° and just off them."""
    sc = math.sqrt(vessel.scale)
    vp, scratch = pack_vessel(vessel)[None, :], np.zeros((1, ENV_SCRATCH))
    a, omega, psi = 0.5 * vessel.scale, 1.1 / sc, 0.3
    k = omega**2 / G
    b = vessel.hull_beam if vessel.hulls == 2 else vessel.beam
    off_head = math.asin(2 * 5e-4 / (k * b))  # ½ k b sin μ = 5e-4
    off_beam = math.acos(2 * 5e-4 / (k * vessel.length))  # ½ k L cos μ = 5e-4
    for mu in (0.0, math.pi, math.pi / 2, off_head, -off_head, off_beam, math.pi - off_beam):
        dp = _single_component(vessel, a, omega, psi + mu, 0.7)
        got = np.array(env_forces(dp[None, :], scratch, vp, 0, 2.0 * sc, 1.0, -2.0, psi, 0.0, 0.0)[:3])
        want = _froude_krylov_by_quadrature(vessel, a, omega, psi + mu, 0.7, 2.0 * sc, 1.0, -2.0, psi)
        scale = RHO_W * G * a * vessel.length * vessel.draft
        np.testing.assert_allclose(got[:2], want[:2], rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(got[2], want[2], rtol=0, atol=1e-10 * scale * vessel.length)


@pytest.mark.parametrize("mu", [0.0, 0.6, math.pi / 2, 2.4, -1.0])
def test_mean_drift_on_a_deep_wall_sided_hull_equals_the_reflection_formula(mu):
    """Mean wave drift of a fully reflecting wall: ½ ρ g a² sin²θ per unit length, θ the angle between the
    wave direction and the wall, pushing along the waves (Longuet-Higgins 1977; Faltinsen 1990, §5). For a
    deep box in long-crested waves of H_s (Σ a_j² = H_s²/8): X̄ = ρ g B H_s²/16 cos μ|cos μ|,
    Ȳ = ρ g L H_s²/16 sin μ|sin μ|, N̄ = 0. First-order forces are switched off (P = 0)."""
    vessel = DJP_MONOHULL.replace(draft=5000.0)  # 2kT > 200 for every component: full reflection
    hs, psi = 3.0, 0.4
    dp = Waves(hs=hs, tp=8.0, spreading=0.0, direction=psi + mu).sample(np.random.default_rng(5), vessel)
    wave_fields(dp)[W_P] = 0.0  # P = 0: drift only
    f = env_forces(dp[None, :], np.zeros((1, ENV_SCRATCH)), pack_vessel(vessel)[None, :], 0, 37.0, 3.0, -2.0, psi, 0, 0)
    q = RHO_W * G * hs**2 / 16
    c, s = math.cos(mu), math.sin(mu)
    np.testing.assert_allclose(f[:3], [q * vessel.beam * c * abs(c), q * vessel.length * s * abs(s), 0.0],
                               rtol=1e-9, atol=1e-9 * q * vessel.length)  # fmt: skip


def test_drift_force_falls_with_draft():
    """Less reflection from a shallower hull: the beam-sea drift grows with draft toward the wall value."""
    ys = []
    for T in (0.2, 0.8, 3.0, 5000.0):
        v = DJP_MONOHULL.replace(draft=T)
        dp = Waves(hs=3.0, tp=8.0, spreading=0.0, direction=math.pi / 2).sample(np.random.default_rng(5), v)
        wave_fields(dp)[W_P] = 0.0
        ys.append(env_forces(dp[None, :], np.zeros((1, ENV_SCRATCH)), pack_vessel(v)[None, :], 0, 0, 0, 0, 0, 0, 0)[1])
    assert 0 < ys[0] < ys[1] < ys[2] < ys[3]
    assert ys[3] == pytest.approx(RHO_W * G * 9.0 / 16 * DJP_MONOHULL.length, rel=1e-9)


# ---- wind --------------------------------------------------------------------------------------------


def _harris(f, u10, L=1800.0, kappa=0.0026):
    """Harris (1971) gust spectrum S(f) = 4 κ L U10 / (2 + (L f/U10)²)^{5/6} [m²/s²/Hz] (Fossen 2021, §10.1)."""
    return 4 * kappa * L * u10 / (2 + (L * f / u10) ** 2) ** (5 / 6)


def test_harris_integral_closed_form():
    """∫₀^∞ S df = 4 κ U10² 2^{−1/3} √π Γ(1/3)/(2 Γ(5/6)) (substitute x = L f/U10): checks the quadrature used below."""
    u10 = 10.0
    closed = (
        4 * 0.0026 * u10**2 * 2 ** (-1 / 3) * math.sqrt(math.pi) * special.gamma(1 / 3) / (2 * special.gamma(5 / 6))
    )
    num = integrate.quad(_harris, 0, np.inf, args=(u10,), limit=200)[0]
    assert num == pytest.approx(closed, rel=1e-8)


def test_wind_coefficients_follow_fossen_blendermann_form():
    """Fossen (2021), §10.1 (fitted to Blendermann's 1994 wind-tunnel data for merchant ships):
    C_X = −c_x cos γ, C_Y = c_y sin γ, C_N = c_n sin 2γ, γ = −atan2(v_rw, u_rw), with c_x ∈ [0.50, 0.90],
    c_y ∈ [0.70, 0.95], c_n ∈ [0.05, 0.20]. The kernel's loads, divided by ½ ρ_a V_rw² and the areas, must
    have this shape and peaks inside those ranges; a wind from the starboard bow pushes the bow to port."""
    v = DJP_MONOHULL
    V = 12.0
    vp, scratch = pack_vessel(v)[None, :], np.zeros((1, ENV_SCRATCH))
    peaks = np.zeros(3)
    for toward in np.linspace(-math.pi, math.pi, 73):
        dp = Wind(speed=V, direction=toward, gusts=False).sample(np.random.default_rng(0), v)
        psi, u, vv = 0.3, 1.5, -0.4  # moving vessel: the relative wind is what counts
        f = np.array(env_forces(dp[None, :], scratch, vp, 0, 0.0, 0, 0, psi, u, vv)[:3])
        uw, vw = V * math.cos(toward - psi), V * math.sin(toward - psi)
        urw, vrw = u - uw, vv - vw
        gamma = -math.atan2(vrw, urw)
        q = 0.5 * RHO_A * (urw**2 + vrw**2)
        C = f / (q * np.array([v.area_frontal, v.area_lateral, v.area_lateral * v.length]))
        np.testing.assert_allclose(C, [-0.7 * math.cos(gamma), 0.8 * math.sin(gamma), 0.1 * math.sin(2 * gamma)],
                                   rtol=0, atol=1e-12)  # fmt: skip
        peaks = np.maximum(peaks, np.abs(C))
    assert 0.50 <= peaks[0] <= 0.90 and 0.70 <= peaks[1] <= 0.95 and 0.05 <= peaks[2] <= 0.20
    # wind from 45° on the starboard bow, vessel at rest heading 0: blowing toward −x, −y (body y to starboard)
    dp = Wind(speed=V, direction=-3 * math.pi / 4, gusts=False).sample(np.random.default_rng(0), v)
    f = env_forces(dp[None, :], scratch, vp, 0, 0.0, 0, 0, 0.0, 0.0, 0.0)
    assert f[0] < 0 and f[1] < 0 and f[2] < 0  # pushed back, to port, bow to port (leeward)


# ---- sea-state table --------------------------------------------------------------------------------

# Bales (1983), open-ocean North Atlantic: (H_s mean [m], wind mean [kn] at 19.5 m, T_p most probable [s],
# T_p 5–95 % range [s]); sea states 2–6.
BALES = {2: (0.3, 8.5, 7.5, (3.3, 12.8)), 3: (0.88, 13.5, 7.5, (5.0, 14.8)), 4: (1.88, 19.0, 8.8, (6.1, 15.2)),
         5: (3.25, 24.5, 9.7, (8.3, 15.5)), 6: (5.0, 37.5, 12.4, (9.8, 16.2))}  # fmt: skip


@pytest.mark.parametrize("level", sorted(BALES))
def test_sea_state_table_is_bales_1983(level):
    hs, wind_kn, tp, tp_range = BALES[level]
    row = SEA_STATE_TABLE[level]
    assert row["hs"] == hs and row["tp"] == tp
    assert tuple(row["tp_range"]) == tp_range and tp_range[0] <= row["tp"] <= tp_range[1]
    # wind at 19.5 m converted to 10 m by the source's 1/7 power law: V10 = V19.5 (10/19.5)^{1/7} ≈ 0.909 V19.5
    assert row["wind"] == pytest.approx(wind_kn * 0.514444 * 0.90905, rel=1e-4)
    # DNV-RP-C205 §3.5.5.5: T_p/√H_s ≥ 5 → γ = 1 (Pierson–Moskowitz) for every open-ocean most probable period
    assert tp / math.sqrt(hs) >= 5 and row["gamma"] == 1.0
    w = SeaState(level).parts(DJP_MONOHULL, 0.0)[0]
    assert (w.hs, w.tp, w.gamma) == (hs, tp, 1.0)


# Bales (1983) ranges: H_s [m] and sustained wind at 19.5 m [kn], sea states 1 (row "0–1") to 6.
BALES_RANGES = {1: ((0.0, 0.1), (0, 6)), 2: ((0.1, 0.5), (7, 10)), 3: ((0.5, 1.25), (11, 16)),
                4: ((1.25, 2.5), (17, 21)), 5: ((2.5, 4.0), (22, 27)), 6: ((4.0, 6.0), (28, 47))}  # fmt: skip


@pytest.mark.parametrize("level", sorted(BALES_RANGES))
def test_sea_state_ranges_are_bales_1983(level):
    hs_range, wind_kn = BALES_RANGES[level]
    row = SEA_STATE_TABLE[level]
    assert tuple(row["hs_range"]) == hs_range and hs_range[0] <= row["hs"] <= hs_range[1]
    np.testing.assert_allclose(row["wind_range"], np.array(wind_kn) * 0.514444 * (10 / 19.5) ** (1 / 7), rtol=1e-5)
    assert row["wind_19_5"] == pytest.approx(0.5 * sum(wind_kn) * 0.514444, rel=0.2)  # mean inside the range


def test_sea_state_table_matches_docs_physics_md():
    """The sea-state table in docs/physics.md (the stated project assumptions: the current per sea state)
    is what the code uses, at full scale and Froude-scaled for CyberShip II."""
    import pathlib

    text = (pathlib.Path(__file__).resolve().parent.parent / "docs" / "physics.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.split("|")[1].strip().isdigit()]
    assert len(rows) == 7
    for ln in rows:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        lvl = int(cells[0])
        row = SEA_STATE_TABLE[lvl]
        assert float(cells[1].split()[0]) == row["hs"]
        assert float(cells[-1].split()[0]) == row["current"]
        if lvl:
            assert float(cells[4]) == pytest.approx(row["wind"], abs=0.006)
            assert float(cells[2].split()[0]) == pytest.approx(row["tp"], abs=0.006)
            cur = SeaState(lvl).parts(CYBERSHIP2, 0.0)[2]
            assert cur.speed == pytest.approx(row["current"] * math.sqrt(CYBERSHIP2.scale), rel=1e-12)
            assert cur.time_constant == pytest.approx(300.0 * math.sqrt(CYBERSHIP2.scale), rel=1e-12)


def test_sea_state_1_is_a_fully_developed_sea_for_its_wind():
    """The table gives no period for sea state 0–1: Pierson–Moskowitz, ω_p = 0.877 g/U_19.5 with 3 kn, whose
    H_s = 0.21 U_19.5²/g (Pierson & Moskowitz 1964) matches the table's 0.05 m."""
    u = 3 * 0.514444
    row = SEA_STATE_TABLE[1]
    assert row["tp"] == pytest.approx(2 * math.pi * u / (0.877 * G), rel=1e-4)
    assert 0.21 * u**2 / G == pytest.approx(row["hs"], rel=0.05)


def test_dnv_gamma_rule():
    """DNV-RP-C205 §3.5.5.5: γ = 5 for T_p/√H_s ≤ 3.6, exp(5.75 − 1.15 T_p/√H_s) for 3.6 < T_p/√H_s < 5, else 1;
    the rule is continuous at 5 (exactly) and at 3.6 (to 0.1 %)."""
    from usv_gym.disturbances import dnv_gamma

    assert dnv_gamma(4.0, 3.0 * 2.0) == 5.0  # ratio 3.0
    assert dnv_gamma(4.0, 4.0 * 2.0) == pytest.approx(math.exp(5.75 - 1.15 * 4.0), rel=1e-12)  # 3.158
    assert dnv_gamma(1.0, 4.5) == pytest.approx(math.exp(5.75 - 1.15 * 4.5), rel=1e-12)
    assert dnv_gamma(2.25, 7.5) == 1.0  # ratio 5
    assert dnv_gamma(1.0, 4.999999) == pytest.approx(1.0, abs=1e-5)
    assert dnv_gamma(1.0, 3.6000001) == pytest.approx(5.0, rel=1e-3)


def test_wave_mean_period_follows_dnv():
    """Spectral mean period T1 = 2π m0/m1 of the realised waves (mean over 200 realisations) against
    DNV-RP-C205 §3.5.5: T1/T_p = 0.7303 + 0.04936 γ − 0.006556 γ² + 0.000361 γ³ (full spectrum; the
    realisation spans 0.6–3 ω_p, which lengthens T1 by a few per cent), for γ = 1 and 3.3, and the
    band-limited value from `wavespectra` to 1 %."""
    wsf = pytest.importorskip("wavespectra.construct.frequency")
    for gamma in (1.0, 3.3):
        tp, hs = 9.7, 3.25
        t1 = []
        for seed in range(200):
            dp = Waves(hs=hs, tp=tp, gamma=gamma).sample(np.random.default_rng(seed), DJP_MONOHULL)
            w = wave_fields(dp).T
            a = w[:, 0] * w[:, 2] / (RHO_W * G * (1 - np.exp(-w[:, 2] * DJP_MONOHULL.draft)))
            t1.append(2 * math.pi * np.sum(a**2) / np.sum(a**2 * w[:, 1]))
        dnv = tp * (0.7303 + 0.04936 * gamma - 0.006556 * gamma**2 + 0.000361 * gamma**3)
        assert 1.0 < np.mean(t1) / dnv < 1.05
        f = np.linspace(0.6 / tp, 3.0 / tp, 4000)
        e = np.asarray(wsf.jonswap(freq=f, fp=1 / tp, gamma=gamma, hs=hs))
        band = integrate.trapezoid(e, f) / integrate.trapezoid(e * f, f)
        assert np.mean(t1) == pytest.approx(band, rel=0.01)


def test_current_is_a_first_order_gauss_markov_process():
    """Fossen (2021) §10.3: V̇_c = −μ V_c + w, whose autocorrelation is σ² e^{−μ|τ|} (μ = 1/T). The
    realisations (mean over 400) have variance σ² exactly and autocorrelation at lag T equal to the
    Lorentzian spectrum's over the modelled band 0.05–20 μ (≈ e^{−1}); the kernel's current is the mean
    plus that sum."""
    T, sigma = 300.0, 0.05
    mu = 1 / T
    S = lambda w: mu / (mu**2 + w**2)  # noqa: E731
    band = integrate.quad(lambda w: S(w) * math.cos(w * T), 0.05 * mu, 20 * mu, limit=400)[0]
    expected = band / integrate.quad(S, 0.05 * mu, 20 * mu)[0]
    assert abs(expected - math.exp(-1)) < 0.02
    rho = []
    for seed in range(400):
        dp = Current(speed=0.3, direction=0.0, speed_std=sigma).sample(np.random.default_rng(seed), DJP_MONOHULL)
        amp, om = (dp[DP_CUR + 4 + i : DP_CUR + 4 + 3 * NC : 3] for i in (0, 1))
        assert 0.5 * np.sum(amp**2) == pytest.approx(sigma**2, rel=1e-12)
        rho.append(np.sum(amp**2 * np.cos(om * T)) / np.sum(amp**2))
    assert np.mean(rho) == pytest.approx(expected, abs=0.03)  # 4 components: ±0.02 discretisation bias
    real = Current(speed=0.3, direction=0.4, speed_std=sigma, direction_std=0.1).realise(
        np.random.default_rng(1), DJP_MONOHULL
    )
    p = real.params
    amp, om, ph = (p[DP_CUR + 4 + i : DP_CUR + 4 + 3 * NC : 3] for i in (0, 1, 2))
    bamp, bom, bph = (p[DP_CUR + 4 + 3 * NC + i : DP_CUR + 4 + 6 * NC : 3] for i in (0, 1, 2))
    assert 0.5 * np.sum(bamp**2) == pytest.approx(0.1**2, rel=1e-12)
    for t in np.linspace(0, 3000, 25):
        V = 0.3 + np.sum(amp * np.sin(om * t + ph))
        beta = 0.4 + np.sum(bamp * np.sin(bom * t + bph))  # direction the water flows toward
        psi = 0.4
        np.testing.assert_allclose(
            real.current(t, [0, 0, psi, 0, 0, 0]), [V * math.cos(beta - psi), V * math.sin(beta - psi)], atol=1e-12
        )


def test_random_phases_are_uniform():
    """Random-phase realisations (stationary Gaussian processes) need phases uniform on [0, 2π): pooled over
    seeds, the waves', gusts' and current's phases pass a Kolmogorov–Smirnov test against U(0, 2π)."""
    from scipy import stats

    pools = {"waves": [], "wind": [], "current": []}
    for seed in range(300):
        dp = SeaState(4).sample(np.random.default_rng(seed), DJP_MONOHULL)
        pools["waves"].append(wave_fields(dp)[W_PH])
        pools["wind"].append(dp[DP_WIND + 8 : DP_WIND + 6 + 3 * NG : 3])
        pools["current"].append(dp[DP_CUR + 6 : DP_CUR + 4 + 6 * NC : 3])
    for name, pool in pools.items():
        x = np.concatenate(pool)
        assert np.all((x >= 0) & (x < 2 * math.pi)), name
        assert stats.kstest(x, stats.uniform(0, 2 * math.pi).cdf).pvalue > 1e-3, name


def test_composite_realises_each_part_as_alone():
    """Disturbances combine by superposition: a Composite of current, wind and the paper sinusoid gives the
    current, and the force, of its parts realised alone (their parameter blocks are disjoint)."""
    from usv_gym.disturbances import Composite, PaperSinusoid

    cur = Current(speed=0.3, direction=0.7, speed_std=0.05, direction_std=0.1)
    wind = Wind(speed=9.0, direction=-2.0, gusts=False)
    sin = PaperSinusoid()
    comp = Composite((cur, wind, sin)).realise(np.random.default_rng(3), DJP_MONOHULL)
    c_alone = cur.realise(np.random.default_rng(3), DJP_MONOHULL)
    w_alone, s_alone = wind.realise(None, DJP_MONOHULL), sin.realise(None, DJP_MONOHULL)
    for t in np.linspace(0, 2000, 9):
        X = [1.0, 2.0, 0.3, 4.0, -0.5, 0.01]
        np.testing.assert_allclose(comp.current(t, X), c_alone.current(t, X), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(comp.force(t, X), w_alone.force(t, X) + s_alone.force(t, X), rtol=1e-12)


def test_step_mean_environmental_force_is_simpsons_rule():
    """rk4_step reports the RK4-weighted mean force over the step; for a force that depends on time only (the
    paper's sinusoid τ_w(t), Section 4) that is Simpson's rule (f(t) + 4 f(t + h/2) + f(t + h))/6."""
    from usv_gym.disturbances import PaperSinusoid
    from usv_gym.dynamics import rk4_step

    dp = PaperSinusoid().sample(None, DJP_MONOHULL)

    def tau_w(t):
        return np.array([1e4 * (math.sin(0.2 * t) + math.cos(0.5 * t)), 1e2 * (math.sin(0.1 * t) + math.cos(0.4 * t)),
                         1e3 * (math.sin(0.5 * t) + math.cos(0.3 * t))])  # fmt: skip

    for t, h in ((3.0, 0.5), (41.2, 0.1)):
        _, mean = rk4_step(DJP_MONOHULL, [0, 0, 0.2, 5.0, 0.1, 0.01], (1e5, 1e5), t, h, dp)
        np.testing.assert_allclose(mean, (tau_w(t) + 4 * tau_w(t + h / 2) + tau_w(t + h)) / 6, rtol=1e-12)


def test_asymmetric_added_mass_enters_symmetrised():
    """Fossen (2021) eq. 6.55: C_A is built from the symmetric part of M_A, ½(Y_ṙ + N_v̇); checked on
    CyberShip II with Y_ṙ ≠ N_v̇ (hypothetical values) against the independent model above."""
    vessel = CYBERSHIP2.replace(Y_rdot=-0.6, N_vdot=-0.2)
    rng = np.random.default_rng(16)
    for _ in range(100):
        X = _random_state(rng, vessel)
        tau = rng.uniform(-1, 1, 2) * vessel.tau_max
        want = _cs2_published_nudot(X[3:], np.array([tau[0], 0.0, tau[1]]), params={**CS2, "Yrd": -0.6, "Nvd": -0.2})
        np.testing.assert_allclose(state_derivative(vessel, X, tau)[3:], want, rtol=1e-10, atol=1e-13)


# ---- slower checks last (the mutation runner stops at the first failure) ---------------------------


def test_gust_variance_equals_the_harris_integral():
    """Gust variance of the realisations (mean over 400 seeds) equals ∫ S(f) df of the Harris spectrum over
    the modelled band 0.001–0.2 Hz to 0.35 % (σ ≈ 1.22 m/s at U10 = 10 m/s), and the kernel's wind speed
    carries exactly those amplitudes; at model scale λ the variance is λ times the full-scale one (Froude)."""
    u10 = 10.0
    band = integrate.quad(_harris, 0.001, 0.2, args=(u10,), limit=200)[0]
    var = []
    for seed in range(4000):
        dp = Wind(speed=u10, direction=0.0).sample(np.random.default_rng(seed), DJP_MONOHULL)
        amp = dp[DP_WIND + 6 : DP_WIND + 6 + 3 * NG : 3]
        var.append(0.5 * np.sum(amp**2))
    # standard error of the mean 0.09 %: a band edge moved by 10 % changes the variance by 0.6–0.7 %
    assert np.mean(var) == pytest.approx(band, rel=0.0035)
    assert math.sqrt(band) == pytest.approx(1.22, abs=0.01)
    # the kernel's wind speed: back it out of the following-wind force on a vessel at rest
    dp = Wind(speed=u10, direction=0.0).sample(np.random.default_rng(0), DJP_MONOHULL)
    amp = dp[DP_WIND + 6 : DP_WIND + 6 + 3 * NG : 3]
    vp, scratch = pack_vessel(DJP_MONOHULL)[None, :], np.zeros((1, ENV_SCRATCH))
    ts = np.arange(0.0, 30000.0, 1.0)
    X = np.array([env_forces(dp[None, :], scratch, vp, 0, t, 0, 0, 0, 0, 0)[0] for t in ts])
    speed = np.sqrt(X / (0.5 * RHO_A * 0.7 * DJP_MONOHULL.area_frontal))
    assert speed.mean() == pytest.approx(u10, rel=0.01)
    assert speed.var() == pytest.approx(0.5 * np.sum(amp**2), rel=0.05)
    lam = CYBERSHIP2.scale
    dm = Wind(speed=u10 * math.sqrt(lam), direction=0.0).sample(np.random.default_rng(0), CYBERSHIP2)
    np.testing.assert_allclose(dm[DP_WIND + 6 : DP_WIND + 6 + 3 * NG : 3], amp * math.sqrt(lam), rtol=1e-12)
    np.testing.assert_allclose(dm[DP_WIND + 7 : DP_WIND + 7 + 3 * NG : 3],
                               dp[DP_WIND + 7 : DP_WIND + 7 + 3 * NG : 3] / math.sqrt(lam), rtol=1e-12)  # fmt: skip


# ---- RK4 stays fourth-order with waves on -----------------------------------------------------------


def _order_errors(vessel, dt, T, seed=3):
    """Position error after T [s] at dt, dt/2 against dt/8, sea state 5 (waves, wind, current), turning."""
    dp = SeaState(5).sample(np.random.default_rng(seed), vessel)
    U, L = vessel.u_design, vessel.length
    X0 = [0.0, 0.0, 0.3, U, 0.0, 0.5 * U / L]
    tau = (0.5 * vessel.tau_max[0], 0.3 * vessel.tau_max[1])
    n = int(round(T / dt))
    ref = _simulate(vessel, X0, tau, dt / 8, 8 * n, dp)[-1]
    errs = [np.hypot(*(_simulate(vessel, X0, tau, dt / f, f * n, dp)[-1, :2] - ref[:2])) for f in (1, 2)]
    return errs, ref


@pytest.mark.parametrize(
    ("vessel", "dt", "T"), [(DJP_MONOHULL, 0.2, 60.0), (CYBERSHIP2, 0.04, 20.0)], ids=["paper", "cs2"]
)
def test_rk4_is_fourth_order_with_waves(vessel, dt, T):
    """Halving dt divides the error by ≥ 2^3.5 in sea state 5 while turning (classical RK4 is 4th order)."""
    (e1, e2), ref = _order_errors(vessel, dt, T)
    assert abs(ref[2] - 0.3) > 1.0  # the heading changes by more than a radian over the run
    assert e2 > 1e-9 * vessel.length  # above round-off, so the ratio measures truncation error
    assert math.log2(e1 / e2) >= 3.5, (e1, e2)


def _within_bin_positions(om, edges):
    """Each component's position in its own bin, in [0, 1); fails if a component is not in its own bin."""
    pos = (om - edges[:-1]) / np.diff(edges)
    assert np.all((pos >= 0.0) & (pos < 1.0)), "a component lies outside its own frequency bin"
    return pos


def test_component_frequencies_are_jittered_uniformly_within_their_bins():
    """Sum-of-sinusoids realisations draw one frequency uniformly inside each bin of the modelled band
    (docs/physics.md §5: 16 wave components over [0.6, 3] ω_p; §3: current components log-spaced over
    [0.05, 20] μ). Uniform jitter is what makes the realisation non-periodic without biasing the spectrum;
    a jitter into the next bin, or confined to part of the bin, changes the realised spectrum. Pooled over
    seeds, the within-bin positions pass a Kolmogorov–Smirnov test against U(0, 1)."""
    from scipy import stats

    tp, T = 6.0, 300.0
    wp, mu = 2 * math.pi / tp, 1 / T
    wave_edges = np.linspace(0.6 * wp, 3.0 * wp, NW + 1)
    cur_edges = np.geomspace(0.05 * mu, 20.0 * mu, NC + 1)
    wave_pos, cur_pos = [], []
    for seed in range(300):
        dp = Waves(hs=1.0, tp=tp).sample(np.random.default_rng(seed), DJP_MONOHULL)
        wave_pos.append(_within_bin_positions(wave_fields(dp)[W_OM], wave_edges))
        dp = Current(speed=0.3, direction=0.0, speed_std=0.05).sample(np.random.default_rng(seed), DJP_MONOHULL)
        cur_pos.append(_within_bin_positions(dp[DP_CUR + 5 : DP_CUR + 4 + 3 * NC : 3], cur_edges))
    for name, pos in (("waves", wave_pos), ("current", cur_pos)):
        assert stats.kstest(np.concatenate(pos), stats.uniform(0, 1).cdf).pvalue > 1e-3, name
