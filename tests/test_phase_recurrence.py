"""The phase recurrences of the step kernel (issue 16): the sin/cos of the disturbances' phases at a step's start
are carried from the last step's by angle addition and taken from libm again every ANCHOR_EVERY steps; the RK4
stage headings rotate the step's ψ_k. Exact in real arithmetic, so against the direct evaluation (every value
from libm: the countdown set to ANCHOR_DIRECT) the states may differ only by accumulated roundings."""

import math

import gymnasium as gym
import numpy as np
import pytest

import usv_gym  # noqa: F401  (registers the ids)
from usv_gym.core import Simulator
from usv_gym.disturbances import make_disturbance
from usv_gym.disturbances._kernel import (
    ANCHOR_DIRECT,
    ANCHOR_EVERY,
    CHAIN_TOL,
    DP_CUR_ON,
    DP_SIN,
    DP_WIND_ON,
    ENV_SCRATCH,
    NG,
    NS,
    NW,
    ROT_CUR,
    ROT_FIELDS,
    ROT_WIND,
    S_CHX,
    S_CHY,
    S_CTH,
    S_HX,
    S_HY,
    S_SHX,
    S_SHY,
    S_STH,
    S_TH,
    SC_ANCHOR,
    SC_ROT,
    SC_WAVE,
    prepare_step,
)
from usv_gym.dynamics import pack_vessel
from usv_gym.scenarios import make_scenario
from usv_gym.vessels import DJP_MONOHULL

# bounds of issue 16's numerics rule: positions 1e-9 L, everything else 1e-9 relative
POS_TOL, REL_TOL = 1e-9, 1e-9


def _pair(n, scenario, **kw):
    envs = [
        gym.make_vec("USVPathTracking-v0", num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario, **kw)
        for _ in range(2)
    ]
    envs[1].unwrapped.sim.scratch[:, SC_ANCHOR] = ANCHOR_DIRECT  # every phase from libm, at every step
    return envs


def _max_deviation(scenario, n_steps, n=64, seed=3, **kw):
    """Run the recurrences and the direct evaluation side by side with the same actions (autoresets included);
    return the largest deviations of the states, as fractions of the bounds' scales, and the number of resets."""
    new, direct = _pair(n, scenario, **kw)
    sims = [e.unwrapped.sim for e in (new, direct)]
    L, U = sims[0].vessel.length, sims[0].vessel.u_design
    for e in (new, direct):
        e.reset(seed=seed)
    rng = np.random.default_rng(seed)
    worst = np.zeros(4)  # position / L, ψ, (u, v) / U, r L / U, each relative to max(|value|, its scale)
    resets = 0
    for _ in range(n_steps):
        a = rng.uniform(-1.0, 1.0, (n, 2))
        out = [e.step(a) for e in (new, direct)]
        assert np.array_equal(out[0][2], out[1][2]) and np.array_equal(out[0][3], out[1][3])  # same flags
        resets += int(np.count_nonzero(out[0][2] | out[0][3]))
        s0, s1 = sims[0].state, sims[1].state
        d = np.abs(s0 - s1)
        worst[0] = max(worst[0], d[:, :2].max() / L)
        worst[1] = max(worst[1], (d[:, 2] / np.maximum(np.abs(s1[:, 2]), 1.0)).max())
        worst[2] = max(worst[2], (d[:, 3:5] / np.maximum(np.abs(s1[:, 3:5]), U)).max())
        worst[3] = max(worst[3], (d[:, 5] / np.maximum(np.abs(s1[:, 5]), U / L)).max())
        np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-7, atol=1e-9)  # rewards
        # the recurrence's anchors keep the direct mode's sin/cos and its own apart: the new run did not fall back
    assert sims[1].scratch[0, SC_ANCHOR] == ANCHOR_DIRECT  # resets kept the direct mode
    return worst, resets


def test_paper_sine_full_episode_stays_within_the_bounds_of_the_direct_evaluation():
    n_steps = make_scenario("paper-sine").n_steps
    worst, resets = _max_deviation("paper-sine", n_steps + 50)
    assert resets == 64  # every row truncated once: the autoreset is crossed
    assert worst[0] <= POS_TOL and worst[1:].max() <= REL_TOL, worst
    assert worst.max() > 0.0  # the recurrence is in use (the direct mode is not what both ran)


def test_random_sea_state_5_stays_within_the_bounds_of_the_direct_evaluation_smoke():
    worst, resets = _max_deviation("random", 700, sea_state=5, horizon=30.0)
    assert resets >= 64  # every row ended at least once (horizon 600 steps): autoresets crossed
    assert worst[0] <= POS_TOL and worst[1:].max() <= REL_TOL, worst
    assert worst.max() > 0.0


