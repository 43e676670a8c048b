"""The benchmark harness: its machine record, where its outputs go, the per-machine tables, B8's clone.

No benchmark is timed for real here (one --quick B1 with one repeat, a fraction of a second of stepping);
B8's clone logic runs on a tiny temporary git repository, never on a real cold compile.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import coldstart, record
from benchmarks import run as bench

CPUINFO = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Processor
flags\t\t: fpu vme

processor\t: 1
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Processor
"""


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


# ---------------------------------------------------------------------------- machine record


def test_cpuinfo_reads_model_and_vendor_and_slug_names_the_file():
    info = record.cpuinfo(CPUINFO)
    assert info == {"cpu": "Intel(R) Xeon(R) Processor", "cpu_vendor": "GenuineIntel"}
    assert record.cpu_slug(info["cpu"]) == "intel-xeon-processor"
    assert record.cpu_slug("AMD EPYC 7B13 64-Core Processor") == "amd-epyc-7b13-64-core-processor"
    assert record.cpu_slug("???") == "unknown-cpu"


def test_machine_record_has_the_cpu_versions_commit_and_load():
    m = bench.machine_info()
    for key in (
        "cpu",
        "cpu_vendor",
        "cores",
        "python",
        "numpy",
        "numba",
        "gymnasium",
        "stable_baselines3",
        "torch",
        "git_commit",
        "git_dirty",
        "load_average_at_start",
    ):
        assert key in m, key
    assert m["cpu"] and m["cpu"] != "unknown"
    assert isinstance(m["cores"], int) and m["cores"] >= 1
    if Path("/proc/cpuinfo").exists():
        assert m["cpu"] == record.cpuinfo()["cpu"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=record.ROOT, capture_output=True, text=True).stdout
    assert m["git_commit"] == head.strip()
    assert isinstance(m["git_dirty"], bool)
    assert len(m["load_average_at_start"]) == 3


# ---------------------------------------------------------------------------- outputs


def test_quick_run_writes_into_out_and_leaves_the_committed_record_alone(tmp_path, monkeypatch):
    committed = [record.RECORD_JSON, record.RECORD_PNG]
    before = {p: _digest(p) for p in committed if p.exists()}
    machine_files = sorted(record.MACHINES_DIR.glob("*.json")) if record.MACHINES_DIR.exists() else []
    out = tmp_path / "run"
    assert bench.main(["--quick", "--only", "B1", "--repeat", "1", "--out", str(out)]) == 0
    payload = json.loads((out / "results.json").read_text())
    assert payload["quick"] is True and set(payload["results"]) == {"B1"}
    b1 = payload["results"]["B1"]
    assert b1["value"] > 0 and b1["reference_value"] > 0
    assert b1["ratio"] == pytest.approx(b1["value"] / b1["reference_value"])
    assert payload["machine"]["cpu"] and payload["machine"]["load_average_at_end"] is not None
    assert {p: _digest(p) for p in committed if p.exists()} == before
    assert (sorted(record.MACHINES_DIR.glob("*.json")) if record.MACHINES_DIR.exists() else []) == machine_files

    # Without --out the run goes to a fresh timestamped directory under runs/benchmarks/ (untracked).
    monkeypatch.setattr(record, "RUNS_DIR", tmp_path / "runs")
    assert bench.main(["--quick", "--only", "B1", "--repeat", "1"]) == 0
    (made,) = (tmp_path / "runs").iterdir()
    assert (made / "results.json").exists()
    assert {p: _digest(p) for p in committed if p.exists()} == before


def test_runs_directory_is_ignored_by_git():
    probe = record.RUNS_DIR.relative_to(record.ROOT) / "20260101T000000Z" / "results.json"
    proc = subprocess.run(["git", "check-ignore", "-q", str(probe)], cwd=record.ROOT)
    assert proc.returncode == 0, f"{probe} is not ignored"


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--quick", "--record", "--only", "B1"], "--record"),
        (["--repeat", "2", "--record", "--only", "B1"], "--record"),
        (["--only", "B1,B99"], "--only"),
        (["--repeat", "0"], "--repeat"),
        (["--profile", "--profile-sizes", "0,4"], "--profile-sizes"),
    ],
)
def test_bad_arguments_are_one_line_on_stderr_and_exit_2(argv, word, capsys):
    assert bench.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err


