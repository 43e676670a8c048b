"""The controller protocol, the shared gain dataclass machinery and the thin Python shell around the kernels.

Every controller is a numba kernel over a batch axis (rows ``arr[i, j]``) plus a small Python object
that owns the kernel's preallocated arrays:

* ``p``      (n, NP)     packed gains and nominal model (float64), one row per vessel: filled from
                         ``gains`` at reset; a gain scheduler (the RL-SMC tuner) may overwrite rows between calls;
* ``cs``     (n, NCS)    controller state: heading reference, integrators, adaptive gains, last τ;
* ``obs``    (n, NOBS)   NDO state (AISMC-NDO only; a (n, 1) dummy otherwise);
* ``out``    (n, 2)      τ = (τu [N], τr [N·m]) after saturation;
* ``sig``    (n, NSIG)   internal signals, exposed by name through :attr:`Controller.signals`; the last one
                         is always ``"fault"`` (see below).

Fault containment: every kernel calls :func:`guard_row` first for each row. If any entry of the row's
controller state ``cs`` or observer state ``obs`` is non-finite (a NaN measurement on the previous step, a
corrupted array), the row's state is reset to its initial values (kept at the end of each ``p`` row) and
the observer cleared, and the ``"fault"`` signal is 1.0 on that step (0.0 otherwise). The kernels also
replace a non-finite τ by 0, so τ is always finite and within ``tau_max``.

``__call__`` only handles shapes and calls one kernel, so a single-vessel call costs a few µs and a
batch of thousands costs one compiled loop (threaded above ``PARALLEL_MIN_ROWS`` rows).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numba import prange

from usv_gym._numba import compiled, inline_row, parallel_kernel, python_body, renamed, serial_kernel
from usv_gym.core import KernelChooser
from usv_gym.scaling import Scaling
from usv_gym.vessels import VesselParams, get_vessel

from .defaults import PAPER_VESSEL, design

__all__ = [
    "Controller",
    "ControllerProtocol",
    "GainsBase",
    "PARALLEL_MIN_ROWS",
    "FAULT_SIGNAL",
    "compile_pair",
    "guard_row",
    "saturate",
    "vessel_scales",
]

PARALLEL_MIN_ROWS = 64  # below this a threaded kernel costs more in start-up than it saves


def _batch(state, ref, dt, p, cs, ob, out, sig):
    """Template of every controller's batch kernel: the row law ``_row`` (bound per controller) on each row."""
    for i in prange(state.shape[0]):
        _row(state, ref, dt, p, cs, ob, out, sig, i)  # noqa: F821  (bound by compile_pair)


def compile_pair(row):
    """(row law, serial batch kernel, threaded batch kernel) from one control law written for row ``i``:
    ``row(state, ref, dt, p, cs, ob, out, sig, i)``.

    The row law is compiled to be inlined: into the batch kernels here and into the gain-tuning env's
    fused decision kernel (:mod:`agents.gain_tuning`). The serial build runs without numba's reference
    counting (the kernels allocate nothing), which removes the atomic incref/decref pairs around every
    inlined helper's array arguments (see :mod:`usv_gym.core`); each build is compiled under its own
    name so no two share a cache entry.
    """
    row_jit = inline_row(row)
    name = row.__name__.removesuffix("_row")
    serial = serial_kernel(renamed(_batch, name, _row=row_jit))
    parallel = parallel_kernel(renamed(_batch, name + "_parallel", _row=row_jit))
    return row_jit, serial, parallel


def _preview_batch(pp, k, dt, p, cs):
    """Template of the Python form's path-preview kernel: ``_preview`` (a controller's ``_preview_row``) on each row."""
    for i in range(p.shape[0]):
        _preview(pp, k, dt, p, cs, i)  # noqa: F821  (bound by preview_kernel)


_PREVIEW_KERNELS: dict[Any, Any] = {}


def preview_kernel(row):
    """The batch build of a path-preview row ``row(pp, k, dt, p, cs, i)`` (compiled once per row function)."""
    if row not in _PREVIEW_KERNELS:
        name = "_" + python_body(row).__name__
        _PREVIEW_KERNELS[row] = serial_kernel(renamed(_preview_batch, name, _preview=row))
    return _PREVIEW_KERNELS[row]


FAULT_SIGNAL = "fault"  # the last signal of every Controller: 1.0 on a step whose internal state was reset


