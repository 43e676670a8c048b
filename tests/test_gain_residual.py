"""USVGainTuning-v0's opt-in residual options: tuned base gains (a = 0 is the tuned controller, bitwise), the
extended observation, and the twin-baseline reward (issue 15 item 3)."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

pytest.importorskip("stable_baselines3")

import controllers
from agents.gain_tuning import N_EXTENDED, NOBS_BASE, PREVIEW, GainTuningCore
from agents.tune_fixed import load_tuned
from usv_gym.closed_loop import ClosedLoop
from usv_gym.core import Simulator
from usv_gym.scenarios import make_scenario

FAST = dict(scenario="random", horizon=20.0)
RESIDUAL = dict(base_gains="tuned", observation="extended", reward_baseline="twin")
SEEDS = (3, 11, 12345)


def _core(n, seeds=SEEDS, **kw):
    core = GainTuningCore(n, **{**FAST, **kw})
    for i in range(n):
        core.reset_row(i, seeding.np_random(seeds[i])[0])
    return core


def _tuned_loop(n, seeds=SEEDS, horizon=20.0):
    """The tuned AISMC-NDO (controllers.make with the stored gains) through usv_gym.closed_loop, same episodes."""
    sim = Simulator(make_scenario("random", horizon=horizon), n)
    ctrl = controllers.make("aismc-ndo", sim.vessel, **load_tuned()["gains"])
    ctrl.reset(n)
    rngs = [seeding.np_random(s)[0] for s in seeds[:n]]
    for i in range(n):
        sim.reset_row(i, rngs[i])
    return sim, ClosedLoop(sim, ctrl, rngs=rngs)


# ---------------------------------------------------------------------------------------------- 1. residual
def test_a_zero_on_tuned_gains_is_the_tuned_controller_bitwise_per_step():
    """One decision per control step (action_period = dt): every step's applied τ, state and error are equal."""
    n = len(SEEDS)
    core = _core(n, base_gains="tuned", action_period=0.05)
    assert core.substeps == 1
    sim, loop = _tuned_loop(n)
    rec = loop.record(core.n_steps)
    loop.steps(core.n_steps, record=rec)
    for s in range(core.n_steps):
        core.step(np.zeros((n, core.k_act)))
        np.testing.assert_array_equal(core.sim.tau, rec.tau[s], err_msg=f"tau at step {s}")
        np.testing.assert_array_equal(core.sim.epos, rec.epos[s], err_msg=f"epos at step {s}")
        np.testing.assert_array_equal(core.sim.state[0], rec.state[s], err_msg=f"state at step {s}")
    np.testing.assert_array_equal(core.sim.state, sim.state)


def test_a_zero_on_tuned_gains_is_the_tuned_controller_bitwise_per_decision():
    """The default period, through gymnasium.make (seeded reset), with the twin and the extended observation on."""
    env = gym.make("USVGainTuning-v0", **FAST, **RESIDUAL)
    _, info = env.reset(seed=SEEDS[0])
    sim, loop = _tuned_loop(1)
    m = env.unwrapped.core.substeps
    while True:
        _, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        loop.steps(m)
        np.testing.assert_array_equal(info["state"], sim.state[0])
        np.testing.assert_array_equal(info["tau"], sim.tau[0])
        if term or trunc:
            break
    assert trunc and not term


def test_episodes_start_at_the_base_gains_not_the_defaults():
    tuned = load_tuned()["gains"]
    core = _core(2, base_gains="tuned")
    expect = np.array([tuned[g] for g in core.gain_names])
    np.testing.assert_array_equal(core.schedule.theta(), np.tile(expect, (2, 1)))
    core.step(np.ones((2, core.k_act)))  # move away, then a fresh episode starts at the tuned gains again
    assert not np.array_equal(core.schedule.theta()[0], expect)
    core.reset_row(0, np.random.default_rng(0))
    np.testing.assert_array_equal(core.schedule.theta()[0], expect)
    default = GainTuningCore(1, **FAST)
    assert not np.array_equal(default.schedule.theta0, core.schedule.theta0)


def test_base_gains_from_a_dict_and_from_a_path_equal_tuned(tmp_path):
    tuned = load_tuned()
    path = tmp_path / "g.json"
    path.write_text(json.dumps(tuned))
    ref = _core(1, base_gains="tuned").ctrl.p
    np.testing.assert_array_equal(_core(1, base_gains=str(path)).ctrl.p, ref)
    np.testing.assert_array_equal(_core(1, base_gains=dict(tuned["gains"])).ctrl.p, ref)


