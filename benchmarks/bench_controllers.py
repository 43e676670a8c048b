"""Speed of the controllers in closed loop, as a ratio to Gymnasium's Pendulum-v1 measured in the same process.

    python benchmarks/bench_controllers.py [--steps 20000] [--batch 256]

Reports (1) single-vessel closed loop ``controller(...)`` + ``env.step`` + ``applied(...)`` in steps/s and as a
ratio to ``Pendulum-v1`` steps/s (target ≥ 0.3), (2) the cost of one controller call for one vessel, and (3) the
batched closed loop on the native vector env (vessel-steps/s). Best of three repetitions; on a shared VM the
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
    env = gym.make("USVPathTracking-v0", scenario="paper-line")
    c = controllers.make(name, env.unwrapped.vessel)
    tmax = env.unwrapped.tau_max
    n = min(steps, env.unwrapped.sim.n_steps - 1)

    def run():
        _, info = env.reset(seed=0)
        c.reset(1)
        t = time.perf_counter()
        for _ in range(n):
            tau = c(info["measurement"], info["reference"], 0.05)
            _, _, _, _, info = env.step(tau / tmax)
            c.applied(info["tau"])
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


def batch_rate(name: str, n: int, steps: int) -> float:
    env = gym.make_vec("USVPathTracking-v0", num_envs=n, scenario="paper-line", autoreset_mode="Disabled")
    sim = env.unwrapped.sim
    tmax = np.asarray(env.unwrapped.vessel.tau_max)
    c = controllers.make(name)
    c.reset(n)

    def run():
        env.reset(seed=0)
        c.reset(n)
        t = time.perf_counter()
        for _ in range(steps):
            tau = c(sim.meas, sim.ref, 0.05)
            env.step(tau / tmax)
            c.applied(sim.tau)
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
        br = batch_rate(name, args.batch, 200)
        print(
            f"{name:14s} closed loop {cl:9,.0f} steps/s = {cl / pend:4.2f}× Pendulum-v1 | call {us:5.2f} µs | "
            f"batch {args.batch}: {br:12,.0f} vessel-steps/s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
