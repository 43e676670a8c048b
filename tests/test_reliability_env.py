"""Reliability of the env layer (issue 11): episode ends in every autoreset mode and through the SB3
adapter, exact action shapes, ValueErrors for bad inputs, finite observations and rewards, and the
sea-state warning.

The vector envs are checked against single envs driven with the same actions and seeds: sub-env i
of a vector env reset with ``seed=s`` must equal a single env reset with ``seed=s + i``, and after an
episode ends its next observation must be that single env's next ``reset()`` (the row's generator
continues, as it does for a single env)."""

import re
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import usv_gym  # noqa: F401  (registers the ids)
from usv_gym.env import USVPathTrackingEnv
from usv_gym.scenarios import Scenario, make_scenario

ROOT = Path(__file__).resolve().parents[1]
NOISE = (0.5, 0.5, 0.01, 0.05, 0.05, 0.001)  # sensor noise: step noise is drawn from each row's generator
# Short episodes that end both ways: lost beyond 2 vessel lengths (the random start is 0.5-3 L away) or at the horizon.
PATH_KW = dict(scenario="random", horizon=10.0, lost_distance=2.0, sensor_noise=NOISE)
GAIN_KW = dict(scenario="random", horizon=15.0, lost_distance=2.0, sensor_noise=NOISE)
ENVS = {
    "path": ("USVPathTracking-v0", PATH_KW, 600),
    "gain": ("USVGainTuning-v0", GAIN_KW, 60),
}
SEED = 40


def _drive(env_id, kw, mode, steps, n=3):
    """Drive a native vector env and n single envs with the same random actions; assert equality of
    everything the vector env returns, in the given autoreset mode. Returns counts of episode ends."""
    venv = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    k = venv.single_action_space.shape[0]
    vo, _ = venv.reset(seed=SEED)
    for i, e in enumerate(singles):
        assert np.array_equal(vo[i], e.reset(seed=SEED + i)[0])
    rng = np.random.default_rng(0)
    pending = np.zeros(n, bool)
    counts = Counter()
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, k)).astype(np.float32)
        vo, vr, vte, vtr, vinfo = venv.step(a)
        assert vo.dtype == np.float32 and np.all(np.isfinite(vo))
        for i, e in enumerate(singles):
            if mode == AutoresetMode.NEXT_STEP and pending[i]:  # this step resets sub-env i
                o, _ = e.reset()
                r, te, tr, info = 0.0, False, False, None
            else:
                o, r, te, tr, info = e.step(a[i])
                src = vinfo["final_info"] if mode == AutoresetMode.SAME_STEP and (te or tr) else vinfo
                np.testing.assert_array_equal(src["state"][i], info["state"])
                np.testing.assert_array_equal(src["position_error"][i], info["position_error"])
            assert (vr[i], vte[i], vtr[i]) == (r, te, tr), i
            if te:
                counts[info["termination_reason"]] += 1
                assert vinfo["termination_reason"][i] == info["termination_reason"]
                assert vinfo["_termination_reason"][i]
            elif "termination_reason" in vinfo:
                assert vinfo["termination_reason"][i] == "" and not vinfo["_termination_reason"][i]
            counts["truncated"] += tr
            if mode == AutoresetMode.SAME_STEP:
                ended = te or tr
                assert bool(vinfo.get("_final_obs", np.zeros(n, bool))[i]) == ended
                if ended:
                    final = vinfo["final_obs"][i]
                    assert final.dtype == np.float32 and np.array_equal(final, o)
                    fi = vinfo["final_info"]
                    assert vinfo["_final_info"][i] and fi["t"][i] == info["t"]
                    if te:
                        assert fi["termination_reason"][i] == info["termination_reason"]
                    o, _ = e.reset()  # the returned observation starts the row's next episode
            assert np.array_equal(vo[i], o), i
        done = vte | vtr
        if mode == AutoresetMode.DISABLED and done.any():
            ro, rinfo = venv.reset(options={"reset_mask": done})
            for i in range(n):
                assert np.array_equal(ro[i], singles[i].reset()[0] if done[i] else vo[i]), i
                assert rinfo["_state"][i] == done[i]
        pending = done
    return counts


@pytest.mark.parametrize("mode", list(AutoresetMode), ids=lambda m: m.value)
@pytest.mark.parametrize("which", list(ENVS))
def test_vector_envs_end_episodes_like_single_envs(which, mode):
    env_id, kw, steps = ENVS[which]
    counts = _drive(env_id, kw, mode, steps)
    assert counts["truncated"] >= 2, counts
    assert sum(v for key, v in counts.items() if key.startswith("lost")) >= 2, counts


