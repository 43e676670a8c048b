"""Closed-loop runs: every controller of a list batched over its seeds in one native vector env."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import controllers
from usv_gym.cli import UsageError, one_line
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


def run_scenario(scenario, names: list[str], seeds: list[int], progress=None, make=None) -> Run:
    """One native vector env with a row per (controller, seed); every controller batched over its seeds.

    ``make(name, vessel)`` builds a controller (default :func:`controllers.make`)."""
    make = controllers.make if make is None else make
    ns, nc = len(seeds), len(names)
    n = ns * nc
    env = gym.make_vec("USVPathTracking-v0", num_envs=n, scenario=scenario, autoreset_mode="Disabled")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    vessel, dt = base.vessel, base.dt
    K = base.scenario.n_steps
    ctrls = [make(nm, vessel) for nm in names]
    for c in ctrls:
        c.reset(ns)
    tau_max = np.asarray(vessel.tau_max, dtype=float)
    _, info = env.reset(seed=[s for _ in names for s in seeds])
    sea_state = np.asarray(info["sea_state"], dtype=np.int64).copy()
    t = np.arange(K + 1) * dt
    epos, xte = np.empty((K + 1, n)), np.empty((K + 1, n))
    tau = np.empty((K, n, 2))
    state, ref = np.empty((K + 1, nc, 6)), np.empty((K + 1, nc, 6))
    tau_env = np.empty((K, nc, 3))
    # first-seed signal history: our controllers expose one (n, nsig) array (fast path); others a dict of arrays
    fast = [isinstance(c, controllers.Controller) for c in ctrls]
    sig = [np.empty((K, len(c.SIGNALS))) if f else {} for c, f in zip(ctrls, fast)]
    first = np.arange(nc) * ns
    epos[0], xte[0] = info["position_error"], info["cross_track_error"]
    state[0], ref[0] = info["state"][first], info["reference"][first]
    end = np.full(n, K, dtype=np.int64)
    terminated = np.zeros(n, dtype=bool)
    action = np.zeros((n, 2))
    try:  # a fault while stepping (a controller raising, the env refusing a NaN action) fails these episodes
        for k in range(K):
            meas, rf = info["measurement"], info["reference"]
            for ci, c in enumerate(ctrls):
                sl = slice(ci * ns, (ci + 1) * ns)
                action[sl] = c(meas[sl], rf[sl], dt) / tau_max
                if fast[ci]:
                    sig[ci][k] = c.sig[0]
                else:
                    for key, val in c.signals.items():
                        sig[ci].setdefault(key, np.full(K, np.nan))[k] = np.asarray(val).reshape(-1)[0]
            _, _, term, _, info = env.step(action)
            applied = info["tau"]
            for ci, c in enumerate(ctrls):
                if hasattr(c, "applied"):
                    c.applied(applied[ci * ns : (ci + 1) * ns])
            tau[k] = applied
            tau_env[k] = info["tau_env"][first]
            epos[k + 1], xte[k + 1] = info["position_error"], info["cross_track_error"]
            state[k + 1], ref[k + 1] = info["state"][first], info["reference"][first]
            new = term & ~terminated
            if new.any():
                end[new] = k + 1
                terminated |= term
            if progress is not None and (k % 200 == 199 or k == K - 1):
                progress.update(200 if k % 200 == 199 else (k % 200) + 1)
    except UsageError:
        raise
    except Exception as exc:
        env.close()
        raise EpisodeFault(f"{type(exc).__name__} at t = {k * dt:g} s: {one_line(exc)}") from exc
    env.close()
    signals = [{nm: sg[:, j] for j, nm in enumerate(c.SIGNALS)} if f else sg for c, sg, f in zip(ctrls, sig, fast)]
    return Run(
        scenario=base.scenario,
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
        tau_max=tuple(tau_max),
        dt=dt,
    )


def fixed_time_study(distances, headings_deg, overrides: dict, threshold: float, progress=None) -> dict:
    """Convergence time of AISMC-NDO on the paper line from a grid of initial distances × headings, one batch."""
    sc = make_scenario(
        "paper-line", **{**overrides, "horizon": float(max(distances)) * 1.0 + 300.0, "lost_distance": 1e3}
    )
    d = np.repeat(np.asarray(distances, dtype=float), len(headings_deg))
    h = np.tile(np.radians(np.asarray(headings_deg, dtype=float)), len(distances))
    bearing = math.atan2(20.0, 40.0)  # the paper's initial offset (40, 20) m, stretched to each distance
    ls = sc.scales[0]
    x0 = np.column_stack([d * ls * math.cos(bearing), d * ls * math.sin(bearing), h, np.zeros((d.size, 3))])
    n = d.size
    env = gym.make_vec("USVPathTracking-v0", num_envs=n, scenario=sc, autoreset_mode="Disabled")
    vessel, dt, K = env.unwrapped.vessel, env.unwrapped.dt, env.unwrapped.scenario.n_steps
    c = controllers.make("aismc-ndo", vessel)
    c.reset(n)
    tau_max = np.asarray(vessel.tau_max)
    _, info = env.reset(seed=0, options={"initial_state": x0})
    e = np.empty((K + 1, n))
    e[0] = info["position_error"]
    for k in range(K):
        tau = c(info["measurement"], info["reference"], dt)
        _, _, _, _, info = env.step(tau / tau_max)
        c.applied(info["tau"])
        e[k + 1] = info["position_error"]
        if progress is not None and (k % 200 == 199 or k == K - 1):
            progress.update(200 if k % 200 == 199 else (k % 200) + 1)
    env.close()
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
