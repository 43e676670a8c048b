"""Reliability of the evaluation layer (issue 11): lost episodes and controller faults are results, malformed
chunk files are recomputed, an unreachable Dask scheduler fails in time, one evaluation per --out, an
unwritable --out is one line, and worker processes die with their parent."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import controllers
import evaluate
from usv_gym.evaluation.campaign import run_chunk
from usv_gym.evaluation.chunks import fingerprint, read_chunk
from usv_gym.metrics import METRIC_NAMES
from usv_gym.parallel import run_tasks
from usv_gym.scenarios import make_scenario

ROOT = Path(evaluate.__file__).resolve().parent
STEADY_METRICS = ("rmse_ss", "iae_ss", "xte_ss")  # the steady-window metrics (docs/control_design.md §5)
LOCK_NAME = ".evaluate.lock"  # the documented lock file in --out
# the random scenario with a lost distance small enough that some episodes end at once, before steady_from
LOSSY = ["--scenarios", "random", "--seeds", "0-3", "--set", "horizon=40", "--set", "steady_from=20"]
LOSSY += ["--set", "lost_distance=2", "--no-figures", "--no-study", "--quiet"]


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _one_line(err: str, kind: str = "error") -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"evaluate.py: {kind}: "), err
    return lines[0]


def _reset_info(scenario, seeds):
    env = gym.make_vec("USVPathTracking-v0", num_envs=len(seeds), scenario=scenario, autoreset_mode="Disabled")
    _, info = env.reset(seed=list(seeds))
    env.close()
    return info


# ------------------------------------------------------------------------------------- item 2: lost episodes
def test_lost_episodes_are_recorded_counted_and_the_campaign_goes_on(tmp_path):
    out = tmp_path / "lossy"
    assert evaluate.main([*LOSSY, "--controllers", "pid,aismc-ndo", "--out", str(out)]) == 0
    rows = _read(out / "metrics.csv")
    assert len(rows) == 8
    lost = [r for r in rows if r["lost"] == "True"]
    assert lost and all(r["lost"] in ("True", "False") for r in rows)
    # steady metrics are NaN exactly where the episode ended before the window (only lost episodes can)
    for r in rows:
        nan = [k for k in METRIC_NAMES if r[k] == "nan"]
        assert nan in ([], list(STEADY_METRICS)), r
        if nan:
            assert r["lost"] == "True"
    no_steady = [r for r in rows if r["rmse_ss"] == "nan"]
    assert no_steady, "the lossy setting should lose an episode before steady_from"
    assert all(math.isinf(float(r["t_conv"])) for r in lost)  # a lost vessel never converged
    # vessel and sea_state columns: what the env drew for each seed (sea-state disturbance, level 0..5)
    sc = make_scenario("random", horizon=40, steady_from=20, lost_distance=2)
    drawn = _reset_info(sc, [0, 1, 2, 3])["sea_state"]
    for r in rows:
        assert r["vessel"] == sc.vessel_params.name
        assert int(r["sea_state"]) == int(drawn[int(r["seed"])])
    # the summary counts lost episodes and the NaN it leaves out, and its mean is over the others
    summary = _read(out / "summary.csv")
    for nm in ("pid", "aismc-ndo"):
        mine = [r for r in rows if r["controller"] == nm]
        n_lost = sum(r["lost"] == "True" for r in mine)
        for k in METRIC_NAMES:
            s = next(x for x in summary if x["controller"] == nm and x["metric"] == k)
            vals = np.array([float(r[k]) for r in mine])
            assert int(s["n"]) == 4 and int(s["n_lost"]) == n_lost
            assert int(s["n_nan"]) == int(np.isnan(vals).sum())
            fin = vals[np.isfinite(vals)]
            assert int(s["n_finite"]) == fin.size
            if fin.size:
                assert float(s["mean"]) == pytest.approx(fin.mean(), rel=1e-5)
    report = (out / "report.md").read_text()
    n_lost = sum(r["lost"] == "True" for r in rows if r["controller"] == "pid")
    assert f"{n_lost} of 4" in report and "NaN excluded" in report
    # the chunk file records the same, at full precision
    (chunk,) = (out / "episodes" / "random").glob("*.json")
    recs = json.loads(chunk.read_text())["rows"]
    assert [r["lost"] for r in recs] == [r["lost"] == "True" for r in rows]


def test_paper_scenarios_record_no_sea_state_and_nothing_lost(tmp_path):
    out = tmp_path / "p"
    args = ["--scenarios", "paper-line", "--controllers", "pid", "--set", "horizon=10", "--set", "steady_from=5"]
    assert evaluate.main([*args, "--no-figures", "--no-study", "--quiet", "--out", str(out)]) == 0
    (row,) = _read(out / "metrics.csv")
    assert row["sea_state"] == "" and row["lost"] == "False" and row["error"] == ""  # "paper" ignores sea state


class _FaultyPID:
    """PID, except that rows whose initial position error exceeds ``above`` [m] get a NaN action from step 5
    on (a deterministic controller fault: the env refuses non-finite actions with a ValueError)."""

    def __init__(self, vessel, above: float):
        import controllers

        self.inner, self.above, self.k, self.bad = controllers.make("pid", vessel), above, 0, None

    @property
    def gains(self):
        return self.inner.gains

    def reset(self, n=1):
        self.inner.reset(n)
        self.k, self.bad = 0, None

    def __call__(self, meas, ref, dt):
        if self.bad is None:
            self.bad = np.hypot(meas[:, 0] - ref[:, 0], meas[:, 1] - ref[:, 1]) > self.above
        tau = np.array(self.inner(meas, ref, dt), dtype=float)
        self.k += 1
        if self.k > 5:
            tau[self.bad] = np.nan
        return tau

    def applied(self, tau):
        self.inner.applied(tau)

    @property
    def signals(self):
        return self.inner.signals


FAULT_SEEDS = [100000, 100001, 100002, 100003]
FAULT_SC = dict(horizon=20, steady_from=10)


def _fault_threshold() -> tuple[float, int]:
    """A threshold between the two largest initial errors of FAULT_SEEDS: exactly one seed's episode faults."""
    e0 = np.asarray(_reset_info(make_scenario("random", **FAULT_SC), FAULT_SEEDS)["position_error"])
    hi, second = np.sort(e0)[-1], np.sort(e0)[-2]
    return float(0.5 * (hi + second)), FAULT_SEEDS[int(np.argmax(e0))]


