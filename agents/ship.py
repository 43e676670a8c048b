"""Copy a finished ``train.py`` run into ``agents/pretrained/`` as the shipped RL-SMC policy.

    python -m agents.ship runs/ppo_gain_tuning-seed0            # best model (by validation evaluation)
    python -m agents.ship runs/ppo_gain_tuning-seed0 --final    # the last model instead
    python -m agents.ship runs/ppo_gain_tuning                  # a --seeds run: the seed best on validation
                                                                # among those keeping the paper's set-ups

Writes ``model.zip``, ``vecnormalize.pkl``, ``training_curve.png`` and ``metadata.json`` atomically. Every key of
``metadata.json`` is written here (:data:`METADATA_KEYS`): the env id and keywords the policy was trained with, its
base controller and gain names, the training config and PPO hyper-parameters, the seed, the timesteps, how it was
selected (on validation episodes, :mod:`usv_gym.seeds`, and the paper-scenario check of every seed:
``paper_check``), the command, wall time and versions.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from usv_gym.cli import OneLineArgumentParser, one_line
from usv_gym.io import atomic_save, atomic_write_json
from usv_gym.seeds import HELD_OUT, TRAINING, VALIDATION

from .ppo import ConfigError, load_config, load_policy, policy_record
from .rl_smc import _check_policy_matches

PRETRAINED = Path(__file__).parent / "pretrained"


def paper_rmse_of(model_zip: Path) -> dict[str, dict[str, float]]:
    """Steady-window RMSE [m] of a policy (deterministic, as RL-SMC) and of the default AISMC-NDO on each of the
    paper's own scenarios (:data:`agents.tune_fixed.PAPER_CHECK`; deterministic, one episode each):
    ``{scenario: {"policy": m, "default": m}}``, ∞ for a lost episode."""
    from usv_gym.evaluation.registry import ControllerRegistry
    from usv_gym.evaluation.runner import run_scenario
    from usv_gym.metrics import rmse, steady_mask
    from usv_gym.scenarios import make_scenario

    from .tune_fixed import PAPER_CHECK

    registry = ControllerRegistry(model=str(model_zip))
    out = {}
    for name in PAPER_CHECK:
        sc = make_scenario(name)
        run = run_scenario(sc, ["aismc-ndo", "rl-smc"], [0], make=registry)
        m = steady_mask(run.t, sc.steady_from_s)
        e = [run.epos[m, run.row(ci, 0)] for ci in range(2)]
        out[name] = {
            key: float(rmse(x)) if np.all(np.isfinite(x)) and not run.terminated[run.row(ci, 0)] else float("inf")
            for ci, (key, x) in enumerate(zip(("default", "policy"), e))
        }
    return out


def paper_passes(check: dict[str, dict[str, float]], factor: float) -> bool:
    """The tuner's paper constraint for a policy: steady RMSE ≤ ``factor`` × the default gains' on every scenario."""
    return all(v["policy"] <= factor * v["default"] for v in check.values())


def choose_seed(group: Path, paper_factor: float | None = None) -> tuple[Path, dict[int, float], dict]:
    """The seed run of a ``train.py --seeds`` directory (``seed<k>/``) with the best mean validation return
    (``eval_mean_reward_best`` of its run.json, every seed on the same validation episodes) among the seeds whose
    best model keeps the paper's two set-ups (:func:`paper_passes` with the tuner's factor,
    :data:`agents.tune_fixed.PAPER_FACTOR`); if none does, the best overall, and the gate says so. Returns
    (run directory, scores, gate record)."""
    from .tune_fixed import PAPER_FACTOR

    factor = PAPER_FACTOR if paper_factor is None else paper_factor
    scores: dict[int, float] = {}
    for d in sorted(group.glob("seed*")):
        if d.name[4:].isdigit() and (d / "run.json").is_file():
            best = _read_run_json(d / "run.json").get("eval_mean_reward_best")
            if isinstance(best, (int, float)) and np.isfinite(best):
                scores[int(d.name[4:])] = float(best)
    if not scores:
        raise ConfigError(f"{group} is neither a finished train.py run (no run.json) nor holds seed<k>/ runs")
    checks = {k: paper_rmse_of(group / f"seed{k}" / "best_model.zip") for k in sorted(scores)}
    passed = [k for k in sorted(scores) if paper_passes(checks[k], factor)]
    k = max(passed or scores, key=scores.get)
    gate = {"factor": factor, "passed": passed, "rmse_m": {str(j): c for j, c in checks.items()}}
    return group / f"seed{k}", scores, gate


def ship(run_dir: Path, final: bool = False, dest: Path = PRETRAINED) -> dict:
    """Copy a run's best (or final) model into ``dest``; the model, its statistics and the run's records are
    checked first (:class:`ConfigError`, one line). ``run_dir`` may also be a ``--seeds`` directory: the seed
    with the best validation score is shipped. The model files are pickles: ship only runs you trust."""
    run_dir = Path(run_dir)
    seed_scores = gate = None
    if not (run_dir / "run.json").exists() and run_dir.is_dir():
        run_dir, seed_scores, gate = choose_seed(run_dir)
    meta_path = run_dir / "run.json"
    if not meta_path.exists():
        raise ConfigError(f"{run_dir} is not a finished train.py run (no run.json)")
    cfg = load_config(run_dir / "config.yml")
    run = _read_run_json(meta_path)
    _check_record(run, cfg, meta_path)
    model, stats = ("model.zip", "vecnormalize.pkl") if final else ("best_model.zip", "best_vecnormalize.pkl")
    for f in (model, stats):
        if not (run_dir / f).is_file():
            raise ConfigError(f"{run_dir / f} is missing or not a file")
    policy, _ = load_policy(run_dir / model, run_dir / stats)  # a truncated or foreign file is refused here
    _check_policy_matches(policy, cfg.env_kwargs, str(run_dir / "config.yml"))
    ev_steps, results = _read_evaluations(run_dir / "evaluations.npz")
    means = results.mean(axis=1)
    j = int(np.argmax(means)) if not final else len(means) - 1
    curve = run_dir / "training_curve.png"
    if curve.exists() and not curve.is_file():
        raise ConfigError(f"{curve} is not a file")
    try:
        dest.mkdir(parents=True, exist_ok=True)
        atomic_save(dest / "model.zip", lambda p: shutil.copyfile(run_dir / model, p))
        atomic_save(dest / "vecnormalize.pkl", lambda p: shutil.copyfile(run_dir / stats, p))
        if curve.is_file():
            atomic_save(dest / "training_curve.png", lambda p: shutil.copyfile(curve, p))
    except OSError as exc:
        if exc.filename and Path(exc.filename).parent == run_dir:  # the source failed, not --dest
            raise ConfigError(f"cannot read {exc.filename}: {exc.strerror or exc}") from None
        raise ConfigError(f"--dest {dest} is not writable: {exc.strerror or exc}") from None
    entry = cfg.to_zoo()[cfg.env_id]
    selected = "final model" if final else "best deterministic validation evaluation during training"
    if seed_scores is not None:
        among = "among those that keep the paper's set-ups" if gate["passed"] else "(no seed keeps the paper's set-ups)"
        selected += f"; seed {run.get('seed')} of {sorted(seed_scores)}, best mean validation return {among}"
    else:  # a single run: the check is recorded, nothing is chosen by it
        from .tune_fixed import PAPER_FACTOR

        check = paper_rmse_of(run_dir / model)
        gate = {"factor": PAPER_FACTOR, "passed": [run.get("seed")] if paper_passes(check, PAPER_FACTOR) else [],
                "rmse_m": {str(run.get("seed")): check}}  # fmt: skip
    meta = {
        "env_id": cfg.env_id,
        # recorded by train.py when the policy was trained (and checked against config.yml above)
        "env_kwargs": run["env_kwargs"],
        "base_controller": run["base_controller"],
        "gain_names": run["gain_names"],
        # the base gains θ0 the residual acts on, as values (base_gains "tuned" names a file that may be re-tuned
        # later; RL-SMC deploys these). None: the controller's defaults
        "base_gains": run["base_gains"] if "base_gains" in run else policy_record(run["env_kwargs"])["base_gains"],
        "config": entry,
        "hyperparameters": {
            k: v for k, v in entry.items() if k not in ("env_kwargs", "eval_env_kwargs", "n_timesteps")
        },
        "command": run.get("command", ""),
        "source_run": str(run_dir),
        "timesteps_trained": run["timesteps"],
        "timesteps": int(ev_steps[j]),
        "selected": selected,
        "seed_scores": {str(k): v for k, v in seed_scores.items()} if seed_scores else None,
        # steady RMSE on the paper's own scenarios (policy vs default gains) of every seed considered
        "paper_check": gate,
        "eval_mean_return": float(means[j]),
        "eval_episodes": int(results.shape[1]),
        "eval_seeds": [VALIDATION.start, VALIDATION.start + int(results.shape[1]) - 1],
        "wall_time_s": run.get("wall_time_s"),
        "seed": run.get("seed"),
        "cpu_count": run.get("cpu_count"),
        "versions": run.get("versions"),
        "seed_split": SEED_SPLIT,
    }
    try:
        atomic_write_json(dest / "metadata.json", meta, allow_nan=False)
    except OSError as exc:
        raise ConfigError(f"--dest {dest} is not writable: {exc.strerror or exc}") from None
    return meta


SEED_SPLIT = (
    f"usv_gym.seeds: training envs: generators seeded seed + i (i < n_envs, seeds {TRAINING.start}-"
    f"{TRAINING.stop - 1}) and continued (a resumed run restores their state from the checkpoint); in-training "
    f"evaluation and selection: validation episodes {VALIDATION.start}+ (fresh generators); held-out evaluation "
    f"(evaluate.py): fresh generators seeded {HELD_OUT.start}-{HELD_OUT.stop - 1}"
)
METADATA_KEYS = (
    "env_id",
    "env_kwargs",
    "base_controller",
    "gain_names",
    "base_gains",
    "config",
    "hyperparameters",
    "command",
    "source_run",
    "timesteps_trained",
    "timesteps",
    "selected",
    "seed_scores",
    "paper_check",
    "eval_mean_return",
    "eval_episodes",
    "eval_seeds",
    "wall_time_s",
    "seed",
    "cpu_count",
    "versions",
    "seed_split",
)

# run.json fields ship reads, and the types they must have
_RUN_TYPES = {
    "timesteps": (int,),
    "command": (str,),
    "wall_time_s": (int, float, type(None)),
    "seed": (int, type(None)),
    "cpu_count": (int, type(None)),
    "versions": (dict, type(None)),
    "env_kwargs": (dict,),
    "base_controller": (str,),
    "gain_names": (list,),
}


def _read_run_json(path: Path) -> dict:
    def no_constants(name):
        raise ValueError(f"non-standard JSON constant {name}")

    try:
        run = json.loads(path.read_text(encoding="utf-8"), parse_constant=no_constants)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path} is corrupt: {one_line(exc)}") from None
    if not isinstance(run, dict):
        raise ConfigError(f"{path} is corrupt: not a JSON object")
    for key in ("timesteps", "env_kwargs", "base_controller", "gain_names"):
        if key not in run:
            raise ConfigError(
                f"{path} has no {key!r} (a run from before train.py recorded what the policy was trained on); "
                "retrain it to ship it"
            )
    for key, types in _RUN_TYPES.items():
        v = run.get(key)
        if (key in run or None not in types) and (not isinstance(v, types) or isinstance(v, bool)):
            raise ConfigError(f"{path}: {key} must be {' or '.join(t.__name__ for t in types)}, got {v!r}")
    if run["timesteps"] < 0 or not all(isinstance(g, str) for g in run["gain_names"]):
        raise ConfigError(f"{path}: timesteps must be >= 0 and gain_names a list of names")
    if isinstance(run.get("wall_time_s"), float) and not np.isfinite(run["wall_time_s"]):
        raise ConfigError(f"{path}: wall_time_s must be finite")
    return run


def _check_record(run: dict, cfg, where: Path) -> None:
    """run.json's record of what the policy was trained on must be config.yml's (an edited config.yml would
    ship the policy with the wrong base controller or gain names)."""
    now = policy_record(cfg.env_kwargs)
    for key in ("base_controller", "gain_names", "env_kwargs"):
        if run[key] != now[key]:
            raise ConfigError(
                f"{where.parent / 'config.yml'}: {key} is {now[key]!r} but the policy was trained with "
                f"{run[key]!r} (run.json); restore config.yml"
            )


def _read_evaluations(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """evaluations.npz: 1-D non-decreasing integer timesteps (>= 0) and a finite 2-D results array, one row per
    timestep."""
    try:
        with np.load(path, allow_pickle=False) as ev:
            steps, results = np.asarray(ev["timesteps"]), np.asarray(ev["results"])
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ConfigError(f"{path} is missing or corrupt: {one_line(exc)}") from None
    bad = None
    if steps.ndim != 1 or not np.issubdtype(steps.dtype, np.integer):
        bad = f"timesteps must be a 1-D integer array, got {steps.dtype} of shape {steps.shape}"
    elif np.any(steps < 0) or np.any(np.diff(steps) < 0):
        bad = "timesteps must be >= 0 and non-decreasing"
    elif results.ndim != 2 or not np.issubdtype(results.dtype, np.number) or results.shape[1] < 1:
        bad = f"results must be a 2-D numeric array, got shape {results.shape}"
    elif not len(results) or len(steps) != len(results):
        bad = f"{len(steps)} timesteps for {len(results)} result rows (at least one needed)"
    elif not np.all(np.isfinite(results)):
        bad = "results must be finite"
    if bad:
        raise ConfigError(f"{path} is corrupt: {bad}")
    return steps, results.astype(float)


def main(argv=None) -> int:
    p = OneLineArgumentParser(
        prog="ship",
        description="Ship a train.py run as agents/pretrained/ (the default RL-SMC policy). The model is loaded and "
        "checked first; model.zip and vecnormalize.pkl are pickles, so ship only runs you trust. Errors are one line, "
        "exit status 2.",
    )
    p.add_argument(
        "run_dir", type=Path, help="the run directory written by train.py, or a --seeds directory (best seed shipped)"
    )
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
