#!/usr/bin/env python
"""Evaluate controllers on usv-gym scenarios; with no arguments, reproduce the paper (docs/control_design.md §5–6).

    python evaluate.py                                   # both paper scenarios × all controllers → results/paper/
    python evaluate.py --scenarios robustness --seeds 0-99 --controllers smc,aismc-ndo --out results/robust
    python evaluate.py --set dt=0.1 --set horizon=150    # scenario field overrides

Writes ``metrics.csv`` (one row per scenario × controller × seed), ``report.md`` (the paper's Table 2
beside ours, the fixed-time study, what reproduces and what does not) and PNG figures matching the
paper's Figures 3–13. Every file is written to a temporary name and moved into place (atomic).
All controllers of one scenario run in one native vector env (one row per controller × seed), each
controller batched over its seeds, so a run costs one compiled env step per control period.

No lost work: each scenario's seeds are run in chunks (``--chunk-size``); after each chunk its per-episode
metrics (full precision, with whether the episode terminated) are written atomically to
``<out>/episodes/<scenario>/<chunk>.json``. ``--resume`` reuses the finished chunks of an interrupted run
with the same settings (checked by a fingerprint of scenario, controllers, threshold and policy files) and
runs only the missing ones, so its outputs are bitwise those of an uninterrupted run with the same chunks.
Rows are independent: the analytic controllers' rows are bitwise the same for any chunking; RL-SMC's agree
to ~1e-7 relative across chunk sizes (torch's float32 matrix products depend on the batch size). The
figures need full histories of the first seed only: kept from the first chunk, or, when resuming with the
first chunk done, that chunk is re-run (same batch, same histories).

Lost episodes are results: an episode that terminates before the horizon (lost_distance, non-finite
state) is a row with ``lost`` True, its metrics over the run up to termination and NaN steady-window
metrics if it ended before ``steady_from`` (:mod:`usv_gym.metrics`); means and CIs exclude NaN and say how
many they excluded. A controller that raises (e.g. a NaN action) fails only its own episodes (``lost``,
NaN metrics, the exception in ``error``); the campaign goes on and nothing is retried. ``metrics.csv`` also
records each episode's vessel and sea state, so any reader can stratify.

Bad input (unknown controller or scenario, bad --set/--seeds, missing or corrupt --model or tuned gains,
an --out that cannot be written or is in use by another evaluation, an unreachable Dask scheduler) exits
with status 2 and one line ``evaluate.py: error: ...``. A chunk file that is not valid is named in a warning
and recomputed.
"""

from __future__ import annotations

import argparse
import ast
import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from anywhere, before the package is (re)installed
    sys.path.insert(0, str(ROOT))


import controllers  # noqa: E402
import usv_gym  # noqa: E402  (registers the env ids)
from usv_gym.cli import OneLineArgumentParser, UsageError, one_line  # noqa: E402
from usv_gym.evaluation.runner import EpisodeFault, Run, fixed_time_study, run_scenario  # noqa: E402
from usv_gym.io import atomic_write_bytes as atomic_write  # noqa: E402
from usv_gym.io import atomic_write_json  # noqa: E402
from usv_gym.metrics import METRIC_NAMES, summarize  # noqa: E402
from usv_gym.parallel import BACKENDS, CONNECT_TIMEOUT, BackendError, run_tasks  # noqa: E402
from usv_gym.scenarios import SCENARIOS, make_scenario  # noqa: E402
from usv_gym.vessels import get_vessel  # noqa: E402

PAPER_SCENARIOS = ("paper-line", "paper-sine")
PRETRAINED = ROOT / "agents" / "pretrained"
# The paper's Table 2 (docs/control_design.md §1.8): RMSE [m], IAE [m·s], t_c [s], chattering, effort ("N·m").
PAPER_TABLE2 = {
    "pid": (1.02, 31.4, 52, "High", 380),
    "smc": (0.61, 22.8, 37, "Medium", 295),
    "aismc-ndo": (0.33, 10.9, 20, "Low", 240),
}
# Figure numbers of the paper for the two scenarios (Figures 3–7 line, 8–12 curve, 13 disturbance estimate)
FIG_NUMBERS = {
    "paper-line": {"path": 3, "tracking": 4, "position_error": 5, "velocity_error": 6, "control": 7},
    "paper-sine": {"path": 8, "tracking": 9, "position_error": 10, "velocity_error": 11, "control": 12},
}
FIG_CONTROLLERS = ("pid", "smc", "aismc-ndo", "rl-smc")  # the paper's comparison (+ RL-SMC when it exists)
COLORS = {
    "pid": "tab:orange",
    "smc": "tab:green",
    "smc-sign": "tab:olive",
    "aismc-ndo": "tab:blue",
    "paper-literal": "tab:red",
    "rl-smc": "tab:purple",
    "aismc-ndo-tuned": "tab:cyan",
}
LABELS = {
    "pid": "PID",
    "smc": "SMC (sat)",
    "smc-sign": "SMC (sign)",
    "aismc-ndo": "AISMC-NDO",
    "paper-literal": "paper eqs. 18-19 as printed",
    "rl-smc": "RL-SMC",
    "aismc-ndo-tuned": "AISMC-NDO (tuned)",
}
# Default set for randomised comparisons (the paper reproduction runs every registered controller).
COMPARISON_CONTROLLERS = ("pid", "smc", "aismc-ndo", "aismc-ndo-tuned", "rl-smc")
# Automatic chunk size: about this many (row × step) per chunk, a few seconds of simulation on one core.
CHUNK_ROW_STEPS = 1_000_000
EPISODES_FORMAT = 2  # version of the <out>/episodes/<scenario>/<chunk>.json files
# one per-episode record (a chunk row, a metrics.csv row), in column order
RECORD_KEYS = ("scenario", "controller", "seed", "vessel", "sea_state", "lost", *METRIC_NAMES, "error")
CHUNK_KEYS = frozenset({"format", "fingerprint", "scenario", "controllers", "seeds", "rows"})
LOCK_NAME = ".evaluate.lock"  # in --out, held (flock) by the running evaluation, holds its PID
# policy files behind registered controllers, part of the resume fingerprint (name → files)
_POLICY_FILES: dict[str, list[Path]] = {}


# ---------------------------------------------------------------------------------------------- setup
def register_rl_smc(model: str | None = None) -> bool:
    """Register ``"rl-smc"`` (:class:`agents.rl_smc.RLSMC`) from ``model`` (a policy directory with model.zip and
    metadata.json, or a model .zip with metadata.json beside it) or, by default, the policy shipped in
    agents/pretrained/. Returns whether it is available; without a policy it is simply left out."""
    try:
        from agents.ppo import ConfigError
        from agents.rl_smc import RLSMC, pretrained_available
    except ImportError:  # the RL extra (stable-baselines3, torch) is not installed
        if model is not None:
            raise UsageError("--model needs the RL extra: pip install 'usv-gym[rl]'") from None
        return False
    if model is None:
        if not pretrained_available(PRETRAINED):
            return False
        policy_dir, zip_path = PRETRAINED, None
    else:
        mp = Path(model)
        policy_dir, zip_path = (mp, None) if mp.is_dir() else (mp.parent, mp)
        try:  # fail now, with a one-line reason, rather than in the middle of a run
            RLSMC("paper", policy_dir, zip_path)
        except (ConfigError, OSError) as exc:
            raise UsageError(f"--model: {exc}") from None

    def build(vessel, **kw):
        try:
            return RLSMC(vessel, policy_dir, zip_path, **kw)
        except (ConfigError, OSError) as exc:  # e.g. a corrupt shipped policy
            raise UsageError(f"rl-smc policy in {policy_dir}: {exc}") from None

    controllers.register("rl-smc", build, overwrite=True)
    model_file = zip_path or policy_dir / "model.zip"  # (RLSMC reads the statistics beside the model)
    _POLICY_FILES["rl-smc"] = [model_file, model_file.with_name("vecnormalize.pkl"), policy_dir / "metadata.json"]
    return True


def register_tuned(path: Path | None = None) -> bool:
    """Register ``"aismc-ndo-tuned"``: AISMC-NDO with the fixed gains of agents/pretrained/tuned_gains.json
    (differential evolution over the RL gain set on the training distribution, :mod:`agents.tune_fixed`).

    Returns whether the file exists. A corrupt file (not JSON, missing keys, invalid gains) raises
    :class:`UsageError`; the name is registered all the same, and building it raises that error."""
    path = PRETRAINED / "tuned_gains.json" if path is None else Path(path)
    if not path.exists():
        return False
    error = None
    try:
        data = json.loads(path.read_text())
        gains, vessel_name = dict(data["gains"]), data.get("vessel", "djp-monohull")
        base = data.get("base_controller", "aismc-ndo")
        controllers.make(base, vessel_name, **gains)  # validates the base name, the vessel and every gain
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        error = UsageError(f"{path} is corrupt: {one_line(exc) or type(exc).__name__}")

    def build(vessel, **kw):
        if error is not None:
            raise error
        if vessel.name != get_vessel(vessel_name).name:
            raise UsageError(f"aismc-ndo-tuned was tuned for {vessel_name!r}, not {vessel.name!r}")
        return controllers.make(base, vessel, **{**gains, **kw})

    controllers.register("aismc-ndo-tuned", build, overwrite=True)
    _POLICY_FILES["aismc-ndo-tuned"] = [path]
    if error is not None:
        raise error
    return True


