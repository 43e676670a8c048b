"""How much can a gain *schedule* gain over the best fixed gains? The ceiling, measured before RL is trained.

    python -m agents.headroom                      # → runs/headroom/ (headroom.md and three CSV tables)
    python -m agents.headroom --update-results     # → results/headroom/, the committed tables
    python -m agents.headroom --quick --out /tmp/h # smoke run (a few episodes and candidates)

On validation episodes (:func:`usv_gym.seeds.validation_seeds`; never held-out ones) every vector of a candidate
set of fixed gain vectors runs every episode (one native batch, common random numbers). The candidates: the
tuned vector (``tuned_gains.json``), the defaults, the best distinct members of the CMA-ES history of the tuner
run, one-gain perturbations a*_j ± δ around the tuned vector a* (which also give the sensitivities), and random
perturbations around it. From the matrix of per-episode metrics (candidates × episodes) it reports, for full-run
IAE [m·s] and steady-window RMSE [m] (t ≥ the scenario's ``steady_from``, position error sampled once per
decision period):

* the single best fixed vector (lowest mean over the episodes) among the *admissible* candidates: those that keep
  the paper's own scenarios as the tuner's constraint requires (``--paper-factor``), since a fixed vector runs
  there too; the choices below may pick any candidate (a schedule needs an admissible vector only on the paper's
  scenarios), and the oracle is also given restricted to the admissible ones,
* the hindsight oracle: the best candidate of each episode (an upper bound on what any schedule that picks a
  fixed vector per episode can reach with these candidates, and optimistic: it is chosen on the same episodes),
* per-regime tuning (near/far start, calm/rough sea, straight/curved path, split at the median or at sea
  state 3): the best vector of each regime, in-sample and two-fold cross-validated (chosen on half the episodes,
  scored on the other half, against the best fixed vector chosen on the same half),
* steady-window RMSE by sea state: the tuned vector, the best fixed vector for each sea state, the oracle;
* the sensitivity of mean IAE and steady RMSE to each gain around the tuned vector (the gains an RL action
  set should hold are those whose change moves them).

Lost episodes (terminated) count with an infinite metric, so a candidate that loses an episode is never best
for it. The text of ``headroom.md`` is generated from the numbers.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding

from usv_gym import seeds as seedlib
from usv_gym.cli import OneLineArgumentParser, UsageError, one_line
from usv_gym.io import atomic_write_text

from .gain_tuning import GainTuningCore
from .tune_fixed import PAPER_CHECK, PAPER_FACTOR, TUNED_PATH, paper_penalty, paper_steady_rmse

__all__ = ["candidates", "episode_matrix", "headroom", "oracle_table", "sensitivity", "main"]

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RESULTS = ROOT / "results" / "headroom"  # the committed tables: written only with --update-results
DEFAULT_SCRATCH = ROOT / "runs" / "headroom"  # any other run without --out
DEFAULT_RUN = DEFAULT_RESULTS / "tuner"  # the shipped tuned gains' CMA-ES run (history.json, committed)
CALM_MAX = 2  # sea states 0–2 are "calm", 3+ "rough"


def candidates(tuned: np.ndarray, history: dict | None, n_history: int, n_random: int, delta: float, seed: int):
    """(labels, actions (m, k)): tuned, defaults, one-gain ±δ perturbations, the best ``n_history`` distinct
    CMA-ES members, ``n_random`` Gaussian perturbations (σ = δ) of the tuned vector; all clipped to [-1, 1]."""
    k = len(tuned)
    labels, rows = ["tuned", "default"], [tuned, np.zeros(k)]
    for j in range(k):
        for sgn in (-1, 1):
            a = tuned.copy()
            a[j] = np.clip(a[j] + sgn * delta, -1, 1)
            labels.append(f"sens:{j}:{'+' if sgn > 0 else '-'}")
            rows.append(a)
    if history:
        X = np.concatenate([np.asarray(g["x"]) for g in history["gens"]])
        # rank by the tuner's objective (return minus its paper-scenario penalty, when the run had the constraint)
        R = np.concatenate([np.asarray(g["return"]) - np.asarray(g.get("penalty", 0.0)) for g in history["gens"]])
        taken: list[np.ndarray] = []
        for i in np.argsort(-R):
            if len(taken) >= n_history:
                break
            x = np.clip(X[i], -1, 1)
            if all(np.max(np.abs(x - t)) > 1e-3 for t in taken + [tuned]):
                taken.append(x)
        labels += [f"cma:{i}" for i in range(len(taken))]
        rows += taken
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        labels.append(f"rand:{i}")
        rows.append(np.clip(tuned + delta * rng.standard_normal(k), -1, 1))
    return labels, np.array(rows)


def episode_matrix(actions: np.ndarray, seeds: list[int], env_kwargs: dict, batch: int = 1200) -> dict:
    """Per candidate × episode: full-run IAE [m·s], steady RMSE [m] (inf when lost), lost; per episode:
    sea state, initial position error / L, mean |path curvature| · L."""
    m, e = len(actions), len(seeds)
    per = max(1, batch // e)
    out = {"iae": np.zeros((m, e)), "rmse_ss": np.zeros((m, e)), "lost": np.zeros((m, e), dtype=bool)}
    for c0 in range(0, m, per):
        acts = actions[c0 : c0 + per]
        n = len(acts) * e
        core = GainTuningCore(n, **env_kwargs)
        rows_a = np.repeat(acts, e, axis=0)
        for i in range(n):
            core.reset_row(i, seeding.np_random(int(seeds[i % e]))[0])
        core.schedule.set_fixed(rows_a)
        L = core.vessel.length
        if c0 == 0:
            out["sea_state"] = core.sim.sea_state[:e].copy()
            out["start_error"] = core.sim.epos[:e].copy() / L
            kappa = np.zeros(e)
        steady_from = core.scenario.steady_from_s
        alive = np.ones(n, dtype=bool)
        iae = np.zeros(n)
        sq, cnt = np.zeros(n), np.zeros(n)
        prev = np.zeros(n)
        for _ in range(core.n_steps):
            core.step(rows_a)
            iae += np.where(alive, core.iae - prev, 0.0)
            prev = core.iae.copy()
            alive &= core.code == 0
            steady = alive & (core.sim.t >= steady_from - 1e-9)
            sq += np.where(steady, core.sim.epos**2, 0.0)
            cnt += steady
            if c0 == 0:
                _, _, xd, yd, xdd, ydd = core.sim.ref[:e].T
                kappa += np.abs(xd * ydd - yd * xdd) / np.maximum(xd**2 + yd**2, 1e-12) ** 1.5 * L / core.n_steps
        sl = slice(c0, c0 + len(acts))
        lost = ~alive
        out["lost"][sl] = lost.reshape(-1, e)
        out["iae"][sl] = np.where(lost, np.inf, iae).reshape(-1, e)
        out["rmse_ss"][sl] = np.where(lost | (cnt == 0), np.inf, np.sqrt(sq / np.maximum(cnt, 1))).reshape(-1, e)
        if c0 == 0:
            out["curvature"] = kappa
    return out


def _best(M: np.ndarray, cols) -> int:
    return int(np.argmin(M[:, cols].mean(axis=1)))


def oracle_table(M: np.ndarray, regimes: dict[str, np.ndarray], fixed_rows=None) -> list[dict]:
    """Rows: the single best fixed vector, the per-episode oracle and each regime split (in-sample and 2-fold
    cross-validated), as means over the episodes and ratios to the best fixed vector.

    ``fixed_rows``: the candidates a *fixed* vector may be (the admissible ones; default all). The oracle and the
    regime choices may pick any candidate (a schedule needs an admissible vector only where the paper's scenarios
    are); an extra row gives the oracle restricted to ``fixed_rows``."""
    e = M.shape[1]
    allc = np.arange(e)
    fr = np.arange(len(M)) if fixed_rows is None else np.asarray(fixed_rows)
    Mf = M[fr]
    fixed = Mf[_best(Mf, allc)].mean()
    rows = [
        {"split": "single best fixed vector", "value": fixed, "ratio": 1.0, "cv_ratio": 1.0},
        {"split": "per-episode oracle (hindsight)", "value": M.min(axis=0).mean(), "cv_ratio": math.nan},
    ]
    rows[1]["ratio"] = rows[1]["value"] / fixed
    if fixed_rows is not None:
        v = Mf.min(axis=0).mean()
        rows.append({"split": "per-episode oracle, admissible only", "value": v, "ratio": v / fixed})
        rows[-1]["cv_ratio"] = math.nan
    folds = [allc[allc % 2 == 0], allc[allc % 2 == 1]]
    for name, group in regimes.items():
        val = np.zeros(e)
        for g in np.unique(group):
            cols = np.flatnonzero(group == g)
            val[cols] = M[_best(M, cols), cols]
        cv_num = cv_den = 0.0
        for fit, score in (folds, folds[::-1]):
            ref = Mf[_best(Mf, fit), score]
            sched = np.zeros(len(score))
            for g in np.unique(group):
                fit_g, score_g = fit[group[fit] == g], group[score] == g
                c = _best(M, fit_g) if len(fit_g) else _best(M, fit)
                sched[score_g] = M[c, score[score_g]]
            cv_num, cv_den = cv_num + sched.sum(), cv_den + ref.sum()
        rows.append({"split": f"per regime: {name}", "value": val.mean(), "ratio": val.mean() / fixed})
        rows[-1]["cv_ratio"] = cv_num / cv_den
    return rows


def sensitivity(labels, actions, M: dict, gain_names, tuned) -> list[dict]:
    """Per gain: the change of mean IAE and mean steady RMSE [%] for a*_j − δ and a*_j + δ (finite episodes of
    both candidates only)."""
    i0 = labels.index("tuned")
    rows = []
    for j, g in enumerate(gain_names):
        row = {"gain": g, "a_tuned": float(tuned[j])}
        for sgn in "-+":
            i = labels.index(f"sens:{j}:{sgn}")
            row[f"a{sgn}"] = float(actions[i, j])
            for key in ("iae", "rmse_ss"):
                x, y = M[key][i], M[key][i0]
                ok = np.isfinite(x) & np.isfinite(y)
                row[f"{key}{sgn}"] = 100 * (x[ok].mean() / y[ok].mean() - 1) if ok.any() else math.nan
                row[f"lost{sgn}"] = int(M["lost"][i].sum())
        row["iae_effect"] = max(abs(row["iae-"]), abs(row["iae+"]))
        row["rmse_ss_effect"] = max(abs(row["rmse_ss-"]), abs(row["rmse_ss+"]))
        rows.append(row)
    return rows


def _median_split(x: np.ndarray, lo: str, hi: str) -> np.ndarray:
    return np.where(x > np.median(x), hi, lo)


def headroom(
    n_episodes: int = 50,
    tuned_path: Path = TUNED_PATH,
    run_dir: Path | None = DEFAULT_RUN,
    n_history: int = 24,
    n_random: int = 12,
    delta: float = 0.25,
    seed: int = 0,
    progress=None,
    paper_factor: float = PAPER_FACTOR,
) -> dict:
    """Measure everything :mod:`agents.headroom` reports; returns the numbers (see :func:`write_report`).

    ``paper_factor``: the tuner's constraint (:func:`agents.tune_fixed.paper_penalty`): a candidate whose steady
    RMSE on one of the paper's own scenarios exceeds this × the default gains' is not admissible, so the best fixed
    vector, the oracles and the per-regime choices are taken among the admissible candidates only (the tuned
    vector is one by construction; 0: every candidate is admissible). The sensitivities use every candidate."""
    tuned_json = json.loads(Path(tuned_path).read_text())
    env_kwargs = dict(tuned_json.get("env_kwargs", {"scenario": "random", "base_controller": "aismc-ndo"}))
    names = list(tuned_json["gain_names"])
    tuned = np.asarray(tuned_json["action"], float)
    history = None
    if run_dir is not None and (Path(run_dir) / "history.json").is_file():
        history = json.loads((Path(run_dir) / "history.json").read_text())
        if history.get("gain_names") != names:
            raise UsageError(f"{run_dir}/history.json is for gains {history.get('gain_names')}, not {names}")
    if not (math.isfinite(paper_factor) and (paper_factor == 0 or paper_factor >= 1)):
        raise ValueError(f"paper_factor must be 0 (no constraint) or >= 1, got {paper_factor!r}")
    labels, actions = candidates(tuned, history, n_history, n_random, delta, seed)
    seeds = seedlib.validation_seeds(n_episodes)
    t0 = time.time()
    M = episode_matrix(actions, seeds, env_kwargs)
    paper = paper_steady_rmse(actions, env_kwargs)  # (m, 2) [m], the same measure as the tuner's constraint
    admissible = paper_penalty(paper, paper[labels.index("default")][None, :], paper_factor) == 0.0
    wall = time.time() - t0
    adm = np.flatnonzero(admissible)
    Ma = {key: M[key][adm] for key in ("iae", "rmse_ss")}  # a fixed vector is one of these rows
    sea = M["sea_state"]
    regimes = {
        "near/far start": _median_split(M["start_error"], "near", "far"),
        "calm/rough sea": np.where(sea <= CALM_MAX, "calm", "rough"),
        "straight/curved path": _median_split(M["curvature"], "straight", "curved"),
    }
    regimes["all three"] = np.array(["/".join(t) for t in zip(*regimes.values())])
    iae_rows = oracle_table(M["iae"], regimes, adm)
    rmse_rows = oracle_table(M["rmse_ss"], regimes, adm)
    by_sea = []
    i_t = labels.index("tuned")
    i_best_rmse = adm[_best(Ma["rmse_ss"], np.arange(n_episodes))]
    for s in np.unique(sea):
        cols = np.flatnonzero(sea == s)
        R = Ma["rmse_ss"][:, cols]
        by_sea.append(
            {
                "sea_state": int(s),
                "episodes": len(cols),
                "tuned": M["rmse_ss"][i_t, cols].mean(),
                "best_fixed_overall": M["rmse_ss"][i_best_rmse, cols].mean(),
                "best_fixed_this_sea_state": R.mean(axis=1).min(),
                "oracle": M["rmse_ss"][:, cols].min(axis=0).mean(),
                "oracle_admissible": R.min(axis=0).mean(),
            }
        )
    return {
        "labels": labels,
        "actions": actions,
        "gain_names": names,
        "tuned": tuned,
        "env_kwargs": env_kwargs,
        "seeds": seeds,
        "matrix": M,
        "iae": iae_rows,
        "rmse_ss": rmse_rows,
        "by_sea": by_sea,
        "sensitivity": sensitivity(labels, actions, M, names, tuned),
        "best_iae_label": labels[adm[_best(Ma["iae"], np.arange(n_episodes))]],
        "paper_rmse": paper,
        "admissible": admissible,
        "paper_factor": paper_factor,
        "best_rmse_label": labels[i_best_rmse],
        "delta": delta,
        "wall_time_s": round(wall, 1),
        "history": history is not None,
        "tuned_path": str(tuned_path),
        "constraint_active": list(tuned_json.get("constraint_active", [])),
    }


def describe(label: str, gain_names, delta: float) -> str:
    """A candidate label in words: ``sens:3:+`` → "tuned, k2 a+0.25"."""
    if label.startswith("sens:"):
        _, j, sgn = label.split(":")
        return f"tuned, {gain_names[int(j)]} a{sgn}{delta:g}"
    if label.startswith("cma:"):
        return f"CMA-ES member #{int(label[4:]) + 1} by tuner return"
    if label.startswith("rand:"):
        return f"random perturbation #{int(label[5:]) + 1} of the tuned vector"
    return label


def _f(x, nd=3) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _adm_oracle(rows: list[dict]) -> float:
    """The admissible-only oracle's ratio (the oracle's own when every candidate is admissible)."""
    r = [r for r in rows if r["split"] == "per-episode oracle, admissible only"]
    return (r or [rows[1]])[0]["ratio"]


def _admissible_text(h: dict) -> list[str]:
    """The paper constraint's paragraph: how many candidates are admissible, which are not."""
    adm, labels = h["admissible"], h["labels"]
    if h["paper_factor"] == 0:
        return ["Every candidate is admissible (`--paper-factor 0`: the paper scenarios are not checked)."]
    kinds = {"sens:": "one-gain perturbations", "cma:": "CMA-ES members", "rand:": "random perturbations"}
    out_ = []
    for pre, kind in kinds.items():
        rows = [i for i, lb in enumerate(labels) if lb.startswith(pre)]
        bad = [i for i in rows if not adm[i]]
        if bad:
            which = (
                ""
                if pre != "sens:"
                else f" ({', '.join(describe(labels[i], h['gain_names'], h['delta'])[7:] for i in bad)})"
            )
            out_.append(f"{len(bad)} of the {len(rows)} {kind}{which}")
    out_ += [lb for lb in ("tuned", "default") if not adm[labels.index(lb)]]
    i_d, i_t = labels.index("default"), labels.index("tuned")
    text = (
        f"**Admissible candidates: {int(adm.sum())} of {len(labels)}.** As the tuner's constraint "
        f"(`agents.tune_fixed`, `--paper-factor {h['paper_factor']:g}`), a fixed vector is admissible when its steady "
        f"RMSE on each of the paper's own scenarios ({', '.join(PAPER_CHECK)}) is at most {h['paper_factor']:g}× the "
        f"default gains' ({', '.join(f'{x:.4f}' for x in h['paper_rmse'][i_d])} m); the tuned vector's: "
        f"{', '.join(f'{x:.4f}' for x in h['paper_rmse'][i_t])} m. The single best fixed vector below is the best "
        "admissible one (a fixed vector also runs the paper's scenarios); the oracle and the per-regime choices may "
        "pick any candidate (a schedule needs an admissible vector only on the paper's scenarios), and the oracle "
        "restricted to the admissible candidates is given beside it. CMA-ES members are ranked by the tuner's "
        "objective (return minus its paper penalty)."
    )
    if out_:
        text += f" Not admissible: {'; '.join(out_)} (`candidates.csv`)."
    return [text]


