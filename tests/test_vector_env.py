"""The native vector env equals N single envs, and its autoreset modes behave as documented."""

import gymnasium as gym
import numpy as np
import pytest

from usv_gym import core
from usv_gym.core import PARALLEL_MIN_ROWS


@pytest.mark.parametrize("n", [3, PARALLEL_MIN_ROWS + 2])  # serial and threaded kernels
def test_vector_equals_single_envs_step_for_step(n, monkeypatch):
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", None)  # the threaded build from the first step
    kwargs = dict(scenario="random", horizon=20.0)  # short horizon: the run crosses autoresets
    venv = gym.make_vec("USVPathTracking-v0", num_envs=n, **kwargs)
    singles = [gym.make("USVPathTracking-v0", **kwargs) for _ in range(n)]
    seed = 100
    vo, _ = venv.reset(seed=seed)
    so = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(vo, so)
    rng = np.random.default_rng(0)
    pending = np.zeros(n, bool)
    resets = 0
    for _ in range(500):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        vo, vr, vt, vtr, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            if pending[i]:  # Gymnasium's NEXT_STEP autoreset: this step resets sub-env i
                o, _ = e.reset()
                r, t, tr = 0.0, False, False
            else:
                o, r, t, tr, info = e.step(a[i])
                np.testing.assert_array_equal(vinfo["state"][i], info["state"])
                np.testing.assert_array_equal(vinfo["tau_env"][i], info["tau_env"])
            assert np.array_equal(vo[i], o), i
            assert vr[i] == r and vt[i] == t and vtr[i] == tr
        resets += int(pending.sum())
        pending = vt | vtr
    assert resets >= n  # every sub-env went through at least one autoreset


def test_vector_info_layout():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=4)
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.zeros((4, 2)))
    assert info["state"].shape == (4, 6) and info["_state"].all()
    assert info["reward_terms"]["tracking"].shape == (4,)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


def test_same_step_autoreset_reports_final_obs():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, horizon=1.0, autoreset_mode="SameStep")
    venv.reset(seed=0)
    for _ in range(20):
        obs, r, te, tr, info = venv.step(np.zeros((2, 2)))
    assert tr.all() and info["_final_obs"].all()
    assert info["final_obs"][0].shape == obs[0].shape
    assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is already the next episode's first
    assert info["final_info"]["t"][0] == pytest.approx(1.0)
    # next step continues the fresh episode
    _, _, te, tr, info = venv.step(np.zeros((2, 2)))
    assert not tr.any() and info["t"][0] == pytest.approx(0.05)


def test_vector_seed_list_and_errors():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, scenario="random")
    a, _ = venv.reset(seed=[5, 9])
    b, _ = gym.make("USVPathTracking-v0", scenario="random").reset(seed=9)
    assert np.array_equal(a[1], b)
    with pytest.raises(ValueError, match="seed must be"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.make_vec("USVPathTracking-v0", num_envs=2, autoreset_mode="Sometimes")