@inline_row
def saturate(tu, tr, tumax, trmax):
    """§3.0 step 5 for every controller: (τu, τr) clipped to ±τ_max, plus the saturation flags that freeze
    the integrators (anti-windup). A non-finite command (never for a finite input) becomes 0."""
    sat_u = not (abs(tu) <= tumax)
    sat_r = not (abs(tr) <= trmax)
    tu = min(max(tu, -tumax), tumax) if math.isfinite(tu) else 0.0
    tr = min(max(tr, -trmax), trmax) if math.isfinite(tr) else 0.0
    return tu, tr, sat_u, sat_r


@compiled
def guard_row(p, cs, ob, sig, i):
    """Fault containment for row ``i`` (called first in every controller kernel).

    If any entry of ``cs[i]`` or ``ob[i]`` is NaN or ±inf, reset ``cs[i]`` to the initial state stored in the
    last ``cs.shape[1]`` entries of ``p[i]`` and ``ob[i]`` to 0 (the observer re-initialises), and set the
    last signal ``sig[i, -1]`` (``"fault"``) to 1.0; otherwise set it to 0.0. One multiply-add per entry."""
    acc = 0.0
    for j in range(cs.shape[1]):
        acc += cs[i, j] * 0.0  # NaN iff some entry is NaN or ±inf
    for j in range(ob.shape[1]):
        acc += ob[i, j] * 0.0
    if acc == 0.0:
        sig[i, sig.shape[1] - 1] = 0.0
        return
    off = p.shape[1] - cs.shape[1]
    for j in range(cs.shape[1]):
        cs[i, j] = p[i, off + j]
    for j in range(ob.shape[1]):
        ob[i, j] = 0.0
    sig[i, sig.shape[1] - 1] = 1.0


@runtime_checkable
class ControllerProtocol(Protocol):
    """What :func:`usv_gym.rollout`, ``evaluate.py`` and the RL wrapper rely on (docs/architecture.md)."""

    gains: Any

    def reset(self, n: int = 1) -> None: ...

    def __call__(self, state, reference, dt: float) -> np.ndarray: ...


def vessel_scales(vessel: VesselParams) -> tuple[float, float, float]:
    """(length, speed, time) factors from the paper's vessel to ``vessel`` (:meth:`Scaling.from_paper`)."""
    return Scaling.from_paper(vessel).factors