def test_record_merges_per_machine_and_copies_the_latest(tmp_path):
    machines, latest = tmp_path / "results", tmp_path / "results.json"

    def payload(cpu, ids, commit):
        m = {"cpu": cpu, "cores": 2, "git_commit": commit, "date_utc": "2026-12-16T07:00:00+00:00"}
        res = {
            i: {"id": i, "name": f"bench {i}", "value": 2.0, "unit": "steps/s", "reference": "ref",
                "reference_value": 1.0, "ratio": 2.0, "target": ">= 1.5x", "passed": True, "extra": {}}
            for i in ids
        }  # fmt: skip
        return {"machine": m, "command": "python -m benchmarks", "results": res}

    p1 = record.record(payload("Intel(R) Xeon(R) Processor", ["B1", "B3"], "a" * 40), machines, latest)
    p2 = record.record(payload("Intel(R) Xeon(R) Processor", ["B3", "B8-single"], "b" * 40), machines, latest)
    assert p1 == p2 == machines / "intel-xeon-processor.json"
    merged = json.loads(p2.read_text())
    assert set(merged["results"]) == {"B1", "B3", "B8-single"}
    assert merged["results"]["B1"]["run"]["git_commit"] == "a" * 40  # kept from the first run
    assert merged["results"]["B3"]["run"]["git_commit"] == "b" * 40  # replaced by the second
    assert json.loads(latest.read_text()) == merged
    record.record(payload("AMD EPYC", ["B1"], "c" * 40), machines, latest)
    assert sorted(p.name for p in machines.iterdir()) == ["amd-epyc.json", "intel-xeon-processor.json"]

    text = record.render_tables(machines, latest)
    assert "### AMD EPYC" in text and "### Intel(R) Xeon(R) Processor" in text
    intel = text.split("### Intel(R) Xeon(R) Processor")[1]
    assert intel.count("\n| B") == 3 and "| B8-single |" in intel and "2.00×" in intel


def test_table_flag_prints_every_recorded_machine(capsys):
    assert bench.main(["--table"]) == 0
    text = capsys.readouterr().out
    for cpu, _ in record.machine_files():
        assert f"### {cpu}" in text


# ---------------------------------------------------------------------------- the floor kernel


def test_floor_kernel_equals_the_projects_rk4_on_the_calm_paper_plant():
    # The profile's reference kernel is written separately; on the paper vessel (diagonal M, linear D,
    # no current) it must be the same RK4 of the same ODE as usv_gym.dynamics.
    from benchmarks.profile import floor_parallel, floor_serial, paper_plant
    from usv_gym.dynamics import rk4_step
    from usv_gym.vessels import VESSELS

    m, d = paper_plant()
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=(5, 6)) * [50.0, 50.0, 1.0, 3.0, 1.0, 0.05]
    tau = rng.normal(size=(5, 2)) * [2e4, 1e6]
    for kernel in (floor_serial, floor_parallel):
        got = x0.copy()
        kernel(got, tau, 0.05, m, d)
        want = np.array([rk4_step(VESSELS["paper"], x0[i], tau[i], 0.0, 0.05)[0] for i in range(5)])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_profile_splits_the_env_step_into_kernel_and_python():
    # The split wraps Simulator.step, which the vector env calls with (action, live).
    from benchmarks.profile import _env_step_split, _make_vec

    venv = _make_vec(4, scenario="paper-sine")
    step_us, kernel_us = _env_step_split(venv, 4, 2, 0.001)
    venv.close()
    assert 0.0 < kernel_us < step_us


# ---------------------------------------------------------------------------- B8: the clone


