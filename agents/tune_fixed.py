"""AISMC-NDO (tuned): the best *fixed* gains over the RL gain set, found offline by differential evolution.

This is the comparison a control engineer makes before trusting RL: the same gain set, the same
bounds (multipliers 0.5–2, the same stability constraints), the same objective (the episode return
of ``USVGainTuning-v0``) and the same training distribution, but one constant gain vector for every
episode. Each generation evaluates the whole population at once on the native batch (population ×
episodes vessels), with common random numbers: every member sees the same training episodes.

    python -m agents.tune_fixed            # writes agents/pretrained/tuned_gains.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding

from usv_gym.io import atomic_write_json

from .gain_tuning import GainTuningCore

__all__ = ["episode_returns", "tune", "load_tuned", "TUNED_PATH", "TRAIN_SEEDS"]

TUNED_PATH = Path(__file__).parent / "pretrained" / "tuned_gains.json"
TRAIN_SEEDS = range(0, 100_000)  # training-distribution episodes (held-out evaluation uses 100000+)


def episode_returns(actions: np.ndarray, seeds, env_kwargs: dict | None = None, return_iae: bool = False):
    """Episode returns (and IAE [m·s]) of fixed multipliers: ``actions`` (m, k) in [-1, 1] → (m, len(seeds)).

    Member j's gains are θ0·exp(c·a_j) (after the constraints) from t = 0 on every episode.
    """
    actions = np.atleast_2d(np.asarray(actions, dtype=float))
    m, e = actions.shape[0], len(seeds)
    core = GainTuningCore(m * e, **(env_kwargs or {}))
    rows_a = np.repeat(actions, e, axis=0)
    for i in range(m * e):
        core.reset_row(i, seeding.np_random(int(seeds[i % e]))[0])
    core.schedule.log[:] = core.schedule.c * np.clip(rows_a, -1, 1)
    core.schedule.apply()
    total = np.zeros(m * e)
    alive = np.ones(m * e, dtype=bool)
    for _ in range(core.n_steps):
        core.step(rows_a)
        total += np.where(alive, core.reward, 0.0)
        alive &= core.code == 0
    out = total.reshape(m, e)
    return (out, core.iae.reshape(m, e)) if return_iae else out


def tune(
    n_episodes: int = 16,
    popsize: int = 5,
    maxiter: int = 15,
    seed: int = 0,
    env_kwargs: dict | None = None,
    out: Path = TUNED_PATH,
    progress: bool = True,
) -> dict:
    """Differential evolution over a ∈ [-1, 1]^k maximising the mean episode return; writes ``out``."""
    from scipy.optimize import differential_evolution
    from tqdm import tqdm

    env_kwargs = dict(env_kwargs or {"scenario": "random", "base_controller": "aismc-ndo"})
    probe = GainTuningCore(1, **env_kwargs)
    k = len(probe.gain_names)
    seeds = [int(s) for s in np.random.default_rng(seed).choice(len(TRAIN_SEEDS), n_episodes, replace=False)]
    bar = tqdm(total=maxiter + 1, desc="DE generations", disable=not progress)
    t0 = time.time()

    def objective(pop):  # scipy's vectorized form: pop is (k, S)
        r = episode_returns(pop.T, seeds, env_kwargs)
        return -r.mean(axis=1)

    res = differential_evolution(
        objective,
        [(-1.0, 1.0)] * k,
        popsize=popsize,
        maxiter=maxiter,
        seed=seed,
        vectorized=True,
        updating="deferred",
        polish=False,
        tol=1e-3,
        callback=lambda *a, **kw: bar.update(1),
    )
    bar.close()
    default = episode_returns(np.zeros((1, k)), seeds, env_kwargs)[0].mean()
    best = np.clip(res.x, -1, 1)
    probe.schedule.log[:] = probe.schedule.c * best
    probe.schedule.apply()
    gains = dict(zip(probe.gain_names, probe.schedule.theta()[0].tolist()))
    result = {
        "base_controller": env_kwargs.get("base_controller", "aismc-ndo"),
        "env_kwargs": env_kwargs,
        "gain_names": list(probe.gain_names),
        "action": best.tolist(),
        "multipliers": np.exp(probe.schedule.c * best).tolist(),
        "gains": gains,
        "objective_mean_return": float(-res.fun),
        "default_mean_return": float(default),
        "training_seeds": seeds,
        "popsize": popsize,
        "maxiter": maxiter,
        "evaluations": int(res.nfev),
        "wall_time_s": round(time.time() - t0, 1),
        "command": "python -m agents.tune_fixed " + " ".join(sys.argv[1:]),
    }
    atomic_write_json(out, result)
    return result


def load_tuned(path: str | Path = TUNED_PATH) -> dict:
    """The stored tuned gains: ``{"gains": {name: value}, ...}``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no tuned gains at {path}; run python -m agents.tune_fixed")
    return json.loads(path.read_text())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description="Find the best fixed AISMC-NDO gains over the RL gain set by "
        "differential evolution on the training distribution.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--episodes", type=int, default=16, help="training episodes per objective evaluation")
    p.add_argument("--popsize", type=int, default=5, help="population size multiplier (members = popsize × gains)")
    p.add_argument("--maxiter", type=int, default=15, help="DE generations")
    p.add_argument("--seed", type=int, default=0, help="seed of DE and of the choice of training episodes")
    p.add_argument("--out", type=Path, default=TUNED_PATH, help="where to write the result (JSON)")
    p.add_argument("--no-progress", action="store_true", help="disable the progress bar")
    args = p.parse_args(argv)
    for name in ("episodes", "popsize", "maxiter"):
        if getattr(args, name) < 1:
            print(f"tune_fixed: error: --{name} must be >= 1", file=sys.stderr)
            return 2
    r = tune(args.episodes, args.popsize, args.maxiter, args.seed, out=args.out, progress=not args.no_progress)
    print(
        f"tuned gains written to {args.out}: mean return {r['objective_mean_return']:.2f} "
        f"(defaults {r['default_mean_return']:.2f}); multipliers "
        + ", ".join(f"{n}={m:.2f}" for n, m in zip(r["gain_names"], r["multipliers"]))
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
