"""``USVGainTuning-v0``: the RL-SMC environment — PPO's action sets the gains of a controller in the loop.

The path-tracking simulator (:class:`usv_gym.core.Simulator`, the same kernel as ``USVPathTracking-v0``)
runs with a batched analytic controller (AISMC-NDO by default) at the control period ``dt``. Every
``action_period`` seconds the agent's action a ∈ [-1, 1]^k sets gain multipliers

    θ = θ0 · exp(c · a),   c = ln 2 by default (a factor 0.5–2 around the controller's defaults),

over a documented gain set (docs/control_design.md §3.9), with a rate limit on log θ between decisions and
the stability constraints of §3.9 enforced after scaling:

* guidance bandwidth k/√C ≤ ``bandwidth_ratio_max`` × its default (1.34 × 0.447 = 0.6 rad/s on the
  paper's vessel, as §3.9 states), by raising C where needed;
* observer gains L·dt ≤ 0.5.

``mode="residual"`` instead keeps the controller's gains and adds a residual ``residual_bound``·a·τ_max
to its τ (the sum is saturated at τ_max).

Observation (float32, 17 + k entries, + 9 with ``observation="extended"``; L = vessel length, U = design speed,
ψ-rates scaled by U/L):

==========  ================================================================  =========
idx         quantity                                                          range
==========  ================================================================  =========
0, 1        body-frame position error / L                                     ±10
2           log10(e_p / L + 1e-4) / 4 (resolves millimetre-scale errors)       [-1, 0.3]
3           heading error ψ − ψ_d / π (controller signal)                      [-1, 1]
4, 5, 6     u_e / U, v_e / U, r_e·L / U (velocity errors of the inner loops)   ±10
7, 8        s1 / U, s2·L / U (sliding variables; 0 for PID)                     ±10
9, 10, 11   d̂_u / τu_max, d̂_r / τr_max, d̂_v / τu_max (NDO; 0 without one)     ±10
12, 13, 14  u / U, v / U, r·L / U                                              ±10
15, 16      fraction of the last period the surge / yaw command saturated      [0, 1]
17…         current log-multipliers log θ / c (gain mode; residual: last a)    [-1, 1]
==========  ================================================================  =========

``observation="extended"`` appends, after the tail (j = 17 + k), what a gain scheduler needs; computed once per
decision (not per control step) from the decision-instant signals, reset with the row:

==========  ================================================================  =========
idx         quantity                                                          range
==========  ================================================================  =========
j…j+3       wave-frequency level: log10(RMS + 1e-4) / 4 of the high-pass       [-1, 0.25]
            part (x minus its 20 s exponential mean; RMS over a 20 s
            exponential window) of x = d̂_u/τu_max, d̂_r/τr_max (NDO, entries
            9, 10), r·L/U, v/U (entries 14, 13)
j+4, j+5    reference curvature κ·L at t + 5 L/U and t + 15 L/U                 ±10 (≈ ±0.2)
j+6, j+7    reference speed / U at the same horizons                            [0, 10] (≈ 0.5–1)
j+8         time since convergence (e_p < L/32) / (T/2), capped at 1;           [-1, 1]
            −1 while not converged (T: episode horizon)
==========  ================================================================  =========

Residual on tuned gains: ``base_gains="tuned"`` (``agents/pretrained/tuned_gains.json`` through
:func:`agents.tuned.load_tuned`; or a path to such a file, or a dict of gains) makes the tuned gains the
schedule's θ0, so θ = θ_tuned · exp(c·a): episodes start at the tuned gains and a constant a = 0 is the tuned
controller bitwise. The bandwidth cap stays ``bandwidth_ratio_max`` × the *default* k/√C (a physical limit);
base gains that violate a constraint are refused. ``gain_names`` picks the subset acted on (e.g. ``["k", "C",
"k_psi"]``), the others stay at their base values.

Reward per decision (weights are keyword arguments, reported in ``info["reward_terms"]``):
``tracking`` = −w_track · mean(e_p / L) over the period (its episode sum is −w·IAE/(L·T_a)),
``precision`` = −w_prec · mean(log(1 + e_p / (1e-3 L))), ``chattering`` = −w_chat · (w_u |Δτu|/τu_max +
w_r |Δτr|/τr_max) per second (the chattering index; ``chattering_surge_weight`` w_u and ``chattering_yaw_weight``
w_r are 1 by default: the plain sum; w_u/w_r > 1 weighs the smaller surge channel up),
``effort`` = −w_eff · mean(Σ(τ/τ_max)²), ``gain_rate`` = −w_rate ·
mean|Δ log θ|/c per decision (default weight 0; the shipped config sets it, for smooth gain schedules),
``termination`` = −w_lost.

``reward_baseline="twin"`` scores each decision against a baseline twin: a second batch of the same episodes (a
copy of each row's generator taken at reset: same plant, path, sea, start and sensor noise) run at the base gains
(a = 0). Every term is then (agent's term − twin's term), i.e. twin's cost − agent's cost, so a = 0 earns exactly
0 and the return is what the agent gained over the base controller on its own episode; ``gain_rate`` is the
agent's alone. After a twin row has been lost its cost terms are taken as the agent's (0) for the rest of the
episode, its loss counted once as +w_lost. ``info["baseline_iae"]`` is the twin's IAE. Twice the plant rows.


Seeds (:mod:`usv_gym.seeds`): training envs are seeded ``seed + i`` once (in the training range
0–99999) and continue their generators; selection uses validation episodes (200000+), the fixed-gain tuner
its own range (300000+), and ``evaluate.py``'s final tables fresh generators seeded 100000+ (held-out),
which none of them uses.

Gain bounds: ``c`` is ln 2 for every gain by default (×0.5–2, the shipped policy's box); ``c="wide"`` is
the fixed-gain baseline's box (:data:`WIDE_LOG_RANGE`), and a mapping sets it per gain. a = 0 is the
controller's default gains either way.
"""