def _git(cwd, *args):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture
def tiny_repo(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    _git(src, "init", "-q", "-b", "main")
    _git(src, "config", "user.email", "t@example.invalid")
    _git(src, "config", "user.name", "t")
    (src / "mod.py").write_text("VALUE = 1\n")
    _git(src, "add", "mod.py")
    _git(src, "commit", "-q", "-m", "one")
    return src


def test_clone_is_the_callers_head_in_a_temp_dir_and_leaves_the_caller_alone(tiny_repo, tmp_path, monkeypatch):
    (tiny_repo / "mod.py").write_text("VALUE = 2  # uncommitted\n")
    status_before = subprocess.run(["git", "status", "--porcelain"], cwd=tiny_repo, capture_output=True, text=True)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tiny_repo, capture_output=True, text=True).stdout.strip()
    with coldstart.Clone(tiny_repo) as c:
        where = c.path
        assert c.commit == head and c.source_dirty is True
        assert (c.path / "mod.py").read_text() == "VALUE = 1\n"  # HEAD, not the caller's edit
        assert c.caches() == []  # cold: no bytecode, no kernel cache
        # A subprocess sees the clone first on its path, runs in it, and has no NUMBA_CACHE_DIR even if
        # the caller set one (numba then caches in the clone's own __pycache__).
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "callers-cache"))
        monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
        code = "import os, mod; print(mod.__file__); print(os.getcwd()); print('NUMBA_CACHE_DIR' in os.environ)"
        wall, out = c.timed([sys.executable, "-c", code])
        f, cwd, has_cache_dir = out.split()
        assert Path(f).parent == c.path and Path(cwd) == c.path and has_cache_dir == "False" and wall > 0
        assert c.caches() == [c.path / "__pycache__"]  # the import left bytecode in the clone
        c.reset_caches()
        assert c.caches() == [] and (c.path / "mod.py").exists()
        # CPU time of the subprocess: a busy loop of ~0.3 s CPU, then a sleep that costs wall time only
        burn = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass\ntime.sleep(0.3)"
        wall, _ = c.timed([sys.executable, "-c", burn])
        assert 0.3 <= c.last_cpu < wall
        with pytest.raises(coldstart.ColdStartError, match="exited with 3"):
            c.timed([sys.executable, "-c", "import sys; sys.exit(3)"])
    assert not where.exists()  # removed afterwards
    status_after = subprocess.run(["git", "status", "--porcelain"], cwd=tiny_repo, capture_output=True, text=True)
    assert status_after.stdout == status_before.stdout
    assert (tiny_repo / "mod.py").read_text() == "VALUE = 2  # uncommitted\n"


def test_clone_of_a_worktree_is_the_worktrees_head_not_the_main_branch(tiny_repo, tmp_path):
    wt = tmp_path / "wt"
    _git(tiny_repo, "worktree", "add", "-q", "-b", "feature", str(wt))
    (wt / "mod.py").write_text("VALUE = 3\n")
    _git(wt, "commit", "-q", "-am", "feature")
    with coldstart.Clone(wt) as c:
        assert (c.path / "mod.py").read_text() == "VALUE = 3\n"
        assert c.source_dirty is False


def test_clone_of_a_non_repository_is_a_clear_error(tmp_path):
    with pytest.raises(coldstart.ColdStartError, match="rev-parse"), coldstart.Clone(tmp_path):
        pass


def test_zero_cost_env_has_the_spaces_of_the_env_it_stands_for_and_ends_episodes():
    pytest.importorskip("stable_baselines3")
    from types import SimpleNamespace

    from gymnasium import spaces

    obs = spaces.Box(-1.0, 1.0, (7,), np.float32)
    act = spaces.Box(-1.0, 1.0, (3,), np.float32)
    free = bench._ZeroCostVecEnv.like(SimpleNamespace(num_envs=4, observation_space=obs, action_space=act), episode=5)
    assert free.num_envs == 4 and free.observation_space == obs and free.action_space == act
    o = free.reset()
    assert o.shape == (4, 7) and o.dtype == np.float32
    ends = []
    for _ in range(10):
        free.step_async(np.zeros((4, 3), np.float32))
        o, rew, dones, infos = free.step_wait()
        assert o.shape == (4, 7) and rew.shape == (4,) and len(infos) == 4
        ends.append(bool(dones.all()))
        assert dones.all() == ("terminal_observation" in infos[0])
    assert ends == [False] * 4 + [True] + [False] * 4 + [True]


