"""agents.seed_study: the multi-seed aggregates (rliable's IQM and probability of improvement, stratified
bootstrap) on episodes with known answers, and a smoke run over a real two-seed train.py --seeds group."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("rliable")

from agents import seed_study as st

ROOT = Path(__file__).resolve().parents[1]
EPISODES = list(range(200000, 200040))


def _rows(values: dict[str, np.ndarray], sea=None, metric_scale=None):
    """Per-episode rows of each policy: every metric = the policy's value on that episode (× a per-metric scale)."""
    sea = np.arange(len(EPISODES)) % 6 if sea is None else sea
    out = {}
    for name, v in values.items():
        out[name] = [
            {"seed": s, "sea_state": int(sea[j]), "lost": False,
             **{m: float(v[j]) * (metric_scale or {}).get(m, 1.0) for m in st.METRICS}}
            for j, s in enumerate(EPISODES)
        ]  # fmt: skip
    return out


def test_policies_that_are_the_tuned_gains_score_one_and_p_half():
    base = np.random.default_rng(0).uniform(1.0, 5.0, len(EPISODES))
    rows = _rows({"default": 2 * base, "tuned": base, "seed0": base, "seed1": base, "seed2": base})
    a = st.aggregate(rows, EPISODES)
    for key, v in a["aggregate"].items():
        ref = 0.5 if key.endswith("vs_default") else 1.0
        assert v["iqm_ratio"] == pytest.approx((ref, ref, ref))
        assert v["ratio_of_means"] == pytest.approx((ref, ref, ref))
    assert a["p_improvement_iae"] == pytest.approx((0.5, 0.5, 0.5))
    assert a["n_rough"] == int((np.arange(len(EPISODES)) % 6 >= 3).sum())


def test_a_uniformly_better_seed_set_and_a_mixed_one():
    rng = np.random.default_rng(1)
    base = rng.uniform(1.0, 5.0, len(EPISODES))
    better = {f"seed{k}": base * (0.9 - 0.01 * k) for k in range(5)}
    a = st.aggregate(_rows({"default": base, "tuned": base, **better}), EPISODES)
    iae = a["aggregate"]["iae_all_vs_tuned"]
    # per-episode ratios 0.90, 0.89, ..., 0.86: IQM trims a quarter at each end of the 5 × 40 scores
    assert iae["iqm_ratio"][0] == pytest.approx(np.mean([0.89, 0.88, 0.87][:3]), abs=0.006)
    assert iae["iqm_ratio"][1] <= iae["iqm_ratio"][0] <= iae["iqm_ratio"][2] < 0.9
    assert a["p_improvement_iae"][0] == 1.0
    # two seeds worse than tuned, three better, on every episode: P(improvement) = 3/5
    mixed = {f"seed{k}": base * (0.9 if k < 3 else 1.1) for k in range(5)}
    a = st.aggregate(_rows({"default": base, "tuned": base, **mixed}), EPISODES)
    assert a["p_improvement_iae"][0] == pytest.approx(0.6)
    lo, hi = a["p_improvement_iae"][1:]
    assert lo < 0.6 < hi  # the seeds are resampled: the interval has width


def test_iqm_and_probability_of_improvement_are_rliables():
    """The vectorised P(X > Y) equals rliable.metrics.probability_of_improvement (an independent implementation,
    Mann–Whitney per task), with ties and with runs of different numbers."""
    from rliable import metrics as rlm

    rng = np.random.default_rng(3)
    for nx, ny in ((5, 1), (5, 5), (3, 7)):
        x = rng.integers(0, 4, (nx, 25)).astype(float)  # many ties
        y = rng.integers(0, 4, (ny, 25)).astype(float)
        assert st.probability_of_improvement(x[None], y[None])[0] == pytest.approx(
            rlm.probability_of_improvement(x, y), abs=1e-12
        )
        assert st.probability_of_improvement(x[None], x[None])[0] == pytest.approx(0.5)
        assert st.iqm(x[None])[0] == pytest.approx(rlm.aggregate_iqm(x), abs=1e-12)