from __future__ import annotations

import copy
import functools
import inspect
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from usv_gym._numba import serial_kernel
from usv_gym.closed_loop import ACC_CHAT, ACC_E, ACC_EFF, ACC_PREC, ACC_SAT_R, ACC_SAT_U, ClosedLoop
from usv_gym.core import OBS_CLIP, Simulator, SimulatorLike
from usv_gym.env import USVPathTrackingEnv
from usv_gym.paths._kernel import path_eval
from usv_gym.scenarios import MAX_WEIGHT, _is_num, make_scenario
from usv_gym.seeds import HELD_OUT
from usv_gym.vector_env import USVPathTrackingVectorEnv, _with_reasons

__all__ = [
    "GainTuningCore",
    "USVGainTuningEnv",
    "USVGainTuningVectorEnv",
    "GAIN_SETS",
    "GAIN_BOUNDS",
    "HELD_OUT_SEEDS",
    "GainSchedule",
    "log_range",
    "REWARD_TERMS",
]

HELD_OUT_SEEDS = HELD_OUT  # usv_gym.seeds.HELD_OUT (the final tables only)
REWARD_TERMS = ("tracking", "precision", "chattering", "effort", "gain_rate", "termination")
NOBS_BASE = 17


def _gain_sets() -> dict[str, dict[str, int]]:
    """Tunable gains per base controller: name → index in the controller's packed parameters."""
    from controllers import aismc_ndo as a
    from controllers import guidance as g
    from controllers import pid as p
    from controllers import smc as s

    return {
        # docs/control_design.md §3.9: {k, C, kψ, k2, k1, φ1, φ2, L_u, L_r, γρ1}
        "aismc-ndo": {
            "k": g.P_K,
            "C": g.P_C,
            "k_psi": a.A_KPSI,
            "k2": a.A_K2,
            "k1": a.A_K1,
            "phi1": a.A_PHI1,
            "phi2": a.A_PHI2,
            "L_u": a.A_LU,
            "L_r": a.A_LR,
            "gamma_rho1": a.A_GR1,
        },
        "smc": {
            "k": g.P_K,
            "C": g.P_C,
            "k_psi": s.Q_KPSI,
            "k2": s.Q_K2,
            "k1": s.Q_K1,
            "phi1": s.Q_PHI1,
            "phi2": s.Q_PHI2,
        },
        "pid": {
            "k": g.P_K,
            "C": g.P_C,
            "Kp_u": p.B_KPU,
            "Ki_u": p.B_KIU,
            "Kp_psi": p.B_KPP,
            "Ki_psi": p.B_KIP,
            "Kd_psi": p.B_KDP,
        },
    }


GAIN_SETS = ("aismc-ndo", "smc", "pid")


# Named gain bounds: the log-multiplier half-range c per gain, a ∈ [-1, 1] ↦ θ0·exp(c·a), so a = 0 is
# always the controller's default gains. "default" is round 1's box (×0.5–2 on every gain; the shipped
# policy's). "wide" is the box of the fixed-gain baseline (agents.tune_fixed) and of the next training
# config: the round-1 tuned optimum sat on the corner of "default" (k at ×1.98 of ×2, several gains near
# ×0.5), and a fixed k ×6 with the bandwidth cap at its default beat it by 38 % (issue 15). So the closing
# speed k and the yaw boundary layer φ2 get ×1/32–32 and every other gain ×1/8–8: CMA-ES with ×1/4–4 on the
# others put kψ and k2 near ×1/4, and with ×1/8–8 put φ2 at ×7.7 (from 0.005 rad/s: the chattering term
# favours a wider yaw boundary layer). With the paper-scenario constraint of agents.tune_fixed CMA-ES put φ2 at
# ×29 of ×32 and the surge adaptation rate γρ1 at ×1/8 (both on the bound), so both get ×1/256–256. The stability
# constraints apply after scaling either way: the bandwidth cap raises C where k needs it (far above C's own box),
# L·dt ≤ 0.5 caps the observer gains.
DEFAULT_LOG_RANGE = math.log(2.0)
WIDE_LOG_RANGE = {"k": math.log(32.0), "phi2": math.log(256.0), "gamma_rho1": math.log(256.0)}
WIDE_LOG_RANGE_OTHER = math.log(8.0)
GAIN_BOUNDS = ("default", "wide")


def log_range(c, names) -> float | np.ndarray:
    """The half-range c of a ∈ [-1, 1] in log θ per gain of ``names``: a float (one range for every gain, as
    round 1), or an array (k,) from a named preset (:data:`GAIN_BOUNDS`) or a mapping ``{gain: c}`` (gains
    not named keep ln 2). Raises ValueError naming ``c`` for anything else."""
    if isinstance(c, str):
        if c == "default":
            return DEFAULT_LOG_RANGE
        if c == "wide":
            return np.array([WIDE_LOG_RANGE.get(g, WIDE_LOG_RANGE_OTHER) for g in names])
        raise ValueError(f"c must be a number > 0, a mapping gain → number or one of {list(GAIN_BOUNDS)}, got {c!r}")
    if isinstance(c, dict):
        unknown = sorted(str(g) for g in set(c) - set(names))
        if unknown:
            raise ValueError(f"c names gains {unknown} that are not in the gain set {list(names)}")
        bad = {g: v for g, v in c.items() if not (_is_num(v) and 0 < v <= 10)}
        if bad:
            raise ValueError(f"c values must be finite numbers in (0, 10], got {bad}")
        return np.array([float(c.get(g, DEFAULT_LOG_RANGE)) for g in names])
    if not (_is_num(c) and 0 < c <= 10):
        raise ValueError(f"c must be a finite number in (0, 10] (a multiplier range e^±c), got {c!r}")
    return float(c)