def write_report(h: dict, out: Path) -> list[Path]:
    """headroom.md, headroom.csv (the oracle rows of both metrics), headroom_by_sea_state.csv, sensitivity.csv,
    candidates.csv (every candidate: admissible?, its paper-scenario RMSE, mean metrics, actions)."""
    out = Path(out)
    rows = [{"metric": "iae", **r} for r in h["iae"]] + [{"metric": "rmse_ss", **r} for r in h["rmse_ss"]]
    M, n = h["matrix"], len(h["seeds"])
    best_name = describe(h["best_iae_label"], h["gain_names"], h["delta"])
    best_iae, per_ep = h["iae"][0]["value"], h["iae"][1]["ratio"]
    tuned_iae = float(h["matrix"]["iae"][h["labels"].index("tuned")].mean())
    regime = {r["split"]: r for r in h["iae"] if r["split"].startswith("per regime:")}
    best_reg = min(regime.values(), key=lambda r: r["ratio"])
    best_cv = min(regime.values(), key=lambda r: r["cv_ratio"])
    sens = sorted(h["sensitivity"], key=lambda r: -r["iae_effect"])
    sens_r = sorted(h["sensitivity"], key=lambda r: -r["rmse_ss_effect"])
    matter = [r["gain"] for r in sens if r["iae_effect"] >= 1.0]
    matter_r = [r["gain"] for r in sens_r if r["rmse_ss_effect"] >= 5.0]
    rough = [r for r in h["by_sea"] if r["sea_state"] >= 3]
    i_t = h["labels"].index("tuned")
    lost_t = int(M["lost"][i_t].sum())

    def dag(r: dict, sgn: str) -> str:  # † on a sensitivity entry whose perturbed vector is not admissible
        j = list(h["gain_names"]).index(r["gain"])
        return "" if h["admissible"][h["labels"].index(f"sens:{j}:{sgn}")] else "†"

    lines = [
        "# Headroom of a gain schedule over fixed gains",
        "",
        f"{n} validation episodes (seeds {h['seeds'][0]}–{h['seeds'][-1]}, `usv_gym.seeds`; no held-out episode), "
        f"`{h['env_kwargs'].get('scenario')}` scenario, {h['env_kwargs'].get('base_controller')} with the gain box "
        f"`c={h['env_kwargs'].get('c', 'default')!r}`; {len(h['labels'])} fixed candidate vectors (tuned, defaults, "
        f"one-gain ±{h['delta']} perturbations, "
        + (f"{sum(lb.startswith('cma:') for lb in h['labels'])} best CMA-ES members, " if h["history"] else "")
        + f"{sum(lb.startswith('rand:') for lb in h['labels'])} random perturbations), every one on every episode. "
        f"The tuned vector loses {lost_t} of the episodes. Generated by `python -m agents.headroom` "
        f"from `{Path(h['tuned_path']).name}`.",
        "",
        *_admissible_text(h),
        "",
        "## Full-run IAE",
        "",
        f"The single best fixed vector ({best_name}) has a mean IAE of {best_iae:.1f} m·s. Picking the "
        f"best candidate for each episode in hindsight reaches {per_ep:.3f}× that "
        f"({_adm_oracle(h['iae']):.3f}× among the admissible candidates only); the best per-regime tuning "
        f"({best_reg['split'][12:]}) reaches {best_reg['ratio']:.3f}× in-sample and "
        f"{best_cv['cv_ratio']:.3f}× cross-validated ({best_cv['split'][12:]}). Against the tuned vector "
        f"(mean IAE {tuned_iae:.1f} m·s, the RL-SMC's reference) the oracle is {h['iae'][1]['value'] / tuned_iae:.3f}× "
        f"and the best fixed vector {best_iae / tuned_iae:.3f}×.",
        "",
        "| choice | mean IAE [m·s] | × best fixed | × best fixed, 2-fold CV |",
        "|---|---:|---:|---:|",
        *[f"| {r['split']} | {_f(r['value'], 1)} | {_f(r['ratio'])} | {_f(r['cv_ratio'])} |" for r in h["iae"]],
        "",
        "## Steady-window RMSE",
        "",
        "| choice | mean steady RMSE [m] | × best fixed | × best fixed, 2-fold CV |",
        "|---|---:|---:|---:|",
        *[f"| {r['split']} | {_f(r['value'], 4)} | {_f(r['ratio'])} | {_f(r['cv_ratio'])} |" for r in h["rmse_ss"]],
        "",
        "By sea state (tuned = the IAE-tuned vector; best overall = the admissible vector best on steady RMSE over "
        "all episodes; best for this sea state: among the admissible vectors):",
        "",
        "| sea state | episodes | tuned [m] | best fixed overall [m] | best fixed for this sea state [m] | "
        "per-episode oracle [m] | oracle / tuned | oracle, admissible only [m] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
        *[
            f"| {r['sea_state']} | {r['episodes']} | {_f(r['tuned'], 4)} | {_f(r['best_fixed_overall'], 4)} | "
            f"{_f(r['best_fixed_this_sea_state'], 4)} | {_f(r['oracle'], 4)} | {_f(r['oracle'] / r['tuned'])} | "
            f"{_f(r['oracle_admissible'], 4)} |"
            for r in h["by_sea"]
        ],
        "",
    ]
    if rough:
        o = np.mean([r["oracle"] for r in rough])
        oa = np.mean([r["oracle_admissible"] for r in rough])
        t = np.mean([r["tuned"] for r in rough])
        b = np.mean([r["best_fixed_this_sea_state"] for r in rough])
        lines += [
            f"In sea states ≥ 3 (mean over the sea states present) the per-episode oracle's steady RMSE is "
            f"{o / t:.3f}× the tuned vector's ({oa / t:.3f}× among the admissible candidates only), and the best "
            f"admissible fixed vector for each sea state {b / t:.3f}×.",
            "",
        ]
    lines += [
        "## Which gains matter",
        "",
        f"Change of the mean over episodes when one gain's action moves by ∓{h['delta']} around the tuned vector "
        "(others fixed; percent change of the tuned vector's mean, on the episodes neither loses):",
        "",
        "| gain | a tuned | IAE, a−δ [%] | IAE, a+δ [%] | steady RMSE, a−δ [%] | steady RMSE, a+δ [%] |",
        "|---|---:|---:|---:|---:|---:|",
        *[
            f"| {r['gain']} | {r['a_tuned']:+.2f} | {_f(r['iae-'], 1)}{dag(r, '-')} | "
            f"{_f(r['iae+'], 1)}{dag(r, '+')} | {_f(r['rmse_ss-'], 1)}{dag(r, '-')} | "
            f"{_f(r['rmse_ss+'], 1)}{dag(r, '+')} |"
            for r in sens
        ],
        "",
        *(
            ["† this perturbation is not admissible (it breaks the paper-scenario constraint).", ""]
            if any(dag(r, sg) for r in sens for sg in "-+")
            else []
        ),
        f"Gains whose ±δ change moves mean IAE by at least 1 %: {', '.join(matter) or 'none'}; steady RMSE by at "
        f"least 5 %: {', '.join(matter_r) or 'none'}. An RL action set should hold these; the others barely change "
        "the outcome and would only add exploration noise."
        + (
            f" At the tuned vector {', '.join(h['constraint_active'])} "
            f"{'is' if len(h['constraint_active']) == 1 else 'are'} held by a stability constraint (the bandwidth "
            "cap k/√C raises C, L·dt ≤ 0.5 caps the observer gains): raising their action has no effect."
            if h["constraint_active"]
            else ""
        ),
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "headroom.md", out / "headroom.csv", out / "headroom_by_sea_state.csv", out / "sensitivity.csv"]
    paths.append(out / "candidates.csv")
    cand = [
        {
            "label": lb,
            "candidate": describe(lb, h["gain_names"], h["delta"]),
            "admissible": bool(h["admissible"][i]),
            **{f"paper_rmse_{name}": float(h["paper_rmse"][i, j]) for j, name in enumerate(PAPER_CHECK)},
            "mean_iae": float(M["iae"][i].mean()),
            "mean_rmse_ss": float(M["rmse_ss"][i].mean()),
            "lost": int(M["lost"][i].sum()),
            **{f"a_{g}": float(x) for g, x in zip(h["gain_names"], h["actions"][i])},
        }
        for i, lb in enumerate(h["labels"])
    ]
    atomic_write_text(paths[0], "\n".join(lines))
    atomic_write_text(paths[1], _csv(rows))
    atomic_write_text(paths[2], _csv(h["by_sea"]))
    atomic_write_text(paths[3], _csv(h["sensitivity"]))
    atomic_write_text(paths[4], _csv(cand))
    return paths


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="headroom",
        description="Measure the headroom of a per-episode or per-regime gain choice over the best fixed gains, "
        "and the sensitivity to each gain, on validation episodes (200000+, usv_gym.seeds). Writes headroom.md, "
        "headroom.csv and sensitivity.csv (atomically). Errors are one line, exit status 2.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--episodes", type=int, default=50, help="validation episodes (seeds 200000, 200001, ...)")
    p.add_argument("--tuned", type=Path, default=TUNED_PATH, help="tuned_gains.json of the tuned vector")
    p.add_argument(
        "--run", type=Path, default=DEFAULT_RUN, help="tuner run directory whose history.json adds CMA-ES candidates"
    )
    p.add_argument("--history", type=int, default=24, help="best distinct CMA-ES members added as candidates")
    p.add_argument("--random", type=int, default=12, help="random perturbations of the tuned vector (σ = delta)")
    p.add_argument("--delta", type=float, default=0.25, help="perturbation size in action units (a ∈ [-1, 1])")
    p.add_argument("--seed", type=int, default=0, help="seed of the random perturbations")
    p.add_argument(
        "--paper-factor", type=float, default=PAPER_FACTOR,
        help="admissible candidates keep the steady RMSE on each paper scenario within this × the defaults' "
        "(the tuner's constraint); the best fixed vector and the oracles are chosen among them; 0: no check",
    )  # fmt: skip
    p.add_argument(
        "--out", type=Path, default=None,
        help="output directory (default: runs/headroom/, untracked; results/headroom/ with --update-results)",
    )  # fmt: skip
    p.add_argument(
        "--update-results", action="store_true",
        help="write the committed tables in results/headroom/ (refused with --quick or --out)",
    )  # fmt: skip
    p.add_argument("--quick", action="store_true", help="smoke run: 4 episodes, no history or random candidates")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.quick:
        args.episodes, args.history, args.random = 4, 0, 0
    try:
        if args.update_results and (args.quick or args.out is not None):
            raise UsageError("--update-results writes results/headroom/ itself: not with --quick or --out")
        out = args.out if args.out is not None else (DEFAULT_RESULTS if args.update_results else DEFAULT_SCRATCH)
        if not 2 <= args.episodes <= len(seedlib.VALIDATION):
            raise UsageError(f"--episodes must be in [2, {len(seedlib.VALIDATION)}], got {args.episodes}")
        if args.history < 0 or args.random < 0:
            raise UsageError("--history and --random must be >= 0")
        if not (math.isfinite(args.paper_factor) and (args.paper_factor == 0 or args.paper_factor >= 1)):
            raise UsageError(f"--paper-factor must be 0 (no check) or >= 1, got {args.paper_factor}")
        if not (math.isfinite(args.delta) and 0 < args.delta <= 1):
            raise UsageError(f"--delta must be in (0, 1], got {args.delta}")
        if not args.tuned.is_file():
            raise UsageError(f"--tuned {args.tuned} not found; run python -m agents.tune_fixed first")
        try:
            h = headroom(
                args.episodes, args.tuned, args.run, args.history, args.random, args.delta, args.seed,
                paper_factor=args.paper_factor,
            )  # fmt: skip
        except (KeyError, ValueError) as exc:
            raise UsageError(f"{args.tuned}: {one_line(exc)}") from None
        paths = write_report(h, out)
    except UsageError as exc:
        print(f"headroom: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"headroom: error: cannot write {exc.filename or args.out or DEFAULT_SCRATCH}: "
            f"{one_line(exc.strerror or exc)}",
            file=sys.stderr,
        )
        return 2
    r = h["iae"]
    print(
        f"{paths[0]}: per-episode oracle {r[1]['ratio']:.3f}× the best fixed vector's IAE "
        f"({len(h['labels'])} candidates × {args.episodes} episodes in {h['wall_time_s']} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
