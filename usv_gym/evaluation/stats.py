"""Statistics over per-episode records: means per scenario × controller, the Student-t summary of
``summary.csv`` and paired bootstrap ratios between two controllers on the same episodes.

NaN (an empty steady window, a failed controller) is always left out and counted; ∞ (t_conv of an episode
that never converged) is kept where a mean can hold it and counted where it cannot."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from usv_gym.metrics import METRIC_NAMES

__all__ = ["BOOTSTRAP_RESAMPLES", "paired", "ratio_ci", "scenario_means", "summary_rows"]

BOOTSTRAP_RESAMPLES = 2000  # paired bootstrap resamples (generator seed 0: reproducible)


def scenario_means(rows: Sequence[dict], scenario: str, controller: str) -> dict | None:
    """Mean of every metric over the episodes of (``scenario``, ``controller``), NaN left out, ∞ kept for
    t_conv (any episode that never converged makes the mean ∞); ``n`` episodes, ``lost`` of them lost,
    ``no_steady`` with an empty steady window. None if there is no such episode."""
    sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == controller]
    if not sel:
        return None
    out = {}
    for k in METRIC_NAMES:  # NaN (no steady window, failed controller) excluded; ∞ (never converged) kept
        vals = np.array([r[k] for r in sel], dtype=float)
        vals = vals[~np.isnan(vals)]
        if not vals.size:
            out[k] = math.nan
        else:
            out[k] = float(np.mean(vals)) if np.all(np.isfinite(vals)) else (math.inf if k == "t_conv" else math.nan)
    out["n"] = len(sel)
    out["lost"] = sum(bool(r["lost"]) for r in sel)
    out["no_steady"] = sum(math.isnan(r["rmse_ss"]) for r in sel)
    return out


def summary_rows(rows: Sequence[dict]) -> list[dict]:
    """Mean, standard deviation and 95 % confidence interval (Student t) of every metric per scenario × controller.

    ``n`` episodes, ``n_lost`` of them lost (terminated before the horizon). Only finite values enter the
    statistics (``n_finite`` of them): NaN (``n_nan``: an empty steady window, a failed controller) and ∞
    (t_conv when an episode never converges: ``n - n_finite - n_nan``) are excluded explicitly; the median
    is over the non-NaN values."""
    from scipy import stats

    out = []
    keys = list(dict.fromkeys((r["scenario"], r["controller"]) for r in rows))
    for sc, nm in keys:
        sel = [r for r in rows if r["scenario"] == sc and r["controller"] == nm]
        n_lost = sum(bool(r["lost"]) for r in sel)
        for k in METRIC_NAMES:
            v = np.array([r[k] for r in sel], dtype=float)
            f = v[np.isfinite(v)]
            known = v[~np.isnan(v)]
            n = len(f)
            mean = float(f.mean()) if n else float("nan")
            sd = float(f.std(ddof=1)) if n > 1 else float("nan")
            half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else float("nan")
            out.append(
                {
                    "scenario": sc,
                    "controller": nm,
                    "metric": k,
                    "n": len(v),
                    "n_lost": n_lost,
                    "n_finite": n,
                    "n_nan": int(np.isnan(v).sum()),
                    "mean": mean,
                    "std": sd,
                    "ci95_low": mean - half,
                    "ci95_high": mean + half,
                    "median": float(np.median(known)) if len(known) else float("nan"),
                }
            )
    return out


# RL-SMC's targets on held-out episodes (metric, episodes, reference, largest ratio RL-SMC / reference):
# "all" or "rough" (sea state ≥ ROUGH_MIN); reference "tuned" (the fixed gains the residual acts on) or "default".
# For the IAE against the tuned gains the 95 % interval's upper end must also be below 1.
ROUGH_MIN = 3
RL_TARGETS = (
    ("iae", "all", "tuned", 0.97),
    ("rmse_ss", "rough", "tuned", 0.90),
    ("chattering_r", "all", "tuned", 1.10),
    ("chattering_u", "all", "tuned", 1.10),
    ("iae", "all", "default", 0.80),
)


def target_met(metric: str, ref: str, limit: float, ratio: float, hi: float) -> bool:
    """Whether a ratio (with its interval's upper end ``hi``) meets its RL-SMC target (:data:`RL_TARGETS`)."""
    ok = math.isfinite(ratio) and ratio <= limit
    return ok and (hi < 1.0 if (metric, ref) == ("iae", "tuned") else True)


def paired(rows: Sequence[dict], sc: str, a: str, b: str, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed values of ``metric`` for controllers ``a`` and ``b`` on the same episodes of scenario ``sc``
    (the seeds both ran, in increasing order)."""
    va = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == a}
    vb = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == b}
    seeds = common_seeds(rows, sc, a, b)
    return np.array([va[s] for s in seeds], dtype=float), np.array([vb[s] for s in seeds], dtype=float)


def common_seeds(rows: Sequence[dict], sc: str, a: str, b: str) -> list:
    """The episode seeds of scenario ``sc`` that controllers ``a`` and ``b`` both ran, in increasing order (the
    order of :func:`paired`)."""
    ran = [{r["seed"] for r in rows if r["scenario"] == sc and r["controller"] == c} for c in (a, b)]
    return sorted(ran[0] & ran[1])


def ratio_ci(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Ratio of means mean(x)/mean(y) with a 95 % paired bootstrap interval (fixed seed: reproducible);
    pairs with a non-finite member are left out; NaN if fewer than two pairs remain."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(x), (BOOTSTRAP_RESAMPLES, len(x)))
    boot = x[idx].mean(axis=1) / y[idx].mean(axis=1)
    return float(x.mean() / y.mean()), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))
