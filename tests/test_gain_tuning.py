"""USVGainTuning-v0 (RL-SMC): checkers, gain bounds, residual limits, vector = single, deployment equality."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")

from agents.gain_tuning import GainTuningCore

FAST = dict(scenario="random", horizon=20.0)


def test_registered_with_both_entry_points():
    spec = gym.spec("USVGainTuning-v0")
    assert spec.entry_point == "agents.gain_tuning:USVGainTuningEnv"
    assert spec.vector_entry_point == "agents.gain_tuning:USVGainTuningVectorEnv"


@pytest.mark.parametrize("base", ["aismc-ndo", "smc", "pid"])
def test_gymnasium_and_sb3_checkers(base):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("USVGainTuning-v0", base_controller=base, **FAST)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check(gym.make("USVGainTuning-v0", base_controller=base, **FAST), warn=True)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.lists(st.sampled_from([-1.0, -0.3, 0.0, 0.7, 1.0, -5.0, 5.0]), min_size=10, max_size=10),
        min_size=1,
        max_size=8,
    )
)
def test_gains_stay_in_bounds_for_any_action(actions):
    core = GainTuningCore(1, **FAST)
    core.reset_row(0, np.random.default_rng(0))
    sched = core.schedule
    prev = sched.log.copy()
    for a in actions:
        core.step(np.array([a]))
        th = sched.theta()[0]
        ratio = th / sched.theta0
        names = list(sched.names)
        for j, name in enumerate(names):
            if name == "C":  # may be raised to keep k/√C within the bandwidth limit
                assert ratio[j] >= 0.5 - 1e-12
            elif name in ("L_u", "L_r"):
                assert ratio[j] <= 2.0 + 1e-12 and th[j] * core.dt <= 0.5 + 1e-12
            else:
                assert 0.5 - 1e-12 <= ratio[j] <= 2.0 + 1e-12
        k, C = th[names.index("k")], th[names.index("C")]
        assert k / math.sqrt(C) <= sched.bandwidth_max * (1 + 1e-12)
        assert np.all(np.abs(sched.log - prev) <= sched.max_log_rate + 1e-12)  # rate limit
        prev = sched.log.copy()


def test_extreme_actions_reach_the_bounds_at_the_rate_limit():
    core = GainTuningCore(1, **FAST)
    core.reset_row(0, np.random.default_rng(0))
    n_needed = math.ceil(core.schedule.c / core.schedule.max_log_rate)
    for _ in range(n_needed):
        core.step(np.ones((1, core.k_act)))
    np.testing.assert_allclose(core.schedule.log, core.schedule.c)


@pytest.mark.parametrize("base", ["aismc-ndo", "pid"])
def test_residual_mode_respects_tau_limits(base):
    env = gym.make("USVGainTuning-v0", mode="residual", residual_bound=0.5, base_controller=base, **FAST)
    env.reset(seed=1)
    tmax = env.unwrapped.vessel.tau_max
    for a in np.random.default_rng(0).choice([-1.0, 1.0], size=(15, 2)):
        _, _, term, trunc, info = env.step(a)
        assert np.all(np.abs(info["tau"]) <= np.array(tmax) + 1e-9)
        if term or trunc:
            break


def test_vector_equals_single():
    n = 3
    venv = gym.make_vec("USVGainTuning-v0", num_envs=n, **FAST)
    singles = [gym.make("USVGainTuning-v0", **FAST) for _ in range(n)]
    vo, _ = venv.reset(seed=40)
    so = np.array([e.reset(seed=40 + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(vo, so)
    rng = np.random.default_rng(0)
    for _ in range(8):
        a = rng.uniform(-1, 1, (n, venv.single_action_space.shape[0])).astype(np.float32)
        vo, vr, _, _, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            o, r, _, _, info = e.step(a[i])
            assert np.array_equal(vo[i], o) and vr[i] == r
            np.testing.assert_array_equal(vinfo["gains"][i], info["gains"])


def test_reward_terms_and_info():
    env = gym.make("USVGainTuning-v0", **FAST)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(env.action_space.shape))
    assert set(info["reward_terms"]) == {"tracking", "precision", "chattering", "effort", "gain_rate", "termination"}
    assert r == pytest.approx(sum(info["reward_terms"].values()))
    assert info["t"] == pytest.approx(1.0)
    assert info["iae"] > 0


def test_bad_arguments():
    with pytest.raises(ValueError, match="base_controller"):
        gym.make("USVGainTuning-v0", base_controller="lqr")
    with pytest.raises(ValueError, match="mode"):
        gym.make("USVGainTuning-v0", mode="both")
    with pytest.raises(ValueError, match="gain_names"):
        gym.make("USVGainTuning-v0", gain_names=("k", "warp"))
    with pytest.raises(ValueError, match="action_period"):
        gym.make("USVGainTuning-v0", action_period=0.0)


def _tiny_policy(tmp_path, env_kwargs):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gym.make("USVGainTuning-v0", **env_kwargs)
    model = PPO("MlpPolicy", env, seed=3, device="cpu", policy_kwargs=dict(net_arch=[16], log_std_init=-1.0))
    with torch.no_grad():  # make the deterministic policy non-trivial
        for p in model.policy.parameters():
            p.add_(0.3 * torch.randn_like(p))
    model.save(tmp_path / "model.zip")
    meta = {"env_kwargs": {"base_controller": "aismc-ndo", "action_period": 1.0, "mode": "gains"}}
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    return model


def test_deployed_rl_smc_equals_the_training_env(tmp_path):
    """The RL-SMC controller on USVPathTracking-v0 reproduces USVGainTuning-v0 with the same policy."""
    import usv_gym
    from agents.rl_smc import RLSMC

    kw = dict(scenario="robustness", horizon=30.0)
    model = _tiny_policy(tmp_path, kw)
    env = gym.make("USVGainTuning-v0", **kw)
    obs, info = env.reset(seed=5)
    states = [info["state"]]
    gains = []
    while True:
        a, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(a)
        states.append(info["state"])
        gains.append(info["gains"])
        if term or trunc:
            break
    ctrl = RLSMC("paper", policy_dir=tmp_path)
    traj = usv_gym.rollout(gym.make("USVPathTracking-v0", **kw), ctrl, seed=5)
    np.testing.assert_array_equal(traj.state[::20][: len(states)], np.array(states))
    assert np.ptp(np.array(gains), axis=0).max() > 0  # the policy really moved the gains


def test_gain_rate_term_measures_the_change_of_log_gains():
    core = GainTuningCore(1, reward_gain_rate=1.0, **FAST)
    core.reset_row(0, np.random.default_rng(0))
    core.step(np.ones((1, core.k_act)))  # every log-multiplier moves by the rate limit
    assert core.terms[0, 4] == pytest.approx(-core.schedule.max_log_rate / core.schedule.c)
    core.step(np.full((1, core.k_act), core.schedule.log[0, 0] / core.schedule.c))  # hold: no change
    assert core.terms[0, 4] == pytest.approx(0.0, abs=1e-12)


def _decision_by_hand(core, action, rngs):
    """One decision written out with the public pieces, step by step (controller call → plant step →
    applied τ), as the env did before its loop was fused into one kernel: the reference for the kernel."""
    sim, ctrl = core.sim, core.ctrl
    a = np.clip(action, -1.0, 1.0)
    residual = None
    if core.mode == "gains":
        core.schedule.update(a)
    else:
        residual = core.residual_bound * a * core.tau_max
    alive = np.ones(core.n, dtype=bool)
    e_sum = np.zeros(core.n)
    for _ in range(core.substeps):
        tau = ctrl(sim.meas, sim.ref, core.dt)
        if residual is not None:
            tau = np.clip(tau + residual, -core.tau_max, core.tau_max)
        if sim.noise_std is not None:
            for i in range(core.n):
                sim.draw_noise(i, rngs[i])
        sim.step(tau / core.tau_max)
        ctrl.applied(sim.tau)
        e_sum += np.where(alive, sim.epos, 0.0)
        alive &= sim.code == 0
    return e_sum


@pytest.mark.parametrize(
    "kw, n",
    [
        (dict(base_controller="aismc-ndo"), 3),
        (dict(base_controller="aismc-ndo"), 70),  # the threaded build (each build costs ~0.5 min to compile)
        (dict(base_controller="smc", mode="residual"), 3),
        (dict(base_controller="pid", sensor_noise=(0.5, 0.5, 0.01, 0.05, 0.05, 0.005)), 3),
    ],
)
def test_fused_decision_kernel_equals_the_step_by_step_loop(kw, n):
    fused, hand = GainTuningCore(n, **FAST, **kw), GainTuningCore(n, **FAST, **kw)
    hand_rngs = [np.random.default_rng(1000 + i) for i in range(n)]
    for i in range(n):  # same episodes; the reference's generators then feed its sensor noise
        fused.reset_row(i, np.random.default_rng(1000 + i))
        hand.reset_row(i, hand_rngs[i])
    rng = np.random.default_rng(7)
    for _ in range(4):
        action = rng.uniform(-1.2, 1.2, (n, fused.k_act))
        fused.step(action)
        e_sum = _decision_by_hand(hand, action, hand_rngs)
        for name in ("state", "meas", "tau", "ref", "epos", "code"):
            np.testing.assert_array_equal(getattr(fused.sim, name), getattr(hand.sim, name), err_msg=name)
        np.testing.assert_array_equal(fused.ctrl.cs, hand.ctrl.cs)
        np.testing.assert_array_equal(fused.ctrl.obs, hand.ctrl.obs)
        np.testing.assert_array_equal(fused.ctrl.sig, hand.ctrl.sig)
        np.testing.assert_allclose(-fused.terms[:, 0] * fused.substeps * fused.vessel.length, e_sum, rtol=1e-12)
        assert np.all(np.isfinite(fused.obs))