def test_nonfinite_termination_in_same_step_mode():
    # A row whose state overflows is terminated with reason "non-finite state"; the other row runs on.
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, autoreset_mode="SameStep")
    venv.reset(seed=0, options={"initial_state": [[40, 20, 0, 0, 0, 0], [1e300, -1e300, 0.1, 1e300, -1e300, 1e300]]})
    obs, r, te, tr, info = venv.step(np.ones((2, 2)))
    assert list(te) == [False, True] and not tr.any()
    assert list(info["termination_reason"]) == ["", "non-finite state"]
    assert info["final_info"]["termination_reason"][1] == "non-finite state"
    assert np.all(np.isfinite(info["final_info"]["tau_env"])) and np.all(np.isfinite(info["tau_env"]))
    single = USVPathTrackingEnv()
    single.reset(seed=1)  # row 1's generator: seeded 0 + 1, then used by one reset
    assert np.array_equal(obs[1], single.reset()[0]) and np.all(np.isfinite(r))


# --------------------------------------------------------------------------- SB3 adapter
def test_sb3_adapter_survives_the_first_lost_episode():
    """The issue's reproduction: default scenario, two envs, constant full action; the first episode end
    (at about 1,400 steps) is a termination, which crashed with KeyError: 0."""
    from usv_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("USVPathTracking-v0", n_envs=2, seed=0)
    single = gym.make("USVPathTracking-v0")
    venv.reset()
    o_single, _ = single.reset(seed=0)
    a = np.ones((2, 2), dtype=np.float32)
    for k in range(4000):
        obs, rew, dones, infos = venv.step(a)
        o_single, r, te, tr, info = single.step(a[0])
        if dones.any():
            ended_at = k + 1
            break
    assert dones[0] and te and not tr and 1000 < ended_at < 2000, ended_at
    assert infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["termination_reason"] == info["termination_reason"]
    assert info["termination_reason"].startswith("lost")
    assert np.array_equal(infos[0]["terminal_observation"], o_single)
    assert np.array_equal(obs[0], single.reset()[0])  # the next observation starts a fresh episode
    assert np.float32(r) == rew[0]


@pytest.mark.parametrize("which", list(ENVS))
def test_sb3_adapter_terminal_observation_and_time_limits(which):
    from usv_gym.sb3 import make_sb3_vec_env

    env_id, kw, steps = ENVS[which]
    n = 3
    venv = make_sb3_vec_env(env_id, n_envs=n, seed=SEED, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs = venv.reset()
    for i, e in enumerate(singles):
        assert np.array_equal(obs[i], e.reset(seed=SEED + i)[0])
    k = venv.action_space.shape[0]
    rng = np.random.default_rng(0)
    counts = Counter()
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, k)).astype(np.float32)
        obs, rew, dones, infos = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, info = e.step(a[i])
            assert rew[i] == np.float32(r) and dones[i] == (te or tr)
            if te or tr:
                assert np.array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (tr and not te)
                assert infos[i].get("termination_reason", "") == (info["termination_reason"] if te else "")
                counts["terminated" if te else "truncated"] += 1
                o, _ = e.reset()
            else:
                assert "terminal_observation" not in infos[i]
            assert np.array_equal(obs[i], o)
    assert counts["terminated"] >= 2 and counts["truncated"] >= 2, counts