@pytest.mark.slow
def test_random_sea_state_5_full_episode_stays_within_the_bounds_of_the_direct_evaluation():
    n_steps = make_scenario("random").n_steps
    worst, resets = _max_deviation("random", n_steps + 50, sea_state=5)
    assert resets >= 64
    assert worst[0] <= POS_TOL and worst[1:].max() <= REL_TOL, worst


def test_carried_sin_cos_stay_at_the_direct_values_after_a_full_episode():
    # A drift bug (a wrong increment, a missed correction, no anchor) shows in the kept values themselves: after a
    # full sea-state episode each carried (sin, cos) must still be libm's of its own angle to a few ulp.
    sc = make_scenario("random", sea_state=5)
    sim = Simulator(sc, 4)
    for i in range(4):
        sim.reset_row(i, np.random.default_rng(20 + i))
    rng = np.random.default_rng(1)
    for _ in range(sc.n_steps - 1):
        sim.step(rng.uniform(-1.0, 1.0, (4, 2)))
    assert np.isfinite(sim.state).all()  # lost rows keep being stepped (a bare Simulator does not reset)
    worst = 0.0
    for j in range(NW):
        q = SC_WAVE + j  # component j's field f at SC_WAVE + f NW + j
        for a, s, c in ((S_HX, S_SHX, S_CHX), (S_HY, S_SHY, S_CHY), (S_TH, S_STH, S_CTH)):
            a, s, c = q + a * NW, q + s * NW, q + c * NW
            ang = sim.scratch[:, a]
            worst = max(
                worst, np.abs(sim.scratch[:, s] - np.sin(ang)).max(), np.abs(sim.scratch[:, c] - np.cos(ang)).max()
            )
    assert worst < 1e-13, worst
    # the series terms of the current and the wind: (sin, cos) of θ' + 2z' at the last step's end
    assert sim.dp[:, DP_CUR_ON].all() and sim.dp[:, DP_WIND_ON].all()
    for t in range(ROT_CUR, ROT_WIND + NG):
        r = SC_ROT + ROT_FIELDS * t
        th = sim.scratch[:, r + 3] + sim.scratch[:, r + 4]
        assert np.abs(sim.scratch[:, r + 5] - np.sin(th)).max() < 1e-12
        assert np.abs(sim.scratch[:, r + 6] - np.cos(th)).max() < 1e-12


def test_the_countdown_anchors_every_ANCHOR_EVERY_steps_and_after_a_reset():
    sim = Simulator(make_scenario("paper-sine"), 1)
    sim.reset_row(0, np.random.default_rng(0))
    seen = []
    for _ in range(2 * ANCHOR_EVERY + 1):
        sim.step(np.zeros((1, 2)))
        seen.append(sim.scratch[0, SC_ANCHOR])
    # the first step anchors (a zeroed countdown), then every ANCHOR_EVERY steps
    assert seen[0] == ANCHOR_EVERY - 1 and seen[ANCHOR_EVERY - 1] == 0.0 and seen[ANCHOR_EVERY] == ANCHOR_EVERY - 1
    sim.reset_row(0, np.random.default_rng(0))
    assert sim.scratch[0, SC_ANCHOR] == 0.0  # the new episode anchors at its first step


def test_a_series_term_carries_only_a_phase_it_continues():
    # The step after a jump in t (or another ω, φ) must take its phases from libm: carrying the kept end phase
    # would give the sinusoid of another time.
    vessel = DJP_MONOHULL
    dp = make_disturbance("paper", vessel).sample(np.random.default_rng(0), vessel)[None, :]
    vp = pack_vessel(vessel)[None, :]
    h = 0.025
    kept = np.zeros((1, ENV_SCRATCH))
    for k in range(5):
        prepare_step(dp, kept, vp, 0, 2 * h * k, h, 0.0, 0.0, 0.0)
    assert kept[0, SC_ANCHOR] > 0.0  # the next call would carry
    for t in (2 * h * 5, 40.0):  # the continuation, then a jump
        prepare_step(dp, kept, vp, 0, t, h, 0.0, 0.0, 0.0)
        for term in range(3 * NS):
            r = SC_ROT + ROT_FIELDS * term
            om, ph = dp[0, DP_SIN + 3 * term + 1], dp[0, DP_SIN + 3 * term + 2]
            th = om * t + ph
            assert kept[0, r + 3] == th
            assert abs(kept[0, r + 5] - math.sin(th + 2 * om * h)) < 1e-13
    assert CHAIN_TOL < 1e-6
