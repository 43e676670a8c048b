"""What a reference path asks of a hull (steady turns along it) and the feasible scaling of the paper's sine.

A hull steered by yaw moment alone (no sway actuator) can hold a turn of yaw rate r at ground speed U only with
the sideslip β that balances its sway row, and only inside its thrust box (:func:`steady_turn`). A reference is
*feasible* for the hull (:func:`path_demand`) when every point of it has such a steady turn with
|β| ≤ :data:`BETA_LIMIT` and forces within :data:`TAU_SHARE` of the box (headroom for the feedback).

On a hull whose heading→course response has a right-half-plane zero z (CyberShip II: the course first turns the
wrong way, :func:`course_zero`) a second limit applies: the course cannot follow a reference turning at a
frequency near z. The bound used is ω ≤ z/2, the bandwidth limit of a real RHP zero (Skogestad & Postlethwaite,
*Multivariable Feedback Control*, 2nd ed., 2005, §5.6: ω_B < z/2).

``usv_gym.paths.feasible_sine`` applies both to the paper's sine scaled to a hull (``make_path("paper-sine", vessel)``):
the paper's vessel and every hull on which the scaled sine is feasible keep it unchanged.

The same bound for paths whose curvature changes irregularly (the waypoint spline, ``RandomPath``):
:func:`yaw_rate_frequency` is the mean frequency of the path's yaw rate r_p(t) = κU_p (for the sine of small slope,
exactly its ω), and :func:`bandwidth_stretch` the factor λ ≥ 1 by which the path's geometry must be enlarged, at its
own speed, so that this frequency is at most z/2 (λ = 1 on a minimum-phase hull: the paper's vessel, the Otter).

**In a current.** In a uniform, constant current V_c the relative velocity ν_r = ν − ν_c obeys the calm-water model
(Fossen 2021, §10.3, eq. 10.145: M ν̇_r + C(ν_r)ν_r + D(ν_r)ν_r = τ), so a hull steered by a yaw moment follows the
reference only if its velocity *through the water*, w(t) = ṗ_d(t) − V_c, is itself a feasible sequence of steady
turns: speed |w|, yaw rate r_w = (w × ẇ)/|w|² with ẇ = p̈_d. :func:`path_demand` with ``current=V`` checks it for
every direction of V_c. Closed forms: the slowest speed through the water is min_t | |ṗ_d| − V | (the current along
the velocity); where a current no faster than V can match the path's ground velocity somewhere (U_min ≤ V) it stops
the hull in the water there and turns w arbitrarily fast (infeasible); a point of ground speed U and yaw rate r = κU,
with V along its velocity, needs the turn r_w = r U/(U − V) at U − V, the largest r_w at a point of zero tangential
acceleration (a sine's crest). The current a preset is sized against (:func:`design_current`) is that of the
vessel's design sea state (:func:`usv_gym.disturbances.design_sea_state`) at its scale: the mean V_c plus
:data:`CURRENT_SIGMAS` standard deviations of its Gauss–Markov speed (exceeded 2.3 % of the time by a Gaussian speed).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .._numba import python_body
from ..disturbances import Current, SeaState, design_sea_state
from ..forces import coriolis_force, damping_force
from ..vessels import VesselParams, get_vessel
from ._kernel import path_eval

__all__ = [
    "BETA_LIMIT",
    "TAU_SHARE",
    "CURRENT_SIGMAS",
    "design_current",
    "course_zero",
    "steady_turn",
    "path_demand",
    "yaw_rate_frequency",
    "bandwidth_stretch",
]

BETA_LIMIT = math.radians(45.0)  # rad, the largest steady sideslip a feasible reference may ask
TAU_SHARE = 0.8  # -, share of the τ box a feasible reference may ask (the rest is the feedback's)
CURRENT_SIGMAS = 2.0  # -, the design current: mean speed + 2 σ of the sea state's current (one-sided 97.7 %)
_N_DIRECTIONS = 360  # current directions searched for the fastest water-relative turn at each point (1°)


def _row_forces(v: VesselParams):
    """τ(ν) = C(ν)ν + D(ν)ν [N, N, N·m], the force that holds ν steady (ν̇ = 0) in calm water, from the plant's
    own Coriolis and damping equations (:mod:`usv_gym.forces`)."""
    M = v.M
    m11, m22, m23 = float(M[0, 0]), float(M[1, 1]), v.M23_sym
    cor, dmp = python_body(coriolis_force), python_body(damping_force)
    coef = v._damping_coefficients()

    def forces(u, vv, r):
        c = cor(m11, m22, m23, u, vv, r)
        d = dmp(*coef, u, vv, r)
        return c[0] + d[0], c[1] + d[1], c[2] + d[2]

    return forces


def steady_turn(vessel: VesselParams | str, U: float, r: float) -> tuple[float, float, float]:
    """The steady turn of ``vessel`` at ground speed U [m/s] and yaw rate r [rad/s] in calm water:
    (sideslip β [rad], τu [N], τr [N·m]) with ν = (U cos β, U sin β, r) and ν̇ = 0 for the full plant model
    (M, C(ν), D(ν) with every coupling term). A hull steered by yaw moment alone has no sway force, so the sway row
    fixes β; surge and yaw rows give the forces. Where no sideslip below 90° balances the sway row, β = ∓π/2 and
    the forces are NaN."""
    from scipy.optimize import brentq

    v = get_vessel(vessel)
    U, r = float(U), float(r)
    if not (math.isfinite(U) and U > 0.0 and math.isfinite(r)):
        raise ValueError(f"U must be > 0 [m/s] and r finite [rad/s], got U={U!r}, r={r!r}")
    forces = _row_forces(v)

    def sway(beta):  # sway force needed for ν̇ = 0 (must be 0: no sway actuator)
        return forces(U * math.cos(beta), U * math.sin(beta), r)[1]

    lo, hi = -0.5 * math.pi + 1e-6, 0.5 * math.pi - 1e-6
    if r == 0.0:
        beta = 0.0
    elif sway(lo) * sway(hi) > 0.0:  # no sideslip balances the sway row below 90°
        return math.copysign(0.5 * math.pi, -r), math.nan, math.nan
    else:
        beta = brentq(sway, lo, hi, xtol=1e-12)
    f = forces(U * math.cos(beta), U * math.sin(beta), r)
    return beta, float(f[0]), float(f[2])


def course_zero(vessel: VesselParams | str, U: float) -> float:
    """The zero z [rad/s] of the heading→course response χ/ψ of ``vessel`` on a straight leg at speed U [m/s]
    (linear sway model, pure yaw moment): m22 v̇ = −d22 v − (M11 U − Y_r) r gives
    χ/ψ = (1 + (τ_v − K_β)s)/(1 + τ_v s) with τ_v = m22/d22, K_β = (M11 U − Y_r)/(d22 U), so for K_β > τ_v the zero
    z = d22 U / (M11 U − Y_r − m22 U) is in the right half plane; ∞ otherwise (minimum phase)."""
    v = get_vessel(vessel)
    _, m22, _, _, d22, _ = v.nominal_diagonal()
    den = float(v.M[0, 0]) * U - v.Y_r - m22 * U
    return d22 * U / den if den > 0.0 and d22 > 0.0 else math.inf


def design_current(vessel: VesselParams | str) -> float:
    """V [m/s]: the current speed ``vessel``'s preset paths must stay feasible against (:func:`path_demand`): the
    mean speed of the current of its design sea state (:func:`usv_gym.disturbances.design_sea_state`; the env's
    :class:`~usv_gym.disturbances.SeaState`, Froude-scaled for a model) plus :data:`CURRENT_SIGMAS` × its speed's
    standard deviation."""
    v = get_vessel(vessel)
    (cur,) = (p for p in SeaState(design_sea_state(v)).parts(v, 0.0) if isinstance(p, Current))
    return cur.speed + CURRENT_SIGMAS * cur.speed_std


def _through_water(vx, vy, ax, ay, V: float):
    """Candidate water-relative references at each point of the ground reference (ṗ_d = (vx, vy), p̈_d = (ax, ay))
    in a current of speed V [m/s] in any direction: (speed |w| [m/s], yaw rate r_w [rad/s]) of shape (n, 3), for the
    current along the velocity (the slowest through the water; r_w = r U/(U − V) in closed form), against it (the
    fastest, the surge demand) and in the direction that turns w fastest on a 1° grid (w = ṗ_d − V_c)."""
    U = np.hypot(vx, vy)
    cross = vx * ay - vy * ax  # ṗ_d × p̈_d = r U²
    with np.errstate(divide="ignore", invalid="ignore"):
        r_along = cross / (U * (U - V))  # w ∥ ṗ_d: |w| = |U − V|, w × ẇ = (1 − V/U) ṗ_d × p̈_d
        r_against = cross / (U * (U + V))
    th = np.linspace(0.0, 2.0 * np.pi, _N_DIRECTIONS, endpoint=False)[None, :]
    wx, wy = vx[:, None] - V * np.cos(th), vy[:, None] - V * np.sin(th)
    w2 = wx * wx + wy * wy
    with np.errstate(divide="ignore", invalid="ignore"):
        rg = (wx * ay[:, None] - wy * ax[:, None]) / w2
    j = np.argmax(np.where(np.isfinite(rg), np.abs(rg), np.inf), axis=1)
    k = np.arange(len(U))
    W = np.stack([np.abs(U - V), U + V, np.sqrt(w2[k, j])], axis=1)
    R = np.stack([r_along, r_against, rg[k, j]], axis=1)
    return W, R


def path_demand(vessel: VesselParams | str, pp: np.ndarray, horizon: float, n: int = 400, current: float = 0.0) -> dict:
    """What the packed path ``pp`` asks of ``vessel``: the steady turn (:func:`steady_turn`) at each of ``n`` times
    in [0, ``horizon``] s of the reference (speed U_p, curvature κ, yaw rate r = κ U_p). Returns the extremes
    ``U_min``, ``U_max`` [m/s], ``beta_max`` [rad] (π/2 when no sideslip balances a turn), ``r_max`` [rad/s],
    ``tau_u_max`` [N], ``tau_r_max`` [N·m] (NaN where no steady turn exists) and ``feasible``: every steady turn
    exists with |β| ≤ BETA_LIMIT and |τ| ≤ TAU_SHARE of the box.

    With ``current`` V > 0 [m/s] the turns are those of the velocity through the water in a current of speed V from
    any direction (module docstring): ``W_min``, ``W_max`` are the slowest and fastest speed through the water,
    ``r_max`` the fastest water-relative turn, the forces and β those of the worst direction at each point, and the
    reference is infeasible where U_min ≤ V (a current of speed ≤ V and the right direction stops the hull in the
    water). A slower current asks less: the turn r U/(U − V) at the slowest points and the speed U + V through the
    water at the fastest grow with V.
    ``current=0`` is the calm-water demand (``W_min``, ``W_max`` = ``U_min``, ``U_max``)."""
    v = get_vessel(vessel)
    pp2 = np.asarray(pp, dtype=np.float64).reshape(1, -1)
    if not (n >= 2 and math.isfinite(horizon) and horizon > 0.0):
        raise ValueError(f"n must be >= 2 and horizon > 0 [s], got n={n!r}, horizon={horizon!r}")
    V = float(current)
    if not (math.isfinite(V) and V >= 0.0):
        raise ValueError(f"current must be a finite speed >= 0 [m/s], got {current!r}")
    ref = np.array([path_eval(pp2, 0, float(t)) for t in np.linspace(0.0, horizon, int(n))])
    vx, vy, ax, ay = ref[:, 2], ref[:, 3], ref[:, 4], ref[:, 5]
    Up = np.hypot(vx, vy)
    rr = (vx * ay - vy * ax) / np.maximum(Up, 1e-12) ** 2  # r = κ U_p
    if V == 0.0:
        W, R = Up, rr
    else:
        W, R = (a.ravel() for a in _through_water(vx, vy, ax, ay, V))
        if Up.min() <= V:  # a current of speed ≤ V stops the hull in the water (else |w| ≥ U_min − V > 0)
            nan = math.nan
            return {"U_min": float(Up.min()), "U_max": float(Up.max()), "W_min": 0.0, "W_max": float(Up.max() + V),
                    "beta_max": 0.5 * math.pi, "r_max": math.inf, "tau_u_max": nan, "tau_r_max": nan,
                    "feasible": False}  # fmt: skip
    turns = np.array([steady_turn(v, max(a, 1e-9), b) for a, b in zip(W, R, strict=True)])
    beta, tu, tr = turns[:, 0], turns[:, 1], turns[:, 2]
    tu_box, tr_box = v.tau_max
    ok = bool(
        np.all(np.isfinite(tr))
        and np.max(np.abs(beta)) <= BETA_LIMIT
        and np.max(np.abs(tu)) <= TAU_SHARE * tu_box
        and np.max(np.abs(tr)) <= TAU_SHARE * tr_box
    )
    return {
        "U_min": float(Up.min()),
        "U_max": float(Up.max()),
        "W_min": float(W.min()),
        "W_max": float(W.max()),
        "beta_max": float(np.max(np.abs(beta))),
        "r_max": float(np.max(np.abs(R))),
        "tau_u_max": float(np.nanmax(np.abs(tu))) if np.any(np.isfinite(tu)) else math.nan,
        "tau_r_max": float(np.nanmax(np.abs(tr))) if np.any(np.isfinite(tr)) else math.nan,
        "feasible": ok,
    }


def _yaw_rate(pp: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r_p [rad/s], U_p [m/s]) of the packed path at the times t: r_p = (ẋ ÿ − ẏ ẍ)/U_p² = κ U_p."""
    pp2 = np.asarray(pp, dtype=np.float64).reshape(1, -1)
    ref = np.array([path_eval(pp2, 0, float(ti)) for ti in t])
    vx, vy, ax, ay = ref[:, 2], ref[:, 3], ref[:, 4], ref[:, 5]
    U = np.hypot(vx, vy)
    return (vx * ay - vy * ax) / np.maximum(U, 1e-12) ** 2, U