def _clip_unit(a: np.ndarray) -> np.ndarray:
    """``np.clip(a, -1, 1)``'s bits (NaN included) without its Python-level dispatch (~2 µs a call)."""
    return np.minimum(np.maximum(a, -1.0), 1.0)


class GainSchedule:
    """Gain multipliers θ = θ0·exp(log θ) on a controller's packed parameters, one row per vessel.

    ``c`` is the half-range of log θ: a number (every gain), a mapping gain → number, or a named preset
    (``"default"``: ln 2 everywhere; ``"wide"``: the fixed-gain baseline's box, see :data:`WIDE_LOG_RANGE`).

    ``update(a)`` moves log θ towards c·a by at most ``max_log_rate`` per decision (gains must change
    smoothly: the laws treat λ̇ and the θ-dependence of α̇ as known, §3.9), then :meth:`apply`
    enforces the stability constraints and writes the gains into ``ctrl.p``. Used by the training env
    and by the deployed RL-SMC controller alike.
    """

    def __init__(
        self,
        ctrl,
        base_controller: str,
        gain_names,
        c: float,
        max_log_rate: float | None,
        bandwidth_ratio_max: float,
        dt: float,
    ):
        table = _gain_sets()[base_controller]
        if gain_names is not None and (isinstance(gain_names, (str, bytes)) or not hasattr(gain_names, "__iter__")):
            raise ValueError(f"gain_names must be a list of names from {list(table)} (None: all), got {gain_names!r}")
        names = tuple(gain_names) if gain_names is not None else tuple(table)
        if not names:
            raise ValueError(f"gain_names must name at least one gain of {list(table)} (or be None for all), got []")
        unknown = [g for g in names if g not in table]
        if unknown:
            raise ValueError(f"gain_names {unknown} are not tunable for {base_controller}; valid: {list(table)}")
        self.ctrl, self.names, self.c, self.dt = ctrl, names, log_range(c, names), float(dt)
        if max_log_rate is not None and not (_is_num(max_log_rate) and max_log_rate > 0):
            raise ValueError(f"max_log_rate must be None (c/4) or a finite number > 0, got {max_log_rate!r}")
        self.max_log_rate = float(max_log_rate) if max_log_rate is not None else 0.25 * self.c
        self.index = np.array([table[g] for g in names], dtype=np.int64)
        self.theta0 = ctrl.p[0, self.index].copy()
        if not (_is_num(bandwidth_ratio_max) and bandwidth_ratio_max >= 1):  # 1: base gains already at the cap
            raise ValueError(f"bandwidth_ratio_max must be a finite number >= 1, got {bandwidth_ratio_max!r}")
        self.bandwidth_max = bandwidth_ratio_max * ctrl.p[0, table["k"]] / math.sqrt(ctrl.p[0, table["C"]])  # rad/s
        self._ik = names.index("k") if "k" in names else None
        self._iC = names.index("C") if "C" in names else None
        self._iL = [names.index(x) for x in ("L_u", "L_r") if x in names]
        self.log = np.zeros((ctrl.n, len(names)))

    def resize(self, n: int) -> None:
        self.log = np.zeros((n, len(self.names)))

    def reset_rows(self, rows) -> None:
        self.log[rows] = 0.0
        self.apply(rows)

    def update(self, a: np.ndarray) -> None:
        d = self.c * _clip_unit(a) - self.log
        r = self.max_log_rate
        self.log += np.minimum(np.maximum(d, -r, out=d), r, out=d)
        self.apply()

    def apply(self, rows=None) -> None:
        rows = slice(None) if rows is None else np.atleast_1d(rows)
        th = self.theta0 * np.exp(self.log[rows])
        if self._ik is not None and self._iC is not None:  # k/√C ≤ bandwidth_max  ⇒  C ≥ (k/bw)²
            th[:, self._iC] = np.maximum(th[:, self._iC], (th[:, self._ik] / self.bandwidth_max) ** 2)
        for j in self._iL:  # L·dt ≤ 0.5
            th[:, j] = np.minimum(th[:, j], 0.5 / self.dt)
        if isinstance(rows, slice):
            self.ctrl.p[:, self.index] = th
        else:
            self.ctrl.p[np.ix_(rows, self.index)] = th

    def theta(self) -> np.ndarray:
        """Current gain values (n, k), after the constraints."""
        return self.ctrl.p[:, self.index].copy()

    def log_rate(self, before: np.ndarray) -> np.ndarray:
        """Mean |Δ log θ| / c per row since ``before`` (the ``gain_rate`` reward term's measure)."""
        k = self.log.shape[1]  # np.add.reduce(·, axis=1) / k is how ndarray.mean computes it (the same bits)
        if isinstance(self.c, float):  # one range for every gain: the round-1 expression, bit for bit
            return np.add.reduce(np.abs(self.log - before), axis=1) / k / self.c
        return np.add.reduce(np.abs(self.log - before) / self.c, axis=1) / k

    def set_fixed(self, a: np.ndarray) -> None:
        """Jump (no rate limit) to the fixed multipliers θ0·exp(c·a) of ``a`` (n, k) in [-1, 1] and apply them."""
        self.log[:] = self.c * np.clip(a, -1.0, 1.0)
        self.apply()


_SIG_SCALE = ("psi_e", "ue", "ve", "re", "s1", "s2", "d_hat_u", "d_hat_r", "d_hat_v")


