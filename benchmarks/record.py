"""The machine record, where a run's outputs go, the per-machine result files and their markdown tables.

A run writes ``results.json`` (and ``scaling.png`` when the curve ran) into its output directory. Only
``--record`` writes into ``benchmarks/``: it merges the run's results into the machine's own file
``benchmarks/results/<cpu-slug>.json`` (one file per CPU model, each result stamped with the run it came
from) and copies that merged record to ``benchmarks/results.json`` (the latest machine recorded).
Without ``--record`` nothing under ``benchmarks/`` is written: the default output directory is
``runs/benchmarks/<UTC timestamp>/`` (untracked), or ``--out DIR``.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import re
import subprocess
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RECORD_JSON = HERE / "results.json"  # the latest machine recorded (committed)
RECORD_PNG = HERE / "scaling.png"
MACHINES_DIR = HERE / "results"  # one file per CPU model (committed)
RUNS_DIR = ROOT / "runs" / "benchmarks"  # default output of unrecorded runs (untracked, see .gitignore)


def cpuinfo(text: str | None = None) -> dict:
    """CPU model name and vendor from ``/proc/cpuinfo`` (or ``text`` in its format); platform's guess elsewhere."""
    if text is None:
        try:
            text = Path("/proc/cpuinfo").read_text()
        except OSError:
            text = ""
    out: dict = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and "cpu" not in out:
            out["cpu"] = value.strip()
        elif key == "vendor_id" and "cpu_vendor" not in out:
            out["cpu_vendor"] = value.strip()
    out.setdefault("cpu", platform.processor() or platform.machine() or "unknown")
    out.setdefault("cpu_vendor", "unknown")
    return out


def cpu_slug(cpu: str) -> str:
    """File-name slug of a CPU model: ``"Intel(R) Xeon(R) Processor"`` -> ``"intel-xeon-processor"``."""
    s = re.sub(r"\((r|tm|c)\)", " ", cpu.lower())
    s = re.sub(r"[^a-z0-9.]+", "-", s).strip("-.")
    return s or "unknown-cpu"


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def load_average() -> list[float] | None:
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def machine_info() -> dict:
    """What the numbers depend on: CPU, cores, versions, commit, and the load when the run started."""
    import gymnasium
    import numba
    import numpy as np

    info = {
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        **cpuinfo(),
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average_at_start": load_average(),  # 1, 5, 15 min; above ~0.5 another process was running
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_threads": numba.get_num_threads(),
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": None,
        "torch": None,
        "git_commit": None,
        "git_dirty": None,
    }
    for mod in ("stable_baselines3", "torch"):
        with contextlib.suppress(ImportError):
            info[mod] = __import__(mod).__version__
    with contextlib.suppress(Exception):
        info["git_commit"] = _git("rev-parse", "HEAD")
        info["git_dirty"] = bool(_git("status", "--porcelain", "--untracked-files=no"))
    return info


def default_out_dir(now: datetime | None = None) -> Path:
    now = now or datetime.now(timezone.utc)
    return RUNS_DIR / now.strftime("%Y%m%dT%H%M%SZ")


def _write_json(path: Path, payload: dict) -> None:
    from usv_gym.io import atomic_write_json

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, payload)


def write_run(out_dir: Path, payload: dict) -> Path:
    """Write one run's ``results.json`` into ``out_dir`` (created); returns the file."""
    path = Path(out_dir) / "results.json"
    _write_json(path, payload)
    return path


def record(payload: dict, machines_dir: Path = MACHINES_DIR, latest: Path = RECORD_JSON) -> Path:
    """Merge a run into its machine's file (results of ids not in this run are kept) and copy it to ``latest``.

    Each result carries ``run`` (date, commit, dirty, command, load) so a merged file says where every
    number came from."""
    machine = payload["machine"]
    path = Path(machines_dir) / f"{cpu_slug(machine['cpu'])}.json"
    merged = json.loads(path.read_text()) if path.exists() else {"results": {}}
    stamp = {
        "date_utc": machine.get("date_utc"),
        "git_commit": machine.get("git_commit"),
        "git_dirty": machine.get("git_dirty"),
        "command": payload.get("command"),
        "load_average_at_start": machine.get("load_average_at_start"),
        "load_average_at_end": machine.get("load_average_at_end"),
    }
    results = dict(merged.get("results", {}))
    for bid, res in payload["results"].items():
        results[bid] = {**res, "run": stamp}
    merged = {**{k: v for k, v in payload.items() if k != "results"}, "results": results}
    _write_json(path, merged)
    _write_json(Path(latest), merged)
    return path


