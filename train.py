#!/usr/bin/env python
"""Train the RL-SMC gain tuner (SB3 PPO on ``USVGainTuning-v0``), or resume a run.

python train.py                                   # default config, seed 0 → runs/ppo_gain_tuning-seed0/
python train.py --total-timesteps 50000 --name quick
python train.py --resume runs/quick --total-timesteps 100000
python train.py --name quick --overwrite            # delete runs/quick/ and start again
python train.py --seeds 0,1,2 --backend processes   # one task per seed → runs/ppo_gain_tuning-seed{0,1,2}/
python train.py --seeds 0-7 --backend dask --scheduler tcp://head:8786
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from anywhere, before the package is (re)installed
    sys.path.insert(0, str(ROOT))

from usv_gym.cli import OneLineArgumentParser, one_line  # noqa: E402
from usv_gym.parallel import BACKENDS, BackendError, run_tasks  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="train.py",
        description="Train PPO to tune the gains of the AISMC-NDO controller (RL-SMC). Writes runs/<name>/ with "
        "model.zip, best_model.zip, vecnormalize.pkl, config.yml, evaluations.npz, training_curve.png and "
        "checkpoints/ (atomically, so an interrupted run can be resumed). Bad flags, a missing or corrupt config, "
        "checkpoint or model, an existing run directory, an unsafe --name or an unwritable --out exit with status 2 "
        "and a one-line message. model.zip and vecnormalize.pkl are pickles: resume only runs you trust.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="RL Zoo-style YAML hyperparameter file (default: agents/configs/ppo_gain_tuning.yml; with "
        "--resume: the run's own config.yml); every value is checked (policy_kwargs is parsed, never executed)",
    )
    p.add_argument("--env", default=None, help="which entry (env id) of the config file to use, if it has several")
    p.add_argument(
        "--total-timesteps",
        type=int,
        default=None,
        help="total environment steps of the run (with --resume: the new total, counted from 0); PPO learns in "
        "whole rollouts of n_steps × n_envs steps, so a total that is not a multiple is rounded up (a note says so)",
    )
    p.add_argument("--n-envs", type=int, default=None, help="parallel environments in the native vector env")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO and of the training envs (sub-env i: seed + i)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="directory that holds the run directories")
    p.add_argument(
        "--name",
        default=None,
        help="run directory name under --out, a single directory name (letters, digits, '.', '_', '-', '+', '='; "
        "no '/'; default: <config stem>-seed<seed>)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="if the run directory already holds a run, delete train.py's files there and start again (without "
        "it, an existing run directory is refused: continue it with --resume or choose a new --name)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its last checkpoint (timesteps, normalisation, evaluation history "
        "and monitor.csv kept). Checkpoints are pickles (SB3's model.zip, VecNormalize's .pkl): loading one "
        "runs any code it contains, so resume only run directories you trust",
    )
    p.add_argument("--tensorboard", type=Path, default=None, metavar="DIR", help="also log to TensorBoard in DIR")
    p.add_argument(
        "--eval-freq",
        type=int,
        default=20_000,
        help="evaluate every this many environment steps (deterministic, held-out-style seeds)",
    )
    p.add_argument("--eval-episodes", type=int, default=8, help="episodes per evaluation")
    p.add_argument("--checkpoint-freq", type=int, default=20_000, help="checkpoint every this many environment steps")
    p.add_argument("--torch-threads", type=int, default=1, help="torch CPU threads (1 is fastest for small MLPs)")
    p.add_argument("--no-progress", action="store_true", help="disable the progress bar")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    p.add_argument(
        "--seeds",
        default=None,
        help="train several seeds as separate tasks ('0,1,2' or '0-7'); each writes its own "
        "<out>/<name or config stem>-seed<k>/ (replaces --seed; not with --resume)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="serial",
        help="where the --seeds tasks run: this process, local worker processes, or a Dask cluster "
        "(pip install 'usv-gym[distributed]'); a failed task is retried",
    )
    p.add_argument("--workers", type=int, default=None, help="worker processes (processes backend or LocalCluster)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="with --backend dask: an existing scheduler 'tcp://host:8786' or a scheduler file (*.json); "
        "default: a LocalCluster",
    )
    return p


def train_task(task: dict) -> dict:
    """One seed of a ``--seeds`` run (the unit of work of every backend); returns the run's metadata."""
    from agents.ppo import load_config, train

    cfg = load_config(task["config"], task["env"])
    return train(cfg, Path(task["run_dir"]), **task["train_kwargs"])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from agents.ppo import (
        ConfigError,
        check_envs,
        check_resume,
        check_run_name,
        check_tensorboard,
        load_config,
        train,
    )

    run_dir = None
    try:
        for name in (
            "total_timesteps",
            "n_envs",
            "eval_freq",
            "eval_episodes",
            "checkpoint_freq",
            "torch_threads",
            "workers",
        ):
            v = getattr(args, name)
            if v is not None and v < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
        if args.name is not None:
            check_run_name(args.name)
        check_tensorboard(args.tensorboard)
        if args.resume is not None:
            if args.overwrite:
                raise ConfigError("--overwrite cannot be combined with --resume")
            run_dir = args.resume
            if not run_dir.is_dir():
                raise ConfigError(f"--resume: {run_dir} is not a run directory")
            config = args.config or run_dir / "config.yml"
            if not config.exists():  # e.g. an empty directory: say what is missing for a resume
                check_resume(run_dir)
        else:
            config = args.config
            run_dir = args.out / (args.name or _default_name(config, args.seed, ConfigError))
        cfg = load_config(config, args.env)
        check_envs(cfg)
        if args.resume is not None:
            check_resume(run_dir)
        command = "python train.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
        if args.seeds is not None or args.backend != "serial":
            return _train_seeds(args, config, command.strip(), ConfigError)
        meta = train(
            cfg,
            run_dir,
            total_timesteps=args.total_timesteps,
            n_envs=args.n_envs,
            seed=args.seed,
            resume=args.resume is not None,
            overwrite=args.overwrite,
            tensorboard=str(args.tensorboard) if args.tensorboard else None,
            eval_freq=args.eval_freq,
            n_eval_episodes=args.eval_episodes,
            checkpoint_freq=args.checkpoint_freq,
            torch_threads=args.torch_threads,
            progress_bar=not args.no_progress,
            command=command.strip(),
            verbose=args.verbose,
            notify=lambda msg: print(f"train.py: note: {one_line(msg)}", file=sys.stderr, flush=True),
        )
    except ConfigError as exc:
        print(f"train.py: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up or --out became read-only mid-run
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"train.py: error: cannot write {where}{one_line(exc.strerror or exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"train.py: interrupted; checkpoint written, resume with: python train.py --resume {run_dir}",
            file=sys.stderr,
        )
        return 130
    print(
        f"run written to {run_dir}: {meta['timesteps']} timesteps in {meta['wall_time_s']} s, "
        f"best evaluation return {meta['eval_mean_reward_best']}"
    )
    return 0