def _register_faulty(above: float) -> None:
    controllers.register("faulty", lambda vessel, **kw: _FaultyPID(vessel, above), overwrite=True)


def test_a_controller_fault_is_recorded_per_episode_and_the_rest_is_unchanged(tmp_path, monkeypatch):
    monkeypatch.setattr(controllers, "CONTROLLERS", dict(controllers.CONTROLLERS))
    above, bad_seed = _fault_threshold()
    _register_faulty(above)
    seeds = f"{FAULT_SEEDS[0]}-{FAULT_SEEDS[-1]}"
    common = ["--scenarios", "random", "--seeds", seeds, "--set", "horizon=20", "--set", "steady_from=10"]
    common += ["--no-figures", "--no-study", "--quiet"]
    assert evaluate.main([*common, "--controllers", "pid,faulty", "--out", str(tmp_path / "f")]) == 0
    assert evaluate.main([*common, "--controllers", "pid", "--out", str(tmp_path / "ref")]) == 0
    rows = _read(tmp_path / "f" / "metrics.csv")
    ref = {r["seed"]: r for r in _read(tmp_path / "ref" / "metrics.csv")}
    for r in rows:
        if r["controller"] == "faulty" and int(r["seed"]) == bad_seed:
            assert r["lost"] == "True" and "finite" in r["error"], r
            assert all(r[k] == "nan" for k in METRIC_NAMES)
        else:  # every other episode is exactly what it is without the faulty controller (PID is PID)
            assert r["error"] == "" and {k: r[k] for k in METRIC_NAMES} == {k: ref[r["seed"]][k] for k in METRIC_NAMES}
    assert "failed with a controller error" in (tmp_path / "f" / "report.md").read_text()


def _faulty_chunk(task):
    """A worker-side chunk with the faulty controller registered; appends to a file on every call (retries)."""
    with open(task["calls"], "a") as f:
        f.write(f"{task['seeds'][0]}\n")
    _register_faulty(task["above"])
    return run_chunk(task)


def _backends():
    try:
        import distributed  # noqa: F401

        return ["serial", "processes", "dask"]
    except ImportError:
        return ["serial", "processes"]