class OutputLock:
    """Exclusive use of one --out directory: the file ``<out>/.evaluate.lock`` holds the PID of the evaluation
    writing there, under an advisory ``fcntl.flock``. The kernel drops the lock when its process dies (even by
    SIGKILL), so a lock file left behind is stale and simply taken over; a live one makes a second evaluation
    into the same --out refuse. Without fcntl (Windows) the file is created with O_CREAT|O_EXCL and a lock
    whose PID no longer runs is taken over."""

    def __init__(self, out: Path):
        self.out, self.path, self.fd, self.stale_pid = Path(out), Path(out) / LOCK_NAME, None, None

    def _busy(self, pid) -> UsageError:
        return UsageError(
            f"--out {self.out} is in use by another evaluation (PID {pid if pid else 'unknown'}, lock file "
            f"{self.path}); wait for it to finish or choose another --out"
        )

    def _unwritable(self, exc: OSError) -> UsageError:
        return UsageError(f"--out {self.out} is not writable: {exc.strerror or exc}")

    @staticmethod
    def _pid_in(fd) -> int | None:
        try:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
            return int(text) if text.isdigit() else None
        except OSError:
            return None

    def acquire(self) -> OutputLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self._acquire_exclusive()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise self._unwritable(exc) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                pid = self._pid_in(fd)
                os.close(fd)
                raise self._busy(pid) from None
            try:  # the holder before us may have unlinked the file we opened: lock the one at the path
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        old = self._pid_in(fd)
        self.stale_pid = old if old != os.getpid() else None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            os.close(fd)
            raise self._unwritable(exc) from None
        self.fd = fd
        return self

    def _acquire_exclusive(self) -> OutputLock:  # pragma: no cover - exercised on Windows only
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                text = self.path.read_text(errors="replace").strip()
                pid = int(text) if text.isdigit() else None
                try:
                    if pid is None:
                        raise ProcessLookupError
                    os.kill(pid, 0)
                except OSError:  # no such process (or no PID in the file): stale
                    self.stale_pid = pid
                    self.path.unlink(missing_ok=True)
                    continue
                raise self._busy(pid) from None
            except OSError as exc:
                raise self._unwritable(exc) from None
            os.write(fd, f"{os.getpid()}\n".encode())
            self.fd = fd
            return self
        raise self._busy(None)

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still holding it: the next one locks a fresh file
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


_HELD_LOCKS: list[OutputLock] = []


def parse_seeds(text: str) -> list[int]:
    """'0-99' → 0..99, '1,5,7' → [1, 5, 7], mixtures like '0-3,10' allowed."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, "")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise argparse.ArgumentTypeError(f"seed range {part!r} is empty")
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected non-negative integers or ranges like '0-99', got {part!r}"
            ) from None
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"--seeds must list non-negative integers, got {text!r}")
    return list(dict.fromkeys(seeds))


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set expects FIELD=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        try:
            out[key.strip()] = ast.literal_eval(val)
        except (ValueError, SyntaxError):
            out[key.strip()] = val  # plain strings, e.g. vessel=cybership2
    return out


def _number_list(positive: bool):
    def parse(text: str) -> list[float]:
        try:
            vals = [float(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if not vals or not all(math.isfinite(v) and (v > 0 or not positive) for v in vals):
            kind = "positive finite" if positive else "finite"
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind} numbers, got {text!r}")
        return vals

    return parse


def _positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return v

    return parse


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="evaluate.py",
        description="Closed-loop evaluation of the usv-gym controllers. With no arguments: the paper reproduction "
        "(paper-line and paper-sine × every controller) into results/paper/. Per-episode results are written "
        "chunk by chunk to <out>/episodes/ (see --chunk-size, --resume). metrics.csv has one row per episode: "
        "scenario, controller, seed, vessel, sea_state (empty when the disturbance ignores it), lost (terminated "
        "before the horizon; steady-window metrics are nan if it ended before steady_from), the metrics, and "
        "error (a controller's exception: that episode only fails, the run goes on). summary.csv counts lost "
        "episodes (n_lost) and the NaN left out of each mean (n_nan). Bad input exits with status 2 and a "
        "one-line message.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--scenarios",
        default=",".join(PAPER_SCENARIOS),
        help=f"comma-separated scenario presets, from {sorted(SCENARIOS)}",
    )
    p.add_argument(
        "--controllers",
        default=None,
        help="comma-separated controller names. Default for the paper scenarios: every registered controller ("
        f"{','.join(controllers.names())}, plus rl-smc if agents/pretrained/ holds a policy); for other scenarios: "
        f"{','.join(COMPARISON_CONTROLLERS)} (aismc-ndo-tuned: the fixed gains of agents/pretrained/tuned_gains.json)",
    )
    p.add_argument(
        "--seeds",
        default="0",
        type=parse_seeds,
        help="episode seeds, used by randomised scenarios (paths, sea states, mismatch): a range '0-99', "
        "a list '1,5,7' or both '0-9,42'. Deterministic scenarios give identical rows",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default: results/paper for the paper scenarios, else results/<scenarios>). "
        f"One evaluation at a time: a running one holds {LOCK_NAME} there (with its PID) and a second one into "
        "the same directory exits with status 2 naming that PID; a lock left by a killed run is taken over. "
        "An --out that cannot be written exits with status 2",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field for every scenario, e.g. --set dt=0.1 --set sea_state=4 "
        "--set vessel=cybership2 (repeatable; values parsed as Python literals)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-study", action="store_true", help="skip the fixed-time study (convergence vs initial state)")
    p.add_argument(
        "--study-distances",
        default="5,10,20,50,100,200,350,500",
        type=_number_list(positive=True),
        help="initial distances [m] of the fixed-time study (paper vessel, paper-line reference)",
    )
    p.add_argument(
        "--study-headings",
        default="0,90,180,270",
        type=_number_list(positive=False),
        help="initial headings [deg] of the fixed-time study",
    )
    p.add_argument(
        "--threshold",
        type=_positive(float),
        default=None,
        help="convergence threshold [m] (default 1 m for the paper vessel, scaled by length for others)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="RL-SMC policy to evaluate as 'rl-smc': a run directory or policy directory (model.zip + metadata.json) "
        "or a model .zip (default: the shipped agents/pretrained/). model.zip and vecnormalize.pkl are pickles: "
        "loading them runs any code they contain, so pass only files you trust",
    )
    p.add_argument(
        "--chunk-size",
        type=_positive(int),
        default=None,
        metavar="SEEDS",
        help="seeds per chunk: each scenario's seeds run in chunks of this many (one batch of controllers × "
        "chunk seeds each), and each finished chunk's per-episode metrics are written atomically to "
        "<out>/episodes/<scenario>/<chunk>.json. Analytic controllers' results do not depend on it; RL-SMC's "
        "agree to ~1e-7 relative (torch float32 batching). Default: automatic (deterministic), about "
        f"{CHUNK_ROW_STEPS:.0e} (row × step) per chunk, a few seconds of work",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run into the same --out: reuse every finished chunk in <out>/episodes/ "
        "produced with the same settings (scenario fields, controllers, threshold, policy files) and run only "
        "the missing ones; the outputs equal those of an uninterrupted run (give the same --chunk-size, if any). "
        "A file in a chunk's place that is not a valid chunk (not JSON, wrong keys or types, non-finite metrics "
        "where the episode was not lost, other settings, a directory) is named in a warning on stderr and "
        "recomputed. Without it every chunk is rerun",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="where the chunks run: 'serial' (this process), 'processes' (local worker processes) or 'dask' "
        "(a Dask cluster, see --scheduler; needs pip install 'usv-gym[distributed]'). Results are identical "
        "for every backend and worker count. Default: processes when a scenario has several chunks and more "
        "than 16 episodes, else serial",
    )
    p.add_argument(
        "--workers",
        type=_positive(int),
        default=None,
        help="worker processes for --backend processes, or for the LocalCluster that --backend dask starts when "
        "no --scheduler is given (default: the usable CPU cores)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="with --backend dask: an existing scheduler ('tcp://host:8786') or a scheduler file (*.json, e.g. "
        "from dask-jobqueue or dask-mpi); without it a LocalCluster is started. A missing or unreadable file "
        "fails at once; a scheduler that does not answer, or has no worker, within --scheduler-timeout fails "
        "then (status 2, one line)",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=_positive(float),
        default=CONNECT_TIMEOUT,
        metavar="SECONDS",
        help="with --scheduler: seconds to wait for the Dask scheduler to answer and to have at least one worker",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar and no notes on stderr (warnings, e.g. a rejected chunk file, are still printed)",
    )
    # --- coverage matrix (usv_gym.coverage): a separate run with its own output directory
    p.add_argument(
        "--matrix",
        action="store_true",
        help="run the coverage matrix instead (vessels x path presets x pid/smc/aismc-ndo x {calm, rough}, "
        "random starts; usv_gym.coverage) over --seeds (default here 0-2) and write episodes.csv, matrix.csv, "
        "matrix.md and matrix.png into --out (default results/matrix)",
    )
    return p


def _run_matrix(args) -> int:
    """``--matrix``: the coverage matrix of :mod:`usv_gym.coverage` (the logic lives there)."""
    from usv_gym import coverage

    seeds = list(args.seeds) if list(args.seeds) != [0] else [0, 1, 2]  # --seeds default 0 means: 0-2 here
    note = None if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    rows = coverage.run_matrix(seeds=seeds, progress=note)
    paths = coverage.write_matrix(rows, args.out or "results/matrix", figure=not args.no_figures)
    print(open(paths["markdown"], encoding="utf-8").read())
    return 0


# ---------------------------------------------------------------------------------------------- running
# the closed-loop runs live in usv_gym.evaluation.runner


@dataclass
class ScenarioResult:
    """Every controller × seed episode of one scenario: records (:data:`RECORD_KEYS`; order: controllers, then
    seeds), whether each episode was lost (same order), and the first seed's full histories for the figures
    (None if no controller ran the first chunk whole)."""

    scenario: object
    names: list[str]
    seeds: list[int]
    rows: list[dict]
    terminated: np.ndarray  # (len(names) * len(seeds),) bool: lost, row ci * len(seeds) + si
    first: Run | None = None


def _uses_sea_state(sc) -> bool:
    """Whether the scenario's disturbance depends on the sea state ("paper" and "none" do not)."""
    d = sc.disturbance
    names = d.split("+") if isinstance(d, str) else d
    return not (isinstance(names, (list, tuple)) and set(names) <= {"paper", "none"})


