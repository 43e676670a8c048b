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
