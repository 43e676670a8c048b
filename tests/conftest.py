import gymnasium as gym
import numpy as np
import pytest

import usv_gym  # noqa: F401  (registers the env ids)


@pytest.fixture
def make_env():
    envs = []

    def _make(**kwargs):
        env = gym.make("USVPathTracking-v0", **kwargs)
        envs.append(env)
        return env

    yield _make
    for e in envs:
        e.close()


def run_actions(env, actions, seed=0, options=None):
    """Step an env through a fixed action sequence; return (obs, rewards, infos)."""
    obs0, info0 = env.reset(seed=seed, options=options)
    obs, rews, infos = [obs0], [], [info0]
    for a in actions:
        o, r, te, tr, info = env.step(a)
        obs.append(o)
        rews.append(r)
        infos.append(info)
        if te or tr:
            break
    return np.array(obs), np.array(rews), infos