@pytest.mark.parametrize("backend", _backends())
def test_a_controller_fault_is_not_retried_by_the_backends(tmp_path, backend):
    above, bad_seed = _fault_threshold()
    sc = make_scenario("random", **FAULT_SC)
    calls = tmp_path / "calls"
    tasks = [
        {"scenario": sc, "names": ["pid", "faulty"], "seeds": [s], "threshold": 1.0}
        | {"want_first": False, "above": above, "calls": str(calls)}
        for s in FAULT_SEEDS
    ]
    res = run_tasks(_faulty_chunk, tasks, backend, workers=2)
    assert sorted(calls.read_text().split()) == sorted(str(s) for s in FAULT_SEEDS)  # each chunk ran once
    for task, (records, _) in zip(tasks, res):
        pid, faulty = records
        assert pid["error"] == "" and not math.isnan(pid["rmse"])
        assert bool(faulty["error"]) == (task["seeds"][0] == bad_seed)


# ------------------------------------------------------------------------------------- item 10: chunk files
SMALL = ["--scenarios", "paper-line", "--controllers", "pid", "--seeds", "0-1", "--chunk-size", "1"]
SMALL += ["--set", "horizon=10", "--set", "steady_from=5", "--no-figures", "--no-study", "--quiet"]


def _first_row(d):
    return d["rows"][0]


def _set(key, value):
    def f(d):
        _first_row(d)[key] = value

    return f


MALFORMED = {
    "extra row key": _set("bogus", 1.0),
    "missing row key": lambda d: _first_row(d).pop("iae"),
    "extra top-level key": lambda d: d.update(extra=[1]),
    "boolean metric": _set("rmse", True),
    "NaN metric in an episode not lost": _set("rmse", math.nan),
    "inf metric in an episode not lost": _set("effort_u", math.inf),
    "-inf t_conv": _set("t_conv", -math.inf),
    "string metric": _set("iae", "1.0"),
    "boolean lost as 0": _set("lost", 0),
    "float seed": _set("seed", 0.0),
    "boolean seed list": lambda d: d.update(seeds=[False]),
    "sea state out of range": _set("sea_state", 7),
    "error without lost": _set("error", "boom"),
    "other vessel": _set("vessel", "cybership2"),
    "other fingerprint": lambda d: d.update(fingerprint="0" * 64),
    "format as bool": lambda d: d.update(format=True),
    "rows not a list": lambda d: d.update(rows={"a": 1}),
    "not an object": lambda d: d.clear() or d.update(_list=True),
}


def _corrupt(path: Path, how: str) -> None:
    if how == "directory":
        path.unlink()
        (path / "inner").mkdir(parents=True)
        (path / "inner" / "x.json").write_text("{}")
    elif how == "deeply nested JSON":
        path.write_text("[" * 200_000 + "]" * 200_000)
    elif how == "truncated JSON":
        path.write_text(path.read_text()[:100])
    elif how == "not UTF-8":
        path.write_bytes(b"\xff\xfe{}")
    elif how == "oversized":  # valid JSON, but far larger than any chunk of this size: not read into memory
        path.write_text(path.read_text() + " " * 200_000)
    else:
        data = json.loads(path.read_text())
        MALFORMED[how](data)
        text = "[1, 2]" if data.get("_list") else json.dumps(data)
        path.write_text(text)


