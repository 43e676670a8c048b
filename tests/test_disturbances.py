"""Disturbances: closed forms, seeding, off-switches and magnitudes."""

import math

import numpy as np
import pytest

from usv_gym.disturbances import (
    SEA_STATE_TABLE,
    Composite,
    Current,
    NoDisturbance,
    PaperSinusoid,
    SeaState,
    Waves,
    Wind,
    jonswap,
    make_disturbance,
)
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, OTTER

from .conftest import run_actions

REST = np.zeros(6)
RHO_SEA, G_ACC = 1025.0, 9.81  # kg/m³, m/s²


def test_paper_sinusoid_closed_form():
    real = PaperSinusoid().realise(np.random.default_rng(0), DJP_MONOHULL)
    for t in np.linspace(0, 100, 37):
        expected = [
            1e4 * (math.sin(0.2 * t) + math.cos(0.5 * t)),
            1e2 * (math.sin(0.1 * t) + math.cos(0.4 * t)),
            1e3 * (math.sin(0.5 * t) + math.cos(0.3 * t)),
        ]
        np.testing.assert_allclose(real.force(t, REST), expected, rtol=1e-12, atol=1e-9)


def test_paper_sinusoid_amplitudes_and_time_scale():
    real = PaperSinusoid(amplitudes=(2.0, 0.0, 3.0), time_scale=2.0).realise(None, DJP_MONOHULL)
    t = 7.3
    np.testing.assert_allclose(
        real.force(t, REST),
        [2 * (math.sin(0.1 * t) + math.cos(0.25 * t)), 0.0, 3 * (math.sin(0.25 * t) + math.cos(0.15 * t))],
        rtol=1e-12,
    )


@pytest.mark.parametrize("dist", [Current(), Wind(), Waves(hs=2.0), SeaState(4)], ids=lambda d: d.name)
def test_seeded_reproducibility(dist):
    a = dist.sample(np.random.default_rng(5), DJP_MONOHULL)
    b = dist.sample(np.random.default_rng(5), DJP_MONOHULL)
    c = dist.sample(np.random.default_rng(6), DJP_MONOHULL)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(
    "dist",
    [
        PaperSinusoid(enabled=False),
        Current(enabled=False),
        Wind(enabled=False),
        Waves(enabled=False),
        SeaState(3, enabled=False),
        SeaState(0),
        NoDisturbance(),
        Composite((Wind(enabled=False), Waves(enabled=False))),
    ],
    ids=repr,
)
def test_switched_off_is_exactly_zero(dist):
    dp = dist.sample(np.random.default_rng(0), DJP_MONOHULL)
    assert not dp.any()
    real = dist.realise(np.random.default_rng(0), DJP_MONOHULL)
    state = np.array([10.0, -4.0, 0.3, 5.0, 0.2, 0.01])
    assert np.all(real.force(12.0, state) == 0.0) and np.all(real.current(12.0, state) == 0.0)


def test_steady_head_wind_force_closed_form():
    v = DJP_MONOHULL
    # Wind blowing toward −x (from ahead) on a vessel at rest heading +x: X = −½ ρ_a c_x A_FW V², Y = N = 0.
    real = Wind(speed=12.0, direction=math.pi, gusts=False, cx=0.7).realise(np.random.default_rng(0), v)
    f = real.force(0.0, REST)
    assert f[0] == pytest.approx(-0.5 * 1.226 * 0.7 * v.area_frontal * 144.0, rel=1e-12)
    assert abs(f[1]) < 1e-9 and abs(f[2]) < 1e-9
    # beam wind from port (blowing toward +y) pushes to starboard (+Y)
    side = Wind(speed=12.0, direction=math.pi / 2, gusts=False, cy=0.8).realise(np.random.default_rng(0), v)
    assert side.force(0.0, REST)[1] == pytest.approx(0.5 * 1.226 * 0.8 * v.area_lateral * 144.0, rel=1e-12)


def test_current_carries_a_free_vessel(make_env):
    # With no thrust a vessel drifts until ν_r = 0: u → V_c (paper vessel, time constant m11/d11 ≈ 5.6 s).
    cur = Current(speed=0.5, direction=0.0, speed_std=0.0, direction_std=0.0)
    env = make_env(disturbance=cur, horizon=120.0, lost_distance=1e6)
    _, _, infos = run_actions(env, [np.zeros(2)] * 2000, options={"initial_state": [0, 0, 0, 0, 0, 0]})
    assert infos[-1]["state"][3] == pytest.approx(0.5, abs=1e-6)
    # the first step's equivalent force is the damping of the relative flow: d11 · V_c
    assert infos[1]["tau_env"][0] == pytest.approx(2.15e4 * 0.5, rel=0.05)


