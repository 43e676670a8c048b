"""Closed-loop runs: every controller of a list batched over its seeds in one native vector env."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from gymnasium.utils import seeding

import controllers
from usv_gym import closed_loop
from usv_gym.cli import UsageError, one_line
from usv_gym.closed_loop import ClosedLoop, compile_ahead, shared_laws
from usv_gym.core import Simulator
from usv_gym.rollout import Trajectory
from usv_gym.scenarios import make_scenario

__all__ = ["EpisodeFault", "Run", "fixed_time_study", "guidance_lower_bound", "run_scenario"]


@dataclass
class Run:
    """All controller × seed rows of one scenario: full histories for the first seed, metric inputs for all."""

    scenario: object
    names: list[str]
    seeds: list[int]
    t: np.ndarray
    epos: np.ndarray  # (K+1, N)
    xte: np.ndarray  # (K+1, N)
    tau: np.ndarray  # (K, N, 2)
    end: np.ndarray  # (N,) number of valid steps (termination)
    terminated: np.ndarray  # (N,)
    sea_state: np.ndarray  # (N,) the sea state each row drew at reset
    state: np.ndarray  # (K+1, C, 6) first seed of each controller
    ref: np.ndarray  # (K+1, C, 6)
    tau_env: np.ndarray  # (K, C, 3)
    signals: list[dict[str, np.ndarray]] = field(default_factory=list)  # per controller, (K,) first seed
    tau_max: tuple = (1.0, 1.0)
    dt: float = 0.05

    def row(self, ci: int, si: int) -> int:
        return ci * len(self.seeds) + si

    def first_seed(self) -> Run:
        """This run restricted to its first seed (what the figures need), as if run with that seed alone."""
        j = [self.row(ci, 0) for ci in range(len(self.names))]
        return dataclasses.replace(
            self,
            seeds=self.seeds[:1],
            epos=self.epos[:, j],
            xte=self.xte[:, j],
            tau=self.tau[:, j],
            end=self.end[j],
            terminated=self.terminated[j],
            sea_state=self.sea_state[j],
        )

    def trajectory(self, ci: int, si: int) -> Trajectory:
        j, m = self.row(ci, si), int(self.end[self.row(ci, si)])
        e0 = np.empty((0, 6))
        return Trajectory(
            t=self.t[: m + 1],
            state=e0,
            measurement=e0,
            reference=e0,
            position_error=self.epos[: m + 1, j],
            cross_track_error=self.xte[: m + 1, j],
            tau=self.tau[:m, j],
            tau_env=np.empty((0, 3)),
            action=np.empty((0, 2)),
            reward=np.empty(0),
            dt=self.dt,
            tau_max=self.tau_max,
            terminated=bool(self.terminated[j]),
            scenario=self.scenario.name,
            steady_from=self.scenario.steady_from_s,
        )


class EpisodeFault(RuntimeError):
    """An exception raised while stepping a batch of episodes (by a controller, or by the env refusing its
    output); set up and reset errors are not wrapped. :func:`simulate_chunk` isolates the failing episodes."""


PROGRESS_STEPS = 200  # control steps between progress updates (each a fused call per controller)


def _reset(scenario, seeds: list[int], options: list[dict] | None = None) -> tuple[Simulator, list]:
    """A simulator with a row per seed, reset as ``gymnasium.make_vec(...).reset(seed=seeds)`` resets its rows
    (row i from a fresh generator seeded ``seeds[i]``); returns it and the rows' generators."""
    sim = Simulator(make_scenario(scenario), len(seeds))
    rngs = [seeding.np_random(int(s))[0] for s in seeds]
    for i, rng in enumerate(rngs):
        sim.reset_row(i, rng, None if options is None else options[i])
    return sim, rngs


