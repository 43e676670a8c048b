"""Values the step kernel keeps between steps instead of recomputing them: each must be exactly what a
fresh computation gives (the kernels stay bit for bit what they were)."""

import numpy as np
import pytest

from usv_gym.disturbances import make_disturbance
from usv_gym.disturbances._kernel import (
    ANCHOR_DIRECT,
    ENV_SCRATCH,
    NSERIES,
    ROT_FIELDS,
    SC_ANCHOR,
    SC_ROT,
    SC_SERIES,
    prepare_step,
    sincos_near,
)
from usv_gym.dynamics import pack_vessel
from usv_gym.vessels import DJP_MONOHULL


@pytest.mark.parametrize("name", ["paper", "current", "wind", "sea-state"])
def test_kept_stage_rotations_give_the_series_of_a_fresh_scratch(name):
    # prepare_step keeps each series term's stage rotation sincos_near(ω h); a later step (and a step
    # after the env's dt changes h) must give exactly the slots a zeroed scratch row gives. (In the direct mode of
    # the phase recurrences, so that each step's phases at t are libm's, as a fresh row's first step takes them;
    # the recurrences themselves are bounded against that mode in test_phase_recurrence.)
    vessel = DJP_MONOHULL
    dp = make_disturbance(name, vessel, sea_state=4).sample(np.random.default_rng(2), vessel)[None, :]
    vp = pack_vessel(vessel)[None, :]
    kept = np.zeros((1, ENV_SCRATCH))
    kept[0, SC_ANCHOR] = ANCHOR_DIRECT
    series = slice(SC_SERIES, SC_SERIES + 3 * NSERIES)
    for t, h in [(0.0, 0.05), (0.1, 0.05), (7.3, 0.05), (7.4, 0.025), (9.0, 0.0), (9.1, 0.05)]:
        fresh = np.zeros((1, ENV_SCRATCH))
        prepare_step(dp, fresh, vp, 0, t, h, 1.0, 2.0, 0.3)
        prepare_step(dp, kept, vp, 0, t, h, 1.0, 2.0, 0.3)
        assert kept[0, series].tobytes() == fresh[0, series].tobytes()
        if h == 0.0:  # three slots at the same time: a zero rotation must be (sin 0, cos 0) = (0, 1)
            slots = kept[0, series].reshape(3, NSERIES)
            assert slots[1].tobytes() == slots[0].tobytes() == slots[2].tobytes()
    assert np.any(kept[0, SC_ROT:] != 0.0)  # something was kept


def test_a_kept_rotation_is_sincos_near_of_its_argument():
    vessel = DJP_MONOHULL
    dp = make_disturbance("paper", vessel).sample(np.random.default_rng(0), vessel)[None, :]
    scratch = np.zeros((1, ENV_SCRATCH))
    prepare_step(dp, scratch, pack_vessel(vessel)[None, :], 0, 3.0, 0.05, 0.0, 0.0, 0.0)
    rot = scratch[0, SC_ROT : SC_ROT + 6 * ROT_FIELDS].reshape(6, ROT_FIELDS)  # the paper sinusoid's six terms
    for z, s, c in rot[:, :3]:
        assert z != 0.0 and (s, c) == sincos_near(z)


def test_the_heading_kept_by_the_observation_is_used_only_for_that_heading():
    # A step keeps (ψ, sin ψ, cos ψ) of the measured heading for the next step's first RK4 stage; a kept
    # entry for another heading (or garbage in its sin/cos) must not change a step.
    import math

    from usv_gym.core import Simulator
    from usv_gym.disturbances._kernel import SC_PSI
    from usv_gym.scenarios import make_scenario

    sims = [Simulator(make_scenario("paper-sine"), 3) for _ in range(2)]
    for sim in sims:
        for i in range(3):
            sim.reset_row(i, np.random.default_rng(10 + i))
    action = np.array([[0.3, -0.2], [1.0, 1.0], [-0.5, 0.1]])
    for _ in range(5):
        for sim in sims:
            sim.step(action)
        for i in range(3):
            psi = sims[0].meas[i, 2]
            assert tuple(sims[0].scratch[i, SC_PSI : SC_PSI + 3]) == (psi, math.sin(psi), math.cos(psi))
        assert sims[0].state.tobytes() == sims[1].state.tobytes()
        sims[1].scratch[:, SC_PSI] += 1e-9  # a nearby heading, and wrong values: never read
        sims[1].scratch[:, SC_PSI + 1 : SC_PSI + 3] = 7.0
