"""The wave forces' branch-free form (``disturbances._kernel._wave_forces_at``, vectorised by LLVM) gives the general
path's numbers bit for bit, on monohulls and twin hulls, at every RK4 stage slot, and hands a stage whose rotations
are beyond the series' range (a fast wave on a coarse step) to the general path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_gym.disturbances import Waves
from usv_gym.disturbances._kernel import (
    ENV_SCRATCH,
    _start_waves,
    _start_waves_general,
    _wave_forces_at,
    _wave_forces_general,
    prepare_step,
)
from usv_gym.dynamics import pack_vessel
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, OTTER


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2, OTTER], ids=lambda v: v.name)
# 0.025 s: every stage on the branch-free path (the paper's dt/2); 4 s: rotations beyond the series' range, taken by
# the general path (without that hand-over these cases fail: checked by disabling it)
@pytest.mark.parametrize("h", [0.025, 0.5, 4.0])
def test_the_branch_free_wave_forces_are_the_general_paths_bits(vessel, h):
    rng = np.random.default_rng(11)
    dp = Waves(hs=2.0, tp=6.0, direction=0.4, spreading=0.5).sample(np.random.default_rng(5), vessel)[None, :]
    vp = pack_vessel(vessel)[None, :]
    for _ in range(20):
        sc = np.zeros((1, ENV_SCRATCH))
        t0, x0, y0, psi = rng.uniform(0, 500), rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)
        prepare_step(dp, sc, vp, 0, t0, h, x0, y0, psi)
        for slot in (0, 1, 2):
            dx, dy = (rng.uniform(-1, 1, 2) * 3.0 * h) if slot else (0.0, 0.0)
            ps = psi + (rng.uniform(-0.2, 0.2) * h if slot else 0.0)  # a yaw rate up to 0.2 rad/s
            args = (dp, sc, vp, 0, t0 + slot * h, slot, x0 + dx, y0 + dy, math.cos(ps), math.sin(ps), 10.0, -3.0, 7.0)
            before = sc.copy()
            got, want = _wave_forces_at(*args), _wave_forces_general(*args)
            assert got == want, (slot, got, want)  # bit for bit
            np.testing.assert_array_equal(sc, before)  # a stage only reads the scratch row
            assert want != (10.0, -3.0, 7.0)  # the waves really added something


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, OTTER], ids=lambda v: v.name)
def test_the_direct_mode_evaluates_each_stage_from_its_own_angles(vessel):
    """With the countdown at ANCHOR_DIRECT (the reference of the numerics tests) a stage's wave forces are libm's and
    the plain sinc formulas at the stage's own (t, x, y, ψ): the same bits whichever step start was prepared (a
    rotated evaluation depends on it in its last bits), and the rotated, shared-reciprocal path agrees to 2e-11 of
    the largest force (the yaw moment's sinc′ terms cancel: 520834a's rotated path was 9.5e-12 off a numpy
    reference)."""
    from usv_gym.disturbances._kernel import ANCHOR_DIRECT, SC_ANCHOR

    dp = Waves(hs=2.0, tp=6.0, direction=0.4, spreading=0.5).sample(np.random.default_rng(5), vessel)[None, :]
    vp = pack_vessel(vessel)[None, :]
    rng = np.random.default_rng(2)
    h = 0.025
    differs = 0
    for _ in range(20):
        t0, x0, y0, psi = rng.uniform(0, 500), rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)
        dx, dy, dpsi = rng.uniform(-1, 1, 3) * 3.0 * h
        t, x, y, ps = t0 + h, x0 + dx, y0 + dy, psi + dpsi / 15.0
        got = {}
        for mode, start in (("direct", (t0, x0, y0, psi)), ("direct", (t0 - h, x0 - dx, y0 + dy, psi - dpsi)),
                            ("rotated", (t0, x0, y0, psi))):  # fmt: skip
            sc = np.zeros((1, ENV_SCRATCH))
            if mode == "direct":
                sc[0, SC_ANCHOR] = ANCHOR_DIRECT
            prepare_step(dp, sc, vp, 0, start[0], h, start[1], start[2], start[3])
            slot = round((t - start[0]) / h)
            f = _wave_forces_at(dp, sc, vp, 0, t, slot, x, y, math.cos(ps), math.sin(ps), 0.0, 0.0, 0.0)
            assert f == _wave_forces_general(dp, sc, vp, 0, t, slot, x, y, math.cos(ps), math.sin(ps), 0.0, 0.0, 0.0)
            got.setdefault(mode, []).append(np.array(f))
        np.testing.assert_array_equal(got["direct"][0], got["direct"][1])  # from the stage's own angles
        scale = np.abs(got["direct"][0]).max()
        np.testing.assert_allclose(got["rotated"][0], got["direct"][0], rtol=0, atol=2e-11 * scale)
        differs += not np.array_equal(got["rotated"][0], got["direct"][0])
    assert differs > 0  # the direct mode is another computation, not the rotated one


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2, OTTER], ids=lambda v: v.name)
# a step of 0.05 s: every increment within the branch-free loop's series; 1 s and 8 s: phase increments beyond 1 rad
# (and heading ones beyond 1/8), handed to the general loop (without the hand-over these cases fail)
@pytest.mark.parametrize("dt", [0.05, 1.0, 8.0])
def test_the_branch_free_carried_step_start_is_the_general_loops_bits(vessel, dt):
    dp = Waves(hs=2.0, tp=6.0, direction=0.4, spreading=0.5).sample(np.random.default_rng(5), vessel)[None, :]
    vp = pack_vessel(vessel)[None, :]
    rng = np.random.default_rng(4)
    for _ in range(20):
        sc = np.zeros((1, ENV_SCRATCH))
        t0, x0, y0, psi = rng.uniform(0, 500), rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)
        _start_waves(dp, sc, vp, 0, t0, x0, y0, psi, False)  # an anchored start (libm)
        dx, dy = rng.uniform(-1, 1, 2) * 3.0 * dt
        dpsi = rng.uniform(-0.3, 0.3) * dt
        a, b = sc.copy(), sc.copy()
        _start_waves(dp, a, vp, 0, t0 + dt, x0 + dx, y0 + dy, psi + dpsi, True)
        _start_waves_general(dp, b, vp, 0, t0 + dt, x0 + dx, y0 + dy, psi + dpsi, True)
        np.testing.assert_array_equal(a, b)  # bit for bit
        assert not np.array_equal(a, sc)