def test_a_subset_of_gains_moves_only_those():
    tuned = load_tuned()["gains"]
    core = _core(1, base_gains="tuned", gain_names=["k", "C", "k_psi"])
    assert core.k_act == 3 and core.nobs == NOBS_BASE + 3
    full = controllers.make("aismc-ndo", core.vessel, **tuned)
    np.testing.assert_array_equal(core.ctrl.p, full.p)  # a = 0: the others at their tuned values too
    for _ in range(4):
        core.step(np.array([[0.5, -0.5, 1.0]]))
    changed = np.flatnonzero(core.ctrl.p[0] != full.p[0])
    assert set(changed) <= set(core.schedule.index.tolist()) and len(changed) > 0


def test_the_bandwidth_cap_stays_the_default_one():
    """k ×2 at a = 1 on tuned gains (already at the cap): C is raised so k/√C stays ≤ 1.34 × the default k/√C."""
    default = GainTuningCore(1, **FAST)
    g = default.ctrl.gains
    cap = 1.34 * g.k / math.sqrt(g.C)
    core = _core(1, base_gains="tuned")
    names = list(core.gain_names)
    for _ in range(8):
        core.step(np.ones((1, core.k_act)))
    th = core.schedule.theta()[0]
    k, C = th[names.index("k")], th[names.index("C")]
    assert k == pytest.approx(2 * load_tuned()["gains"]["k"])
    assert k / math.sqrt(C) <= cap * (1 + 1e-12)
    assert k / math.sqrt(C) == pytest.approx(cap, rel=1e-9)  # the cap binds: it is the default one, not wider


@pytest.mark.parametrize(
    "base_gains, needle",
    [
        ("/nonexistent/tuned.json", "cannot read tuned gains"),
        ({"k": 2.0, "warp": 1.0}, "not valid aismc-ndo gains"),
        ({"k": -1.0}, "finite numbers > 0"),
        ({"k": float("nan")}, "finite numbers > 0"),
        (42, "base_gains must be None"),
        ({"k": 20.0}, "stability constraints"),  # k/√C far above the bandwidth cap
    ],
)
def test_bad_base_gains(base_gains, needle):
    with pytest.raises(ValueError, match=needle):
        GainTuningCore(1, base_gains=base_gains, **FAST)


def test_tuned_gains_of_another_controller_are_refused():
    with pytest.raises(ValueError, match="not of base_controller 'smc'"):
        GainTuningCore(1, base_gains="tuned", base_controller="smc", **FAST)


def test_bad_option_names():
    with pytest.raises(ValueError, match="observation"):
        GainTuningCore(1, observation="full", **FAST)
    with pytest.raises(ValueError, match="reward_baseline"):
        GainTuningCore(1, reward_baseline="mean", **FAST)


def test_defaults_add_nothing():
    """With default arguments the env is the one the shipped policy was trained on: 17 + k entries, no twin."""
    core = GainTuningCore(1, **FAST)
    assert core.nobs == NOBS_BASE + core.k_act and core.twin is None and core.n_extra == 0
    assert "baseline_iae" not in core.info_arrays()


# ---------------------------------------------------------------------------------------------- 2. observation
def test_extended_observation_passes_the_checkers_and_is_finite():
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("USVGainTuning-v0", observation="extended", **FAST)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check(gym.make("USVGainTuning-v0", observation="extended", **FAST), warn=True)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (NOBS_BASE + 10 + N_EXTENDED,) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)


def test_extended_base_part_equals_the_default_observation():
    a, b = _core(2), _core(2, observation="extended")
    act = np.random.default_rng(1).uniform(-1, 1, (2, a.k_act))
    for _ in range(3):
        a.step(act)
        b.step(act)
        np.testing.assert_array_equal(b.obs[:, : a.nobs], a.obs)


def test_preview_is_the_curvature_and_speed_of_the_reference_ahead():
    """Against finite differences of the reference positions (the path's own evaluation, not the preview kernel)."""
    from usv_gym._numba import python_body
    from usv_gym.paths._kernel import path_eval

    core = _core(2, observation="extended")
    for _ in range(3):
        core.step(np.zeros((2, core.k_act)))
    L, U = core.vessel.length, core.vessel.u_design
    j0 = NOBS_BASE + core.k_act + 4
    pe = python_body(path_eval)
    for i in range(2):
        t = core.sim.k[i] * core.dt
        for j, h in enumerate(PREVIEW):
            tt, d = t + h * L / U, 1e-3
            p = [np.array(pe(core.sim.pp, i, tt + x)[:2]) for x in (-d, 0.0, d)]
            v1, v2 = (p[2] - p[0]) / (2 * d), (p[2] - 2 * p[1] + p[0]) / d**2
            speed = np.hypot(*v1)
            kappa = (v1[0] * v2[1] - v1[1] * v2[0]) / speed**3
            assert core.obs[i, j0 + j] == pytest.approx(kappa * L, abs=1e-5)
            assert core.obs[i, j0 + len(PREVIEW) + j] == pytest.approx(speed / U, rel=1e-6)