def test_test_run_cold_and_warm_parses_the_pass_count(tiny_repo):
    (tiny_repo / "test_one.py").write_text("import mod\n\n\ndef test_value():\n    assert mod.VALUE == 1\n")
    _git(tiny_repo, "add", "test_one.py")
    _git(tiny_repo, "commit", "-q", "-m", "test")
    m = coldstart.measure_tests(tiny_repo)
    assert m["passed"] == [1, 1]
    assert m["cold_s"] > 0 and m["warm_s"] > 0
    assert m["compile_share"] == pytest.approx((m["cold_s"] - m["warm_s"]) / m["cold_s"])


def test_b8_rows_compare_each_time_with_its_target(monkeypatch):
    fake = {
        "commit": "f" * 40,
        "source_dirty": True,
        "num_envs": 256,
        "single_cold_s": 7.9,  # under 8 s
        "vector_after_single_s": 15.1,  # over 15 s
        "single_warm_s": 1.0,
        "vector_cold_s": 20.0,
        "evaluate_cold_s": 31.0,  # over 30 s
        "evaluate_warm_s": 9.0,
        "single_cold_cpu_s": 7.5,
    }
    monkeypatch.setattr(coldstart, "measure", lambda root, n=256, evaluate=True: dict(fake))
    rows = {r.id: r for r in bench.bench_b8(bench.Config())}
    assert [rows[k].passed for k in ("B8-single", "B8-vector", "B8-evaluate")] == [True, False, False]
    assert rows["B8-single"].value == 7.9 and rows["B8-single"].target == "<= 8 s"
    assert rows["B8-vector"].extra["vector_cold_s"] == 20.0 and "20.0 s" in rows["B8-vector"].note
    assert rows["B8-evaluate"].extra["evaluate_warm_s"] == 9.0
    assert rows["B8-single"].extra["cpu_s"] == 7.5 and "CPU 7.5 s" in rows["B8-single"].note
    assert "cpu_s" not in rows["B8-vector"].extra  # not measured: not invented
    assert all("uncommitted" in r.note for r in rows.values())  # the dirty caller is said


def test_compare_metrics_checks_every_number_to_six_significant_digits(tmp_path, capsys):
    from benchmarks.compare_metrics import main

    ref = tmp_path / "a.csv"
    ref.write_text("scenario,rmse,t_conv,error\npaper-line,6.04162,24.95,\npaper-sine,0.00877165,nan,\n")
    same = tmp_path / "b.csv"
    same.write_text("scenario,rmse,t_conv,error\npaper-line,6.041620000001,24.95,\npaper-sine,0.00877165,nan,\n")
    assert main([str(ref), str(same)]) == 0
    assert "equal to 6 significant digits" in capsys.readouterr().out
    off = tmp_path / "c.csv"
    off.write_text("scenario,rmse,t_conv,error\npaper-line,6.04163,24.95,\npaper-sine,0.00877165,nan,\n")
    assert main([str(ref), str(off)]) == 1
    assert "line 2, rmse" in capsys.readouterr().out
    other = tmp_path / "d.csv"
    other.write_text("scenario,rmse,t_conv,error\npaper-arc,6.04162,24.95,\npaper-sine,0.00877165,nan,\n")
    assert main([str(ref), str(other)]) == 1
    assert main([str(ref), str(tmp_path / "missing.csv")]) == 2
    assert main([str(ref), str(same), "--digits", "0"]) == 2