@pytest.fixture(scope="module")
def reference_chunks(tmp_path_factory):
    out = tmp_path_factory.mktemp("chunks") / "ref"
    assert evaluate.main([*SMALL, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(
    "how", [*MALFORMED, "directory", "deeply nested JSON", "truncated JSON", "not UTF-8", "oversized"]
)
def test_a_malformed_chunk_is_named_and_recomputed(tmp_path, capsys, reference_chunks, how):
    import shutil

    out = tmp_path / "o"
    shutil.copytree(reference_chunks, out)
    (first, second) = sorted((out / "episodes" / "paper-line").glob("*.json"))
    _corrupt(first, how)
    capsys.readouterr()
    assert evaluate.main([*SMALL, "--resume", "--out", str(out)]) == 0
    line = _one_line(capsys.readouterr().err, "warning")
    assert str(first) in line and "not a valid chunk" in line and "recomputing" in line
    assert first.is_file()  # recomputed (a directory in its place was moved aside, not deleted)
    if how == "directory":
        assert (first.with_name(first.name + ".invalid") / "inner" / "x.json").exists()
    for name in ("metrics.csv", "summary.csv"):
        assert (out / name).read_bytes() == (reference_chunks / name).read_bytes(), name
    assert first.read_bytes() == (reference_chunks / "episodes" / "paper-line" / first.name).read_bytes()


def test_valid_chunks_are_reused_silently(tmp_path, capsys, reference_chunks):
    import shutil

    out = tmp_path / "o"
    shutil.copytree(reference_chunks, out)
    files = sorted((out / "episodes" / "paper-line").glob("*.json"))
    stamps = [f.stat().st_mtime_ns for f in files]
    capsys.readouterr()
    assert evaluate.main([*SMALL, "--resume", "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""
    assert [f.stat().st_mtime_ns for f in files] == stamps


def test_a_lost_episode_chunk_with_nan_is_valid(tmp_path):
    out = tmp_path / "lossy"
    assert evaluate.main([*LOSSY, "--controllers", "pid", "--out", str(out)]) == 0
    (chunk,) = (out / "episodes" / "random").glob("*.json")
    data = json.loads(chunk.read_text())
    assert any(math.isnan(r["rmse_ss"]) for r in data["rows"])
    sc = make_scenario("random", horizon=40, steady_from=20, lost_distance=2)
    fp = fingerprint(sc, ["pid"], 1.0)
    rec, why = read_chunk(chunk, fp, ["pid"], [0, 1, 2, 3], "random", sc.vessel_params.name)
    assert why is None and len(rec) == 4
    # the same NaN in an episode marked not lost is refused
    j = next(i for i, r in enumerate(data["rows"]) if math.isnan(r["rmse_ss"]))
    data["rows"][j]["lost"] = False
    chunk.write_text(json.dumps(data))
    rec, why = read_chunk(chunk, fp, ["pid"], [0, 1, 2, 3], "random", sc.vessel_params.name)
    assert rec is None and "not finite in an episode that was not lost" in why


# ------------------------------------------------------------------------------------- item 11: Dask scheduler
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _evaluate_cli(*args, timeout=120):
    cmd = [sys.executable, str(ROOT / "evaluate.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_missing_or_dead_dask_scheduler_fails_within_the_timeout(tmp_path):
    pytest.importorskip("distributed")
    common = ["--scenarios", "paper-line", "--controllers", "pid", "--set", "horizon=5", "--set", "steady_from=2"]
    common += ["--no-figures", "--no-study", "--quiet", "--backend", "dask"]
    t0 = time.monotonic()
    res = _evaluate_cli(*common, "--scheduler", str(tmp_path / "missing.json"), "--out", str(tmp_path / "a"))
    assert res.returncode == 2 and "does not exist" in _one_line(res.stderr)
    dead = tmp_path / "dead.json"  # a scheduler file that exists but points at nothing
    dead.write_text(json.dumps({"type": "Scheduler", "address": f"tcp://127.0.0.1:{_free_port()}"}))
    t1 = time.monotonic()
    res = _evaluate_cli(*common, "--scheduler", str(dead), "--scheduler-timeout", "2", "--out", str(tmp_path / "b"))
    t2 = time.monotonic()
    assert res.returncode == 2 and "within 2 s" in _one_line(res.stderr)
    # the start-up of a fresh interpreter (imports) is the rest; the wait itself is the 2 s timeout
    assert t2 - t1 < (t1 - t0) + 15
    res = _evaluate_cli(*common, "--scheduler", str(tmp_path), "--out", str(tmp_path / "c"))  # not a .json: address
    assert res.returncode == 2 and "evaluate.py: error:" in _one_line(res.stderr)


def test_help_documents_the_scheduler_timeout_and_the_lock():
    out = _evaluate_cli("--help").stdout
    assert "--scheduler-timeout" in out and "default: 20" in out
    assert ".evaluate.lock" in out


# ------------------------------------------------------------------------------------- item 15: one run per --out
def _wait_for(cond, seconds, proc=None):
    deadline = time.monotonic() + seconds
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended early: {proc.returncode}")
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


# long enough to be killed mid-run: 40 one-seed chunks of 30,000 s (about 1.5 s each with the fused closed loop)
LONG = ["--scenarios", "random", "--controllers", "pid", "--seeds", "0-39", "--chunk-size", "1"]
LONG += ["--set", "horizon=30000", "--no-figures", "--quiet"]


def test_a_second_evaluation_into_the_same_out_refuses_and_a_stale_lock_is_taken_over(tmp_path, capsys):
    out = tmp_path / "shared"
    lock = out / LOCK_NAME
    proc = subprocess.Popen([sys.executable, str(ROOT / "evaluate.py"), *LONG, "--out", str(out)], cwd=ROOT)
    try:
        _wait_for(lambda: lock.exists() and lock.read_text().strip() == str(proc.pid), 120, proc)
        capsys.readouterr()
        assert evaluate.main([*SMALL, "--out", str(out)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert f"PID {proc.pid}" in line and str(lock) in line
    finally:
        proc.kill()
        proc.wait()
    assert lock.exists()  # left behind by the killed run: stale, taken over by the next one
    assert evaluate.main([*SMALL, "--out", str(out)]) == 0
    assert (out / "metrics.csv").exists() and not lock.exists()
    # a lock file with a dead PID in it (not locked by anyone) is taken over too, with a note
    lock.write_text("999999999\n")
    capsys.readouterr()
    assert evaluate.main([a for a in SMALL if a != "--quiet"] + ["--out", str(out)]) == 0
    assert "took over" in capsys.readouterr().err and not lock.exists()


# ------------------------------------------------------------------------------------- item 8: unwritable --out
def _others_can_traverse(path: Path) -> bool:
    """Whether an unprivileged user can reach ``path`` (every ancestor has o+x)."""
    return all(p.stat().st_mode & 0o001 for p in [path, *path.parents])


def test_out_below_a_file_is_one_line_exit_2(tmp_path, capsys):
    """An --out that cannot be created (a file stands where a directory must be) is one line, exit 2; this
    holds for every user, root included."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    out = blocker / "out"
    rc = evaluate.main([*SMALL, "--out", str(out)])
    assert rc == 2
    line = _one_line(capsys.readouterr().err)
    assert str(out) in line and "cannot create the directory" in line


def test_unwritable_out_is_one_line_exit_2(capsys):
    root = os.geteuid() == 0
    if root and not _others_can_traverse(ROOT):
        pytest.skip(f"running as root in {ROOT}, which an unprivileged user cannot reach (covered by the test above)")
    base = Path(tempfile.mkdtemp(prefix="usv-ro-"))
    try:
        os.chmod(base, 0o755)
        out = base / "ro"
        out.mkdir()
        os.chmod(out, 0o555)
        if root:  # root ignores permissions: drop to nobody for the call
            os.seteuid(65534)
        try:
            rc = evaluate.main([*SMALL, "--out", str(out)])
        finally:
            if root:
                os.seteuid(0)
        assert rc == 2
        line = _one_line(capsys.readouterr().err)
        assert str(out) in line and "not writable" in line
    finally:
        os.chmod(base / "ro", 0o755)
        import shutil

        shutil.rmtree(base)


# ------------------------------------------------------------------------------------- item 6: parent death
def _kill_parent_and_check_workers(tmp_path, sig):
    psutil = pytest.importorskip("psutil")
    args = [*LONG, "--backend", "processes", "--workers", "2", "--out", str(tmp_path / "k")]
    proc = subprocess.Popen([sys.executable, str(ROOT / "evaluate.py"), *args], cwd=ROOT)
    parent = psutil.Process(proc.pid)
    kids = []

    def busy():  # both workers up and simulating (their start-up imports take a few CPU seconds)
        nonlocal kids
        kids = parent.children(recursive=True)
        workers = [k for k in kids if "resource_tracker" not in " ".join(k.cmdline())]
        return len(workers) >= 2 and all(k.cpu_times().user > 4.0 for k in workers)

    try:
        _wait_for(busy, 240, proc)
        os.kill(proc.pid, sig)
        proc.wait()
        t0 = time.monotonic()
        _, alive = psutil.wait_procs(kids, timeout=10)
        assert not alive, f"still running {time.monotonic() - t0:.1f} s after the parent died: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for k in kids:  # what the old code left running
            try:
                k.kill()
            except psutil.NoSuchProcess:
                pass


def test_workers_exit_when_evaluate_is_sigkilled(tmp_path):
    _kill_parent_and_check_workers(tmp_path, signal.SIGKILL)


@pytest.mark.slow
def test_workers_exit_when_evaluate_is_sigtermed(tmp_path):
    _kill_parent_and_check_workers(tmp_path, signal.SIGTERM)