def _compile_ahead(scenario, names, make) -> None:
    """Start :func:`usv_gym.closed_loop.compile_ahead` for these controllers' shared kernel before the rows are
    reset (resetting compiles kernels of its own): loops of one row each on a simulator that is never stepped."""
    if not closed_loop.COMPILE_AHEAD:
        return
    try:
        sim = Simulator(make_scenario(scenario), len(names))
        ctrls = [make(nm, sim.vessel) for nm in names]
        laws = shared_laws(ctrls)
        for c in ctrls:
            c.reset(1)
        loops = [ClosedLoop(sim, c, slice(j, j + 1), laws=laws) for j, c in enumerate(ctrls)]
    except Exception:  # only a head start: the run itself builds (and reports) the same objects
        return
    compile_ahead(loops)


def run_scenario(scenario, names: list[str], seeds: list[int], progress=None, make=None) -> Run:
    """A row per (controller, seed) in one simulator; each controller runs on its rows through the closed loop
    (:class:`usv_gym.closed_loop.ClosedLoop`: fused for compiled controllers and RL-SMC, Python for any other).

    ``make(name, vessel)`` builds a controller (default :func:`controllers.make`)."""
    make = controllers.make if make is None else make
    ns, nc = len(seeds), len(names)
    n = ns * nc
    _compile_ahead(scenario, names, make)  # a cold kernel: its rows compile on the second core from now on
    sim, rngs = _reset(scenario, [s for _ in names for s in seeds])
    vessel, dt, K = sim.vessel, sim.dt, sim.n_steps
    ctrls = [make(nm, vessel) for nm in names]
    for c in ctrls:
        c.reset(ns)
    sea_state = sim.sea_state.copy()
    t = np.arange(K + 1) * dt
    epos, xte = np.empty((K + 1, n)), np.empty((K + 1, n))
    tau = np.empty((K, n, 2))
    state, ref = np.empty((K + 1, nc, 6)), np.empty((K + 1, nc, 6))
    tau_env = np.empty((K, nc, 3))
    first = np.arange(nc) * ns
    epos[0], xte[0] = sim.epos, sim.xte
    state[0], ref[0] = sim.state[first], sim.ref[first]
    rows = [slice(ci * ns, (ci + 1) * ns) for ci in range(nc)]
    laws = shared_laws(ctrls)  # one fused kernel for every compiled controller of the run (one compile, not one each)
    loops = [ClosedLoop(sim, c, sl, rngs[sl], laws=laws) for c, sl in zip(ctrls, rows)]
    # One controller (a Monte Carlo run): its records are the run's arrays, written in place by the kernel (the copy
    # below would otherwise allocate and fill a second ~200 MB for 1000 episodes × 300 s: ~20 % of such a run).
    # Several: the rows of each are columns of the run's arrays (not contiguous), so each records its own and they
    # are copied in.
    own = nc == 1
    recs = [lp.record(K, out={"epos": epos[1:], "xte": xte[1:], "tau": tau} if own else None) for lp in loops]
    end = np.full(n, K, dtype=np.int64)
    terminated = np.zeros(n, dtype=bool)
    k = 0
    running = loops[0]
    try:  # a fault while stepping (a controller raising, a non-finite command refused) fails these episodes
        while k < K:
            m = min(PROGRESS_STEPS, K - k)
            for ci, lp in enumerate(loops):
                running = lp
                lp.run(m, recs[ci], at=k)
                sl = lp.rows
                new = (lp.end_out > 0) & ~terminated[sl]
                end[sl][new] = k + lp.end_out[new]
                terminated[sl] |= new
            k += m
            if progress is not None:
                progress.update(m)
    except UsageError:
        raise
    except Exception as exc:  # running.k: the steps its loop completed, so the failing one is step running.k
        raise EpisodeFault(f"{type(exc).__name__} at t = {running.k * dt:g} s: {one_line(exc)}") from exc
    signals = []
    for ci, (lp, rec) in enumerate(zip(loops, recs)):
        sl = lp.rows
        if not own:
            epos[1:, sl], xte[1:, sl], tau[:, sl] = rec.epos, rec.xte, rec.tau
        state[1:, ci], ref[1:, ci], tau_env[:, ci] = rec.state, rec.ref, rec.tau_env
        names_c = _signal_names(lp)
        signals.append({**{nm: rec.sig[:, j] for j, nm in enumerate(names_c)}, **rec.signals})
    return Run(
        scenario=sim.scenario,
        names=names,
        seeds=seeds,
        t=t,
        epos=epos,
        xte=xte,
        tau=tau,
        end=end,
        terminated=terminated,
        sea_state=sea_state,
        state=state,
        ref=ref,
        tau_env=tau_env,
        signals=signals,
        tau_max=tuple(np.asarray(vessel.tau_max, dtype=float)),
        dt=dt,
    )