def _default_name(config, seed: int, ConfigError) -> str:
    """<config stem>-seed<seed>, checked like --name (a config '.x.yml' would otherwise make a hidden directory)."""
    from agents.ppo import check_run_name

    name = f"{config.stem if config else 'ppo_gain_tuning'}-seed{seed}"
    try:
        return check_run_name(name)
    except ConfigError:
        raise ConfigError(
            f"the default run name {name!r} (from the --config file name) is not a safe directory name; pass --name"
        ) from None


def _parse_seed_list(text: str, ConfigError) -> list[int]:
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                seeds.extend(range(int(a), int(b) + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ConfigError(f"--seeds must be integers like '0,1,2' or '0-7', got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds must list non-negative integers, got {text!r}")
    return list(dict.fromkeys(seeds))


def _train_seeds(args, config, command: str, ConfigError) -> int:
    """``--seeds``: one training per seed on the chosen backend, collected as they finish."""
    if args.resume is not None:
        raise ConfigError("--seeds cannot be combined with --resume; resume each run directory on its own")
    seeds = _parse_seed_list(args.seeds, ConfigError) if args.seeds is not None else [args.seed]
    from agents.ppo import check_run_name, prepare_run_dir

    if args.name:
        run_dirs = [args.out / check_run_name(f"{args.name}-seed{k}") for k in seeds]
    else:
        run_dirs = [args.out / _default_name(config, k, ConfigError) for k in seeds]
    for d in run_dirs:  # refuse (or, with --overwrite, clear) every run directory before any task starts
        prepare_run_dir(d, overwrite=args.overwrite)
    kw = dict(
        total_timesteps=args.total_timesteps,
        n_envs=args.n_envs,
        resume=False,
        overwrite=True,  # checked above; a retried task starts its directory again
        tensorboard=str(args.tensorboard) if args.tensorboard else None,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        torch_threads=args.torch_threads,
        progress_bar=False,
        command=command,
        verbose=args.verbose,
    )
    tasks = [
        {
            "config": str(config) if config else None,
            "env": args.env,
            "run_dir": str(d),
            "train_kwargs": {**kw, "seed": k},
        }
        for k, d in zip(seeds, run_dirs, strict=True)
    ]
    import train as this  # importable by name, so worker processes and Dask can unpickle the task function

    def arrived(i, meta):
        print(
            f"seed {seeds[i]}: {tasks[i]['run_dir']}: {meta['timesteps']} timesteps in {meta['wall_time_s']} s, "
            f"best evaluation return {meta['eval_mean_reward_best']}",
            flush=True,
        )

    try:
        run_tasks(this.train_task, tasks, args.backend, args.workers, args.scheduler, on_result=arrived)
    except BackendError as exc:
        raise ConfigError(str(exc)) from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