def _soak(total_timesteps: int, horizon: float, n_envs: int = 8):
    """PPO through the adapter on the random scenario with lost_distance = 1.5 vessel lengths (most
    random starts are 0.5-3 L away, so many episodes end early); counts the episode ends."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from usv_gym.sb3 import make_sb3_vec_env

    class Count(BaseCallback):
        def __init__(self):
            super().__init__()
            self.counts = Counter()

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"]):
                if done:
                    assert np.all(np.isfinite(info["terminal_observation"]))
                    key = "truncated" if info["TimeLimit.truncated"] else info["termination_reason"]
                    self.counts[key] += 1
            assert np.all(np.isfinite(self.locals["rewards"]))
            return True

    torch.set_num_threads(1)
    venv = make_sb3_vec_env("USVPathTracking-v0", n_envs=n_envs, seed=0, scenario="random", lost_distance=1.5,
                            horizon=horizon)  # fmt: skip
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=1, seed=0, device="cpu")
    cb = Count()
    model.learn(total_timesteps=total_timesteps, callback=cb)
    assert model.num_timesteps >= total_timesteps
    return cb.counts


def test_soak_ppo_through_the_adapter_short():
    counts = _soak(4096, horizon=5.0)
    lost = sum(v for k, v in counts.items() if k.startswith("lost"))
    assert lost >= 1 and counts["truncated"] >= 1, counts


@pytest.mark.slow
def test_soak_ppo_through_the_adapter_long():
    counts = _soak(300_000, horizon=20.0)
    print("episode ends:", dict(counts))  # shown with -s
    lost = sum(v for k, v in counts.items() if k.startswith("lost"))
    assert lost >= 100 and counts["truncated"] >= 10, counts


def test_train_py_survives_early_episode_ends(tmp_path):
    """train.py with a config whose episodes mostly end early (lost beyond 1.5 vessel lengths) completes."""
    pytest.importorskip("stable_baselines3")
    cfg = tmp_path / "lost.yml"
    cfg.write_text(
        """
USVGainTuning-v0:
  n_envs: 2
  n_timesteps: 512
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 128
  batch_size: 128
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16])"
  env_kwargs:
    scenario: random
    horizon: 20.0
    lost_distance: 1.5
