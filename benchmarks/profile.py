"""``python -m benchmarks --profile``: where a vector-env step's time goes, per part, at N = 1, 256, 4096.

Every figure is µs per vessel-step (wall time of a call / N), the median of ``repeat`` timings of a loop
of calls, each part timed in isolation as far as the code exposes it:

* **floor**: a plain RK4 step of the paper's calm plant (diagonal M, linear D, Fossen's 3-DOF
  rigid-body + added-mass Coriolis for a diagonal M), written here in numba as a measurement
  reference: what any simulator of this plant must at least spend. Serial and threaded builds.
* **plant, calm**: the project's RK4 (``usv_gym.dynamics.rk4_row`` in a row loop compiled as the serial
  sim step is) with no disturbance.
* **+ <disturbance>**: the same with each disturbance switched on in turn (sea state 4); the row
  shows the extra cost over the calm plant.
* **path + cross-track**: the reference ``path_eval`` and the warm-started search ``nearest_cached``
  (2 Newton iterations from the last point found, as in a step) on the paper-sine path.
* **observation**: ``observe_row``.
* **sim step**: the whole compiled step (``Simulator.step``) per disturbance, serial build and as the
  env calls it (the build chooser: threaded from 64 rows).
* **rest of the kernel** = serial sim step (calm) − plant − path − observation: actuator, reward,
  termination and the row loop.
* **env.step**: the native vector env's ``step`` with the B3 setup (paper-sine, pre-sampled actions,
  its autoreset), and **Python** = env.step − the time spent inside ``Simulator.step`` during it.

Parts that the current code does not expose are reported as "n/a" with the reason.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np
from numba import njit, prange

SIZES = (1, 256, 4096)
DISTURBANCES = ("paper", "current", "wind", "waves", "sea-state")


# ---------------------------------------------------------------------------- the floor kernel


def _floor_step(state, tau, dt, m, d):
    """One RK4 step of M ν̇ + C(ν) ν + D ν = τ, η̇ = R(ψ) ν for every row (paper eq. 2, diagonal M, D).

    ``m`` = (m11, m22, m33) [kg, kg, kg·m²] total (rigid body + added) mass, ``d`` = (d11, d22, d33) linear
    damping [N·s/m, N·s/m, N·m·s]; τ = (τu, τr) held over the step. C(ν)ν for a diagonal M (Fossen 2021,
    eq. 6.43 reduced to 3 DOF): (−m22 v r, m11 u r, (m22 − m11) u v)."""
    m11, m22, m33 = m[0], m[1], m[2]
    d11, d22, d33 = d[0], d[1], d[2]
    for i in prange(state.shape[0]):
        x, y, psi, u, v, r = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
        tu, tr = tau[i, 0], tau[i, 1]
        sx = sy = sp = su = sv = sr = 0.0
        kx = ky = kp = ku = kv = kr = 0.0
        for j in range(4):
            c = 0.0 if j == 0 else (0.5 * dt if j < 3 else dt)
            ps = psi + c * kp
            us, vs, rs = u + c * ku, v + c * kv, r + c * kr
            cp, sp_ = math.cos(ps), math.sin(ps)
            kx = us * cp - vs * sp_
            ky = us * sp_ + vs * cp
            kp = rs
            ku = (tu + m22 * vs * rs - d11 * us) / m11
            kv = (-m11 * us * rs - d22 * vs) / m22
            kr = (tr - (m22 - m11) * us * vs - d33 * rs) / m33
            b = 1.0 if j == 0 or j == 3 else 2.0
            sx += b * kx
            sy += b * ky
            sp += b * kp
            su += b * ku
            sv += b * kv
            sr += b * kr
        h6 = dt / 6.0
        state[i, 0], state[i, 1], state[i, 2] = x + h6 * sx, y + h6 * sy, psi + h6 * sp
        state[i, 3], state[i, 4], state[i, 5] = u + h6 * su, v + h6 * sv, r + h6 * sr


# Self-contained (calls nothing of the project), so caching it is safe.
floor_serial = njit(cache=True, error_model="numpy")(_floor_step)
floor_parallel = njit(cache=True, error_model="numpy", parallel=True)(_floor_step)


def paper_plant() -> tuple[np.ndarray, np.ndarray]:
    """(m, d) of the paper vessel's diagonal model, read from its VesselParams."""
    from usv_gym.vessels import VESSELS

    v = VESSELS["paper"]
    M = np.asarray(v.M, dtype=float)
    # D = −diag(X_u, Y_v, N_r) (the hydrodynamic derivatives are negative)
    return np.array([M[0, 0], M[1, 1], M[2, 2]]), -np.array([v.X_u, v.Y_v, v.N_r], dtype=float)


# ---------------------------------------------------------------------------- timing


class NotExposed(Exception):
    pass


