"""The coverage matrix (issue 14): criteria per cell, from random starts, one seed per cell in the default run.

Expected results are the issue's criteria (converged below L/32; steady RMSE ≤ 0.05 L calm, ≤ 0.15 L
rough for SMC/AISMC-NDO), not numbers taken from this code. Cells that do not meet them yet are listed
in :data:`NOT_MET` with the reason (docs/controllers.md has the numbers); every other cell must pass.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from usv_gym import coverage
from usv_gym.metrics import along_track_speed_error, cross_track_rmse

# (vessel, path, controller or "*", condition or "*") whose criteria are not met (see docs/controllers.md)
NOT_MET = {
    # CyberShip II, steered by yaw moment alone: its heading→course response has a right-half-plane zero
    # (z ≈ 0.055 rad/s on a straight leg at 0.3 m/s, 0.022 rad/s at 0.15 m/s), which bounds the course bandwidth
    # (docs/controllers.md). Every calm cell passes (the random path since the guidance's preview is the stable
    # inversion of the nonlinear sway row, PID's waypoints since the drift estimate no longer winds up on the
    # approach: docs/controllers.md, "Round 5"). The presets are feasible for the hull (usv_gym.paths.feasibility:
    # the sine, the waypoints and the random path turn below z/2). Rough: the wave-frequency motion is < 1.5 mm RMS
    # (L/32 = 39 mm); the current leaves 0.08 L even on the line (its fluctuation through a course loop held below
    # z/2), and a steady current or the mean wave drift 0.11–0.14 L on the curved paths (the drift estimate's slow
    # pole, ≈ 390 s on the circle, against a 392 s run). SMC and AISMC-NDO meet the circle since the ALOS rate follows
    # the scheduled lookahead (converged at 355–387 s of 392 s: marginal; docs/controllers.md, "Round 6").
    ("cybership2", "paper-line", "*", "rough"),
    ("cybership2", "paper-sine", "*", "rough"),
    ("cybership2", "circle", "pid", "rough"),
    ("cybership2", "waypoints", "*", "rough"),
    ("cybership2", "random", "*", "rough"),
    # Otter in sea state 2 (wave loads on its two pontoons, scaled to its 80 kg displacement; docs/otter.md): the
    # first-order motion of a perfectly controlled hull is 0.03–0.06 m RMS (beam to following seas), its 99th
    # percentile 0.07–0.14 m against L/32 = 6.25 cm (usv_gym.coverage.wave_motion_floor). Off the paper sine the
    # late crossings of L/32 are wave-frequency motion (usv_gym.wave_filter: the low-frequency error converges,
    # except PID's on the circle and waypoints); SMC meets the line and waypoints since its surge loop rejects the wave
    # band (k1 = √8 ω_p, controllers/defaults.py), PID the line and circle since both its loops leave ≤ 1/3 of the
    # wave-peak disturbance and its guidance sees the wave filter (PID's waypoints: seed 1 ends at 0.032 L). The paper
    # sine is sized against the current of sea state 2 (usv_gym.paths.feasibility: crests at 0.224 m/s against
    # 0.1 m/s + 2σ, before at 0.08 m/s, out of reach when the current follows: tests/test_otter.py); SMC and AISMC-NDO
    # meet it (converged at 221–232 s of 234 s), and PID with its wave-band loops too (seed 2 at 233.3 s: marginal).
    # The two gaps end in beam seas (AISMC-NDO circle seed 0, PID waypoints seed 1: 0.036 / 0.032 L at the last sample;
    # every controller's cross-track wave part reaches 0.038–0.048 L in their last 10 s), and no model-derived lever
    # gained a cell without losing one. The rough passes themselves depend on the run's length: the first-order floor
    # is above L/32 after 234.4 s on every episode run 1.5 × as long (docs/otter.md, "Robustness of the rough passes").
    ("otter", "circle", "aismc-ndo", "rough"),
    ("otter", "waypoints", "pid", "rough"),
}
# cells that pass on seed 0 (the default run's seed) and fail on seed 1 or 2 (checked in the slow test). The
# CyberShip II rough cells get below L/32 on seed 0 only in the last 0.2–115 s of the 392 s run (docs/controllers.md;
# PID's paper sine at 392.05 s: by a hair).
FAIL_ON_LATER_SEEDS = {
    ("cybership2", "paper-line", "smc", "rough"),
    ("cybership2", "paper-line", "aismc-ndo", "rough"),
    ("cybership2", "paper-sine", "pid", "rough"),
    ("cybership2", "paper-sine", "smc", "rough"),
    ("cybership2", "paper-sine", "aismc-ndo", "rough"),
    ("cybership2", "waypoints", "pid", "rough"),
    ("cybership2", "waypoints", "smc", "rough"),
    ("cybership2", "waypoints", "aismc-ndo", "rough"),
    ("otter", "waypoints", "pid", "rough"),
}


def _not_met(v, p, c, d) -> bool:
    return any(nv == v and np_ in ("*", p) and nc in ("*", c) and nd in ("*", d) for nv, np_, nc, nd in NOT_MET)


@pytest.fixture(scope="module")
def matrix():
    return coverage.run_matrix(seeds=(0,))


def test_every_cell_ran_from_a_random_start(matrix):
    # the analytic controllers on every vessel, RL-SMC on the paper vessel its shipped policy was trained on
    assert len(matrix) == len(coverage.VESSELS) * len(coverage.PATHS) * 3 * 2 + len(coverage.PATHS) * 2
    e0 = np.array([r["e0_L"] for r in matrix])
    assert np.all(e0 >= 0.5 - 1e-9) and np.all(e0 <= 3.0 + 1e-9)  # 0.5–3 L off the path start


@pytest.mark.parametrize("vessel", coverage.VESSELS)
def test_criteria_met_outside_the_documented_gaps(matrix, vessel):
    failed = [
        (r["path"], r["controller"], r["condition"], round(r["rmse_ss_L"], 4), r["converged"])
        for r in matrix
        if r["vessel"] == vessel
        and not _not_met(vessel, r["path"], r["controller"], r["condition"])
        and not coverage.passes(r)
    ]
    assert not failed


def test_paper_vessel_meets_every_cell_on_seed_0(matrix):
    rows = [r for r in matrix if r["vessel"] == "djp-monohull"]
    assert len(rows) == 40 and all(coverage.passes(r) for r in rows)  # RL-SMC's 10 included


def test_rl_smc_runs_where_its_policy_applies(matrix, tmp_path):
    import json
    import shutil

    from agents.rl_smc import PRETRAINED

    # the shipped policy's record names no vessel: it was trained on the "random" scenario's, the paper vessel
    assert {r["vessel"] for r in matrix if r["controller"] == coverage.RL_SMC} == {"djp-monohull"}
    one = dict(paths=["paper-line"], conditions=["calm"], seeds=(0,))
    assert coverage.RL_SMC not in {r["controller"] for r in coverage.run_matrix(["djp-monohull"], rl_smc=False, **one)}
    # a policy whose record says it was trained on CyberShip II runs there, and not on the paper vessel, also when
    # it is listed among the controllers
    policy = tmp_path / "cs2-policy"
    shutil.copytree(PRETRAINED, policy)
    meta = json.loads((policy / "metadata.json").read_text())
    meta["env_kwargs"]["vessel"] = "cybership2"
    (policy / "metadata.json").write_text(json.dumps(meta))
    for ctrls in (coverage.CONTROLLERS, ("smc", coverage.RL_SMC)):
        rows = coverage.run_matrix(["djp-monohull", "cybership2"], controllers=ctrls, model=policy, **one)
        assert {(r["vessel"], r["controller"]) for r in rows if r["controller"] == coverage.RL_SMC} == {
            ("cybership2", coverage.RL_SMC)
        }
    with pytest.raises(ValueError, match="rl_smc must be True or False"):
        coverage.run_matrix(["otter"], rl_smc="no", **one)


def _listed_cells_that_pass(rows, skip=frozenset()):
    """Cells covered by a NOT_MET entry (wildcards expanded; cells matched by ``skip`` left out) whose every
    episode in ``rows`` passes: such a cell is no gap and its entry must be narrowed or removed."""
    cells = {}
    for r in rows:
        key = (r["vessel"], r["path"], r["controller"], r["condition"])
        if _not_met(*key) and not any(
            sv == key[0] and sp in ("*", key[1]) and sc in ("*", key[2]) and sd in ("*", key[3])
            for sv, sp, sc, sd in skip
        ):
            cells.setdefault(key, []).append(coverage.passes(r))
    return sorted(k for k, ok in cells.items() if all(ok))


def test_every_documented_gap_really_fails(matrix):
    # the list stays honest: every cell an entry covers must fail on seed 0 (cells that fail only on later
    # seeds are listed in FAIL_ON_LATER_SEEDS, which the slow three-seed test checks)
    assert not _listed_cells_that_pass(matrix, skip=FAIL_ON_LATER_SEEDS)


def test_same_seed_same_start_for_every_controller(matrix):
    by_cell = {}
    for r in matrix:
        by_cell.setdefault((r["vessel"], r["path"], r["condition"]), set()).add(round(r["e0_L"], 12))
    assert all(len(s) == 1 for s in by_cell.values())


def test_write_matrix_outputs(matrix, tmp_path):
    paths = coverage.write_matrix(matrix, tmp_path)
    cells = list(csv.DictReader(open(paths["matrix"])))
    assert len(cells) == 100
    md = open(paths["markdown"]).read()
    assert "| cybership2 | circle |" in md and "| – |" in md  # RL-SMC's cells off its vessel are marked not run
    assert "✗" in md  # non-converged cells are marked
    assert "cybership2, rough: the current's fluctuation" in md and "otter, rough" not in md  # the reach note
    with open(paths["figure"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_current_error_std_closed_form_and_spectrum():
    # without the drift estimate: var(e) = σ²/(ω_b(ω_b + a)) for ė = −ω_b e + c, c first-order Gauss–Markov
    sig, a, wb = 0.0053, 1.0 / 35.9, 0.0385
    closed = sig / math.sqrt(wb * (wb + a))
    assert coverage.current_error_std(sig, a, wb, drift_estimate=False) == pytest.approx(closed, rel=1e-9)
    # with it (e/c = s/(s² + ω_b s + ω_b²/8)): the integral of the process spectrum 2σ²a/(π(a² + ω²)) times |H|²
    from scipy.integrate import quad

    def integrand(w):
        h = 1j * w / (-(w * w) + 1j * w * wb + wb * wb / 8.0)
        return 2.0 * sig * sig * a / (math.pi * (a * a + w * w)) * abs(h) ** 2

    var = quad(integrand, 0.0, math.inf, limit=400)[0]
    assert coverage.current_error_std(sig, a, wb) == pytest.approx(math.sqrt(var), rel=1e-6)
    with pytest.raises(ValueError, match="corner"):
        coverage.current_error_std(sig, 0.0, wb)


def test_cybership2_rough_current_is_out_of_reach_of_its_course_bandwidth():
    from usv_gym.disturbances import SeaState
    from usv_gym.vessels import get_vessel

    v = get_vessel("cybership2")
    # the current's time scale is the Froude image of the full-scale one (docs/physics.md §3: 300 s; t ∝ √λ)
    cur = SeaState(3).parts(v, 0.0)[2]
    assert cur.time_constant == pytest.approx(300.0 * math.sqrt(v.scale), rel=1e-12)
    assert cur.speed == pytest.approx(0.2 * math.sqrt(v.scale), rel=1e-12)  # 0.2 m/s full scale (§6 table)
    r = coverage.current_reach("cybership2")
    assert r["w_needed"] > 5.0 * r["w_allowed"]  # ≈ 10 ×: no course loop below z/2 rejects it
    assert 3.0 * r["sigma_e"] > coverage.CONVERGENCE_FRACTION * v.length
    assert math.isinf(coverage.current_reach("otter", 2)["w_allowed"])  # minimum phase: no such bound


def test_bad_condition_rejected():
    with pytest.raises(ValueError, match="condition"):
        coverage.cell_scenario("otter", "circle", "stormy")


def test_passes_rule():
    base = {"controller": "smc", "condition": "calm", "converged": True, "lost": False, "rmse_ss_L": 0.049}
    assert coverage.passes(base)
    assert not coverage.passes({**base, "rmse_ss_L": 0.051})
    assert coverage.passes({**base, "condition": "rough", "rmse_ss_L": 0.14})
    assert coverage.passes({**base, "controller": "pid", "rmse_ss_L": 0.5})
    assert not coverage.passes({**base, "converged": False})


def test_along_track_speed_error_closed_form():
    # heading 30° off a path along x at 1 m/s, surge 2 m/s, no sway: along-track speed 2 cos 30° − 1
    st = np.array([[0.0, 0.0, math.radians(30.0), 2.0, 0.0, 0.0]])
    ref = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    assert along_track_speed_error(st, ref)[0] == pytest.approx(2.0 * math.cos(math.radians(30.0)) - 1.0)
    assert cross_track_rmse([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    with pytest.raises(ValueError, match="shape"):
        along_track_speed_error(st[:, :5], ref)


@pytest.mark.slow
def test_criteria_over_three_seeds():
    rows = coverage.run_matrix(seeds=(0, 1, 2))
    failed = [
        r
        for r in rows
        if not _not_met(r["vessel"], r["path"], r["controller"], r["condition"]) and not coverage.passes(r)
    ]
    assert not failed
    assert not _listed_cells_that_pass(rows)


def test_markdown_marks_each_missed_criterion():
    # ✗ for convergence, ! for the RMSE limit (not PID's), both when a cell misses both
    def cell(path, ctrl, x, conv):
        return {"vessel": "djp-monohull", "path": path, "controller": ctrl, "condition": "rough", "seeds": 1,
                "rmse_ss_L_max": x, "converged": conv, "passed": 0}  # fmt: skip

    lim = coverage.RMSE_LIMIT["rough"]
    cells = [cell("a", "smc", 2 * lim, True), cell("b", "smc", 2 * lim, False), cell("c", "smc", lim / 2, False)]
    cells += [cell("d", "pid", 2 * lim, True)]
    lines = [ln.split("|") for ln in coverage._markdown(cells).splitlines() if ln.startswith("| djp-monohull |")]
    rows = {ln[2].strip(): "".join(x for x in ln[3:] if x.strip() != "–").strip() for ln in lines}  # – : not run
    assert rows == {"a": f"{2 * lim:.3f} !", "b": f"{2 * lim:.3f} ✗!", "c": f"{lim / 2:.3f} ✗", "d": f"{2 * lim:.3f}"}


def test_a_pass_that_converges_only_at_the_end_is_marked_marginal():
    def row(seed, t_conv):
        return {"vessel": "otter", "path": "circle", "controller": "smc", "condition": "rough", "seed": seed,
                "rmse_ss_L": 0.01, "t_conv": t_conv, "converged": math.isfinite(t_conv), "lost": False,
                "horizon_s": 200.0}  # fmt: skip

    late = coverage.LATE_FRACTION * 200.0
    (early,) = coverage.aggregate([row(0, 10.0), row(1, late)])  # at the bound: not yet marginal
    (marginal,) = coverage.aggregate([row(0, 10.0), row(1, late + 0.5)])
    (never,) = coverage.aggregate([row(0, 10.0), row(1, math.inf)])
    assert (early["late"], marginal["late"], never["late"]) == (False, True, False)
    assert marginal["passed"] == 2  # the criterion still counts it; the mark only says so
    md = coverage._markdown([marginal])
    assert "| otter | circle | 0.010 ‡ |" in md and "(1 of them marginally, ‡)" in md
    assert "‡" not in coverage._markdown([early]).split("\n\n")[1]  # the table, without the legend
