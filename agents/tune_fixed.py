"""AISMC-NDO (tuned): the best *fixed* gains over the RL gain set, found offline by CMA-ES.

This is the comparison a control engineer makes before trusting RL: the same gain set, the same stability
constraints (k/√C cap at its default, L·dt ≤ 0.5), the same objective (the episode return of
``USVGainTuning-v0`` with its default weights: −IAE/(L·T_a) tracking plus the precision, chattering, effort
and loss terms) and the same kind of episodes, but one constant gain vector for every episode, on the wide
gain box (``c="wide"``, :data:`agents.gain_tuning.WIDE_LOG_RANGE`: k ×1/32–32, φ2 and γρ1 ×1/256–256, the
others ×1/8–8) so the optimum is interior.
Each generation evaluates the whole population at once on the native batch (population × episodes
vessels) with common random numbers: every member sees the same tuner episodes (:data:`usv_gym.seeds.TUNER`).

    python -m agents.tune_fixed                      # → runs/tune_fixed/<name>/ (resumable)
    python -m agents.tune_fixed --resume             # continue that run from its last generation
    python -m agents.tune_fixed --install            # ... and install it as agents/pretrained/tuned_gains.json

Files of a run (all written atomically): ``checkpoint.pkl`` (the CMA-ES state and history after every
generation; a pickle, resume only your own runs), ``history.json`` (every candidate evaluated, with its mean
return and IAE: the headroom tool's candidate set) and ``tuned_gains.json`` (the result: gains, action,
interior check, tuned-vs-default on validation episodes with a paired bootstrap CI).
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding

from usv_gym import seeds as seedlib
from usv_gym.cli import OneLineArgumentParser, UsageError, one_line
from usv_gym.io import atomic_save, atomic_write_json

from .gain_tuning import CORE_KEYWORDS, GAIN_BOUNDS, GainTuningCore
from .tuned import TUNED_PATH, load_tuned

__all__ = [
    "episode_returns",
    "tune",
    "load_tuned",
    "paired_ratio",
    "interior_report",
    "TUNED_PATH",
    "DEFAULT_OUT",
    "DEFAULT_ENV",
    "PAPER_CHECK",
    "PAPER_FACTOR",
    "paper_steady_rmse",
    "paper_penalty",
]

DEFAULT_OUT = Path("runs") / "tune_fixed"
DEFAULT_ENV = {"scenario": "random", "base_controller": "aismc-ndo", "c": "wide"}
INTERIOR_MARGIN = 0.95  # |a| above this counts as "on the bound" of the box


def episode_returns(actions: np.ndarray, seeds, env_kwargs: dict | None = None, return_iae: bool = False):
    """Episode returns (and IAE [m·s]) of fixed multipliers: ``actions`` (m, k) in [-1, 1] → (m, len(seeds)).

    Member j's gains are θ0·exp(c·a_j) (after the constraints) from t = 0 on every episode; row j·e + i runs
    episode ``seeds[i]`` (a fresh generator), so every member sees the same episodes."""
    actions = np.atleast_2d(np.asarray(actions, dtype=float))
    m, e = actions.shape[0], len(seeds)
    core = GainTuningCore(m * e, **(env_kwargs or {}))
    rows_a = np.repeat(actions, e, axis=0)
    for i in range(m * e):
        core.reset_row(i, seeding.np_random(int(seeds[i % e]))[0])
    core.schedule.set_fixed(rows_a)
    total = np.zeros(m * e)
    alive = np.ones(m * e, dtype=bool)
    for _ in range(core.n_steps):
        core.step(rows_a)
        total += np.where(alive, core.reward, 0.0)
        alive &= core.code == 0
    out = total.reshape(m, e)
    return (out, core.iae.reshape(m, e)) if return_iae else out


def episode_metrics(actions, seeds, env_kwargs, batch: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """:func:`episode_returns` with IAE, in batches of at most ``batch`` rows (memory stays bounded)."""
    actions = np.atleast_2d(np.asarray(actions, dtype=float))
    per = max(1, batch // max(1, len(seeds)))
    parts = [episode_returns(actions[i : i + per], seeds, env_kwargs, True) for i in range(0, len(actions), per)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


PAPER_CHECK = ("paper-line", "paper-sine")  # the paper's own scenarios, which the tuned gains must still track
PAPER_FACTOR = 2.0  # default bound: steady RMSE on each ≤ this × the default gains' (0: no constraint)
PAPER_PENALTY = 100.0  # objective units (mean return ~ -100) per unit of log(RMSE / bound) above the bound


def paper_steady_rmse(actions, env_kwargs: dict | None = None) -> np.ndarray:
    """Steady-window RMSE [m] of fixed multipliers on each of :data:`PAPER_CHECK` → (m, 2).

    Each scenario is the paper's own (its vessel, path, initial state and sinusoidal disturbance; deterministic),
    with the gain box and base controller of ``env_kwargs`` (its scenario fields are the tuner scenario's and are
    not passed on). The error is sampled at the decisions (every ``action_period``) after ``steady_from``."""
    actions = np.atleast_2d(np.asarray(actions, dtype=float))
    kw = {k: v for k, v in (env_kwargs or {}).items() if k in CORE_KEYWORDS or k == "vessel"}
    kw.pop("scenario", None)
    m = actions.shape[0]
    out = np.empty((m, len(PAPER_CHECK)))
    for j, name in enumerate(PAPER_CHECK):
        core = GainTuningCore(m, scenario=name, **kw)
        for i in range(m):
            core.reset_row(i, seeding.np_random(0)[0])
        core.schedule.set_fixed(actions)
        t0, sq, cnt = core.scenario.steady_from_s, np.zeros(m), 0
        for step in range(core.n_steps):
            core.step(actions)
            if (step + 1) * core.action_period > t0:
                e = np.where(np.isfinite(core.sim.epos), core.sim.epos, 1e6)  # a lost row counts as far off
                sq += e * e
                cnt += 1
        out[:, j] = np.sqrt(sq / max(cnt, 1))
    return out


def paper_penalty(rmse: np.ndarray, rmse_default: np.ndarray, factor: float) -> np.ndarray:
    """The constraint's cost (m,): :data:`PAPER_PENALTY` × Σ max(0, log(RMSE / (factor × default RMSE))) over the
    paper scenarios; 0 when every one is within its bound or ``factor`` is 0 (no constraint)."""
    if factor == 0:
        return np.zeros(len(rmse))
    excess = np.log(np.asarray(rmse) / (factor * np.asarray(rmse_default)))
    return PAPER_PENALTY * np.maximum(excess, 0.0).sum(axis=1)


def paired_ratio(x: np.ndarray, y: np.ndarray, n_boot: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """mean(x) / mean(y) over paired episodes, with a 95 % percentile bootstrap CI (episodes resampled in pairs)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    idx = np.random.default_rng(seed).integers(0, len(x), (n_boot, len(x)))
    boot = x[idx].mean(axis=1) / y[idx].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(x.mean() / y.mean()), float(lo), float(hi)


