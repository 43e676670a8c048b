"""Reliability of the training layer (issue 11, items 3, 4, 7, 8, 9, 15): config files never run code, every bad
value is a one-line exit-2 error naming its key, run directories are never mixed or escaped, resumed runs keep
their history, killed writers leave nothing behind."""

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
TINY = {
    "n_envs": 2,
    "n_timesteps": 1024,
    "policy": "MlpPolicy",
    "normalize": "{'norm_obs': True, 'norm_reward': True}",
    "n_steps": 256,
    "batch_size": 256,
    "n_epochs": 1,
    "policy_kwargs": "dict(net_arch=[16], log_std_init=-1.0, activation_fn=nn.Tanh)",
    "env_kwargs": {"scenario": "random", "horizon": 20.0},
}
FAST = ["--eval-freq", "512", "--eval-episodes", "2", "--checkpoint-freq", "512"]


def _yaml(entry=None, **env_kwargs) -> str:
    e = {**TINY, **(entry or {})}
    e["env_kwargs"] = {**TINY["env_kwargs"], **env_kwargs}
    return yaml.safe_dump({"USVGainTuning-v0": e}, sort_keys=False)


def _run(script, *args, timeout=600, cwd=ROOT):
    return subprocess.run(
        [sys.executable, *([str(ROOT / script)] if script.endswith(".py") else ["-m", script]), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def _train(*args, **kw):
    return _run("train.py", "--no-progress", *args, **kw)


def _one_error_line(res, prog):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One tiny real run (2 rollouts of 512 steps), asked for 1000 steps: not a whole number of rollouts."""
    tmp = tmp_path_factory.mktemp("run")
    cfg = tmp / "tiny.yml"
    cfg.write_text(_yaml())
    res = _train("--config", str(cfg), "--out", str(tmp), "--name", "r", "--total-timesteps", "1000", *FAST)
    assert res.returncode == 0, res.stderr
    return {"dir": tmp / "r", "config": cfg, "stderr": res.stderr, "tmp": tmp}


# --------------------------------------------------------------------------------- item 3: policy_kwargs


def _escapes(sentinel: Path) -> list[str]:
    s = repr(str(sentinel))
    return [
        f"dict(net_arch=nn.__builtins__['open']({s}, 'w'))",
        f"dict(activation_fn=nn.__builtins__['exec'](\"__builtins__['open']({s}, 'w')\", nn.__dict__))",
        f"dict(activation_fn=__import__('pathlib').Path({s}).touch())",
        f"dict(activation_fn=nn.Tanh.__init__.__globals__['__builtins__']['open']({s}, 'w'))",
        f"dict(net_arch=(lambda: open({s}, 'w'))())",
        f"dict(net_arch=open({s}, 'w'))",
        f"dict(net_arch=[64 for _ in open({s}, 'w')])",
        f"{{'net_arch': getattr(nn, '__builtins__')['open']({s}, 'w')}}",
        f"dict(**nn.__builtins__['open']({s}, 'w'))",
    ]


@pytest.mark.parametrize("i", range(9))
def test_policy_kwargs_escape_attempts_run_nothing(tmp_path, i):
    from agents.ppo import ConfigError, parse_policy_kwargs

    sentinel = tmp_path / "SENTINEL"
    text = _escapes(sentinel)[i]
    with pytest.raises(ConfigError, match="policy_kwargs"):
        parse_policy_kwargs(text)
    assert not sentinel.exists()


def test_policy_kwargs_accepts_rl_zoo_forms_and_names_the_bad_key():
    import torch.nn as nn
    import torch.optim as optim

    from agents.ppo import ConfigError, format_policy_kwargs, parse_policy_kwargs

    d = parse_policy_kwargs(
        "dict(log_std_init=-0.5, ortho_init=False, net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=nn.ReLU, "
        "optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(alpha=0.99, eps=1e-5))"
    )
    assert d == {
        "log_std_init": -0.5,
        "ortho_init": False,
        "net_arch": {"pi": [64, 64], "vf": [32]},
        "activation_fn": nn.ReLU,
        "optimizer_class": optim.RMSprop,
        "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-5},
    }
    assert parse_policy_kwargs("{'net_arch': [8, 8], 'activation_fn': torch.nn.ELU}")["activation_fn"] is nn.ELU
    assert parse_policy_kwargs({"activation_fn": "nn.SiLU"})["activation_fn"] is nn.SiLU  # YAML mapping form
    for act in ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU"):
        text = format_policy_kwargs(f"dict(activation_fn=nn.{act}, net_arch=[4])")
        assert parse_policy_kwargs(text)["activation_fn"] is getattr(nn, act)  # round trip through config.yml
    for bad, key in (
        ("dict(activation_fn=nn.Tanhh)", "policy_kwargs.activation_fn"),
        ("dict(activation_fn=nn.Tanh())", "policy_kwargs.activation_fn"),
        ("dict(net_arch=[dict(pi=[64], vf=[64])])", "policy_kwargs.net_arch"),  # SB3 < 1.8 form
        ("dict(net_arch=[0])", "policy_kwargs.net_arch"),
        ("dict(net_arch=dict(pi=[8], qf=[8]))", "policy_kwargs.net_arch"),
        ("dict(log_std_init=1e999)", "policy_kwargs.log_std_init"),
        ("dict(features_extractor_class=nn.Tanh)", "unknown key"),
        ("[64, 64]", "policy_kwargs"),
        ("dict(net_arch=[64,", "policy_kwargs"),
        ("dict(" * 5000, "policy_kwargs"),
    ):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as exc:
            parse_policy_kwargs(bad)
        assert "\n" not in str(exc.value)


def test_no_path_that_reads_policy_kwargs_runs_code(tmp_path):
    """train.py --config, train.py --resume, python -m agents.ship and evaluate.py --model all read a config file."""
    sentinel = tmp_path / "SENTINEL"
    evil = _yaml({"policy_kwargs": _escapes(sentinel)[0]})
    cfg = tmp_path / "evil.yml"
    cfg.write_text(evil)
    run = tmp_path / "evil_run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yml").write_text(evil)
    (run / "run.json").write_text(json.dumps({"timesteps": 512}))
    shutil.copyfile(PRETRAINED / "model.zip", run / "model.zip")
    cases = [
        ("train.py", ["--config", str(cfg), "--out", str(tmp_path)]),
        ("train.py", ["--resume", str(run)]),
        ("agents.ship", [str(run), "--dest", str(tmp_path / "dest")]),
        ("evaluate.py", ["--model", str(run), "--out", str(tmp_path / "ev"), "--quiet"]),
    ]
    for script, args in cases:
        res = _run(script, *args, timeout=300)
        prog = {"train.py": "train.py", "agents.ship": "ship", "evaluate.py": "evaluate.py"}[script]
        line = _one_error_line(res, prog)
        assert "policy_kwargs" in line and "not allowed" in line, (script, line)
        assert not sentinel.exists(), script


# --------------------------------------------------------------------------------- item 8: config values


BAD_CONFIGS = [
    ({"learning_rate": "fast"}, {}, "learning_rate"),
    ({"n_steps": 0}, {}, "n_steps"),
    ({"batch_size": 0}, {}, "batch_size"),
    ({"n_epochs": -1}, {}, "n_epochs"),
    ({"policy": "TransformerPolicy"}, {}, "policy"),
    ({"policy_kwargs": "dict(net_arch=[64], activation_fn=nn.Swish)"}, {}, "policy_kwargs.activation_fn"),
    ({"normalize": "{'norm_obs': True, 'norm_rewards': True}"}, {}, "normalize"),
    ({"gamma": float("nan")}, {}, "gamma"),
    ({"gamma": 2.0}, {}, "gamma"),
    ({"gae_lambda": -0.1}, {}, "gae_lambda"),
    ({"seed": 3}, {}, "seed"),
    ({"n_envs": 0}, {}, "n_envs"),
    ({}, {"gain_names": []}, "gain_names"),
    ({}, {"gain_names": "k"}, "gain_names"),
    ({}, {"max_log_rate": float("nan")}, "max_log_rate"),
    ({}, {"max_log_rate": -0.1}, "max_log_rate"),
    ({}, {"action_period": 0.7}, "action_period"),  # 14 control steps; the 400-step horizon is not a multiple
    ({}, {"action_period": 0.07}, "action_period"),  # not a whole number of 0.05 s control steps
]


@pytest.mark.parametrize(
    "entry, env_kwargs, key", BAD_CONFIGS, ids=[f"{k}-{i}" for i, (*_, k) in enumerate(BAD_CONFIGS)]
)
def test_bad_config_value_exits_2_naming_the_key(tmp_path, capsys, entry, env_kwargs, key):
    import train

    cfg = tmp_path / "bad.yml"
    cfg.write_text(_yaml(entry, **env_kwargs))
    assert train.main(["--no-progress", "--config", str(cfg), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("train.py: error: ") and key in lines[0], err
    assert not (tmp_path / "bad-seed0").exists()  # refused before anything was written


@pytest.mark.parametrize(
    "text, needle",
    [
        ("USVGainTuning-v0:\n  - n_steps\n  - 512\n", "must be a mapping"),
        ("USVGainTuning-v0:\n  n_steps: 512\n  env_kwargs: [1, 2]\n", "env_kwargs"),
    ],
)
def test_config_entry_that_is_a_list_exits_2(tmp_path, capsys, text, needle):
    import train

    cfg = tmp_path / "bad.yml"
    cfg.write_text(text)
    assert train.main(["--config", str(cfg), "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines


def test_config_validation_is_one_frozen_dataclass():
    import dataclasses
    import inspect

    from stable_baselines3 import PPO

    from agents.ppo import PPO_HYPERPARAMETERS, ConfigError, TrainConfig, load_config

    cfg = load_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.n_envs = 3
    assert set(PPO_HYPERPARAMETERS) <= set(inspect.signature(PPO.__init__).parameters)  # names SB3 really takes
    with pytest.raises(ConfigError, match=r"n_steps must be an integer in \[1, 10000000\], got 0"):
        TrainConfig("USVGainTuning-v0", ppo={"n_steps": 0})
    assert TrainConfig("USVGainTuning-v0", n_timesteps=2.5e6).n_timesteps == 2_500_000


# --------------------------------------------------------------------------------- item 8: loaders


def _policy_copy(tmp_path) -> Path:
    d = tmp_path / "policy"
    d.mkdir()
    for f in ("model.zip", "vecnormalize.pkl", "metadata.json"):
        shutil.copyfile(PRETRAINED / f, d / f)
    return d


def _break(d: Path, what: str) -> str:
    """Damage a copy of the shipped policy; returns a word the one-line error must contain."""
    meta = json.loads((d / "metadata.json").read_text())
    if what == "truncated-model":
        data = (d / "model.zip").read_bytes()
        (d / "model.zip").write_bytes(data[: len(data) // 2])
        return "model.zip"
    if what == "vecnormalize-dict":
        (d / "vecnormalize.pkl").write_bytes(pickle.dumps({"obs_rms": 1}))
        return "VecNormalize"
    if what == "vecnormalize-garbage":
        (d / "vecnormalize.pkl").write_bytes(b"\x80\x04garbage")
        return "vecnormalize.pkl"
    if what == "vecnormalize-wrong-size":
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        import usv_gym  # noqa: F401

        vn = VecNormalize(DummyVecEnv([lambda: gym.make("USVPathTracking-v0")]))
        vn.save(str(d / "vecnormalize.pkl"))
        return "shape"
    edits = {
        "gain-names": ("gain_names", ["k", "C"]),
        "gain-names-string": ("gain_names", "k"),
        "base-controller": ("base_controller", "smc"),
        "unknown-base": ("base_controller", "lqr"),
        "action-period": ("action_period", -1),
        "max-log-rate": ("max_log_rate", float("nan")),
    }
    key, value = edits[what]
    meta["env_kwargs"][key] = value
    (d / "metadata.json").write_text(json.dumps(meta))
    if what == "gain-names":  # a size mismatch, or caught earlier by ship's record of the names
        return "but the policy was trained with" if key in meta else "does not match the model"
    return key  # base-controller: the record, the sizes or the tuned base gains name it


BROKEN = [
    "truncated-model",
    "vecnormalize-dict",
    "vecnormalize-garbage",
    "vecnormalize-wrong-size",
    "gain-names",
    "gain-names-string",
    "base-controller",
    "unknown-base",
    "action-period",
    "max-log-rate",
]


@pytest.mark.parametrize("what", BROKEN)
def test_broken_policy_is_a_one_line_error_in_rl_smc(tmp_path, what):
    from agents.ppo import ConfigError
    from agents.rl_smc import RLSMC
    from usv_gym.cli import UsageError

    d = _policy_copy(tmp_path)
    needle = _break(d, what)
    with pytest.raises(ConfigError) as exc:
        RLSMC("paper", d)
    assert isinstance(exc.value, UsageError) and needle in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("what", ["truncated-model", "vecnormalize-dict", "gain-names", "action-period"])
def test_evaluate_model_dir_broken_policy_exits_2(tmp_path, what):
    d = _policy_copy(tmp_path)
    needle = _break(d, what)
    res = _run(
        "evaluate.py",
        *("--model", str(d), "--scenarios", "paper-line", "--controllers", "rl-smc", "--no-figures", "--no-study"),
        *("--set", "horizon=2.0", "--quiet", "--out", str(tmp_path / "ev")),
        timeout=300,
    )
    line = _one_error_line(res, "evaluate.py")
    assert "--model" in line and needle in line, line


def test_resume_from_truncated_copy_of_shipped_model_exits_2(run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run["dir"], d)
    ckpt = json.loads((d / "checkpoints" / "latest.json").read_text())
    data = (PRETRAINED / "model.zip").read_bytes()
    (d / "checkpoints" / ckpt["model"]).write_bytes(data[: len(data) // 2])
    line = _one_error_line(_train("--resume", str(d)), "train.py")
    assert "cannot be loaded" in line and ckpt["model"] in line
    shutil.copyfile(run["dir"] / "checkpoints" / ckpt["model"], d / "checkpoints" / ckpt["model"])
    (d / "checkpoints" / ckpt["vecnormalize"]).write_bytes(pickle.dumps([1, 2, 3]))
    line = _one_error_line(_train("--resume", str(d)), "train.py")
    assert "not SB3 VecNormalize statistics" in line


def test_unwritable_output_location_exits_2(tmp_path, run, capsys):
    import train
    from agents import ship

    def one_line(code, prog):
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith(f"{prog}: error: "), err
        return err[0]

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code = train.main(["--no-progress", "--config", str(run["config"]), "--out", str(blocker / "runs")])
    assert "not writable" in one_line(code, "train.py")
    code = ship.main([str(run["dir"]), "--dest", str(blocker / "dest")])
    assert "not writable" in one_line(code, "ship")
    if os.geteuid() != 0:  # root writes through permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            code = train.main(["--no-progress", "--config", str(run["config"]), "--out", str(ro)])
            assert "not writable" in one_line(code, "train.py")
        finally:
            ro.chmod(0o755)


# --------------------------------------------------------------------------------- item 4: existing run


def test_rerun_into_existing_run_dir_is_refused_and_leaves_it_intact(run):
    d = run["dir"]
    before = {p: p.stat().st_mtime_ns for p in d.rglob("*")}
    res = _train("--config", str(run["config"]), "--out", str(d.parent), "--name", d.name, *FAST)
    line = _one_error_line(res, "train.py")
    assert "--resume" in line and "--name" in line and "--overwrite" in line
    assert {p: p.stat().st_mtime_ns for p in d.rglob("*")} == before


def test_overwrite_starts_clean(run, tmp_path):
    d = tmp_path / "r"
    shutil.copytree(run["dir"], d)
    (d / "checkpoints" / "model_99999_steps.zip").write_bytes(b"old run")  # a later checkpoint of the old run
    res = _train("--config", str(run["config"]), "--out", str(tmp_path), "--name", "r", "--overwrite", *FAST)
    assert res.returncode == 0, res.stderr
    ckpts = sorted(p.name for p in (d / "checkpoints").glob("model_*_steps.zip"))
    latest = json.loads((d / "checkpoints" / "latest.json").read_text())
    assert ckpts == ["model_1024_steps.zip", "model_512_steps.zip"] and (d / "checkpoints" / latest["model"]).exists()
    ev = np.load(d / "evaluations.npz")
    assert ev["timesteps"].tolist() == [512, 1024]  # one run's evaluations, not two runs' mixed
    # --overwrite never deletes what train.py did not write
    (d / "notes.txt").write_text("mine")
    res = _train("--config", str(run["config"]), "--out", str(tmp_path), "--name", "r", "--overwrite")
    assert "notes.txt" in _one_error_line(res, "train.py") and (d / "notes.txt").exists()


# --------------------------------------------------------------------------------- item 15: names, temp files


@pytest.mark.parametrize("name", ["../../x", "../x", "/tmp/x", "a/b", ".hidden", "..", "-x", ""])
def test_unsafe_run_name_exits_2_and_writes_nothing(tmp_path, capsys, name):
    import train

    out = tmp_path / "a" / "b"
    out.mkdir(parents=True)
    assert train.main(["--out", str(out), f"--name={name}"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--name" in lines[0], lines
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b"]


KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    from usv_gym.io import atomic_save, atomic_write

    def saver(p):
        with open(p, "wb") as f:
            f.write(b"PK half a zip")
            f.flush()
        os.kill(os.getpid(), signal.SIGKILL)

    if sys.argv[2] == "save":
        atomic_save(sys.argv[1], saver)
    else:
        with atomic_write(sys.argv[1], "w") as f:
            f.write("{")
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    """
)


def _kill_a_writer(target: Path, kind: str) -> None:
    res = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(target), kind],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        timeout=60,
    )
    assert res.returncode == -signal.SIGKILL, res.stderr