"""
    )
    res = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--no-progress", "--config", str(cfg), "--out", str(tmp_path),
         "--name", "lost", "--eval-freq", "256", "--eval-episodes", "2", "--checkpoint-freq", "256"],
        capture_output=True, text=True, timeout=900, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "lost" / "model.zip").exists()
    lines = (tmp_path / "lost" / "monitor.csv").read_text().splitlines()
    episodes = [ln.split(",") for ln in lines[2:]]  # header comment, column names
    assert len(episodes) >= 2  # episodes did end (early: 20 decisions would be the horizon)
    assert any(int(float(ep[1])) < 20 for ep in episodes), episodes


# --------------------------------------------------------------------------- action shapes
@pytest.mark.parametrize("shape", [(2, 3), (6,), (1, 6), (3, 2, 1), (3, 1), ()])
def test_vector_action_must_be_exactly_n_by_2(shape):
    venv = gym.make_vec("USVPathTracking-v0", num_envs=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape(f"action must have shape (3, 2), got shape {shape}")):
        venv.step(np.zeros(shape))  # e.g. a transposed (2, N) or flat (2N,) batch: refused, not reshaped


def test_gain_vector_action_shape():
    venv = gym.make_vec("USVGainTuning-v0", num_envs=2, scenario="random", horizon=5.0)
    venv.reset(seed=0)
    k = venv.single_action_space.shape[0]
    with pytest.raises(ValueError, match=rf"action must have shape \(2, {k}\), got shape \({k}, 2\)"):
        venv.step(np.zeros((k, 2)))
    venv.step(np.zeros((2, k)))


@pytest.mark.parametrize("shape, ok", [((2,), True), ((1, 2), True), ((2, 1), False), ((4,), False), ((1,), False)])
def test_single_env_action_shape(shape, ok):
    env = USVPathTrackingEnv()
    env.reset(seed=0)
    if ok:
        env.step(np.zeros(shape))
    else:
        with pytest.raises(ValueError, match=r"action must have shape \(2,\) or \(1, 2\)"):
            env.step(np.zeros(shape))


# --------------------------------------------------------------------------- ValueErrors naming the field
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"dt": 1e-320}, "dt"),
        ({"dt": 1e-10}, "dt"),
        ({"horizon": 1e308}, "horizon"),
        ({"horizon": 1e13}, "horizon"),
        ({"vessel": [1, 2]}, "vessel"),
        ({"vessel": {"paper": 1}}, "vessel"),
        ({"reference_vessel": ["paper"]}, "reference_vessel"),
        ({"path": ["paper-line"]}, "path"),
        ({"disturbance": [["paper"]]}, "disturbance"),
        ({"sea_state_range": {0: 1}}, "sea_state_range"),
        ({"sea_state_range": {0: 1, 1: 2}, "sea_state": None}, "sea_state_range"),
        ({"sea_state_range": {0, 1}}, "sea_state_range"),
        ({"initial_state": {1: 2}}, "initial_state"),
        ({"sensor_noise": np.zeros((2, 3))}, "sensor_noise"),
        ({"sea_state": 3.0}, "sea_state"),
        ({"sea_state": np.float64(3)}, "sea_state"),
        ({"sea_state": True}, "sea_state"),
        ({"lost_distance": 10**400}, "lost_distance"),
        ({"initial_offset": (1e300, 1e308)}, "initial_offset"),
        ({"initial_speed": (0.0, 1e308)}, "initial_speed"),
        ({"sensor_noise": (1e308,) * 6}, "sensor_noise"),
        ({"sensor_noise": (0, 0, 4.0, 0, 0, 0)}, "sensor_noise"),  # heading std beyond pi
        ({"reward_tracking": 1e308}, "reward_tracking"),
        ({"reward_lost": 1e7}, "reward_lost"),
    ],
)
def test_bad_scenario_values_are_value_errors_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field} must be"):
        gym.make("USVPathTracking-v0", **kwargs)
    with pytest.raises(ValueError, match=rf"^{field} must be"):
        gym.make_vec("USVPathTracking-v0", num_envs=2, **kwargs)


def test_num_envs_must_be_a_positive_integer():
    for env_id in ("USVPathTracking-v0", "USVGainTuning-v0"):
        for bad in (0, True, 2.0):
            with pytest.raises(ValueError, match="num_envs must be"):
                gym.make_vec(env_id, num_envs=bad, vectorization_mode="vector_entry_point", scenario="random")


def test_bad_gain_env_values_are_value_errors():
    for kwargs, field in [
        ({"reward_precision": 1e308}, "reward_precision"),
        ({"max_log_rate": float("nan")}, "max_log_rate"),
        ({"max_log_rate": -0.1}, "max_log_rate"),
        ({"gain_names": "k"}, "gain_names"),
        ({"gain_names": []}, "gain_names"),
        ({"dt": 1e-320}, "dt"),
    ]:
        with pytest.raises(ValueError, match=rf"^{field} must"):
            gym.make("USVGainTuning-v0", scenario="random", **kwargs)


@pytest.mark.parametrize("seed", [1.5, -1, "3", True, [1]])
def test_bad_seed_is_a_value_error(seed):
    with pytest.raises(ValueError, match="seed must be"):
        USVPathTrackingEnv().reset(seed=seed)
    with pytest.raises(ValueError, match="seed must be"):
        gym.make_vec("USVPathTracking-v0", num_envs=2).reset(seed=seed)


def test_bad_vector_reset_options_are_value_errors():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=3)
    for opts, needle in [
        ({"initial_state": np.zeros((2, 6))}, r"options\['initial_state'\]"),
        ({"initial_state": np.zeros((3, 5))}, r"options\['initial_state'\]"),
        ({"initial_state": [[0, 0, 0, 0, 0, 0], [1, 2]]}, r"options\['initial_state'\]"),
        ({"initial_state": np.full(6, np.nan)}, r"options\['initial_state'\]"),
        ({"reset_mask": [True] * 4}, r"options\['reset_mask'\]"),
        ({"reset_mask": [True] * 2}, r"options\['reset_mask'\]"),
        ({"reset_mask": [1, 0, 1]}, r"options\['reset_mask'\]"),
        ({"warp": 1}, "unknown reset option"),
    ]:
        with pytest.raises(ValueError, match=needle):
            venv.reset(seed=0, options=opts)
    venv.reset(seed=[1, 2, 3], options={"reset_mask": np.array([True, False, True])})


def test_numpy_scalars_are_accepted_as_numbers():
    env = gym.make("USVPathTracking-v0", dt=np.float32(0.05), sea_state=np.int64(3), horizon=np.float64(20.0),
                   lost_distance=np.int32(20), initial_state=np.array([40.0, 20, 0, 0, 0, 0]))  # fmt: skip
    sc = env.unwrapped.scenario
    assert type(sc.sea_state) is int and sc.sea_state == 3 and type(sc.dt) is float
    assert sc.dt == float(np.float32(0.05)) and sc.n_steps == round(20.0 / float(np.float32(0.05)))
    obs, _ = env.reset(seed=np.int64(3), options={"initial_state": np.array([40.0, 20, 0, 0, 0, 0], np.float32)})
    np.testing.assert_array_equal(obs, gym.make("USVPathTracking-v0", horizon=20.0).reset(seed=3)[0])
    rnd = make_scenario("random", sea_state_range=(np.int64(1), np.int8(4)), initial_offset=np.array([0.5, 1.0]))
    assert rnd.sea_state_range == (1, 4) and type(rnd.sea_state_range[1]) is int
    venv = gym.make_vec("USVPathTracking-v0", num_envs=np.int64(2), dt=np.float32(0.1))
    venv.reset(seed=np.int64(0))
    venv.reset(seed=[np.int64(4), np.uint8(5)])
    g = gym.make("USVGainTuning-v0", scenario="random", action_period=np.float32(1.0), c=np.float32(0.5),
                 reward_lost=np.int64(10), max_log_rate=np.float32(0.1))  # fmt: skip
    g.reset(seed=np.int64(0))
    assert g.unwrapped.core.substeps == 20


# --------------------------------------------------------------------------- finite observations and rewards
def test_extreme_finite_inputs_give_finite_observations_and_rewards():
    cases = [
        dict(scenario="random", initial_offset=(9e3, 1e4), initial_speed=(10.0, 10.0)),
        dict(scenario="random", sensor_noise=(320.0, 320.0, np.pi, 100.0, 100.0, 3.125)),
        dict(reward_tracking=1e6, reward_effort=1e6, reward_smoothness=1e6, reward_lost=1e6, lost_distance=1e300),
        dict(paper_amplitudes=(1e300, 1e300, 1e300)),
        dict(disturbance="sea-state", sea_state=6, dt=1.0),
    ]
    for kw in cases:
        venv = gym.make_vec("USVPathTracking-v0", num_envs=2, autoreset_mode="SameStep", **kw)
        obs, _ = venv.reset(seed=0)
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), kw
        rng = np.random.default_rng(0)
        for _ in range(50):
            obs, r, te, tr, info = venv.step(rng.uniform(-1, 1, (2, 2)))
            assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), kw
            assert np.all(np.isfinite(r)) and np.all(np.isfinite(r.astype(np.float32))), kw
            assert np.all(np.isfinite(info["tau_env"])) and np.all(np.isfinite(info["state"])), kw


@pytest.mark.parametrize(
    "x0",
    [
        [1.7e308, 1.7e308, 0.7, 0.0, 0.0, 0.0],
        [1e300, -1e300, 0.1, 1e300, -1e300, 1e300],
        [0.0, 0.0, 1e300, 0.0, 0.0, 0.0],
        [40.0, 20.0, 0.0, 1e200, 0.0, 0.0],
    ],
)
def test_extreme_initial_states_give_finite_observations_and_info(x0):
    for disturbance in ("paper", "sea-state"):
        env = USVPathTrackingEnv(disturbance=disturbance, sea_state=6 if disturbance == "sea-state" else 3)
        obs, _ = env.reset(seed=0, options={"initial_state": x0})
        assert np.all(np.isfinite(obs))
        obs, r, te, tr, info = env.step(np.ones(2))
        assert np.all(np.isfinite(obs)) and np.isfinite(r) and obs.dtype == np.float32
        assert np.all(np.isfinite(info["tau_env"])), (x0, info)
        assert all(np.isfinite(v) for v in info["reward_terms"].values())


def test_gain_env_rewards_finite_when_the_error_overflows():
    env = gym.make("USVGainTuning-v0", scenario="random")
    obs, _ = env.reset(seed=0, options={"initial_state": [1.7e308, 1.7e308, 0.7, 0.0, 0.0, 0.0]})
    assert np.all(np.isfinite(obs))
    obs, r, te, tr, info = env.step(np.zeros(env.action_space.shape))
    assert te and np.isfinite(r) and np.all(np.isfinite(obs))
    assert all(np.isfinite(v) for v in info["reward_terms"].values())


# --------------------------------------------------------------------------- sea state without a sea-state disturbance
def test_sea_state_ignored_by_the_disturbance_warns():
    for kw in (
        dict(sea_state=6),
        dict(sea_state=6, disturbance="none"),
        dict(sea_state=0, disturbance="paper"),
        dict(scenario="random", disturbance="paper"),  # random sea state, drawn for nothing
    ):
        with pytest.warns(UserWarning, match=r"sea_state.*no effect with disturbance"):
            gym.make("USVPathTracking-v0", **kw)
    with pytest.warns(UserWarning, match="sea_state=5 has no effect with disturbance='paper'"):
        Scenario(sea_state=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for kw in (
            {},  # the paper presets: default sea state 3 with the paper's disturbance
            dict(scenario="paper-sine"),
            dict(sea_state=6, disturbance="sea-state"),
            dict(sea_state=2, disturbance="paper+wind"),
            dict(scenario="random"),
            dict(scenario="robustness"),
        ):
            gym.make("USVPathTracking-v0", **kw)