def interior_report(action, gain_names, core: GainTuningCore) -> dict:
    """Is the optimum inside the box? The gains whose |a| ≥ 0.95 (on the bound), and those a constraint
    (bandwidth cap on C, L·dt ≤ 0.5) moved away from θ0·exp(c·a): their own bound does not bind, so they do not
    count against "interior"."""
    a = np.asarray(action, float)
    sched = core.schedule
    sched.set_fixed(a[None, :].repeat(core.n, axis=0))
    raw = sched.theta0 * np.exp(sched.c * a)
    got = sched.theta()[0]
    active = [g for g, r, v in zip(gain_names, raw, got) if not np.isclose(r, v, rtol=1e-12)]
    free = [abs(x) for g, x in zip(gain_names, a) if g not in active]  # a constrained gain's box does not bind
    return {
        "max_abs_action": float(max(free, default=0.0)),
        "interior": bool(all(x < INTERIOR_MARGIN for x in free)),
        "on_bound": [g for g, x in zip(gain_names, a) if abs(x) >= INTERIOR_MARGIN and g not in active],
        "constraint_active": active,
    }


def _default_name(env_kwargs: dict, n_episodes: int, seed: int) -> str:
    c = env_kwargs.get("c", "default")
    bounds = c if isinstance(c, str) else "custom"
    return f"{env_kwargs.get('base_controller', 'aismc-ndo')}-{bounds}-e{n_episodes}-s{seed}"


