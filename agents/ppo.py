"""Building, training, checkpointing and resuming the SB3 PPO gain tuner.

Configuration files are RL Zoo hyperparameter files (``agents/configs/*.yml``): a mapping from env id
to ``n_envs``, ``n_timesteps``, ``policy``, ``normalize``, ``policy_kwargs`` (a ``dict(...)`` string
as in RL Zoo) and PPO's keyword arguments; this project adds ``env_kwargs`` and
``eval_env_kwargs`` (keywords for ``gymnasium.make_vec``).

Everything a run writes goes to ``runs/<name>/`` atomically (temporary file, fsync, rename), so a
run killed at any point can be resumed from its last checkpoint:

    model.zip  best_model.zip  vecnormalize.pkl  best_vecnormalize.pkl  config.yml
    evaluations.npz  monitor.csv  training_curve.png  checkpoints/  checkpoints/latest.json
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from usv_gym.io import atomic_save, atomic_write, atomic_write_json, atomic_write_text

__all__ = ["TrainConfig", "load_config", "train", "latest_checkpoint", "load_policy", "ConfigError", "EVAL_SEED_OFFSET"]

DEFAULT_CONFIG = Path(__file__).parent / "configs" / "ppo_gain_tuning.yml"
EVAL_SEED_OFFSET = 1_000_000  # EvalCallback episodes: seed + this (training uses seed + i, i < n_envs)
_ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "policy_kwargs", "env_kwargs", "eval_env_kwargs"}


class ConfigError(ValueError):
    """A configuration file or value is invalid (the message names the key and what is allowed)."""


def _ppo_params() -> set[str]:
    from stable_baselines3 import PPO

    return set(inspect.signature(PPO.__init__).parameters) - {
        "self",
        "policy",
        "env",
        "policy_kwargs",
        "_init_setup_model",
    }


def _parse_policy_kwargs(value: Any) -> dict:
    """RL Zoo writes ``policy_kwargs`` as a string such as ``"dict(net_arch=[64, 64], log_std_init=-1)"``."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    if not isinstance(value, str):
        raise ConfigError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {value!r}")
    import torch.nn as nn

    tree = ast.parse(value, mode="eval")
    allowed_names = {"dict", "nn", "True", "False", "None"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id not in allowed_names:
            raise ConfigError(
                f"policy_kwargs may use only dict(...), lists, numbers and nn.<Activation>; found {node.id!r}"
            )
        if isinstance(node, ast.Attribute) and not (isinstance(node.value, ast.Name) and node.value.id == "nn"):
            raise ConfigError(f"policy_kwargs: only attributes of nn are allowed, got {ast.unparse(node)!r}")
    result = eval(compile(tree, "<policy_kwargs>", "eval"), {"__builtins__": {}}, {"dict": dict, "nn": nn})
    if not isinstance(result, dict):
        raise ConfigError(f"policy_kwargs must evaluate to a dict, got {type(result).__name__}")
    return result


def _parse_normalize(value: Any) -> dict | None:
    if value in (None, False):
        return None
    if value is True:
        return {}
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise ConfigError(f"normalize must be true/false or a dict literal string, got {value!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"normalize must be true/false or a dict, got {value!r}")
    return dict(value)


@dataclass
class TrainConfig:
    """A resolved training configuration."""

    env_id: str
    n_envs: int = 8
    n_timesteps: int = 100_000
    policy: str = "MlpPolicy"
    normalize: dict | None = field(default_factory=dict)
    policy_kwargs: str | dict | None = None
    ppo: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    eval_env_kwargs: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.n_envs, int) or isinstance(self.n_envs, bool) or self.n_envs < 1:
            raise ConfigError(f"n_envs must be an integer >= 1, got {self.n_envs!r}")
        if (
            not isinstance(self.n_timesteps, (int, float))
            or not math.isfinite(self.n_timesteps)
            or self.n_timesteps < 1
        ):
            raise ConfigError(f"n_timesteps must be a number >= 1, got {self.n_timesteps!r}")
        self.n_timesteps = int(self.n_timesteps)
        valid = _ppo_params()
        unknown = sorted(set(self.ppo) - valid)
        if unknown:
            raise ConfigError(f"unknown PPO hyperparameter(s) {unknown}; valid: {sorted(valid | _ZOO_KEYS)}")
        for key in ("env_kwargs", "eval_env_kwargs"):
            if not isinstance(getattr(self, key), dict):
                raise ConfigError(f"{key} must be a mapping, got {getattr(self, key)!r}")
        _parse_policy_kwargs(self.policy_kwargs)  # validate early

    def to_zoo(self) -> dict:
        entry = {
            "n_envs": self.n_envs,
            "n_timesteps": self.n_timesteps,
            "policy": self.policy,
            "normalize": repr(self.normalize) if self.normalize is not None else False,
        }
        if self.policy_kwargs is not None:
            entry["policy_kwargs"] = (
                self.policy_kwargs if isinstance(self.policy_kwargs, str) else repr(self.policy_kwargs)
            )
        entry.update(self.ppo)
        entry["env_kwargs"] = self.env_kwargs
        entry["eval_env_kwargs"] = self.eval_env_kwargs
        return {self.env_id: entry}


def load_config(path: str | os.PathLike | None = None, env_id: str | None = None) -> TrainConfig:
    """Read an RL Zoo-style YAML file; ``env_id`` picks the entry when the file has several."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"config file {path} must map an env id to hyperparameters (RL Zoo format)")
    if env_id is None:
        if len(data) != 1:
            raise ConfigError(f"config file {path} has several entries {sorted(data)}; choose one with --env")
        env_id = next(iter(data))
    if env_id not in data:
        raise ConfigError(f"config file {path} has no entry {env_id!r}; entries: {sorted(data)}")
    entry = dict(data[env_id] or {})
    kw = {k: entry.pop(k) for k in list(entry) if k in _ZOO_KEYS}
    if "normalize" in kw:
        kw["normalize"] = _parse_normalize(kw["normalize"])
    for k in ("env_kwargs", "eval_env_kwargs"):
        if kw.get(k) is None:
            kw.pop(k, None)
    return TrainConfig(env_id=env_id, ppo=entry, **kw)


# ------------------------------------------------------------------------------------------- callbacks


def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    class AtomicCheckpoint(BaseCallback):
        """Every ``save_freq`` vector steps: model + VecNormalize statistics, then ``latest.json`` (written last)."""

        def __init__(self, run_dir: Path, save_freq: int, keep: int = 3):
            super().__init__()
            self.dir = run_dir / "checkpoints"
            self.save_freq = max(1, int(save_freq))
            self.keep = keep

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                self.save()
            return True

        def save(self) -> Path:
            n = self.model.num_timesteps
            model_path = self.dir / f"model_{n}_steps.zip"
            atomic_save(model_path, self.model.save)
            venv = self.model.get_vec_normalize_env()
            stats_path = None
            if venv is not None:
                stats_path = self.dir / f"vecnormalize_{n}_steps.pkl"
                atomic_save(stats_path, venv.save)
            atomic_write_json(
                self.dir / "latest.json",
                {"timesteps": n, "model": model_path.name, "vecnormalize": stats_path.name if stats_path else None},
            )
            old = sorted(self.dir.glob("model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))[: -self.keep]
            for p in old:
                p.unlink(missing_ok=True)
                (self.dir / p.name.replace("model_", "vecnormalize_").replace(".zip", ".pkl")).unlink(missing_ok=True)
            return model_path

    class AtomicEval(BaseCallback):
        """Deterministic evaluation every ``eval_freq`` vector steps; best model and history saved atomically."""

        def __init__(self, eval_env, run_dir: Path, eval_freq: int, n_eval_episodes: int):
            super().__init__()
            self.eval_env = eval_env
            self.run_dir = run_dir
            self.eval_freq = max(1, int(eval_freq))
            self.n_eval_episodes = n_eval_episodes
            self.timesteps: list[int] = []
            self.results: list[list[float]] = []
            self.lengths: list[list[int]] = []
            self.best = -np.inf
            path = run_dir / "evaluations.npz"
            if path.exists():  # resuming: keep the history
                d = np.load(path)
                self.timesteps, self.results, self.lengths = (
                    d["timesteps"].tolist(),
                    d["results"].tolist(),
                    d["ep_lengths"].tolist(),
                )
                self.best = float(np.max(np.mean(d["results"], axis=1))) if len(self.results) else -np.inf

        def _on_step(self) -> bool:
            if self.n_calls % self.eval_freq == 0:
                self.evaluate()
            return True

        def evaluate(self) -> float:
            if self.model.get_vec_normalize_env() is not None:
                sync_envs_normalization(self.training_env, self.eval_env)
            self.eval_env.seed(self._eval_seed)
            rewards, lengths = evaluate_policy(
                self.model,
                self.eval_env,
                n_eval_episodes=self.n_eval_episodes,
                deterministic=True,
                return_episode_rewards=True,
                warn=False,
            )
            self.timesteps.append(int(self.model.num_timesteps))
            self.results.append([float(r) for r in rewards])
            self.lengths.append([int(n) for n in lengths])
            with atomic_write(self.run_dir / "evaluations.npz", "wb") as f:
                np.savez(
                    f,
                    timesteps=np.array(self.timesteps),
                    results=np.array(self.results),
                    ep_lengths=np.array(self.lengths),
                )
            mean = float(np.mean(rewards))
            self.logger.record("eval/mean_reward", mean)
            if mean > self.best:
                self.best = mean
                atomic_save(self.run_dir / "best_model.zip", self.model.save)
                venv = self.model.get_vec_normalize_env()
                if venv is not None:
                    atomic_save(self.run_dir / "best_vecnormalize.pkl", venv.save)
            return mean

        _eval_seed = 0

    return AtomicCheckpoint, AtomicEval


# ------------------------------------------------------------------------------------------- training


def latest_checkpoint(run_dir: str | os.PathLike) -> dict | None:
    """The last complete checkpoint of a run (``checkpoints/latest.json``), or None."""
    p = Path(run_dir) / "checkpoints" / "latest.json"
    if not p.exists():
        return None
    try:
        info = json.loads(p.read_text())
    except json.JSONDecodeError:
        return None
    model = Path(run_dir) / "checkpoints" / info["model"]
    if not model.exists():
        return None
    info["model"] = model
    info["vecnormalize"] = Path(run_dir) / "checkpoints" / info["vecnormalize"] if info.get("vecnormalize") else None
    return info


def _make_envs(cfg: TrainConfig, n_envs: int, seed: int, run_dir: Path, n_eval_envs: int):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from usv_gym.sb3 import make_sb3_vec_env

    train_env = VecMonitor(
        make_sb3_vec_env(cfg.env_id, n_envs=n_envs, seed=seed, **cfg.env_kwargs), filename=str(run_dir / "monitor.csv")
    )
    eval_kwargs = {**cfg.env_kwargs, **cfg.eval_env_kwargs}
    eval_env = VecMonitor(make_sb3_vec_env(cfg.env_id, n_envs=n_eval_envs, seed=seed + EVAL_SEED_OFFSET, **eval_kwargs))
    if cfg.normalize is not None:
        gamma = cfg.ppo.get("gamma", 0.99)
        norm = {"gamma": gamma, **cfg.normalize}
        train_env = VecNormalize(train_env, **norm)
        eval_env = VecNormalize(
            eval_env, training=False, norm_reward=False, **{k: v for k, v in norm.items() if k not in ("norm_reward",)}
        )
    return train_env, eval_env


def train(
    cfg: TrainConfig,
    run_dir: str | os.PathLike,
    *,
    total_timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    resume: bool = False,
    tensorboard: str | None = None,
    eval_freq: int = 20_000,
    n_eval_episodes: int = 8,
    checkpoint_freq: int = 20_000,
    torch_threads: int = 1,
    progress_bar: bool = True,
    command: str = "",
    verbose: int = 0,
) -> dict:
    """Train (or resume) PPO on ``cfg`` and write the run directory. Returns the run's metadata.

    ``eval_freq`` and ``checkpoint_freq`` are in total environment steps (over all envs).
    On KeyboardInterrupt (SIGINT) a checkpoint is written before re-raising.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(int(torch_threads))
    run_dir = Path(run_dir)
    total = int(total_timesteps or cfg.n_timesteps)
    n_envs = int(n_envs or cfg.n_envs)
    if total < 1:
        raise ConfigError(f"total_timesteps must be >= 1, got {total}")
    ckpt = latest_checkpoint(run_dir) if resume else None
    if resume and ckpt is None:
        raise ConfigError(f"--resume: no checkpoint found in {run_dir / 'checkpoints'}")
    run_dir.mkdir(parents=True, exist_ok=True)
    meta_path = run_dir / "run.json"
    meta = json.loads(meta_path.read_text()) if (resume and meta_path.exists()) else {}
    cfg.n_envs, cfg.n_timesteps = n_envs, total
    if resume and "seed" in meta:
        seed = int(meta["seed"])  # the run keeps its own seed (evaluation episodes stay the same)
    resolved = cfg.to_zoo()
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(resolved, sort_keys=False))

    n_eval_envs = max(1, min(4, n_eval_episodes))
    train_env, eval_env = _make_envs(cfg, n_envs, seed, run_dir, n_eval_envs)
    if ckpt is not None:
        if ckpt.get("vecnormalize") is not None and isinstance(train_env, VecNormalize):
            stats = VecNormalize.load(str(ckpt["vecnormalize"]), train_env.venv)
            stats.training = True
            train_env = stats
        model = PPO.load(str(ckpt["model"]), env=train_env, device="cpu", tensorboard_log=tensorboard)
    else:
        model = PPO(
            cfg.policy,
            train_env,
            seed=seed,
            device="cpu",
            tensorboard_log=tensorboard,
            verbose=verbose,
            policy_kwargs=_parse_policy_kwargs(cfg.policy_kwargs),
            **cfg.ppo,
        )
    Checkpoint, Eval = _callbacks()
    checkpoint = Checkpoint(run_dir, max(1, checkpoint_freq // n_envs))
    evaluator = Eval(eval_env, run_dir, max(1, eval_freq // n_envs), n_eval_episodes)
    evaluator._eval_seed = seed + EVAL_SEED_OFFSET
    remaining = total - model.num_timesteps
    t0 = time.time()
    wall_before = float(meta.get("wall_time_s", 0.0))
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=[checkpoint, evaluator],
                progress_bar=progress_bar,
                reset_num_timesteps=ckpt is None,
                tb_log_name=run_dir.name,
            )
    except KeyboardInterrupt:
        checkpoint.save()
        _write_meta(
            meta_path, meta, model, cfg, seed, command, wall_before + time.time() - t0, evaluator, interrupted=True
        )
        raise
    if not evaluator.timesteps or evaluator.timesteps[-1] != model.num_timesteps:
        evaluator.evaluate()
    checkpoint.save()
    atomic_save(run_dir / "model.zip", model.save)
    if isinstance(model.get_vec_normalize_env(), VecNormalize):
        atomic_save(run_dir / "vecnormalize.pkl", model.get_vec_normalize_env().save)
    meta = _write_meta(meta_path, meta, model, cfg, seed, command, wall_before + time.time() - t0, evaluator)
    plot_training_curve(run_dir)
    train_env.close()
    eval_env.close()
    return meta


def _write_meta(path, meta, model, cfg, seed, command, wall, evaluator, interrupted=False) -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    results = np.array(evaluator.results) if evaluator.results else np.zeros((0, 1))
    meta = {
        **meta,
        "env_id": cfg.env_id,
        "command": command,
        "seed": seed,
        "timesteps": int(model.num_timesteps),
        "target_timesteps": cfg.n_timesteps,
        "n_envs": cfg.n_envs,
        "wall_time_s": round(wall, 1),
        "interrupted": interrupted,
        "eval_mean_reward_last": float(results[-1].mean()) if len(results) else None,
        "eval_mean_reward_best": float(results.mean(axis=1).max()) if len(results) else None,
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "gymnasium": gymnasium.__version__,
            "numpy": np.__version__,
        },
        "cpu_count": os.cpu_count(),
    }
    atomic_write_json(path, meta)
    return meta


def plot_training_curve(run_dir: str | os.PathLike) -> Path:
    """``training_curve.png``: episode returns during training (monitor) and deterministic evaluations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    mon = run_dir / "monitor.csv"
    if mon.exists():
        try:
            data = np.genfromtxt(mon, delimiter=",", skip_header=2, usecols=(0, 1))
            data = np.atleast_2d(data)
            if data.size:
                steps = np.cumsum(data[:, 1])
                ax.plot(steps, data[:, 0], ".", ms=2, alpha=0.3, color="tab:blue", label="training episodes")
                if len(data) >= 20:
                    w = max(5, len(data) // 50)
                    smooth = np.convolve(data[:, 0], np.ones(w) / w, mode="valid")
                    ax.plot(steps[w - 1 :], smooth, color="tab:blue", lw=1.5, label=f"training (mean of {w})")
        except ValueError:
            pass
    ev = run_dir / "evaluations.npz"
    if ev.exists():
        d = np.load(ev)
        if len(d["timesteps"]):
            m, s = d["results"].mean(axis=1), d["results"].std(axis=1)
            ax.errorbar(
                d["timesteps"],
                m,
                yerr=s,
                color="tab:red",
                marker="o",
                ms=3,
                capsize=2,
                label="evaluation (deterministic, held-out seeds)",
            )
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(f"PPO training: {run_dir.name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = run_dir / "training_curve.png"
    atomic_save(out, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out


def load_policy(model_path: str | os.PathLike, vecnormalize_path: str | os.PathLike | None = None):
    """Load a saved PPO model (and its observation normalisation) for inference.

    Returns ``(model, normalize)`` where ``normalize(obs)`` applies the saved statistics (identity if none).
    Raises ConfigError with a one-line reason for a missing or corrupt file.
    """
    import pickle
    import zipfile

    from stable_baselines3 import PPO

    model_path = Path(model_path)
    if not model_path.exists():
        raise ConfigError(f"model file not found: {model_path}")
    try:
        model = PPO.load(str(model_path), device="cpu")
    except (zipfile.BadZipFile, KeyError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
        raise ConfigError(f"model file {model_path} is not a loadable SB3 PPO model: {type(exc).__name__}") from None
    if vecnormalize_path is None:
        return model, lambda obs: obs
    vecnormalize_path = Path(vecnormalize_path)
    if not vecnormalize_path.exists():
        raise ConfigError(f"normalisation statistics not found: {vecnormalize_path}")
    try:
        with open(vecnormalize_path, "rb") as f:
            vn = pickle.load(f)
    except (pickle.UnpicklingError, EOFError, AttributeError, ValueError) as exc:
        raise ConfigError(f"statistics file {vecnormalize_path} is corrupt: {type(exc).__name__}") from None
    mean, var, eps, clip = vn.obs_rms.mean, vn.obs_rms.var, vn.epsilon, vn.clip_obs

    def normalize(obs):
        return np.clip((obs - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)

    return model, normalize
