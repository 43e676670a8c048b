"""The fixed-gain tuner (CMA-ES, agents.tune_fixed), the wide gain box and the headroom tool."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from agents import headroom as hr
from agents import tune_fixed as tf
from agents.gain_tuning import WIDE_LOG_RANGE, GainTuningCore, log_range

ENV = {"scenario": "random", "base_controller": "aismc-ndo", "c": "wide", "horizon": 20.0, "steady_from": 10.0}


def test_wide_box_keeps_the_defaults_at_zero_and_reaches_k_x32():
    narrow, wide = GainTuningCore(2, scenario="random"), GainTuningCore(2, scenario="random", c="wide")
    for core in (narrow, wide):
        core.schedule.reset_rows([0, 1])
    np.testing.assert_array_equal(wide.schedule.theta(), narrow.schedule.theta())  # a = 0: the defaults, bitwise
    assert isinstance(narrow.schedule.c, float) and narrow.schedule.c == math.log(2.0)
    names = list(wide.gain_names)
    a = np.zeros((2, len(names)))
    a[:, names.index("k")] = 1.0
    wide.schedule.set_fixed(a)
    th, th0 = wide.schedule.theta()[0], wide.schedule.theta0
    assert th[names.index("k")] == pytest.approx(32 * th0[names.index("k")])
    # the bandwidth cap k/√C ≤ 1.34 × default raised C, far beyond its own box (×8)
    bw0 = th0[names.index("k")] / math.sqrt(th0[names.index("C")])
    assert th[names.index("k")] / math.sqrt(th[names.index("C")]) == pytest.approx(1.34 * bw0)
    assert np.exp(WIDE_LOG_RANGE["k"]) >= 8
    np.testing.assert_array_equal(log_range({"k": 1.0}, names)[1:], math.log(2.0))
    for bad, word in (("huge", "default"), ({"zz": 1.0}, "zz"), ({"k": -1.0}, "c values"), (0.0, "c must")):
        with pytest.raises(ValueError, match=word):
            log_range(bad, names)


def test_paired_ratio_closed_form():
    y = np.arange(1.0, 21.0)
    r, lo, hi = tf.paired_ratio(2 * y, y)
    assert r == pytest.approx(2.0) and lo == pytest.approx(2.0) and hi == pytest.approx(2.0)
    r, lo, hi = tf.paired_ratio(y + np.random.default_rng(0).normal(0, 1, 20), y)
    assert lo < r < hi


def test_tuner_smoke_resume_and_result(tmp_path):
    run = tmp_path / "run"
    res = tf.tune(run, n_episodes=4, generations=2, popsize=4, seed=1, env_kwargs=ENV, validation_episodes=2,
                  progress=False)  # fmt: skip
    hist = json.loads((run / "history.json").read_text())
    assert len(hist["gens"]) == 2 and all(len(g["x"]) == 4 for g in hist["gens"])
    # the result is the best member of the constrained objective (return − paper penalty), and re-evaluating it on
    # the same episodes gives its return and its paper-scenario RMSE
    score = [(r - p, r) for g in hist["gens"] for r, p in zip(g["return"], g["penalty"])]
    best = max(score)
    assert res["objective_mean_return"] == best[1] and res["objective_penalty"] == pytest.approx(best[1] - best[0])
    again = tf.episode_returns(np.array([res["action"]]), tf.seedlib.tuner_seeds(4), ENV)[0].mean()
    assert again == pytest.approx(best[1], rel=1e-12)
    pc = res["paper_constraint"]
    assert pc["scenarios"] == ["paper-line", "paper-sine"] and pc["factor"] == tf.PAPER_FACTOR
    np.testing.assert_allclose(tf.paper_steady_rmse([res["action"]], ENV)[0], pc["rmse_tuned_m"], rtol=1e-12)
    # gains = θ0·exp(c·a) after the constraints
    core = GainTuningCore(1, **ENV)
    raw = core.schedule.theta0 * np.exp(core.schedule.c * np.asarray(res["action"]))
    names = res["gain_names"]
    for j, g in enumerate(names):
        if g not in res["constraint_active"]:
            assert res["gains"][g] == pytest.approx(raw[j])
    assert res["interior"] == (res["max_abs_action"] < tf.INTERIOR_MARGIN)
    assert {"iae_ratio_tuned_over_default", "episodes"} <= set(res["validation"])
    assert res["validation"]["episodes"] == [200_000, 200_001]
    # resumable: one generation more continues the same CMA-ES state and keeps the history
    res3 = tf.tune(run, n_episodes=4, generations=3, popsize=4, seed=1, env_kwargs=ENV, validation_episodes=0,
                   resume=True, progress=False)  # fmt: skip
    hist3 = json.loads((run / "history.json").read_text())
    assert len(hist3["gens"]) == 3 and hist3["gens"][:2] == hist["gens"] and res3["generations"] == 3
    assert pickle.loads((run / "checkpoint.pkl").read_bytes())["es"].countiter == 3
    with pytest.raises(tf.UsageError, match="already holds"):
        tf.tune(run, n_episodes=4, generations=1, env_kwargs=ENV, progress=False)
    with pytest.raises(tf.UsageError, match="same settings"):
        tf.tune(run, n_episodes=5, generations=4, popsize=4, seed=1, env_kwargs=ENV, resume=True, progress=False)


def test_paper_constraint_catches_gains_that_lose_the_paper_sine():
    """The default gains track both of the paper's set-ups (steady RMSE far below L/32 = 1 m); a closing speed
    k × 6 at the bandwidth cap drives the paper sine's heading loop into a saturated limit cycle (metres of error).
    The penalty is 0 inside the bound and PAPER_PENALTY per unit of log-excess above it."""
    core = GainTuningCore(1, **tf.DEFAULT_ENV)
    names = list(core.gain_names)
    a = np.zeros((2, len(names)))
    a[1, names.index("k")] = math.log(6.0) / core.schedule.c[names.index("k")]
    a[1, names.index("C")] = 1.0  # C as high as the box allows: the cap k/√C binds either way
    rmse = tf.paper_steady_rmse(a, tf.DEFAULT_ENV)
    assert rmse.shape == (2, 2) and np.all(rmse[0] < 0.05)
    assert rmse[1, 1] > 1.0  # paper-sine lost
    pen = tf.paper_penalty(rmse, rmse[0], 2.0)
    assert pen[0] == 0.0 and pen[1] >= tf.PAPER_PENALTY * math.log(rmse[1, 1] / (2.0 * rmse[0, 1]))
    np.testing.assert_allclose(
        tf.paper_penalty(np.array([[4.0, 1.0]]), np.array([1.0, 1.0]), 2.0), [tf.PAPER_PENALTY * math.log(2.0)]
    )
    assert tf.paper_penalty(rmse, rmse[0], 0.0).tolist() == [0.0, 0.0]  # factor 0: no constraint


def test_cli_never_touches_the_shipped_gains_without_install(tmp_path, monkeypatch, capsys):
    shipped = tmp_path / "pretrained" / "tuned_gains.json"
    shipped.parent.mkdir()
    shipped.write_text('{"gains": {}}')
    monkeypatch.setattr(tf, "TUNED_PATH", shipped)
    # writing the run into the shipped file's place is refused
    code = tf.main(["--out", str(tmp_path), "--name", "pretrained", "--episodes", "2", "--generations", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--install" in err[0] and shipped.read_text() == '{"gains": {}}'
    tiny = ["--out", str(tmp_path / "runs"), "--episodes", "2", "--generations", "1", "--popsize", "2"]
    tiny += ["--validation-episodes", "0", "--no-progress", "--scenario", "paper-line"]
    assert tf.main(tiny) == 0
    out = next((tmp_path / "runs").iterdir()) / "tuned_gains.json"
    assert out.is_file() and shipped.read_text() == '{"gains": {}}'  # the run is written, the shipped gains kept
    assert tf.main([*tiny, "--resume", "--install"]) == 0
    assert json.loads(shipped.read_text()) == json.loads(out.read_text())
    assert tf.main([*tiny, "--episodes", "0"]) == 2 and "--episodes must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        tf.main([*tiny, "--bounds", "huge"])
    assert exc.value.code == 2 and "--bounds" in capsys.readouterr().err


def test_oracle_table_closed_form():
    M = np.array([[1.0, 3.0], [3.0, 1.0]])  # each candidate is best on one episode
    rows = hr.oracle_table(M, {"split": np.array(["a", "b"])})
    assert rows[0]["value"] == 2.0 and rows[1]["ratio"] == 0.5
    assert rows[2]["ratio"] == 0.5  # in-sample: each regime gets its own best candidate
    assert rows[2]["cv_ratio"] == 1.0  # cross-validated: a regime unseen in the fitting half falls back to fixed
    # the oracle and in-sample regime choices can never be worse than the single best fixed vector
    R = np.random.default_rng(0).uniform(1, 2, (7, 30))
    rows = hr.oracle_table(R, {"g": np.arange(30) % 3})
    assert rows[1]["ratio"] <= 1 and rows[2]["ratio"] <= 1 and rows[1]["ratio"] <= rows[2]["ratio"]


def test_headroom_quick_writes_tables_generated_from_the_numbers(tmp_path):
    tuned = tmp_path / "tuned.json"
    names = list(GainTuningCore(1, **ENV).gain_names)
    a = np.zeros(len(names))
    a[0] = 0.5
    tuned.write_text(json.dumps({"env_kwargs": ENV, "gain_names": names, "action": a.tolist()}))
    assert hr.main(["--quick", "--tuned", str(tuned), "--run", str(tmp_path / "none"), "--out", str(tmp_path)]) == 0
    md = (tmp_path / "headroom.md").read_text()
    rows = list(__import__("csv").DictReader(open(tmp_path / "headroom.csv")))
    oracle = next(r for r in rows if r["metric"] == "iae" and r["split"].startswith("per-episode"))
    assert float(oracle["ratio"]) <= 1.0 and f"{float(oracle['ratio']):.3f}×" in md
    sens = list(__import__("csv").DictReader(open(tmp_path / "sensitivity.csv")))
    assert [r["gain"] for r in sens] == names and "seeds 200000–200003" in md


def _evaluate_rows(tmp_path, seeds: str, controllers: str, chunk: int) -> tuple[dict, dict]:
    """(this code's rows, the committed results/random/metrics.csv rows) for ``seeds`` × ``controllers``."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "ev"
    cmd = [sys.executable, str(root / "evaluate.py"), "--scenarios", "random", "--seeds", seeds, "--chunk-size"]
    cmd += [str(chunk), "--controllers", controllers, "--no-figures", "--no-study", "--quiet", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, cwd=root)
    assert res.returncode == 0, res.stderr[-2000:]
    got = {tuple(line.split(",")[1:3]): line for line in (out / "metrics.csv").read_text().splitlines()[1:]}
    want = {}
    for line in (root / "results" / "random" / "metrics.csv").read_text().splitlines()[1:]:
        key = tuple(line.split(",")[1:3])
        if key in got:
            want[key] = line
    assert len(want) == len(got) > 0
    return got, want


def test_default_gain_env_is_unchanged_smoke(tmp_path):
    """Two held-out episodes: AISMC-NDO rows byte for byte; RL-SMC rows to 6 digits (its policy runs as a batch of
    the chunk's episodes, and torch's matmul rounds differently for another batch size: the slow test below
    reproduces the committed chunk exactly)."""
    got, want = _evaluate_rows(tmp_path, "100200-100201", "rl-smc,aismc-ndo", 2)
    for key, line in want.items():
        if key[0] == "aismc-ndo":
            assert got[key] == line
        else:
            a, b = got[key].split(",")[6:16], line.split(",")[6:16]
            np.testing.assert_allclose(np.array(a, float), np.array(b, float), rtol=1e-5)


@pytest.mark.slow
def test_default_gain_env_is_unchanged_rl_smc_rows_reproduce(tmp_path):
    """The shipped policy runs on the default box (c = ln 2, a float): the committed RL-SMC rows of the first
    chunk of results/random (33 seeds: 5 controllers × 6000 steps per chunk) reproduce byte for byte."""
    got, want = _evaluate_rows(tmp_path, "100200-100232", "rl-smc", 33)
    assert got == want


def test_start_action_inverts_the_box():
    core = GainTuningCore(1, **ENV)
    a = np.linspace(-0.9, 0.9, len(core.gain_names))
    gains = dict(zip(core.gain_names, (core.schedule.theta0 * np.exp(core.schedule.c * a)).tolist()))
    np.testing.assert_allclose(tf.start_action({"gains": gains}, core), a, atol=1e-12)
    gains["k"] *= 1e6  # outside the box: clipped to its bound
    assert tf.start_action({"gains": gains}, core)[list(core.gain_names).index("k")] == 1.0
    with pytest.raises(tf.UsageError, match="no gains"):
        tf.start_action({"gains": {"k": 1.0}}, core)


def test_headroom_writes_the_committed_tables_only_when_asked(tmp_path, monkeypatch, capsys):
    """Without --out a run goes to runs/headroom/ (untracked); results/headroom/ only with --update-results,
    which refuses --quick and --out (a smoke run must never replace the committed tables)."""
    monkeypatch.setattr(hr, "DEFAULT_RESULTS", tmp_path / "results" / "headroom")
    monkeypatch.setattr(hr, "DEFAULT_SCRATCH", tmp_path / "runs" / "headroom")
    tuned = tmp_path / "tuned.json"
    names = list(GainTuningCore(1, **ENV).gain_names)
    tuned.write_text(json.dumps({"env_kwargs": ENV, "gain_names": names, "action": [0.0] * len(names)}))
    common = ["--tuned", str(tuned), "--run", str(tmp_path / "none")]
    assert hr.main(["--quick", *common]) == 0
    assert (tmp_path / "runs" / "headroom" / "headroom.md").is_file()
    assert not (tmp_path / "results").exists()
    for extra in (["--quick"], ["--out", str(tmp_path / "x")]):
        assert hr.main([*extra, "--update-results", *common]) == 2
        assert "--update-results" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()


def test_headroom_chooses_only_among_candidates_that_keep_the_paper_scenarios(tmp_path, monkeypatch):
    """The best fixed vector and the oracle come from the admissible candidates: the unconstrained best vector,
    made to break the paper scenarios, is excluded, and the report and candidates.csv say so."""
    tuned = tmp_path / "tuned.json"
    names = list(GainTuningCore(1, **ENV).gain_names)
    a = np.zeros(len(names))
    a[0] = 0.5
    tuned.write_text(json.dumps({"env_kwargs": ENV, "gain_names": names, "action": a.tolist()}))
    kw = dict(n_episodes=2, tuned_path=tuned, run_dir=None, n_history=0, n_random=0)
    free = hr.headroom(**kw, paper_factor=0.0)
    assert free["admissible"].all()
    best = free["best_iae_label"]
    i_best = free["labels"].index(best)
    real = hr.paper_steady_rmse

    def rigged(actions, env_kwargs=None):  # the real measure, with the free best made 10x the defaults' bound
        out = real(actions, env_kwargs)
        out[i_best] = 10.0 * 2.0 * out[free["labels"].index("default")]
        return out

    monkeypatch.setattr(hr, "paper_steady_rmse", rigged)
    h = hr.headroom(**kw, paper_factor=2.0)
    assert not h["admissible"][i_best] and h["best_iae_label"] != best
    M = h["matrix"]["iae"]
    adm = np.flatnonzero(h["admissible"])
    assert h["iae"][0]["value"] == pytest.approx(M[adm].mean(axis=1).min())  # best fixed: among the admissible
    assert h["iae"][1]["value"] == pytest.approx(M.min(axis=0).mean())  # the oracle may pick any candidate
    assert h["iae"][2]["split"].endswith("admissible only")
    assert h["iae"][2]["value"] == pytest.approx(M[adm].min(axis=0).mean())
    assert h["iae"][0]["value"] > free["iae"][0]["value"] and h["iae"][1]["ratio"] < free["iae"][1]["ratio"]
    hr.write_report(h, tmp_path / "out")
    md = (tmp_path / "out" / "headroom.md").read_text()
    assert f"Admissible candidates: {len(adm)} of {len(h['labels'])}" in md
    listed = md.split("Not admissible:")[1].split("(`candidates.csv`)")[0]
    assert (best if best in ("tuned", "default") else hr.describe(best, names, h["delta"])[7:]) in listed
    rows = list(__import__("csv").DictReader(open(tmp_path / "out" / "candidates.csv")))
    assert [r["admissible"] == "True" for r in rows] == h["admissible"].tolist()
    with pytest.raises(ValueError, match="paper_factor"):
        hr.headroom(**kw, paper_factor=0.5)
