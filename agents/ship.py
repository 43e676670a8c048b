"""Copy a finished ``train.py`` run into ``agents/pretrained/`` as the shipped RL-SMC policy.

    python -m agents.ship runs/ppo_gain_tuning-seed0            # best model (by held-out-style evaluation)
    python -m agents.ship runs/ppo_gain_tuning-seed0 --final    # the last model instead

Writes ``model.zip``, ``vecnormalize.pkl``, ``training_curve.png`` and ``metadata.json`` (command, timesteps, wall time,
evaluation score, the env keywords the policy was trained with) atomically.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from usv_gym.cli import OneLineArgumentParser, one_line
from usv_gym.io import atomic_save, atomic_write_json

from .ppo import ConfigError, load_config, load_policy
from .rl_smc import _check_policy_matches

PRETRAINED = Path(__file__).parent / "pretrained"


def ship(run_dir: Path, final: bool = False, dest: Path = PRETRAINED) -> dict:
    """Copy a run's best (or final) model into ``dest``; the model, its statistics and the run's records are
    checked first (:class:`ConfigError`, one line). The model files are pickles: ship only runs you trust."""
    run_dir = Path(run_dir)
    meta_path = run_dir / "run.json"
    if not meta_path.exists():
        raise ConfigError(f"{run_dir} is not a finished train.py run (no run.json)")
    try:
        run = json.loads(meta_path.read_text(encoding="utf-8"))
        run["timesteps"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{meta_path} is corrupt: {type(exc).__name__}") from None
    cfg = load_config(run_dir / "config.yml")
    model, stats = ("model.zip", "vecnormalize.pkl") if final else ("best_model.zip", "best_vecnormalize.pkl")
    for f in (model, stats):
        if not (run_dir / f).exists():
            raise ConfigError(f"{run_dir / f} is missing")
    policy, _ = load_policy(run_dir / model, run_dir / stats)  # a truncated or foreign file is refused here
    _check_policy_matches(policy, cfg.env_kwargs, str(run_dir / "config.yml"))
    try:
        with np.load(run_dir / "evaluations.npz") as ev:
            ev_steps, results = np.asarray(ev["timesteps"]), np.asarray(ev["results"], dtype=float)
        if results.ndim != 2 or not len(results) or len(ev_steps) != len(results):
            raise ValueError("no evaluations")
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ConfigError(f"{run_dir / 'evaluations.npz'} is missing or corrupt: {one_line(exc)}") from None
    means = results.mean(axis=1)
    j = int(np.argmax(means)) if not final else len(means) - 1
    try:
        dest.mkdir(parents=True, exist_ok=True)
        atomic_save(dest / "model.zip", lambda p: shutil.copyfile(run_dir / model, p))
        atomic_save(dest / "vecnormalize.pkl", lambda p: shutil.copyfile(run_dir / stats, p))
        if (run_dir / "training_curve.png").exists():
            atomic_save(dest / "training_curve.png", lambda p: shutil.copyfile(run_dir / "training_curve.png", p))
    except OSError as exc:
        raise ConfigError(f"--dest {dest} is not writable: {exc.strerror or exc}") from None
    meta = {
        "env_id": cfg.env_id,
        "env_kwargs": cfg.env_kwargs,
        "command": run.get("command", ""),
        "timesteps_trained": run["timesteps"],
        "timesteps": int(ev_steps[j]),
        "selected": "final model" if final else "best deterministic evaluation during training",
        "eval_mean_return": float(means[j]),
        "eval_episodes": int(results.shape[1]),
        "wall_time_s": run.get("wall_time_s"),
        "seed": run.get("seed"),
        "cpu_count": run.get("cpu_count"),
        "versions": run.get("versions"),
        "seed_split": "training envs: generators seeded seed + i (i < n_envs) and continued; in-training "
        "evaluation: seed + 1000000 onwards; held-out evaluation (evaluate.py): fresh generators seeded 100000+",
    }
    try:
        atomic_write_json(dest / "metadata.json", meta)
    except OSError as exc:
        raise ConfigError(f"--dest {dest} is not writable: {exc.strerror or exc}") from None
    return meta


def main(argv=None) -> int:
    p = OneLineArgumentParser(
        prog="ship",
        description="Ship a train.py run as agents/pretrained/ (the default RL-SMC policy). The model is loaded and "
        "checked first; model.zip and vecnormalize.pkl are pickles, so ship only runs you trust. Errors are one line, "
        "exit status 2.",
    )
    p.add_argument("run_dir", type=Path, help="the run directory written by train.py")
    p.add_argument("--final", action="store_true", help="ship the last model instead of the best evaluated one")
    p.add_argument("--dest", type=Path, default=PRETRAINED, help="destination directory")
    args = p.parse_args(argv)
    try:
        meta = ship(args.run_dir, args.final, args.dest)
    except ConfigError as exc:
        print(f"ship: error: {one_line(exc)}", file=sys.stderr)
        return 2
    print(
        f"shipped {args.run_dir} ({meta['timesteps']} steps, eval return {meta['eval_mean_return']:.2f}) to {args.dest}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