def tune(
    run_dir: str | Path,
    n_episodes: int = 64,
    generations: int = 30,
    popsize: int | None = None,
    sigma0: float = 0.3,
    seed: int = 0,
    env_kwargs: dict | None = None,
    validation_episodes: int = 100,
    start: dict | None = None,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    paper_factor: float = PAPER_FACTOR,
) -> dict:
    """CMA-ES over a ∈ [-1, 1]^k maximising the mean return on ``n_episodes`` tuner episodes, from a = 0 (the
    defaults) or from the gains of an earlier result ``start`` (a ``tuned_gains.json``, mapped into this box);
    writes ``run_dir`` after every generation and returns the result (also ``tuned_gains.json``).

    Constraint: on each of the paper's own scenarios (:data:`PAPER_CHECK`) the steady RMSE must stay within
    ``paper_factor`` × the default gains' (:func:`paper_penalty` is subtracted from the objective; 0: none), so that
    gains tuned on random episodes do not lose the paper's set-ups."""
    import cma
    from tqdm import tqdm

    run_dir = Path(run_dir)
    env_kwargs = dict(DEFAULT_ENV if env_kwargs is None else env_kwargs)
    ckpt_path = run_dir / "checkpoint.pkl"
    if resume:
        if not ckpt_path.is_file():
            raise UsageError(f"--resume: no checkpoint at {ckpt_path}")
        try:
            state = pickle.loads(ckpt_path.read_bytes())
            es, history, wall = state["es"], state["history"], state["wall_time_s"]
            es.opts.set({"maxiter": generations})  # a resumed run may be asked for more generations
            same = (state["env_kwargs"], state["n_episodes"], state["seed"], state.get("paper_factor", 0.0))
            if same != (env_kwargs, n_episodes, seed, paper_factor):
                raise UsageError(
                    f"--resume: {ckpt_path} was run with env {state['env_kwargs']}, {state['n_episodes']} episodes, "
                    f"seed {state['seed']}, paper factor {state.get('paper_factor', 0.0)}; pass the same settings"
                )
        except (OSError, pickle.UnpicklingError, KeyError, EOFError, AttributeError, TypeError) as exc:
            raise UsageError(f"--resume: {ckpt_path} is corrupt: {one_line(exc)}") from None
    else:
        if (run_dir / "tuned_gains.json").exists() or ckpt_path.exists():
            raise UsageError(f"{run_dir} already holds a tuner run; continue it with --resume or choose a new --name")
        es = history = None
        wall = 0.0
    tuner_eps = seedlib.tuner_seeds(n_episodes)
    probe = GainTuningCore(1, **env_kwargs)
    names, k = list(probe.gain_names), len(probe.gain_names)
    if es is None:
        opts = {"bounds": [-1.0, 1.0], "seed": seed + 1, "verbose": -9, "maxiter": generations}
        if popsize is not None:
            opts["popsize"] = popsize
        x0 = np.zeros(k) if start is None else start_action(start, probe)
        es = cma.CMAEvolutionStrategy(x0, sigma0, opts)
        # generation 0: the defaults (a = 0), the reference every later number is compared with
        r0, i0 = episode_metrics(np.zeros((1, k)), tuner_eps, env_kwargs)
        history = {"gain_names": names, "default": {"return": float(r0.mean()), "iae": float(i0.mean())}, "gens": []}
        if paper_factor:
            history["default"]["paper_rmse"] = paper_steady_rmse(np.zeros((1, k)), env_kwargs)[0].tolist()
            history["paper"] = {"scenarios": list(PAPER_CHECK), "factor": paper_factor}
    run_dir.mkdir(parents=True, exist_ok=True)
    done = len(history["gens"])
    bar = tqdm(total=generations, initial=done, desc="CMA-ES generations", disable=not progress)
    t0 = time.time()
    while len(history["gens"]) < generations and not es.stop():
        X = np.asarray(es.ask())
        r, iae = episode_metrics(X, tuner_eps, env_kwargs)
        gen = {"x": X.tolist(), "return": r.mean(axis=1).tolist(), "iae": iae.mean(axis=1).tolist()}
        pen = np.zeros(len(X))
        if paper_factor:
            pr = paper_steady_rmse(X, env_kwargs)
            pen = paper_penalty(pr, history["default"]["paper_rmse"], paper_factor)
            gen.update(paper_rmse=pr.tolist(), penalty=pen.tolist())
        f = -r.mean(axis=1) + pen
        es.tell(list(X), f.tolist())
        history["gens"].append(gen)
        state = {
            "es": es,
            "history": history,
            "wall_time_s": wall + time.time() - t0,
            "env_kwargs": env_kwargs,
            "n_episodes": n_episodes,
            "seed": seed,
            "paper_factor": paper_factor,
        }
        atomic_save(ckpt_path, lambda p, s=state: Path(p).write_bytes(pickle.dumps(s)))
        atomic_write_json(run_dir / "history.json", history, allow_nan=False)
        best = max(max(np.subtract(g["return"], g.get("penalty", 0.0))) for g in history["gens"])
        bar.set_postfix(best=f"{best:.2f}", default=f"{history['default']['return']:.2f}")
        bar.update(1)
    bar.close()
    wall += time.time() - t0
    result = _result(history, env_kwargs, tuner_eps, validation_episodes, es, seed, wall, command, sigma0, start)
    atomic_write_json(run_dir / "tuned_gains.json", result, allow_nan=False)
    return result


