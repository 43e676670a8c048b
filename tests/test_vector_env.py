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


@pytest.mark.parametrize("noise", [None, (0.5, 0.5, 0.01, 0.05, 0.05, 0.001)])
def test_vector_info_has_the_single_envs_keys_and_values_with_masks(noise):
    kwargs = dict(scenario="random", sensor_noise=noise)
    venv = gym.make_vec("USVPathTracking-v0", num_envs=3, **kwargs)
    single = gym.make("USVPathTracking-v0", **kwargs)
    venv.reset(seed=7)
    single.reset(seed=8)  # sub-env 1
    a = np.array([[0.2, -0.1], [0.7, 0.3], [-1.0, 1.0]])
    for _ in range(3):
        *_, vinfo = venv.step(a)
        *_, info = single.step(a[1])
    assert set(vinfo) == set(info) | {"_" + k for k in info}
    for k, v in info.items():
        assert vinfo["_" + k].tolist() == [True] * 3
        if k == "reward_terms":
            assert set(vinfo[k]) == set(v) | {"_" + t for t in v}
            assert all(vinfo[k][t][1] == v[t] for t in v)
        else:
            np.testing.assert_array_equal(vinfo[k][1], v)
    before = vinfo["state"].copy(), vinfo["reward_terms"]["tracking"].copy(), vinfo["t"].copy()
    venv.step(a)  # the info's arrays are its own: the next step does not change them
    assert np.array_equal(before[0], vinfo["state"]) and np.array_equal(before[1], vinfo["reward_terms"]["tracking"])
    assert np.array_equal(before[2], vinfo["t"])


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


def test_actions_cast_into_the_reused_buffer_equal_the_general_check():
    # A float array of shape (n, 2) is cast into one buffer the env reuses; any other form (lists, ints) takes the
    # general check. Both must step identically, leave the caller's array alone and refuse non-finite entries.
    envs = [
        gym.make_vec("USVPathTracking-v0", num_envs=3, vectorization_mode="vector_entry_point", scenario="paper-sine")
        for _ in range(2)
    ]
    for e in envs:
        e.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        keep = a.copy()
        fast = envs[0].step(a)
        slow = envs[1].step(a.tolist())
        assert np.array_equal(a, keep)
        assert fast[0].tobytes() == slow[0].tobytes() and fast[1].tobytes() == slow[1].tobytes()
    bad = np.zeros((3, 2), dtype=np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        envs[0].step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        envs[0].step(np.zeros((2, 3)))