def test_jonswap_normalisation_and_peak():
    hs, tp = 2.5, 8.0
    w = np.linspace(0.05, 6.0, 20000)
    s = jonswap(w, hs, tp)
    assert 4 * math.sqrt(np.trapezoid(s, w)) == pytest.approx(hs, rel=2e-3)
    assert w[np.argmax(s)] == pytest.approx(2 * math.pi / tp, rel=0.01)


def _wave_force_rms(level, seed, vessel=DJP_MONOHULL):
    real = SeaState(level).realise(np.random.default_rng(seed), vessel)
    ts = np.arange(0.0, 600.0, 0.5)
    f = np.array([real.force(t, REST) for t in ts])
    return np.sqrt(np.mean(f**2, axis=0))


def test_wave_force_grows_with_significant_height():
    a = Waves(hs=1.0, tp=7.0, direction=0.3).realise(np.random.default_rng(2), DJP_MONOHULL)
    b = Waves(hs=3.0, tp=7.0, direction=0.3).realise(np.random.default_rng(2), DJP_MONOHULL)
    ts = np.arange(0, 300, 0.37)
    fa = np.array([a.force(t, REST) for t in ts])
    fb = np.array([b.force(t, REST) for t in ts])
    # same draws: first-order forces scale with H_s, mean drift with H_s²
    ra = np.sqrt(np.mean((fa - fa.mean(0)) ** 2, axis=0))
    rb = np.sqrt(np.mean((fb - fb.mean(0)) ** 2, axis=0))
    np.testing.assert_allclose(rb / ra, 3.0, rtol=0.02)
    rms = [_wave_force_rms(lvl, seed=1)[0] for lvl in (2, 4, 6)]
    assert rms[0] < rms[1] < rms[2]


def test_sea_state_is_froude_scaled_for_models():
    full = SEA_STATE_TABLE[5]
    parts = SeaState(5).parts(CYBERSHIP2, 0.0)
    waves, wind, cur = parts
    lam = CYBERSHIP2.scale
    assert waves.hs == pytest.approx(full["hs"] * lam)
    assert waves.tp == pytest.approx(full["tp"] * math.sqrt(lam))
    assert wind.speed == pytest.approx(full["wind"] * math.sqrt(lam))
    assert cur.speed == pytest.approx(full["current"] * math.sqrt(lam))
    # forces on the model stay within the same order as its actuators
    rms = _wave_force_rms(5, seed=0, vessel=CYBERSHIP2)
    assert rms[0] < 2 * CYBERSHIP2.tau_max[0]


def test_make_disturbance_names_and_errors():
    assert isinstance(make_disturbance("none", DJP_MONOHULL), NoDisturbance)
    assert isinstance(make_disturbance("sea-state", DJP_MONOHULL, sea_state=2), SeaState)
    comp = make_disturbance("paper+wind", DJP_MONOHULL)
    assert isinstance(comp, Composite) and len(comp.parts) == 2
    with pytest.raises(ValueError, match="unknown disturbance 'tsunami'"):
        make_disturbance("tsunami", DJP_MONOHULL)
    with pytest.raises(ValueError, match="repeated"):
        Composite((Wind(), SeaState(3)))
    with pytest.raises(ValueError, match=r"sea_state .* 0\.\.6"):
        SeaState(7)
    with pytest.raises(ValueError, match="Waves.hs"):
        Waves(hs=-1.0)