def yaw_rate_frequency(pp: np.ndarray, t_end: float, n: int = 2001) -> tuple[float, float]:
    """(ω_r [rad/s], Ū_p [m/s]) of the packed path ``pp`` over [0, ``t_end``] s: the mean (Rice) frequency of its yaw
    rate, ω_r = √(mean ṙ_p² / mean (r_p − r̄_p)²), and its mean speed. For a sine x = Ut, y = A sin ωt of small slope
    (Aω ≪ U) r_p = −(Aω²/U) sin ωt, so ω_r = ω, the frequency :func:`usv_gym.paths.feasible_sine` holds below z/2;
    a circle (constant r_p) gives 0. ṙ_p by central differences on ``n`` points."""
    if not (int(n) >= 3 and math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"n must be >= 3 and t_end > 0 [s], got n={n!r}, t_end={t_end!r}")
    t = np.linspace(0.0, float(t_end), int(n))
    r, U = _yaw_rate(pp, t)
    var = float(np.mean((r - r.mean()) ** 2))
    if var <= 1e-12 * max(float(np.mean(r * r)), 1e-300):  # constant yaw rate (a circle, a line)
        return 0.0, float(U.mean())
    return math.sqrt(float(np.mean(np.gradient(r, t) ** 2)) / var), float(U.mean())


