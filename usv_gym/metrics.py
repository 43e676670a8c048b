"""Tracking metrics (docs/control_design.md §5): pure functions of logged signals at a fixed control period.

Conventions: ``t`` (K+1,) sample instants [s]; ``e`` (K+1,) position error e_p = ‖p − p_d‖ [m];
``tau`` (K, 2) applied (τu [N], τr [N·m]) over [t_k, t_k+1]. The steady window is t ≥ ``steady_from``.
RMSE = sqrt(mean e²); IAE = Σ e·dt; convergence time t_c = min{t : e(τ) < threshold ∀ τ ∈ [t, T]}
(∞ if never); chattering index CI = (1/T) Σ |τ_{k+1} − τ_k| / τ_max per channel [1/s] (depends on dt:
compare at one control period); control effort = mean |τ| per channel [N, N·m].

Lost episodes (terminated before the horizon) are results, not errors: every metric covers the samples that
exist. When the episode ended before ``steady_from`` the steady window is empty and the steady-window
metrics (:data:`STEADY_METRICS`: ``rmse_ss``, ``iae_ss``, ``xte_ss``) are NaN — not computed over the
transient, which would report a diverging run as a "steady" error. An episode lost after ``steady_from``
has its steady metrics over [steady_from, end], which includes the divergence. Callers that average
metrics must exclude NaN explicitly and say how many they excluded (``evaluate.py`` does).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "rmse",
    "iae",
    "rms",
    "convergence_time",
    "chattering_index",
    "control_effort",
    "steady_mask",
    "summarize",
    "METRIC_NAMES",
    "cross_track_rmse",
    "along_track_speed_error",
    "path_following_summary",
    "STEADY_METRICS",
]

METRIC_NAMES = (
    "rmse",
    "iae",
    "rmse_ss",
    "iae_ss",
    "xte_ss",
    "t_conv",
    "chattering_u",
    "chattering_r",
    "effort_u",
    "effort_r",
)
# NaN when the steady window is empty (an episode lost before steady_from)
STEADY_METRICS = ("rmse_ss", "iae_ss", "xte_ss")


def _vec(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    return a


def rms(x) -> float:
    """Root mean square of the samples."""
    a = _vec(x, "x")
    return float(np.sqrt(np.mean(a * a)))


def rmse(e) -> float:
    """RMSE [m] of the position-error samples e (§5)."""
    return rms(e)


def iae(e, dt: float) -> float:
    """IAE [m·s] = Σ e_k·dt (rectangle rule at the control period, §5)."""
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 [s], got {dt!r}")
    return float(np.sum(np.abs(_vec(e, "e"))) * dt)


def steady_mask(t, steady_from: float, allow_empty: bool = False) -> np.ndarray:
    """Samples of the steady window t ≥ steady_from; an empty window raises unless ``allow_empty``."""
    t = _vec(t, "t")
    m = t >= steady_from - 1e-9
    if not m.any() and not allow_empty:
        raise ValueError(f"steady_from = {steady_from} s is after the last sample t = {t[-1]} s")
    return m


def convergence_time(t, e, threshold: float = 1.0) -> float:
    """t_c [s] = min{t : e(τ) < threshold for all later samples}; ``inf`` if the last sample is not below it."""
    t, e = _vec(t, "t"), _vec(e, "e")
    if t.shape != e.shape:
        raise ValueError(f"t and e must have the same shape, got {t.shape} and {e.shape}")
    if not threshold > 0.0:
        raise ValueError(f"threshold must be > 0 [m], got {threshold!r}")
    above = np.flatnonzero(~(e < threshold))  # NaN counts as not converged
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return math.inf if last == e.size - 1 else float(t[last + 1])


def chattering_index(tau, tau_max, duration: float) -> np.ndarray:
    """CI per channel [1/s] = (1/T) Σ |τ_{k+1} − τ_k| / τ_max: the fraction of actuator range traversed per second."""
    tau = np.asarray(tau, dtype=np.float64)
    if tau.ndim != 2 or tau.shape[0] < 1:
        raise ValueError(f"tau must have shape (K, channels), got {tau.shape}")
    if not duration > 0.0:
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    tmax = np.asarray(tau_max, dtype=np.float64).reshape(-1)
    if tmax.size != tau.shape[1] or np.any(tmax <= 0):
        raise ValueError(f"tau_max must hold {tau.shape[1]} positive limits, got {tau_max!r}")
    return np.abs(np.diff(tau, axis=0)).sum(axis=0) / tmax / duration


def control_effort(tau) -> np.ndarray:
    """Mean |τ| per channel over the run [N, N·m]."""
    tau = np.asarray(tau, dtype=np.float64)
    if tau.ndim != 2 or tau.shape[0] < 1:
        raise ValueError(f"tau must have shape (K, channels), got {tau.shape}")
    return np.mean(np.abs(tau), axis=0)


def summarize(trajectory, steady_from: float | None = None, threshold: float = 1.0) -> dict[str, float]:
    """All §5 metrics of a :class:`usv_gym.Trajectory` (or any object with ``t``, ``position_error``,
    ``cross_track_error``, ``tau``, ``tau_max``, ``dt``) as a dict with the keys :data:`METRIC_NAMES`.

    ``steady_from`` [s] defaults to the trajectory's own ``steady_from``; ``threshold`` [m] is the
    convergence threshold (1 m for the paper's vessel; scale it with the hull for other vessels).
    A trajectory that ends before ``steady_from`` (a lost episode) gets NaN for :data:`STEADY_METRICS`
    and every other metric over the samples it has (see the module docstring).
    """
    tr = trajectory
    t, e, xte = _vec(tr.t, "t"), _vec(tr.position_error, "position_error"), _vec(tr.cross_track_error, "xte")
    dt = float(tr.dt)
    ts = float(getattr(tr, "steady_from", 0.0) if steady_from is None else steady_from)
    m = steady_mask(t, ts, allow_empty=True)
    nan = math.nan
    duration = float(t[-1] - t[0])
    ci = chattering_index(tr.tau, tr.tau_max, duration)
    eff = control_effort(tr.tau)
    return {
        "rmse": rmse(e),
        "iae": iae(e[:-1], dt) if e.size > 1 else 0.0,
        "rmse_ss": rmse(e[m]) if m.any() else nan,
        "iae_ss": (iae(e[m][:-1], dt) if m.sum() > 1 else 0.0) if m.any() else nan,
        "xte_ss": rms(xte[m]) if m.any() else nan,
        "t_conv": convergence_time(t, e, threshold),
        "chattering_u": float(ci[0]),
        "chattering_r": float(ci[1]),
        "effort_u": float(eff[0]),
        "effort_r": float(eff[1]),
    }


# ---- path-following metrics (guidance="los"): the geometric and the dynamic task separately ---------------
def cross_track_rmse(xte, mask=None) -> float:
    """RMS [m] of the signed cross-track distance to the geometric path (the path-following error),
    optionally over the samples ``mask`` (e.g. :func:`steady_mask`)."""
    x = _vec(xte, "xte")
    return rms(x if mask is None else x[np.asarray(mask, dtype=bool)])


def along_track_speed_error(state, reference) -> np.ndarray:
    """Along-track speed error [m/s] per sample: the vessel's ground velocity projected on the path tangent
    at the reference point, minus the path speed, U·cos(χ − χ_p) − U_p (the speed-assignment error).

    ``state`` (K, 6) = (x, y, ψ, u, v, r), ``reference`` (K, 6) = (x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d)."""
    st = np.asarray(state, dtype=np.float64)
    rf = np.asarray(reference, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] != 6 or rf.shape != st.shape:
        raise ValueError(f"state and reference must both have shape (K, 6), got {st.shape} and {rf.shape}")
    c, s = np.cos(st[:, 2]), np.sin(st[:, 2])
    xdot = st[:, 3] * c - st[:, 4] * s  # η̇ = R(ψ) ν
    ydot = st[:, 3] * s + st[:, 4] * c
    up = np.hypot(rf[:, 2], rf[:, 3])
    with np.errstate(invalid="ignore", divide="ignore"):
        along = np.where(up > 0.0, (xdot * rf[:, 2] + ydot * rf[:, 3]) / up, np.hypot(xdot, ydot))
    return along - up


def path_following_summary(trajectory, steady_from: float | None = None) -> dict[str, float]:
    """Path-following metrics of a :class:`usv_gym.Trajectory` over its steady window: ``xte_rmse_ss`` [m]
    (cross-track RMS) and ``speed_err_rms_ss`` [m/s] (RMS of :func:`along_track_speed_error`)."""
    tr = trajectory
    t = _vec(tr.t, "t")
    m = steady_mask(t, float(getattr(tr, "steady_from", 0.0) if steady_from is None else steady_from))
    du = along_track_speed_error(tr.state, tr.reference)
    return {"xte_rmse_ss": cross_track_rmse(tr.cross_track_error, m), "speed_err_rms_ss": rms(du[m])}
