"""The closed loop, written once: per decision an optional hook, then ``substeps`` control steps of
controller → actuator and plant (:func:`usv_gym.core.sim_row`) → applied τ back to the controller.

Two forms of the same order, kept bit-identical by ``tests/test_closed_loop.py``:

* **fused** — a compiled controller (a :class:`controllers.Controller` with a row law ``_row``, its Python
  ``__call__``/``applied`` those of the class that binds the law) runs with the plant in one compiled call per
  decision (:func:`fused_kernels`): per row and step the controller's row law, then ``sim_row`` with the action
  τ/τ_max, then the applied τ to the observer (``_applied_row``);
* **Python** — any :class:`~controllers.base.ControllerProtocol` (user code, a torch policy): per step
  ``τ = ctrl(measurement, reference, dt)`` → ``plant.step(τ/τ_max)`` → ``ctrl.applied(applied τ)``
  (:func:`python_steps`), over rows of a :class:`~usv_gym.core.Simulator` or through a Gymnasium env
  (:class:`EnvPlant`, what :func:`usv_gym.rollout` uses).

:class:`ClosedLoop` runs one controller on a range of a simulator's rows and picks the form;
:class:`DecisionController` is a compiled controller whose parameters a hook sets every decision period (the
deployed RL-SMC): fused, the hook runs between decisions; called per step, it runs the same order in Python.

Per-step records (:class:`Record`) are what evaluation and rollout keep: position and cross-track error and
applied τ of every row, state, reference, τ_env and controller signals of the first row; a record not wanted
is an array of length 0. Sensor noise: the rows' generators are consumed exactly as the env consumes them
(one ``standard_normal(6)`` per row and step, drawn here ahead of each fused call).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import prange

from . import core
from ._numba import called_row, inline_row, parallel_kernel, python_body, renamed, serial_kernel
from .core import KernelChooser, sim_row, sim_step, sim_step_parallel
from .env import check_action

__all__ = [
    "ACC_CHAT",
    "ACC_E",
    "ACC_EFF",
    "ACC_PREC",
    "ACC_SAT_R",
    "ACC_SAT_U",
    "ClosedLoop",
    "DecisionController",
    "EnvPlant",
    "Record",
    "ahead_rows",
    "compile_ahead",
    "compiled_law",
    "fused_kernels",
    "fused_kernels_for",
    "python_steps",
    "shared_laws",
]

# per-call sums of each row, over the steps before it first ends (``ClosedLoop.acc`` columns): Σ e_p [m],
# Σ log(1 + e_p/(1e-3 L)), Σ |Δτ|/τ_max, Σ (τ/τ_max)², and the steps each command saturated (all steps)
ACC_E, ACC_PREC, ACC_CHAT, ACC_EFF, ACC_SAT_U, ACC_SAT_R = range(6)
NACC = 6
SAT_TOL = 1e-9  # a command counts as saturated when |τ| >= τ_max (1 − SAT_TOL)
# One fused call of one row is ~20–60 µs for 20 control steps: threads pay off from a handful of rows.
FUSED_PARALLEL_MIN_ROWS = 4


# ---------------------------------------------------------------------------------------------- fused form
# the rows of an empty slot of the switches below (a class without an observer or a path preview)
@inline_row
def _skip_applied(ob, tau, i):
    pass


@inline_row
def _skip_preview(pp, k, dt, p, cs, i):
    pass


@inline_row
def _skip_ctrl(meas, ref, dt, p, cs, ob, out, sig, i):
    pass


# One fused kernel may serve several controller classes (an evaluation's controllers share one, so the plant's row
# is compiled into one kernel, not once per controller: ≈ 1.5 s of a cold `evaluate.py` per kernel saved). The
# switches below pick the class's rows by ``law``, its index in the kernel's tuple of classes; slots beyond the
# tuple are bound to the ``_skip_*`` rows.
MAX_SHARED_LAWS = 6


def _ctrl_switch(law, meas, ref, dt, p, cs, ob, out, sig, i):
    if law == 0:
        _ctrl_0(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821  (bound in fused_kernels_for, as the others)
    elif law == 1:
        _ctrl_1(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821
    elif law == 2:
        _ctrl_2(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821
    elif law == 3:
        _ctrl_3(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821
    elif law == 4:
        _ctrl_4(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821
    else:
        _ctrl_5(meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821


def _applied_switch(law, ob, tau, i):
    if law == 0:
        _applied_0(ob, tau, i)  # noqa: F821
    elif law == 1:
        _applied_1(ob, tau, i)  # noqa: F821
    elif law == 2:
        _applied_2(ob, tau, i)  # noqa: F821
    elif law == 3:
        _applied_3(ob, tau, i)  # noqa: F821
    elif law == 4:
        _applied_4(ob, tau, i)  # noqa: F821
    else:
        _applied_5(ob, tau, i)  # noqa: F821


def _preview_switch(law, pp, k, dt, p, cs, i):
    if law == 0:
        _preview_0(pp, k, dt, p, cs, i)  # noqa: F821
    elif law == 1:
        _preview_1(pp, k, dt, p, cs, i)  # noqa: F821
    elif law == 2:
        _preview_2(pp, k, dt, p, cs, i)  # noqa: F821
    elif law == 3:
        _preview_3(pp, k, dt, p, cs, i)  # noqa: F821
    elif law == 4:
        _preview_4(pp, k, dt, p, cs, i)  # noqa: F821
    else:
        _preview_5(pp, k, dt, p, cs, i)  # noqa: F821


def _fused(
    law, substeps, dt, residual_on, residual, scale, length, noise_seq, p, cs, ob, out, sig,
    state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward, epos, xte,
    code, acc, code_out, end_out, r_epos, r_xte, r_tau, r_state, r_ref, r_tau_env, r_sig,
):  # fmt: skip
    """``substeps`` control steps of every row: controller → [residual] → plant → applied τ, fused.

    Template: ``_ctrl_row``, ``_sim_row``, ``_applied_row`` and ``_preview_row`` are bound by
    :func:`fused_kernels_for`; ``law`` picks the controller class among the kernel's (0 for a kernel of one). Per
    control step and row this is exactly the controller's own kernel, then :func:`usv_gym.core.sim_row` (the one body of
    ``Simulator.step``) with action τ/τ_max, then the applied τ back to the observer. ``noise_seq`` (n, substeps,
    6) holds each step's sensor noise (0 steps: none). Outputs: ``acc`` (n, NACC) the sums ``ACC_*``, ``code_out``
    the code the row first ended with (0 = still running) and ``end_out`` the step (1-based) it ended on (0); the
    records ``r_*`` (length 0 = not wanted) take step s after it (``r_sig``: the signals computed at its start),
    ``r_epos``/``r_xte`` (substeps, n), ``r_tau`` (substeps, n, 2), first row only ``r_state``/``r_ref`` (substeps,
    6), ``r_tau_env`` (substeps, 3), ``r_sig`` (substeps, nsig). ``scale`` = (τu_max, τr_max, the chattering sum's
    divisors for surge and yaw: τ_max / channel weight).
    """
    tmu, tmr = scale[0], scale[1]
    cdu, cdr = scale[2], scale[3]
    sat_u_lim, sat_r_lim = tmu * (1.0 - SAT_TOL), tmr * (1.0 - SAT_TOL)
    noisy = noise_seq.shape[1] > 0
    rec_err = r_epos.shape[0] > 0
    rec_tau = r_tau.shape[0] > 0
    rec_first = r_state.shape[0] > 0
    for j0 in prange(state.shape[0]):
        i = np.int64(j0)  # the threaded build's prange index is unsigned: the called rows then compile once, not twice
        alive = True
        ended = 0
        end_step = 0
        e_sum = 0.0
        prec = 0.0
        chat = 0.0
        eff = 0.0
        sat_u = 0.0
        sat_r = 0.0
        first = rec_first and i == 0
        for s in range(substeps):
            _preview_row(law, pp, k, dt, p, cs, i)  # noqa: F821  (bound per controller: its look at the path ahead)
            _ctrl_row(law, meas, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821  (bound per controller)
            if first:
                for j in range(sig.shape[1]):
                    r_sig[s, j] = sig[0, j]
            tu, tr = out[i, 0], out[i, 1]
            if residual_on:
                tu = min(max(tu + residual[i, 0], -tmu), tmu)
                tr = min(max(tr + residual[i, 1], -tmr), tmr)
            if abs(tu) >= sat_u_lim:
                sat_u += 1.0
            if abs(tr) >= sat_r_lim:
                sat_r += 1.0
            prev_u, prev_r = tau[i, 0], tau[i, 1]
            if noisy:
                for j in range(6):
                    noise[i, j] = noise_seq[i, s, j]
            action[i, 0], action[i, 1] = tu / tmu, tr / tmr
            _sim_row(  # noqa: F821  (bound in fused_kernels)
                state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward,
                epos, xte, code, i,
            )  # fmt: skip
            _applied_row(law, ob, tau, i)  # noqa: F821  (bound per controller)
            if rec_err:
                r_epos[s, i] = epos[i]
                r_xte[s, i] = xte[i]
            if rec_tau:
                r_tau[s, i, 0], r_tau[s, i, 1] = tau[i, 0], tau[i, 1]
            if first:
                for j in range(6):
                    r_state[s, j] = state[0, j]
                    r_ref[s, j] = ref[0, j]
                for j in range(3):
                    r_tau_env[s, j] = tau_env[0, j]
            if alive:
                e = epos[i]
                e_sum += e
                prec += math.log1p(e / (1e-3 * length))
                chat += abs(tau[i, 0] - prev_u) / cdu + abs(tau[i, 1] - prev_r) / cdr
                a_u, a_r = tau[i, 0] / tmu, tau[i, 1] / tmr
                eff += a_u * a_u + a_r * a_r
                if code[i] != 0:
                    ended = code[i]
                    end_step = s + 1
                    alive = False
        acc[i, ACC_E], acc[i, ACC_PREC], acc[i, ACC_CHAT], acc[i, ACC_EFF] = e_sum, prec, chat, eff
        acc[i, ACC_SAT_U], acc[i, ACC_SAT_R] = sat_u, sat_r
        code_out[i] = ended
        end_out[i] = end_step


_FUSED_KERNELS: dict[tuple, tuple] = {}


def _called(fn, suffix: str):
    """A separately compiled (called, not inlined) build of an inlinable row function."""
    return called_row(renamed(python_body(fn), suffix))


_SIM_ROW_CALLED = _called(sim_row, "_called")


def fused_kernels(ctrl_cls) -> tuple:
    """(serial, threaded) builds of the fused loop for one compiled controller class (``law`` 0):
    :func:`fused_kernels_for` of ``(ctrl_cls,)``."""
    return fused_kernels_for((ctrl_cls,))


def fused_kernels_for(laws: tuple) -> tuple:
    """(serial, threaded) builds of the fused loop for the compiled controller classes ``laws`` (at most
    :data:`MAX_SHARED_LAWS`; a call passes its class's index as ``law``), compiled once per process (and cached on
    disk by numba under a name made of the classes').

    The plant and control-law rows are bound as separately compiled functions rather than inlined at numba's IR
    level: inlined, the fused body is so large that compiling it took about a minute (serial) to several
    (threaded); called, each piece is compiled once and LLVM still inlines where it pays. No reference counting
    in the called rows (they allocate nothing). One kernel for several classes links the plant's row once (an
    evaluation's controllers: one compile instead of one per controller); its calls pick the class by a branch
    per control step, and give bitwise the results of the class's own kernel."""
    laws = tuple(laws)
    if not 1 <= len(laws) <= MAX_SHARED_LAWS or len(set(laws)) != len(laws):
        raise ValueError(f"laws must be 1 to {MAX_SHARED_LAWS} distinct controller classes, got {laws!r}")
    if laws not in _FUSED_KERNELS:
        slots: dict = {}
        for j in range(MAX_SHARED_LAWS):
            cls = laws[j] if j < len(laws) else None
            slots[f"_ctrl_{j}"] = _called_row_of(cls) if cls is not None else _skip_ctrl
            slots[f"_applied_{j}"] = (cls._applied_row if cls is not None else None) or _skip_applied
            slots[f"_preview_{j}"] = (getattr(cls, "_preview_row", None) if cls is not None else None) or _skip_preview
        name = "_" + "_".join(c.__name__.lower() for c in laws)
        bind = {
            "_ctrl_row": inline_row(renamed(_ctrl_switch, name, **slots)),
            "_sim_row": _SIM_ROW_CALLED,
            "_applied_row": inline_row(renamed(_applied_switch, name, **slots)),
            "_preview_row": inline_row(renamed(_preview_switch, name, **slots)),
        }
        serial = serial_kernel(renamed(_fused, name, **bind))
        parallel = parallel_kernel(renamed(_fused, name + "_parallel", **bind))
        _FUSED_KERNELS[laws] = (serial, parallel)
    return _FUSED_KERNELS[laws]


_CALLED_ROWS: dict[type, Any] = {}


def _called_row_of(cls):
    """The called build of a class's row law, one per class (shared by every fused kernel that runs it)."""
    if cls not in _CALLED_ROWS:
        _CALLED_ROWS[cls] = _called(cls._row, "_called")
    return _CALLED_ROWS[cls]


def _owner(cls: type, name: str) -> type | None:
    return next((c for c in cls.__mro__ if name in vars(c)), None)


def compiled_law(ctrl) -> type | None:
    """The class whose row law the fused form runs for ``ctrl``, or None (run it in Python).

    A controller is fused when its class binds a compiled row law (``_row``, with ``p``, ``cs``, ``obs``,
    ``out``, ``sig`` arrays) and neither ``__call__`` nor ``applied`` is overridden below the class that binds it:
    a subclass that changes the Python calls (a wrapper, a fault injector) is run as written, in Python."""
    cls = type(ctrl)
    row = getattr(cls, "_row", None)
    if row is None or not hasattr(row, "py_func"):
        return None
    if not all(hasattr(ctrl, a) for a in ("p", "cs", "obs", "out", "sig")):
        return None
    law = _owner(cls, "_row")
    if all(_owner(cls, m) in law.__mro__ for m in ("__call__", "applied")):
        return cls
    return None


def shared_laws(ctrls) -> tuple:
    """The distinct compiled row-law classes of ``ctrls`` (a :class:`DecisionController`'s inner's), in order, at
    most :data:`MAX_SHARED_LAWS` (the first ones): the ``laws`` for their loops to share one fused kernel."""
    found = []
    for c in ctrls:
        law = compiled_law(c.inner if isinstance(c, DecisionController) else c)
        if law is not None and law not in found:
            found.append(law)
    return tuple(found[:MAX_SHARED_LAWS])


# A cold fused kernel compiles its called rows one after the other (the controllers' rows in the laws' order, then
# the plant's, ≈ 15–20 s together). On a second free core a forked helper compiles them ahead, in the opposite
# order, into numba's on-disk cache; the kernel's own compile loads each row the helper has finished instead of
# compiling it (numba looks in its cache before compiling a callee), and compiles the rest itself. Results do not
# change: a row is the same compiled code whichever process built it.
COMPILE_AHEAD = True


def ahead_rows(loops) -> list[tuple]:
    """(dispatcher, signature) of the called rows the fused kernel of ``loops`` links (the plant's row, then each
    compiled class's row in reverse order), typed as the kernel will pass them; a loop run in Python adds nothing."""
    from numba import typeof

    fused = [lp for lp in loops if lp.fused]
    if not fused:
        return []
    lp = fused[0]
    state, meas, tau, rest = lp._views
    sim_args = (state, meas, tau, lp._action, *rest)
    rows = [(_SIM_ROW_CALLED, (*(typeof(a) for a in sim_args), typeof(np.int64(0))))]
    seen = set()
    for lp in reversed(fused):
        c = lp.ctrl.inner if lp.decider else lp.ctrl
        if lp.law in seen:
            continue
        seen.add(lp.law)
        ref = lp.sim.ref[lp.rows]
        args = (lp.sim.meas[lp.rows], ref, lp.dt, c.p, c.cs, c.obs, c.out, c.sig, np.int64(0))
        rows.append((_called_row_of(lp.law), tuple(typeof(a) for a in args)))
    return rows


def compile_ahead(loops):
    """Fork a helper that compiles :func:`ahead_rows` into numba's cache, when the loops' fused kernel would compile
    (not cached), :data:`COMPILE_AHEAD` is on, the platform forks (Linux) and two cores are usable; returns the
    helper (a daemon process: it ends with its list, or with this process) or None (:func:`core.compile_rows_ahead`,
    which the envs' helper uses too)."""
    fused = [lp for lp in loops if lp.fused]
    if not (COMPILE_AHEAD and fused):
        return None
    kernel = fused[0]._kernel.kernels[0]
    if not hasattr(kernel, "overloads") or core.is_ready(kernel):
        return None  # numba disabled (NUMBA_DISABLE_JIT=1), or the kernel cached
    return core.compile_rows_ahead(ahead_rows(fused))


# ---------------------------------------------------------------------------------------------- Python form
def python_steps(
    ctrl,
    plant,
    m: int,
    dt: float,
    tau_max: np.ndarray,
    residual: np.ndarray | None = None,
    commanded: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
    stepped: Callable[[int], bool] | None = None,
) -> int:
    """The closed loop in Python: ``m`` control steps of τ = ``ctrl(plant.meas, plant.ref, dt)`` [+ residual,
    saturated] → ``plant.step(τ/τ_max)`` → ``ctrl.applied(plant.tau)`` (if it has one).

    ``commanded(s, τ, action)`` runs after the controller call (its signals are those of t_s), ``stepped(s)``
    after ``applied``; it returns True to stop early. Returns the number of steps taken."""
    applied = getattr(ctrl, "applied", None)
    for s in range(m):
        tau = np.asarray(ctrl(plant.meas, plant.ref, dt), dtype=float).reshape(plant.shape)
        if residual is not None:
            tau = np.clip(tau + residual, -tau_max, tau_max)
        action = tau / tau_max
        if commanded is not None:
            commanded(s, tau, action)
        plant.step(action)
        if applied is not None:
            applied(plant.tau)
        if stepped is not None and stepped(s):
            return s + 1
    return m


class EnvPlant:
    """A single Gymnasium env (``gymnasium.make`` result, wrappers included) as the plant of :func:`python_steps`:
    the controller sees ``info["measurement"]`` and ``info["reference"]``, ``applied`` gets ``info["tau"]``; the
    last step's ``obs``, ``reward``, ``terminated``, ``truncated`` and ``info`` are kept."""

    shape = (2,)

    def __init__(self, env, info: dict):
        self.env, self.info = env, info
        self.obs, self.reward, self.terminated, self.truncated = None, 0.0, False, False

    @property
    def meas(self) -> np.ndarray:
        return self.info["measurement"]

    @property
    def ref(self) -> np.ndarray:
        return self.info["reference"]

    @property
    def tau(self) -> np.ndarray:
        return self.info["tau"]

    def step(self, action: np.ndarray) -> None:
        self.obs, self.reward, self.terminated, self.truncated, self.info = self.env.step(action)


class _RowsPlant:
    """Rows ``lo:hi`` of a :class:`~usv_gym.core.Simulator` as the plant of :func:`python_steps` (each step: the
    action checked like ``env.step`` does, the rows' sensor noise from their generators, one ``sim_step`` call)."""

    def __init__(self, loop: ClosedLoop):
        self.loop = loop
        self.shape = (loop.n, 2)
        sim, sl = loop.sim, loop.rows
        self._meas, self._ref = sim.meas[sl], sim.ref[sl]
        self._tau = sim.tau[sl]
        self._kernel = KernelChooser(sim_step, sim_step_parallel, loop.n)
        self.live: np.ndarray | None = None

    # copies, as the env's info gives them: a controller may keep or modify what it is passed
    @property
    def meas(self) -> np.ndarray:
        return self._meas.copy()

    @property
    def ref(self) -> np.ndarray:
        return self._ref.copy()

    @property
    def tau(self) -> np.ndarray:
        return self._tau.copy()

    def step(self, action: np.ndarray) -> None:
        loop = self.loop
        a = check_action(action, loop.n)
        loop._draw_step_noise(self.live)
        state, meas, tau, rest = loop._views
        self._kernel(state, meas, tau, a, *rest)


# ---------------------------------------------------------------------------------------------- records
def _record_array(out: np.ndarray | None, shape: tuple, name: str) -> np.ndarray:
    """A record's array: zeros of ``shape``, or the caller's ``out`` written in place (a C-contiguous float64 array of
    that shape, so that the fused kernel is typed as for its own arrays and compiles nothing more)."""
    if out is None:
        return np.zeros(shape)
    if out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(
            f"out[{name!r}] must be a writeable C-contiguous float64 array of shape {shape}, got "
            f"{out.dtype} {out.shape}{'' if out.flags.c_contiguous else ' (not C-contiguous)'}"
        )
    return out


class Record:
    """Per-step records of one :class:`ClosedLoop` over ``n_steps`` control steps (entry s: after step s, at
    t_{s+1}; ``sig`` at t_s, right after the controller call). Arrays not asked for have length 0.

    ``epos``, ``xte`` (n_steps, n) position and cross-track error [m]; ``tau`` (n_steps, n, 2) applied τ; first row
    only: ``state``, ``ref`` (n_steps, 6), ``tau_env`` (n_steps, 3), ``sig`` (n_steps, nsig) the controller's
    signal matrix (compiled controllers) or ``signals`` name → (n_steps,) (any other controller, first row).
    ``out`` (name → array, for ``epos``, ``xte``, ``tau``): arrays of the caller that the record writes into instead
    of its own (a Monte Carlo run's result arrays: no second copy of ~200 MB to allocate and fill).
    """

    def __init__(
        self,
        n_steps: int,
        n: int,
        nsig: int,
        errors: bool = True,
        tau: bool = True,
        first: bool = True,
        out: dict[str, np.ndarray] | None = None,
    ):
        K = int(n_steps)
        self.n_steps = K
        out = {} if out is None else out
        self.epos = _record_array(out.get("epos"), (K if errors else 0, n), "epos")
        self.xte = _record_array(out.get("xte"), (K if errors else 0, n), "xte")
        self.tau = _record_array(out.get("tau"), (K if tau else 0, n, 2), "tau")
        self.state = np.zeros((K if first else 0, 6))
        self.ref = np.zeros((K if first else 0, 6))
        self.tau_env = np.zeros((K if first else 0, 3))
        self.sig = np.zeros((K if first else 0, nsig))
        self.signals: dict[str, np.ndarray] = {}
        self.first = first

    def window(self, k0: int, m: int) -> tuple:
        """Views of steps k0..k0+m for the fused kernel (length 0 where not recorded)."""
        w = slice(k0, k0 + m)
        return self.epos[w], self.xte[w], self.tau[w], self.state[w], self.ref[w], self.tau_env[w], self.sig[w]


# ---------------------------------------------------------------------------------------------- decisions
class DecisionController:
    """A compiled controller ``inner`` whose parameters :meth:`decide` sets every ``decision_period`` seconds.

    Subclasses implement :meth:`start` (once per episode, when dt is known; returns nothing) and :meth:`decide`
    (``meas``, ``ref`` (n, 6) at the decision instant, ``sat_frac`` (n, 2) the fraction of the last period each
    command saturated, zeros at the first decision). :class:`ClosedLoop` runs it fused (decide, then one fused call
    of the period); called per step (the :class:`~controllers.base.ControllerProtocol`), it runs the same order.
    """

    inner: Any
    decision_period: float = 1.0  # [s]

    def start(self, dt: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def decide(self, meas: np.ndarray, ref: np.ndarray, sat_frac: np.ndarray, dt: float) -> None:  # pragma: no cover
        raise NotImplementedError

    path: np.ndarray | None = None  # the plant rows' path parameters, bound by the loop (None: not bound)

    def bind_path(self, pp: np.ndarray) -> None:
        """The path parameters of the plant rows this controller steers ((n, P), a view the plant keeps current as
        it resets rows), for decisions that look at the reference ahead; passed on to the inner controller (its
        path preview). :class:`ClosedLoop` and :func:`usv_gym.rollout` bind them; a caller stepping the controller
        itself may call this."""
        self.path = pp
        bind = getattr(self.inner, "bind_path", None)
        if callable(bind):
            bind(pp)

    def decision_signals(self) -> dict[str, np.ndarray]:
        """Signals set by the decisions (name → (n,)), reported with the inner controller's."""
        return {}

    @property
    def gains(self):
        return self.inner.gains

    def reset(self, n: int = 1) -> None:
        self.inner.reset(n)
        self.n = self.inner.n
        self.substeps = 0  # control steps per decision; 0 until started (dt is known at the first step)
        self.count = 0  # control steps since the episode started
        self.sat = np.zeros((self.n, 2))  # steps of the current period each command saturated

    def begin(self, dt: float) -> int:
        """Start the episode at the first step (idempotent); returns the control steps per decision."""
        if not self.substeps:
            self.start(dt)
            self.substeps = max(1, int(round(self.decision_period / dt)))
        return self.substeps

    def decision(self, meas: np.ndarray, ref: np.ndarray, dt: float) -> None:
        """The decision due at step ``count`` (a multiple of ``substeps``): :meth:`decide`, then a fresh period."""
        frac = self.sat / self.substeps if self.count else self.sat
        self.decide(meas, ref, frac, dt)
        self.sat[:] = 0.0

    def __call__(self, state, reference, dt: float) -> np.ndarray:
        st = np.asarray(state, dtype=np.float64)
        rf = np.asarray(reference, dtype=np.float64)
        single = st.ndim == 1
        st2, rf2 = st.reshape(-1, 6), rf.reshape(-1, 6)
        self.begin(dt)
        if self.count % self.substeps == 0:
            self.decision(st2, rf2, dt)
        tau = self.inner(st2, rf2, dt)
        self.sat += np.abs(tau) >= np.asarray(self.inner.vessel.tau_max) * (1.0 - SAT_TOL)
        self.count += 1
        return tau[0] if single else tau

    def applied(self, tau) -> None:
        self.inner.applied(tau)

    @property
    def signals(self) -> dict[str, np.ndarray]:
        return {**self.inner.signals, **self.decision_signals()}


# ---------------------------------------------------------------------------------------------- the loop
class ClosedLoop:
    """One controller on rows ``rows`` (a slice, default all) of a :class:`~usv_gym.core.Simulator` whose rows have
    been reset, with the rows' generators ``rngs`` (for sensor noise; a list, read at each call, so a caller may
    replace entries as it resets rows). The controller must have been ``reset(n)`` for these n rows.

    :meth:`steps` runs control steps (one fused call, or the Python loop); :meth:`run` runs an episode segment
    with the decisions of a :class:`DecisionController`. ``fused=False`` forces the Python form (tests).
    ``laws``: compiled controller classes whose one fused kernel this loop shares when its controller's class is
    among them (:func:`fused_kernels_for`, e.g. every controller of an evaluation; :func:`shared_laws` gives them);
    else, and by default, the class's own kernel. The results are bitwise the same either way."""

    def __init__(
        self,
        sim,
        ctrl,
        rows: slice | None = None,
        rngs: list | None = None,
        fused: bool | None = None,
        laws: tuple | None = None,
    ):
        self.sim, self.ctrl = sim, ctrl
        lo, hi, _ = (rows or slice(0, sim.n)).indices(sim.n)
        self.rows = slice(lo, hi)
        self.n = hi - lo
        self.rngs = rngs
        self.dt = float(sim.dt)
        self.tau_max = np.array(sim.vessel.tau_max, dtype=float)
        # (τ_max, chattering divisors τ_max / weight): the sum ACC_CHAT = Σ w_u |Δτu|/τu_max + w_r |Δτr|/τr_max
        self._scale = np.concatenate([self.tau_max, self.tau_max])
        self.length = float(sim.vessel.length)
        self.decider = isinstance(ctrl, DecisionController)
        bind = getattr(ctrl, "bind_path", None)  # a controller that looks at the path ahead (RL-SMC, LOS preview)
        if callable(bind):
            bind(sim.pp[self.rows])
        self.law = compiled_law(ctrl.inner if self.decider else ctrl)
        self.fused = self.law is not None and fused is not False
        self.k = 0  # control steps completed through this loop (per step in the Python form)
        self.acc = np.zeros((self.n, NACC))
        self.code_out = np.zeros(self.n, dtype=np.int8)
        self.end_out = np.zeros(self.n, dtype=np.int64)
        sl = self.rows
        self._views = (
            sim.state[sl],
            sim.meas[sl],
            sim.tau[sl],
            tuple(
                getattr(sim, a)[sl]
                for a in ("k", "s_ct", "vp", "dp", "pp", "cf", "noise", "scratch", "obs", "ref", "tau_env", "terms")
                + ("reward", "epos", "xte", "code")
            ),
        )
        self._action = np.zeros((self.n, 2))
        self._no_residual = np.zeros((1, 2))
        self._no_record = Record(0, self.n, 1, False, False, False).window(0, 0)
        self._noise_seq = np.zeros((self.n, 0, 6))
        self._law_index = 0
        if self.fused:
            if laws is not None and self.law in laws:
                laws = tuple(laws)
                self._law_index = laws.index(self.law)
                serial, parallel = fused_kernels_for(laws)
            else:
                serial, parallel = fused_kernels(self.law)
            # the threaded build is compiled only once the serial one has run long enough to pay for it (as the
            # simulator's: evaluate.py's studies never get there, and it was ~5 s of a cold run's compile)
            self._kernel = KernelChooser(
                serial, parallel, self.n, FUSED_PARALLEL_MIN_ROWS, defer=core.THREADED_COMPILE_AFTER_S
            )
        else:
            self._plant = _RowsPlant(self)

    def record(
        self, n_steps: int, errors: bool = True, tau: bool = True, first: bool = True, out: dict | None = None
    ) -> Record:
        """An empty :class:`Record` of ``n_steps`` steps for this loop's rows and controller (``out``: arrays it
        writes into, see :class:`Record`)."""
        c = self.ctrl.inner if self.decider else self.ctrl
        nsig = c.sig.shape[1] if self.law is not None else 0
        return Record(n_steps, self.n, nsig, errors, tau, first, out)

    # ------------------------------------------------------------------ noise
    def _draw_step_noise(self, live) -> None:
        """One step's sensor noise for the (live) rows, as ``env.step`` draws it."""
        sim = self.sim
        if sim.noise_std is None:
            return
        lo = self.rows.start
        for j in range(self.n) if live is None else np.flatnonzero(live):
            sim.draw_noise(lo + int(j), self.rngs[j])

    def _noise_for(self, m: int, live) -> np.ndarray:
        """Sensor noise of the next m steps of the (live) rows, (n, m, 6), from each row's generator in the order
        the steps consume it (the same numbers as m successive ``draw_noise`` calls)."""
        std = self.sim.noise_std
        if std is None:
            return self._noise_seq[:, :0]
        if self._noise_seq.shape[1] != m:
            self._noise_seq = np.zeros((self.n, m, 6))
        for j in range(self.n) if live is None else np.flatnonzero(live):
            self._noise_seq[j] = std * self.rngs[j].standard_normal((m, 6))
        return self._noise_seq

    # ------------------------------------------------------------------ steps
    def set_chattering_weights(self, surge: float, yaw: float = 1.0) -> None:
        """Weights of the two channels in the chattering sum ``acc[:, ACC_CHAT]`` (default 1, 1: the plain sum of
        |Δτ|/τ_max); a weight w divides τ_max, so the default is bitwise the unweighted sum."""
        for name, w in (("surge", surge), ("yaw", yaw)):
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0):
                raise ValueError(f"chattering weight {name} must be a finite number > 0, got {w!r}")
        self._scale[2:] = self.tau_max / np.array([float(surge), float(yaw)])

    def steps(
        self,
        m: int,
        live: np.ndarray | None = None,
        residual: np.ndarray | None = None,
        record: Record | None = None,
        at: int = 0,
    ) -> None:
        """``m`` control steps of every row (sensor noise from the ``live`` rows' generators, None = all), with an
        optional residual (n, 2) [N, N·m] added to the command (saturated at τ_max), recording steps ``at`` to
        ``at + m`` of ``record``. Leaves the per-call sums in ``acc``, ``code_out`` and ``end_out``."""
        ctrl = self.ctrl.inner if self.decider else self.ctrl
        rec = self._no_record if record is None else record.window(at, m)
        if self.fused:
            state, meas, tau, rest = self._views
            self._kernel(
                self._law_index, m, self.dt, residual is not None, self._no_residual if residual is None else residual,
                self._scale, self.length, self._noise_for(m, live), ctrl.p, ctrl.cs, ctrl.obs, ctrl.out, ctrl.sig,
                state, meas, tau, self._action, *rest, self.acc, self.code_out, self.end_out, *rec,
            )  # fmt: skip
            self.k += m
        else:
            self._python(self.ctrl, m, live, residual, record, at)

    def _python(self, ctrl, m, live, residual, record, at) -> None:
        """:meth:`steps` in Python, with the same sums and records as the fused kernel."""
        plant, sim, sl = self._plant, self.sim, self.rows
        plant.live = live
        acc, code_out, end_out = self.acc, self.code_out, self.end_out
        acc[:] = 0.0
        code_out[:] = 0
        end_out[:] = 0
        alive = np.ones(self.n, dtype=bool)
        lim = self.tau_max * (1.0 - SAT_TOL)
        prev = np.empty((self.n, 2))
        want_err = record is not None and record.epos.shape[0] > 0
        want_tau = record is not None and record.tau.shape[0] > 0
        first = record is not None and record.first
        has_sig = first and record.sig.shape[1] > 0  # a compiled controller (or a decider's compiled inner)
        src = ctrl.inner if self.decider else ctrl
        codes, epos = sim.code[sl], sim.epos[sl]

        def commanded(s, tau, action):
            acc[:, ACC_SAT_U : ACC_SAT_R + 1] += np.abs(tau) >= lim
            prev[:] = plant._tau
            if has_sig:
                record.sig[at + s] = src.sig[0]
                if self.decider:
                    for key, val in ctrl.decision_signals().items():
                        record.signals.setdefault(key, np.full(record.n_steps, np.nan))[at + s] = val[0]
            elif first:
                for key, val in ctrl.signals.items():
                    record.signals.setdefault(key, np.full(record.n_steps, np.nan))[at + s] = np.asarray(val).reshape(
                        -1
                    )[0]

        def stepped(s) -> bool:
            j = at + s
            if want_err:
                record.epos[j], record.xte[j] = epos, sim.xte[sl]
            if want_tau:
                record.tau[j] = plant._tau
            if first:
                record.state[j], record.ref[j], record.tau_env[j] = sim.state[sl][0], sim.ref[sl][0], sim.tau_env[sl][0]
            e = np.where(alive, epos, 0.0)
            acc[:, ACC_E] += e
            acc[:, ACC_PREC] += np.where(alive, np.log1p(epos / (1e-3 * self.length)), 0.0)
            t = plant._tau
            chat = np.abs(t[:, 0] - prev[:, 0]) / self._scale[2] + np.abs(t[:, 1] - prev[:, 1]) / self._scale[3]
            acc[:, ACC_CHAT] += np.where(alive, chat, 0.0)
            a = t / self.tau_max
            acc[:, ACC_EFF] += np.where(alive, a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1], 0.0)
            new = alive & (codes != 0)
            code_out[new] = codes[new]
            end_out[new] = s + 1
            alive[new] = False
            self.k += 1
            return False

        python_steps(ctrl, plant, m, self.dt, self.tau_max, residual, commanded, stepped)

    # ------------------------------------------------------------------ episodes
    def run(self, m: int, record: Record | None = None, at: int | None = None) -> None:
        """``m`` control steps from step ``at`` of ``record`` (default: where this loop is), with the decisions of a
        :class:`DecisionController` when the loop is fused (decide at each multiple of its period, then one fused
        call up to the next decision or the end). ``end_out``/``code_out`` then hold the first end within these
        m steps (step counted from the start of the call), ``acc`` the last call's sums."""
        at = self.k if at is None else at
        if not (self.decider and self.fused):
            self.steps(m, record=record, at=at)
            return
        c = self.ctrl
        P = c.begin(self.dt)
        sl, sim = self.rows, self.sim
        end = np.zeros(self.n, dtype=np.int64)
        code = np.zeros(self.n, dtype=np.int8)
        done = 0
        while done < m:
            if c.count % P == 0:
                c.decision(sim.meas[sl], sim.ref[sl], self.dt)
            take = min(m - done, P - c.count % P)
            extra = c.decision_signals() if record is not None and record.first else {}
            self.steps(take, record=record, at=at + done)
            for key, val in extra.items():  # constant over the period: the decision's values, first row
                record.signals.setdefault(key, np.full(record.n_steps, np.nan))[at + done : at + done + take] = val[0]
            c.sat += self.acc[:, ACC_SAT_U : ACC_SAT_R + 1]
            c.count += take
            new = (self.end_out > 0) & (end == 0)
            end[new] = done + self.end_out[new]
            code[new] = self.code_out[new]
            done += take
        self.end_out[:], self.code_out[:] = end, code