def machine_files(machines_dir: Path = MACHINES_DIR, latest: Path = RECORD_JSON) -> list[tuple[str, dict]]:
    """(CPU model, record) for every machine recorded; ``latest`` counts for its CPU if it has no own file."""
    seen: dict[str, dict] = {}
    for f in sorted(Path(machines_dir).glob("*.json")):
        with contextlib.suppress(OSError, ValueError, KeyError):
            rec = json.loads(f.read_text())
            seen[rec["machine"]["cpu"]] = rec
    with contextlib.suppress(OSError, ValueError, KeyError):
        rec = json.loads(Path(latest).read_text())
        seen.setdefault(rec["machine"]["cpu"], rec)
    return list(seen.items())


def _num(x, unit: str) -> str:
    if x is None:
        return "–"
    if unit == "s":
        return f"{x:.1f} s"
    if unit == "x":
        return f"{x:.2f}×"
    return f"{x:,.0f} {unit}".strip()


def markdown_table(rec: dict) -> str:
    """One machine's results as a markdown table, headed by the machine (CPU, cores, load, versions)."""
    m = rec["machine"]
    load = m.get("load_average_at_start")
    head = (
        f"**{m['cpu']}** ({m.get('cpu_vendor', '?')}, {m.get('cores', '?')} cores), Python {m.get('python')}, "
        f"numba {m.get('numba')}, numpy {m.get('numpy')}, gymnasium {m.get('gymnasium')}, "
        f"SB3 {m.get('stable_baselines3')}, torch {m.get('torch')}; "
        f"{m.get('date_utc', '?')[:10]}, commit `{(m.get('git_commit') or '?')[:7]}`"
        + (" (dirty tree)" if m.get("git_dirty") else "")
        + (f", 1-min load at start {load[0]:.1f}" if load else "")
    )
    rows = ["| id | benchmark | value | reference, same run | ratio | target | met |", "|---|---|---|---|---|---|---|"]
    for bid, r in rec["results"].items():
        if bid == "S":
            rows.append(f"| S | {r['name']} | {r.get('note', '')} | | | | |")
            continue
        if r.get("value") is None:
            rows.append(f"| {bid} | {r['name']} | not available | {r.get('note', '')} | | | |")
            continue
        ref = f"{r['reference']}: {_num(r.get('reference_value'), '')}" if r.get("reference") else "–"
        ratio = _num(r.get("ratio"), "x") if r.get("ratio") is not None else "–"
        met = {True: "yes", False: "**no**", None: "–"}[r.get("passed")]
        bound = r.get("extra", {}).get("bound_ratio")
        if bound is not None:
            ratio += f" (bound {bound:.2f}×)"
        rows.append(
            f"| {bid} | {r['name']} | {_num(r['value'], r.get('unit', ''))} | {ref} | {ratio} | "
            f"{r.get('target', '')} | {met} |"
        )
    run_dates = {(r.get("run") or {}).get("git_commit", "")[:7] for r in rec["results"].values() if r.get("run")} - {""}
    tail = f"\n\nResults from commits {', '.join(sorted(run_dates))}." if len(run_dates) > 1 else ""
    return head + "\n\n" + "\n".join(rows) + tail


def render_tables(machines_dir: Path = MACHINES_DIR, latest: Path = RECORD_JSON) -> str:
    recs = machine_files(machines_dir, latest)
    if not recs:
        return "no machine recorded (run `python -m benchmarks --record`)"
    return "\n\n".join(f"### {cpu}\n\n{markdown_table(rec)}" for cpu, rec in recs)
