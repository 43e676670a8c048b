"""Backends: serial, local processes and a Dask LocalCluster give identical results; failed tasks are retried."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from usv_gym.parallel import BackendError, run_tasks

ROOT = Path(__file__).resolve().parents[1]


def _square_or_fail_once(task):
    value, marker = task
    if marker is not None and not Path(marker).exists():
        Path(marker).write_text("failed once")
        raise RuntimeError("injected failure")
    return value * value


def _backends():
    out = ["serial", "processes"]
    try:
        import distributed  # noqa: F401

        out.append("dask")
    except ImportError:
        pass
    return out


@pytest.mark.parametrize("backend", _backends())
def test_run_tasks_orders_results_and_retries_a_failed_task(tmp_path, backend):
    marker = tmp_path / "marker"
    tasks = [(i, str(marker) if i == 2 else None) for i in range(5)]
    seen = []
    res = run_tasks(_square_or_fail_once, tasks, backend, workers=2, on_result=lambda i, r: seen.append(i))
    assert res == [0, 1, 4, 9, 16]
    assert sorted(seen) == list(range(5))
    assert marker.exists()  # the task really failed once and was retried


def test_run_tasks_gives_up_after_the_retries():
    def always_fail(task):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run_tasks(always_fail, [1], "serial", retries=1)
    with pytest.raises(BackendError, match="backend must be one of"):
        run_tasks(abs, [1], "mpi")
    with pytest.raises(BackendError, match="scheduler"):
        run_tasks(abs, [1], "serial", scheduler="tcp://nowhere:1")


def _evaluate(out, backend, env=None):
    cmd = [
        sys.executable,
        str(ROOT / "evaluate.py"),
        "--scenarios",
        "random",
        "--seeds",
        "100000-100005",
        "--controllers",
        "pid,aismc-ndo,rl-smc",
        "--set",
        "horizon=40",
        "--set",
        "steady_from=20",
        "--chunk-size",
        "2",
        "--backend",
        backend,
        "--workers",
        "2",
        "--no-figures",
        "--out",
        str(out),
        "--quiet",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    return (out / "summary.csv").read_bytes(), (out / "metrics.csv").read_bytes()


def test_evaluate_is_identical_on_every_backend(tmp_path):
    import os

    ref = _evaluate(tmp_path / "serial", "serial")
    for backend in _backends()[1:]:
        assert _evaluate(tmp_path / backend, backend) == ref, backend
    # a chunk task that fails once is retried, and the results are unchanged
    env = {**os.environ, "USV_GYM_FAIL_ONCE": str(tmp_path / "fail-marker")}
    assert _evaluate(tmp_path / "retried", _backends()[-1], env) == ref
    assert (tmp_path / "fail-marker").exists()
    rows = list(csv.DictReader(open(tmp_path / "serial" / "metrics.csv")))
    assert len(rows) == 3 * 6


def test_scheduler_needs_the_dask_backend(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "evaluate.py"),
            "--scheduler",
            "tcp://127.0.0.1:1",
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 2 and "needs --backend dask" in res.stderr


TINY = """
USVGainTuning-v0:
  n_envs: 2
  n_timesteps: 512
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16])"
  env_kwargs:
    scenario: random
    horizon: 20.0
"""


def test_train_several_seeds_as_tasks(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = tmp_path / "tiny.yml"
    cfg.write_text(TINY)
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "train.py"),
            "--config",
            str(cfg),
            "--out",
            str(tmp_path),
            "--seeds",
            "3,4",
            "--backend",
            "processes",
            "--workers",
            "2",
            "--eval-freq",
            "512",
            "--eval-episodes",
            "1",
            "--checkpoint-freq",
            "512",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    for k in (3, 4):
        run = tmp_path / "tiny" / f"seed{k}"  # <out>/<config stem>/seed<k>/
        assert (run / "model.zip").exists() and (run / "run.json").exists()
        assert f'"seed": {k}' in (run / "run.json").read_text()
    assert (tmp_path / "tiny" / "training_curves.png").is_file()  # every seed's validation curve on one plot


def _die_once(task):
    import os

    value, marker = task
    if marker is not None and not Path(marker).exists():
        Path(marker).write_text("died once")
        os._exit(1)  # the worker process is lost mid-run
    return value + 100


@pytest.mark.parametrize("backend", [b for b in _backends() if b != "serial"])
def test_a_lost_worker_has_its_tasks_rescheduled(tmp_path, backend):
    marker = tmp_path / "marker"
    tasks = [(i, str(marker) if i == 1 else None) for i in range(4)]
    assert run_tasks(_die_once, tasks, backend, workers=2) == [100, 101, 102, 103]
    assert marker.exists()


def test_dask_scheduler_problems_fail_within_the_timeout(tmp_path):
    """Issue 11 item 11: distributed waits forever for a missing scheduler file; we fail at once, and a file
    pointing at nothing fails after ``timeout`` seconds, both as BackendError."""
    import json
    import socket
    import time

    pytest.importorskip("distributed")
    t0 = time.monotonic()
    with pytest.raises(BackendError, match="does not exist"):
        run_tasks(abs, [1], "dask", scheduler=str(tmp_path / "missing.json"), timeout=1)
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(BackendError, match="has no 'address'"):
        run_tasks(abs, [1], "dask", scheduler=str(bad), timeout=1)
    assert time.monotonic() - t0 < 5
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dead = tmp_path / "dead.json"
    dead.write_text(json.dumps({"address": f"tcp://127.0.0.1:{port}"}))
    t0 = time.monotonic()
    with pytest.raises(BackendError, match="within 1 s"):
        run_tasks(abs, [1], "dask", scheduler=str(dead), timeout=1)
    assert time.monotonic() - t0 < 10
    with pytest.raises(BackendError, match="timeout must be"):
        run_tasks(abs, [1], "serial", timeout=0)
