"""The single env: registration, spaces, checkers, info, termination, truncation, determinism, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import usv_gym
from usv_gym.core import NOBS

from .conftest import run_actions

INFO_KEYS = {
    "t",
    "state",
    "measurement",
    "reference",
    "tau",
    "tau_env",
    "position_error",
    "cross_track_error",
    "reward_terms",
}


def test_registered_with_both_entry_points():
    spec = gym.spec("USVPathTracking-v0")
    assert spec.entry_point == "usv_gym.env:USVPathTrackingEnv"
    assert spec.vector_entry_point == "usv_gym.vector_env:USVPathTrackingVectorEnv"


@pytest.mark.parametrize("kwargs", [{}, {"scenario": "random"}, {"scenario": "paper-sine", "vessel": "cybership2"}])
def test_gymnasium_env_checker(kwargs):
    env = gym.make("USVPathTracking-v0", **kwargs)
    check_env(env.unwrapped, skip_render_check=True)


def test_sb3_env_checker():
    from stable_baselines3.common.env_checker import check_env as sb3_check

    sb3_check(gym.make("USVPathTracking-v0", scenario="random"), warn=True)


def test_default_make_and_keyword_overrides(make_env):
    env = make_env()
    assert env.unwrapped.scenario.name == "paper-line"
    env = make_env(scenario="paper-sine", vessel="cybership2", disturbance="sea-state", sea_state=4, dt=0.05)
    u = env.unwrapped
    assert u.vessel.name == "cybership2" and u.dt == 0.05 and u.scenario.sea_state == 4
    np.testing.assert_array_equal(u.tau_max, [2.0, 1.5])
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (NOBS,) and env.observation_space.contains(obs)
    assert info["sea_state"] == 4
    for attr in ("vessel", "tau_max", "state", "t", "dt"):
        assert hasattr(u, attr)


def test_spaces():
    env = gym.make("USVPathTracking-v0")
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.observation_space.dtype == np.float32


def test_reset_initial_state_exact_and_info_keys(make_env):
    env = make_env(scenario="random")
    x0 = [12.5, -3.25, 0.4, 1.5, -0.1, 0.02]
    _, info = env.reset(seed=3, options={"initial_state": x0})
    np.testing.assert_array_equal(info["state"], x0)
    np.testing.assert_array_equal(env.unwrapped.state, x0)
    _, _, _, _, info = env.step(np.zeros(2))
    assert INFO_KEYS <= set(info)
    assert set(info["reward_terms"]) == {"tracking", "effort", "smoothness", "termination"}
    assert info["state"].shape == (6,) and info["tau_env"].shape == (3,) and info["tau"].shape == (2,)
    np.testing.assert_array_equal(info["measurement"], info["state"])


def test_action_maps_to_tau_and_is_clipped(make_env):
    env = make_env()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5, -0.25], dtype=np.float32))
    np.testing.assert_allclose(info["tau"], [0.5 * 3e5, -0.25 * 2e6])
    _, _, _, _, info = env.step(np.array([3.0, -7.0]))
    np.testing.assert_allclose(info["tau"], [3e5, -2e6])


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_action_raises(make_env, bad):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fast_action_path_equals_the_general_one(make_env, dtype):
    """A (2,) float array (the fast path) gives the same steps as lists and (1, 2) arrays (the general
    path); the action buffer is reused without touching the caller's array."""
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1.5, 1.5, (40, 2)).astype(dtype)
    kept = actions.copy()
    fast = run_actions(make_env(scenario="random"), list(actions), seed=3)
    general = run_actions(make_env(scenario="random"), [a.tolist() for a in actions], seed=3)
    general2 = run_actions(make_env(scenario="random"), [a.reshape(1, 2) for a in actions], seed=3)
    for other in (general, general2):
        for x, y in zip(fast[0], other[0]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(fast[1], other[1])
        for ia, ib in zip(fast[2], other[2]):
            np.testing.assert_array_equal(ia["state"], ib["state"])
            np.testing.assert_array_equal(ia["tau"], ib["tau"])
    np.testing.assert_array_equal(actions, kept)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_non_finite_float_array_action_raises_and_leaves_the_env_alone(make_env, bad, dtype):
    env = make_env()
    env.reset(seed=0)
    env.step(np.array([0.3, 0.1], dtype=dtype))
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=dtype))
    np.testing.assert_array_equal(env.unwrapped.state, before)
    with pytest.raises(ValueError, match=r"shape \(2,\) or \(1, 2\)"):
        env.step(np.zeros(3, dtype=dtype))


def test_reward_is_sum_of_named_terms(make_env):
    env = make_env(scenario="random")
    env.reset(seed=1)
    for a in np.random.default_rng(0).uniform(-1, 1, (50, 2)):
        _, r, _, _, info = env.step(a)
        assert r == pytest.approx(sum(info["reward_terms"].values()), rel=1e-12)
        L = env.unwrapped.vessel.length
        assert info["reward_terms"]["tracking"] == pytest.approx(-min(info["position_error"] / L, 10.0))