def bandwidth_stretch(vessel: VesselParams | str, pp: np.ndarray, t_end: float) -> float:
    """The factor λ ≥ 1 by which the geometry of the path ``pp`` (its span [0, ``t_end``] s) must be enlarged, at the
    same speed, so that its yaw rate's mean frequency (:func:`yaw_rate_frequency`) is at most half the course zero z
    of ``vessel`` at the path's mean speed (:func:`course_zero`; the bound ω ≤ z/2 of the module docstring):
    λ = max(1, 2 ω_r / z). Enlarging a path by λ at the same speed stretches its time by λ, so ω_r falls by exactly λ
    and z is unchanged. 1 on a minimum-phase hull (z = ∞)."""
    v = get_vessel(vessel)
    w, U = yaw_rate_frequency(pp, t_end)
    z = course_zero(v, U) if U > 0.0 else math.inf
    if not math.isfinite(z) or w == 0.0:
        return 1.0
    return max(1.0, 2.0 * w / z)


def current_margin(
    vessel: VesselParams | str, pp: np.ndarray, horizon: float, current: float | None = None, n: int = 400
) -> dict:
    """The current margin of the packed path ``pp`` on ``vessel`` over [0, ``horizon``] s: how its slowest reference
    speed compares with the current speed V [m/s] (default: the vessel's design current, :func:`design_current`),
    and whether the reference stays a feasible sequence of steady turns *through the water* against a current of
    speed V from any direction (:func:`path_demand` with ``current=V``; module docstring, "In a current").

    Returns ``current`` (V), ``U_min`` (the slowest ground speed of the reference [m/s]), ``margin`` = U_min − V
    [m/s] (≤ 0: a current of speed V along the path stops the hull in the water there), ``speed_ratio`` = U_min/V
    (∞ for V = 0), the through-water extremes of :func:`path_demand` (``W_min``, ``r_max``, ``beta_max``,
    ``tau_u_max``, ``tau_r_max``), ``calm_feasible`` (the same check with no current) and ``feasible``: margin > 0,
    the steady turns through the water exist with |β| ≤ :data:`BETA_LIMIT` and ask at most :data:`TAU_SHARE` of
    the τ box, in calm water and in the current."""
    v = get_vessel(vessel)
    if current is not None and (isinstance(current, bool) or not isinstance(current, numbers.Real)):
        raise ValueError(f"current must be a finite speed >= 0 [m/s] or None, got {current!r}")
    V = design_current(v) if current is None else float(current)
    if not (math.isfinite(V) and V >= 0.0):
        raise ValueError(f"current must be a finite speed >= 0 [m/s], got {current!r}")
    calm = path_demand(v, pp, horizon, n)
    wet = path_demand(v, pp, horizon, n, current=V) if V > 0.0 else calm
    margin = calm["U_min"] - V
    out = {k: wet[k] for k in ("W_min", "r_max", "beta_max", "tau_u_max", "tau_r_max")}
    out.update(
        current=V,
        U_min=calm["U_min"],
        margin=margin,
        speed_ratio=calm["U_min"] / V if V > 0.0 else math.inf,
        calm_feasible=calm["feasible"],
        feasible=bool(margin > 0.0 and calm["feasible"] and wet["feasible"]),
    )
    return out


__all__.append("current_margin")