def start_action(start: dict, core: GainTuningCore) -> np.ndarray:
    """The action a in ``core``'s box of the gains of an earlier result: log(θ/θ0)/c, clipped to [-1, 1]."""
    gains = start.get("gains", {})
    missing = [g for g in core.gain_names if g not in gains]
    if missing:
        raise UsageError(f"--start: the result has no gains {missing}")
    theta = np.array([float(gains[g]) for g in core.gain_names])
    return np.clip(np.log(theta / core.schedule.theta0) / core.schedule.c, -1.0, 1.0)


def _result(history, env_kwargs, tuner_eps, validation_episodes, es, seed, wall, command, sigma0, start) -> dict:
    names = history["gain_names"]
    X = np.concatenate([np.asarray(g["x"]) for g in history["gens"]])
    R = np.concatenate([np.asarray(g["return"]) for g in history["gens"]])
    I = np.concatenate([np.asarray(g["iae"]) for g in history["gens"]])
    P = np.concatenate([np.asarray(g.get("penalty", np.zeros(len(g["x"])))) for g in history["gens"]])
    j = int(np.argmax(R - P))  # the best member of the constrained objective
    best = np.clip(X[j], -1, 1)
    probe = GainTuningCore(1, **env_kwargs)
    interior = interior_report(best, names, probe)
    gains = dict(zip(names, probe.schedule.theta()[0].tolist()))
    mult = (probe.schedule.theta()[0] / probe.schedule.theta0).tolist()
    result = {
        "base_controller": env_kwargs.get("base_controller", "aismc-ndo"),
        "vessel": probe.vessel.name,
        "env_kwargs": env_kwargs,
        "gain_names": names,
        "action": best.tolist(),
        "multipliers": mult,
        "gains": gains,
        "objective": "mean episode return of USVGainTuning-v0 (default reward weights; tracking term = -IAE/(L*T_a))"
        + (", minus the paper-scenario penalty" if "paper" in history else ""),
        "objective_mean_return": float(R[j]),
        "objective_penalty": float(P[j]),
        "objective_mean_iae": float(I[j]),
        "default_mean_return": history["default"]["return"],
        "default_mean_iae": history["default"]["iae"],
        "tuner_episodes": [int(tuner_eps[0]), int(tuner_eps[-1])],
        "optimizer": f"CMA-ES (cma), popsize {len(history['gens'][0]['x'])}, sigma0 {sigma0}, bounds [-1, 1]",
        "generations": len(history["gens"]),
        "evaluations": int(len(R)),
        "stopped": {str(k): (v if isinstance(v, (int, float, str)) else str(v)) for k, v in es.stop().items()},
        "seed": seed,
        "start": "defaults (a = 0)" if start is None else f"gains of {start.get('_path', 'an earlier result')}",
        **interior,
        "wall_time_s": round(wall, 1),
        "command": command,
    }
    if "paper" in history:  # the constraint and where the result sits against it
        gen_of = np.concatenate([[g] * len(gg["x"]) for g, gg in enumerate(history["gens"])]).astype(int)
        at = j - sum(len(gg["x"]) for gg in history["gens"][: gen_of[j]])
        result["paper_constraint"] = {
            **history["paper"],
            "rmse_default_m": history["default"]["paper_rmse"],
            "rmse_tuned_m": history["gens"][gen_of[j]]["paper_rmse"][at],
            "rule": "steady RMSE on each paper scenario <= factor x the default gains' (penalty in the objective)",
        }
    if validation_episodes:
        val = seedlib.validation_seeds(validation_episodes)
        r, iae = episode_metrics(np.stack([np.zeros(len(names)), best]), val, env_kwargs)
        ratio, lo, hi = paired_ratio(iae[1], iae[0])
        result["validation"] = {
            "episodes": [val[0], val[-1]],
            "iae_ratio_tuned_over_default": [ratio, lo, hi],
            "mean_return_tuned": float(r[1].mean()),
            "mean_return_default": float(r[0].mean()),
            "mean_iae_tuned": float(iae[1].mean()),
            "mean_iae_default": float(iae[0].mean()),
        }
    return result


