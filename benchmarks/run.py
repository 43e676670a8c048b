"""The benchmarks B1–B8, the scaling curve S, the table, and where their outputs go (see :mod:`.record`).

Each benchmark returns a :class:`Result`. Subject and reference are timed alternately, ``repeat``
times each, and compared by their medians, so a burst of load from another process hits both.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import record

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
ALL = ("B1", "B2", "B3", "B3b", "B4", "B5", "B6", "B7", "B8", "S", "B8T")
DEFAULT = tuple(b for b in ALL if b != "B8T")  # B8T (the test suite cold and warm) takes minutes: opt-in
# Issue 16's targets (ratios to the reference measured in the same run; seconds of wall time).
TARGET = {"B1": 1.5, "B2": 0.5, "B3": 1.0, "B3b": 0.5, "B4": 0.5, "B5": 1.05, "B6": 10.0, "B7": 10.0}
B8_TARGET = {"single_cold_s": 8.0, "vector_after_single_s": 15.0, "evaluate_cold_s": 30.0}
SCALING_N = (1, 16, 256, 4096)


class NotAvailable(Exception):
    """A piece the benchmark needs does not exist (yet); the message says which."""


@dataclass
class Result:
    id: str
    name: str
    value: float | None = None  # the subject's figure (median)
    unit: str = ""
    reference: str = ""  # what the ratio is taken against
    reference_value: float | None = None
    ratio: float | None = None
    target: str = ""  # e.g. ">= 0.5x" or "< 60 s"
    passed: bool | None = None
    samples: list[float] = field(default_factory=list)
    reference_samples: list[float] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    note: str = ""


@dataclass
class Config:
    repeat: int = 5
    slow_repeat: int = 1
    quick: bool = False
    cache: dict = field(default_factory=dict)  # reference measurements shared between benchmarks

    def steps(self, full: int) -> int:
        return max(10, full // 10) if self.quick else full


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def _alternate(subject: Callable[[], float], reference: Callable[[], float], repeat: int):
    s, r = [], []
    for _ in range(repeat):
        s.append(subject())
        r.append(reference())
    return s, r


# ---------------------------------------------------------------------------- loops


def _single_rate(env, actions: list, steps: int) -> float:
    """Steps/s of a single env with pre-sampled actions (episode resets included, as they happen)."""
    env.reset(seed=0)
    n = len(actions)
    t0 = time.perf_counter()
    for j in range(steps):
        _, _, terminated, truncated, _ = env.step(actions[j % n])
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def _vector_rate(venv, actions: list, steps: int) -> float:
    """Env-steps/s of a vector env with pre-sampled batched actions (its own autoreset)."""
    venv.reset(seed=0)
    n = len(actions)
    t0 = time.perf_counter()
    for j in range(steps):
        venv.step(actions[j % n])
    return steps * venv.num_envs / (time.perf_counter() - t0)


def _presample(space, k: int = 256) -> list:
    space.seed(0)
    return [space.sample() for _ in range(k)]


def _make_single(env_id: str, **kwargs):
    import gymnasium as gym

    import usv_gym  # noqa: F401  (registers the ids)

    env = gym.make(env_id, **kwargs)
    actions = _presample(env.action_space)
    _single_rate(env, actions, 20)  # warm-up: numba cache load, env checker
    return env, actions


def _make_vector(env_id: str, n: int, **kwargs):
    import gymnasium as gym

    import usv_gym  # noqa: F401

    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    prepare = getattr(getattr(venv.unwrapped, "sim", None), "prepare_kernels", None)
    if prepare is not None:  # both builds compiled now, whatever numba's cache holds (they race each other)
        prepare()
    wait = getattr(venv.unwrapped, "wait_for_compile_ahead", None)
    if wait is not None:  # the post-step kernels compiled (or loaded) before timing, not their numpy forms timed
        wait()
    actions = _presample(venv.action_space, 64)
    _vector_rate(venv, actions, 70)  # warm-up: past the first re-timing of the other kernel build (call 64)
    return venv, actions


def _pendulum(cfg: Config) -> list[float]:
    """Pendulum-v1 single-env steps/s samples, measured once per run (B1 alternates with it; B2 reuses them)."""
    if "pendulum" not in cfg.cache:
        env, actions = _make_single("Pendulum-v1")
        cfg.cache["pendulum_env"] = (env, actions)
        cfg.cache["pendulum"] = [_single_rate(env, actions, cfg.steps(50_000)) for _ in range(cfg.repeat)]
    return cfg.cache["pendulum"]


def _controllers():
    try:
        import controllers
    except ImportError as exc:
        raise NotAvailable(f"the controllers package does not import: {exc}") from None
    if not hasattr(controllers, "make"):
        raise NotAvailable("controllers.make does not exist yet")
    try:
        controllers.make("aismc-ndo", "paper")
    except Exception as exc:
        raise NotAvailable(f'controllers.make("aismc-ndo", ...) fails: {exc}') from None
    return controllers


def _env_registered(env_id: str) -> None:
    import gymnasium as gym

    import usv_gym  # noqa: F401

    if env_id not in gym.registry:
        raise NotAvailable(f"{env_id} is not registered")


# ---------------------------------------------------------------------------- benchmarks


def bench_b1(cfg: Config) -> Result:
    env, actions = _make_single("USVPathTracking-v0", scenario="paper-sine")
    ref_env, ref_actions = _make_single("Pendulum-v1")
    steps = cfg.steps(50_000)
    s, r = _alternate(
        lambda: _single_rate(env, actions, steps), lambda: _single_rate(ref_env, ref_actions, steps), cfg.repeat
    )
    cfg.cache["pendulum"] = r
    return _ratio_result(
        "B1",
        "single env, paper-sine + paper disturbance",
        s,
        "steps/s",
        "Pendulum-v1 (gymnasium.make)",
        r,
        TARGET["B1"],
    )


def bench_b2(cfg: Config) -> Result:
    import gymnasium as gym

    import usv_gym  # noqa: F401
    from usv_gym.closed_loop import EnvPlant, python_steps

    controllers = _controllers()
    env = gym.make("USVPathTracking-v0", scenario="paper-sine")
    base = env.unwrapped
    ctrl = controllers.make("aismc-ndo", base.vessel)
    tau_max, dt = np.asarray(base.tau_max, dtype=float), base.dt

    def run(steps: int) -> float:
        # the library's closed loop in its Python form through env.step (what usv_gym.rollout runs)
        _, info = env.reset(seed=0)
        ctrl.reset(1)
        plant = EnvPlant(env, info)
        ended = lambda s: plant.terminated or plant.truncated  # noqa: E731
        t0 = time.perf_counter()
        done = 0
        while done < steps:
            done += python_steps(ctrl, plant, steps - done, dt, tau_max, stepped=ended)
            if ended(0):
                _, plant.info = env.reset()
                plant.terminated = plant.truncated = False
                ctrl.reset(1)
        return steps / (time.perf_counter() - t0)

    run(20)
    steps = cfg.steps(30_000)
    s = [run(steps) for _ in range(cfg.repeat)]
    r = _pendulum(cfg)
    res = _ratio_result(
        "B2", "closed loop AISMC-NDO + env.step, 1 vessel", s, "steps/s", "Pendulum-v1 from B1", r, TARGET["B2"]
    )
    res.note = (
        "usv_gym.closed_loop.python_steps through env.step: ctrl(measurement, reference, dt) -> env.step -> applied"
    )
    return res


def _cartpole_vec(cfg: Config, n: int, steps: int) -> tuple:
    key = f"cartpole_env_{n}"
    if key not in cfg.cache:
        cfg.cache[key] = _make_vector("CartPole-v1", n)
    venv, actions = cfg.cache[key]
    return lambda: _vector_rate(venv, actions, steps)


def _bench_vector(cfg: Config, bid: str, n: int, steps: int) -> Result:
    venv, actions = _make_vector("USVPathTracking-v0", n, scenario="paper-sine")
    s, r = _alternate(lambda: _vector_rate(venv, actions, steps), _cartpole_vec(cfg, n, steps), cfg.repeat)
    venv.close()
    return _ratio_result(
        bid,
        f"native vector env, N = {n}, paper-sine",
        s,
        "env-steps/s",
        f"CartPole-v1 vector env, N = {n}",
        r,
        TARGET[bid],
    )


def bench_b3(cfg: Config) -> Result:
    return _bench_vector(cfg, "B3", 256, cfg.steps(3_000))


def bench_b3b(cfg: Config) -> Result:
    return _bench_vector(cfg, "B3b", 4096, cfg.steps(300))


def bench_b4(cfg: Config) -> Result:
    n = 256
    _env_registered("USVGainTuning-v0")
    _controllers()
    try:
        venv, actions = _make_vector("USVGainTuning-v0", n)
    except Exception as exc:
        raise NotAvailable(f"USVGainTuning-v0 vector env fails: {type(exc).__name__}: {exc}") from None
    core = getattr(venv.unwrapped, "core", None)
    substeps = int(getattr(core, "substeps", 0))
    if substeps < 1:
        raise NotAvailable("USVGainTuning-v0 vector env exposes no core.substeps (control steps per decision)")
    steps = cfg.steps(150)
    s, r = _alternate(
        lambda: substeps * _vector_rate(venv, actions, steps), _cartpole_vec(cfg, n, cfg.steps(3_000)), cfg.repeat
    )
    res = _ratio_result(
        "B4",
        "USVGainTuning-v0 vector env, N = 256 (batched AISMC-NDO)",
        s,
        "controller-steps/s",
        "CartPole-v1 vector env, N = 256 (as B3)",
        r,
        TARGET["B4"],
    )
    # The default "random" scenario draws sea states 0-5 (waves, wind, current): most of a control step is
    # that physics. The same env on the calm-water paper-sine scenario shows the cost of the machinery.
    calm, calm_actions = _make_vector("USVGainTuning-v0", n, scenario="paper-sine")
    c = [substeps * _vector_rate(calm, calm_actions, steps) for _ in range(cfg.repeat)]
    res.extra = {"control_steps_per_decision": substeps, "paper_sine_controller_steps_per_s": _median(c)}
    res.note = f"scenario random (sea states 0-5); on paper-sine: {_median(c):,.0f} controller-steps/s"
    return res


def bench_b5(cfg: Config) -> Result:
    _env_registered("USVGainTuning-v0")
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env

        from usv_gym.sb3 import make_sb3_vec_env
    except ImportError as exc:
        raise NotAvailable(f"needs the [rl] extra: {exc}") from None
    try:
        usv = make_sb3_vec_env("USVGainTuning-v0", n_envs=8, seed=0)
    except Exception as exc:
        raise NotAvailable(f"USVGainTuning-v0 through the SB3 adapter fails: {type(exc).__name__}: {exc}") from None
    pend = make_vec_env("Pendulum-v1", n_envs=4, seed=0)  # DummyVecEnv
    n_steps = 64 if cfg.quick else 256
    iters = 2 if cfg.quick else 3
    repeat = 1 if cfg.quick else max(3, cfg.slow_repeat)  # the target is on the median of 3
    free = _ZeroCostVecEnv.like(usv)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)

    def fps(venv) -> float:
        # Same hyperparameters for both, so the training cost per sample is the same; fps as SB3 defines it
        # (timesteps collected / wall time of learn(), training included).
        model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, seed=0, device="cpu", verbose=0)
        total = iters * n_steps * venv.num_envs
        t0 = time.perf_counter()
        model.learn(total)
        return model.num_timesteps / (time.perf_counter() - t0)

    try:
        fps(usv)  # warm-up (numba cache, torch)
        # Subject, reference and SB3's own bound (the same PPO on an env of the same spaces that costs
        # nothing) in turn, so a burst of load from another process hits all three.
        s, r, b = [], [], []
        for _ in range(repeat):
            s.append(fps(usv))
            r.append(fps(pend))
            b.append(fps(free))
    finally:
        torch.set_num_threads(threads)
    res = _ratio_result(
        "B5",
        f"PPO fps, USVGainTuning-v0, 8 envs (SB3 adapter), median of {repeat}",
        s,
        "fps",
        "PPO fps, Pendulum-v1, 4 DummyVecEnv",
        r,
        TARGET["B5"],
    )
    bound = _median(b) / res.reference_value
    res.extra = {"zero_cost_env_fps": _median(b), "zero_cost_env_samples": b, "bound_ratio": bound}
    res.note = (
        f"one torch thread; n_steps={n_steps}, batch 64, 10 epochs, {iters} rollouts; SB3's bound (a zero-cost "
        f"VecEnv of the same spaces, 8 envs): {_median(b):,.0f} fps, so the env can at best reach {bound:.2f}x"
    )
    return res


class _ZeroCostVecEnv:
    """An SB3 VecEnv of given spaces whose step costs nothing (constant arrays): PPO's own ceiling."""

    @staticmethod
    def like(venv, episode: int = 64):
        from stable_baselines3.common.vec_env import VecEnv

        class ZeroCost(VecEnv):
            def __init__(self):
                super().__init__(venv.num_envs, venv.observation_space, venv.action_space)
                self._obs = np.zeros((self.num_envs, *self.observation_space.shape), self.observation_space.dtype)
                self._rew = np.zeros(self.num_envs, np.float32)
                self._k = 0

            def reset(self):
                self._k = 0
                return self._obs.copy()

            def step_async(self, actions):
                pass

            def step_wait(self):
                self._k += 1
                end = self._k % episode == 0  # episodes end now and then, as in the real env
                dones = np.full(self.num_envs, end)
                infos = [{"terminal_observation": self._obs[0]} if end else {} for _ in range(self.num_envs)]
                return self._obs.copy(), self._rew.copy(), dones, infos

            def close(self):
                pass

            def get_attr(self, attr_name, indices=None):
                return [None] * self.num_envs

            def set_attr(self, attr_name, value, indices=None):
                pass

            def env_method(self, method_name, *args, indices=None, **kwargs):
                return [None] * self.num_envs

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * self.num_envs

        return ZeroCost()