def test_truncated_at_horizon(make_env):
    env = make_env(scenario="paper-line", disturbance="none", horizon=2.0, dt=0.1)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[3] for _ in range(20)]
    assert flags == [False] * 19 + [True]


def test_terminated_when_lost(make_env):
    # The line's reference runs away at 10 m/s; a vessel with no thrust is lost beyond 20 L = 640 m.
    env = make_env(scenario="paper-line", disturbance="none")
    env.reset(seed=0)
    for _ in range(4000):
        _, r, term, trunc, info = env.step(np.zeros(2))
        if term:
            break
    assert term and not trunc
    assert info["termination_reason"].startswith("lost")
    assert info["position_error"] > 640.0
    assert info["reward_terms"]["termination"] == -100.0
    assert 55 < info["t"] < 70


def test_nonfinite_state_terminates_with_finite_obs(make_env):
    env = make_env(disturbance="none")
    env.reset(seed=0, options={"initial_state": [0, 0, 0, 1e200, 0, 0]})
    obs, _, term, _, info = env.step(np.ones(2))
    assert term and info["termination_reason"] == "non-finite state"
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(info["state"]))


def test_actuator_lag_and_rate_limit(make_env):
    T = 2.0
    env = make_env(disturbance="none", actuator_lag=T)
    _, _, infos = run_actions(env, [np.array([1.0, 1.0])] * 40)
    k = np.arange(1, 41)
    tau_u = np.array([i["tau"][0] for i in infos[1:]])
    np.testing.assert_allclose(tau_u, 3e5 * (1 - np.exp(-k * 0.05 / T)), rtol=1e-12)
    env = make_env(disturbance="none", actuator_rate=(1e5, 1e6))
    _, _, infos = run_actions(env, [np.array([1.0, -1.0])] * 80)
    tau = np.array([i["tau"] for i in infos[1:]])
    np.testing.assert_allclose(tau[:10, 0], 1e5 * 0.05 * np.arange(1, 11))
    assert np.all(np.abs(np.diff(tau[:, 1])) <= 1e6 * 0.05 + 1e-6)
    np.testing.assert_allclose(tau[-1], [3e5, -2e6])


def test_seeded_determinism_and_seed_sensitivity(make_env):
    acts = [a for a in np.random.default_rng(0).uniform(-1, 1, (200, 2))]
    o1, r1, _ = run_actions(make_env(scenario="random"), acts, seed=11)
    o2, r2, _ = run_actions(make_env(scenario="random"), acts, seed=11)
    o3, r3, _ = run_actions(make_env(scenario="random"), acts, seed=12)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert not np.array_equal(o1[:20], o3[:20])


def test_sensor_noise_only_affects_measurement(make_env):
    noise = (0.5, 0.5, 0.01, 0.05, 0.05, 0.001)
    env = make_env(disturbance="none", sensor_noise=noise)
    _, _, infos = run_actions(env, [np.array([0.5, 0.0])] * 400, seed=2)
    err = np.array([i["measurement"] - i["state"] for i in infos])
    np.testing.assert_allclose(err.std(0), noise, rtol=0.15)
    clean = make_env(disturbance="none")
    _, _, infos_c = run_actions(clean, [np.array([0.5, 0.0])] * 400, seed=2)
    np.testing.assert_array_equal(infos[-1]["state"], infos_c[-1]["state"])


def test_scenario_validation_errors():
    with pytest.raises(ValueError, match="unknown scenario field.*valid fields"):
        gym.make("USVPathTracking-v0", wind_speed=3)
    with pytest.raises(ValueError, match="scenario must be"):
        gym.make("USVPathTracking-v0", scenario="paper-zigzag")
    with pytest.raises(ValueError, match="dt must be"):
        gym.make("USVPathTracking-v0", dt=0.0)
    with pytest.raises(ValueError, match="horizon must be"):
        gym.make("USVPathTracking-v0", horizon=0.01, dt=0.05)
    with pytest.raises(ValueError, match="sea_state must be"):
        gym.make("USVPathTracking-v0", sea_state=9)
    with pytest.raises(ValueError, match="vessel must be"):
        gym.make("USVPathTracking-v0", vessel="queen-mary")
    with pytest.raises(ValueError, match="disturbance must be"):
        gym.make("USVPathTracking-v0", disturbance="hurricane")
    with pytest.raises(ValueError, match="initial_state"):
        gym.make("USVPathTracking-v0").reset(options={"initial_state": [1, 2, 3]})


def test_rgb_render(make_env):
    env = make_env(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, 0.0]))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 1.0  # not a blank frame


def test_rollout_with_callable_policy(make_env):
    env = make_env(scenario="paper-line", horizon=5.0)
    traj = usv_gym.rollout(env, lambda obs: np.array([1.0, 0.0]), seed=0)
    n = 100
    assert traj.truncated and not traj.terminated
    assert traj.state.shape == (n + 1, 6) and traj.tau.shape == (n, 2) and traj.t.shape == (n + 1,)
    np.testing.assert_allclose(traj.t, np.arange(n + 1) * 0.05)
    np.testing.assert_allclose(traj.tau[:, 0], 3e5)