def _wave_force_direct(dp, vessel, t, x, y, psi):
    """The first-order wave force written out again from the hull formulas (docs/physics.md §5 / the kernel's
    comments: n boxes of one hull's beam b at y = ±s, scaled by C_b = ∇/(n L b T)), every phase from libm: the
    reference for the kernel's rotated phases."""
    from usv_gym.disturbances import wave_fields

    w = wave_fields(dp).T
    P, om, k, beta, ph, qd = w[:, 0], w[:, 1], w[:, 2], w[:, 3], w[:, 4], w[:, 5]
    L, B, n, s = vessel.length, vessel.hull_beam, vessel.hulls, 0.5 * vessel.hull_spacing
    cb = vessel.wave_block_coefficient or (vessel.m11_rb / RHO_SEA) / (n * L * B * vessel.draft)
    mu = beta - psi
    hx, hy = 0.5 * k * np.cos(mu) * L, 0.5 * k * np.sin(mu) * B
    sinc = np.sinc(np.array([hx, hy]) / math.pi)  # numpy's sinc is sin(πx)/(πx)
    dsinc = (np.array([hx, hy]) * np.cos([hx, hy]) - np.sin([hx, hy])) / np.array([hx, hy]) ** 2
    th = om * t - k * (x * np.cos(beta) + y * np.sin(beta)) + ph
    X = Y = N = 0.0
    for yc in (-s, s) if n == 2 else (0.0,):  # each hull's box centred at y = yc sees the phase θ − k_y yc
        thc = th - k * np.sin(mu) * yc
        ax = -2 * P * B * np.sin(hx) * sinc[1]
        X = X + ax @ np.sin(thc)
        Y = Y + (-2 * P * L * np.sin(hy) * sinc[0]) @ np.sin(thc)
        N = (
            N
            + (P * (B * B * np.sin(hx) * dsinc[1] - L * L * np.sin(hy) * dsinc[0])) @ np.cos(thc)
            - yc * (ax @ np.sin(thc))
        )
    drift = (np.sum(qd * n * B * np.cos(mu) * np.abs(np.cos(mu))), np.sum(qd * L * np.sin(mu) * np.abs(np.sin(mu))))
    return np.array([cb * X + drift[0], cb * Y + drift[1], cb * N])


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2, OTTER], ids=lambda v: v.name)
@pytest.mark.parametrize("h", [0.025, 0.5, 4.0])  # 4 s: phase increments beyond 1 rad take the libm branch
def test_wave_phases_rotated_across_rk4_stages_equal_direct_evaluation(h, vessel):
    """Inside a step the kernel rotates the wave phases and heading-dependent angles stored at the step's
    start by each stage's increments (no libm call); the force must equal evaluating everything afresh
    at the stage's own time, position and heading."""
    from usv_gym.disturbances._kernel import ENV_SCRATCH, env_forces_at, prepare_step
    from usv_gym.dynamics import pack_vessel

    dp = Waves(hs=2.0, tp=6.0, direction=0.4, spreading=0.5).sample(np.random.default_rng(5), vessel)
    vp, sc = pack_vessel(vessel)[None, :], np.zeros((1, ENV_SCRATCH))
    t0, x0, y0, psi = 123.4, 17.0, -8.0, 0.7
    prepare_step(dp[None, :], sc, vp, 0, t0, h, x0, y0, psi)
    rng = np.random.default_rng(0)
    for slot in (0, 1, 2):
        dx, dy = (rng.uniform(-1, 1, 2) * 3.0 * h) if slot else (0.0, 0.0)
        t, x, y = t0 + slot * h, x0 + dx, y0 + dy
        psi_stage = psi + 0.01 * slot  # heading at the stage: the transfer functions follow it
        got = env_forces_at(dp[None, :], sc, vp, 0, t, slot, x, y, math.cos(psi_stage), math.sin(psi_stage), 0, 0)
        want = _wave_force_direct(dp, vessel, t, x, y, psi_stage)
        scale = np.abs(want).max()
        np.testing.assert_allclose(np.array(got[:3]), want, rtol=0, atol=1e-12 * scale)


def test_sincos_near_matches_libm():
    from usv_gym.disturbances._kernel import sincos_near

    z = np.concatenate([np.linspace(-1.0, 1.0, 4001), [1e-300, -1e-12, 1.0000001, -3.0, 40.0]])
    got = np.array([sincos_near(float(v)) for v in z])
    np.testing.assert_allclose(got[:, 0], np.sin(z), rtol=0, atol=4e-16)
    np.testing.assert_allclose(got[:, 1], np.cos(z), rtol=0, atol=4e-16)


def test_sincos_small_matches_libm():
    from usv_gym.disturbances._kernel import sincos_small

    z = np.concatenate([np.linspace(-0.125, 0.125, 2001), [1e-300, 0.1250001, -0.7, 3.0]])
    got = np.array([sincos_small(float(v)) for v in z])
    np.testing.assert_allclose(got[:, 0], np.sin(z), rtol=0, atol=4e-16)
    np.testing.assert_allclose(got[:, 1], np.cos(z), rtol=0, atol=4e-16)