def test_wave_level_grows_with_the_sea_state():
    levels = []
    for sea in (0, 5):
        core = GainTuningCore(2, scenario="random", horizon=60.0, sea_state=sea)
        for i in range(2):
            core.reset_row(i, seeding.np_random(SEEDS[i])[0])
        for _ in range(core.n_steps):
            core.step(np.zeros((2, core.k_act)))
        j = NOBS_BASE + core.k_act
        levels.append(core.obs[:, j : j + 4])
    assert np.all(levels[1] > levels[0])


def test_time_since_convergence():
    """−1 before e_p < L/32; then (time since) / (T/2), growing by one period per decision while converged."""
    core = _core(1, observation="extended", initial_state=(30.0, 0.0, 0.0, 0.0, 0.0, 0.0), horizon=120.0)
    j = core.nobs - 1
    assert core.obs[0, j] == -1.0
    thr, step = core.vessel.length / 32, core.action_period / (0.5 * core.n_steps * core.action_period)
    prev_conv, prev = False, -1.0
    seen = 0
    for _ in range(core.n_steps):
        core.step(np.zeros((1, core.k_act)))
        conv = core.sim.epos[0] < thr
        if not conv:
            assert core.obs[0, j] == -1.0
        elif not prev_conv:
            assert core.obs[0, j] == 0.0
        else:
            assert core.obs[0, j] == pytest.approx(min(prev + step, 1.0))
            seen += 1
        prev_conv, prev = conv, core.obs[0, j]
    assert seen > 10  # it did converge and stay


# ---------------------------------------------------------------------------------------------- 3. twin reward
def test_twin_reward_is_exactly_zero_for_a_zero():
    core = _core(3, **RESIDUAL)
    for _ in range(core.n_steps):
        core.step(np.zeros((3, core.k_act)))
        assert np.all(core.reward == 0.0) and np.all(core.terms == 0.0)
    np.testing.assert_array_equal(core.info_arrays()["baseline_iae"], core.iae)


