"""evaluate.py: command line, outputs (CSV columns, report, figures), seeds parsing. Runs in a tmp directory."""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import evaluate

ROOT = Path(evaluate.__file__).resolve().parent
COLUMNS = [
    "scenario",
    "controller",
    "seed",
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
]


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


def test_bad_names_exit_with_valid_list(tmp_path):
    with pytest.raises(SystemExit, match="valid"):
        evaluate.main(["--controllers", "lqr", "--out", str(tmp_path), "--quiet"])
    with pytest.raises(SystemExit, match="valid"):
        evaluate.main(["--scenarios", "moon", "--out", str(tmp_path), "--quiet"])
    with pytest.raises(SystemExit, match="horizonn"):
        evaluate.main(["--set", "horizonn=3", "--out", str(tmp_path), "--quiet"])


def test_rl_smc_registered_exactly_when_a_policy_is_shipped():
    pre = ROOT / "agents" / "pretrained"
    shipped = (pre / "model.zip").exists() and (pre / "metadata.json").exists()
    assert evaluate.register_rl_smc() is shipped
    assert ("rl-smc" in evaluate.controllers.names()) is shipped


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
    monkeypatch.setitem(evaluate.controllers.CONTROLLERS, "wrapped", lambda vessel, **kw: _Wrapped(vessel))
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
