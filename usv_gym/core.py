"""The batched simulator behind both the single env and the native vector env.

:class:`Simulator` owns N vessels as arrays and advances all of them with one compiled call
(:func:`sim_step`: actuator → RK4 plant → reference → errors → observation → reward terms). The
single env is a Simulator with N = 1, so it is the vector env's row i by construction.

Observation (float32, 11 entries, all normalised; L = vessel length, U = design speed):

====  ========================================================  =========
idx   quantity                                                  clip
====  ========================================================  =========
0, 1  position error R(ψ)ᵀ(p − p_d) in the body frame, / L      ±10
2, 3  sin, cos of (ψ − χ_d), χ_d = atan2(ẏ_d, ẋ_d) the path course  –
4–6   u / U, v / U, r·L / U                                     ±10
7, 8  reference velocity R(ψ)ᵀ(ẋ_d, ẏ_d) / U                     ±10
9, 10 applied τ_u / τu_max, τ_r / τr_max (last step)            [-1, 1]
====  ========================================================  =========

Reward = tracking + effort + smoothness + termination, each in ``info["reward_terms"]``:
tracking = −w_t·min(e_p/L, 10); effort = −w_e·½Σ(τ/τ_max)²; smoothness = −w_s·½Σ(Δτ/τ_max)²;
termination = −w_lost on the step that terminates.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit, prange
from numba import typeof as _typeof
from numba import types as _nbtypes

from . import dynamics as _dynamics
from ._numba import called_row, inline_row, parallel_kernel, prefetch, python_body, renamed, serial_kernel
from .actuators import actuate
from .disturbances import NDP, fixed_realisation, make_disturbance
from .disturbances import _kernel as _dk
from .disturbances._kernel import (
    DP_CUR,
    DP_WAVE_ON,
    ENV_SCRATCH,
    NHOST,
    NS,
    ROT_FIELDS,
    SC_ANCHOR,
    SC_HOST,
    SC_PSI,
    SC_ROT,
    kept_sincos,
)
from .dynamics import NVP, VP_TAUMAX_R, VP_TAUMAX_U, pack_vessel, rk4_row, rk4_row_calm
from .paths import NPP, Path, make_path
from .paths._kernel import NH, NPC, PP_H, nearest_cached, nearest_global, path_eval
from .scenarios import Scenario

NOBS = 11
OBS_CLIP = 10.0
# per-env configuration vector
CF_DT, CF_LAG, CF_RATE_U, CF_RATE_R, CF_LOST, CF_WT, CF_WE, CF_WS, CF_WL, CF_L, CF_U = range(11)
NCFG = 11
# reward-term columns
RT_TRACK, RT_EFFORT, RT_SMOOTH, RT_TERM = range(4)
REWARD_TERMS = ("tracking", "effort", "smoothness", "termination")
# termination codes
CODE_OK, CODE_NONFINITE, CODE_LOST = 0, 1, 2
# Scratch row of the step kernel: the disturbances' per-step scratch, with the cross-track search's cache of
# the path at its last point (paths._kernel.nearest_cached; emptied when a row's path changes, at reset) in the
# entries it keeps for its host, beside what every step reads.
SC_PATH = SC_HOST
SIM_SCRATCH = ENV_SCRATCH
if NPC > NHOST:
    raise ImportError(f"the path search's cache ({NPC} entries) does not fit the scratch's {NHOST} host entries")
# the heads of the disturbance, path and scratch rows that :func:`_prefetch_row` requests (see there)
PREFETCH_DP = DP_CUR  # the flags and the paper sinusoid
PREFETCH_PP = PP_H + 4 + 6 * NH  # the harmonic path
PREFETCH_SC = SC_ROT + ROT_FIELDS * 3 * NS  # the step's scratch, the path's cache, the sinusoid's rotations
TERMINATION_REASONS = {CODE_NONFINITE: "non-finite state", CODE_LOST: "lost: position error beyond lost_distance"}


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _clip(x, lim):
    return min(max(x, -lim), lim)


@njit(cache=True, error_model="numpy", inline="always")
def observe_row(meas, ref, tau, vp, cf, obs, i):
    """Fill observation row i from the measurement, reference and applied τ of row i."""
    psi = meas[i, 2]
    a_u, a_r = tau[i, 0] / vp[i, VP_TAUMAX_U], tau[i, 1] / vp[i, VP_TAUMAX_R]
    observe_row_at(meas, ref, vp, cf, obs, i, math.cos(psi), math.sin(psi), a_u, a_r)


@njit(cache=True, error_model="numpy", inline="always")
def observe_row_at(meas, ref, vp, cf, obs, i, c, s, a_u, a_r):
    """:func:`observe_row` with the measured heading given as c = cos ψ, s = sin ψ and the applied τ as
    a_u = τ_u / τu_max, a_r = τ_r / τr_max (the step's reward has them already)."""
    x, y, u, v, r = meas[i, 0], meas[i, 1], meas[i, 3], meas[i, 4], meas[i, 5]
    L, U = cf[i, CF_L], cf[i, CF_U]
    ex, ey = x - ref[i, 0], y - ref[i, 1]
    vx, vy = ref[i, 2], ref[i, 3]
    obs[i, 0] = _clip((c * ex + s * ey) / L, OBS_CLIP)
    obs[i, 1] = _clip((-s * ex + c * ey) / L, OBS_CLIP)
    vd = math.sqrt(vx * vx + vy * vy)
    cchi, schi = (vx / vd, vy / vd) if vd > 0.0 else (1.0, 0.0)
    obs[i, 2] = s * cchi - c * schi  # sin(ψ − χ_d)
    obs[i, 3] = c * cchi + s * schi  # cos(ψ − χ_d)
    obs[i, 4] = _clip(u / U, OBS_CLIP)
    obs[i, 5] = _clip(v / U, OBS_CLIP)
    obs[i, 6] = _clip(r * L / U, OBS_CLIP)
    obs[i, 7] = _clip((c * vx + s * vy) / U, OBS_CLIP)
    obs[i, 8] = _clip((-s * vx + c * vy) / U, OBS_CLIP)
    obs[i, 9] = a_u
    obs[i, 10] = a_r


@njit(cache=True, error_model="numpy")
def observe(meas, ref, tau, vp, cf, obs, i):
    """Compiled entry point of :func:`observe_row` (used at reset)."""
    observe_row(meas, ref, tau, vp, cf, obs, i)


@njit(cache=True, error_model="numpy", inline="always")
def sim_row(
    state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward, epos, xte,
    code, i,
):  # fmt: skip
    """Advance row i one control step (see the module docstring for what is computed).

    The one body behind :func:`sim_step` and the gain-tuning env's fused decision kernel."""
    dt = cf[i, CF_DT]
    du = 0.0
    for ch in range(2):
        tmax = vp[i, VP_TAUMAX_U + ch]
        prev = tau[i, ch]
        new = actuate(prev, action[i, ch], tmax, dt, cf[i, CF_LAG], cf[i, CF_RATE_U + ch])
        tau[i, ch] = new
        du += ((new - prev) / tmax) ** 2
    terms[i, RT_SMOOTH] = -cf[i, CF_WS] * 0.5 * du
    finite = rk4_row(state, tau, k[i] * dt, dt, vp, dp, scratch, tau_env, i)
    k[i] += 1
    rr = path_eval(pp, i, k[i] * dt)
    for j in range(6):
        ref[i, j] = rr[j]
        meas[i, j] = state[i, j] + noise[i, j]
    ex, ey = state[i, 0] - rr[0], state[i, 1] - rr[1]
    e = math.sqrt(ex * ex + ey * ey)
    epos[i] = e
    s_new, d = nearest_cached(pp, scratch, SC_PATH, i, state[i, 0], state[i, 1], s_ct[i], 2)
    s_ct[i] = s_new
    xte[i] = d
    terms[i, RT_TRACK] = -cf[i, CF_WT] * min(e / cf[i, CF_L], 10.0)
    a_u = tau[i, 0] / vp[i, VP_TAUMAX_U]
    a_r = tau[i, 1] / vp[i, VP_TAUMAX_R]
    terms[i, RT_EFFORT] = -cf[i, CF_WE] * 0.5 * (a_u * a_u + a_r * a_r)
    c = CODE_OK
    if not finite:
        c = CODE_NONFINITE
    elif not (e <= cf[i, CF_LOST]):
        c = CODE_LOST
    code[i] = c
    terms[i, RT_TERM] = -cf[i, CF_WL] if c != CODE_OK else 0.0
    reward[i] = terms[i, RT_TRACK] + terms[i, RT_EFFORT] + terms[i, RT_SMOOTH] + terms[i, RT_TERM]
    s, c = kept_sincos(scratch, i, SC_PSI, meas[i, 2])  # the next step's first stage reuses it (no heading noise)
    observe_row_at(meas, ref, vp, cf, obs, i, c, s, a_u, a_r)


# Rows ahead of the one being stepped whose lines :func:`_prefetch_row` requests (a batch too large for the caches,
# e.g. 4096 rows ≈ 10 MB, streams every row from memory; a row's step is long enough to hide that latency for the
# next rows'). A hint only: it changes no value. Not while the row being stepped has waves: a wave step is ≈ 10×
# longer and reads most of its rows, and with the prefetch a sea-state-5 batch of 4096 rows stepped ≈ 15 % slower.
PREFETCH_AHEAD = 2


@inline_row
def _prefetch_row(state, meas, tau, action, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, i):
    """Request the lines of row i that every step reads: the 2-D rows (state, parameters, configuration, noise,
    outputs) whole, and of the disturbance, path and scratch rows their heads (flags, the paper sinusoid, the
    harmonic path, the step's scratch up to the sinusoid's kept rotations); the 1-D arrays are plain streams that
    the CPU's own prefetcher follows. Each 8-column stride touches every 64-byte line of a row at least once."""
    for a in (state, meas, noise, ref, tau, action, tau_env, terms, obs, cf):
        prefetch(a, i, 0)
        prefetch(a, i, a.shape[1] - 1)
    for c in range(0, NVP, 8):
        prefetch(vp, i, c)
    prefetch(vp, i, NVP - 1)
    for c in range(0, PREFETCH_DP, 8):
        prefetch(dp, i, c)
    for c in range(0, PREFETCH_PP, 8):
        prefetch(pp, i, c)
    for c in range(0, PREFETCH_SC, 8):
        prefetch(scratch, i, c)
    prefetch(dp, i, PREFETCH_DP - 1)
    prefetch(pp, i, PREFETCH_PP - 1)
    prefetch(scratch, i, PREFETCH_SC - 1)


def _sim_step(
    state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward, epos, xte, code
):
    """Advance every row one control step."""
    n = state.shape[0]
    for j in prange(n):
        i = np.int64(j)  # the threaded build's prange index is unsigned: one signature of each called row for both
        if i + PREFETCH_AHEAD < n and dp[i, DP_WAVE_ON] == 0.0:
            _prefetch_row(
                state, meas, tau, action, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, i + PREFETCH_AHEAD
            )
        sim_row(
            state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward, epos,
            xte, code, i,
        )  # fmt: skip


# One source, two compilations: serial for small batches (no thread start-up), threaded for large ones.
# The serial build is compiled without numba's reference counting (``_nrt=False``; the kernel allocates
# nothing): with it, every inlined helper brackets its array arguments with atomic incref/decref pairs
# that the refcount pruner cannot remove across the helpers' branches and loops, which cost ~45 % of a
# calm-water step. The threaded build does not need this: its outlined loop body sees the arrays
# without a reference count, so it never had those operations.
sim_step = serial_kernel(_sim_step)
sim_step_parallel = parallel_kernel(renamed(_sim_step, "_parallel"))
# The calm builds: the same step with the wave code pruned (usv_gym.disturbances._kernel.WAVES), so that a batch
# without waves (the default paper sine, calm and current/wind-only scenarios) never compiles it; a Simulator
# runs them until a row with waves is reset, then the full builds (each compiled on first use).
sim_row_calm = inline_row(renamed(python_body(sim_row), "_calm", rk4_row=rk4_row_calm))
sim_step_calm = serial_kernel(renamed(_sim_step, "_calm", sim_row=sim_row_calm))
sim_step_calm_parallel = parallel_kernel(renamed(_sim_step, "_calm_parallel", sim_row=sim_row_calm))
PARALLEL_MIN_ROWS = 64  # below this the serial build always wins (a threaded call costs a few µs to start)
# Seconds of serial-build calls before the simulator (and the closed loop's fused kernel) compiles a threaded
# build that numba has not cached yet (about 5–30 s the first time on a 2-core machine; it gains at most ~half of
# the serial time, so a short run never pays for it). A threaded build already in numba's cache is used from the
# first call. None: no deferral (the threaded build is compiled on the first call, as the controllers' own
# batch kernels' choosers do).
THREADED_COMPILE_AFTER_S: float | None = 5.0


def is_ready(kernel) -> bool:
    """Whether calling ``kernel`` (a numba dispatcher) will not compile: it has a compiled overload, or numba's
    on-disk cache holds a fresh one. Reads numba's cache index (internal API): if that fails, False."""
    if getattr(kernel, "overloads", None):
        return True
    try:
        return bool(kernel._cache._cache_file._load_index())
    except Exception:  # not a dispatcher, caching off, or numba's internals moved: assume it would compile
        return False


# A cold first step compiles the step kernel and, one after the other as its typing reaches them, the rows it calls
# (≈ 2.5 s of the calm build's ≈ 5 s). The envs fork a helper (:meth:`Simulator.compile_ahead`) that compiles those
# rows into numba's on-disk cache on the second core, in the opposite order, while this process resets and starts
# the kernel's own compile; the kernel then loads each row the helper has finished (numba looks in its cache before
# compiling a callee) and compiles the rest itself. Results do not change: a row is the same compiled code whichever
# process built it. False: no helper.
COMPILE_AHEAD = True
_HELPERS: list = []  # (pid, helper) of the helpers started (one at a time); a forked child inherits its parent's


def compile_rows_ahead(rows):
    """Fork a helper that compiles ``rows`` ((dispatcher, signature) pairs, in that order) into numba's on-disk
    cache, skipping those already compiled or cached; returns the helper (a daemon process: it ends with its list,
    or with this process) or None: nothing to compile, not Linux, fewer than two usable cores, a daemonic process
    (a Dask or SB3 ``SubprocVecEnv`` worker may not start children), no ``fork``, or no process to spare. Only a
    head start: whatever the helper has not cached when the caller needs it, the caller compiles itself."""
    import multiprocessing
    import warnings

    if not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2:
        return None
    if multiprocessing.current_process().daemon or "fork" not in multiprocessing.get_all_start_methods():
        return None
    rows = [(d, sig) for d, sig in rows if hasattr(d, "overloads") and not is_ready(d)]
    if not rows:
        return None  # all compiled or cached, or numba disabled (NUMBA_DISABLE_JIT=1)
    try:
        with warnings.catch_warnings():  # Python >= 3.12 warns about fork() with threads: the helper only compiles
            warnings.simplefilter("ignore", DeprecationWarning)
            helper = multiprocessing.get_context("fork").Process(target=_compile_rows, args=(rows,), daemon=True)
            helper.start()
    except (OSError, AssertionError):  # no process to spare: the caller compiles everything itself, as before
        return None
    return helper


def _compile_rows(rows) -> None:
    import signal

    try:
        # end with the parent, whatever way it ends (a parent's own SIGTERM handler is not this process's)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        parent = os.getppid()
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:
            sys.exit(0)
        for dispatcher, sig in rows:
            # by signature (a dispatcher may be listed with two); one the parent cached meanwhile is loaded, not built
            if tuple(sig) not in [tuple(s) for s in dispatcher.signatures]:
                dispatcher.compile(sig)
    except BaseException:  # the parent compiles whatever is missing itself
        sys.exit(1)


TIMED_EVERY = 8  # KernelChooser: the build in use is timed on one call in this many


class KernelChooser:
    """Calls the faster of a serial and a threaded build of one kernel, timing both as it goes.

    Threads pay off only while both cores are free. When another busy process shares the machine, a
    threaded call waits at its closing barrier for a descheduled worker thread (OpenMP spins first),
    measured at 30–60× the serial time for 256 vessels on a 2-core machine. The two builds give
    bit-identical results, so the choice changes the speed only. Below ``min_rows`` rows the serial
    build is always used. Otherwise the build in use is timed on one call in :data:`TIMED_EVERY`
    (exponential average: a build that became slower is left within that many calls) and
    the other one is re-timed once every ``interval`` calls; the interval doubles, up to 4096 calls,
    each time the other build loses again, so probing costs well under 1 % in a steady state. The first
    call of each build (which compiles it or loads it from numba's cache) is not timed.

    ``defer`` (seconds; None = never defer): when the threaded build is neither compiled nor in numba's
    cache (:func:`is_ready`), only the serial build runs until its calls have taken ``defer`` seconds in
    total; then the threaded build is compiled and timed as above. :meth:`prepare` compiles both now.
    """

    def __init__(self, serial, parallel, rows: int, min_rows: int | None = None, defer: float | None = None):
        self.kernels = (serial, parallel)
        self.fixed = rows < (PARALLEL_MIN_ROWS if min_rows is None else min_rows)
        self.cost = [math.nan, math.nan]  # seconds per call; NaN = not timed yet
        self.interval = self.countdown = 64
        self.called = [False, False]  # a build's first call compiles or loads it: not timed
        # serial seconds left before the threaded build is compiled (None: it is used from now on)
        self.pending = None if self.fixed or defer is None or is_ready(parallel) else float(defer)
        self.current = 0 if self.fixed or self.pending is not None else 1

    def prepare(self, *args) -> None:
        """Compile (or load) both builds now with one call each on ``args`` (which they advance)."""
        for j in (0,) if self.fixed else (0, 1):
            self.kernels[j](*args)
            self.called[j] = True
        if not self.fixed:
            self.pending = None

    def __call__(self, *args) -> None:
        if self.fixed:
            self.kernels[0](*args)
            return
        if self.pending is not None:  # serial only, until it has run long enough to pay for a compile
            t0 = time.perf_counter()
            self.kernels[0](*args)
            if self.called[0]:
                dt = time.perf_counter() - t0
                self.pending -= dt
                self.cost[0] = dt if math.isnan(self.cost[0]) else self.cost[0] + 0.25 * (dt - self.cost[0])
            self.called[0] = True
            if self.pending <= 0.0:
                self.pending, self.current = None, 1
            return
        c = self.countdown = self.countdown - 1
        if c > 0 and c % TIMED_EVERY:  # the build in use, untimed (a timing costs ≈ 0.4 µs of Python)
            j = self.current
            self.kernels[j](*args)
            self.called[j] = True
            return
        probing = c <= 0
        j = 1 - self.current if probing else self.current
        if not self.called[j]:  # compiles or loads: not a timing
            self.kernels[j](*args)
            self.called[j] = True
            return
        t0 = time.perf_counter()
        self.kernels[j](*args)
        dt = time.perf_counter() - t0
        other = self.cost[1 - j]
        if probing or math.isnan(self.cost[j]):
            self.cost[j] = dt
        else:
            self.cost[j] += 0.25 * (dt - self.cost[j])
        if probing:
            won = self.cost[j] < other
            self.interval = 64 if won else min(2 * self.interval, 4096)
            self.countdown = self.interval
            if won:
                self.current = j
        elif self.cost[j] > other:  # the build in use became slower than the other's last timing
            self.current = 1 - j


@runtime_checkable
class SimulatorLike(Protocol):
    """What :class:`~usv_gym.env.USVPathTrackingEnv` and :class:`~usv_gym.vector_env.USVPathTrackingVectorEnv`
    need from their simulator: N rows, reset one at a time from a generator, stepped together.

    Implemented by :class:`Simulator` (the path-tracking plant) and by
    :class:`agents.gain_tuning.GainTuningCore` (the plant with a controller in the loop, one step = one decision).
    The env owns episodes, seeding and autoreset; the simulator owns the arrays. After :meth:`step` the env reads
    ``obs`` (n, nobs), ``reward`` (n,), ``code`` (n,: 0 running, else a key of ``TERMINATION_REASONS``) and
    ``terms`` (n, n_terms).
    """

    n: int  # rows
    n_steps: int  # env steps in an episode (the horizon)
    dt: float  # [s] control period of the plant
    obs: np.ndarray
    reward: np.ndarray
    code: np.ndarray
    terms: np.ndarray
    # True: before each step the env draws the step's sensor noise, ``draw_noise(i, rng)`` for each live row with
    # that row's generator. False: the simulator needs none from the env (no sensor noise, or it draws its own
    # from the generators given to ``reset_row``).
    env_draws_noise: bool

    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None: ...

    def draw_noise(self, i: int, rng: np.random.Generator) -> None: ...

    def step(self, action: np.ndarray, live: np.ndarray | None = None) -> None:
        """Advance every row with actions (n, k) in [-1, 1]; ``live`` (bool (n,), None = all) marks the rows whose
        generators may be consumed (a row the vector env resets right after this call must not draw first)."""
        ...


_FEW_ROWS = 4  # up to this many rows a reset writes them one by one


class _ResetPlan:
    """What :meth:`Simulator.reset_rows` reuses across resets of one simulator (all of it fixed by the scenario):
    ``levels`` {sea-state level: (disturbance, its realisation if it draws nothing else None)}, ``level`` the
    scenario's fixed level (None: drawn), ``dp`` that level's fixed realisation, ``pp`` the path's packed vector if
    it draws nothing, ``x0`` the scaled preset start, ``starts`` the fixed path's start values by x0's bytes, and
    ``draws``: whether a reset draws anything from the rows' generators besides a random X0."""

    def __init__(self, sc: Scenario, path: Path, levels: dict, pp, x0, noise: bool):
        self.scenario, self.path = sc, path  # what it was built for
        self.levels, self.pp, self.x0 = levels, pp, x0
        self.mismatch = float(sc.model_mismatch)
        self.level = sc.sea_state
        self.dp = None if self.level is None else levels[self.level][1]
        self.starts: dict = {}
        self.draws = self.mismatch > 0 or pp is None or self.level is None or self.dp is None or noise


class Simulator:
    """N vessels of one scenario, advanced together. Rows are reset individually (each with its own generator).

    A :class:`SimulatorLike`; the closed loop (:mod:`usv_gym.closed_loop`) also steps row ranges of its arrays."""

    def __init__(self, scenario: Scenario, n: int):
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {n!r}")
        self.scenario = sc = scenario
        self.n = n = int(n)
        self.vessel = sc.vessel_params
        self.path = make_path(sc.path, self.vessel, sc.scaling)
        self.dt = float(sc.dt)
        self.n_steps = sc.n_steps
        self.state = np.zeros((n, 6))
        self.meas = np.zeros((n, 6))
        self.tau = np.zeros((n, 2))
        self.k = np.zeros(n, dtype=np.int64)
        self.s_ct = np.zeros(n)
        self.vp = np.tile(pack_vessel(self.vessel), (n, 1))
        self.dp = np.zeros((n, NDP))
        self.pp = np.zeros((n, NPP))
        self.noise = np.zeros((n, 6))
        self.scratch = np.zeros((n, SIM_SCRATCH))
        self.scratch[:, SC_PATH] = np.nan  # no path searched yet
        self.obs = np.zeros((n, NOBS))
        self.ref = np.zeros((n, 6))
        self.tau_env = np.zeros((n, 3))
        self.terms = np.zeros((n, 4))
        self.reward = np.zeros(n)
        self.epos = np.zeros(n)
        self.xte = np.zeros(n)
        self.code = np.zeros(n, dtype=np.int8)
        self.sea_state = np.zeros(n, dtype=np.int64)
        self.plant: list = [self.vessel] * n
        L, U = self.vessel.length, self.vessel.u_design
        rate = sc.actuator_rate or (0.0, 0.0)
        cf = np.zeros(NCFG)
        cf[[CF_DT, CF_LAG, CF_RATE_U, CF_RATE_R, CF_LOST, CF_WT, CF_WE, CF_WS, CF_WL, CF_L, CF_U]] = (
            sc.dt,
            sc.actuator_lag,
            rate[0],
            rate[1],
            sc.lost_distance * L,
            sc.reward_tracking,
            sc.reward_effort,
            sc.reward_smoothness,
            sc.reward_lost,
            L,
            U,
        )
        self.cf = np.tile(cf, (n, 1))
        self._noise_std = None if sc.sensor_noise is None else np.asarray(sc.sensor_noise, dtype=float)
        self.env_draws_noise = self._noise_std is not None  # SimulatorLike: the env draws step noise for it
        self._paper_amp = sc.scaled_paper_amplitudes()
        self._time_scale = sc.scales[2]
        # whether the full builds run: from the start if a reset of this scenario can draw waves (a calm first episode
        # would otherwise compile both) or if they are compiled or cached already (then the calm ones need no
        # compile); else the calm builds until a row with waves is reset (never back)
        self.waves = self._may_draw_waves() or is_ready(sim_step)
        builds = (sim_step, sim_step_parallel) if self.waves else (sim_step_calm, sim_step_calm_parallel)
        self._kernel = KernelChooser(*builds, n, defer=THREADED_COMPILE_AFTER_S)

    # ------------------------------------------------------------------ reset
    _plan: _ResetPlan | None = None  # what resets reuse (:meth:`_reset_plan`), made on first use

    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Draw row i's episode from ``rng`` (plant mismatch, path, sea state, disturbance, X0, noise): the options
        checked (before the row changes), then :meth:`reset_rows` of that row."""
        options = options or {}
        unknown = set(options) - {"initial_state"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['initial_state']")
        x0 = None
        if "initial_state" in options:
            x0 = np.asarray(options["initial_state"], dtype=np.float64)
            if x0.shape != (6,) or not np.all(np.isfinite(x0)):
                raise ValueError(
                    f"options['initial_state'] must be 6 finite numbers (x, y, psi, u, v, r), "
                    f"got {options['initial_state']!r}"
                )
        self.reset_rows((i,), (rng,), x0)

    def reset_rows(self, rows, rngs, initial_state: np.ndarray | None = None) -> None:
        """Reset ``rows`` (distinct row indices; a ``range`` of all rows is the fast whole batch), row ``rows[j]``
        drawing its episode from ``rngs[j]``: each generator is consumed exactly as :meth:`reset_row` of that row
        consumes it (plant mismatch, path, sea state, disturbance, random X0, sensor noise, in that order), so the
        rows come out byte for byte as one :meth:`reset_row` each. ``initial_state``: None (the scenario's start),
        a float64 (6,) for every row or (len(rows), 6), finite (the caller checks it).

        What draws nothing (the paper's paths and disturbance, a preset start, the zeroed step state) is written for
        all rows at once, and the start's reference, path search and observation, where the rows share their inputs,
        are computed once by the same functions and copied. A preset start beyond ``lost_distance`` on a path that
        draws nothing raises before any row changes; on a drawn path, at the row (the rows before it are reset)."""
        full = isinstance(rows, range) and rows == range(self.n)
        rows = list(rows) if full else [int(i) for i in rows]
        k = len(rows)
        if k == 0:
            return
        plan = self._plan
        if plan is None or plan.path is not self.path or plan.scenario is not self.scenario:
            plan = self._reset_plan()  # first use, or a path or scenario set since
        # selectors: the whole batch as a slice, a few rows one by one (numpy's fancy indexing costs ~1 µs a call)
        idx = slice(None) if full else rows[0] if k == 1 else np.array(rows, dtype=np.intp)
        sels = (idx,) if full or k > _FEW_ROWS else rows
        per_x0 = common_x0 = None  # a start per row (options), one for all (options or the preset); None: random
        if initial_state is None:
            common_x0 = plan.x0
        elif initial_state.ndim == 2:
            if initial_state.shape != (k, 6):
                raise ValueError(
                    f"initial_state must be (6,) or ({k}, 6) (one per row reset), got {initial_state.shape}"
                )
            per_x0 = initial_state
        else:
            common_x0 = initial_state
        preset = initial_state is None and plan.x0 is not None
        # 1. a start shared by every row on the path that draws nothing: its reference and search (checked now)
        start = None
        if plan.pp is not None and common_x0 is not None:
            start = self._shared_start(plan, common_x0, preset)
        # 2. the path (drawn ones in the loop) and the search's cache, stale with a new path
        scratch = self.scratch
        for s in sels:
            if plan.pp is not None:
                self.pp[s] = plan.pp
            scratch[s, SC_PATH] = np.nan
            anchor = scratch[s, SC_ANCHOR]  # a new episode's phases start from libm (the direct mode, < 0, stays)
            if isinstance(s, int):
                if anchor > 0.0:
                    scratch[s, SC_ANCHOR] = 0.0
            elif (anchor > 0.0).any():
                scratch[s, SC_ANCHOR] = np.where(anchor > 0.0, 0.0, anchor)
        # 3. what each row draws, from its own generator, in its order
        if plan.draws or common_x0 is None and per_x0 is None:
            for j, i in enumerate(rows):
                self._draw_row(plan, i, rngs[j], common_x0 if per_x0 is None else per_x0[j], preset)
        # 4. the rest, for all rows at once
        for s in sels:
            if plan.mismatch == 0.0:
                if isinstance(s, int):
                    self.plant[s] = self.vessel
                else:
                    for i in rows:
                        self.plant[i] = self.vessel
            if plan.level is not None:
                self.sea_state[s] = plan.level
                if plan.dp is not None:
                    self.dp[s] = plan.dp
            if not self.waves and (self.dp[s, DP_WAVE_ON] != 0.0).any():  # the calm builds would leave waves out
                self.waves = True
                self._kernel = KernelChooser(sim_step, sim_step_parallel, self.n, defer=THREADED_COMPILE_AFTER_S)
            if common_x0 is not None:
                self.state[s] = common_x0
            self.tau[s] = 0.0
            self.k[s] = 0
            self.code[s] = 0
            self.terms[s] = 0.0
            self.reward[s] = 0.0
            self.tau_env[s] = 0.0
            if start is not None:
                self.ref[s], self.epos[s], self.s_ct[s], self.xte[s] = start
        if per_x0 is not None:
            self.state[idx] = per_x0
            if plan.pp is not None:  # the fixed path from each row's own start (a drawn path's: in the loop)
                for j, i in enumerate(rows):
                    self._start_row(i, per_x0[j], False)
        # 5. the first measurement and observation: once, copied, where the rows' inputs are the same bytes
        r0 = rows[0]
        if start is not None and (k == 1 or self._rows_alike(idx, r0)):
            self.meas[r0] = common_x0 + self.noise[r0]
            observe(self.meas, self.ref, self.tau, self.vp, self.cf, self.obs, r0)
            if k > 1:
                self.meas[idx] = self.meas[r0].copy()
                self.obs[idx] = self.obs[r0].copy()
            return
        self.meas[idx] = self.state[idx] + self.noise[idx]
        meas, ref, tau, vp, cf, obs = self.meas, self.ref, self.tau, self.vp, self.cf, self.obs
        for i in rows:
            observe(meas, ref, tau, vp, cf, obs, i)

    def _reset_plan(self) -> _ResetPlan:
        """What a reset of this simulator reuses, built once: per sea-state level the disturbance and, where it draws
        nothing, its realisation; the path's packed vector where it draws nothing; the scaled preset start."""
        sc, vessel = self.scenario, self.vessel
        lo, hi = (sc.sea_state, sc.sea_state) if sc.sea_state is not None else sc.sea_state_range
        levels = {}
        for level in range(lo, hi + 1):
            dist = make_disturbance(
                sc.disturbance, vessel, sea_state=level, paper_amplitudes=self._paper_amp, time_scale=self._time_scale
            )
            levels[level] = (dist, fixed_realisation(dist, vessel))
        path = self.path
        pp = path.sample(None, vessel) if type(path).sample is Path.sample else None  # Path.sample: _pack, no draw
        x0 = None if sc.initial_state is None else np.array(sc.scaled_initial_state())
        self._plan = plan = _ResetPlan(sc, path, levels, pp, x0, self._noise_std is not None)
        return plan

    def _draw_row(self, plan: _ResetPlan, i: int, rng: np.random.Generator, x0, preset: bool) -> None:
        """What row i draws from ``rng``, in the order of a reset (X0 given: ``x0``; None: drawn)."""
        sc, vessel = self.scenario, self.vessel
        m = plan.mismatch
        if m > 0:
            plant = vessel.perturbed(1.0 + rng.uniform(-m, m), 1.0 + rng.uniform(-m, m))
            self.vp[i] = pack_vessel(plant)
            self.plant[i] = plant
        if plan.pp is None:
            self.pp[i] = self.path.sample(rng, vessel)
        if plan.level is None:
            level = int(rng.integers(sc.sea_state_range[0], sc.sea_state_range[1] + 1))
            self.sea_state[i] = level
            dist, dp = plan.levels[level]
            self.dp[i] = dp if dp is not None else dist.sample(rng, vessel)
        elif plan.dp is None:
            self.dp[i] = plan.levels[plan.level][0].sample(rng, vessel)
        if x0 is None:
            x0 = self._random_initial_state(i, rng)
            self.state[i] = x0
            self._start_row(i, x0, False)
        elif plan.pp is None:
            self._start_row(i, x0, preset)
        self.draw_noise(i, rng)

    def _start_values(self, pp: np.ndarray, i: int, x0) -> tuple:
        """(reference at t = 0, position error, the search's curve parameter and cross-track error) of a start x0 on
        path row i of ``pp``: the nearest point searched over the time the vessel needs to reach the path."""
        vessel = self.vessel
        rr = path_eval(pp, i, 0.0)
        e = math.hypot(x0[0] - rr[0], x0[1] - rr[1])
        ref_speed = max(math.hypot(rr[2], rr[3]), 1e-3 * vessel.u_design)
        window = 3.0 * (e + vessel.length) / ref_speed + self.dt
        s_ct, xte = nearest_global(pp, i, x0[0], x0[1], 0.0, window, 400)
        return rr, e, s_ct, xte

    def _check_start(self, e: float) -> None:
        """A preset start with position error e [m] beyond ``lost_distance`` would end on its first step: say why."""
        sc, vessel = self.scenario, self.vessel
        lost_m = sc.lost_distance * vessel.length
        if not e < lost_m:
            raise ValueError(
                f"initial position error {e:.4g} m is beyond lost_distance = {sc.lost_distance:g} L "
                f"({lost_m:.4g} m on {vessel.name}): start closer to the path (initial_state) or raise "
                f"lost_distance; with reference_vessel={sc.reference_vessel!r} the preset's start and path are "
                f"taken as written for that vessel"
            )

    def _start_row(self, i: int, x0, preset: bool) -> None:
        """Row i's reference, position error and search from its start x0 on its own path row."""
        rr, e, s_ct, xte = self._start_values(self.pp, i, x0)
        if preset:
            self._check_start(e)
        self.ref[i] = rr
        self.epos[i] = e
        self.s_ct[i], self.xte[i] = s_ct, xte

    def _shared_start(self, plan: _ResetPlan, x0: np.ndarray, preset: bool) -> tuple:
        """:meth:`_start_values` of x0 on the plan's fixed path, computed once per start (kept by x0's bytes)."""
        key = x0.tobytes()
        hit = plan.starts.get(key)
        if hit is None:
            hit = self._start_values(plan.pp[None, :], 0, x0)
            if len(plan.starts) >= 64:  # options' starts: a bounded memory
                plan.starts.clear()
            plan.starts[key] = hit
        if preset:
            self._check_start(hit[1])
        return hit

    def _rows_alike(self, idx, r0: int) -> bool:
        """Whether the rows ``idx`` have row r0's bytes in everything the first observation reads besides the start
        and its reference (sensor noise, vessel parameters, configuration)."""
        for a in (self.noise, self.vp, self.cf):
            rows = a[idx].view(np.uint64)
            if not (rows == a[r0].view(np.uint64)).all():
                return False
        return True

    def _may_draw_waves(self) -> bool:
        """Whether the scenario's disturbance has waves at any of its sea states (the flag depends on the level
        only: a draw from a throwaway generator tells)."""
        plan = self._reset_plan()
        for dist, dp in plan.levels.values():
            if (dp if dp is not None else dist.sample(np.random.default_rng(0), self.vessel))[DP_WAVE_ON] != 0.0:
                return True
        return False

    def _random_initial_state(self, i: int, rng: np.random.Generator) -> np.ndarray:
        sc, vessel = self.scenario, self.vessel
        rr = path_eval(self.pp, i, 0.0)
        course = math.atan2(rr[3], rr[2])
        dist = vessel.length * rng.uniform(*sc.initial_offset)
        bearing = rng.uniform(-math.pi, math.pi)
        psi = course + rng.uniform(-sc.initial_heading_error, sc.initial_heading_error)
        u = math.hypot(rr[2], rr[3]) * rng.uniform(*sc.initial_speed)
        return np.array([rr[0] + dist * math.cos(bearing), rr[1] + dist * math.sin(bearing), psi, u, 0.0, 0.0])

    @property
    def noise_std(self) -> np.ndarray | None:
        """Standard deviations (6,) of the sensor noise on (x, y, ψ, u, v, r), or None without noise."""
        return self._noise_std

    def draw_noise(self, i: int, rng: np.random.Generator) -> None:
        """Row i's sensor noise for the next step, one ``standard_normal(6)`` draw from ``rng`` (none without noise)."""
        if self._noise_std is not None:
            self.noise[i] = self._noise_std * rng.standard_normal(6)

    # ------------------------------------------------------------------ step
    def ahead_rows(self) -> list[tuple]:
        """(dispatcher, signature) of what a cold first reset and step of this batch compile besides the reset's search
        and path (compiled before a helper could have them) and the step kernel itself, typed as they are called, in
        the order :meth:`compile_ahead`'s helper compiles them: the reset's observation (compiled last at reset), then
        the step's called rows, the largest first and the first the kernel's typing reaches (``actuate``) last, so
        that the helper and the kernel's own compile meet at a small row."""
        a2 = _typeof(self.state)  # every 2-D argument: C-contiguous float64
        i64, f64 = _nbtypes.int64, _nbtypes.float64
        dk = _dk
        rows = [
            (observe, (a2,) * 6 + (i64,)),
            (dk.prepare_step if self.waves else dk.prepare_step_calm, (a2, a2, a2, i64) + (f64,) * 5),
        ]
        if self.waves:
            rows.append((dk._wave_forces_at, (a2, a2, a2, i64, f64, i64) + (f64,) * 7))
        rows += [
            (nearest_cached, (a2, a2, _nbtypes.literal(SC_PATH), i64, f64, f64, f64, _nbtypes.literal(2))),
            (_dynamics._diagonal_linear, (a2, i64)),
            (_dynamics._damping_force, (a2, i64, f64, f64, f64)),
            (_dynamics._coriolis_force, (a2, i64, f64, f64, f64)),
            (dk._rotate, (f64,) * 4),
            (dk.sincos_small, (f64,)),
            (actuate, (f64,) * 6),
        ]
        return rows

    def compile_ahead(self, after: list[tuple] = ()):
        """Start a helper that compiles :meth:`ahead_rows` on the second core (:func:`compile_rows_ahead`) when the
        serial step kernel this batch runs first would compile (neither compiled nor cached), then ``after`` (more
        (dispatcher, signature) pairs, e.g. the vector env's post-step kernels: :func:`usv_gym._post.ahead_rows`;
        those not ready), if :data:`COMPILE_AHEAD` is on; returns it, or None. The envs call it when they are made."""
        if not COMPILE_AHEAD:
            return None
        try:
            rows = ([] if is_ready(self._kernel.kernels[0]) else self.ahead_rows()) + list(after)
            # one at a time (another env's helper compiles the same rows); a helper inherited from the process this
            # one was forked from is not this process's child (multiprocessing refuses to ask it)
            _HELPERS[:] = [(pid, h) for pid, h in _HELPERS if pid == os.getpid() and h.is_alive()]
            if _HELPERS or not rows:
                return None
            helper = compile_rows_ahead(rows)
        except Exception:  # only a head start
            return None
        if helper is not None:
            _HELPERS.append((os.getpid(), helper))
        return helper

    def prepare_kernels(self) -> None:
        """Compile (or load from numba's cache) every build of the step kernel this batch may use, now, on
        copies of the arrays: the simulator's state is unchanged (benchmarks call it before timing)."""
        self._kernel.prepare(*(a.copy() for a in self._arrays(np.zeros((self.n, 2)))))

    def _arrays(self, action: np.ndarray) -> tuple:
        """The step kernel's arguments, in its order."""
        return (
            self.state,
            self.meas,
            self.tau,
            action,
            self.k,
            self.s_ct,
            self.vp,
            self.dp,
            self.pp,
            self.cf,
            self.noise,
            self.scratch,
            self.obs,
            self.ref,
            self.tau_env,
            self.terms,
            self.reward,
            self.epos,
            self.xte,
            self.code,
        )

    # Step outputs that the kernel writes whole, on every row, and never reads (each step computes them afresh from the
    # state, τ, the path and the noise): they may be new arrays on every step (:meth:`step`'s ``out``). So code that
    # keeps one of these attributes (or a view of it) across steps of a vector env holds last step's array: read them
    # through the simulator at each use. Between steps they are the arrays the vector env's last step returned.
    OUTPUTS = ("meas", "ref", "tau_env", "reward", "epos", "xte")

    def step(self, action: np.ndarray, live: np.ndarray | None = None, out: tuple | None = None) -> None:
        """Advance all rows with normalised actions (N, 2); results are left in the arrays. (``live`` is not
        used: the step noise is drawn by the env, :attr:`env_draws_noise`.) ``out``: arrays for :attr:`OUTPUTS`,
        in that order, C-contiguous, of the simulator's shapes and dtypes, which become the simulator's before the
        kernel writes them (the vector env hands them to its caller: the step copies none of them; its previous
        arrays are no longer written)."""
        if out is not None:
            self.meas, self.ref, self.tau_env, self.reward, self.epos, self.xte = out
        self._kernel(*self._arrays(action))

    @property
    def t(self) -> np.ndarray:
        return self.k * self.dt