def test_twin_reward_is_the_cost_difference_against_the_base_gains():
    """Twin reward = plain reward of this action − plain reward of a = 0, decision by decision (same episodes)."""
    act = np.random.default_rng(5).uniform(-1, 1, (3, 10))
    twin, plain, base = _core(3, **RESIDUAL), _core(3, base_gains="tuned"), _core(3, base_gains="tuned")
    for _ in range(8):
        twin.step(act)
        plain.step(act)
        base.step(np.zeros_like(act))
        np.testing.assert_allclose(twin.reward, plain.reward - base.reward, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(twin.info_arrays()["baseline_iae"], base.iae)


def test_chattering_weights_reach_the_agent_and_its_twin():
    """With channel weights the twin is weighed like the agent (a = 0 still earns exactly 0), and the chattering
    term of an action is w_u·(surge part) + w_r·(yaw part): linear in the weights, checked from three cores."""
    w = dict(chattering_surge_weight=3.0, chattering_yaw_weight=0.6)
    core = _core(3, **RESIDUAL, **w)
    for _ in range(6):
        core.step(np.zeros((3, core.k_act)))
        assert np.all(core.reward == 0.0)
    act = np.random.default_rng(9).uniform(-1, 1, (3, 10))
    chat = {}
    for wu, wr in ((1.0, 1.0), (2.0, 1.0), (3.0, 0.6)):
        c = _core(3, base_gains="tuned", chattering_surge_weight=wu, chattering_yaw_weight=wr)
        chat[wu, wr] = np.zeros(3)
        for _ in range(8):
            c.step(act)
            chat[wu, wr] += c.terms[:, 2]  # the chattering terms of the decisions, summed
    surge = chat[2.0, 1.0] - chat[1.0, 1.0]  # one more unit of surge weight
    yaw = chat[1.0, 1.0] - surge
    assert np.all(surge < 0) and np.all(yaw < 0)  # both channels moved, both cost
    np.testing.assert_allclose(chat[3.0, 0.6], 3.0 * surge + 0.6 * yaw, rtol=1e-9)
    for bad in ({"chattering_surge_weight": 0.0}, {"chattering_yaw_weight": float("inf")}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            _core(1, **bad)


def test_a_bad_constant_action_gets_a_negative_return():
    seeds = (21, 22, 23, 24)
    core = _core(4, seeds=seeds, **RESIDUAL)
    ret = np.zeros(4)
    bad = np.full((4, core.k_act), -1.0)  # every gain halved: slow guidance, weak sliding laws
    for _ in range(core.n_steps):
        core.step(bad)
        ret += core.reward
    assert ret.mean() < 0


def test_vector_env_with_the_options_equals_single_envs_across_autoreset():
    kw = dict(scenario="random", horizon=3.0, **RESIDUAL)
    n = 2
    venv = gym.make_vec("USVGainTuning-v0", num_envs=n, **kw)
    singles = [gym.make("USVGainTuning-v0", **kw) for _ in range(n)]
    vo, _ = venv.reset(seed=7)
    so = [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vo, np.array(so))
    rng = np.random.default_rng(2)
    pending = [False] * n
    for _ in range(9):  # three episodes each: NEXT_STEP autoresets reset the twin rows too
        a = rng.uniform(-1, 1, (n, venv.single_action_space.shape[0])).astype(np.float32)
        vo, vr, _, _, _ = venv.step(a)
        for i, e in enumerate(singles):
            if pending[i]:  # the vector env resets this row now (reward 0); the single env continues its generator
                o, r, pending[i] = e.reset()[0], 0.0, False
            else:
                o, r, term, trunc, _ = e.step(a[i])
                pending[i] = term or trunc
            np.testing.assert_array_equal(vo[i], o)
            assert vr[i] == r


def _residual_policy(tmp_path, env_kwargs, meta_extra=None):
    """A non-trivial deterministic policy of the residual env's sizes with real VecNormalize statistics (from
    a few random steps), saved as a run directory RLSMC reads (metadata.json, model.zip, vecnormalize.pkl)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.manual_seed(0)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("USVGainTuning-v0", **env_kwargs)]), norm_reward=False)
    model = PPO("MlpPolicy", venv, seed=3, device="cpu", policy_kwargs=dict(net_arch=[16], log_std_init=-1.0))
    with torch.no_grad():  # a policy that really moves the gains
        for p in model.policy.parameters():
            p.add_(0.5 * torch.randn_like(p))
    venv.seed(7)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):  # statistics that are not the identity
        venv.step(rng.uniform(-1, 1, (1, venv.action_space.shape[0])).astype(np.float32))
    venv.training = False
    model.save(tmp_path / "model.zip")
    venv.save(tmp_path / "vecnormalize.pkl")
    meta = {"env_kwargs": dict(env_kwargs), **(meta_extra or {})}
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    return model, venv


RESIDUAL_DEPLOY = dict(scenario="random", horizon=40.0, gain_names=["k", "C", "k_psi", "k2"], **RESIDUAL)


def _training_env_episode(model, venv, kw, seed):
    """States at each decision of the training env (USVGainTuning-v0) driven by the normalised policy."""
    env = gym.make("USVGainTuning-v0", **kw)
    obs, info = env.reset(seed=seed)
    states, gains = [info["state"]], []
    while True:
        a, _ = model.predict(venv.normalize_obs(obs[None].astype(np.float32)), deterministic=True)
        obs, _, term, trunc, info = env.step(a[0])
        states.append(info["state"])
        gains.append(info["gains"])
        if term or trunc:
            return np.array(states), np.array(gains)


@pytest.mark.parametrize("seed", [5, 200003])
def test_deployed_residual_rl_smc_equals_the_training_env_with_vecnormalize(tmp_path, seed):
    """RLSMC with a residual policy (tuned base gains, extended observation, twin reward, VecNormalize) on
    USVPathTracking-v0 reproduces USVGainTuning-v0 bitwise: per step (usv_gym.rollout) and fused (ClosedLoop)."""
    import usv_gym
    from agents.rl_smc import RLSMC

    model, venv = _residual_policy(tmp_path, RESIDUAL_DEPLOY)
    states, gains = _training_env_episode(model, venv, RESIDUAL_DEPLOY, seed)
    assert np.ptp(gains, axis=0).max() > 0  # the policy moved the gains away from the tuned ones
    scen = dict(scenario="random", horizon=40.0)
    traj = usv_gym.rollout(gym.make("USVPathTracking-v0", **scen), RLSMC("paper", policy_dir=tmp_path), seed=seed)
    np.testing.assert_array_equal(traj.state[::20][: len(states)], states)
    # the fused closed loop (what evaluate.py runs)
    sim = Simulator(make_scenario(**scen), 1)
    rng = seeding.np_random(seed)[0]
    sim.reset_row(0, rng)
    ctrl = RLSMC("paper", policy_dir=tmp_path)
    ctrl.reset(1)
    loop = ClosedLoop(sim, ctrl, rngs=[rng])
    for j in range(1, len(states)):
        loop.run(20)
        np.testing.assert_array_equal(sim.state[0], states[j])


def test_residual_rl_smc_uses_the_base_gains_it_was_shipped_with(tmp_path):
    """metadata.json's recorded base gains (agents.ship writes them) win over today's tuned_gains.json: a later
    re-tuning must not move the base a shipped policy acts on. Without a record, tuned_gains.json is read."""
    from agents.rl_smc import RLSMC

    tuned = load_tuned()["gains"]
    _residual_policy(tmp_path, RESIDUAL_DEPLOY)
    assert RLSMC("paper", policy_dir=tmp_path).base_gains == tuned
    other = {k: v * (0.9 if k == "k" else 1.0) for k, v in tuned.items()}
    meta = json.loads((tmp_path / "metadata.json").read_text())
    (tmp_path / "metadata.json").write_text(json.dumps({**meta, "base_gains": other}))
    ctrl = RLSMC("paper", policy_dir=tmp_path)
    assert ctrl.base_gains == other
    ctrl.reset(1)
    ctrl.begin(0.05)
    assert ctrl.inner.gains.k == pytest.approx(other["k"])


def test_extended_rl_smc_without_the_path_is_a_clear_error(tmp_path):
    """Stepped by hand without a bound path, an extended-observation policy cannot preview the reference."""
    from agents.rl_smc import RLSMC

    _residual_policy(tmp_path, RESIDUAL_DEPLOY)
    ctrl = RLSMC("paper", policy_dir=tmp_path)
    ctrl.reset(1)
    with pytest.raises(RuntimeError, match="bind_path"):
        ctrl(np.zeros(6), np.zeros(6), 0.05)


def test_rl_smc_refuses_residual_torque_policies(tmp_path):
    from agents.ppo import ConfigError
    from agents.rl_smc import RLSMC

    meta = {"env_kwargs": {"base_controller": "aismc-ndo", "action_period": 1.0, "mode": "residual"}}
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match="mode='gains'"):
        RLSMC("paper", policy_dir=tmp_path)


# ---------------------------------------------------------------------------------------------- 4. config, training
CONFIG = "agents/configs/ppo_residual_tuned.yml"


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]


def test_residual_config_is_valid_and_builds_its_env():
    """Fast smoke: the config passes train.py's checks and its env is the residual one (a = 0 earns 0)."""
    from agents.ppo import check_envs, load_config

    cfg = load_config(_root() / CONFIG)
    check_envs(cfg)
    kw = dict(cfg.env_kwargs)
    assert kw["base_gains"] == "tuned" and kw["observation"] == "extended" and kw["reward_baseline"] == "twin"
    env = gym.make(cfg.env_id, **{**kw, "horizon": 5.0})
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert r == 0.0


@pytest.mark.slow
def test_residual_config_trains_end_to_end_through_train_py(tmp_path):
    """train.py with the residual config (shrunk: 2 envs, 64-step rollouts, 20 s episodes) runs, records the env
    keywords, and the saved model acts on the extended observation."""
    import subprocess
    import sys

    import yaml

    from agents.ppo import load_policy

    cfg = yaml.safe_load((_root() / CONFIG).read_text())
    entry = cfg["USVGainTuning-v0"]
    entry.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1, n_timesteps=256)
    entry["env_kwargs"]["horizon"] = 20.0
    tiny = tmp_path / "tiny.yml"
    tiny.write_text(yaml.safe_dump(cfg))
    res = subprocess.run(
        [sys.executable, "train.py", "--no-progress", "--config", str(tiny), "--out", str(tmp_path), "--name", "r",
         "--eval-freq", "128", "--eval-episodes", "1", "--torch-threads", "1"],
        capture_output=True, text=True, timeout=900, cwd=_root(),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    run = json.loads((tmp_path / "r" / "run.json").read_text())
    assert run["env_kwargs"]["base_gains"] == "tuned" and run["gain_names"] == ["k", "C", "k_psi", "k2"]
    model, normalize = load_policy(tmp_path / "r" / "model.zip", tmp_path / "r" / "vecnormalize.pkl")
    env = gym.make("USVGainTuning-v0", **entry["env_kwargs"])
    obs, _ = env.reset(seed=1)
    assert model.observation_space.shape == obs.shape == (NOBS_BASE + 4 + N_EXTENDED,)
    a, _ = model.predict(normalize(obs), deterministic=True)
    assert a.shape == (4,)