def bench_b6(cfg: Config) -> Result:
    import usv_gym  # noqa: F401
    from usv_gym.evaluation.runner import run_scenario
    from usv_gym.scenarios import make_scenario

    controllers = _controllers()
    episodes = 1000
    horizon = 30.0 if cfg.quick else None  # None: the scenario's 300 s
    over = {} if horizon is None else {"horizon": horizon}
    kw = dict(scenario="paper-sine", disturbance="sea-state", sea_state=4, autoreset_mode="Disabled", **over)

    def run(n: int) -> tuple[float, float, int]:
        # what a user's Monte Carlo runs: the evaluation runner (one simulator, the fused closed loop, per-step
        # records of every episode's errors and τ)
        t0 = time.perf_counter()
        sc = make_scenario(kw["scenario"], **{k: v for k, v in kw.items() if k not in ("scenario", "autoreset_mode")})
        t1 = time.perf_counter()
        run_ = run_scenario(sc, ["aismc-ndo"], list(range(n)), make=controllers.make)
        t2 = time.perf_counter()
        k = len(run_.t) - 1
        return t2 - t0, n * k / (t2 - t1), k * run_.dt

    run(2)  # warm-up (numba caches of the env and the controller)
    out = [run(episodes) for _ in range(cfg.slow_repeat)]
    walls = [o[0] for o in out]
    seconds = out[0][2]
    res = Result(
        "B6",
        f"Monte Carlo AISMC-NDO, {episodes} episodes x {seconds:.0f} s, sea state 4",
        _median(walls),
        "s",
        samples=walls,
        target=f"< {TARGET['B6']:g} s" if horizon is None else "n/a (--quick: shortened episodes)",
        extra={"vessel_steps_per_s": _median([o[1] for o in out]), "episode_seconds": seconds},
    )
    res.passed = res.value < TARGET["B6"] if horizon is None else None
    res.note = (
        f"{res.extra['vessel_steps_per_s']:,.0f} vessel-steps/s in the closed loop (set-up and reset in the wall)"
    )
    return res