@njit(cache=True, error_model="numpy")
def _gain_observation(meas, ref, sig, cols, scale, sat_frac, tail, L, U, out):
    """Rows of the observation (see the module docstring); ``cols[j]`` is the column of ``sig`` holding
    the j-th entry of ``_SIG_SCALE`` (−1: the controller has no such signal, the entry is 0)."""
    for i in range(meas.shape[0]):
        ex, ey = meas[i, 0] - ref[i, 0], meas[i, 1] - ref[i, 1]
        c, s = math.cos(meas[i, 2]), math.sin(meas[i, 2])
        out[i, 0] = (c * ex + s * ey) / L
        out[i, 1] = (-s * ex + c * ey) / L
        out[i, 2] = math.log10(math.hypot(ex, ey) / L + 1e-4) / 4.0
        for j in range(cols.shape[0]):
            out[i, 3 + j] = sig[i, cols[j]] * scale[j] if cols[j] >= 0 else 0.0
        out[i, 12], out[i, 13], out[i, 14] = meas[i, 3] / U, meas[i, 4] / U, meas[i, 5] * L / U
        out[i, 15], out[i, 16] = sat_frac[i, 0], sat_frac[i, 1]
        for j in range(tail.shape[1]):
            out[i, NOBS_BASE + j] = tail[i, j]
        for j in range(out.shape[1]):
            x = out[i, j]
            out[i, j] = min(max(x, -OBS_CLIP), OBS_CLIP) if math.isfinite(x) else 0.0


@functools.lru_cache(maxsize=64)
def _observation_constants(names: tuple, L: float, U: float, tmu: float, tmr: float):
    """Signal columns and scales of the observation for one controller and vessel (read-only arrays)."""
    cols = np.array([names.index(k) if k in names else -1 for k in _SIG_SCALE], dtype=np.int64)
    scale = np.array([1.0 / math.pi, 1 / U, 1 / U, L / U, 1 / U, L / U, 1 / tmu, 1 / tmr, 1 / tmu])
    cols.flags.writeable = scale.flags.writeable = False
    return cols, scale


def gain_observation(meas, ref, sig, names, sat_frac, tail, vessel) -> np.ndarray:
    """The gain tuner's observation (n, 17 + k) from the measurement and reference (n, 6), the controller's
    signal matrix ``sig`` (n, m) with column names ``names`` (``Controller.sig``, ``Controller.SIGNALS``),
    saturation fractions (n, 2) and the tail (log θ / c, or the last residual action); see the module
    docstring. Non-finite entries become 0."""
    L, U = vessel.length, vessel.u_design
    cols, scale = _observation_constants(tuple(names), L, U, *vessel.tau_max)
    out = np.empty((meas.shape[0], NOBS_BASE + tail.shape[1]))
    f = np.ascontiguousarray
    _gain_observation(f(meas), f(ref), f(sig), cols, scale, f(sat_frac), f(tail), float(L), float(U), out)
    return out


ACC_MAX = 1e20  # cap of each per-decision sum (all are >= 0): with weights <= MAX_WEIGHT rewards stay finite


# ---------------------------------------------------------------------------------------------- opt-in options
OBSERVATIONS = ("default", "extended")
REWARD_BASELINES = (None, "twin")


def _resolve_base_gains(base_gains, base_controller: str) -> dict:
    """``base_gains`` → {gain name: value} (empty: the controller's defaults). "tuned" reads
    ``agents/pretrained/tuned_gains.json`` (:func:`agents.tuned.load_tuned`), a str/Path any such file, a
    mapping is used as given."""
    if base_gains is None:
        return {}
    if isinstance(base_gains, (str, Path)):
        from .tuned import TUNED_PATH, load_tuned

        path = TUNED_PATH if base_gains == "tuned" else Path(base_gains)
        try:
            record = load_tuned(path)
            gains, trained_on = record["gains"], record.get("base_controller", base_controller)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"base_gains={base_gains!r}: cannot read tuned gains from {path}: {exc}") from None
        if trained_on != base_controller:
            raise ValueError(
                f"base_gains={base_gains!r}: {path} holds gains of {trained_on!r}, not of base_controller "
                f"{base_controller!r}"
            )
    elif isinstance(base_gains, dict):
        gains = base_gains
    else:
        raise ValueError(
            f"base_gains must be None, 'tuned', a path to a tuned-gains JSON or a dict, got {base_gains!r}"
        )
    if not isinstance(gains, dict) or not all(isinstance(k, str) and _is_num(v) and v > 0 for k, v in gains.items()):
        raise ValueError(f"base_gains must map gain names to finite numbers > 0, got {gains!r}")
    return {k: float(v) for k, v in gains.items()}


def _make_base_controller(base_controller: str, vessel, overrides: dict, base_gains: dict):
    import controllers

    try:
        return controllers.make(base_controller, vessel, **{**overrides, **base_gains})
    except (TypeError, ValueError) as exc:
        if not base_gains:
            raise
        raise ValueError(f"base_gains {sorted(base_gains)} are not valid {base_controller} gains: {exc}") from None


def _bandwidth_ratio(base_controller: str, vessel, overrides: dict, ctrl, ratio_max: float) -> float:
    """The ratio to the base gains' k/√C that keeps the cap at ``ratio_max`` × the *default* bandwidth."""
    import controllers
    from controllers import guidance as g

    ref = controllers.make(base_controller, vessel, **overrides)
    bw_default = ref.p[0, g.P_K] / math.sqrt(ref.p[0, g.P_C])
    bw_base = ctrl.p[0, g.P_K] / math.sqrt(ctrl.p[0, g.P_C])
    return max(1.0, ratio_max * bw_default / bw_base)  # base gains tuned onto the cap: 1 (k only with C)


def _check_base_gains_feasible(schedule: GainSchedule) -> None:
    """At a = 0 the schedule must leave the base gains as they are (else "a = 0 is the base controller" fails)."""
    p = schedule.ctrl.p
    before = p[:, schedule.index].copy()
    schedule.apply()
    after = p[:, schedule.index]
    if not np.array_equal(before, after):
        bad = [n for j, n in enumerate(schedule.names) if before[0, j] != after[0, j]]
        raise ValueError(
            f"base_gains violate the stability constraints (k/√C ≤ bandwidth cap, L·dt ≤ 0.5): {bad} would be changed"
        )


