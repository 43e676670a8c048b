"""The benchmarks B1–B7 and the scaling curve, the table, ``results.json`` and ``scaling.png``.

Each benchmark returns a :class:`Result`. Subject and reference are timed alternately, ``repeat``
times each, and compared by their medians, so a burst of load from another process hits both.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
ALL = ("B1", "B2", "B3", "B4", "B5", "B6", "B7", "S")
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
        "B1", "single env, paper-sine + paper disturbance", s, "steps/s", "Pendulum-v1 (gymnasium.make)", r, 0.5
    )


def bench_b2(cfg: Config) -> Result:
    import gymnasium as gym

    import usv_gym  # noqa: F401

    controllers = _controllers()
    env = gym.make("USVPathTracking-v0", scenario="paper-sine")
    base = env.unwrapped
    ctrl = controllers.make("aismc-ndo", base.vessel)
    tau_max, dt = base.tau_max, base.dt
    applied = getattr(ctrl, "applied", None)

    def run(steps: int) -> float:
        _, info = env.reset(seed=0)
        ctrl.reset(1)
        t0 = time.perf_counter()
        for _ in range(steps):
            tau = ctrl(info["measurement"], info["reference"], dt)
            _, _, terminated, truncated, info = env.step(tau / tau_max)
            if applied is not None:
                applied(info["tau"])
            if terminated or truncated:
                _, info = env.reset()
                ctrl.reset(1)
        return steps / (time.perf_counter() - t0)

    run(20)
    steps = cfg.steps(30_000)
    s = [run(steps) for _ in range(cfg.repeat)]
    r = _pendulum(cfg)
    res = _ratio_result("B2", "closed loop AISMC-NDO + env.step, 1 vessel", s, "steps/s", "Pendulum-v1 from B1", r, 0.3)
    res.note = "loop: ctrl(info['measurement'], info['reference'], dt) -> env.step(tau / tau_max) -> ctrl.applied"
    return res


def _cartpole_vec(cfg: Config, n: int, steps: int) -> tuple:
    key = f"cartpole_env_{n}"
    if key not in cfg.cache:
        cfg.cache[key] = _make_vector("CartPole-v1", n)
    venv, actions = cfg.cache[key]
    return lambda: _vector_rate(venv, actions, steps)


def bench_b3(cfg: Config) -> Result:
    n = 256
    venv, actions = _make_vector("USVPathTracking-v0", n, scenario="paper-sine")
    steps = cfg.steps(3_000)
    s, r = _alternate(lambda: _vector_rate(venv, actions, steps), _cartpole_vec(cfg, n, steps), cfg.repeat)
    cfg.cache["cartpole256"] = r
    return _ratio_result(
        "B3", "native vector env, N = 256, paper-sine", s, "env-steps/s", "CartPole-v1 vector env, N = 256", r, 0.5
    )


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
        0.25,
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
        s, r = _alternate(lambda: fps(usv), lambda: fps(pend), cfg.slow_repeat)
    finally:
        torch.set_num_threads(threads)
    res = _ratio_result(
        "B5", "PPO fps, USVGainTuning-v0, 8 envs (SB3 adapter)", s, "fps", "PPO fps, Pendulum-v1, 4 DummyVecEnv", r, 1.0
    )
    res.note = f"one torch thread; n_steps={n_steps}, batch 64, 10 epochs, {iters} rollouts"
    return res


def bench_b6(cfg: Config) -> Result:
    import gymnasium as gym

    import usv_gym  # noqa: F401

    controllers = _controllers()
    episodes = 1000
    horizon = 30.0 if cfg.quick else None  # None: the scenario's 300 s
    over = {} if horizon is None else {"horizon": horizon}
    kw = dict(scenario="paper-sine", disturbance="sea-state", sea_state=4, autoreset_mode="Disabled", **over)

    def run(n: int) -> tuple[float, float, int]:
        t0 = time.perf_counter()
        venv = gym.make_vec("USVPathTracking-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
        base = venv.unwrapped
        ctrl = controllers.make("aismc-ndo", base.vessel)
        tau_max, dt, k = base.tau_max, base.dt, base.sim.n_steps
        applied = getattr(ctrl, "applied", None)
        _, info = venv.reset(seed=0)
        ctrl.reset(n)
        t1 = time.perf_counter()
        for _ in range(k):
            tau = ctrl(info["measurement"], info["reference"], dt)
            _, _, _, _, info = venv.step(tau / tau_max)
            if applied is not None:
                applied(info["tau"])
        t2 = time.perf_counter()
        return t2 - t0, n * k / (t2 - t1), k * dt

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
        target="< 60 s" if horizon is None else "n/a (--quick: shortened episodes)",
        extra={"vessel_steps_per_s": _median([o[1] for o in out]), "episode_seconds": seconds},
    )
    res.passed = res.value < 60.0 if horizon is None else None
    res.note = (
        f"{res.extra['vessel_steps_per_s']:,.0f} vessel-steps/s in the stepping loop (construction+reset in wall)"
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
    res.target, res.passed = "< 20 s", res.value < 20.0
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


BENCHMARKS: dict[str, Callable[[Config], Result]] = {
    "B1": bench_b1,
    "B2": bench_b2,
    "B3": bench_b3,
    "B4": bench_b4,
    "B5": bench_b5,
    "B6": bench_b6,
    "B7": bench_b7,
}


# ---------------------------------------------------------------------------- report


def machine_info() -> dict:
    import gymnasium
    import numba

    info = {
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_threads": numba.get_num_threads(),
        "gymnasium": gymnasium.__version__,
    }
    for mod in ("stable_baselines3", "torch"):
        with contextlib.suppress(ImportError):
            info[mod] = __import__(mod).__version__
    with contextlib.suppress(Exception):
        info["git_commit"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout
        info["git_dirty"] = bool(dirty.strip())
    return info


def _cpu_model() -> str:
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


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


def write_json(path: Path, payload: dict) -> None:
    """Write atomically (a temporary file beside ``path``, then a rename)."""
    from usv_gym.io import atomic_write_json

    atomic_write_json(path, payload)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Speed of usv-gym against Gymnasium's own envs, as ratios measured in the same run "
        "(B1-B7 of the performance issue, and a scaling curve S).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--only", default=",".join(ALL), help=f"comma-separated subset of {','.join(ALL)}")
    p.add_argument("--quick", action="store_true", help="10x shorter runs and 30 s episodes in B6 (smoke test)")
    p.add_argument("--repeat", type=int, default=5, help="timed repeats of B1-B4 and S (medians are reported)")
    p.add_argument("--slow-repeat", type=int, default=1, help="timed repeats of B5-B7 (each takes seconds)")
    p.add_argument("--out", type=Path, default=HERE / "results.json", help="results file (JSON, written atomically)")
    p.add_argument("--plot", type=Path, default=HERE / "scaling.png", help="scaling curve figure (PNG)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    only = [s.strip().upper() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in ALL]
    if bad or args.repeat < 1 or args.slow_repeat < 1:
        build_parser().error(f"--only takes {','.join(ALL)}; --repeat/--slow-repeat >= 1 (got {args.only!r})")
    cfg = Config(repeat=args.repeat, slow_repeat=args.slow_repeat, quick=args.quick)
    machine = machine_info()
    print(f"{machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, numba {machine['numba']}")
    results: list[Result] = []
    for bid in ALL:
        if bid not in only:
            continue
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        try:
            res = scaling(cfg, args.plot) if bid == "S" else BENCHMARKS[bid](cfg)
        except NotAvailable as exc:
            res = Result(bid, _NAMES[bid], note=f"not available ({exc})")
        took = time.perf_counter() - t0
        res.extra["benchmark_seconds"] = round(took, 2)
        if load0 is not None:  # 1-minute load averages before and after: > ~0.5 means another process ran
            res.extra["load_average_1min"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
        results.append(res)
        shown = "not available" if res.value is None and bid != "S" else "done"
        print(f"  {bid} {shown} in {took:.1f} s: {res.note if res.value is None or bid == 'S' else _summary(res)}")
    print()
    print(table(results))
    for r in results:
        if r.note and not (r.value is None and r.id != "S"):
            print(f"  {r.id}: {r.note}")
    payload = {
        "machine": machine,
        "command": "python -m benchmarks " + " ".join(argv if argv is not None else sys.argv[1:]),
        "repeat": args.repeat,
        "slow_repeat": args.slow_repeat,
        "quick": args.quick,
        "results": {r.id: asdict(r) for r in results},
    }
    write_json(args.out, payload)
    print(f"\nwrote {args.out}" + (f" and {args.plot}" if "S" in only else ""))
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
    "B4": "USVGainTuning-v0 vector env, N = 256 (batched AISMC-NDO)",
    "B5": "PPO fps, USVGainTuning-v0, 8 envs (SB3 adapter)",
    "B6": "Monte Carlo AISMC-NDO, 1000 episodes x 300 s, sea state 4",
    "B7": "evaluate.py, no arguments, end to end",
    "S": "scaling: vector env env-steps/s vs N",
}
