"""train.py: a real (tiny) PPO run writes every file, reloads identically, resumes its timestep count;
bad input exits with status 2 and one line; the shipped policy loads and runs."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
TINY = """
USVGainTuning-v0:
  n_envs: 2
  n_timesteps: 1024
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 256
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16], log_std_init=-1.0)"
  env_kwargs:
    scenario: random
    horizon: 20.0
"""


def _train(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--no-progress", *args],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=cwd,
    )


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("train")
    cfg = tmp / "tiny.yml"
    cfg.write_text(TINY)
    res = _train(
        "--config",
        str(cfg),
        "--out",
        str(tmp),
        "--name",
        "smoke",
        "--eval-freq",
        "512",
        "--eval-episodes",
        "2",
        "--checkpoint-freq",
        "512",
    )
    assert res.returncode == 0, res.stderr
    return tmp / "smoke"


def test_smoke_run_writes_every_file(run_dir):
    for name in (
        "model.zip",
        "best_model.zip",
        "vecnormalize.pkl",
        "config.yml",
        "evaluations.npz",
        "training_curve.png",
        "run.json",
        "checkpoints/latest.json",
    ):
        assert (run_dir / name).exists(), name
    meta = json.loads((run_dir / "run.json").read_text())
    assert meta["timesteps"] >= 1024 and meta["env_id"] == "USVGainTuning-v0"
    ev = np.load(run_dir / "evaluations.npz")
    assert len(ev["timesteps"]) >= 2 and ev["results"].shape[1] == 2
    assert not list(run_dir.glob(".*tmp"))  # no temporary files left behind


def test_saved_model_reloads_with_identical_actions(run_dir):
    from agents.ppo import load_policy

    m1, norm1 = load_policy(run_dir / "model.zip", run_dir / "vecnormalize.pkl")
    m2, norm2 = load_policy(run_dir / "model.zip", run_dir / "vecnormalize.pkl")
    env = gym.make("USVGainTuning-v0", scenario="random", horizon=20.0)
    obs, _ = env.reset(seed=3)
    for _ in range(10):
        a1, _ = m1.predict(norm1(obs), deterministic=True)
        a2, _ = m2.predict(norm2(obs), deterministic=True)
        np.testing.assert_array_equal(a1, a2)
        obs, _, te, tr, _ = env.step(a1)
        if te or tr:
            break
    assert not np.allclose(norm1(obs), obs)  # the normalisation statistics were really applied


def test_resume_continues_the_timestep_count(run_dir):
    before = json.loads((run_dir / "checkpoints" / "latest.json").read_text())["timesteps"]
    res = _train(
        "--resume",
        str(run_dir),
        "--total-timesteps",
        "2048",
        "--eval-freq",
        "512",
        "--eval-episodes",
        "2",
        "--checkpoint-freq",
        "512",
    )
    assert res.returncode == 0, res.stderr
    meta = json.loads((run_dir / "run.json").read_text())
    assert before >= 1024 and meta["timesteps"] >= 2048
    ev = np.load(run_dir / "evaluations.npz")
    assert np.all(np.diff(ev["timesteps"]) >= 0) and ev["timesteps"][-1] >= 2048  # history kept and extended


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--config", "/nonexistent.yml"], "config file not found"),
        (["--total-timesteps", "0"], "--total-timesteps must be >= 1"),
        (["--resume", "/nonexistent-run"], "not a run directory"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle):
    res = _train(*args)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], res.stderr


@pytest.mark.parametrize(
    "content, needle",
    [
        ("USVGainTuning-v0: [unclosed", "not valid YAML"),
        ("USVGainTuning-v0:\n  n_epochz: 3\n", "unknown PPO hyperparameter"),
    ],
)
def test_bad_yaml_exits_2(tmp_path, content, needle):
    cfg = tmp_path / "bad.yml"
    cfg.write_text(content)
    res = _train("--config", str(cfg), "--out", str(tmp_path))
    assert res.returncode == 2 and needle in res.stderr and "Traceback" not in res.stderr


def test_shipped_policy_runs_an_episode():
    from agents.rl_smc import PRETRAINED, RLSMC, pretrained_available

    if not pretrained_available(PRETRAINED):
        pytest.fail("agents/pretrained/ must hold the shipped RL-SMC policy (model.zip + metadata.json)")
    import usv_gym

    meta = json.loads((PRETRAINED / "metadata.json").read_text())
    assert {"command", "timesteps", "wall_time_s"} <= set(meta)
    ctrl = RLSMC("paper")
    traj = usv_gym.rollout(gym.make("USVPathTracking-v0", scenario="paper-sine", horizon=60.0), ctrl, seed=0)
    assert traj.truncated and not traj.terminated
    assert np.all(np.isfinite(traj.state))
    assert any(k.startswith("mult_") for k in traj.signals)


def test_shipped_policy_performance_floor(tmp_path):
    """The shipped RL-SMC (a residual on the tuned gains) on 6 validation episodes of 'random' (the episodes its
    seed was selected on, never held-out ones): mean IAE no worse than the tuned gains it acts on and below half
    the defaults'. Measured when shipped: 987 vs 1,025 (tuned) and 2,569 m·s (defaults). A deployment on the
    wrong base gains, observation or normalisation fails this."""
    from usv_gym.evaluation import Campaign, run_campaign

    c = Campaign(scenarios=("random",), controllers=("rl-smc", "aismc-ndo-tuned", "aismc-ndo"),
                 seeds=tuple(range(200000, 200006)), study=False, figures=False)  # fmt: skip
    res = run_campaign(c, tmp_path / "floor", backend="serial", note=None, progress=False)
    iae = {n: np.mean([r["iae"] for r in res.rows if r["controller"] == n]) for n in c.controllers}
    assert not any(r["lost"] for r in res.rows)
    assert iae["rl-smc"] <= iae["aismc-ndo-tuned"]
    assert iae["rl-smc"] <= 0.5 * iae["aismc-ndo"]


def test_shipped_policy_keeps_the_paper_scenarios():
    """The paper gate agents.ship applied, on the shipped files: the deployed RL-SMC converges on paper-line and
    paper-sine with a steady RMSE within 2× the default AISMC-NDO's (measured when shipped: 8.1 / 6.1 mm and
    30.9 / 17.5 mm). Two of the five seeds trained with it lose the sine (6–8 m); shipping one of them fails this."""
    from agents import ship
    from agents.tune_fixed import PAPER_FACTOR

    check = ship.paper_rmse_of(ship.PRETRAINED / "model.zip")
    assert ship.paper_passes(check, PAPER_FACTOR), check
    assert all(v["default"] < 0.05 for v in check.values())  # the reference itself tracks both (far below L/32)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--n-envs", "abc"], "argument --n-envs: invalid int value"),
        (["--verbose", "5"], "argument --verbose: invalid choice"),
        (["--no-such-flag"], "unrecognized arguments: --no-such-flag"),
    ],
)
def test_bad_flags_exit_2_with_one_line_and_no_usage_block(args, needle):
    res = _train(*args)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("train.py: error: ") and needle in lines[0], res.stderr
    assert "usage:" not in res.stderr and "Traceback" not in res.stderr


def test_bad_env_kwargs_and_corrupt_checkpoint_exit_2(tmp_path):
    cfg = tmp_path / "bad_env.yml"
    cfg.write_text(TINY.replace("scenario: random", "scenario: moon"))
    res = _train("--config", str(cfg), "--out", str(tmp_path))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "env_kwargs" in lines[0] and "moon" in lines[0], res.stderr
    # a run directory whose last checkpoint is garbage
    run = tmp_path / "broken"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yml").write_text(TINY)
    (run / "checkpoints" / "model_512_steps.zip").write_bytes(b"not a zip")
    (run / "checkpoints" / "latest.json").write_text(
        json.dumps({"timesteps": 512, "model": "model_512_steps.zip", "vecnormalize": None})
    )
    res = _train("--resume", str(run))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "cannot be loaded" in lines[0], res.stderr
    (run / "checkpoints" / "latest.json").write_text("{}")
    res = _train("--resume", str(run))
    assert res.returncode == 2 and "no complete checkpoint" in res.stderr and "Traceback" not in res.stderr


def _vecnormalize_stats(path):
    import pickle

    with open(path, "rb") as f:
        vn = pickle.load(f)
    return vn.obs_rms, vn.ret_rms


def test_sigkill_mid_run_then_resume_keeps_timesteps_and_normalisation(tmp_path):
    import os
    import signal
    import time

    cfg = tmp_path / "tiny.yml"
    cfg.write_text(TINY)
    run = tmp_path / "killed"
    log = open(tmp_path / "train.log", "w")
    cmd = [sys.executable, str(ROOT / "train.py"), "--no-progress", "--config", str(cfg), "--out", str(tmp_path)]
    cmd += ["--name", "killed", "--total-timesteps", "1000000", "--checkpoint-freq", "256", "--eval-freq", "1000000"]
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    latest = run / "checkpoints" / "latest.json"
    try:
        deadline = time.monotonic() + 600
        while not (latest.exists() and json.loads(latest.read_text())["timesteps"] >= 512):
            assert proc.poll() is None, (tmp_path / "train.log").read_text()
            assert time.monotonic() < deadline, "no checkpoint within 600 s"
            time.sleep(0.1)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # no chance to write anything more
        proc.wait()
        log.close()
    assert proc.returncode == -signal.SIGKILL
    ckpt = json.loads(latest.read_text())
    assert not (run / "model.zip").exists()  # it really died mid-run
    obs_ckpt, ret_ckpt = _vecnormalize_stats(run / "checkpoints" / ckpt["vecnormalize"])
    target = ckpt["timesteps"] + 512
    res = _train("--resume", str(run), "--total-timesteps", str(target), "--checkpoint-freq", "256")
    assert res.returncode == 0, res.stderr
    meta = json.loads((run / "run.json").read_text())
    assert meta["timesteps"] >= target
    after = json.loads(latest.read_text())
    assert after["timesteps"] == meta["timesteps"]
    # the statistics continued from the checkpoint's: one count per new env step, plus the reset at learn()
    n_envs = 2
    obs_end, ret_end = _vecnormalize_stats(run / "vecnormalize.pkl")
    new_steps = meta["timesteps"] - ckpt["timesteps"]
    assert obs_end.count == pytest.approx(obs_ckpt.count + new_steps + n_envs)
    assert ret_end.count == pytest.approx(ret_ckpt.count + new_steps)
    assert obs_ckpt.count > ckpt["timesteps"]  # (a restart from scratch would have lost these)


def test_rl_smc_loads_a_run_directory_and_its_best_model(run_dir):
    from agents.ppo import load_policy
    from agents.rl_smc import RLSMC

    obs = np.linspace(-1, 1, 27).astype(np.float32)
    for name, stats in (("model.zip", "vecnormalize.pkl"), ("best_model.zip", "best_vecnormalize.pkl")):
        ctrl = RLSMC("paper", policy_dir=run_dir, model=run_dir / name)  # env keywords from the run's config.yml
        _, norm = load_policy(run_dir / name, run_dir / stats)
        np.testing.assert_array_equal(ctrl.normalize(obs), norm(obs))
    assert RLSMC("paper", policy_dir=run_dir).inner.name == "aismc-ndo"