def _row(sc, controller: str, seed: int, sea_state, lost: bool, metrics: dict, error: str = "") -> dict:
    """One per-episode record, keys in :data:`RECORD_KEYS` order (the metrics.csv columns)."""
    ss = int(sea_state) if sea_state is not None and _uses_sea_state(sc) else None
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


def metrics_rows(runs: list[Run], threshold_for) -> list[dict]:
    """Per-episode records of finished runs: metrics (NaN steady window for episodes lost before it),
    vessel, sea state and whether the episode was lost (terminated before the horizon)."""
    rows = []
    for run in runs:
        thr = threshold_for(run.scenario)
        for ci, nm in enumerate(run.names):
            for si, seed in enumerate(run.seeds):
                j = run.row(ci, si)
                m = summarize(run.trajectory(ci, si), threshold=thr)
                rows.append(_row(run.scenario, nm, seed, run.sea_state[j], run.terminated[j], m))
    return rows


def split_chunks(seeds: list[int], chunk_size: int) -> list[list[int]]:
    return [seeds[i : i + chunk_size] for i in range(0, len(seeds), chunk_size)]


def auto_chunk_size(n_controllers: int, n_steps: int) -> int:
    """Seeds per chunk so that a chunk is about :data:`CHUNK_ROW_STEPS` (row × step): a few seconds."""
    return max(1, CHUNK_ROW_STEPS // max(1, n_controllers * n_steps))


def chunk_path(ep_dir: Path, k: int, chunk: list[int]) -> Path:
    return ep_dir / f"{k:04d}_seeds{chunk[0]}-{chunk[-1]}.json"


def _file_digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def fingerprint(scenario, names: list[str], threshold: float) -> str:
    """What a chunk's rows depend on besides its seeds: the resolved scenario (every field), the controllers
    in order, the convergence threshold and the bytes of the policy files behind registered controllers."""
    policies = {nm: [_file_digest(Path(f)) for f in _POLICY_FILES.get(nm, [])] for nm in names}
    key = {
        "format": EPISODES_FORMAT,
        "scenario": repr(scenario),
        "controllers": list(names),
        "threshold": repr(float(threshold)),
        "policies": policies,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def chunk_records(run: Run, thr: float) -> list:
    """Per-episode records of one finished chunk (:data:`RECORD_KEYS`), in controller, then seed order."""
    return metrics_rows([run], lambda sc: thr)


def _failed_row(sc, controller: str, seed: int, exc: BaseException) -> dict:
    """The record of an episode whose controller (or the env, on its output) raised: lost, every metric NaN."""
    return _row(sc, controller, seed, None, True, dict.fromkeys(METRIC_NAMES, math.nan), _error_text(exc))


def _error_text(exc: BaseException) -> str:
    return one_line(exc)[:500]


def simulate_chunk(sc, names: list[str], seeds: list[int], thr: float, want_first: bool, progress=None):
    """Records of one chunk and (if ``want_first``) the first seed's histories.

    A controller that raises (a deterministic fault, e.g. a NaN action) does not end the campaign and is
    not retried as a whole: the chunk is re-run one controller at a time, and a failing controller one seed
    at a time, so only the episodes that fail are recorded as failed (``lost``, NaN metrics, ``error``).
    Only faults while stepping (:class:`EpisodeFault`) are isolated; set-up errors still stop the run.
    Analytic controllers' rows are bitwise the same whatever the batch (RL-SMC's to ~1e-7), so the good
    rows are those of an undisturbed run."""
    try:
        run = run_scenario(sc, names, seeds, progress)
        return chunk_records(run, thr), (run.first_seed() if want_first else None)
    except EpisodeFault:
        pass
    records, whole = [], []
    for nm in names:
        try:
            records += chunk_records(run_scenario(sc, [nm], seeds), thr)
            whole.append(nm)
            continue
        except EpisodeFault:
            pass
        for seed in seeds:
            try:
                records += chunk_records(run_scenario(sc, [nm], [seed]), thr)
            except EpisodeFault as exc:
                records.append(_failed_row(sc, nm, seed, exc))
    first = None
    if want_first and whole:  # the figures show the controllers that ran the whole chunk
        first = run_scenario(sc, whole, seeds).first_seed()
    return records, first


def run_chunk(task: dict, progress=None) -> tuple[list, Run | None]:
    """One chunk: the unit of work of every backend. A pure function of ``task`` (scenario, controllers, seeds,
    threshold, policy), so it gives the same records in this process, a worker process or a Dask worker.
    Returns (records, the first seed's full histories if ``task["want_first"]``)."""
    import os

    marker = os.environ.get("USV_GYM_FAIL_ONCE")  # test hook: the first task to see it fails once
    if marker and not os.path.exists(marker):
        open(marker, "w").close()
        raise RuntimeError("injected failure (USV_GYM_FAIL_ONCE)")
    names = task["names"]
    if "rl-smc" in names and "rl-smc" not in controllers.CONTROLLERS:
        register_rl_smc(task["model"])
    if "aismc-ndo-tuned" in names and "aismc-ndo-tuned" not in controllers.CONTROLLERS:
        register_tuned()
    return simulate_chunk(task["scenario"], names, task["seeds"], task["threshold"], task["want_first"], progress)


def write_chunk(path: Path, fp: str, scenario: str, names: list[str], seeds: list[int], records: list) -> list:
    """Write one finished chunk's records at full precision (JSON floats round-trip exactly), atomically.
    Whatever is not a regular file in its place (a directory) is moved aside to ``<name>.invalid``."""
    try:
        if path.is_dir() or (path.exists() and not path.is_file()):
            aside = path.with_name(path.name + ".invalid")
            k = 0
            while aside.exists() or aside.is_symlink():
                k += 1
                aside = path.with_name(f"{path.name}.invalid{k}")
            path.rename(aside)
        atomic_write_json(
            path,
            {
                "format": EPISODES_FORMAT,
                "fingerprint": fp,
                "scenario": scenario,
                "controllers": names,
                "seeds": seeds,
                "rows": records,
            },
        )
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    return records


class InvalidChunk(ValueError):
    """A file in a chunk's place that is not a valid chunk for these settings (the reason is the message)."""


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_chunk(data, fp: str, names: list[str], seeds: list[int], scenario: str | None, vessel: str | None) -> list:
    """The records of a parsed chunk file if it is exactly what this run would write, else :class:`InvalidChunk`.

    Schema: the keys :data:`CHUNK_KEYS`; format, fingerprint, controllers and seeds equal to this run's; one
    row per controller × seed in order, each with exactly the keys :data:`RECORD_KEYS`, of their types (no
    booleans for numbers). An episode that was not lost has finite metrics (t_conv may be +inf: it never
    converged); NaN (and infinities) appear only in lost episodes (steady window empty, non-finite state,
    a failing controller, which also sets ``error``)."""
    if not isinstance(data, dict) or set(data) != CHUNK_KEYS:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise InvalidChunk(f"keys {got}, expected {sorted(CHUNK_KEYS)}")
    if not _is_int(data["format"]) or data["format"] != EPISODES_FORMAT:
        raise InvalidChunk(f"format {data['format']!r}, expected {EPISODES_FORMAT}")
    if data["fingerprint"] != fp:
        raise InvalidChunk("made with other settings (fingerprint differs)")
    if scenario is not None and data["scenario"] != scenario:
        raise InvalidChunk(f"scenario {data['scenario']!r}, expected {scenario!r}")
    if data["controllers"] != names or not isinstance(data["seeds"], list) or not all(map(_is_int, data["seeds"])):
        raise InvalidChunk("controllers or seeds differ")
    if data["seeds"] != seeds:
        raise InvalidChunk("controllers or seeds differ")
    records = data["rows"]
    expected = [(nm, s) for nm in names for s in seeds]
    if not isinstance(records, list) or len(records) != len(expected):
        raise InvalidChunk(f"rows is not a list of {len(expected)} episodes")
    for r, (nm, seed) in zip(records, expected):
        if not isinstance(r, dict) or set(r) != set(RECORD_KEYS):
            extra = sorted(set(r) - set(RECORD_KEYS)) if isinstance(r, dict) else type(r).__name__
            raise InvalidChunk(f"an episode record has the wrong keys (unexpected: {extra})")
        where = f"episode ({nm}, seed {seed})"
        if r["controller"] != nm or not _is_int(r["seed"]) or r["seed"] != seed:
            raise InvalidChunk(f"rows out of order at {where}")
        if (scenario is not None and r["scenario"] != scenario) or (vessel is not None and r["vessel"] != vessel):
            raise InvalidChunk(f"{where}: scenario or vessel differ")
        if not (r["sea_state"] is None or (_is_int(r["sea_state"]) and 0 <= r["sea_state"] <= 6)):
            raise InvalidChunk(f"{where}: sea_state {r['sea_state']!r} is not an integer 0..6 or null")
        if not isinstance(r["lost"], bool) or not isinstance(r["error"], str) or (r["error"] and not r["lost"]):
            raise InvalidChunk(f"{where}: lost must be a boolean and error a string (set only if lost)")
        for k in METRIC_NAMES:
            v = r[k]
            if not _is_number(v):
                raise InvalidChunk(f"{where}: {k} = {v!r} is not a number")
            if not r["lost"] and not (math.isfinite(v) or (k == "t_conv" and v == math.inf)):
                raise InvalidChunk(f"{where}: {k} = {v!r} is not finite in an episode that was not lost")
    return records


def read_chunk(
    path: Path, fp: str, names: list[str], seeds: list[int], scenario: str | None = None, vessel: str | None = None
) -> tuple[list | None, str | None]:
    """(records, None) for a valid chunk; (None, None) if there is none; (None, reason) for anything else in
    its place (unreadable, a directory, too big, not JSON, nested too deep, not this run's schema)."""
    if not (path.exists() or path.is_symlink()):
        return None, None
    try:
        if not path.is_file():
            return None, "not a regular file"
        limit = 65536 + 4096 * len(names) * len(seeds)  # a row is well under 1 KiB
        with open(path, "rb") as f:
            raw = f.read(limit + 1)
        if len(raw) > limit:
            return None, f"larger than {limit} bytes"
        return check_chunk(json.loads(raw), fp, names, seeds, scenario, vessel), None
    except InvalidChunk as exc:
        return None, str(exc)
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None, f"not valid JSON ({type(exc).__name__})"


def load_chunk(path: Path, fp: str, names: list[str], seeds: list[int], **expect) -> list | None:
    """The records of a valid finished chunk, or None if the file is missing or not a valid chunk (see
    :func:`read_chunk`)."""
    return read_chunk(path, fp, names, seeds, **expect)[0]


@dataclass
class ScenarioPlan:
    """The chunks of one scenario; ``done[k]`` holds chunk k's reloaded records (``--resume``) or None (to run)."""

    scenario: object
    names: list[str]
    seeds: list[int]
    threshold: float
    fingerprint: str
    chunks: list[list[int]]
    paths: list[Path]
    done: list[list | None]
    invalid: list[tuple[Path, str]] = field(default_factory=list)  # files in a chunk's place that were rejected

    def steps(self, want_first: bool) -> int:
        """Control steps this plan will simulate (for the progress bar)."""
        n = sum(d is None for d in self.done) + (1 if want_first and self.done[0] is not None else 0)
        return n * self.scenario.n_steps


def plan_scenario(sc, names, seeds, chunk_size, thr, ep_dir: Path, resume: bool) -> ScenarioPlan:
    fp = fingerprint(sc, names, thr)
    chunks = split_chunks(seeds, chunk_size)
    paths = [chunk_path(ep_dir, k, c) for k, c in enumerate(chunks)]
    done, invalid = [], []
    for pth, c in zip(paths, chunks):
        rec, why = read_chunk(pth, fp, names, c, sc.name, sc.vessel_params.name) if resume else (None, None)
        done.append(rec)
        if why is not None:
            invalid.append((pth, why))
    return ScenarioPlan(sc, list(names), list(seeds), thr, fp, chunks, paths, done, invalid)


def evaluate_scenario(
    plan: ScenarioPlan,
    want_first: bool,
    progress=None,
    backend: str = "serial",
    workers: int | None = None,
    scheduler: str | None = None,
    model: str | None = None,
    timeout: float = CONNECT_TIMEOUT,
) -> ScenarioResult:
    """Run the missing chunks of ``plan`` on ``backend`` (writing each as it arrives) and gather every episode."""
    sc, names, seeds, thr, fp = plan.scenario, plan.names, plan.seeds, plan.threshold, plan.fingerprint
    records: dict[tuple[str, int], dict] = {}
    first = None
    todo = [k for k, rec in enumerate(plan.done) if rec is None]
    for rec in plan.done:
        for r in rec or ():
            records[(r["controller"], r["seed"])] = r
    tasks = [
        {
            "scenario": sc,
            "names": names,
            "seeds": plan.chunks[k],
            "threshold": thr,
            "model": model,
            "want_first": want_first and k == 0,
        }
        for k in todo
    ]

    def arrived(j, result):
        nonlocal first
        k = todo[j]
        rec, fs = result
        write_chunk(plan.paths[k], fp, sc.name, names, plan.chunks[k], rec)
        for r in rec:
            records[(r["controller"], r["seed"])] = r
        if fs is not None:
            first = fs
        if progress is not None and backend != "serial":
            progress.update(sc.n_steps)

    if backend == "serial":
        fn = lambda task: run_chunk(task, progress)  # noqa: E731  (in-process: the progress bar advances per step)
    else:
        import evaluate as this  # importable by name, so worker processes and Dask can unpickle the task function

        fn = this.run_chunk
    try:
        run_tasks(fn, tasks, backend, workers, scheduler, on_result=arrived, timeout=timeout)
    except BackendError as exc:
        raise UsageError(str(exc)) from None
    if want_first and first is None:
        # resumed with the first chunk done: re-run that chunk (the same batch, so bitwise the same histories,
        # RL-SMC included) for the first seed's figures; its rows were already loaded
        first = simulate_chunk(sc, names, plan.chunks[0], thr, True, progress)[1]
    rows = [records[(nm, s)] for nm in names for s in seeds]
    terminated = np.array([r["lost"] for r in rows], dtype=bool)
    scenario = first.scenario if first is not None else sc
    return ScenarioResult(scenario, list(names), list(seeds), rows, terminated, first)


# ---------------------------------------------------------------------------------------------- output


def write_csv(path: Path, rows: list[dict]) -> None:
    """metrics.csv: one row per episode, the columns :data:`RECORD_KEYS` (``lost`` True/False, ``sea_state``
    empty when the disturbance does not use one, metrics to 6 significant digits, ``nan`` for an empty
    steady window, ``inf`` for never converged, ``error`` empty unless the controller raised)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(RECORD_KEYS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    _write(path, buf.getvalue())


def _write(path: Path, data) -> None:
    """An output file, atomically; a failure (read-only or full disk) is one line, exit 2."""
    try:
        atomic_write(path, data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None


def _fmt(x: float, nd: int = 3) -> str:
    if not math.isfinite(x):
        return "∞" if x > 0 else "nan"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.0f}"


def _mean_rows(rows: list[dict], scenario: str, controller: str) -> dict | None:
    sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == controller]
    if not sel:
        return None
    out = {}
    for k in METRIC_NAMES:  # NaN (no steady window, failed controller) excluded; ∞ (never converged) kept
        vals = np.array([r[k] for r in sel], dtype=float)
        vals = vals[~np.isnan(vals)]
        if not vals.size:
            out[k] = math.nan
        else:
            out[k] = float(np.mean(vals)) if np.all(np.isfinite(vals)) else (math.inf if k == "t_conv" else math.nan)
    out["n"] = len(sel)
    out["lost"] = sum(bool(r["lost"]) for r in sel)
    out["no_steady"] = sum(math.isnan(r["rmse_ss"]) for r in sel)
    return out


def write_report(
    path: Path,
    rows: list[dict],
    runs: list[ScenarioResult],
    study: dict | None,
    figures: list[str],
    command: str,
    elapsed: float,
    summary: list[dict] | None = None,
    paper: bool = True,
) -> None:
    L = []
    L.append(
        "# Paper reproduction: AISMC-NDO path tracking (Chen et al., Appl. Sci. 2025, 15, 10368)\n"
        if paper
        else "# Controller comparison\n"
    )
    L.append(
        f"Produced by `{command}`. Metrics as defined in docs/control_design.md §5, at the "
        "control period of each scenario; RMSE and IAE on the position error to the time-parameterised "
        "reference point; the steady window is t ≥ steady_from (100 s for the paper scenarios); t_c is the "
        "first time after which the error stays below the threshold (1 m for the paper's vessel). "
        "Chattering index CI = (1/T)Σ|Δτ|/τ_max [1/s]; effort = mean |τ| (kN, kN·m). Where several seeds were "
        "run the tables show the mean over seeds (metrics.csv has every row).\n"
    )
    if paper:
        L.append("## The paper's Table 2 beside ours\n")
        L.append(
            "The paper does not say which scenario or time window Table 2 uses (docs/control_design.md E14); "
            "a full-run "
            "RMSE of 0.33 m is impossible from an initial error of 44.7 m or 25 m with a closing speed of "
            "k = 1 m/s, so the comparable numbers are our steady-window columns.\n"
        )
        L.append("| controller | paper RMSE [m] | paper IAE [m·s] | paper t_c [s] | paper chattering | paper effort |")
        L.append("|---|---|---|---|---|---|")
        for nm, (rm, ia, tc, ch, ef) in PAPER_TABLE2.items():
            L.append(f'| {LABELS[nm]} | {rm} | {ia} | {tc} | {ch} | {ef} "N·m" |')
        L.append("")
    for run in runs:
        sc = run.scenario.name
        L.append(f"### {sc} (ours)\n" if paper else f"### {sc}: mean over seeds\n")
        L.append(
            "| controller | RMSE [m] | IAE [m·s] | RMSE_ss [m] | IAE_ss [m·s] | XTE_ss [m] | t_c [s] | CI_u [1/s] "
            "| CI_r [1/s] | mean abs τu [kN] | mean abs τr [kN·m] |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for nm in run.names:
            m = _mean_rows(rows, sc, nm)
            if m is None:
                continue
            L.append(
                f"| {LABELS.get(nm, nm)} | {_fmt(m['rmse'])} | {_fmt(m['iae'])} | {_fmt(m['rmse_ss'])} | "
                f"{_fmt(m['iae_ss'])} | {_fmt(m['xte_ss'])} | {_fmt(m['t_conv'])} | {_fmt(m['chattering_u'])} | "
                f"{_fmt(m['chattering_r'])} | {_fmt(m['effort_u'] / 1e3)} | {_fmt(m['effort_r'] / 1e3)} |"
            )
        lost = _lost_text(rows, sc, run.names)
        if lost:
            L.append(lost)
        L.append("")
    if paper:
        L.append(_verdict(rows, runs))
    multi = [run for run in runs if len(run.seeds) > 1]
    if multi and summary is not None:
        L.append(comparison_text(rows, summary, multi))
    if study is not None:
        L.append(_study_text(study))
    if figures:
        L.append("## Figures\n")
        for f in figures:
            L.append(f"- [{f}]({f})")
        L.append("")
    _write(path, "\n".join(L) + "\n")


def _lost_text(rows: list[dict], sc: str, names: list[str]) -> str:
    """'lost: k of n' per controller that lost episodes, and how many are left out of the steady-window means."""
    parts, nan_total, failed = [], 0, 0
    for nm in names:
        m = _mean_rows(rows, sc, nm)
        if m is not None and m["lost"]:
            parts.append(f"{LABELS.get(nm, nm)} {m['lost']} of {m['n']}")
            nan_total += m["no_steady"]
        failed += sum(1 for r in rows if r["scenario"] == sc and r["controller"] == nm and r["error"])
    if not parts:
        return ""
    text = (
        f"\nLost (terminated before the horizon): {', '.join(parts)} episodes. Their metrics cover the run up to "
        "termination; "
    )
    text += (
        f"the {nan_total} episode(s) that ended before the steady window have NaN steady-window metrics, left out "
        "of the means above."
        if nan_total
        else "none ended before the steady window."
    )
    if failed:
        text += f" {failed} episode(s) failed with a controller error (metrics NaN; see the error column)."
    return text


def _verdict(rows: list[dict], runs: list[ScenarioResult]) -> str:
    names = {r["controller"] for r in rows}
    scen = [r.scenario.name for r in runs]
    out = ["## What reproduces and what does not\n"]
    if not {"pid", "smc", "aismc-ndo"} <= names:
        out.append("(Run with pid, smc and aismc-ndo for the comparison.)\n")
        return "\n".join(out)
    for sc in scen:
        a, s, p = (_mean_rows(rows, sc, n) for n in ("aismc-ndo", "smc", "pid"))
        if a is None or s is None or p is None:
            continue
        order_ss = a["rmse_ss"] < s["rmse_ss"] < p["rmse_ss"]
        out.append(
            f"- **{sc}, steady window**: RMSE_ss AISMC-NDO {_fmt(a['rmse_ss'])} m, SMC {_fmt(s['rmse_ss'])} m, "
            f"PID {_fmt(p['rmse_ss'])} m — the paper's ranking AISMC-NDO < SMC < PID "
            f"{'reproduces' if order_ss else 'does NOT reproduce'}; AISMC-NDO is {p['rmse_ss'] / a['rmse_ss']:.0f}× "
            f"better than PID and {s['rmse_ss'] / a['rmse_ss']:.1f}× better than SMC (sat), with a lower chattering "
            f"index than PID ({_fmt(a['chattering_r'])} vs {_fmt(p['chattering_r'])} 1/s in yaw)."
        )
        out.append(
            f"- **{sc}, full run / transient**: RMSE {_fmt(a['rmse'])} / {_fmt(s['rmse'])} / {_fmt(p['rmse'])} m and "
            f"t_c {_fmt(a['t_conv'])} / {_fmt(s['t_conv'])} / {_fmt(p['t_conv'])} s (AISMC-NDO / SMC / PID). The "
            "transient is set by the shared guidance (closing speed ≤ k = 1 m/s) and the actuator limits, not by the "
            "inner loop, so the paper's gaps (0.33 / 0.61 / 1.02 m; 20 / 37 / 52 s) do not reproduce."
        )
    out.append(
        "- **Magnitudes**: our steady-window errors are centimetres, far below the paper's 0.33–1.02 m, and our "
        "full-run errors are metres, far above them; Table 2 matches neither window (E14). The paper's effort of "
        '240–380 "N·m" cannot hold 10 m/s against 2.15·10⁵ N of drag.'
    )
    if "smc-sign" in names:
        cs = [(_mean_rows(rows, sc, "smc-sign"), _mean_rows(rows, sc, "smc")) for sc in scen]
        txt = ", ".join(f"{_fmt(x['chattering_u'])} vs {_fmt(y['chattering_u'])} 1/s" for x, y in cs if x and y)
        out.append(
            f"- **Chattering**: the classical sign-switching SMC chatters (surge CI {txt} for SMC with a "
            "boundary layer); AISMC-NDO stays as smooth as SMC (sat)."
        )
    if "paper-literal" in names:
        lit = [(sc, _mean_rows(rows, sc, "paper-literal")) for sc in scen]
        txt = "; ".join(f"{sc}: RMSE_ss {_fmt(m['rmse_ss'])} m, t_c {_fmt(m['t_conv'])}" for sc, m in lit if m)
        out.append(
            f"- **The printed law (eqs. 18–19) does not converge** ({txt}): its yaw moment is computed from "
            "the sway channel (m22, d22, ve), which τr does not actuate (error E1)."
        )
    out.append(
        "- **Why the design differs from the paper**: the printed equations cannot be implemented as they stand "
        '(docs/control_design.md §2: E1 yaw law on the sway channel, E2 missing Coriolis term, E5 the "NDO" is not an '
        "observer, E6/E7 ill-posed adaptation, E8 missing and unscaled gains). We implement the corrected design "
        "of §3 with the paper's guidance (k = 1, C = 5) shared by every controller.\n"
    )
    return "\n".join(out)


def _study_text(st: dict) -> str:
    d, tc, lb = st["distance"], st["t_conv"], st["lower_bound"]
    out = [
        "## The fixed-time claim\n",
        f"AISMC-NDO on the paper line from initial distances {sorted(set(d.tolist()))} m (in the direction of "
        f"the paper's initial offset) × initial headings {sorted(set(st['heading_deg'].round().tolist()))}°, "
        f"at rest, horizon {st['horizon']:.0f} s, one batch of {d.size} vessels. A fixed-time controller would "
        "converge within one bound T_max for every initial condition.\n",
        "| distance [m] | t_c min [s] | t_c max [s] | ideal-guidance time [s] |",
        "|---|---|---|---|",
    ]
    for di in sorted(set(d.tolist())):
        m = d == di
        out.append(f"| {di:g} | {_fmt(np.min(tc[m]))} | {_fmt(np.max(tc[m]))} | {_fmt(lb[m][0])} |")
    fin = np.isfinite(tc)
    if fin.sum() >= 2:
        big = d >= 50
        slope = np.polyfit(d[fin & big], tc[fin & big], 1)[0] if (fin & big).sum() >= 2 else float("nan")
        near = fin & (d <= 20)
        spread = (
            (
                f" (at {_fmt(d[near].min())}–{_fmt(d[near].max())} m the heading alone spreads t_c over "
                f"{_fmt(tc[near].min())}–{_fmt(tc[near].max())} s: turning round at the yaw-rate limit, then "
                "catching up with the 10 m/s reference)"
            )
            if near.any()
            else ""
        )
        out.append(
            f"\nThe convergence time grows with the initial distance (≈ {slope:.2f} s per metre beyond 50 m, "
            f"i.e. a closing speed of ≈ {1 / slope:.2f} m/s against k = {st['k']:g} m/s) and depends on the "
            f"initial heading{spread}. The ideal-guidance column is [F(e0) − F(1)]/k (§5), the time with "
            "perfect velocity tracking; a vessel starting ahead of the moving reference, as here, can beat it. "
            "This is what the guidance ė = −k e/√(e² + C) predicts: linear closing far from the path and "
            "exponential decay near it. **The paper's fixed-time claim (convergence in a time independent of "
            "the initial conditions) is not supported** (docs/control_design.md E4); the honest statement is practical "
            "(UUB) stability with a convergence time set by k and the actuator limits.\n"
        )
    if (~fin).any():
        out.append(f"{int((~fin).sum())} initial condition(s) did not converge within the horizon.\n")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- comparison
def summary_rows(rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and 95 % confidence interval (Student t) of every metric per scenario × controller.

    ``n`` episodes, ``n_lost`` of them lost (terminated before the horizon). Only finite values enter the
    statistics (``n_finite`` of them): NaN (``n_nan``: an empty steady window, a failed controller) and ∞
    (t_conv when an episode never converges: ``n - n_finite - n_nan``) are excluded explicitly; the median
    is over the non-NaN values."""
    from scipy import stats

    out = []
    keys = list(dict.fromkeys((r["scenario"], r["controller"]) for r in rows))
    for sc, nm in keys:
        sel = [r for r in rows if r["scenario"] == sc and r["controller"] == nm]
        n_lost = sum(bool(r["lost"]) for r in sel)
        for k in METRIC_NAMES:
            v = np.array([r[k] for r in sel], dtype=float)
            f = v[np.isfinite(v)]
            known = v[~np.isnan(v)]
            n = len(f)
            mean = float(f.mean()) if n else float("nan")
            sd = float(f.std(ddof=1)) if n > 1 else float("nan")
            half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else float("nan")
            out.append(
                {
                    "scenario": sc,
                    "controller": nm,
                    "metric": k,
                    "n": len(v),
                    "n_lost": n_lost,
                    "n_finite": n,
                    "n_nan": int(np.isnan(v).sum()),
                    "mean": mean,
                    "std": sd,
                    "ci95_low": mean - half,
                    "ci95_high": mean + half,
                    "median": float(np.median(known)) if len(known) else float("nan"),
                }
            )
    return out


def write_summary_csv(path: Path, summary: list[dict]) -> None:
    buf = io.StringIO()
    cols = ["scenario", "controller", "metric", "n", "n_lost", "n_finite", "n_nan", "mean", "std", "ci95_low"]
    cols += ["ci95_high", "median"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in summary:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    _write(path, buf.getvalue())


def _paired(rows, sc, a, b, metric):
    """Per-seed values of ``metric`` for controllers a and b on the same episodes."""
    va = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == a}
    vb = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == b}
    seeds = sorted(set(va) & set(vb))
    return np.array([va[s] for s in seeds], dtype=float), np.array([vb[s] for s in seeds], dtype=float)


def _ratio_ci(x, y):
    """Ratio of means mean(x)/mean(y) with a 95 % paired bootstrap interval (fixed seed: reproducible)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(x), (2000, len(x)))
    boot = x[idx].mean(axis=1) / y[idx].mean(axis=1)
    return float(x.mean() / y.mean()), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def comparison_text(rows: list[dict], summary: list[dict], runs: list[ScenarioResult]) -> str:
    L = ["## Comparison over episodes\n"]
    shown = (
        "iae",
        "rmse",
        "rmse_ss",
        "iae_ss",
        "xte_ss",
        "t_conv",
        "chattering_u",
        "chattering_r",
        "effort_u",
        "effort_r",
    )
    units = {
        "iae": "m·s",
        "rmse": "m",
        "rmse_ss": "m",
        "iae_ss": "m·s",
        "xte_ss": "m",
        "t_conv": "s",
        "chattering_u": "1/s",
        "chattering_r": "1/s",
        "effort_u": "N",
        "effort_r": "N·m",
    }
    for run in runs:
        sc = run.scenario.name
        L.append(f"### {sc}: mean [95 % CI] over {len(run.seeds)} episodes (seeds {run.seeds[0]}–{run.seeds[-1]})\n")
        L.append("| controller | " + " | ".join(f"{k} [{units[k]}]" for k in shown) + " | lost |")
        L.append("|---|" + "---|" * (len(shown) + 1))
        for ci, nm in enumerate(run.names):
            cells = []
            for k in shown:
                r = next(x for x in summary if x["scenario"] == sc and x["controller"] == nm and x["metric"] == k)
                cell = f"{_fmt(r['mean'])} [{_fmt(r['ci95_low'])}, {_fmt(r['ci95_high'])}]"
                never = r["n"] - r["n_finite"] - r["n_nan"]
                if never:
                    cell += f" ({never} never)"
                if r["n_nan"]:
                    cell += f" ({r['n_nan']} NaN excluded)"
                cells.append(cell)
            lost = int(run.terminated[ci * len(run.seeds) : (ci + 1) * len(run.seeds)].sum())
            L.append(f"| {LABELS.get(nm, nm)} | " + " | ".join(cells) + f" | {lost} of {len(run.seeds)} |")
        L.append("")
        L.append(
            "Means and CIs are over the finite values only: an episode lost before the steady window has NaN "
            "steady-window metrics, a failed controller NaN everywhere (counted as 'NaN excluded'); "
            "'never' counts t_conv = ∞.\n"
        )
        if {"rl-smc", "aismc-ndo"} <= set(run.names):
            L.append(
                "#### RL-SMC against its targets (paired over the same episodes; ratio of means, 95 % bootstrap CI)\n"
            )
            L.append("| quantity | ratio RL-SMC / reference | 95 % CI | target | met |")
            L.append("|---|---|---|---|---|")
            checks = [("iae", "aismc-ndo", "≤ 0.80 (IAE −20 %)", lambda r: r <= 0.8)]
            if "aismc-ndo-tuned" in run.names:
                checks.append(("iae", "aismc-ndo-tuned", "≤ 1.00 (no worse than tuned)", lambda r: r <= 1.0))
            checks += [
                ("rmse_ss", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
                ("chattering_u", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
                ("chattering_r", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
            ]
            for metric, ref, target, ok in checks:
                x, y = _paired(rows, sc, "rl-smc", ref, metric)
                ratio, lo, hi = _ratio_ci(x, y)
                L.append(
                    f"| {metric} vs {LABELS.get(ref, ref)} | {ratio:.3f} | [{lo:.3f}, {hi:.3f}] | {target} | "
                    f"{'yes' if math.isfinite(ratio) and ok(ratio) else '**no**'} |"
                )
            L.append("")
    return "\n".join(L)


def comparison_figures(rows: list[dict], results: list[ScenarioResult], out: Path, save) -> None:
    import matplotlib.pyplot as plt

    metrics = ("iae", "rmse_ss", "xte_ss", "t_conv", "chattering_u", "chattering_r", "effort_u", "effort_r")
    for res in results:
        run = res.first  # the first seed's histories
        sc = run.scenario.name
        fig, axs = plt.subplots(2, 4, figsize=(15, 7))
        for ax, k in zip(axs.ravel(), metrics):
            data = [
                np.array([r[k] for r in rows if r["scenario"] == sc and r["controller"] == nm], dtype=float)
                for nm in run.names
            ]
            data = [d[np.isfinite(d)] for d in data]
            bp = ax.boxplot(data, showfliers=True, patch_artist=True, widths=0.6)
            for patch, nm in zip(bp["boxes"], run.names):
                patch.set_facecolor(COLORS.get(nm, "0.7"))
                patch.set_alpha(0.6)
            ax.set_xticks(
                range(1, len(run.names) + 1),
                [LABELS.get(nm, nm) for nm in run.names],
                rotation=30,
                ha="right",
                fontsize=7,
            )
            ax.set_title(k, fontsize=9)
            if k not in ("t_conv",) and all(len(d) and np.all(d > 0) for d in data):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{sc}: per-episode metrics over {len(res.seeds)} episodes")
        fig.tight_layout()
        save(fig, f"{sc}_boxplots.png")
        if "rl-smc" in run.names:
            ci = run.names.index("rl-smc")
            sig = run.signals[ci]
            mult = {k[5:]: v for k, v in sig.items() if k.startswith("mult_")}
            if not mult:
                continue
            tk = run.t[:-1]
            fig, axs = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
            for name, v in mult.items():
                axs[0].plot(tk, v, lw=1, label=name)
            axs[0].axhline(1.0, color="k", lw=0.6)
            axs[0].set(
                yscale="log",
                ylabel="gain multiplier θ/θ0",
                title=f"{sc} (seed {run.seeds[0]}): gains chosen by the RL-SMC policy",
            )
            axs[0].legend(fontsize=7, ncol=5)
            for nm in ("aismc-ndo", "aismc-ndo-tuned", "rl-smc"):
                if nm in run.names:
                    j = run.row(run.names.index(nm), 0)
                    axs[1].semilogy(
                        run.t, np.maximum(run.epos[:, j], 1e-4), color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm)
                    )
            axs[1].set(xlabel="t [s]", ylabel="position error [m]")
            axs[1].legend(fontsize=8)
            for a in axs:
                a.grid(alpha=0.3, which="both")
            save(fig, f"{sc}_rl_smc_gains.png")


# ---------------------------------------------------------------------------------------------- figures
def make_figures(
    results: list[ScenarioResult], study: dict | None, out: Path, rows: list[dict] | None = None
) -> list[str]:
    """Every figure; the histories come from the first seed of each scenario (``ScenarioResult.first``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    runs = [res.first for res in results if res.first is not None]  # None: every controller failed

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        _write(out / name, buf.getvalue())
        written.append(name)

    for run in runs:
        sc = run.scenario.name
        nums = FIG_NUMBERS.get(sc, {})

        def fname(kind, sc=sc, nums=nums):
            return f"fig{nums[kind]:02d}_{sc}_{kind}.png" if kind in nums else f"{sc}_{kind}.png"

        sel = [(ci, nm) for ci, nm in enumerate(run.names) if nm in FIG_CONTROLLERS] or list(enumerate(run.names))
        t, tk = run.t, run.t[:-1]
        ref = run.ref[:, 0]
        # paths (Fig. 3 / 8)
        fig, ax = plt.subplots(figsize=(7, 4.5))
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
        for ci, nm in sel:
            m = int(run.end[run.row(ci, 0)])
            ax.plot(
                run.state[: m + 1, ci, 0],
                run.state[: m + 1, ci, 1],
                color=COLORS.get(nm),
                lw=1,
                label=LABELS.get(nm, nm),
            )
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{sc}: paths")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save(fig, fname("path"))
        # position and yaw tracking (Fig. 4 / 9)
        fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        axs[0].plot(t, ref[:, 0], "k--", lw=1.2, label="reference")
        axs[1].plot(t, ref[:, 1], "k--", lw=1.2)
        for ci, nm in sel:
            axs[0].plot(t, run.state[:, ci, 0], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
            axs[1].plot(t, run.state[:, ci, 1], color=COLORS.get(nm), lw=1)
            axs[2].plot(t, np.unwrap(run.state[:, ci, 2]), color=COLORS.get(nm), lw=1)
            if "psi_d" in run.signals[ci]:
                axs[2].plot(tk, np.unwrap(run.signals[ci]["psi_d"]), color=COLORS.get(nm), lw=0.8, ls=":")
        axs[0].set_ylabel("x [m]")
        axs[1].set_ylabel("y [m]")
        axs[2].set(ylabel="ψ (solid), ψd (dotted) [rad]", xlabel="t [s]")
        axs[0].legend(fontsize=8)
        axs[0].set_title(f"{sc}: position and yaw tracking")
        for a in axs:
            a.grid(alpha=0.3)
        save(fig, fname("tracking"))
        # position errors (Fig. 5 / 10), plus |e_p| on a log scale so the steady-state floors are visible
        fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        for ci, nm in sel:
            axs[0].plot(t, run.state[:, ci, 0] - ref[:, 0], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
            axs[1].plot(t, run.state[:, ci, 1] - ref[:, 1], color=COLORS.get(nm), lw=1)
            axs[2].semilogy(t, np.maximum(run.epos[:, run.row(ci, 0)], 1e-4), color=COLORS.get(nm), lw=1)
        axs[2].axvline(run.scenario.steady_from_s, color="k", lw=0.8, ls=":")
        axs[0].set_ylabel("xe [m]")
        axs[1].set_ylabel("ye [m]")
        axs[2].set(ylabel="‖e_p‖ [m] (steady window →)", xlabel="t [s]")
        axs[0].set_title(f"{sc}: position errors")
        axs[0].legend(fontsize=8)
        for a in axs:
            a.grid(alpha=0.3)
        save(fig, fname("position_error"))
        # velocity errors (Fig. 6 / 11)
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for ci, nm in sel:
            s = run.signals[ci]
            if "ue" in s:
                axs[0].plot(tk, s["ue"], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
                axs[1].plot(tk, s["ve"], color=COLORS.get(nm), lw=1)
        axs[0].set_ylabel("ue = u − αu [m/s]")
        axs[1].set(ylabel="ve = v − αv [m/s]", xlabel="t [s]")
        axs[0].set_title(f"{sc}: velocity errors")
        axs[0].legend(fontsize=8)
        for a in axs:
            a.grid(alpha=0.3)
        save(fig, fname("velocity_error"))
        # control outputs (Fig. 7 / 12)
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for ci, nm in sel:
            axs[0].plot(tk, run.tau[:, run.row(ci, 0), 0] / 1e3, color=COLORS.get(nm), lw=0.8, label=LABELS.get(nm, nm))
            axs[1].plot(tk, run.tau[:, run.row(ci, 0), 1] / 1e3, color=COLORS.get(nm), lw=0.8)
        axs[0].set_ylabel("τu [kN]")
        axs[1].set(ylabel="τr [kN·m]", xlabel="t [s]")
        axs[0].set_title(f"{sc}: control outputs (applied)")
        axs[0].legend(fontsize=8)
        for a in axs:
            a.grid(alpha=0.3)
        save(fig, fname("control"))
        # the printed law (E1)
        if "paper-literal" in run.names:
            ci = run.names.index("paper-literal")
            m = int(run.end[run.row(ci, 0)])
            fig, axs = plt.subplots(1, 2, figsize=(10, 4))
            axs[0].plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
            axs[0].plot(
                run.state[: m + 1, ci, 0],
                run.state[: m + 1, ci, 1],
                color=COLORS["paper-literal"],
                lw=1,
                label=LABELS["paper-literal"],
            )
            axs[0].set(xlabel="x [m]", ylabel="y [m]")
            axs[0].legend(fontsize=8)
            axs[1].semilogy(t[: m + 1], run.epos[: m + 1, run.row(ci, 0)], color=COLORS["paper-literal"], lw=1)
            if "aismc-ndo" in run.names:
                axs[1].semilogy(
                    t,
                    run.epos[:, run.row(run.names.index("aismc-ndo"), 0)],
                    color=COLORS["aismc-ndo"],
                    lw=1,
                    label="AISMC-NDO",
                )
                axs[1].legend(fontsize=8)
            axs[1].set(xlabel="t [s]", ylabel="position error [m]")
            fig.suptitle(f"{sc}: the paper's eqs. (18)-(19) as printed do not converge (E1)")
            for a in axs:
                a.grid(alpha=0.3)
            save(fig, f"{sc}_paper_literal_E1.png")
    # true disturbance vs NDO estimate (Fig. 13): the first scenario that ran AISMC-NDO
    for run in runs:
        if "aismc-ndo" not in run.names:
            continue
        ci = run.names.index("aismc-ndo")
        s = run.signals[ci]
        tk = run.t[:-1]
        fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        # d̂ computed at t_k estimates the force felt over [t_{k−1}, t_k]
        for a, j, key, unit in (
            (axs[0], 0, "d_hat_u", "surge [kN]"),
            (axs[1], 1, "d_hat_v", "sway [kN]"),
            (axs[2], 2, "d_hat_r", "yaw [kN·m]"),
        ):
            a.plot(tk[1:], run.tau_env[:-1, ci, j] / 1e3, "k", lw=1.2, label="true τw (env)")
            a.plot(tk[1:], s[key][1:] / 1e3, color=COLORS["aismc-ndo"], lw=1, ls="--", label="NDO estimate d̂")
            a.set_ylabel(unit)
            a.grid(alpha=0.3)
        axs[0].legend(fontsize=8)
        axs[0].set_title(f"{run.scenario.name}: external disturbance and NDO estimate (AISMC-NDO)")
        axs[2].set_xlabel("t [s]")
        num = "fig13_" if run.scenario.name in FIG_NUMBERS else ""
        save(fig, f"{num}{run.scenario.name}_disturbance_estimate.png")
        break
    if study is not None:
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        d, tc, h = study["distance"], study["t_conv"], study["heading_deg"]
        for hh in sorted(set(h.round().tolist())):
            m = np.isclose(h, hh)
            axs[0].plot(d[m], np.where(np.isfinite(tc[m]), tc[m], np.nan), "o-", ms=4, label=f"ψ0 = {hh:g}°")
        du = np.array(sorted(set(d.tolist())))
        lb = [study["lower_bound"][d == x][0] for x in du]
        axs[0].plot(du, lb, "k--", lw=1, label="ideal guidance [F(e0) − F(1)]/k")
        axs[0].set(
            xscale="log",
            yscale="log",
            xlabel="initial distance [m]",
            ylabel="t_c (1 m) [s]",
            title="AISMC-NDO convergence time vs initial state",
        )
        axs[0].legend(fontsize=8)
        axs[0].grid(alpha=0.3, which="both")
        for j in np.flatnonzero(np.isclose(h, h[0])):
            axs[1].semilogy(study["t"], np.maximum(study["e"][:, j], 1e-3), lw=1, label=f"{d[j]:g} m")
        axs[1].axhline(1.0, color="k", lw=0.8, ls=":")
        axs[1].set(xlabel="t [s]", ylabel="position error [m]", title=f"ψ0 = {h[0]:g}°")
        axs[1].legend(fontsize=7, ncol=2)
        axs[1].grid(alpha=0.3)
        save(fig, "fixed_time_study.png")
    if rows is not None and any(len(res.seeds) > 1 for res in results):
        comparison_figures(rows, [res for res in results if len(res.seeds) > 1 and res.first is not None], out, save)
    return written


# ---------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    """The command line; bad input prints one line ``evaluate.py: error: ...`` and returns 2."""
    try:
        return _main(argv)
    except UsageError as exc:
        print(f"evaluate.py: error: {one_line(exc)}", file=sys.stderr)
        return 2
    finally:
        while _HELD_LOCKS:
            _HELD_LOCKS.pop().release()


def _main(argv: list[str] | None) -> int:
    t_start = time.perf_counter()
    args = build_parser().parse_args(argv)
    if args.matrix:
        return _run_matrix(args)
    rl = register_rl_smc(args.model)
    tuned_error = None
    try:
        register_tuned()
    except UsageError as exc:  # only an error if aismc-ndo-tuned is asked for
        tuned_error = exc
    all_names = controllers.names()
    scen_names = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if not scen_names:
        raise UsageError(f"--scenarios is empty; valid: {sorted(SCENARIOS)}")
    paper = set(scen_names) <= set(PAPER_SCENARIOS)
    if args.controllers is None:
        names = (
            [n for n in all_names if n != "aismc-ndo-tuned"]
            if paper
            else [n for n in COMPARISON_CONTROLLERS if n in all_names]
        )
    else:
        names = list(dict.fromkeys(c.strip() for c in args.controllers.split(",") if c.strip()))
        bad = [c for c in names if c not in all_names]
        if bad or not names:
            hint = "" if rl else " (rl-smc appears once agents/pretrained/ holds a policy)"
            raise UsageError(f"unknown controller(s) {bad}; valid: {all_names}{hint}")
    if tuned_error is not None and "aismc-ndo-tuned" in names:
        raise tuned_error
    bad = [s for s in scen_names if s not in SCENARIOS]
    if bad:
        raise UsageError(f"unknown scenario(s) {bad}; valid: {sorted(SCENARIOS)}")
    overrides = parse_overrides(args.overrides)
    try:
        scenarios = [make_scenario(s, **overrides) for s in scen_names]
    except (ValueError, TypeError) as exc:
        raise UsageError(f"bad --set override: {exc}") from None
    for sc in scenarios:  # the steady-window metrics need a non-empty window
        if sc.steady_from_s > sc.n_steps * sc.dt + 1e-9:
            raise UsageError(
                f"scenario {sc.name}: steady_from = {sc.steady_from:g} s is beyond the horizon {sc.horizon:g} s; "
                f"lower it with --set steady_from=..."
            )
    out = Path(args.out) if args.out else ROOT / "results" / ("paper" if paper else "-".join(scen_names))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create the directory: {exc.strerror or exc}") from None
    lock = OutputLock(out).acquire()  # one evaluation per --out; also proves that --out is writable
    _HELD_LOCKS.append(lock)
    if lock.stale_pid and not args.quiet:
        print(
            f"evaluate.py: note: took over {lock.path}, left by PID {lock.stale_pid} (no longer running)",
            file=sys.stderr,
        )

    def threshold_for(sc) -> float:
        if args.threshold is not None:
            return float(args.threshold)
        return 1.0 * sc.vessel_params.length / usv_gym.DJP_MONOHULL.length

    def note(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr)

    distances, headings = args.study_distances, args.study_headings
    do_study = not args.no_study and "aismc-ndo" in names and paper
    want_first = not args.no_figures
    plans = []
    for sc in scenarios:
        chunk = args.chunk_size or auto_chunk_size(len(names), sc.n_steps)
        plan = plan_scenario(sc, names, args.seeds, chunk, threshold_for(sc), out / "episodes" / sc.name, args.resume)
        if args.resume:
            note(f"{sc.name}: {sum(d is not None for d in plan.done)} of {len(plan.chunks)} chunk(s) already done")
        for pth, why in plan.invalid:  # a warning, printed even with --quiet
            print(f"evaluate.py: warning: {pth}: not a valid chunk ({why}); recomputing it", file=sys.stderr)
        plans.append(plan)
    total = sum(plan.steps(want_first) for plan in plans)
    if do_study:
        total += make_scenario("paper-line", **{**overrides, "horizon": max(distances) + 300.0}).n_steps
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        progress = tqdm(total=total, unit="step", desc="simulating", file=sys.stderr)
    backend = args.backend
    if backend is None:
        many = any(len(pl.chunks) > 1 and len(pl.seeds) * len(names) > 16 for pl in plans)
        backend = "processes" if many else "serial"
    if args.scheduler is not None and backend != "dask":
        raise UsageError("--scheduler needs --backend dask")
    results = [
        evaluate_scenario(
            plan, want_first, progress, backend, args.workers, args.scheduler, args.model, args.scheduler_timeout
        )
        for plan in plans
    ]
    study = None
    if do_study:
        study_over = {k: v for k, v in overrides.items() if k in ("vessel", "dt", "disturbance", "sea_state")}
        sc0 = make_scenario("paper-line", **study_over)
        study = fixed_time_study(distances, headings, study_over, threshold_for(sc0), progress)
    if progress is not None:
        progress.close()
    rows = [r for res in results for r in res.rows]
    write_csv(out / "metrics.csv", rows)
    summary = summary_rows(rows)
    write_summary_csv(out / "summary.csv", summary)
    figures = [] if args.no_figures else make_figures(results, study, out, rows)
    cmd = "python evaluate.py" + (
        "" if argv is None and len(sys.argv) == 1 else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    write_report(out / "report.md", rows, results, study, figures, cmd, time.perf_counter() - t_start, summary, paper)
    note(
        f"wrote {out / 'metrics.csv'}, {out / 'report.md'} and {len(figures)} figures "
        f"in {time.perf_counter() - t_start:.1f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