def test_sinc_pair_matches_its_taylor_series_near_zero():
    """sin z / z and its derivative on both sides of the kernel's series switch (|z| = 1e-3), against the
    Maclaurin series Σ (−1)^k z^{2k}/(2k+1)! and Σ (−1)^k 2k z^{2k−1}/(2k+1)! summed to 8 terms here."""
    from usv_gym.disturbances._kernel import _sinc_dsinc

    for z in (-2e-3, -9.9e-4, -3e-4, 1e-7, 5e-4, 9.9e-4, 1.01e-3, 0.3):
        ks = range(8)
        sinc = sum((-1) ** k * z ** (2 * k) / math.factorial(2 * k + 1) for k in ks)
        dsinc = sum((-1) ** k * 2 * k * z ** (2 * k - 1) / math.factorial(2 * k + 1) for k in ks if k)
        got = _sinc_dsinc(z, math.sin(z), math.cos(z))
        assert got[0] == pytest.approx(sinc, rel=1e-13)
        assert got[1] == pytest.approx(dsinc, rel=1e-9)  # (z cos z − sin z)/z² loses digits to cancellation


# ---- Froude–Krylov limits on the real hulls (issue 14) ----------------------------------------------------
# Independent of the kernel's formulas: in linear waves the Froude–Krylov force is −∮ p n dS = −∫_V ∇p dV =
# ρ ∫_V ∂u/∂t dV (Gauss; Faltinsen 1990, §3), so for waves much longer than the hull it tends to ρ ∇ times the
# water-particle acceleration at the hull, of amplitude ω² a at the surface (deep water), ∇ = m/ρ the displaced
# volume (Archimedes). A box L × B × T that is not the hull drives the vessel with the wrong mass of water.
def _one_wave(vessel, a, omega, beta, phase=0.0):
    """A wave vector with a single component (amplitude a [m], ω [rad/s], direction β [rad]) and no drift."""
    from usv_gym.disturbances import pack_waves
    from usv_gym.disturbances._kernel import NW

    dp = Waves(hs=1.0, tp=8.0, spreading=0.0, direction=beta).sample(np.random.default_rng(0), vessel)
    k = omega**2 / G_ACC
    P = np.zeros(NW)
    P[0] = RHO_SEA * G_ACC * a * (1 - math.exp(-k * vessel.draft)) / k  # depth-integrated pressure amplitude
    pack_waves(dp, P, omega, k, beta, phase, 0.0)
    return dp


def _force_amplitude(vessel, a, omega, beta, psi=0.0):
    """Amplitude and value at θ = π/2 (sin θ = 1 at the origin) of the wave force (X, Y, N) on a vessel at rest."""
    from usv_gym.disturbances import Realisation

    real = Realisation(_one_wave(vessel, a, omega, beta), vessel)
    period = 2.0 * math.pi / omega
    f0 = real.force(0.0, (0.0, 0.0, psi, 0.0, 0.0, 0.0))  # θ = 0
    f1 = real.force(0.25 * period, (0.0, 0.0, psi, 0.0, 0.0, 0.0))  # θ = π/2
    return np.hypot(f0, f1), f1


@pytest.mark.parametrize("name", ["djp-monohull", "cybership2", "otter"])
def test_froude_krylov_long_wave_limit_is_displacement_times_particle_acceleration(name):
    from usv_gym.vessels import get_vessel

    vessel = get_vessel(name)  # every preset as shipped: no override of the displacement's C_b
    assert vessel.wave_block_coefficient == 0.0
    L = vessel.length
    k = 1e-3 / L  # kL = 0.001: the hull sees a uniform acceleration field
    omega = math.sqrt(G_ACC * k)
    a = 0.1 * vessel.scale
    ref = RHO_SEA * (vessel.m11_rb / RHO_SEA) * omega**2 * a  # ρ ∇ ω² a
    for beta, axis in ((0.0, 0), (math.pi, 0), (0.5 * math.pi, 1), (-0.5 * math.pi, 1)):
        amp, at_crest = _force_amplitude(vessel, a, omega, beta)
        assert amp[axis] / ref == pytest.approx(1.0, abs=2e-3), (beta, axis)
        assert amp[1 - axis] < 1e-9 * ref  # head/following seas: no sway; beam seas: no surge (symmetry)
        # the force follows the particle acceleration ∂u/∂t = −ω² a sin θ along the waves (u = ω a cos θ)
        assert at_crest[axis] == pytest.approx(-ref * (math.cos(beta) if axis == 0 else math.sin(beta)), rel=2e-3)
    # oblique: the two components are the projections of one acceleration vector
    amp, _ = _force_amplitude(vessel, a, omega, 0.6)
    np.testing.assert_allclose(amp[:2] / ref, [math.cos(0.6), math.sin(0.6)], rtol=2e-3)