def _signal_names(loop: ClosedLoop) -> tuple[str, ...]:
    """Names of the columns of a record's ``sig`` matrix (a compiled controller's, or a decider's inner's)."""
    if loop.law is None:
        return ()
    return tuple((loop.ctrl.inner if loop.decider else loop.ctrl).SIGNALS)


def fixed_time_study(
    distances, headings_deg, overrides: dict, threshold: float, progress=None, laws: tuple | None = None
) -> dict:
    """Convergence time of AISMC-NDO on the paper line from a grid of initial distances × headings, one batch.
    ``laws``: the controller classes whose shared fused kernel to use (those of the scenarios' runs, so the study
    compiles nothing more; :func:`usv_gym.closed_loop.shared_laws`)."""
    sc = make_scenario(
        "paper-line", **{**overrides, "horizon": float(max(distances)) * 1.0 + 300.0, "lost_distance": 1e3}
    )
    d = np.repeat(np.asarray(distances, dtype=float), len(headings_deg))
    h = np.tile(np.radians(np.asarray(headings_deg, dtype=float)), len(distances))
    bearing = math.atan2(20.0, 40.0)  # the paper's initial offset (40, 20) m, stretched to each distance
    ls = sc.scales[0]
    x0 = np.column_stack([d * ls * math.cos(bearing), d * ls * math.sin(bearing), h, np.zeros((d.size, 3))])
    n = d.size
    # rows reset as make_vec(...).reset(seed=0, options={"initial_state": x0}) resets them
    sim, rngs = _reset(sc, list(range(n)), [{"initial_state": x0[i]} for i in range(n)])
    vessel, dt, K = sim.vessel, sim.dt, sim.n_steps
    c = controllers.make("aismc-ndo", vessel)
    c.reset(n)
    loop = ClosedLoop(sim, c, rngs=rngs, laws=laws)
    e = np.empty((K + 1, n))
    e[0] = sim.epos
    rec = loop.record(K, tau=False, first=False, out={"epos": e[1:]})
    k = 0
    while k < K:
        m = min(PROGRESS_STEPS, K - k)
        loop.run(m, rec, at=k)
        k += m
        if progress is not None:
            progress.update(m)
    from usv_gym.metrics import convergence_time

    t = np.arange(K + 1) * dt
    tc = np.array([convergence_time(t, e[:, j], threshold) for j in range(n)])
    g = controllers.make("aismc-ndo", vessel).gains
    lower = np.array([guidance_lower_bound(di * ls, threshold, g.k, g.C) for di in d])
    return {
        "distance": d,
        "heading_deg": np.degrees(h),
        "t_conv": tc,
        "lower_bound": lower,
        "t": t,
        "e": e,
        "k": g.k,
        "C": g.C,
        "horizon": K * dt,
    }


def guidance_lower_bound(e0: float, e1: float, k: float, C: float) -> float:
    """Time for ė = −k e/√(e²+C) to go from e0 to e1 (§5): [F(e0) − F(e1)]/k,
    with F(e) = √(e²+C) − √C ln((√C + √(e²+C))/e)."""
    if e0 <= e1:
        return 0.0

    def F(e):
        w = math.sqrt(e * e + C)
        return w - math.sqrt(C) * math.log((math.sqrt(C) + w) / e)

    return (F(e0) - F(e1)) / k


# ---------------------------------------------------------------------------------------------- chunks
