"""The SB3 adapter: a real (tiny) PPO run on the native vector env."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from usv_gym.sb3 import SB3VecEnv, make_sb3_vec_env


def test_ppo_trains_through_adapter():
    import torch

    torch.set_num_threads(1)
    venv = VecNormalize(make_sb3_vec_env("USVPathTracking-v0", n_envs=4, seed=0, scenario="random", horizon=10.0))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 2) and np.all(np.abs(action) <= 1.0 + 1e-6)


def test_adapter_terminal_observation_and_timelimit():
    venv = make_sb3_vec_env("USVPathTracking-v0", n_envs=2, seed=1, horizon=0.5)
    venv.reset()
    for _ in range(10):
        obs, rew, dones, infos = venv.step(np.zeros((2, 2)))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (11,) for i in infos)


def test_adapter_requires_same_step():
    import gymnasium as gym

    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(gym.make_vec("USVPathTracking-v0", num_envs=2))


@pytest.mark.parametrize("env_id", ["USVPathTracking-v0", "USVGainTuning-v0"])
def test_adapter_without_the_envs_info_arrays_gives_what_it_gives_with_them(env_id):
    """SB3VecEnv switches off the native env's per-step info arrays (it reads only final_obs and the termination
    reasons): the same observations, rewards, dones and per-env infos, over truncations and terminations."""
    kw = dict(n_envs=3, seed=4, scenario="random", horizon=3.0, lost_distance=1.2)
    lean, full = make_sb3_vec_env(env_id, **kw), make_sb3_vec_env(env_id, **kw)
    assert lean.venv.step_info is False
    full.venv.step_info = True
    assert make_sb3_vec_env(env_id, info_keys=("position_error",), **kw).venv.step_info is True
    np.testing.assert_array_equal(lean.reset(), full.reset())
    rng = np.random.default_rng(0)
    seen = {"terminal_observation": 0, "termination_reason": 0, "TimeLimit.truncated": 0}
    for _ in range(40 if env_id == "USVPathTracking-v0" else 8):
        a = rng.uniform(-1, 1, (3, lean.action_space.shape[0])).astype(np.float32)
        out_l, out_f = lean.step(a), full.step(a)
        for x, y in zip(out_l[:3], out_f[:3]):
            np.testing.assert_array_equal(x, y)
        for il, if_ in zip(out_l[3], out_f[3]):
            assert il.keys() == if_.keys()
            for key in il:
                np.testing.assert_array_equal(il[key], if_[key], err_msg=key)
                seen[key] = seen.get(key, 0) + 1
    assert seen["terminal_observation"] > 0 and seen["termination_reason"] > 0  # both kinds of end were compared