def test_paper_vessel_preset_long_wave_limit():
    # the former full-box preset (C_b = 1) gave 1.749
    from usv_gym.vessels import DJP_MONOHULL as V

    k = 1e-3 / V.length
    omega = math.sqrt(G_ACC * k)
    amp, _ = _force_amplitude(V, 0.1, omega, 0.0)
    assert amp[0] / (RHO_SEA * V.displacement * omega**2 * 0.1) == pytest.approx(1.0, abs=2e-3)


def test_head_and_following_seas_mirror_each_other():
    # a fore-aft symmetric box: reversing the waves reverses the surge force and the yaw moment's sign pattern
    # cannot favour either end: |X| equal, Y = 0, for every wavelength
    from usv_gym.vessels import get_vessel

    for name in ("djp-monohull", "cybership2", "otter"):
        v = get_vessel(name)
        for kl in (0.3, 2.0, 5.0):
            omega = math.sqrt(G_ACC * kl / v.length)
            head, _ = _force_amplitude(v, 0.1 * v.scale, omega, math.pi)
            follow, _ = _force_amplitude(v, 0.1 * v.scale, omega, 0.0)
            assert head[0] == pytest.approx(follow[0], rel=1e-12) and head[0] > 0
            assert head[1] < 1e-9 * head[0] and follow[1] < 1e-9 * head[0]


def test_short_head_waves_cancel_along_the_length():
    # a uniform-section hull in head seas with an integer number of wavelengths along it: the accelerations
    # along the hull integrate to zero (λ = L/j), while half a wavelength more gives the largest force
    from usv_gym.vessels import get_vessel

    for name in ("djp-monohull", "cybership2", "otter"):
        v = get_vessel(name)
        a = 0.1 * v.scale
        for j in (1, 2):
            omega = math.sqrt(G_ACC * 2.0 * math.pi * j / v.length)
            amp, _ = _force_amplitude(v, a, omega, 0.0)
            peak, _ = _force_amplitude(v, a, math.sqrt(G_ACC * 2.0 * math.pi * (j + 0.5) / v.length), 0.0)
            assert amp[0] < 1e-9 * peak[0]


def test_catamaran_hulls_cancel_in_beam_seas_of_twice_their_spacing():
    # two identical hulls at y = ±s in beam seas of wavelength 2·(2s) = 2 × spacing: the crest is on one hull while
    # the trough is on the other, so their sway forces cancel exactly (independent of the hull shape); at a
    # wavelength equal to the spacing they add in phase
    from usv_gym.vessels import OTTER

    sep = OTTER.hull_spacing
    assert OTTER.hulls == 2 and sep == pytest.approx(2 * 0.395)  # otter.py: pontoon centre lines at y = ±0.395 m
    a = 0.05
    cancel, _ = _force_amplitude(OTTER, a, math.sqrt(G_ACC * math.pi / sep), 0.5 * math.pi)
    add, _ = _force_amplitude(OTTER, a, math.sqrt(G_ACC * 2.0 * math.pi / sep), 0.5 * math.pi)
    assert cancel[1] < 1e-9 * add[1] and add[1] > 0


def test_otter_is_driven_by_its_displacement_not_by_its_overall_beam():
    # the regression of issue 14: the overall-beam box 2 m × 1.08 m × 0.195 m holds 5.4 × the Otter's 80 kg of water
    from usv_gym.vessels import OTTER

    box = OTTER.length * OTTER.beam * OTTER.draft
    assert box / OTTER.displacement > 5.0
    omega = math.sqrt(G_ACC * 0.07)  # sea state 2's peak (T_p = 7.5 s): λ = 90 m
    amp, _ = _force_amplitude(OTTER, 0.1, omega, 0.5 * math.pi)
    assert amp[1] / (RHO_SEA * OTTER.displacement * omega**2 * 0.1) == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("mu", [0.0, math.pi / 2, 2.4])