def test_writers_clean_up_on_exceptions(tmp_path):
    from usv_gym.io import atomic_save, atomic_write_json, is_temp_file

    def failing(p):
        Path(p).write_bytes(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_save(tmp_path / "model.zip", failing)
    with pytest.raises(TypeError):
        atomic_write_json(tmp_path / "x.json", {"a": object()} | {1j: 2})
    assert list(tmp_path.iterdir()) == []
    _kill_a_writer(tmp_path / "model.zip", "save")
    _kill_a_writer(tmp_path / "latest.json", "write")
    left = list(tmp_path.iterdir())
    assert len(left) == 2 and all(is_temp_file(p) for p in left)  # SIGKILL leaves them: recognisable as ours


def _monitor_rows(path: Path) -> list[dict]:
    """monitor.csv rows (SB3 Monitor layout: a '#' JSON line, a header line, then rows), read without the library."""
    import csv

    with open(path) as f:
        f.readline()
        return list(csv.DictReader(f))


def test_total_timesteps_not_a_whole_rollout_gives_a_note(run):
    notes = [ln for ln in run["stderr"].splitlines() if ln.startswith("train.py: note: ")]
    assert len(notes) == 1 and "512" in notes[0] and "1024" in notes[0], run["stderr"]  # 1000 → 2 rollouts of 512
    assert json.loads((run["dir"] / "run.json").read_text())["timesteps"] == 1024


def test_resume_keeps_monitor_history_removes_stale_temp_files_and_plots_true_steps(run):
    d = run["dir"]
    before = _monitor_rows(d / "monitor.csv")
    assert len(before) >= 20
    _kill_a_writer(d / "checkpoints" / "model_1536_steps.zip", "save")  # killed mid-checkpoint
    _kill_a_writer(d / "checkpoints" / "latest.json", "write")
    _kill_a_writer(d / "model.zip", "save")
    stale = [p for p in [*d.iterdir(), *(d / "checkpoints").iterdir()] if p.name.startswith(".")]
    assert len(stale) == 3
    res = _train("--resume", str(d), "--total-timesteps", "1536", *FAST)
    assert res.returncode == 0, res.stderr
    after = _monitor_rows(d / "monitor.csv")
    n = len(before)
    assert [r["r"] for r in after[:n]] == [r["r"] for r in before]  # the history before the resume is kept
    assert not any(p.exists() for p in stale)  # the killed writers' temporary files are gone
    assert not [p for p in [*d.iterdir(), *(d / "checkpoints").iterdir()] if p.name.startswith(".")]
    steps = np.array([float(r["total_timesteps"]) for r in after])  # PPO's step count at each episode's end
    assert np.all(np.diff(steps) >= 0) and steps[n - 1] <= 1024 < steps[n] and steps[-1] <= 1536
    assert len(after) - n >= 10
    from agents.ppo import monitor_points

    x, y = monitor_points(d / "monitor.csv")  # what training_curve.png plots
    np.testing.assert_array_equal(x, steps)
    np.testing.assert_array_equal(y, [float(r["r"]) for r in after])


# --------------------------------------------------------------------------------- review: sizes, numbers, freezing

BIG = int("1" + "0" * 400)  # a YAML integer beyond float range


@pytest.mark.parametrize(
    "entry, key",
    [
        ({"gamma": BIG}, "gamma"),
        ({"learning_rate": -BIG}, "learning_rate"),
        ({"n_steps": BIG}, "n_steps"),
        ({"policy_kwargs": f"dict(log_std_init={BIG})"}, "policy_kwargs.log_std_init"),
        ({"policy_kwargs": f"dict(net_arch=[{BIG - 1}])"}, "policy_kwargs.net_arch"),
        ({"policy_kwargs": f"dict(optimizer_kwargs=dict(eps={BIG}))"}, "policy_kwargs.optimizer_kwargs.eps"),
        ({"policy_kwargs": "dict(optimizer_kwargs=dict(foo=1))"}, "foo"),
        ({"policy_kwargs": "dict(optimizer_kwargs=dict(lr=-1.0))"}, "policy_kwargs.optimizer_kwargs.lr"),
        ({"policy_kwargs": "dict(optimizer_kwargs=dict(betas=[0.9, 1.5]))"}, "policy_kwargs.optimizer_kwargs"),
        ({"policy_kwargs": "dict(optimizer_kwargs=dict(amsgrad=2))"}, "policy_kwargs.optimizer_kwargs.amsgrad"),
        (
            {"policy_kwargs": "dict(optimizer_class=th.optim.SGD, optimizer_kwargs=dict(amsgrad=True))"},
            "amsgrad",
        ),
        ({"policy_kwargs": "dict(squash_output=True)"}, "policy_kwargs.squash_output"),
        ({"policy_kwargs": "dict(net_arch=[65536, 65536, 65536])"}, "policy_kwargs.net_arch"),
        ({"policy_kwargs": "dict(net_arch=dict(pi=[64], vf=[4000, 4000]))"}, "policy_kwargs.net_arch"),
        ({"n_steps": 10_000_000_000}, "n_steps"),
        ({"n_envs": 1_000_000_000}, "n_envs"),
        ({"n_envs": 4096, "n_steps": 4096}, "n_steps × n_envs"),
    ],
    ids=lambda x: str(x)[:40] if isinstance(x, str) else None,
)
def test_bad_number_or_size_is_one_line_exit_2(tmp_path, capsys, entry, key):
    """Huge integers are compared exactly (no OverflowError); optimizer keywords are those of the optimizer's
    signature, with torch's own range checks; squash_output needs use_sde; policy, rollout and env counts are
    bounded (no MemoryError traceback)."""
    import train

    cfg = tmp_path / "bad.yml"
    cfg.write_text(_yaml(entry))
    assert train.main(["--no-progress", "--config", str(cfg), "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("train.py: error: ") and key in lines[0], lines
    assert len(lines[0]) < 400  # a 400-digit number is not echoed whole
    assert not (tmp_path / "bad-seed0").exists()


def test_policy_kwargs_parser_refuses_huge_layer_and_accepts_optimizer_keywords():
    import inspect

    import torch

    from agents.ppo import MAX_POLICY_PARAMETERS, ConfigError, parse_policy_kwargs, policy_parameter_count

    with pytest.raises(ConfigError, match="policy_kwargs.net_arch"):
        parse_policy_kwargs("dict(net_arch=[" + "9" * 400 + "])")
    ok = parse_policy_kwargs("dict(optimizer_kwargs=dict(eps=1e-5, betas=(0.8, 0.9), amsgrad=True, weight_decay=0))")
    assert set(ok["optimizer_kwargs"]) <= set(inspect.signature(torch.optim.Adam).parameters)
    ok = parse_policy_kwargs("dict(optimizer_class=th.optim.SGD, optimizer_kwargs=dict(momentum=0.9, nesterov=True))")
    assert ok["optimizer_class"] is torch.optim.SGD
    # the parameter count is torch's own for SB3's MlpPolicy
    from stable_baselines3 import PPO

    import usv_gym  # noqa: F401
    from usv_gym.sb3 import make_sb3_vec_env

    env = make_sb3_vec_env("USVGainTuning-v0", n_envs=1, seed=0, horizon=20.0)
    for arch in ([16], {"pi": [8, 4], "vf": [32]}):
        model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": arch}, device="cpu", n_steps=64, batch_size=64)
        want = sum(p.numel() for p in model.policy.parameters())
        got = policy_parameter_count({"net_arch": arch}, env.observation_space.shape[0], env.action_space.shape[0])
        assert got == want
    env.close()
    assert MAX_POLICY_PARAMETERS <= 1e7


def test_train_config_mappings_are_read_only_and_still_usable():
    import dataclasses
    import pickle

    from agents.ppo import TrainConfig, load_config

    cfg = load_config()
    for mutate in (
        lambda: cfg.ppo.__setitem__("n_steps", 0),
        lambda: cfg.env_kwargs.__setitem__("horizon", -1),
        lambda: cfg.normalize.__setitem__("bogus", 1),
        lambda: cfg.ppo.update(n_steps=0),
        lambda: cfg.env_kwargs.pop("scenario"),
        lambda: cfg.eval_env_kwargs.setdefault("horizon", -1),
    ):
        with pytest.raises(TypeError):
            mutate()
    assert cfg == load_config()
    tc = TrainConfig("USVGainTuning-v0", env_kwargs={"gain_names": ["k1"]})
    with pytest.raises((TypeError, AttributeError)):
        tc.env_kwargs["gain_names"].append("k2")
    assert yaml.safe_load(yaml.safe_dump(cfg.to_zoo())) == cfg.to_zoo()  # plain YAML
    assert pickle.loads(pickle.dumps(cfg)) == cfg  # a task argument for the process / Dask backends
    assert dataclasses.replace(cfg, n_envs=3).ppo == cfg.ppo


# --------------------------------------------------------------------------------- review: ship's records


def _run_copy(run, tmp_path) -> Path:
    d = tmp_path / "runcopy"
    shutil.copytree(run["dir"], d, ignore=shutil.ignore_patterns("checkpoints"))
    return d


def _ship_error(d: Path, tmp_path, capsys) -> str:
    from agents import ship

    code = ship.main([str(d), "--dest", str(tmp_path / "dest")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("ship: error: "), lines
    assert not (tmp_path / "dest" / "metadata.json").exists()
    return lines[0]


def _edit_config(d: Path, **env_kwargs) -> None:
    data = yaml.safe_load((d / "config.yml").read_text())
    next(iter(data.values()))["env_kwargs"].update(env_kwargs)
    (d / "config.yml").write_text(yaml.safe_dump(data))


def test_ship_records_what_training_used_and_refuses_an_edited_config(run, tmp_path, capsys):
    from agents import ship
    from agents.gain_tuning import _gain_sets
    from agents.ppo import ConfigError
    from agents.rl_smc import RLSMC

    rec = json.loads((run["dir"] / "run.json").read_text())
    assert rec["base_controller"] == "aismc-ndo" and rec["env_kwargs"] == TINY["env_kwargs"]
    assert rec["gain_names"] == list(_gain_sets()["aismc-ndo"])
    d = _run_copy(run, tmp_path)
    assert ship.main([str(d), "--dest", str(tmp_path / "ok")]) == 0
    meta = json.loads((tmp_path / "ok" / "metadata.json").read_text())
    assert {k: meta[k] for k in ("env_kwargs", "base_controller", "gain_names")} == {
        k: rec[k] for k in ("env_kwargs", "base_controller", "gain_names")
    }
    RLSMC("paper", tmp_path / "ok")  # loads
    # same sizes, other meaning: the model alone cannot tell, the record can
    names = list(reversed(rec["gain_names"]))
    for edit, key in (({"gain_names": names}, "gain_names"), ({"horizon": 30.0}, "env_kwargs")):
        e = tmp_path / f"edit-{key}"
        shutil.copytree(d, e)
        _edit_config(e, **edit)
        assert key in _ship_error(e, tmp_path, capsys)
        with pytest.raises(ConfigError, match=key):
            RLSMC("paper", e)
    m = tmp_path / "meta-edit"
    shutil.copytree(tmp_path / "ok", m)
    bad = {**meta, "base_controller": "pid"}
    (m / "metadata.json").write_text(json.dumps(bad))
    with pytest.raises(ConfigError, match="base_controller"):
        RLSMC("paper", m)


def _npz(d: Path, **arrays) -> None:
    with np.load(d / "evaluations.npz") as ev:
        data = {k: ev[k] for k in ev.files}
    data.update(arrays)
    (d / "evaluations.npz").unlink()
    np.savez(d / "evaluations.npz", **data)


@pytest.mark.parametrize(
    "what",
    ["2-D timesteps", "float timesteps", "decreasing", "nan results", "run.json NaN", "run.json types", "png dir"],
)
def test_ship_refuses_malformed_records_with_one_line(run, tmp_path, capsys, what):
    d = _run_copy(run, tmp_path)
    with np.load(d / "evaluations.npz") as ev:
        steps, results = ev["timesteps"], ev["results"]
    assert len(steps) >= 2
    if what == "2-D timesteps":
        _npz(d, timesteps=steps.reshape(-1, 1))
    elif what == "float timesteps":
        _npz(d, timesteps=np.full(len(steps), 1e30))
    elif what == "decreasing":
        _npz(d, timesteps=steps[::-1].copy())
    elif what == "nan results":
        _npz(d, results=np.full_like(results, np.nan))
    elif what == "run.json NaN":
        (d / "run.json").write_text((d / "run.json").read_text().replace('"wall_time_s": ', '"wall_time_s": NaN, "x":'))
    elif what == "run.json types":
        rec = json.loads((d / "run.json").read_text())
        (d / "run.json").write_text(json.dumps({**rec, "timesteps": "many"}))
    else:
        (d / "training_curve.png").unlink()
        (d / "training_curve.png").mkdir()
    msg = _ship_error(d, tmp_path, capsys)
    assert "--dest" not in msg, msg
    want = {"png dir": "training_curve.png", "run.json NaN": "run.json", "run.json types": "timesteps"}
    assert want.get(what, "evaluations.npz") in msg, msg


def test_shipped_metadata_is_strict_json(run, tmp_path):
    from agents import ship

    assert ship.main([str(_run_copy(run, tmp_path)), "--dest", str(tmp_path / "dest")]) == 0
    for f in (tmp_path / "dest" / "metadata.json", run["dir"] / "run.json"):
        json.loads(f.read_text(), parse_constant=lambda c, f=f: pytest.fail(f"{f.name} holds {c}"))


def test_small_cli_errors_are_one_line_and_named(tmp_path, capsys):
    import importlib.util

    import train

    def err(argv):
        assert train.main(["--no-progress", *argv]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("train.py: error: "), lines
        return lines[0]

    cfg = tmp_path / "tiny.yml"
    cfg.write_text(_yaml())
    if importlib.util.find_spec("tensorboard") is None:
        out = tmp_path / "tb-out"
        msg = err(["--config", str(cfg), "--out", str(out), "--tensorboard", str(tmp_path / "tb")])
        assert "tensorboard" in msg and not out.exists()  # refused before the run directory is written
    (tmp_path / "empty").mkdir()
    msg = err(["--resume", str(tmp_path / "empty")])
    assert "checkpoint" in msg and "config" not in msg, msg
    hidden = tmp_path / ".x.yml"
    hidden.write_text(_yaml())
    msg = err(["--config", str(hidden), "--out", str(tmp_path / "o")])
    assert "--name" in msg and not (tmp_path / "o").exists(), msg
    msg = err(["--config", str(hidden), "--out", str(tmp_path / "o"), "--seeds", "0,1"])
    assert "--name" in msg and not (tmp_path / "o").exists(), msg


def test_resume_drops_monitor_rows_after_the_checkpoint(tmp_path):
    """A kill between checkpoints: monitor.csv already holds episodes past the checkpoint resumed from; they came
    from work the kill discarded and are dropped, the rows up to the checkpoint are kept (as is its header)."""
    from agents.ppo import _prepare_monitor

    path = tmp_path / "monitor.csv"
    header = '#{"t_start": 1.0, "format": "usv-gym monitor 1"}'
    rows = [f"{-float(i):.1f},{10 + i},{0.5 * i:.1f},{s}" for i, s in enumerate([100, 512, 512, 700, 1024, 1500])]
    path.write_text("\n".join([header, "r,l,t,total_timesteps", *rows, "-3.0,1"]) + "\n")  # last line torn
    _prepare_monitor(path, resume_from=512)
    lines = path.read_text().splitlines()
    assert lines[0] == header and lines[1] == "r,l,t,total_timesteps"
    assert lines[2:] == rows[:3]  # steps 100, 512, 512 kept; 700, 1024, 1500 and the torn line dropped
    _prepare_monitor(path, resume_from=None)  # a fresh run starts an empty file
    assert len(path.read_text().splitlines()) == 2


def test_resume_continues_the_training_envs_generators(run):
    """Checkpoints hold the training envs' generator states; restored, the next episodes are those the
    uninterrupted envs would draw, not a replay of the first ones (seed + i)."""
    from agents.ppo import TrainConfig, _make_envs, env_rng_states, latest_checkpoint, restore_env_rngs

    ckpt = latest_checkpoint(run["dir"])
    assert ckpt["env_rngs"] is not None and len(json.loads(ckpt["env_rngs"].read_text())) == 2
    cfg = TrainConfig("USVGainTuning-v0", n_envs=2, normalize=None, env_kwargs=TINY["env_kwargs"])
    a, ea = _make_envs(cfg, 2, 7, 1)
    first = a.reset()  # seeded 7 + i
    states = env_rng_states(a)
    second = a.reset()  # the generators continue: new initial conditions
    b, eb = _make_envs(cfg, 2, 7, 1)
    assert restore_env_rngs(b, json.loads(json.dumps(states)))  # through JSON, as in the checkpoint
    resumed = b.reset()
    np.testing.assert_array_equal(resumed, second)
    assert not np.allclose(resumed, first)
    for env in (a, ea, b, eb):
        env.close()


# --------------------------------------------------------------------------------- metadata and selection


def _assert_meta_matches_model(meta: dict, model_zip: Path) -> None:
    """What metadata.json says about the policy is what model.zip holds: timesteps, PPO hyper-parameters,
    the env keywords' action and observation sizes (17 + one multiplier per gain)."""
    from stable_baselines3 import PPO

    model = PPO.load(str(model_zip), device="cpu")
    assert model.num_timesteps == meta["timesteps"]
    hp = meta["hyperparameters"]
    for key in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef", "max_grad_norm"):
        if key in hp:
            assert getattr(model, key) == hp[key], key
    if "learning_rate" in hp:
        assert model.learning_rate == hp["learning_rate"]
    if "clip_range" in hp:
        assert model.clip_range(1.0) == hp["clip_range"]
    from agents.gain_tuning import N_EXTENDED, NOBS_BASE

    k = len(meta["gain_names"])
    extra = N_EXTENDED if meta["env_kwargs"].get("observation") == "extended" else 0
    assert model.action_space.shape == (k,) and model.observation_space.shape == (NOBS_BASE + k + extra,)
    assert meta["config"]["env_kwargs"] == meta["env_kwargs"]
    if meta["env_kwargs"].get("base_gains") is not None:  # the residual's base, as values
        assert isinstance(meta["base_gains"], dict) and all(v > 0 for v in meta["base_gains"].values())


def test_ship_writes_every_metadata_key_and_it_matches_the_model(run, tmp_path):
    from agents import ship

    d = _run_copy(run, tmp_path)
    meta = ship.ship(d, dest=tmp_path / "out")
    on_disk = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert sorted(on_disk) == sorted(ship.METADATA_KEYS) and on_disk == meta  # every key written here, none copied
    _assert_meta_matches_model(on_disk, tmp_path / "out" / "model.zip")
    assert on_disk["hyperparameters"]["n_steps"] == TINY["n_steps"] and on_disk["seed"] == 0
    assert on_disk["eval_seeds"][0] == 200_000  # selection on validation episodes, not held-out ones


def test_ship_chooses_the_seed_best_on_validation(run, tmp_path, monkeypatch):
    from agents import ship

    group = tmp_path / "group"
    scores = {3: -50.0, 7: -20.0, 9: -35.0}
    for k, best in scores.items():
        d = group / f"seed{k}"
        shutil.copytree(run["dir"], d, ignore=shutil.ignore_patterns("checkpoints"))
        rec = json.loads((d / "run.json").read_text())
        (d / "run.json").write_text(json.dumps({**rec, "seed": k, "eval_mean_reward_best": best}))
    meta = ship.ship(group, dest=tmp_path / "out")
    assert meta["seed"] == 7 and meta["source_run"] == str(group / "seed7")
    assert meta["seed_scores"] == {str(k): v for k, v in scores.items()} and "seed 7 of [3, 7, 9]" in meta["selected"]
    # the paper check ran the real policy of every seed against the default gains on the paper's two scenarios
    gate = meta["paper_check"]
    assert sorted(gate["rmse_m"]) == ["3", "7", "9"] and gate["factor"] == 2.0
    for check in gate["rmse_m"].values():
        assert sorted(check) == ["paper-line", "paper-sine"]
        assert all(0 < v["default"] < 0.05 for v in check.values())  # the defaults track both (far below L/32)
    # the gate: a seed that loses a paper scenario is passed over for the best one that keeps both
    fake = {"7": 9.0, "9": 0.01, "3": 0.01}  # policy steady RMSE [m] on paper-sine per seed; default 0.02

    def check(model_zip):
        seed = Path(model_zip).parent.name[4:]
        return {"paper-line": {"default": 0.01, "policy": 0.01}, "paper-sine": {"default": 0.02, "policy": fake[seed]}}

    monkeypatch.setattr(ship, "paper_rmse_of", check)
    meta = ship.ship(group, dest=tmp_path / "out2")
    assert meta["seed"] == 9 and meta["paper_check"]["passed"] == [3, 9]
    assert "among those that keep the paper's set-ups" in meta["selected"]
    fake.update({"3": 1.0, "9": 1.0})  # none keeps them: the best overall, and the record says so
    meta = ship.ship(group, dest=tmp_path / "out3")
    assert meta["seed"] == 7 and meta["paper_check"]["passed"] == [] and "no seed keeps" in meta["selected"]


def test_training_curve_and_run_record_label_validation_episodes(run):
    rec = json.loads((run["dir"] / "run.json").read_text())
    assert rec["eval_seeds"] == [200_000, 200_001]  # FAST: 2 episodes, fresh validation generators
    with np.load(run["dir"] / "evaluations.npz") as ev:
        assert ev["results"].shape[1] == 2


def test_shipped_metadata_matches_its_model():
    """The shipped policy's metadata (written by agents.ship) matches model.zip: timesteps, sizes (with the
    extended observation), hyper-parameters, env keywords and the recorded base gains."""
    from stable_baselines3 import PPO

    from agents.gain_tuning import N_EXTENDED, NOBS_BASE
    from agents.ppo import load_config, policy_record

    meta = json.loads((PRETRAINED / "metadata.json").read_text())
    model = PPO.load(str(PRETRAINED / "model.zip"), device="cpu")
    assert model.num_timesteps == meta["timesteps"]
    k = len(meta.get("gain_names") or policy_record(meta["env_kwargs"])["gain_names"])
    extra = N_EXTENDED if meta["env_kwargs"].get("observation") == "extended" else 0
    assert model.action_space.shape == (k,) and model.observation_space.shape == (NOBS_BASE + k + extra,)
    if "hyperparameters" in meta:
        _assert_meta_matches_model(meta, PRETRAINED / "model.zip")
    else:
        cfg = load_config()  # "agents/configs/ppo_gain_tuning.yml (identical to the file the run used)"
        assert meta["config"].startswith("agents/configs/ppo_gain_tuning.yml")
        assert dict(cfg.env_kwargs) == meta["env_kwargs"]
        for key, v in cfg.ppo.items():
            got = model.clip_range(1.0) if key == "clip_range" else getattr(model, key)
            assert got == v, key
