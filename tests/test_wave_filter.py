"""usv_gym.wave_filter: the zero-phase split of an error into low- and wave-frequency parts.

Expected values are closed forms (sinusoids, an exponential decay, the time share of |A sin ωt| above a level),
not the code's own output."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_gym import wave_filter

DT = 0.05  # s


def _t(duration=600.0):
    return np.arange(int(duration / DT) + 1) * DT


def test_split_separates_a_slow_and_a_wave_sinusoid_without_lag():
    t = _t()
    slow = 0.3 * np.sin(0.05 * t + 0.4)  # well below the 0.25 rad/s cut-off
    wave = 0.05 * np.sin(0.84 * t)  # the Otter's sea-state-2 peak frequency
    lf, wf = wave_filter.split(slow + wave, DT, 0.25)
    np.testing.assert_allclose(lf + wf, slow + wave, rtol=0.0, atol=1e-15)  # exact up to rounding
    inner = (t > 60.0) & (t < t[-1] - 60.0)
    # zero phase: the slow part comes back without lag (a causal filter of this order would lag it by ≈ 0.6 s,
    # i.e. an error of 0.3·0.05·0.6 ≈ 9e-3), the wave part is removed to the Butterworth's |H| ≈ (0.25/0.84)^4
    assert np.max(np.abs(lf - slow)[inner]) < 1e-3
    assert np.max(np.abs(wf - wave)[inner]) < 1e-3
    # a constant passes the low-pass unchanged, also at the ends of the record (the padding)
    lf_c, wf_c = wave_filter.split(np.full((len(t), 2), 0.7), DT, 0.25)
    np.testing.assert_allclose(lf_c, 0.7, atol=1e-9)
    np.testing.assert_allclose(wf_c, 0.0, atol=1e-9)


def test_decompose_error_closed_forms():
    # along x a pure wave motion A sin ωt, along y a low-frequency error c0·exp(−t/τ) that decays through the level
    t = _t()
    A, w, c0, tau, thr = 0.05, 0.84, 0.2, 20.0, 0.04
    e = np.column_stack([A * np.sin(w * t), c0 * np.exp(-t / tau)])
    d = wave_filter.decompose_error(t, e, 0.25, thr, steady_from=300.0)
    # the share of time |A sin ωt| > thr is 1 − (2/π) asin(thr/A)
    assert d["frac_wf_above"] == pytest.approx(1.0 - 2.0 / math.pi * math.asin(thr / A), abs=0.01)
    assert d["rmse_wf_ss"] == pytest.approx(A / math.sqrt(2.0), rel=0.01)
    # the low-frequency error crosses thr at τ ln(c0/thr) and stays below: it converged, the raw error never does
    assert d["t_conv_lf"] == pytest.approx(tau * math.log(c0 / thr), abs=1.0)
    assert math.isinf(d["t_conv"]) or d["t_conv"] > t[-1] - 2.0 * math.pi / w
    # what of the wave leaks into the low-frequency part: (0.25/0.84)⁴ A ≈ 4e-4 m inside, a few % of A at the
    # record's end (the mirror padding at a non-zero slope)
    assert d["max_lf_ss"] < 0.1 * A and d["frac_raw_above"] == pytest.approx(d["frac_wf_above"], abs=0.01)
    inner = (t > 300.0) & (t < t[-1] - 60.0)
    lf, _ = wave_filter.split(e, DT, 0.25)
    assert np.max(np.abs(lf[inner, 0])) < 1e-3
    # resolved on a path heading along +y, the x wave motion is cross-track (to the right), none of it along
    p = wave_filter.decompose_error(t, e, 0.25, thr, steady_from=300.0, course=np.full(len(t), math.pi / 2))
    assert p["rmse_wf_cross_ss"] == pytest.approx(A / math.sqrt(2.0), rel=0.01) and p["rmse_wf_along_ss"] < 1e-3
    assert p["frac_wf_cross_above"] == pytest.approx(d["frac_wf_above"], abs=0.01)
    with pytest.raises(ValueError, match="course"):
        wave_filter.decompose_error(t, e, 0.25, thr, 300.0, course=np.zeros(3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"w_cut": 70.0}, "w_cut"),  # above the Nyquist frequency π/dt = 62.8 rad/s
        ({"w_cut": 0.0}, "w_cut"),
        ({"threshold": 0.0}, "threshold"),
        ({"steady_from": 1e4}, "steady_from"),
    ],
)
def test_decompose_error_rejects_bad_input(kwargs, match):
    t = _t(100.0)
    e = np.zeros((len(t), 2))
    kw = {"w_cut": 0.25, "threshold": 0.1, "steady_from": 50.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        wave_filter.decompose_error(t, e, **kw)


def test_split_rejects_bad_series():
    with pytest.raises(ValueError, match="finite"):
        wave_filter.split(np.array([0.0, np.nan] * 20), DT, 0.25)
    with pytest.raises(ValueError, match="dt"):
        wave_filter.split(np.zeros(40), 0.0, 0.25)
    with pytest.raises(ValueError, match="order"):
        wave_filter.low_pass(np.zeros(40), DT, 0.25, order=0)
    t = _t(10.0)
    with pytest.raises(ValueError, match="uniform"):
        wave_filter.decompose_error(t**1.1, np.zeros((len(t), 2)), 0.25, 0.1, 0.0)
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        wave_filter.decompose_error(t, np.zeros((len(t), 3)), 0.25, 0.1, 0.0)


def test_decompose_cells_splits_the_error_the_coverage_matrix_judges():
    # one Otter cell in sea state 2: the decomposed error is the matrix's own (same RMSE), its parts add up, and
    # the wave part sits near the first-order motion of a perfectly controlled hull (coverage.wave_motion_floor:
    # 0.028–0.058 m RMS over the headings), not orders of magnitude away
    from usv_gym import coverage

    rows = wave_filter.decompose_cells("otter", ["paper-line"], controllers=("aismc-ndo",), seeds=(0,))
    ref = coverage.run_group("otter", "paper-line", "rough", ["aismc-ndo"], [0])[0]
    (d,) = rows
    assert d["rmse_ss_L"] == pytest.approx(ref["rmse_ss_L"], rel=1e-9)
    assert (d["t_conv"] == ref["t_conv"]) or (math.isinf(d["t_conv"]) and math.isinf(ref["t_conv"]))
    assert d["rmse_ss"] ** 2 <= d["rmse_lf_ss"] ** 2 + d["rmse_wf_ss"] ** 2 + 2 * d["rmse_lf_ss"] * d["rmse_wf_ss"]
    assert 0.003 < d["rmse_wf_ss"] < 0.1
    assert d["t_conv_lf"] <= d["t_conv"]
    with pytest.raises(ValueError, match="w_cut_ratio"):
        wave_filter.decompose_cells("otter", ["paper-line"], seeds=(0,), w_cut_ratio=0.0)


def test_the_otters_late_crossings_in_sea_state_2_are_wave_motion():
    # docs/otter.md: on the line a PID on the hull's time constants alone (ω_u = 1/T_u, ω_ψ = 1/T_r, no wave filter:
    # the Otter default before its loops were set against the wave band) never stays below L/32 (raw), yet its
    # low-frequency error does; on the circle (seed 0) AISMC-NDO's excursions above L/32 are wave-frequency and
    # cross-track (wave sway, which a hull steered by a yaw moment cannot cancel), while its low-frequency error
    # converges
    from controllers.defaults import hull_limits

    lim = hull_limits("otter")
    plain = {"pid": {"omega_u": 1.0 / lim.T_u, "omega_psi": 1.0 / lim.T_r, "wave_w": 0.0}}
    line = {
        r["controller"]: r
        for r in wave_filter.decompose_cells("otter", ["paper-line"], controllers=("pid",), seeds=(0,), gains=plain)
    }
    pid = line["pid"]
    assert math.isinf(pid["t_conv"]) and math.isfinite(pid["t_conv_lf"])
    assert pid["max_lf_ss_L"] < 1.0 / 32.0 and pid["frac_wf_above"] > 0.05
    (a,) = wave_filter.decompose_cells("otter", ["circle"], controllers=("aismc-ndo",), seeds=(0,))
    assert math.isinf(a["t_conv"]) and math.isfinite(a["t_conv_lf"])
    assert a["frac_wf_above"] > 0.0 and a["frac_wf_cross_above"] >= 0.8 * a["frac_wf_above"]
    assert a["rmse_wf_cross_ss"] > 3.0 * a["rmse_wf_along_ss"]


def _otter_line(condition):
    from usv_gym import coverage
    from usv_gym.scenarios import make_scenario

    kw = coverage.cell_scenario("otter", "paper-line", condition)
    return make_scenario(kw.pop("scenario"), **kw)


def test_floor_along_the_reference_is_zero_in_calm_water():
    f = wave_filter.floor_along_reference(_otter_line("calm"), 0)
    assert f["rms"] == 0.0 and f["max"] == 0.0 and f["cross_max"] == 0.0
    assert f["t_conv"] == 0.0 and f["frac_above"] == 0.0


def test_floor_along_the_reference_matches_the_straight_run_floor_at_the_episode_heading():
    # the episode's own waves on the line (course 0) against usv_gym.coverage.wave_motion_floor, an independent
    # realisation over 300 peak periods at the same heading to the waves: the same sea, so the same statistics
    # within the sampling spread of a 117 s window (about 15 peak periods)
    from gymnasium.utils import seeding

    from usv_gym import coverage
    from usv_gym.core import Simulator
    from usv_gym.disturbances._kernel import DP_WIND

    sc = _otter_line("rough")
    for seed in (0, 2):
        sim = Simulator(sc, 1)
        sim.reset_row(0, seeding.np_random(seed)[0], None)
        heading = float(sim.dp[0, DP_WIND + 1])  # waves and wind share the sea state's direction
        ref = coverage.wave_motion_floor("otter", 2, heading)
        f = wave_filter.floor_along_reference(sc, seed)
        assert 0.6 < f["rms"] / ref["rms"] < 1.6
        assert 0.5 < f["cross_rms"] / ref["sway_std"] < 2.0
        assert f["max"] >= f["cross_max"] > 0.0
