"""Campaigns: scenarios × controllers × seeds, in chunks, resumable, on any backend, written atomically.

From Python, a campaign is a few lines (``python evaluate.py`` is the same call behind a command line)::

    from usv_gym.evaluation import Campaign, run_campaign

    campaign = Campaign(scenarios=("random",), controllers=("pid", "aismc-ndo"), seeds=range(100000, 100004),
                        overrides={"horizon": 40.0, "steady_from": 20.0})
    result = run_campaign(campaign, out="runs/demo", progress=False)
    result.rows          # one record per episode (the rows of metrics.csv)
    result.summary       # mean, std, Student-t 95 % CI per scenario × controller × metric (summary.csv)

:func:`run_campaign` writes ``metrics.csv``, ``summary.csv``, ``report.md`` and the figures into ``out``
and every finished chunk to ``out/episodes/<scenario>/<chunk>.json`` (:mod:`.chunks`); with ``resume=True``
it reuses the valid chunks of an interrupted run and runs only the missing ones, so its outputs are those
of an uninterrupted run with the same chunks. One campaign at a time writes into ``out``
(:class:`~usv_gym.evaluation.lock.OutputLock`).

Lower level, one scenario: :func:`plan_scenario` (its chunks, reloaded when resuming) and
:func:`run_plan` (the missing chunks on ``"serial"``, ``"processes"`` or ``"dask"`` through
:func:`usv_gym.parallel.run_tasks`; every task is :func:`run_chunk`, a pure function of its task).

Lost episodes are results: an episode that terminates before the horizon is a record with ``lost`` True;
a controller that raises fails only its own episodes (``lost``, NaN metrics, the exception in ``error``):
:func:`simulate_chunk` re-runs the chunk one controller, then one seed, at a time to isolate them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usv_gym.cli import UsageError
from usv_gym.closed_loop import shared_laws
from usv_gym.parallel import CONNECT_TIMEOUT, BackendError, run_tasks
from usv_gym.scaling import Scaling
from usv_gym.scenarios import PAPER_SCENARIOS, SCENARIOS, make_scenario

from .chunks import chunk_path, fingerprint, read_chunk, split_chunks, write_chunk
from .lock import OutputLock
from .records import failed_record, run_records
from .registry import RL_SMC, TUNED, ControllerRegistry
from .runner import EpisodeFault, Run, fixed_time_study, run_scenario
from .stats import summary_rows
from .tables import write_metrics_csv, write_summary_csv

__all__ = [
    "CHUNK_ROW_STEPS",
    "COMPARISON_CONTROLLERS",
    "PAPER_SCENARIOS",
    "STUDY_DISTANCES",
    "STUDY_HEADINGS",
    "Campaign",
    "CampaignResult",
    "ScenarioPlan",
    "ScenarioResult",
    "auto_chunk_size",
    "default_threshold",
    "plan_scenario",
    "run_campaign",
    "run_chunk",
    "run_plan",
    "simulate_chunk",
]

# default set for randomised comparisons (the paper reproduction runs every controller but the tuned gains)
COMPARISON_CONTROLLERS = ("pid", "smc", "aismc-ndo", TUNED, RL_SMC)
STUDY_DISTANCES = (5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 350.0, 500.0)  # m, for the paper vessel
STUDY_HEADINGS = (0.0, 90.0, 180.0, 270.0)  # deg
# automatic chunk size: about this many (row × step) per chunk, a few seconds of simulation on one core
CHUNK_ROW_STEPS = 1_000_000
STUDY_FIELDS = ("vessel", "dt", "disturbance", "sea_state")  # the overrides the fixed-time study follows


def default_threshold(scenario) -> float:
    """Convergence threshold [m]: the paper's 1 m on its own vessel, scaled by length for others (L/32)."""
    return Scaling.from_paper(scenario.vessel_params).distance(1.0)


