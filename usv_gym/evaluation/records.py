"""Per-episode records: one dict per (scenario, controller, seed), the rows of ``metrics.csv`` and of the
chunk files, with the keys :data:`RECORD_KEYS` in column order."""

from __future__ import annotations

import math

from usv_gym.cli import one_line
from usv_gym.metrics import METRIC_NAMES, summarize

__all__ = ["RECORD_KEYS", "episode_record", "failed_record", "run_records", "uses_sea_state"]

# one per-episode record (a chunk row, a metrics.csv row), in column order
RECORD_KEYS = ("scenario", "controller", "seed", "vessel", "sea_state", "lost", *METRIC_NAMES, "error")


def uses_sea_state(sc) -> bool:
    """Whether the scenario's disturbance depends on the sea state ("paper" and "none" do not)."""
    d = sc.disturbance
    names = d.split("+") if isinstance(d, str) else d
    return not (isinstance(names, (list, tuple)) and set(names) <= {"paper", "none"})


def episode_record(sc, controller: str, seed: int, sea_state, lost: bool, metrics: dict, error: str = "") -> dict:
    """One per-episode record, keys in :data:`RECORD_KEYS` order (the metrics.csv columns)."""
    ss = int(sea_state) if sea_state is not None and uses_sea_state(sc) else None
    return {
        "scenario": sc.name,
        "controller": controller,
        "seed": int(seed),
        "vessel": sc.vessel_params.name,
        "sea_state": ss,
        "lost": bool(lost),
        **{k: float(metrics[k]) for k in METRIC_NAMES},
        "error": error,
    }


def run_records(run, threshold: float) -> list[dict]:
    """Per-episode records of a finished :class:`~usv_gym.evaluation.runner.Run`, in controller, then seed
    order: metrics (NaN steady window for episodes lost before it; ``threshold`` [m] for t_c), vessel, sea
    state and whether the episode was lost (terminated before the horizon)."""
    rows = []
    for ci, nm in enumerate(run.names):
        for si, seed in enumerate(run.seeds):
            j = run.row(ci, si)
            m = summarize(run.trajectory(ci, si), threshold=threshold)
            rows.append(episode_record(run.scenario, nm, seed, run.sea_state[j], run.terminated[j], m))
    return rows


def failed_record(sc, controller: str, seed: int, exc: BaseException) -> dict:
    """The record of an episode whose controller (or the env, on its output) raised: lost, every metric NaN."""
    return episode_record(sc, controller, seed, None, True, dict.fromkeys(METRIC_NAMES, math.nan), _error_text(exc))


def _error_text(exc: BaseException) -> str:
    return one_line(exc)[:500]