def test_catamaran_drift_acts_on_its_two_bows_and_one_side(mu):
    # mean drift of deep wall-sided hulls (full reflection, ½ ρ g a² per metre of face across the waves; Faltinsen
    # 1990, §5): head seas meet the two pontoon bows (2 × 0.25 m, not the 1.08 m overall beam, which is open water
    # between the hulls); beam seas the weather pontoon's side L, which shelters the lee one
    from usv_gym.disturbances import wave_fields
    from usv_gym.disturbances._kernel import ENV_SCRATCH, W_P, env_forces
    from usv_gym.dynamics import pack_vessel

    vessel = OTTER.replace(draft=5000.0)  # 2kT ≫ 1 for every component: full reflection
    hs, psi = 0.3, 0.4
    dp = Waves(hs=hs, tp=7.5, spreading=0.0, direction=psi + mu).sample(np.random.default_rng(5), vessel)
    wave_fields(dp)[W_P] = 0.0  # P = 0: drift only
    f = env_forces(dp[None, :], np.zeros((1, ENV_SCRATCH)), pack_vessel(vessel)[None, :], 0, 3.0, 1.0, -2.0, psi, 0, 0)
    q = RHO_SEA * G_ACC * hs**2 / 16  # Σ ½ ρ g a² with Σ a² = H_s²/8
    c, s = math.cos(mu), math.sin(mu)
    want = [q * 2 * 0.25 * c * abs(c), q * OTTER.length * s * abs(s), 0.0]
    np.testing.assert_allclose(f[:3], want, rtol=1e-9, atol=1e-9 * q * OTTER.length)


def test_pack_waves_writes_the_wave_block_field_by_field_with_the_derived_fields():
    """Component j's field f sits at DP_WAVE + f NW + j (structure of arrays: the kernel's loops read contiguous
    runs); the wave vector and q_drift/k² are derived from (k, β, q_drift) there, and a sampled sea uses the same."""
    from usv_gym.disturbances import pack_waves, wave_fields
    from usv_gym.disturbances._kernel import DP_WAVE, NDP, NW, W_BETA, W_K, W_KC, W_KS, W_OM, W_P, W_PH, W_QD, W_QK

    rng = np.random.default_rng(3)
    P, om, beta, ph, qd = (rng.uniform(0.1, 2.0, NW) for _ in range(5))
    k = om**2 / 9.81
    dp = np.zeros(NDP)
    pack_waves(dp, P, om, k, beta, ph, qd)
    for f, want in ((W_P, P), (W_OM, om), (W_K, k), (W_BETA, beta), (W_PH, ph), (W_QD, qd)):
        np.testing.assert_array_equal(dp[DP_WAVE + f * NW : DP_WAVE + (f + 1) * NW], want)
    j = 5
    assert dp[DP_WAVE + W_KC * NW + j] == pytest.approx(k[j] * math.cos(beta[j]), rel=1e-15)
    assert dp[DP_WAVE + W_KS * NW + j] == pytest.approx(k[j] * math.sin(beta[j]), rel=1e-15)
    assert dp[DP_WAVE + W_QK * NW + j] == qd[j] / (k[j] * k[j])
    w = wave_fields(Waves(hs=1.5, tp=7.0).sample(np.random.default_rng(1), DJP_MONOHULL))
    np.testing.assert_allclose(w[W_K], w[W_OM] ** 2 / 9.81, rtol=1e-15)
    np.testing.assert_allclose(w[W_KC], w[W_K] * np.cos(w[W_BETA]), rtol=1e-15)
    np.testing.assert_allclose(w[W_QK], w[W_QD] / w[W_K] ** 2, rtol=1e-15)


def test_jonswap_takes_array_scalars_as_numbers():
    """``jonswap`` keeps its normalisation per (T_p, γ): a 0-d array or numpy scalar T_p or γ (unhashable, or hashed
    apart from the float) gives the spectrum of the float, which still integrates to (H_s / 4)²."""
    w = np.linspace(0.2, 3.0, 2000)
    want = jonswap(w, 2.0, 8.0, 3.3)
    for tp, gamma in ((np.array(8.0), 3.3), (np.float64(8.0), np.array(3.3)), (np.int64(8), 3.3)):
        assert np.array_equal(jonswap(w, 2.0, tp, gamma), want)
    m0 = np.sum(0.5 * (want[1:] + want[:-1]) * np.diff(w))
    assert m0 == pytest.approx((2.0 / 4.0) ** 2, rel=2e-2)
