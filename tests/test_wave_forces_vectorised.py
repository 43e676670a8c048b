"""The wave forces' branch-free form (``disturbances._kernel._wave_forces_at``, vectorised by LLVM) gives the general
path's numbers bit for bit, on monohulls and twin hulls, at every RK4 stage slot, and hands a stage whose rotations
are beyond the series' range (a fast wave on a coarse step) to the general path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_gym.disturbances import Waves
from usv_gym.disturbances._kernel import ENV_SCRATCH, _wave_forces_at, _wave_forces_general, prepare_step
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
