"""The Otter USV preset against numbers computed here from the published data (Maritime Robotics' Otter:
L = 2.0 m, B = 1.08 m, top speed about 6 kn; Fossen's otter.py: 55 kg hull + 25 kg payload, bollard pull
24.4 kgf forward / 13.6 kgf astern for the two propellers at ±0.395 m), not from the preset's own code."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import controllers
import usv_gym
from usv_gym import rollout

G = 9.81
OTTER = usv_gym.get_vessel("otter")


def test_main_data():
    assert OTTER.length == 2.0 and OTTER.beam == 1.08
    assert OTTER.m11_rb == OTTER.m22_rb == 55.0 + 25.0  # hull + payload, rigid body
    assert OTTER.scale == 1.0  # full scale: no Froude scaling of the sea states
    # draft from displacement: ∇ = m/ρ over two pontoons of beam 0.25 m, C_b = 0.4
    assert OTTER.draft == pytest.approx((80.0 / 1025.0) / (2 * 0.4 * 0.25 * 2.0), rel=1e-12)


def test_inertia_by_hand():
    xg = (55.0 * 0.2 + 25.0 * 0.05) / 80.0  # 0.153 m
    iz = 55.0 * 0.5**2 + 55.0 * xg**2 + 25.0 * 0.05**2  # kg·m² (R66 = L/4)
    M = OTTER.M
    assert M[0, 0] == pytest.approx(80.0 + 5.5)  # X_u̇ = −0.1·55
    assert M[1, 1] == pytest.approx(80.0 + 82.5)  # Y_v̇ = −1.5·55
    assert M[1, 2] == pytest.approx(80.0 * xg) and M[2, 1] == pytest.approx(80.0 * xg)
    assert M[2, 2] == pytest.approx(iz + 80.0 * xg**2 + 1.7 * iz)  # N_ṙ = −1.7 I_z
    # Fossen's heading autopilot in otter.py quotes "m = 41.4" for the yaw inertia with added mass
    assert M[2, 2] == pytest.approx(41.4, rel=0.04)


def test_time_constants_and_top_speed():
    m11, m22, m33, d11, d22, d33 = OTTER.nominal_diagonal()
    assert m22 / d22 == pytest.approx(1.0) and m33 / d33 == pytest.approx(1.0)  # T_sway = T_yaw = 1 s
    full = 2 * 0.5 * 24.4 * G  # N, both propellers at full forward bollard thrust
    assert OTTER.steady_speed(full) / 0.5144 == pytest.approx(6.0, rel=1e-3)  # knots


def test_tau_box_inside_the_twin_propeller_set():
    tu, tr = OTTER.tau_max
    arm, fwd, rev = 0.395, 0.5 * 24.4 * G, 0.5 * 13.6 * G
    for su in (-1, 1):
        for sr in (-1, 1):
            # τu = T1 + T2, τr = arm (T2 − T1)  ⇒  T1 = (τu − τr/arm)/2, T2 = (τu + τr/arm)/2
            t1 = 0.5 * (su * tu - sr * tr / arm)
            t2 = 0.5 * (su * tu + sr * tr / arm)
            assert -rev - 1e-9 <= t1 <= fwd + 1e-9 and -rev - 1e-9 <= t2 <= fwd + 1e-9
    # and the box uses the astern limit fully (not a needlessly small box)
    assert tu + tr / arm == pytest.approx(2 * rev)


def test_tau_box_design_point_from_the_cruise_speed():
    # the surge limit is sized by the paths' cruise speed: top speed inside the box ≥ 1.5 u_design (room to
    # close an along-track error against the added resistance in waves), and the cruise speed itself needs at
    # most 2/3 of the surge limit
    tu, tr = OTTER.tau_max
    assert OTTER.steady_speed(tu) >= 1.5 * OTTER.u_design
    assert -OTTER.X_u * OTTER.u_design <= 2.0 / 3.0 * tu
    assert tr == pytest.approx(0.395 * (13.6 * G - tu))


def test_cross_flow_coefficients():
    T = OTTER.draft
    bt = 0.25 / (2 * T)
    cd = 1.0836 + (bt - 0.5585) / (0.6464 - 0.5585) * (0.9986 - 1.0836)  # Hoerner's curve, linear in the table
    c = 0.5 * 1026 * T * cd
    assert OTTER.Y_vv == pytest.approx(-c * 2.0)  # pure sway: Y = −c L |v| v
    # pure yaw: N = −c ∫ x·|x r|·x r dx = −c L⁴/32 |r| r, plus otter.py's 10·N_r |r| r
    assert OTTER.N_rr == pytest.approx(10 * OTTER.N_r - c * 2.0**4 / 32)


def test_name_works_everywhere():
    assert usv_gym.get_vessel("otter") is OTTER
    env = gym.make("USVPathTracking-v0", scenario="paper-line", vessel="otter", horizon=20.0)
    for name in ("pid", "smc", "aismc-ndo"):
        tr = rollout(env, controllers.make(name, "otter"), seed=0)
        assert np.all(np.isfinite(tr.state)) and np.all(np.abs(tr.tau) <= np.asarray(OTTER.tau_max) * (1 + 1e-12))
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, vessel="otter", scenario="random")
    venv.reset(seed=0)
    venv.close()


def test_full_scale_sea_state():
    """A real 2 m craft: the sea-state table applies unscaled (scale = 1), unlike CyberShip II (1:70)."""
    from usv_gym.disturbances import SEA_STATE_TABLE

    assert math.isclose(OTTER.scale, 1.0)
    assert SEA_STATE_TABLE[2]["hs"] == pytest.approx(0.3)


def test_hull_form_is_two_pontoons_holding_the_displacement():
    # otter.py: pontoons of beam 0.25 m and block coefficient 0.4 at y = ±0.395 m; the draft follows from 80 kg
    assert (OTTER.hulls, OTTER.hull_beam, OTTER.hull_spacing) == (2, 0.25, pytest.approx(0.79))
    assert OTTER.displacement == pytest.approx(80.0 / 1025.0)
    assert OTTER.block_coefficient == pytest.approx(0.4, rel=1e-12)
    assert OTTER.hull_spacing + OTTER.hull_beam <= OTTER.beam  # inside the 1.08 m overall beam


def test_hull_form_validation():
    from usv_gym.vessels import CYBERSHIP2

    with pytest.raises(ValueError, match="hulls must be 1"):
        OTTER.replace(hulls=3)
    with pytest.raises(ValueError, match="hulls must be 1"):
        OTTER.replace(hulls=True)
    with pytest.raises(ValueError, match="hull_beam .* must be given for a catamaran"):
        CYBERSHIP2.replace(hulls=2, hull_beam=None)
    with pytest.raises(ValueError, match=r"hull_spacing of a catamaran must lie in \[0.25, 0.83"):
        OTTER.replace(hull_spacing=0.9)  # the outer pontoon sides would stick out of the 1.08 m beam
    with pytest.raises(ValueError, match="hull_spacing of a catamaran"):
        OTTER.replace(hull_spacing=0.2)  # overlapping pontoons
    with pytest.raises(ValueError, match="monohull"):
        CYBERSHIP2.replace(hull_spacing=0.1)
    with pytest.raises(ValueError, match="hull_beam must be > 0"):
        OTTER.replace(hull_beam=0.0)
    # a monohull's hull beam is its beam, also after a change of beam
    assert CYBERSHIP2.hull_beam == CYBERSHIP2.beam and CYBERSHIP2.replace(beam=0.2).hull_beam == 0.2


def test_surge_loop_rejects_the_sea_state_2_wave_band():
    # controllers/defaults.py: |S(iω_p)| = ω_p/√(ω_p² + k1²) ≤ 1/3 at the peak of the sea state the Otter is rated for
    # (its rough condition in the coverage matrix), within the thrust authority τu_max/(m11·0.5U)
    from controllers.defaults import WAVE_BAND_HULLS
    from usv_gym import coverage

    assert "otter" in WAVE_BAND_HULLS and coverage.rough_sea_state("otter") == 2
    w_p = 2.0 * math.pi / 7.5  # sea state 2, T_p = 7.5 s (Bales 1983), full scale
    for name in ("smc", "aismc-ndo"):
        k1 = controllers.make(name, "otter").gains.k1
        assert w_p / math.hypot(w_p, k1) == pytest.approx(1.0 / 3.0, rel=1e-9)
        assert k1 <= OTTER.tau_max[0] / (OTTER.M[0, 0] * 0.5 * OTTER.u_design)
    assert controllers.make("smc", "cybership2").gains.k1 == pytest.approx(2.0 / 8.314, rel=0.01)  # 2/T_u unchanged


def test_smc_converges_on_the_line_in_sea_state_2():
    # seed 1 of the coverage matrix's rough line: with the surge loop at 2/T_u (1.81 1/s) the along-track wave motion
    # kept the error crossing L/32 to the end of the run; at √8 ω_p it converges, and the share of steady samples where
    # the wave-frequency error alone exceeds L/32 falls by more than 40 % (measured 0.035 → 0.014)
    from usv_gym import coverage, wave_filter

    (row,) = coverage.run_group("otter", "paper-line", "rough", ["smc"], [1])
    assert row["converged"] and coverage.passes(row)
    hull = {"smc": {"k1": 2.0 / 1.1027, "lam1": 0.4 / 1.1027}}  # 2/T_u, T_u = m11/(−X_u) = 85.5/77.55 s
    (new,) = wave_filter.decompose_cells("otter", ["paper-line"], controllers=("smc",), seeds=(1,))
    (old,) = wave_filter.decompose_cells("otter", ["paper-line"], controllers=("smc",), seeds=(1,), gains=hull)
    assert math.isinf(old["t_conv"])
    assert new["frac_wf_above"] < 0.6 * old["frac_wf_above"]
    assert new["rmse_wf_along_ss"] < 0.9 * old["rmse_wf_along_ss"]


def test_the_paper_sine_is_out_of_reach_against_a_following_sea_state_2_current():
    # The paper's sine made feasible for the Otter in calm water only (x at 0.08 m/s, y = 5.95 sin(0.0384 t) m: the
    # preset before usv_gym.paths.feasible_sine sized it against the current) crosses its crests at 0.08 m/s, slower
    # than the sea-state-2 current (0.1 m/s). A hull steered by a yaw moment turns its velocity *through the water*
    # w = ṗ_d − V_c: with the current 45° off the advance direction (seed 2 of the matrix draws 43°) |w| falls to
    # 0.009 m/s at a crest and its direction turns at |w × p̈_d|/|w|² ≈ 0.9 rad/s, 7 × the top yaw rate; the steady
    # turn needs far more yaw moment than the box. Against the current (180°) the same sine is feasible.
    from usv_gym.disturbances import SeaState
    from usv_gym.paths import Sine, feasible_sine, make_path, path_scale
    from usv_gym.paths.feasibility import TAU_SHARE, steady_turn

    raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(OTTER))
    vx, A = feasible_sine(OTTER, raw.vx, raw.y_terms[0][0], raw.y_terms[0][1], current=0.0)
    w = raw.y_terms[0][1]
    Vc = SeaState(2).parts(OTTER, 0.0)[2].speed
    assert vx < Vc == pytest.approx(0.1)
    assert make_path("paper-sine", OTTER).vx > Vc + 2.0 * 0.02  # the preset: crests faster than the current + 2σ
    r_top = controllers.defaults.hull_limits(OTTER).r_top
    t = np.linspace(0.0, 2.0 * math.pi / w, 2001)

    def worst(direction):
        wx = vx - Vc * math.cos(direction)
        wy = A * w * np.cos(w * t) - Vc * math.sin(direction)
        ay = -A * w * w * np.sin(w * t)
        W = np.hypot(wx, wy)
        r = wx * ay / W**2  # rate of the water-relative course
        tr = max(abs(steady_turn(OTTER, max(a, 1e-6), b)[2]) for a, b in zip(W[::10], r[::10], strict=True))
        return W.min(), np.abs(r).max(), tr

    w_min, r_max, tr = worst(math.radians(45.0))
    assert w_min < 0.015 and r_max > 5.0 * r_top and tr > 10.0 * OTTER.tau_max[1]
    w_min, r_max, tr = worst(math.pi)
    assert r_max < r_top and tr < TAU_SHARE * OTTER.tau_max[1]


def test_the_sea_state_2_floor_crosses_l32_after_the_run_on_every_rough_episode():
    # Why the rough Otter passes are fragile (docs/otter.md, "Robustness of the rough passes"): the first-order wave
    # motion of a *perfectly controlled* Otter along each episode's reference (usv_gym.wave_filter.floor_along_
    # reference, the env's own sea) still exceeds L/32 after the end of the 234.4 s run on every path and seed when
    # the same episode runs 1.5 × as long (the sea and the first 234.4 s are the same). The raw criterion "stays
    # below L/32 from some time on" is then met only by a quiet stretch of the waves at the run's end. Its sway part
    # alone, which no yaw moment cancels, does so on the line, circle and waypoints on at least one seed.
    from usv_gym import coverage, wave_filter
    from usv_gym.scenarios import make_scenario

    sway_late = []
    for path in coverage.PATHS:
        kw = coverage.cell_scenario("otter", path, "rough")
        name = kw.pop("scenario")
        end = make_scenario(name, **kw).horizon_s  # 234.4 s: the coverage matrix's run
        sc = make_scenario(name, **{**kw, "horizon": 1.5 * coverage.HORIZON})
        floors = [wave_filter.floor_along_reference(sc, seed) for seed in (0, 1, 2)]
        assert all(f["t_last"] > end for f in floors), (path, [f["t_last"] for f in floors])
        if path in ("paper-line", "circle", "waypoints"):
            sway_late.append(max(f["cross_t_last"] for f in floors) > end)
    assert len(sway_late) == 3 and all(sway_late)