def bench_b7(cfg: Config) -> Result:
    script = ROOT / "evaluate.py"
    if not script.exists():
        raise NotAvailable("evaluate.py does not exist yet")
    walls = []
    for _ in range(cfg.slow_repeat):
        with tempfile.TemporaryDirectory() as out:
            # The no-argument run, written to a scratch directory instead of results/paper/.
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, str(script), "--out", out], cwd=ROOT, capture_output=True, text=True, check=False
            )
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]
                raise NotAvailable(f"evaluate.py exited with {proc.returncode}: {tail[0]}")
            n_png = len(list(Path(out).rglob("*.png")))
        walls.append(wall)
    res = Result("B7", "evaluate.py, no arguments, end to end", _median(walls), "s", samples=walls)
    res.target, res.passed = f"< {TARGET['B7']:g} s", res.value < TARGET["B7"]
    res.note = f"fresh interpreter, numba cache warm; {n_png} figures written (to a scratch --out)"
    return res


def scaling(cfg: Config, png: Path | None) -> Result:
    curves: dict[str, dict[int, float]] = {"USVPathTracking-v0 (paper-sine)": {}, "CartPole-v1": {}}
    for n in SCALING_N:
        steps = max(20, cfg.steps(400_000) // n)
        venv, actions = _make_vector("USVPathTracking-v0", n, scenario="paper-sine")
        cart = _cartpole_vec(cfg, n, steps)
        s, r = _alternate(
            lambda venv=venv, actions=actions, steps=steps: _vector_rate(venv, actions, steps), cart, cfg.repeat
        )
        curves["USVPathTracking-v0 (paper-sine)"][n] = _median(s)
        curves["CartPole-v1"][n] = _median(r)
        venv.close()
    if png is not None:
        _plot(curves, png)
    res = Result("S", "scaling: vector env env-steps/s vs N", unit="env-steps/s", extra={"curves": curves})
    usv = curves["USVPathTracking-v0 (paper-sine)"]
    res.note = ", ".join(f"N={n}: {usv[n]:,.0f}" for n in SCALING_N)
    return res


def _plot(curves: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for label, c in curves.items():
        ns = sorted(c)
        ax.loglog(ns, [c[n] for n in ns], "o-", label=label)
    ax.set_xlabel("number of envs N")
    ax.set_ylabel("env-steps / s")
    ax.set_title("Native vector env throughput (same run)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    from usv_gym.io import atomic_save

    atomic_save(png, fig.savefig)
    plt.close(fig)


def _ratio_result(bid, name, s, unit, ref_name, r, target) -> Result:
    v, rv = _median(s), _median(r)
    ratio = v / rv
    return Result(
        bid,
        name,
        v,
        unit,
        ref_name,
        rv,
        ratio,
        f">= {target:g}x",
        ratio >= target,
        samples=[float(x) for x in s],
        reference_samples=[float(x) for x in r],
    )


def bench_b8(cfg: Config) -> list[Result]:
    from . import coldstart

    if not (ROOT / ".git").exists():
        raise NotAvailable("not a git checkout: B8 clones the repository")
    try:
        m = coldstart.measure(ROOT, n=256, evaluate=True)
    except coldstart.ColdStartError as exc:
        raise NotAvailable(str(exc)) from None
    where = f"fresh clone of {m['commit'][:7]}" + (
        " (HEAD; the caller's uncommitted edits are not in it)" if m["source_dirty"] else ""
    )
    extra = {k: m[k] for k in ("commit", "source_dirty", "num_envs")}
    rows = [
        ("B8-single", "cold start: import + gym.make + reset + step, empty numba cache", "single_cold_s", ""),
        (
            "B8-vector",
            "cold start: make_vec(num_envs=256) + reset + step, fresh process after B8-single",
            "vector_after_single_s",
            f"from an empty cache (nothing compiled before): {m['vector_cold_s']:.1f} s; "
            f"a warm single-env start after both: {m['single_warm_s']:.1f} s",
        ),
        ("B8-evaluate", "cold start: first python evaluate.py --out TMP, empty numba cache", "evaluate_cold_s", ""),
    ]
    out = []
    for bid, name, key, note in rows:
        if key not in m:
            out.append(Result(bid, name, note=f"not available ({m.get('evaluate_note', 'not measured')})"))
            continue
        limit = B8_TARGET[key]
        r = Result(bid, name, m[key], "s", target=f"<= {limit:g} s", passed=m[key] <= limit, samples=[m[key]])
        r.extra = dict(extra)
        cpu = m.get(key[: -len("_s")] + "_cpu_s")
        if cpu is not None:
            r.extra["cpu_s"] = cpu
        if key == "evaluate_cold_s":
            r.extra["evaluate_warm_s"] = m.get("evaluate_warm_s")
            note = f"the same run warm right after: {m.get('evaluate_warm_s', float('nan')):.1f} s"
        if key == "vector_after_single_s":
            r.extra["vector_cold_s"], r.extra["single_warm_s"] = m["vector_cold_s"], m["single_warm_s"]
        cpu_note = f"CPU {cpu:.1f} s (user + system)" if cpu is not None else ""
        r.note = "; ".join(x for x in (where, cpu_note, note) if x)
        out.append(r)
    return out


def bench_b8t(cfg: Config) -> Result:
    from . import coldstart

    if not (ROOT / ".git").exists():
        raise NotAvailable("not a git checkout: B8T clones the repository")
    try:
        m = coldstart.measure_tests(ROOT)
    except coldstart.ColdStartError as exc:
        raise NotAvailable(str(exc)) from None
    r = Result("B8T", "default test run in a fresh clone, cold then warm", m["cold_s"], "s", samples=[m["cold_s"]])
    r.extra = m
    r.target = "stated"
    r.note = (
        f"`{m['command']}`: cold {m['cold_s']:.0f} s, warm {m['warm_s']:.0f} s, "
        f"compile share {100 * m['compile_share']:.0f} % (passed: {m['passed']})"
    )
    return r


BENCHMARKS: dict[str, Callable[[Config], Result | list[Result]]] = {
    "B1": bench_b1,
    "B2": bench_b2,
    "B3": bench_b3,
    "B3b": bench_b3b,
    "B4": bench_b4,
    "B5": bench_b5,
    "B6": bench_b6,
    "B7": bench_b7,
    "B8": bench_b8,
    "B8T": bench_b8t,
}


# ---------------------------------------------------------------------------- report


def machine_info() -> dict:
    """The machine record of :mod:`benchmarks.record` (CPU model and vendor, cores, versions, commit, load)."""
    return record.machine_info()


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    if unit == "s":
        return f"{x:.1f} s"
    return f"{x:,.0f}"


def table(results: list[Result]) -> str:
    rows = [("id", "benchmark", "value", "unit", "reference", "ratio", "target", "met")]
    for r in results:
        if r.value is None and r.id != "S":
            rows.append((r.id, r.name, "not available", "", r.note, "", "", ""))
            continue
        if r.id == "S":
            rows.append((r.id, r.name, "", r.unit, r.note, "", "", ""))
            continue
        ref = f"{r.reference}: {_fmt(r.reference_value)}" if r.reference else ""
        rows.append(
            (
                r.id,
                r.name,
                _fmt(r.value, r.unit),
                "" if r.unit == "s" else r.unit,
                ref,
                f"{r.ratio:.2f}x" if r.ratio is not None else "",
                r.target,
                {True: "yes", False: "NO", None: ""}[r.passed],
            )
        )
    widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Speed of usv-gym against Gymnasium's own envs, as ratios measured in the same run "
        "(B1-B8 of the performance issues, and a scaling curve S). Without --record nothing under benchmarks/ "
        "is written: the run goes to --out (default runs/benchmarks/<UTC timestamp>/, untracked).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--only",
        default=",".join(DEFAULT),
        help=f"comma-separated subset of {','.join(ALL)} (B8T, the test suite cold and warm, takes minutes "
        "and runs only when named)",
    )
    p.add_argument("--quick", action="store_true", help="10x shorter runs and 30 s episodes in B6 (smoke test)")
    p.add_argument("--repeat", type=int, default=5, help="timed repeats of B1-B4 and S (medians are reported)")
    p.add_argument(
        "--slow-repeat", type=int, default=1, help="timed repeats of B6-B7 (each takes seconds); B5 runs max(3, this)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for this run's results.json and scaling.png (created; default "
        "runs/benchmarks/<UTC timestamp>/, which git ignores)",
    )
    p.add_argument(
        "--record",
        action="store_true",
        help="also record the run as this machine's numbers: merge it into benchmarks/results/<cpu-slug>.json "
        "and copy that to benchmarks/results.json (plus benchmarks/scaling.png when S ran). Refused with "
        "--quick or a --repeat below the default, whose numbers are not comparable",
    )
    p.add_argument(
        "--table",
        action="store_true",
        help="print the markdown table of every machine recorded in benchmarks/results/ (and results.json) and exit",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="print where a step's time goes, per part (floor, plant, each disturbance, path search, "
        "observation, Python), at --profile-sizes, write profile.json into --out, and exit",
    )
    p.add_argument("--profile-sizes", default="1,256,4096", help="batch sizes N of --profile")
    return p


def _fail(msg: str) -> int:
    print(f"python -m benchmarks: error: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.table:
        print(record.render_tables())
        return 0
    if args.repeat < 1 or args.slow_repeat < 1:
        return _fail(f"--repeat and --slow-repeat must be >= 1, got {args.repeat} and {args.slow_repeat}")
    out_dir = args.out if args.out is not None else record.default_out_dir()
    if args.profile:
        return _run_profile(args, out_dir)
    wanted = {s.strip().upper() for s in args.only.split(",") if s.strip()}
    by_upper = {b.upper(): b for b in ALL}
    bad = sorted(wanted - set(by_upper))
    if bad or not wanted:
        return _fail(f"--only takes a comma-separated subset of {','.join(ALL)}, got {args.only!r}")
    only = [by_upper[b] for b in wanted]
    if args.record and (args.quick or args.repeat < 5):
        return _fail("--record refuses --quick and --repeat below 5: such numbers are not the machine's record")
    cfg = Config(repeat=args.repeat, slow_repeat=args.slow_repeat, quick=args.quick)
    # Steady-state throughput: every threaded build is compiled (or loaded) on its first call, not after the
    # serial build has run for a while as on a user's first run (B8 measures that, in its own processes).
    with contextlib.suppress(ImportError):
        import usv_gym.core

        usv_gym.core.THREADED_COMPILE_AFTER_S = None
    machine = machine_info()
    print(f"{machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, numba {machine['numba']}")
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / "scaling.png"
    results: list[Result] = []
    payload = {
        "machine": machine,
        "command": "python -m benchmarks " + " ".join(argv if argv is not None else sys.argv[1:]),
        "repeat": args.repeat,
        "slow_repeat": args.slow_repeat,
        "quick": args.quick,
        "results": {},
    }
    for bid in ALL:
        if bid not in only:
            continue
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        try:
            got = scaling(cfg, png) if bid == "S" else BENCHMARKS[bid](cfg)
        except NotAvailable as exc:
            got = Result(bid, _NAMES[bid], note=f"not available ({exc})")
        took = time.perf_counter() - t0
        for res in got if isinstance(got, list) else [got]:
            res.extra["benchmark_seconds"] = round(took, 2)
            if load0 is not None:  # 1-minute load averages before and after: > ~0.5 means another process ran
                res.extra["load_average_1min"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
            results.append(res)
            payload["results"][res.id] = asdict(res)
            shown = "not available" if res.value is None and res.id != "S" else "done"
            summary = res.note if res.value is None or res.id == "S" else _summary(res)
            print(f"  {res.id} {shown} in {took:.1f} s: {summary}")
        machine["load_average_at_end"] = record.load_average()
        record.write_run(out_dir, payload)  # after every benchmark: an interrupted run keeps what it measured
    print()
    print(table(results))
    for r in results:
        if r.note and not (r.value is None and r.id != "S"):
            print(f"  {r.id}: {r.note}")
    print(f"\nwrote {out_dir / 'results.json'}" + (f" and {png}" if "S" in only else ""))
    if args.record:
        path = record.record(payload)
        if "S" in only and png.exists():
            shutil.copyfile(png, record.RECORD_PNG)
        print(f"recorded in {path} and {record.RECORD_JSON}" + (f" and {record.RECORD_PNG}" if "S" in only else ""))
    return 0


def _run_profile(args, out_dir: Path) -> int:
    from . import profile

    try:
        sizes = [int(s) for s in args.profile_sizes.split(",") if s.strip()]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        return _fail(f"--profile-sizes takes comma-separated integers >= 1, got {args.profile_sizes!r}")
    machine = machine_info()
    print(f"{machine['cpu']}, {machine['cores']} cores; profiling N = {sizes}")
    prof = profile.profile(sizes, repeat=3 if args.quick else max(3, args.repeat), budget=0.03 if args.quick else 0.15)
    machine["load_average_at_end"] = record.load_average()
    text = profile.markdown(prof, machine)
    print()
    print(text)
    out_dir.mkdir(parents=True, exist_ok=True)
    record._write_json(out_dir / "profile.json", {"machine": machine, "profile": prof, "markdown": text})
    print(f"\nwrote {out_dir / 'profile.json'}")
    return 0


def _summary(r: Result) -> str:
    s = f"{_fmt(r.value, r.unit)} {'' if r.unit == 's' else r.unit}".strip()
    if r.ratio is not None:
        s += f" = {r.ratio:.2f}x {r.reference}"
    return s


_NAMES = {
    "B1": "single env, paper-sine + paper disturbance",
    "B2": "closed loop AISMC-NDO + env.step, 1 vessel",
    "B3": "native vector env, N = 256, paper-sine",
    "B3b": "native vector env, N = 4096, paper-sine",
    "B4": "USVGainTuning-v0 vector env, N = 256 (batched AISMC-NDO)",
    "B5": "PPO fps, USVGainTuning-v0, 8 envs (SB3 adapter)",
    "B6": "Monte Carlo AISMC-NDO, 1000 episodes x 300 s, sea state 4",
    "B7": "evaluate.py, no arguments, end to end",
    "B8": "cold start in a fresh clone",
    "B8T": "default test run in a fresh clone, cold then warm",
    "S": "scaling: vector env env-steps/s vs N",
}