def _per_vessel_us(call: Callable[[], None], n: int, repeat: int, budget: float) -> float:
    """µs per vessel-step: median over ``repeat`` timings of ``k`` calls, k chosen so a timing takes ≈ budget s."""
    call()
    t0 = time.perf_counter()
    call()
    one = max(time.perf_counter() - t0, 1e-7)
    k = max(3, int(budget / one))
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(k):
            call()
        samples.append((time.perf_counter() - t0) / k)
    return statistics.median(samples) / n * 1e6


def _make_vec(n: int, **kw):
    import gymnasium as gym

    import usv_gym  # noqa: F401

    venv = gym.make_vec("USVPathTracking-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    prepare = getattr(venv.unwrapped.sim, "prepare_kernels", None)
    if prepare is not None:  # both builds compiled now (the chooser would defer an uncached threaded one)
        prepare()
    wait = getattr(venv.unwrapped, "wait_for_compile_ahead", None)
    if wait is not None:  # the post-step kernels compiled before timing (not their numpy forms)
        wait()
    return venv


def _path_obs_kernels():
    """Row loops over the project's path search and observation (compiled here, not cached: they inline
    project code whose edits numba's cache of this file would not notice)."""
    try:
        from usv_gym.core import observe_row
        from usv_gym.dynamics import rk4_row
        from usv_gym.paths._kernel import nearest_cached, path_eval
    except ImportError as exc:
        raise NotExposed(f"row kernels not importable: {exc}") from None

    # As the sim step's serial build is compiled (no reference counting: the loop allocates nothing).
    @njit(error_model="numpy", _nrt=False)
    def plant_part(state, tau, t, dt, vp, dp, scratch, tau_env):
        for i in range(state.shape[0]):
            rk4_row(state, tau, t, dt, vp, dp, scratch, tau_env, i)

    @njit(error_model="numpy")
    def path_part(pp, state, s_ct, t, out, cache):
        for i in range(state.shape[0]):  # as a step: the reference, then the search from the last s* (cached)
            rr = path_eval(pp, i, t)
            s, d = nearest_cached(pp, cache, 0, i, state[i, 0], state[i, 1], s_ct[i], 2)
            s_ct[i] = s
            out[i] = rr[0] + s + d

    @njit(error_model="numpy")
    def obs_part(meas, ref, tau, vp, cf, obs):
        for i in range(meas.shape[0]):
            observe_row(meas, ref, tau, vp, cf, obs, i)

    return plant_part, path_part, obs_part


def profile(sizes=SIZES, repeat: int = 3, budget: float = 0.15, log=print) -> dict:
    """Measure every part at every N; returns {"rows": [(part, {N: µs or None})], "notes": {...}}."""
    m, d = paper_plant()
    rows: dict[str, dict[int, float | None]] = {}
    notes: dict[str, str] = {}

    def put(name: str, n: int, value: float | None) -> None:
        rows.setdefault(name, {})[n] = value

    try:
        parts = _path_obs_kernels()
    except NotExposed as exc:
        parts = None
        notes["plant, path + cross-track search, observation"] = str(exc)

    for n in sizes:
        _measure_n(n, put, rows, m, d, parts, repeat, budget, log)
    notes.setdefault(
        "sim step, serial",
        "the serial build, forced through the build chooser; the env uses the threaded one from 64 rows",
    )
    groups = ("floor", "plant", "  +", "path", "observation", "rest", "sim step, calm", "sim step", "env.step", "  of")
    order = sorted(rows, key=lambda k: next(j for j, g in enumerate(groups + ("",)) if k.startswith(g)))
    return {"sizes": list(sizes), "rows": [(k, rows[k]) for k in order], "notes": notes}


def _measure_n(n, put, rows, m, d, parts, repeat, budget, log) -> None:
    log(f"  profile N = {n}")
    rng = np.random.default_rng(0)
    st = np.zeros((n, 6))
    st[:, 3] = 1.0
    tau = rng.uniform(-1e4, 1e4, (n, 2))
    put(
        "floor: plain RK4, calm paper plant (serial)",
        n,
        _per_vessel_us(lambda: floor_serial(st, tau, 0.05, m, d), n, repeat, budget),
    )
    put("floor: same, threaded", n, _per_vessel_us(lambda: floor_parallel(st, tau, 0.05, m, d), n, repeat, budget))

    calm = _make_vec(n, scenario="paper-sine", disturbance="none")
    calm.reset(seed=0)
    sim = calm.unwrapped.sim
    serial_calm = _serial_step_us(calm, n, repeat, budget)
    put("sim step, calm, serial", n, serial_calm)
    plant_calm = None
    if parts is not None:
        plant_part, path_part, obs_part = parts
        tau_env, scratch = np.zeros_like(sim.tau_env), np.zeros_like(sim.scratch)
        taus = np.tile(np.asarray(sim.vessel.tau_max) * 0.1, (n, 1))

        def plant(s):
            state = s.state.copy()
            return _per_vessel_us(
                lambda: plant_part(state, taus, 1.0, s.dt, s.vp, s.dp, scratch, tau_env), n, repeat, budget
            )

        plant_calm = plant(sim)
        put("plant: the project's RK4 (rk4_row), calm", n, plant_calm)
    for name in DISTURBANCES:
        e = _make_vec(n, scenario="paper-sine", disturbance=name, sea_state=4)
        e.reset(seed=0)
        if plant_calm is not None:
            put(f"  + {name} (extra over the calm plant)", n, plant(e.unwrapped.sim) - plant_calm)
        put(f"sim step, {name}, serial", n, _serial_step_us(e, n, repeat, budget))
        e.close()
    if parts is not None:
        out = np.zeros(n)
        s_ct = sim.s_ct.copy()
        from usv_gym.paths._kernel import NPC

        cache = np.full((n, NPC), np.nan)  # the search's cache, empty
        path = _per_vessel_us(lambda: path_part(sim.pp, sim.state, s_ct, 1.0, out, cache), n, repeat, budget)
        put("path + cross-track search", n, path)
        obs = _per_vessel_us(lambda: obs_part(sim.meas, sim.ref, sim.tau, sim.vp, sim.cf, sim.obs), n, repeat, budget)
        put("observation", n, obs)
        if serial_calm is not None:
            put("rest (actuator, reward, loop) = calm sim step − parts", n, serial_calm - plant_calm - path - obs)
    calm.close()

    env = _make_vec(n, scenario="paper-sine")  # the B3 setup (paper disturbance)
    step_us, kernel_us = _env_step_split(env, n, repeat, budget)
    put("env.step, paper-sine (B3 setup)", n, step_us)
    put("  of which Simulator.step (as the env calls it)", n, kernel_us)
    put("  of which Python = env.step − Simulator.step", n, step_us - kernel_us)
    env.close()


def _serial_step_us(venv, n: int, repeat: int, budget: float) -> float | None:
    sim = venv.unwrapped.sim
    chooser = getattr(sim, "_kernel", None)
    if chooser is None or not hasattr(chooser, "fixed"):
        return None
    action = np.full((n, 2), 0.1)
    fixed = chooser.fixed
    chooser.fixed = True  # always the serial build
    try:
        return _per_vessel_us(lambda: sim.step(action), n, repeat, budget)
    finally:
        chooser.fixed = fixed


def _env_step_split(venv, n: int, repeat: int, budget: float) -> tuple[float, float]:
    """(env.step µs, of it inside Simulator.step µs) per vessel-step, the kernel timed by wrapping sim.step."""
    sim = venv.unwrapped.sim
    inner = sim.step
    spent = [0.0]

    def timed(*args):  # (action, live, out): the vector env passes its output arrays
        t0 = time.perf_counter()
        inner(*args)
        spent[0] += time.perf_counter() - t0

    venv.action_space.seed(0)
    actions = [venv.action_space.sample() for _ in range(64)]
    venv.reset(seed=0)
    sim.step = timed
    try:
        for j in range(70):  # warm-up past the chooser's first re-timing
            venv.step(actions[j % 64])
        out, ker = [], []
        k = max(3, int(budget / 1e-4 / max(1, n / 256)))
        for _ in range(repeat):
            spent[0] = 0.0
            t0 = time.perf_counter()
            for j in range(k):
                venv.step(actions[j % 64])
            out.append((time.perf_counter() - t0) / k)
            ker.append(spent[0] / k)
    finally:
        del sim.step
    return statistics.median(out) / n * 1e6, statistics.median(ker) / n * 1e6


def markdown(prof: dict, machine: dict) -> str:
    sizes = prof["sizes"]
    load = machine.get("load_average_at_start")
    end = machine.get("load_average_at_end")
    head = (
        f"µs per vessel-step (median of the repeats), {machine['cpu']}, {machine.get('cores')} cores, "
        f"commit `{(machine.get('git_commit') or '?')[:7]}`"
        + (f", 1-min load {load[0]:.1f} at start" if load else "")
        + (f", {end[0]:.1f} at end" if end else "")
    )
    lines = [head, "", "| part | " + " | ".join(f"N = {n}" for n in sizes) + " |", "|---|" + "---|" * len(sizes)]
    for name, vals in prof["rows"]:
        cells = []
        for n in sizes:
            v = vals.get(n, vals.get(str(n)))
            cells.append("n/a" if v is None else f"{v:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for k, v in prof.get("notes", {}).items():
        lines.append(f"\n* {k}: {v}")
    return "\n".join(lines)