def base_controller_of(base_controller: str, vessel, overrides: dict, base_gains):
    """The controller a schedule acts on, written once for the env and the deployed RL-SMC: (controller, the
    resolved base gains {name: value}, empty for its defaults). ``base_gains`` as in :func:`_resolve_base_gains`."""
    gains = _resolve_base_gains(base_gains, base_controller)
    ctrl = _make_base_controller(base_controller, vessel, overrides, gains)
    return ctrl, gains


def base_ratio(base_controller: str, vessel, overrides: dict, ctrl, gains: dict, ratio_max: float) -> float:
    """The bandwidth-cap ratio of a schedule on ``ctrl`` with base gains ``gains``: the cap stays ``ratio_max`` ×
    the *default* k/√C (§3.9, a physical limit of the guidance, not of the base vector); no base gains: ratio_max."""
    return _bandwidth_ratio(base_controller, vessel, overrides, ctrl, ratio_max) if gains else ratio_max


def decision_grid(dt: float, n_steps: int, action_period: float) -> tuple[int, int]:
    """(control steps per decision, decisions per episode) of a ``n_steps``-step episode at ``dt`` [s]."""
    substeps = max(1, int(round(action_period / dt)))
    return substeps, int(math.ceil(n_steps / substeps))


# Extended observation (``observation="extended"``): entries after the tail, see the module docstring.
WAVE_SRC = (9, 10, 14, 13)  # base entries d̂_u/τu_max, d̂_r/τr_max, r·L/U, v/U whose wave-frequency level is tracked
WAVE_TAU = 20.0  # [s] time constant of the slow mean (high-pass) and of the mean square
PREVIEW = (5.0, 15.0)  # preview horizons in units of L/U (the vessel's time constant; 4.3 s and 13 s, paper vessel)
N_EXTENDED = len(WAVE_SRC) + 2 * len(PREVIEW) + 1


@serial_kernel
def _preview(pp, t, horizons, length, speed_ref, out):
    """Reference curvature κ·L and speed / U at t + h for each horizon h [s] (:func:`path_eval`, read-only)."""
    nh = horizons.shape[0]
    for i in range(pp.shape[0]):
        for j in range(nh):
            _, _, dx, dy, ddx, ddy = path_eval(pp, i, t[i] + horizons[j])
            v = math.sqrt(dx * dx + dy * dy)
            kappa = (dx * ddy - dy * ddx) / (v * v * v) * length if v > 1e-9 else 0.0
            out[i, j] = kappa
            out[i, nh + j] = v / speed_ref


def measured_position_error(meas: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """|p_meas − p_ref| [m] per row: the position error a scheduler knows (the true one without sensor noise)."""
    ex, ey = meas[:, 0] - ref[:, 0], meas[:, 1] - ref[:, 1]
    return np.sqrt(ex * ex + ey * ey)


class ExtendedObservation:
    """The running estimates of the extended observation, one row per vessel, updated once per decision.

    Written once for the training env (:class:`GainTuningCore`) and the deployed controller
    (:class:`agents.rl_smc.RLSMC`): each call gets the observation array ``obs`` (n, ≥ ``off`` + N_EXTENDED) whose
    base entries are filled and whose tail it writes, the position error ``epos`` [m] (n,), the time since the
    episode started ``t`` [s] (n,) and the rows' path parameters ``pp`` (for the preview). ``horizon`` [s] is the
    training episode's length (T in the module docstring: the time-since-convergence scale)."""

    def __init__(self, n: int, vessel, action_period: float, horizon: float, off: int):
        self.off = off
        self.src = np.array(WAVE_SRC)
        self.period = float(action_period)
        self.alpha = 1.0 - math.exp(-self.period / WAVE_TAU)
        self.mean = np.zeros((n, len(WAVE_SRC)))
        self.ms = np.zeros((n, len(WAVE_SRC)))
        self.length, self.speed = float(vessel.length), float(vessel.u_design)
        self.horizons = np.array(PREVIEW) * self.length / self.speed
        self.conv = self.length / 32.0  # [m] converged: e_p < L/32
        self.since = np.full(n, -1.0)  # [s] time since convergence (−1: not converged)
        self.t_scale = 0.5 * float(horizon)  # [s]
        self._prev = np.zeros((n, 2 * len(PREVIEW)))

    def reset_rows(self, r, obs: np.ndarray, epos: np.ndarray, t: np.ndarray, pp: np.ndarray) -> None:
        """Start the estimates of rows ``r`` (an index array) from their first observation."""
        self.mean[r] = obs[r][:, self.src]
        self.ms[r] = 0.0
        self.since[r] = np.where(epos[r] < self.conv, 0.0, -1.0)
        self._write(r, obs, t, pp)

    def update(self, obs: np.ndarray, epos: np.ndarray, t: np.ndarray, pp: np.ndarray) -> None:
        """One decision later: every row's estimates, then the tail of ``obs``."""
        x = obs[:, self.src]
        a = self.alpha
        self.mean += a * (x - self.mean)
        self.ms += a * ((x - self.mean) ** 2 - self.ms)
        conv = epos < self.conv
        self.since = np.where(conv, np.where(self.since < 0, 0.0, self.since + self.period), -1.0)
        self._write(slice(None), obs, t, pp)

    def _write(self, r, obs, t, pp) -> None:
        o, nw = self.off, len(WAVE_SRC)
        out = obs[r]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, o : o + nw] = np.log10(np.sqrt(self.ms[r]) + 1e-4) / 4.0
        prev = self._prev[r]
        _preview(np.ascontiguousarray(pp[r]), np.ascontiguousarray(t[r], dtype=np.float64), self.horizons,
                 self.length, self.speed, prev)  # fmt: skip
        out[:, o + nw : o + nw + prev.shape[1]] = prev
        s = self.since[r]
        out[:, -1] = np.where(s < 0, -1.0, np.minimum(s / self.t_scale, 1.0))
        tail = out[:, o:]
        tail[~np.isfinite(tail)] = 0.0
        np.clip(tail, -OBS_CLIP, OBS_CLIP, out=tail)
        out[:, o:] = tail
        obs[r] = out