@dataclass(frozen=True)
class GainsBase:
    """Frozen gains with validation. Subclasses list ``_RANGES = {field: (lo, hi, lo_open, hi_open)}``
    and ``_DIMS = {field: (length_exp, time_exp)}`` (the SI dimension, used to scale the paper-vessel
    defaults to another hull: value × L_ratio^a × T_ratio^b)."""

    _RANGES: ClassVar[dict[str, tuple[float, float, bool, bool]]] = {}
    _DIMS: ClassVar[dict[str, tuple[float, float]]] = {}
    _CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}
    _INF_OK: ClassVar[frozenset[str]] = frozenset()  # fields whose "off" value is +inf (range otherwise as _RANGES)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            name, value = f.name, getattr(self, f.name)
            if name in self._CHOICES:
                if value not in self._CHOICES[name]:
                    raise ValueError(
                        f"{type(self).__name__}.{name} must be one of {self._CHOICES[name]}, got {value!r}"
                    )
                continue
            if f.type in ("bool", bool):  # switches: exactly True or False
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"{type(self).__name__}.{name} must be True or False, got {value!r}")
                object.__setattr__(self, name, bool(value))
                continue
            if isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{type(self).__name__}.{name} must be a finite number, got {value!r}")
            lo, hi, lo_open, hi_open = self._RANGES.get(name, (-math.inf, math.inf, False, False))
            ok = isinstance(value, (int, float)) and (
                math.isfinite(float(value)) or (name in self._INF_OK and float(value) == math.inf)
            )
            if ok:
                v = float(value)
                ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
            if not ok:
                rng = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
                what = "a finite number or inf" if name in self._INF_OK else "a finite number"
                raise ValueError(f"{type(self).__name__}.{name} must be {what} in {rng}, got {value!r}")
            object.__setattr__(self, name, float(value))
        self._check()

    def _check(self) -> None:
        """Cross-field checks (subclasses)."""

    def replace(self, **changes) -> GainsBase:
        """A validated copy with fields changed; an unknown name raises ValueError listing the valid ones."""
        valid = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise ValueError(f"unknown {type(self).__name__} field(s) {unknown}; valid: {sorted(valid)}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def scaled_to(cls, vessel: VesselParams, base: GainsBase | None = None) -> GainsBase:
        """The paper-vessel defaults scaled dimensionally to ``vessel`` (Froude-like: lengths by L/L_p,
        times by (L/L_p)/(U/U_p)). A starting point for a new hull, not a tuned set."""
        scaling = Scaling.from_paper(vessel)
        base = base or cls()
        changes = {name: scaling.dimensional(getattr(base, name), a, b) for name, (a, b) in cls._DIMS.items()}
        return base.replace(**changes)


class Controller:
    """Shared shell: buffers, shape handling, signals. Subclasses set the class attributes below and
    implement ``_pack()`` (gains + nominal model → one row of ``p``) and, if needed, ``_init_state()``.
    ``SIGNALS`` must end with ``"fault"`` (written by :func:`guard_row`)."""

    name: ClassVar[str] = "controller"
    SIGNALS: ClassVar[tuple[str, ...]] = ()
    NCS: ClassVar[int] = 1
    _row: ClassVar[Any] = None  # the control law for one row (inlinable), from compile_pair
    _kernel: ClassVar[Any] = None
    _kernel_parallel: ClassVar[Any] = None
    _applied_row: ClassVar[Any] = None  # records the applied τ of row i in ``obs`` (NDO controllers); None: ignored
    # looks at the plant's path ahead before the control step of row i, ``(pp, k, dt, p, cs, i)`` (the LOS guidance's
    # path preview); None: no preview. Run by the fused closed loop, and by __call__ once bind_path has been called
    _preview_row: ClassVar[Any] = None
    _gains_cls: ClassVar[type] = GainsBase

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.SIGNALS and cls.SIGNALS[-1] != FAULT_SIGNAL:
            raise TypeError(f"{cls.__name__}.SIGNALS must end with {FAULT_SIGNAL!r} (written by guard_row)")

    def __init__(self, vessel: VesselParams | str = "paper", gains: GainsBase | None = None):
        self.vessel = get_vessel(vessel)
        if gains is None:
            gains = self.default_gains(self.vessel)
        if not isinstance(gains, self._gains_cls):
            raise ValueError(f"gains must be a {self._gains_cls.__name__}, got {type(gains).__name__}")
        self._gains = gains
        self._p1 = self._full_p()
        self.n = 0
        self._pp: np.ndarray | None = None  # the plant rows' path parameters (bind_path)
        self._steps: np.ndarray | None = None  # calls since each row's reset (the reference is at steps·dt)
        self.reset(1)

    # ------------------------------------------------------------------ gains
    @classmethod
    def default_gains(cls, vessel: VesselParams) -> GainsBase:
        """Defaults for ``vessel``: the paper's design values on the paper's vessel; on every other hull the
        gains :func:`controllers.defaults.design` derives from that hull's own model (the fields this gain
        class has; the rest keep the class defaults)."""
        if vessel.name == PAPER_VESSEL:
            return cls._gains_cls()
        names = {f.name for f in dataclasses.fields(cls._gains_cls)}
        kind = "pid" if "omega_psi" in names else "model"
        return cls._gains_cls().replace(**{k: v for k, v in design(vessel, kind).items() if k in names})

    @property
    def gains(self) -> GainsBase:
        return self._gains

    @gains.setter
    def gains(self, value: GainsBase) -> None:
        """Change gains between calls (the RL tuner does this); integrators and adaptive states are kept."""
        if not isinstance(value, self._gains_cls):
            raise ValueError(f"gains must be a {self._gains_cls.__name__}, got {type(value).__name__}")
        self._gains = value
        self._p1 = self._full_p()
        self.p[:] = self._p1

    def _pack(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _full_p(self) -> np.ndarray:
        """One row of ``p``: the packed gains, then the initial controller state (what :func:`guard_row` and
        :meth:`reset_rows` restore)."""
        self._cs0 = np.zeros(self.NCS)
        self._init_state(self._cs0)
        return np.concatenate([self._pack(), self._cs0])

    def _init_state(self, cs0: np.ndarray) -> None:
        """Write the non-zero initial values of the controller state into ``cs0`` (NCS,) (adaptive gains λ⁰, ρ⁰)."""

    # ------------------------------------------------------------------ protocol
    def reset(self, n: int = 1) -> None:
        """Clear integrators, observers and adaptive gains for a batch of ``n`` vessels."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        n = int(n)
        if n != self.n:
            self.n = n
            # serial below PARALLEL_MIN_ROWS; above, whichever build is faster on this (possibly busy) machine
            self._chooser = KernelChooser(type(self)._kernel, type(self)._kernel_parallel, n, PARALLEL_MIN_ROWS)
            self.p = np.empty((n, self._p1.size))
            self.cs = np.zeros((n, self.NCS))
            self.obs = np.zeros((n, 1))
            self.out = np.zeros((n, 2))
            self.sig = np.zeros((n, len(self.SIGNALS)))
            self._alloc_extra(n)
            views = {}
            for j, s in enumerate(self.SIGNALS):
                v = self.sig[:, j]
                v.flags.writeable = False
                views[s] = v
            self._signals = views
            self._pp = self._steps = None  # a binding to another batch size is dropped
        self.reset_rows(slice(None))

    def bind_path(self, pp: np.ndarray) -> None:
        """The path parameters ``pp`` (n, P) of the plant rows this controller steers (a view the plant keeps current
        as it resets rows). With a ``_preview_row`` the controller then looks at the path ahead (the LOS path
        preview), at t = (calls since the row's reset)·dt: the env's clock, which starts every episode at 0.
        :class:`usv_gym.closed_loop.ClosedLoop` and :func:`usv_gym.rollout` bind it (the fused loop reads the
        plant's own step counters instead)."""
        pp = np.asarray(pp, dtype=np.float64)
        if pp.ndim != 2 or pp.shape[0] != self.n:
            raise ValueError(f"pp must have shape ({self.n}, P) after reset({self.n}), got {pp.shape}")
        self._pp = pp
        self._steps = np.zeros(self.n, dtype=np.int64)

    def reset_rows(self, rows) -> None:
        """Reset only ``rows`` (indices, mask or slice) of the batch: their gains back to ``gains``, their
        integrators, adaptive gains and observer cleared (the vector env resets vessels one at a time)."""
        self.p[rows] = self._p1
        self.cs[rows] = self._cs0
        self.obs[rows] = 0.0
        self.out[rows] = 0.0
        self.sig[rows] = 0.0
        if self._steps is not None:
            self._steps[rows] = 0

    def applied(self, tau) -> None:
        """The applied (post-actuator) τ of the step just taken, (2,) or (n, 2). Only controllers with a
        disturbance observer use it (§3.0 step 2); for the others it is accepted and ignored."""

    def _alloc_extra(self, n: int) -> None:
        """Hook for controllers that own more arrays (the NDO)."""

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last call, name → read-only (n,) view (updated in place by each call)."""
        return self._signals

    def __call__(self, state, reference, dt: float) -> np.ndarray:
        """τ = (τu [N], τr [N·m]) for state (6,)/(n, 6) = (x, y, ψ, u, v, r) and reference (6,)/(n, 6) =
        (xd, yd, ẋd, ẏd, ẍd, ÿd) at the same instant; ``dt`` [s] is the control period."""
        st = np.asarray(state, dtype=np.float64)
        rf = np.asarray(reference, dtype=np.float64)
        single = st.ndim == 1
        if single:
            st = st.reshape(1, 6)
            rf = rf.reshape(1, 6)
        if st.shape != (self.n, 6) or rf.shape != (self.n, 6):
            raise ValueError(
                f"state and reference must have shape (6,) or ({self.n}, 6) after reset({self.n}); "
                f"got {np.shape(state)} and {np.shape(reference)}"
            )
        if not st.flags.c_contiguous:
            st = np.ascontiguousarray(st)
        if not rf.flags.c_contiguous:
            rf = np.ascontiguousarray(rf)
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt!r}")
        if self._pp is not None and self._preview_row is not None:
            preview_kernel(type(self)._preview_row)(self._pp, self._steps, float(dt), self.p, self.cs)
        self._chooser(st, rf, float(dt), self.p, self.cs, self.obs, self.out, self.sig)
        if self._steps is not None:
            self._steps += 1
        return self.out[0].copy() if single else self.out.copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(vessel={self.vessel.name!r}, gains={self._gains!r})"
