"""The multi-seed RL-SMC comparison (the RL community's protocol): every training seed against the tuned fixed gains.

    python -m agents.seed_study runs/residual                     # validation episodes → runs/seed_study/residual/
    python -m agents.seed_study runs/residual --split held-out --update-results   # the final table → results/rl_seeds/

``RUN_GROUP`` is a ``train.py --seeds`` directory (``seed<k>/`` run directories). Each seed's selected policy
(``best_model.zip``: its best deterministic evaluation on the validation episodes during training) runs as
``rl-smc`` on the same episodes of ``random`` as the tuned fixed gains (``aismc-ndo-tuned``, the policy's base) and
the default AISMC-NDO, through :func:`usv_gym.evaluation.run_campaign` (per-episode chunks written as they finish;
a rerun reuses them). ``--split validation`` (seeds 200000+, what the seed was selected on) or ``held-out``
(100000+, opened once for the final table).

Aggregates over seeds follow Agarwal et al. (2021, *Deep RL at the edge of the statistical precipice*) with the
``rliable`` package's definitions (:mod:`rliable.metrics`: the interquartile mean and the probability of
improvement) and its stratified bootstrap (runs resampled with replacement within each task — here each episode
is a task — 95 % percentile intervals). ``rliable.library`` itself (its bootstrap through ``arch``) is not used: it
does not import with arch 7.2 and pandas 3. Next to them: each seed's ratio of means with the paired per-episode
bootstrap interval of ``evaluate.py`` (:func:`usv_gym.evaluation.stats.ratio_ci`). Scores are per-episode ratios
to the tuned gains (IAE_RL / IAE_tuned; lower is better), so 1 is the tuned controller on every episode.

Outputs (atomically): ``episodes.csv`` (every policy's per-episode metrics, with ``policy`` = seed<k>/tuned/default),
``seeds.csv`` (one row per seed), ``study.json`` (everything in the report), ``report.md`` (text from the numbers),
``training_curves.png`` (all seeds' validation returns and training episode returns).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from pathlib import Path

import numpy as np

from usv_gym import seeds as seedlib
from usv_gym.cli import OneLineArgumentParser, UsageError, one_line
from usv_gym.evaluation.stats import RL_TARGETS, ROUGH_MIN, target_met
from usv_gym.io import atomic_save, atomic_write_json, atomic_write_text

__all__ = [
    "aggregate",
    "evaluate_group",
    "iqm",
    "main",
    "plot_training_curves",
    "probability_of_improvement",
    "seed_runs",
    "stratified_bootstrap",
]

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RESULTS = ROOT / "results" / "rl_seeds"  # the committed final table: only with --update-results
DEFAULT_SCRATCH = ROOT / "runs" / "seed_study"
SCENARIO = "random"
RESAMPLES = 2000
METRICS = ("iae", "rmse_ss", "chattering_u", "chattering_r")
TARGETS = RL_TARGETS  # issue 15's targets on held-out episodes (usv_gym.evaluation.stats)


def seed_runs(group: Path) -> list[tuple[int, Path]]:
    """(seed, run directory) of every finished seed run (``seed<k>/`` with run.json and best_model.zip)."""
    group = Path(group)
    runs = []
    for d in sorted(group.glob("seed*")):
        if d.name[4:].isdigit() and (d / "run.json").is_file() and (d / "best_model.zip").is_file():
            runs.append((int(d.name[4:]), d))
    if not runs:
        raise UsageError(f"{group} holds no finished train.py --seeds runs (seed<k>/ with run.json, best_model.zip)")
    return sorted(runs)


def evaluate_group(
    group: Path, seeds: list[int], out: Path, backend: str | None = None, workers: int | None = None
) -> dict[str, list[dict]]:
    """Per-episode rows of every seed's selected policy and of the two baselines on episodes ``seeds``:
    {"seed<k>": rows, "tuned": rows, "default": rows}. Each evaluation is a campaign in ``out/eval/<policy>/``
    (resumed if its chunks are there)."""
    from usv_gym.evaluation import Campaign, run_campaign

    def run(name, controllers, model=None):
        c = Campaign(scenarios=(SCENARIO,), controllers=controllers, seeds=tuple(seeds), model=model, study=False,
                     figures=False)  # fmt: skip
        res = run_campaign(c, out / "eval" / name, resume=True, backend=backend, workers=workers, note=None)
        bad = [r for r in res.rows if r.get("error")]
        if bad:
            print(f"seed_study: {len(bad)} {name} episode(s) failed: {bad[0]['error']}", file=sys.stderr)
        return res.rows

    rows: dict[str, list[dict]] = {}
    base = run("baselines", ("aismc-ndo", "aismc-ndo-tuned"))
    rows["default"] = [r for r in base if r["controller"] == "aismc-ndo"]
    rows["tuned"] = [r for r in base if r["controller"] == "aismc-ndo-tuned"]
    for k, d in seed_runs(group):
        rows[f"seed{k}"] = run(f"seed{k}", ("rl-smc",), str(d / "best_model.zip"))
    return rows


def _matrix(rows: dict[str, list[dict]], names: list[str], metric: str, episodes: list[int]) -> np.ndarray:
    """(len(names), len(episodes)) of ``metric`` (lost episodes and failures: NaN)."""
    out = np.full((len(names), len(episodes)), np.nan)
    col = {s: j for j, s in enumerate(episodes)}
    for i, n in enumerate(names):
        for r in rows[n]:
            v = r.get(metric)
            if r["seed"] in col and v not in (None, "") and not r.get("error"):
                out[i, col[r["seed"]]] = float(v)
    return out


def iqm(batch: np.ndarray) -> np.ndarray:
    """Interquartile mean of each (runs, tasks) matrix of a batch (b, runs, tasks): rliable's
    :func:`rliable.metrics.aggregate_iqm` (the 25 % trimmed mean over runs and tasks), batched."""
    from scipy.stats import trim_mean

    return trim_mean(batch.reshape(batch.shape[0], -1), 0.25, axis=1)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of scores x (b, runs_x, tasks) over y (b, runs_y, tasks), ties counting ½, averaged over tasks:
    rliable's :func:`rliable.metrics.probability_of_improvement` (each task's Mann–Whitney U / (n_x n_y); 0.5 where
    both samples are equal, which this gives by symmetry), batched (a test checks the two agree)."""
    gt = (x[:, :, None, :] > y[:, None, :, :]).mean(axis=(1, 2))
    eq = (x[:, :, None, :] == y[:, None, :, :]).mean(axis=(1, 2))
    return (gt + 0.5 * eq).mean(axis=1)