def install(result_path: Path, dest: Path = TUNED_PATH) -> None:
    """Copy a finished run's ``tuned_gains.json`` over the shipped one (atomically)."""
    atomic_save(dest, lambda p: shutil.copyfile(result_path, p))


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="tune_fixed",
        description="Find the best fixed gains of the RL gain set by CMA-ES on the tuner episodes "
        f"({seedlib.TUNER.start}+, usv_gym.seeds), every member on the same episodes. Writes <out>/<name>/ "
        "(checkpoint.pkl, history.json, tuned_gains.json) after each generation; agents/pretrained/tuned_gains.json "
        "is replaced only with --install. Errors are one line, exit status 2.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--episodes", type=int, default=64, help="tuner episodes per objective evaluation (common to all)")
    p.add_argument("--generations", type=int, default=30, help="CMA-ES generations (the run may stop earlier)")
    p.add_argument("--popsize", type=int, default=None, help="CMA-ES population (default 4 + 3 ln k: 10 for 10 gains)")
    p.add_argument("--sigma0", type=float, default=0.3, help="initial CMA-ES step size in action units (a ∈ [-1, 1])")
    p.add_argument("--seed", type=int, default=0, help="seed of CMA-ES's sampling")
    p.add_argument("--base-controller", default="aismc-ndo", help="controller whose gain set is tuned")
    p.add_argument(
        "--bounds", default="wide", choices=GAIN_BOUNDS, help="the gain box (agents.gain_tuning.WIDE_LOG_RANGE)"
    )
    p.add_argument("--scenario", default="random", help="scenario of the tuner episodes")
    p.add_argument(
        "--validation-episodes",
        type=int,
        default=100,
        help="validation episodes (200000+) for the tuned-vs-default IAE ratio and CI in the result; 0 skips it",
    )
    p.add_argument(
        "--start",
        type=Path,
        default=None,
        metavar="TUNED_JSON",
        help="start CMA-ES from the gains of an earlier tuned_gains.json (mapped into this box) instead of a = 0",
    )
    p.add_argument(
        "--paper-factor",
        type=float,
        default=PAPER_FACTOR,
        help="constraint: the tuned gains' steady RMSE on paper-line and paper-sine (the paper's own set-ups) must "
        "stay within this factor of the default gains' (a penalty in the objective); 0 disables it",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="directory holding tuner runs")
    p.add_argument("--name", default=None, help="run directory (default <controller>-<bounds>-e<episodes>-s<seed>)")
    p.add_argument("--resume", action="store_true", help="continue the run in <out>/<name>/ from its last generation")
    p.add_argument(
        "--install",
        action="store_true",
        help="when the run has finished, copy its tuned_gains.json to agents/pretrained/tuned_gains.json "
        "(the gains evaluate.py uses as aismc-ndo-tuned); without it the shipped gains are never touched",
    )
    p.add_argument("--no-progress", action="store_true", help="disable the progress bar")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        for name, lo in (("episodes", 1), ("generations", 1), ("validation_episodes", 0)):
            if getattr(args, name) < lo:
                raise UsageError(f"--{name.replace('_', '-')} must be >= {lo}, got {getattr(args, name)}")
        if args.popsize is not None and args.popsize < 2:
            raise UsageError(f"--popsize must be >= 2, got {args.popsize}")
        if not (math.isfinite(args.sigma0) and 0 < args.sigma0 <= 2):
            raise UsageError(f"--sigma0 must be in (0, 2], got {args.sigma0}")
        if not (math.isfinite(args.paper_factor) and (args.paper_factor == 0 or args.paper_factor >= 1)):
            raise UsageError(f"--paper-factor must be 0 (no constraint) or >= 1, got {args.paper_factor}")
        if args.episodes > len(seedlib.TUNER) or args.validation_episodes > len(seedlib.VALIDATION):
            raise UsageError(f"--episodes and --validation-episodes must be <= {len(seedlib.TUNER)}")
        env = {"scenario": args.scenario, "base_controller": args.base_controller, "c": args.bounds}
        try:
            GainTuningCore(1, **env)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        start = None
        if args.start is not None:
            try:
                start = {**json.loads(args.start.read_text()), "_path": str(args.start)}
            except (OSError, ValueError) as exc:
                raise UsageError(f"--start {args.start}: {one_line(exc)}") from None
        name = args.name or _default_name(env, args.episodes, args.seed)
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._+=-]*", name):
            raise UsageError(f"--name must be a single directory name (letters, digits, '._+=-'), got {name!r}")
        run_dir = args.out / name
        if (run_dir / "tuned_gains.json").resolve() == TUNED_PATH.resolve():
            raise UsageError(f"{TUNED_PATH} holds the shipped tuned gains; write elsewhere and use --install")
        command = "python -m agents.tune_fixed " + " ".join(argv if argv is not None else sys.argv[1:])
        r = tune(
            run_dir,
            args.episodes,
            args.generations,
            args.popsize,
            args.sigma0,
            args.seed,
            env,
            args.validation_episodes,
            start=start,
            resume=args.resume,
            progress=not args.no_progress,
            command=command.strip(),
            paper_factor=args.paper_factor,
        )
        if args.install:
            install(run_dir / "tuned_gains.json", TUNED_PATH)
    except UsageError as exc:
        print(f"tune_fixed: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"tune_fixed: error: cannot write {exc.filename or ''}: {one_line(exc.strerror or exc)}", file=sys.stderr)
        return 2
    v = r.get("validation")
    print(
        f"{run_dir}/tuned_gains.json: mean return {r['objective_mean_return']:.2f} (defaults "
        f"{r['default_mean_return']:.2f}) on {args.episodes} tuner episodes; "
        + (f"validation IAE tuned/default {v['iae_ratio_tuned_over_default'][0]:.3f} " if v else "")
        + f"[interior: {r['interior']}, max |a| {r['max_abs_action']:.2f}]; multipliers "
        + ", ".join(f"{n}={m:.2f}" for n, m in zip(r["gain_names"], r["multipliers"]))
        + (f"; installed as {TUNED_PATH}" if args.install else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