class _Twin:
    """The baseline twin of ``reward_baseline="twin"``: the same episodes (a copy of each row's generator at reset,
    so the same plant, path, sea, start and sensor noise) run with the base gains (a = 0) alongside the agent."""

    def __init__(self, core: GainTuningCore, ctrl, schedule: GainSchedule):
        n = core.n
        self.core, self.ctrl, self.schedule = core, ctrl, schedule
        self.sim = Simulator(core.scenario, n)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.loop = ClosedLoop(self.sim, ctrl, rngs=self.rngs)
        self.alive = np.zeros(n, dtype=bool)
        self.iae = np.zeros(n)
        self.terms = np.zeros((n, len(REWARD_TERMS)))

    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None) -> None:
        self.sim.reset_row(i, rng, options)
        self.rngs[i] = rng
        self.ctrl.reset_rows([i])
        self.schedule.reset_rows([i])
        self.alive[i] = True
        self.iae[i] = 0.0

    def step(self, live) -> np.ndarray:
        """One decision at the base gains; returns its reward terms. Where the twin has already ended (lost), its
        cost terms are taken as the agent's (no signal rather than one on another scale) and it adds no penalty."""
        core, w = self.core, self.core.w
        self.loop.steps(core.substeps, live)
        acc, code = self.loop.acc, self.loop.code_out
        np.minimum(acc, ACC_MAX, out=acc)
        m, L = float(core.substeps), core.vessel.length
        t = self.terms
        t[:, 0] = -w[0] * acc[:, ACC_E] / (m * L)
        t[:, 1] = -w[1] * acc[:, ACC_PREC] / m
        t[:, 2] = -w[2] * acc[:, ACC_CHAT] / (m * core.dt)
        t[:, 3] = -w[3] * acc[:, ACC_EFF] / m
        t[:, 4] = 0.0
        t[:, 5] = np.where(code != 0, -w[5], 0.0)
        dead = ~self.alive
        t[dead, :4] = core.terms[dead, :4]
        t[dead, 4:] = 0.0
        self.iae += np.where(self.alive, acc[:, ACC_E] * core.dt, 0.0)
        self.alive &= code == 0
        return t