def _resample(rng, scores: np.ndarray, reps: int) -> np.ndarray:
    """rliable's stratified bootstrap of a (runs, tasks) matrix: in each of ``reps`` replicates every task's runs
    are resampled with replacement, tasks are kept. Returns (reps, runs, tasks)."""
    runs, tasks = scores.shape
    return scores[rng.integers(0, runs, (reps, runs, tasks)), np.arange(tasks)]


def stratified_bootstrap(scores: np.ndarray, stat, reps: int = RESAMPLES, seed: int = 0) -> tuple[float, float, float]:
    """``stat`` (batched: (b, runs, tasks) → (b,)) of a (runs, tasks) matrix and its 95 % percentile interval under
    the stratified bootstrap (:func:`_resample`; fixed seed: reproducible)."""
    boot = stat(_resample(np.random.default_rng(seed), scores, reps))
    return float(stat(scores[None])[0]), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def _pairwise_bootstrap(x: np.ndarray, y: np.ndarray, stat, reps: int = RESAMPLES, seed: int = 0):
    """A two-matrix statistic (probability of improvement) with each matrix resampled as above."""
    rng = np.random.default_rng(seed)
    boot = stat(_resample(rng, x, reps), _resample(rng, y, reps))
    return float(stat(x[None], y[None])[0]), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def aggregate(rows: dict[str, list[dict]], episodes: list[int]) -> dict:
    """Per-seed paired ratios and the rliable aggregates over seeds (see the module docstring)."""
    from usv_gym.evaluation.stats import ratio_ci

    seeds = sorted((n for n in rows if n.startswith("seed")), key=lambda n: int(n[4:]))
    sea = _matrix(rows, ["tuned"], "sea_state", episodes)[0]
    rough = sea >= ROUGH_MIN
    out: dict = {"policies": seeds, "episodes": [episodes[0], episodes[-1]], "n_episodes": len(episodes)}
    out["n_rough"] = int(rough.sum())
    lost = {n: sum(bool(r.get("lost")) for r in rows[n]) for n in ["default", "tuned", *seeds]}
    out["lost"] = lost
    per_seed = []
    for n in seeds:
        row = {"policy": n}
        for metric, subset, ref, _ in TARGETS:
            x = _matrix(rows, [n], metric, episodes)[0]
            y = _matrix(rows, [ref], metric, episodes)[0]
            m = rough if subset == "rough" else np.ones_like(rough)
            r, lo, hi = ratio_ci(x[m], y[m])
            row[f"{metric}_{subset}_vs_{ref}"] = (r, lo, hi)
        per_seed.append(row)
    out["per_seed"] = per_seed
    agg = {}
    for metric, subset, ref, target in TARGETS:
        m = rough if subset == "rough" else np.ones_like(rough)
        x = _matrix(rows, seeds, metric, episodes)[:, m]
        y = _matrix(rows, [ref], metric, episodes)[0, m]
        ok = np.isfinite(x).all(axis=0) & np.isfinite(y) & (y > 0)
        if ok.sum() < 2:  # e.g. a short run with no episode in sea state ≥ ROUGH_MIN: no ratio (as ratio_ci)
            iqm_ratio = mean_ratio = (math.nan, math.nan, math.nan)
        else:
            score = x[:, ok] / y[ok]  # per-episode ratio, per seed
            y_mean = y[ok].mean()
            mean_ratio = stratified_bootstrap(x[:, ok], lambda b, ym=y_mean: b.mean(axis=(1, 2)) / ym)
            iqm_ratio = stratified_bootstrap(score, iqm)
        agg[f"{metric}_{subset}_vs_{ref}"] = {
            "metric": metric,
            "reference": ref,
            "target": target,
            "iqm_ratio": iqm_ratio,
            "ratio_of_means": mean_ratio,
            "episodes": int(ok.sum()),
        }
    out["aggregate"] = agg
    # probability that a seed's policy has a lower IAE than the tuned gains on an episode, averaged over episodes
    x = -_matrix(rows, seeds, "iae", episodes)
    y = -_matrix(rows, ["tuned"], "iae", episodes)
    ok = np.isfinite(x).all(axis=0) & np.isfinite(y[0])
    out["p_improvement_iae"] = _pairwise_bootstrap(x[:, ok], y[:, ok], probability_of_improvement)
    return out