def test_stratified_bootstrap_resamples_runs_within_tasks_only():
    # every run equal on each task: any resampling of runs gives the same statistic, however tasks differ
    scores = np.tile(np.linspace(0.5, 2.0, 30), (4, 1))
    mean = lambda b: b.mean(axis=(1, 2))  # noqa: E731
    assert st.stratified_bootstrap(scores, mean) == pytest.approx((scores.mean(),) * 3)
    # runs differ: a non-degenerate interval around the point estimate, narrower with more runs
    rng = np.random.default_rng(2)
    few = rng.normal(1.0, 0.1, (3, 30))
    many = rng.normal(1.0, 0.1, (30, 30))
    f, m = st.stratified_bootstrap(few, mean), st.stratified_bootstrap(many, mean)
    assert f[1] < f[0] < f[2] and m[1] < m[0] < m[2]
    assert m[2] - m[1] < f[2] - f[1]


@pytest.fixture(scope="module")
def group(tmp_path_factory):
    from tests.test_train import TINY

    tmp = tmp_path_factory.mktemp("seeds")
    (tmp / "tiny.yml").write_text(TINY)
    res = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--no-progress", "--config", str(tmp / "tiny.yml"), "--out",
         str(tmp), "--name", "g", "--seeds", "0,1", "--eval-freq", "512", "--eval-episodes", "2"],
        capture_output=True, text=True, timeout=900, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return tmp / "g"


def test_seed_study_smoke_over_a_real_two_seed_group(group, tmp_path):
    out = tmp_path / "study"
    assert st.main([str(group), "--episodes", "3", "--out", str(out), "--backend", "serial"]) == 0
    study = json.loads((out / "study.json").read_text())
    assert study["policies"] == ["seed0", "seed1"] and study["n_episodes"] == 3
    assert study["episodes"] == [200000, 200002]  # validation, not held-out
    text = (out / "report.md").read_text()
    assert "validation episodes" in text and "200000–200002" in text
    assert (out / "training_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = (out / "episodes.csv").read_text().splitlines()
    assert len(lines) == 1 + 4 * 3  # default, tuned, two seeds × 3 episodes
    # a rerun reuses every evaluated chunk and writes the same numbers
    before = (out / "seeds.csv").read_text()
    assert st.main([str(group), "--episodes", "3", "--out", str(out), "--backend", "serial"]) == 0
    assert (out / "seeds.csv").read_text() == before
    # --skip opens a later slice of the split (a fresh held-out slice for a new protocol)
    later = tmp_path / "later"
    assert st.main([str(group), "--episodes", "2", "--skip", "5", "--out", str(later), "--backend", "serial"]) == 0
    late = json.loads((later / "study.json").read_text())
    assert late["episodes"] == [200005, 200006]
    # a quantity with fewer than two valid episodes (here: those in sea state ≥ 3) has no ratio: said, not NaN
    thin = [k for k, a in late["aggregate"].items() if a["episodes"] < 2]
    assert thin  # the case this slice exercises
    text = (later / "report.md").read_text()
    rows = {ln.split(" | ")[0][2:]: ln for ln in text.splitlines() if ln.startswith("| ")}
    for k in thin:
        assert "n/a (fewer than 2 episodes)" in rows[st._label(k)] and rows[st._label(k)].endswith("| n/a |")
    assert "nan" not in text.lower()


def test_seed_study_bad_input(tmp_path, capsys):
    assert st.main([str(tmp_path), "--episodes", "3", "--out", str(tmp_path / "o")]) == 2
    assert "no finished train.py --seeds runs" in capsys.readouterr().err
    assert st.main([str(tmp_path), "--episodes", "1"]) == 2
    assert "--episodes must be in [2," in capsys.readouterr().err
    assert st.main([str(tmp_path), "--skip", "-1"]) == 2
    assert "--skip must be in [0, 99998]" in capsys.readouterr().err
    assert st.main([str(tmp_path), "--skip", "99990", "--episodes", "20"]) == 2
    assert "--episodes must be in [2, 10]" in capsys.readouterr().err
    assert st.main([str(tmp_path), "--update-results"]) == 2
    assert "held-out" in capsys.readouterr().err