class GainTuningCore(SimulatorLike):
    """N vessels with a batched controller in the loop, one step = one decision.

    A :class:`~usv_gym.core.SimulatorLike`, so the path-tracking envs' episode, seeding and autoreset logic
    serves this env unchanged. The plant is a :class:`~usv_gym.core.Simulator` (``sim``); each decision is one
    fused call of :class:`usv_gym.closed_loop.ClosedLoop`. It draws its own sensor noise, per control step, from
    the generator each row was reset with (``env_draws_noise = False``)."""

    env_draws_noise = False

    def __init__(
        self,
        n: int,
        scenario="random",
        base_controller: str = "aismc-ndo",
        action_period: float = 1.0,
        mode: str = "gains",
        gain_names: tuple[str, ...] | None = None,
        c: float | str | dict = DEFAULT_LOG_RANGE,
        max_log_rate: float | None = None,
        residual_bound: float = 0.2,
        bandwidth_ratio_max: float = 1.34,
        reward_tracking: float = 1.0,
        reward_precision: float = 0.02,
        reward_chattering: float = 0.5,
        chattering_surge_weight: float = 1.0,
        chattering_yaw_weight: float = 1.0,
        reward_effort: float = 0.05,
        reward_gain_rate: float = 0.0,
        reward_lost: float = 100.0,
        controller_gains: dict | None = None,
        base_gains: str | dict | None = None,
        observation: str = "default",
        reward_baseline: str | None = None,
        **scenario_overrides: Any,
    ):

        sets = _gain_sets()
        if base_controller not in sets:
            raise ValueError(f"base_controller must be one of {sorted(sets)}, got {base_controller!r}")
        if mode not in ("gains", "residual"):
            raise ValueError(f"mode must be 'gains' or 'residual', got {mode!r}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {list(OBSERVATIONS)}, got {observation!r}")
        if reward_baseline not in REWARD_BASELINES:
            raise ValueError(f"reward_baseline must be one of {list(REWARD_BASELINES)}, got {reward_baseline!r}")
        for name, val, lo in (
            ("action_period", action_period, 0.0),
            ("residual_bound", residual_bound, 0.0),
            ("bandwidth_ratio_max", bandwidth_ratio_max, 1.0),
        ):
            if not (_is_num(val) and val > lo):
                raise ValueError(f"{name} must be a finite number > {lo}, got {val!r}")
        for name, val in (
            ("reward_tracking", reward_tracking),
            ("reward_precision", reward_precision),
            ("reward_chattering", reward_chattering),
            ("reward_effort", reward_effort),
            ("reward_gain_rate", reward_gain_rate),
            ("reward_lost", reward_lost),
        ):
            if not (_is_num(val) and 0 <= val <= MAX_WEIGHT):
                raise ValueError(f"{name} must be a number in [0, {MAX_WEIGHT:g}], got {val!r}")
        for name, val in (("chattering_surge_weight", chattering_surge_weight), ("chattering_yaw_weight",
                          chattering_yaw_weight)):  # fmt: skip
            if not (_is_num(val) and 0 < val <= MAX_WEIGHT):
                raise ValueError(f"{name} must be a number in (0, {MAX_WEIGHT:g}], got {val!r}")
        self.scenario = make_scenario(scenario, **scenario_overrides)
        self.sim = Simulator(self.scenario, n)
        self.n = n
        self.vessel = self.sim.vessel
        self.dt = self.sim.dt
        self.substeps, self.n_steps = decision_grid(self.dt, self.sim.n_steps, action_period)
        self.action_period = self.substeps * self.dt
        self.mode = mode
        self.base_controller = base_controller
        overrides = dict(controller_gains or {})
        self.ctrl, self.base_gains = base_controller_of(base_controller, self.vessel, overrides, base_gains)
        self.ctrl.reset(n)
        ratio = base_ratio(base_controller, self.vessel, overrides, self.ctrl, self.base_gains, bandwidth_ratio_max)
        sched_args = (base_controller, gain_names, c, max_log_rate, ratio, self.dt)
        self.schedule = GainSchedule(self.ctrl, *sched_args)
        if self.base_gains:
            _check_base_gains_feasible(self.schedule)
        self.gain_names = self.schedule.names
        self.residual_bound = float(residual_bound)
        self.k_act = len(self.gain_names) if mode == "gains" else 2
        self.observation = observation
        self.n_extra = N_EXTENDED if observation == "extended" else 0
        self.nobs = NOBS_BASE + self.k_act + self.n_extra
        self.reward_baseline = reward_baseline
        if observation == "extended":
            self._ext = ExtendedObservation(
                n, self.vessel, self.action_period, self.n_steps * self.action_period, NOBS_BASE + self.k_act
            )
        self.twin: _Twin | None = None
        if reward_baseline == "twin":
            twin_ctrl = _make_base_controller(base_controller, self.vessel, overrides, self.base_gains)
            twin_ctrl.reset(n)
            self.twin = _Twin(self, twin_ctrl, GainSchedule(twin_ctrl, *sched_args))
        self.w = np.array(
            [reward_tracking, reward_precision, reward_chattering, reward_effort, reward_gain_rate, reward_lost],
            dtype=np.float64,
        )
        self.tau_max = np.array(self.vessel.tau_max)
        self.last_action = np.zeros((n, self.k_act))
        self.obs = np.zeros((n, self.nobs))
        self.reward = np.zeros(n)
        self.terms = np.zeros((n, len(REWARD_TERMS)))
        self.code = np.zeros(n, dtype=np.int8)
        self.sat_frac = np.zeros((n, 2))
        self.iae = np.zeros(n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self.loop = ClosedLoop(self.sim, self.ctrl, rngs=self._rngs)
        # the chattering term: w_u |Δτu|/τu_max + w_r |Δτr|/τr_max per step (1, 1: the plain sum)
        self.chattering_weights = (float(chattering_surge_weight), float(chattering_yaw_weight))
        for loop in (self.loop, None if self.twin is None else self.twin.loop):
            if loop is not None:
                loop.set_chattering_weights(*self.chattering_weights)

    # ------------------------------------------------------------------ SimulatorLike
    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None:
        if self.twin is not None:  # the twin's generator: a copy taken before the row draws its episode
            self.twin.reset_row(i, copy.deepcopy(rng), options)
        self.sim.reset_row(i, rng, options)
        self._rngs[i] = rng
        self.ctrl.reset_rows([i])
        self.schedule.reset_rows([i])
        self.last_action[i] = 0.0
        self.sat_frac[i] = 0.0
        self.iae[i] = 0.0
        self.terms[i] = 0.0
        self.reward[i] = 0.0
        self.code[i] = 0
        self._observe(np.array([i]))
        if self.n_extra:
            sim = self.sim
            epos = measured_position_error(sim.meas, sim.ref)
            self._ext.reset_rows(np.array([i]), self.obs, epos, sim.k * sim.dt, sim.pp)

    def draw_noise(self, i: int, rng: np.random.Generator) -> None:  # pragma: no cover - env_draws_noise is False
        """Nothing: the core draws its own sensor noise in :meth:`step`."""

    def step(self, action: np.ndarray, live: np.ndarray | None = None) -> None:
        """One decision: set gains (or the residual) from ``action`` (n, k) and run ``substeps`` control steps.

        Sensor noise is drawn from the generators of the ``live`` rows only (all when None): a row the
        vector env resets after this call must not consume its generator first."""
        a = _clip_unit(action)
        if self.mode == "gains":
            before = self.schedule.log.copy()
            self.schedule.update(a)
            rate = self.schedule.log_rate(before)
            residual = None
        else:
            residual = self.residual_bound * a * self.tau_max
            rate = np.abs(a - self.last_action).mean(axis=1)
        self.last_action[:] = a
        self.loop.steps(self.substeps, live, residual)
        acc, code = self.loop.acc, self.loop.code_out
        if code.any():  # the step a row ends may overflow its error sums (e.g. a far initial_state): cap them
            np.minimum(acc, ACC_MAX, out=acc)
        e_sum, prec_sum, chat, eff = acc[:, ACC_E], acc[:, ACC_PREC], acc[:, ACC_CHAT], acc[:, ACC_EFF]
        sat = acc[:, ACC_SAT_U : ACC_SAT_R + 1]
        dt, L = self.dt, self.vessel.length
        m = float(self.substeps)
        self.iae += e_sum * dt
        self.terms[:, 0] = -self.w[0] * e_sum / (m * L)
        self.terms[:, 1] = -self.w[1] * prec_sum / m
        self.terms[:, 2] = -self.w[2] * chat / (m * dt)
        self.terms[:, 3] = -self.w[3] * eff / m
        self.terms[:, 4] = -self.w[4] * rate
        self.terms[:, 5] = np.where(code != 0, -self.w[5], 0.0)
        if self.twin is not None:  # scored against the base gains on the same episode: reward = its cost − ours
            self.terms -= self.twin.step(live)
        self.reward[:] = self.terms.sum(axis=1)
        self.code[:] = code
        self.sat_frac[:] = sat / m
        self._observe(None)
        if self.n_extra:
            sim = self.sim
            self._ext.update(self.obs, measured_position_error(sim.meas, sim.ref), sim.k * sim.dt, sim.pp)

    def _observe(self, rows) -> None:
        r = slice(None) if rows is None else rows
        tail = self.schedule.log[r] / self.schedule.c if self.mode == "gains" else self.last_action[r]
        sim, ctrl = self.sim, self.ctrl
        self.obs[r, : NOBS_BASE + self.k_act] = gain_observation(
            sim.meas[r], sim.ref[r], ctrl.sig[r], ctrl.SIGNALS, self.sat_frac[r], tail, self.vessel
        )

    # -------------------------------------------------------------- info
    def info_arrays(self) -> dict:
        sim = self.sim
        info = {
            "t": sim.t,
            "state": sim.state.copy(),
            "reference": sim.ref.copy(),
            "tau": sim.tau.copy(),
            "position_error": sim.epos.copy(),
            "cross_track_error": sim.xte.copy(),
            "gains": self.schedule.theta(),
            "multipliers": np.exp(self.schedule.log),
            "iae": self.iae.copy(),
            "sea_state": sim.sea_state.copy(),
        }
        if self.twin is not None:
            info["baseline_iae"] = self.twin.iae.copy()
        return info


# the keywords of GainTuningCore itself; every other env keyword is a scenario field
CORE_KEYWORDS = frozenset(inspect.signature(GainTuningCore.__init__).parameters) - {"self", "n", "scenario_overrides"}


def _spaces(core: GainTuningCore):
    high = np.full(core.nobs, OBS_CLIP, dtype=np.float32)
    obs = spaces.Box(-high, high, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(core.k_act,), dtype=np.float32)
    return obs, act


class USVGainTuningEnv(USVPathTrackingEnv):
    """RL-SMC: PPO sets the gains of the analytic controller every ``action_period`` seconds.

    Spaces, reward and seeds: see the module docstring (:mod:`agents.gain_tuning`). Episode end as in
    ``USVPathTracking-v0`` (terminated when lost or non-finite, truncated at the horizon). ``info``
    holds ``t``, ``state``, ``reference``, ``tau``, ``position_error``, ``cross_track_error``,
    ``gains`` (current values, in the gain set's order ``env.unwrapped.gain_names``), ``multipliers``,
    ``iae`` (episode IAE so far [m·s]), ``reward_terms`` and ``sea_state``.

    ``gymnasium.make("USVGainTuning-v0", scenario="random", base_controller="aismc-ndo",
    action_period=1.0, mode="gains", base_gains=None, observation="default", reward_baseline=None,
    **scenario_fields)``; the last three are opt-in (residual on tuned gains, extended observation, twin
    baseline reward) and leave the env as it was when not given.
    """

    metadata = {"render_modes": [], "render_fps": 1}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None:
            raise ValueError("USVGainTuning-v0 does not render; render USVPathTracking-v0 instead")
        self.sim: GainTuningCore = GainTuningCore(1, **kwargs)  # a SimulatorLike: the parent's reset/step drive it
        self.scenario = self.sim.scenario
        self.render_mode = None
        self.observation_space, self.action_space = _spaces(self.core)
        self._steps = 0
        self._renderer = None
        self._track = []

    @property
    def core(self) -> GainTuningCore:
        """The simulator of this env (``sim``): plant, controller and gain schedule."""
        return self.sim

    @property
    def vessel(self):
        return self.core.vessel

    @property
    def gain_names(self) -> tuple[str, ...]:
        return self.core.gain_names

    @property
    def controller(self):
        return self.core.ctrl

    @property
    def state(self) -> np.ndarray:
        return self.core.sim.state[0].copy()

    @property
    def t(self) -> float:
        return float(self.core.sim.t[0])

    @property
    def dt(self) -> float:
        return self.core.dt

    def _info(self, with_terms: bool) -> dict:
        info = {k: (v[0] if isinstance(v, np.ndarray) else v) for k, v in self.core.info_arrays().items()}
        info["t"] = float(info["t"])
        info["position_error"] = float(info["position_error"])
        info["cross_track_error"] = float(info["cross_track_error"])
        info["iae"] = float(info["iae"])
        info["sea_state"] = int(info["sea_state"])
        info["reward_terms"] = dict(
            zip(REWARD_TERMS, self.core.terms[0].tolist() if with_terms else [0.0] * len(REWARD_TERMS))
        )
        return info


class USVGainTuningVectorEnv(USVPathTrackingVectorEnv):
    """Native vector version of ``USVGainTuning-v0`` (batched controller and plant); seeding and
    autoreset exactly as :class:`~usv_gym.vector_env.USVPathTrackingVectorEnv`."""

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        autoreset_mode: gym.vector.AutoresetMode | str = gym.vector.AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ):
        if render_mode is not None:
            raise ValueError("USVGainTuning-v0 does not render")
        try:
            mode = gym.vector.AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in gym.vector.AutoresetMode]}, got {autoreset_mode!r}"
            ) from None
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, (bool, np.bool_)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.sim: GainTuningCore = GainTuningCore(int(num_envs), **kwargs)  # a SimulatorLike
        self.scenario = self.sim.scenario
        self.num_envs = self.core.n
        self.render_mode = None
        self.metadata = {"render_modes": [], "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        from gymnasium.vector.utils import batch_space

        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = [None] * self.num_envs
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._mask = np.ones(self.num_envs, dtype=bool)

    @property
    def core(self) -> GainTuningCore:
        """The simulator of this env (``sim``): plant, controller and gain schedule."""
        return self.sim

    def _info(self, mask, reasons=None) -> dict:
        info = self.core.info_arrays()
        info["reward_terms"] = {name: self.core.terms[:, j].copy() for j, name in enumerate(REWARD_TERMS)}
        for name in REWARD_TERMS:
            info["reward_terms"]["_" + name] = mask
        for key in list(info):
            info["_" + key] = mask
        return _with_reasons(info, reasons)