def plot_training_curves(group: Path, path: Path) -> Path:
    """All seeds' deterministic validation returns (twin-relative when the config is; 0 = the base gains) and
    their training episode returns (rolling mean), one colour per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .ppo import monitor_points

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    curves = []
    for k, d in seed_runs(group):
        ev = np.load(d / "evaluations.npz")
        mean = ev["results"].mean(axis=1)
        (line,) = axes[0].plot(ev["timesteps"], mean, marker=".", lw=1, label=f"seed {k}")
        curves.append((ev["timesteps"], mean))
        steps, returns = monitor_points(d / "monitor.csv") if (d / "monitor.csv").exists() else ([], [])
        if len(steps) >= 20:
            w = max(10, len(returns) // 50)
            smooth = np.convolve(returns, np.ones(w) / w, mode="valid")
            axes[1].plot(np.asarray(steps)[w - 1 :], smooth, lw=1, color=line.get_color(), label=f"seed {k}")
    if curves and all(len(c[0]) == len(curves[0][0]) for c in curves):
        axes[0].plot(curves[0][0], np.median([c[1] for c in curves], axis=0), color="k", lw=2, label="median")
    n_val = int(np.load(seed_runs(group)[0][1] / "evaluations.npz")["results"].shape[1])
    v0 = seedlib.VALIDATION.start
    axes[0].set_title(f"deterministic evaluation: validation episodes {v0}–{v0 + n_val - 1}", fontsize=9)
    axes[0].set_xlabel("environment steps")
    axes[0].set_ylabel("mean episode return")
    axes[1].set_title("training episodes (rolling mean)", fontsize=9)
    axes[1].set_xlabel("environment steps")
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_save(path, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return path


def _ci(t) -> str:
    if not all(math.isfinite(v) for v in t):
        return "n/a (fewer than 2 episodes)"
    return f"{t[0]:.3f} [{t[1]:.3f}, {t[2]:.3f}]"


def _label(key: str) -> str:
    metric, rest = key.split("_all_") if "_all_" in key else key.split("_rough_")
    subset = "all" if "_all_" in key else f"sea state ≥ {ROUGH_MIN}"
    names = {"iae": "IAE", "rmse_ss": "steady RMSE", "chattering_r": "yaw chattering"}
    names["chattering_u"] = "surge chattering"
    return f"{names[metric]} ({subset}) / {rest.replace('vs_', '')}"


def write_report(study: dict, rows: dict[str, list[dict]], group: Path, out: Path, split: str) -> list[Path]:
    """episodes.csv, seeds.csv, study.json, report.md and training_curves.png in ``out`` (atomically)."""
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    fields = ["policy", "seed", "sea_state", "lost", *METRICS]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for name, rs in rows.items():
        for r in rs:
            w.writerow({"policy": name, **{f: r.get(f, "") for f in fields[1:]}})
    atomic_write_text(out / "episodes.csv", buf.getvalue())
    buf = io.StringIO()
    keys = [k for k in study["per_seed"][0] if k != "policy"]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["policy", *(f"{k}{s}" for k in keys for s in ("", "_lo", "_hi"))])
    for row in study["per_seed"]:
        w.writerow([row["policy"], *(f"{v:.6g}" for k in keys for v in row[k])])
    atomic_write_text(out / "seeds.csv", buf.getvalue())
    atomic_write_json(out / "study.json", study)
    plot_training_curves(group, out / "training_curves.png")
    ep = study["episodes"]
    n = len(study["policies"])
    lines = [
        f"# RL-SMC over {n} training seeds against the tuned fixed gains ({split} episodes)",
        "",
        f"`{study['command']}`",
        "",
        f"Runs: `{group}` ({', '.join(study['policies'])}), each seed's policy selected on the validation episodes "
        f"during training. Episodes: `{SCENARIO}` seeds {ep[0]}–{ep[1]} ({study['n_episodes']}; "
        f"{study['n_rough']} in sea state ≥ {ROUGH_MIN}). Lost episodes: "
        + ", ".join(f"{k} {v}" for k, v in study["lost"].items())
        + ".",
        "",
        "## Aggregate over seeds (rliable: IQM and ratio of means, stratified bootstrap 95 % CI)",
        "",
        "| quantity | target | IQM of per-episode ratios | ratio of means | met |",
        "|---|---|---|---|---|",
    ]
    for key, a in study["aggregate"].items():
        r = a["ratio_of_means"]
        met = target_met(a["metric"], a["reference"], a["target"], r[0], r[2]) if math.isfinite(r[0]) else None
        lines.append(
            f"| {_label(key)} | ≤ {a['target']:.2f} | {_ci(a['iqm_ratio'])} | {_ci(r)} | "
            f"{'n/a' if met is None else 'yes' if met else 'no'} |"
        )
    p = study["p_improvement_iae"]
    lines += [
        "",
        f"Probability of improvement over the tuned gains (lower IAE on an episode, averaged over episodes): "
        f"**{_ci(p)}** (0.5: no better, no worse).",
        "",
        "## Each seed (ratio of means, paired per-episode bootstrap 95 % CI)",
        "",
        "| policy | " + " | ".join(_label(k) for k in keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for row in study["per_seed"]:
        lines.append(f"| {row['policy']} | " + " | ".join(_ci(row[k]) for k in keys) + " |")
    lines += ["", "![training curves](training_curves.png)", ""]
    atomic_write_text(out / "report.md", "\n".join(lines))
    return [out / f for f in ("report.md", "study.json", "seeds.csv", "episodes.csv", "training_curves.png")]


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="seed_study",
        description="Evaluate every seed of a train.py --seeds run against the tuned fixed gains and the default "
        "AISMC-NDO on the same episodes of 'random', aggregate over seeds (rliable IQM, stratified-bootstrap CIs, "
        "probability of improvement) and write report.md, study.json, seeds.csv, episodes.csv and "
        "training_curves.png. Errors are one line, exit status 2.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("group", type=Path, help="a train.py --seeds directory holding seed<k>/ runs")
    p.add_argument(
        "--split", choices=("validation", "held-out"), default="validation",
        help="episodes: validation (200000+, what selection used) or held-out (100000+, the final table, once)",
    )  # fmt: skip
    p.add_argument("--episodes", type=int, default=100, help="number of episodes (consecutive seeds of the split)")
    p.add_argument(
        "--skip", type=int, default=0,
        help="start that many seeds into the split (a fresh held-out slice for a new protocol: e.g. --skip 100 "
        "opens 100100+ when 100000-100099 were opened before)",
    )  # fmt: skip
    p.add_argument(
        "--out", type=Path, default=None,
        help="output directory (default: runs/seed_study/<group name>/<split>/; results/rl_seeds/ with "
        "--update-results)",
    )  # fmt: skip
    p.add_argument("--update-results", action="store_true", help="write the committed results/rl_seeds/ (held-out)")
    p.add_argument("--backend", choices=("serial", "processes", "dask"), default=None, help="evaluation backend")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the evaluation")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        split = seedlib.VALIDATION if args.split == "validation" else seedlib.HELD_OUT
        if not 0 <= args.skip <= len(split) - 2:
            raise UsageError(f"--skip must be in [0, {len(split) - 2}], got {args.skip}")
        if not 2 <= args.episodes <= len(split) - args.skip:
            raise UsageError(f"--episodes must be in [2, {len(split) - args.skip}], got {args.episodes}")
        if args.update_results and (args.out is not None or args.split != "held-out"):
            raise UsageError("--update-results writes results/rl_seeds/ from held-out episodes: not with --out or "
                             "--split validation")  # fmt: skip
        out = args.out
        if out is None:
            out = DEFAULT_RESULTS if args.update_results else DEFAULT_SCRATCH / args.group.name / args.split
        first = split.start + args.skip
        episodes = list(range(first, first + args.episodes))
        seed_runs(args.group)
        rows = evaluate_group(args.group, episodes, out, args.backend, args.workers)
        study = aggregate(rows, episodes)
        study["command"] = "python -m agents.seed_study " + " ".join(sys.argv[1:] if argv is None else argv)
        paths = write_report(study, rows, args.group, out, args.split)
    except UsageError as exc:
        print(f"seed_study: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"seed_study: error: {exc.filename or ''}: {one_line(exc.strerror or exc)}", file=sys.stderr)
        return 2
    a = study["aggregate"]["iae_all_vs_tuned"]
    print(f"{paths[0]}: IAE / tuned over {len(study['policies'])} seeds: IQM {_ci(a['iqm_ratio'])}, "
          f"P(improvement) {_ci(study['p_improvement_iae'])}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
