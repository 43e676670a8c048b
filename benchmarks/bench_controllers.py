"""Speed of the controllers in closed loop, as a ratio to Gymnasium's Pendulum-v1 measured in the same process.

    python benchmarks/bench_controllers.py [--steps 20000] [--batch 256]

Every loop is :mod:`usv_gym.closed_loop`'s. Reports (1) the single-vessel closed loop ``controller(...)`` +
``env.step`` + ``applied(...)`` (its Python form, as ``usv_gym.rollout`` runs it) in steps/s and as a ratio to
``Pendulum-v1`` steps/s (target ≥ 0.3), (2) the cost of one controller call for one vessel, and (3) the batched
closed loop on a simulator's rows, Python form and fused (vessel-steps/s). Best of three repetitions; on a shared VM the
threaded (n ≥ 64) numbers can jitter by an order of magnitude from run to run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import controllers
import usv_gym  # noqa: F401  (registers the env ids)
from usv_gym.closed_loop import ClosedLoop, EnvPlant, python_steps
from usv_gym.core import Simulator
from usv_gym.scenarios import make_scenario


def best_of(fn, reps: int = 3) -> float:
    return min(fn() for _ in range(reps))


def pendulum_rate(steps: int) -> float:
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)

    def run():
        t = time.perf_counter()
        for _ in range(steps):
            _, _, _, trunc, _ = env.step(a)
            if trunc:
                env.reset()
        return time.perf_counter() - t

    return steps / best_of(run)


def closed_loop_rate(name: str, steps: int) -> float:
    """Single vessel, the closed loop's Python form through ``env.step`` (what :func:`usv_gym.rollout` runs)."""
    env = gym.make("USVPathTracking-v0", scenario="paper-line")
    c = controllers.make(name, env.unwrapped.vessel)
    tmax = np.asarray(env.unwrapped.tau_max, dtype=float)
    dt = env.unwrapped.dt
    n = min(steps, env.unwrapped.sim.n_steps - 1)

    def run():
        _, info = env.reset(seed=0)
        c.reset(1)
        plant = EnvPlant(env, info)
        t = time.perf_counter()
        python_steps(c, plant, n, dt, tmax)
        return time.perf_counter() - t

    run()  # compile / warm caches
    return n / best_of(run)


def call_cost_us(name: str, n_calls: int) -> float:
    c = controllers.make(name)
    st, ref = np.array([40.0, 20.0, 0.0, 5.0, 0.0, 0.0]), np.array([0.0, 0.0, 10.0, 1.0, 0.0, 0.0])
    c(st, ref, 0.05)

    def run():
        t = time.perf_counter()
        for _ in range(n_calls):
            c(st, ref, 0.05)
        return time.perf_counter() - t

    return best_of(run) / n_calls * 1e6


def batch_rate(name: str, n: int, steps: int, fused: bool) -> float:
    """n vessels, the closed loop on the simulator's rows: fused (one compiled call for all steps) or Python."""
    sc = make_scenario("paper-line")
    c = controllers.make(name)

    def run():
        sim = Simulator(sc, n)
        for i in range(n):
            sim.reset_row(i, np.random.default_rng(i))
        c.reset(n)
        loop = ClosedLoop(sim, c, fused=fused)
        t = time.perf_counter()
        loop.steps(steps)
        return time.perf_counter() - t

    run()
    return n * steps / best_of(run)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=3900, help="closed-loop steps per repetition (single vessel)")
    ap.add_argument("--batch", type=int, default=256, help="vessels in the batched closed loop")
    args = ap.parse_args(argv)
    pend = pendulum_rate(20000)
    print(f"Pendulum-v1: {pend:,.0f} steps/s")
    for name in controllers.names():
        cl = closed_loop_rate(name, args.steps)
        us = call_cost_us(name, 20000)
        bp = batch_rate(name, args.batch, 200, fused=False)
        bf = batch_rate(name, args.batch, 200, fused=True)
        print(
            f"{name:14s} closed loop {cl:9,.0f} steps/s = {cl / pend:4.2f}× Pendulum-v1 | call {us:5.2f} µs | "
            f"batch {args.batch}: {bp:12,.0f} (Python form) / {bf:12,.0f} (fused) vessel-steps/s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
