"""evaluate.py: command line, outputs (CSV columns, report, figures), seeds parsing. Runs in a tmp directory."""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import controllers
import evaluate
from usv_gym.evaluation import ControllerRegistry, chunks
from usv_gym.evaluation.chunks import fingerprint, load_chunk
from usv_gym.scenarios import make_scenario

ROOT = Path(evaluate.__file__).resolve().parent
COLUMNS = [
    "scenario",
    "controller",
    "seed",
    "vessel",
    "sea_state",
    "lost",
    "rmse",
    "iae",
    "rmse_ss",
    "iae_ss",
    "xte_ss",
    "t_conv",
    "chattering_u",
    "chattering_r",
    "effort_u",
    "effort_r",
    "error",
]
METRICS = COLUMNS[6:-1]


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_help_explains_every_flag():
    out = subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), "--help"], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout
    for flag in (
        "--scenarios",
        "--controllers",
        "--seeds",
        "--out",
        "--set",
        "--no-figures",
        "--no-study",
        "--study-distances",
        "--quiet",
        "--chunk-size",
        "--resume",
        "--model",
        "--threshold",
        "--backend",
        "--workers",
        "--scheduler",
        "--scheduler-timeout",
    ):
        assert flag in out


def test_short_run_writes_csv_report_and_figures(tmp_path):
    out = tmp_path / "res"
    rc = evaluate.main(
        [
            "--scenarios",
            "paper-line",
            "--controllers",
            "pid,aismc-ndo,paper-literal",
            "--set",
            "horizon=60",
            "--set",
            "steady_from=40",
            "--study-distances",
            "5,50",
            "--study-headings",
            "0",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    rows = _read(out / "metrics.csv")
    assert list(rows[0]) == COLUMNS
    assert [r["controller"] for r in rows] == ["pid", "aismc-ndo", "paper-literal"]
    by = {r["controller"]: r for r in rows}
    assert float(by["aismc-ndo"]["rmse_ss"]) < float(by["pid"]["rmse_ss"])
    assert by["paper-literal"]["t_conv"] == "inf"
    report = (out / "report.md").read_text()
    assert "Table 2" in report and "fixed-time" in report and "AISMC-NDO" in report
    pngs = sorted(p.name for p in out.glob("*.png"))
    for name in (
        "fig03_paper-line_path.png",
        "fig07_paper-line_control.png",
        "fixed_time_study.png",
        "fig13_paper-line_disturbance_estimate.png",
    ):
        assert name in pngs
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_seeds_give_one_row_each_and_randomised_scenarios_differ(tmp_path):
    out = tmp_path / "r"
    evaluate.main(
        [
            "--scenarios",
            "random",
            "--controllers",
            "smc",
            "--seeds",
            "3,5",
            "--set",
            "horizon=20",
            "--set",
            "steady_from=10",
            "--no-figures",
            "--no-study",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    rows = _read(out / "metrics.csv")
    assert [(r["scenario"], r["seed"]) for r in rows] == [("random", "3"), ("random", "5")]
    assert rows[0]["rmse"] != rows[1]["rmse"]


def test_parse_seeds():
    assert evaluate.parse_seeds("0-3") == [0, 1, 2, 3]
    assert evaluate.parse_seeds("1,5,7") == [1, 5, 7]
    assert evaluate.parse_seeds("0-2,10") == [0, 1, 2, 10]
    with pytest.raises(argparse.ArgumentTypeError):
        evaluate.parse_seeds("5-2")
    with pytest.raises(argparse.ArgumentTypeError):
        evaluate.parse_seeds(",")


def test_bad_names_exit_with_valid_list(tmp_path, capsys):
    assert evaluate.main(["--controllers", "lqr", "--out", str(tmp_path), "--quiet"]) == 2
    assert "valid: ['pid', 'smc'" in capsys.readouterr().err
    assert evaluate.main(["--scenarios", "moon", "--out", str(tmp_path), "--quiet"]) == 2
    assert "valid: ['paper-line'" in capsys.readouterr().err
    assert evaluate.main(["--set", "horizonn=3", "--out", str(tmp_path), "--quiet"]) == 2
    assert "horizonn" in capsys.readouterr().err


def test_rl_smc_offered_exactly_when_a_policy_is_shipped_without_touching_the_global_registry():
    pre = ROOT / "agents" / "pretrained"
    shipped = (pre / "model.zip").exists() and (pre / "metadata.json").exists()
    before = dict(controllers.CONTROLLERS)
    registry = ControllerRegistry()
    assert registry.has_rl_smc is shipped
    assert ("rl-smc" in registry.names()) is shipped
    assert ("aismc-ndo-tuned" in registry.names()) is (pre / "tuned_gains.json").exists()
    assert controllers.CONTROLLERS == before and "rl-smc" not in controllers.names()


def test_comparison_mode_writes_summary_with_confidence_intervals(tmp_path):
    out = tmp_path / "cmp"
    evaluate.main(
        [
            "--scenarios",
            "random",
            "--seeds",
            "100000-100003",
            "--controllers",
            "pid,aismc-ndo",
            "--set",
            "horizon=40",
            "--set",
            "steady_from=20",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    summary = _read(out / "summary.csv")
    iae = {r["controller"]: r for r in summary if r["metric"] == "iae"}
    assert set(iae) == {"pid", "aismc-ndo"}
    rows = [r for r in _read(out / "metrics.csv") if r["controller"] == "pid"]
    vals = np.array([float(r["iae"]) for r in rows])
    assert float(iae["pid"]["mean"]) == pytest.approx(vals.mean(), rel=1e-5)
    assert float(iae["pid"]["ci95_low"]) < vals.mean() < float(iae["pid"]["ci95_high"])
    assert (out / "random_boxplots.png").exists()
    report = (out / "report.md").read_text()
    assert "Comparison over episodes" in report and "Table 2" not in report


class _Wrapped:
    """A protocol-only controller (not a controllers.Controller), like the RL-SMC wrapper."""

    def __init__(self, vessel):
        import controllers

        self.inner = controllers.make("aismc-ndo", vessel)
        self.gains = self.inner.gains

    def reset(self, n=1):
        self.inner.reset(n)

    def __call__(self, state, reference, dt):
        return self.inner(state, reference, dt)

    def applied(self, tau):
        self.inner.applied(tau)

    @property
    def signals(self):
        return self.inner.signals


def test_registered_protocol_controller_is_evaluated(tmp_path, monkeypatch):
    monkeypatch.setitem(controllers.CONTROLLERS, "wrapped", lambda vessel, **kw: _Wrapped(vessel))
    out = tmp_path / "w"
    evaluate.main(
        [
            "--scenarios",
            "paper-line",
            "--controllers",
            "aismc-ndo,wrapped",
            "--set",
            "horizon=30",
            "--set",
            "steady_from=20",
            "--no-study",
            "--no-figures",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    rows = _read(out / "metrics.csv")
    assert [r["controller"] for r in rows] == ["aismc-ndo", "wrapped"]
    assert rows[0]["rmse"] == rows[1]["rmse"]  # the same law behind the protocol gives the same run


# ------------------------------------------------------------------------------------------ bad input
def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("evaluate.py: error: "), err
    return lines[0]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--controllers", "lqr"], "unknown controller(s) ['lqr']; valid"),
        (["--scenarios", "moon"], "unknown scenario(s) ['moon']; valid"),
        (["--set", "horizonn=3"], "horizonn"),
        (["--set", "horizon=-1"], "horizon must be"),
        (["--set", "initial_state=5"], "initial_state must be"),
        (["--set", "horizon=30"], "steady_from = 100 s is beyond the horizon 30 s"),
        (["--set", "dt"], "--set expects FIELD=VALUE"),
        (["--seeds", "abc"], "argument --seeds"),
        (["--seeds", "5-2"], "is empty"),
        (["--chunk-size", "0"], "argument --chunk-size"),
        (["--threshold", "-1"], "argument --threshold"),
        (["--study-distances", "a,b"], "argument --study-distances"),
        (["--no-such-flag"], "unrecognized arguments"),
        (["--model", "/nonexistent/model.zip"], "--model"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, needle):
    try:
        rc = evaluate.main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    except SystemExit as exc:  # argparse errors exit from parse_args
        rc = exc.code
    assert rc == 2
    assert needle in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "o" / "metrics.csv").exists()


def _evaluate_cli(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), *args], capture_output=True, text=True, timeout=600, cwd=cwd
    )


def test_cli_bad_flag_and_corrupt_model_exit_2_in_a_real_process(tmp_path):
    res = _evaluate_cli("--seeds", "x-y", "--out", str(tmp_path / "a"))
    assert res.returncode == 2 and "argument --seeds" in _one_error_line(res.stderr)
    pol = tmp_path / "policy"
    pol.mkdir()
    pre = ROOT / "agents" / "pretrained"
    if not (pre / "metadata.json").exists():
        pytest.skip("no shipped policy metadata to build a corrupt copy from")
    (pol / "metadata.json").write_text((pre / "metadata.json").read_text())
    (pol / "model.zip").write_bytes(b"PK\x03\x04 this is not a zip archive")
    res = _evaluate_cli("--model", str(pol), "--controllers", "rl-smc", "--out", str(tmp_path / "b"), "--quiet")
    assert res.returncode == 2
    assert "not a loadable SB3 PPO model" in _one_error_line(res.stderr)


@pytest.mark.parametrize(
    "content, needle",
    [
        ("{not json", "is corrupt"),
        ('{"vessel": "djp-monohull"}', "is corrupt"),  # no gains
        ('{"gains": {"k": -1.0}}', "AISMCGains.k must be"),
        ('{"gains": {"kk": 1.0}}', "unknown AISMCGains field"),
    ],
)
def test_corrupt_tuned_gains_exit_2_only_when_used(tmp_path, monkeypatch, capsys, content, needle):
    monkeypatch.setattr(controllers, "CONTROLLERS", dict(controllers.CONTROLLERS))
    pre = tmp_path / "pretrained"
    pre.mkdir()
    (pre / "tuned_gains.json").write_text(content)
    monkeypatch.setattr(evaluate, "PRETRAINED", pre)
    common = ["--scenarios", "paper-line", "--set", "horizon=5", "--set", "steady_from=2", "--no-figures", "--no-study"]
    common += ["--quiet"]
    rc = evaluate.main([*common, "--controllers", "aismc-ndo-tuned", "--out", str(tmp_path / "a")])
    assert rc == 2 and needle in _one_error_line(capsys.readouterr().err)
    # a run that does not use the tuned gains is not blocked by them
    assert evaluate.main([*common, "--controllers", "pid", "--out", str(tmp_path / "b")]) == 0


def test_corrupt_shipped_policy_exits_2(tmp_path, monkeypatch, capsys):
    pre_real = ROOT / "agents" / "pretrained"
    if not (pre_real / "metadata.json").exists():
        pytest.skip("no shipped policy metadata to build a corrupt copy from")
    monkeypatch.setattr(controllers, "CONTROLLERS", dict(controllers.CONTROLLERS))
    pre = tmp_path / "pretrained"
    pre.mkdir()
    (pre / "metadata.json").write_text((pre_real / "metadata.json").read_text())
    (pre / "model.zip").write_bytes(b"truncated")
    monkeypatch.setattr(evaluate, "PRETRAINED", pre)
    rc = evaluate.main(
        ["--scenarios", "paper-line", "--set", "horizon=5", "--set", "steady_from=2", "--controllers", "rl-smc"]
        + ["--no-figures", "--no-study", "--quiet", "--out", str(tmp_path / "o")]
    )
    assert rc == 2 and "not a loadable SB3 PPO model" in _one_error_line(capsys.readouterr().err)


# ------------------------------------------------------------------------------------------ determinism, resume
SMALL = ["--scenarios", "random", "--seeds", "100000-100003", "--set", "horizon=30", "--set", "steady_from=15"]
SMALL += ["--controllers"]


def _small_controllers():
    return "aismc-ndo,rl-smc" if ControllerRegistry().has_rl_smc else "aismc-ndo"


def test_documented_seeds_give_the_same_summary_on_every_run(tmp_path):
    ctrls = _small_controllers()
    res = _evaluate_cli(*SMALL, ctrls, "--no-figures", "--out", str(tmp_path / "a"), "--quiet")  # a fresh process
    assert res.returncode == 0, res.stderr
    assert evaluate.main([*SMALL, ctrls, "--no-figures", "--out", str(tmp_path / "b"), "--quiet"]) == 0  # this one
    a, b = ((tmp_path / d / "summary.csv").read_bytes() for d in "ab")
    assert a == b and len(a.splitlines()) == 1 + len(ctrls.split(",")) * len(METRICS)
    assert (tmp_path / "a" / "metrics.csv").read_bytes() == (tmp_path / "b" / "metrics.csv").read_bytes()


def _chunk_rows(out):
    import json

    rows = {}
    for f in sorted((out / "episodes" / "random").glob("*.json")):
        for r in json.loads(f.read_text())["rows"]:
            rows[(r["controller"], r["seed"])] = r
    return rows


def test_results_do_not_depend_on_the_chunking(tmp_path):
    ctrls = _small_controllers()
    one, four = tmp_path / "one", tmp_path / "four"
    common = [*SMALL, ctrls, "--no-figures", "--quiet"]
    assert evaluate.main([*common, "--out", str(one)]) == 0  # default: the four seeds in one chunk
    assert evaluate.main([*common, "--chunk-size", "1", "--out", str(four)]) == 0
    assert len(list((one / "episodes" / "random").glob("*.json"))) == 1
    assert len(list((four / "episodes" / "random").glob("*.json"))) == 4
    a, b = _chunk_rows(one), _chunk_rows(four)
    assert a.keys() == b.keys() and len(a) == 4 * len(ctrls.split(","))
    for key in a:
        if key[0] != "rl-smc":
            assert a[key] == b[key], key  # bitwise (full precision), lost flag included
        else:  # the policy's float32 products depend on torch's batch size: equal to ~1e-7 relative
            assert a[key]["lost"] == b[key]["lost"]
            for m in METRICS:
                assert b[key][m] == pytest.approx(a[key][m], rel=1e-5, abs=1e-9), (key, m)


def test_resume_skips_finished_chunks_and_matches_an_uninterrupted_run(tmp_path, monkeypatch):
    ctrls = _small_controllers()
    full, chunked = tmp_path / "full", tmp_path / "chunked"
    common = [*SMALL, ctrls, "--chunk-size", "1", "--no-study", "--quiet"]
    # uninterrupted, one seed per chunk, with figures
    assert evaluate.main([*common, "--out", str(full)]) == 0
    # the same run, "killed" after its first and third chunks: the second and fourth are lost, the third is
    # half-written (cannot happen with atomic writes, but must not be trusted either)
    assert evaluate.main([*common, "--no-figures", "--out", str(chunked)]) == 0
    files = sorted((chunked / "episodes" / "random").glob("*.json"))
    assert len(files) == 4
    files[1].unlink()
    files[3].unlink()
    files[2].write_text('{"format": 1, "rows": [')
    kept = files[0].stat()
    assert evaluate.main([*common, "--resume", "--out", str(chunked)]) == 0
    after = files[0].stat()
    assert (after.st_ino, after.st_mtime_ns) == (kept.st_ino, kept.st_mtime_ns)  # reused, not rerun
    assert all(f.exists() for f in files)
    for name in ("summary.csv", "metrics.csv"):
        assert (chunked / name).read_bytes() == (full / name).read_bytes(), name
    # the figures (the first chunk re-run for its first seed's histories, since it was done) are the same
    for png in ("random_path.png", "random_boxplots.png"):
        assert (chunked / png).read_bytes() == (full / png).read_bytes(), png
    # a chunk is reused only for the settings it was made with
    names = ctrls.split(",")
    reg = ControllerRegistry()
    policies, how = reg.policy_files(names), reg.settings(names)
    same = fingerprint(make_scenario("random", horizon=30, steady_from=15), names, 1.0, policies, how)
    other = fingerprint(make_scenario("random", horizon=31, steady_from=15), names, 1.0, policies, how)
    assert load_chunk(files[0], same, names, [100000]) is not None
    assert load_chunk(files[0], other, names, [100000]) is None
    assert load_chunk(files[0], same, names[:1], [100000]) is None
    # ... nor for RL-SMC run another way, nor by another version of the library
    sc = make_scenario("random", horizon=30, steady_from=15)
    if "rl-smc" in names:
        sb3 = {**how, "rl-smc": {"inference": "sb3"}}
        assert load_chunk(files[0], fingerprint(sc, names, 1.0, policies, sb3), names, [100000]) is None
    monkeypatch.setattr(chunks, "LIBRARY_VERSION", "0.0.0")
    assert load_chunk(files[0], fingerprint(sc, names, 1.0, policies, how), names, [100000]) is None


@pytest.mark.slow
def test_sigkill_mid_evaluation_then_resume(tmp_path):
    import os
    import signal
    import time

    args = ["--scenarios", "random", "--seeds", "0-7", "--controllers", "pid,aismc-ndo", "--chunk-size", "1"]
    args += ["--no-figures", "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "evaluate.py"), *args, "--out", str(tmp_path / "killed")], cwd=ROOT
    )
    ep = tmp_path / "killed" / "episodes" / "random"
    deadline = time.monotonic() + 600
    try:
        while len(list(ep.glob("*.json"))) < 2:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    done = len(list(ep.glob("*.json")))
    assert 2 <= done < 8 and not (tmp_path / "killed" / "summary.csv").exists()
    assert evaluate.main([*args, "--resume", "--out", str(tmp_path / "killed")]) == 0
    assert evaluate.main([*args, "--out", str(tmp_path / "full")]) == 0
    for name in ("summary.csv", "metrics.csv"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "full" / name).read_bytes()


def test_committed_paper_report_states_what_its_numbers_say_about_rl_smc():
    """results/paper/report.md's RL-SMC sentence is generated from metrics.csv: a scenario where the shipped
    policy's t_c is ∞ is named as not converged, and every other scenario is not."""
    import csv
    import math

    rows = list(csv.DictReader((ROOT / "results" / "paper" / "metrics.csv").open()))
    rl = {r["scenario"]: float(r["t_conv"]) for r in rows if r["controller"] == "rl-smc"}
    if not rl:
        pytest.skip("no RL-SMC rows in results/paper")
    text = (ROOT / "results" / "paper" / "report.md").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("- **RL-SMC (the shipped policy)"))
    never = [sc for sc, t in rl.items() if not math.isfinite(t)]
    head = line.split("**")[1]
    if never:
        assert all(sc in head for sc in never) and "does not converge" in head
        assert not any(sc in head for sc in rl if sc not in never)
    else:
        assert "converges on every paper scenario" in head