def auto_chunk_size(n_controllers: int, n_steps: int) -> int:
    """Seeds per chunk so that a chunk is about :data:`CHUNK_ROW_STEPS` (row × step): a few seconds."""
    return max(1, CHUNK_ROW_STEPS // max(1, n_controllers * n_steps))


# ---------------------------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Campaign:
    """What a campaign computes (how it runs — backend, chunks, resume — is :func:`run_campaign`'s business).

    ``scenarios``: preset names (:data:`usv_gym.scenarios.SCENARIOS`). ``controllers``: names, or None for the
    default set (the paper scenarios: every controller but the tuned gains; others :data:`COMPARISON_CONTROLLERS`
    that exist). ``seeds``: episode seeds (≥ 0). ``overrides``: scenario fields for every scenario.
    ``threshold``: convergence threshold [m] (None: :func:`default_threshold`). ``model``: an RL-SMC policy
    (None: the shipped one). ``study``: the fixed-time study (run when AISMC-NDO is among the controllers
    and every scenario is a paper scenario), from ``study_distances`` [m, paper vessel] × ``study_headings``
    [deg]. ``figures``: write the PNG figures."""

    scenarios: tuple[str, ...] = PAPER_SCENARIOS
    controllers: tuple[str, ...] | None = None
    seeds: tuple[int, ...] = (0,)
    overrides: Mapping = field(default_factory=dict)
    threshold: float | None = None
    model: str | None = None
    study: bool = True
    study_distances: tuple[float, ...] = STUDY_DISTANCES
    study_headings: tuple[float, ...] = STUDY_HEADINGS
    figures: bool = True

    def __post_init__(self):
        def fix(name, value):
            object.__setattr__(self, name, value)

        scen = (self.scenarios,) if isinstance(self.scenarios, str) else tuple(self.scenarios)
        fix("scenarios", tuple(s.strip() for s in scen if s.strip()))
        if not self.scenarios:
            raise UsageError(f"scenarios is empty; valid: {sorted(SCENARIOS)}")
        bad = [s for s in self.scenarios if s not in SCENARIOS]
        if bad:
            raise UsageError(f"unknown scenario(s) {bad}; valid: {sorted(SCENARIOS)}")
        if self.controllers is not None:
            ctrl = (self.controllers,) if isinstance(self.controllers, str) else self.controllers
            fix("controllers", tuple(dict.fromkeys(c.strip() for c in ctrl if c.strip())))
        seeds = tuple(dict.fromkeys(int(s) for s in self.seeds))
        if not seeds or any(s < 0 for s in seeds):
            raise UsageError(f"seeds must be a non-empty list of integers >= 0, got {self.seeds!r}")
        fix("seeds", seeds)
        fix("overrides", dict(self.overrides))
        if self.threshold is not None and not (math.isfinite(self.threshold) and self.threshold > 0):
            raise UsageError(f"threshold must be a finite number of metres > 0, got {self.threshold!r}")
        for nm, positive in (("study_distances", True), ("study_headings", False)):
            vals = tuple(float(v) for v in getattr(self, nm))
            if not vals or not all(math.isfinite(v) and (v > 0 or not positive) for v in vals):
                raise UsageError(f"{nm} must be a non-empty list of {'positive ' if positive else ''}finite numbers")
            fix(nm, vals)

    @property
    def paper_scenarios(self) -> bool:
        """Whether every scenario is one of the paper's (the fixed-time study and the default set follow it)."""
        return set(self.scenarios) <= set(PAPER_SCENARIOS)

    def controller_names(self, registry: ControllerRegistry) -> list[str]:
        """The controllers to run: ``controllers`` checked against ``registry``, or the default set."""
        valid = registry.names()
        if self.controllers is None:
            if self.paper_scenarios:
                return [n for n in valid if n != TUNED]
            return [n for n in COMPARISON_CONTROLLERS if n in valid]
        return registry.check(self.controllers)

    def resolved(self, registry: ControllerRegistry) -> Campaign:
        """This campaign with its controllers spelled out (so equal campaigns compare equal)."""
        return dataclasses.replace(self, controllers=tuple(self.controller_names(registry)))

    def build_scenarios(self) -> list:
        """The scenario objects, overrides applied and checked (a steady window inside the horizon)."""
        try:
            scenarios = [make_scenario(s, **self.overrides) for s in self.scenarios]
        except (ValueError, TypeError) as exc:
            raise UsageError(f"bad --set override: {exc}") from None
        for sc in scenarios:  # the steady-window metrics need a non-empty window
            if sc.steady_from_s > sc.n_steps * sc.dt + 1e-9:
                raise UsageError(
                    f"scenario {sc.name}: steady_from = {sc.steady_from:g} s is beyond the horizon "
                    f"{sc.horizon:g} s; lower it with --set steady_from=..."
                )
        return scenarios

    def threshold_for(self, scenario) -> float:
        return float(self.threshold) if self.threshold is not None else default_threshold(scenario)


# ---------------------------------------------------------------------------------------------- one scenario
@dataclass
class ScenarioResult:
    """Every controller × seed episode of one scenario: records (order: controllers, then seeds), whether each
    episode was lost (same order), and the first seed's full histories for the figures (None if no
    controller ran the first chunk whole, or they were not asked for)."""

    scenario: object
    names: list[str]
    seeds: list[int]
    rows: list[dict]
    terminated: np.ndarray  # (len(names) * len(seeds),) bool: lost, row ci * len(seeds) + si
    first: Run | None = None


@dataclass
class ScenarioPlan:
    """The chunks of one scenario; ``done[k]`` holds chunk k's reloaded records (resume) or None (to run)."""

    scenario: object
    names: list[str]
    seeds: list[int]
    threshold: float
    fingerprint: str
    chunks: list[list[int]]
    paths: list[Path]
    done: list[list | None]
    invalid: list[tuple[Path, str]] = field(default_factory=list)  # files in a chunk's place that were rejected
    registry: ControllerRegistry | None = None

    def steps(self, want_first: bool) -> int:
        """Control steps this plan will simulate (for the progress bar)."""
        n = sum(d is None for d in self.done) + (1 if want_first and self.done[0] is not None else 0)
        return n * self.scenario.n_steps


def plan_scenario(
    sc,
    names,
    seeds,
    chunk_size: int,
    thr: float,
    ep_dir: Path,
    resume: bool,
    registry: ControllerRegistry | None = None,
) -> ScenarioPlan:
    """Split ``seeds`` into chunks of ``chunk_size``; with ``resume``, reload every valid chunk file in ``ep_dir``
    (files in a chunk's place that are not valid are listed in ``invalid`` with the reason)."""
    files, how = (registry.policy_files(names), registry.settings(names)) if registry is not None else (None, None)
    fp = fingerprint(sc, names, thr, files, how)
    chunks = split_chunks(seeds, chunk_size)
    paths = [chunk_path(Path(ep_dir), k, c) for k, c in enumerate(chunks)]
    done, invalid = [], []
    for pth, c in zip(paths, chunks):
        rec, why = read_chunk(pth, fp, names, c, sc.name, sc.vessel_params.name) if resume else (None, None)
        done.append(rec)
        if why is not None:
            invalid.append((pth, why))
    return ScenarioPlan(sc, list(names), list(seeds), thr, fp, chunks, paths, done, invalid, registry)


def simulate_chunk(
    sc, names: list[str], seeds: list[int], thr: float, want_first: bool, progress=None, make: Callable | None = None
):
    """Records of one chunk and (if ``want_first``) the first seed's histories; ``make(name, vessel)`` builds
    the controllers (default :func:`controllers.make`).

    A controller that raises (a deterministic fault, e.g. a NaN action) does not end the campaign and is
    not retried as a whole: the chunk is re-run one controller at a time, and a failing controller one seed
    at a time, so only the episodes that fail are recorded as failed (``lost``, NaN metrics, ``error``).
    Only faults while stepping (:class:`EpisodeFault`) are isolated; set-up errors still stop the run.
    Analytic controllers' rows are bitwise the same whatever the batch (RL-SMC's to ~1e-7), so the good
    rows are those of an undisturbed run."""
    try:
        run = run_scenario(sc, names, seeds, progress, make=make)
        return run_records(run, thr), (run.first_seed() if want_first else None)
    except EpisodeFault:
        pass
    records, whole = [], []
    for nm in names:
        try:
            records += run_records(run_scenario(sc, [nm], seeds, make=make), thr)
            whole.append(nm)
            continue
        except EpisodeFault:
            pass
        for seed in seeds:
            try:
                records += run_records(run_scenario(sc, [nm], [seed], make=make), thr)
            except EpisodeFault as exc:
                records.append(failed_record(sc, nm, seed, exc))
    first = None
    if want_first and whole:  # the figures show the controllers that ran the whole chunk
        first = run_scenario(sc, whole, seeds, make=make).first_seed()
    return records, first


def run_chunk(task: dict, progress=None) -> tuple[list, Run | None]:
    """One chunk: the unit of work of every backend. A pure function of ``task`` (``scenario``, ``names``,
    ``seeds``, ``threshold``, ``want_first`` and optionally ``registry``, a :class:`ControllerRegistry`;
    default: a fresh one, so the shipped policy and tuned gains), so it gives the same records in this
    process, a worker process or a Dask worker. Returns (records, the first seed's histories or None)."""
    marker = os.environ.get("USV_GYM_FAIL_ONCE")  # test hook: the first task to see it fails once
    if marker and not os.path.exists(marker):
        open(marker, "w").close()
        raise RuntimeError("injected failure (USV_GYM_FAIL_ONCE)")
    registry = task.get("registry") or ControllerRegistry()
    return simulate_chunk(
        task["scenario"], task["names"], task["seeds"], task["threshold"], task["want_first"], progress, registry
    )


def run_plan(
    plan: ScenarioPlan,
    want_first: bool,
    progress=None,
    backend: str = "serial",
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float = CONNECT_TIMEOUT,
) -> ScenarioResult:
    """Run the missing chunks of ``plan`` on ``backend`` (writing each as it arrives) and gather every episode."""
    sc, names, seeds, thr, fp = plan.scenario, plan.names, plan.seeds, plan.threshold, plan.fingerprint
    registry = plan.registry or ControllerRegistry()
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
            "registry": registry,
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

    # in-process, the progress bar advances per step; other backends get the importable function itself
    fn = (lambda task: run_chunk(task, progress)) if backend == "serial" else run_chunk
    try:
        run_tasks(fn, tasks, backend, workers, scheduler, on_result=arrived, timeout=timeout)
    except BackendError as exc:
        raise UsageError(str(exc)) from None
    if want_first and first is None:
        # resumed with the first chunk done: re-run that chunk (the same batch, so bitwise the same histories,
        # RL-SMC included) for the first seed's figures; its rows were already loaded
        first = simulate_chunk(sc, names, plan.chunks[0], thr, True, progress, registry)[1]
    rows = [records[(nm, s)] for nm in names for s in seeds]
    terminated = np.array([r["lost"] for r in rows], dtype=bool)
    scenario = first.scenario if first is not None else sc
    return ScenarioResult(scenario, list(names), list(seeds), rows, terminated, first)


# ---------------------------------------------------------------------------------------------- a campaign
@dataclass
class CampaignResult:
    """What :func:`run_campaign` computed and wrote: the resolved campaign, per-scenario results, every
    episode record (``rows``), the summary, the fixed-time study (or None) and the files written."""

    campaign: Campaign
    out: Path
    results: list[ScenarioResult]
    rows: list[dict]
    summary: list[dict]
    study: dict | None
    files: list[str]


def _note_to_stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def run_campaign(
    campaign: Campaign,
    out: str | os.PathLike,
    *,
    registry: ControllerRegistry | None = None,
    resume: bool = False,
    chunk_size: int | None = None,
    backend: str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float = CONNECT_TIMEOUT,
    progress: bool = True,
    note: Callable[[str], None] | None = _note_to_stderr,
    warn: Callable[[str], None] = _note_to_stderr,
    command: str | None = None,
) -> CampaignResult:
    """Run ``campaign`` into the directory ``out`` and write its outputs (see the module docstring).

    ``registry`` resolves the controller names (default ``ControllerRegistry(model=campaign.model)``).
    ``chunk_size``: seeds per chunk (default :func:`auto_chunk_size`). ``backend``: ``"serial"``,
    ``"processes"`` or ``"dask"`` (default: processes when a scenario has several chunks and more than 16
    episodes); ``workers``, ``scheduler`` and ``timeout`` as in :func:`usv_gym.parallel.run_tasks`.
    ``progress``: a tqdm bar on stderr. ``note``/``warn``: where notes (None: nowhere) and warnings (a
    rejected chunk file) go. ``command``: how to reproduce the run, quoted in the report (default: this call).
    Bad input raises :class:`~usv_gym.cli.UsageError` with a one-line message."""
    from . import figures as figures_mod
    from . import report as report_mod

    registry = ControllerRegistry(model=campaign.model) if registry is None else registry
    campaign = campaign.resolved(registry)
    names = list(campaign.controllers)
    scenarios = campaign.build_scenarios()
    if scheduler is not None and backend != "dask":
        raise UsageError("--scheduler needs --backend dask")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create the directory: {exc.strerror or exc}") from None
    lock = OutputLock(out).acquire()  # one evaluation per output directory; also proves that it is writable
    try:
        if lock.stale_pid and note is not None:
            note(f"evaluate.py: note: took over {lock.path}, left by PID {lock.stale_pid} (no longer running)")
        do_study = campaign.study and "aismc-ndo" in names and campaign.paper_scenarios
        want_first = campaign.figures
        plans = []
        for sc in scenarios:
            chunk = chunk_size or auto_chunk_size(len(names), sc.n_steps)
            ep_dir = out / "episodes" / sc.name
            plan = plan_scenario(sc, names, campaign.seeds, chunk, campaign.threshold_for(sc), ep_dir, resume, registry)
            if resume and note is not None:
                note(f"{sc.name}: {sum(d is not None for d in plan.done)} of {len(plan.chunks)} chunk(s) already done")
            for pth, why in plan.invalid:  # a warning, printed even when quiet
                warn(f"evaluate.py: warning: {pth}: not a valid chunk ({why}); recomputing it")
            plans.append(plan)
        study_over = {k: v for k, v in campaign.overrides.items() if k in STUDY_FIELDS}
        study_horizon = max(campaign.study_distances) + 300.0
        total = sum(plan.steps(want_first) for plan in plans)
        if do_study:
            total += make_scenario("paper-line", **{**campaign.overrides, "horizon": study_horizon}).n_steps
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="step", desc="simulating", file=sys.stderr)
        if backend is None:
            many = any(len(pl.chunks) > 1 and len(pl.seeds) * len(names) > 16 for pl in plans)
            backend = "processes" if many else "serial"
        results = [run_plan(plan, want_first, bar, backend, workers, scheduler, timeout) for plan in plans]
        study = None
        if do_study:
            sc0 = make_scenario("paper-line", **study_over)
            # the scenarios' shared fused kernel (AISMC-NDO is among its classes): the study compiles nothing more
            try:
                laws = shared_laws([registry(nm, sc0.vessel_params) for nm in names])
            except Exception:  # a controller that cannot be built here: the study's own kernel (same numbers)
                laws = None
            study = fixed_time_study(
                campaign.study_distances, campaign.study_headings, study_over, campaign.threshold_for(sc0), bar, laws
            )
            study["length_scale"] = sc0.scales[0]  # the distances are for the paper vessel, × this for ours
            study["threshold"] = campaign.threshold_for(sc0)
            study["scenario"] = sc0
        if bar is not None:
            bar.close()
        rows = [r for res in results for r in res.rows]
        write_metrics_csv(out / "metrics.csv", rows)
        summary = summary_rows(rows)
        write_summary_csv(out / "summary.csv", summary)
        figs = figures_mod.make_figures(results, study, out, rows) if campaign.figures else []
        if command is None:
            command = f"usv_gym.evaluation.run_campaign({campaign!r})"
        report_mod.write_report(out / "report.md", campaign, rows, results, study, figs, command, summary)
    finally:
        lock.release()
    files = ["metrics.csv", "summary.csv", "report.md", *figs]
    return CampaignResult(campaign, out, results, rows, summary, study, files)
