"""Time-parameterised reference paths: (x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d)(t) and the signed cross-track distance.

Every path is a frozen, validated configuration with ``sample(rng, vessel) -> packed vector`` (the
random generator is the only one that draws), ``reference(t)`` and ``cross_track(x, y)``. The
equations are in :mod:`usv_gym.paths._kernel`, shared with the env.

Presets scaled to a vessel (:func:`make_path`): the paper's line and sine are written for a reference
vessel — the paper's (L_p = 32 m, U_p = 10 m/s) unless a scenario names another — and, for another
vessel, scaled in length by L/L_ref and in speed by U_design/U_ref (so time stretches by the ratio of the
two), with the scenario's :class:`~usv_gym.scaling.Scaling`. The scaled sine is then made feasible for the
hull (:func:`feasible_sine`, :mod:`usv_gym.paths.feasibility`): unchanged where it already is (the paper's
vessel), faster and flatter on a hull whose course answers the wrong way first (CyberShip II). By the same bound
(the path's yaw rate below half the course zero, :func:`~usv_gym.paths.feasibility.bandwidth_stretch`) the
waypoint preset and ``RandomPath`` are enlarged on such a hull (unchanged on the paper's vessel and the Otter).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..scaling import Scaling
from ..vessels import VesselParams, get_vessel
from ._kernel import (
    KIND_HARMONIC,
    KIND_SPLINE,
    NH,
    NPP,
    NSEG,
    PP_BREAKS,
    PP_COEF,
    PP_H,
    PP_KIND,
    PP_NSEG,
    nearest,
    nearest_global,
    path_eval,
)
from .feasibility import TAU_SHARE, bandwidth_stretch, course_zero, design_current, path_demand

__all__ = [
    "NPP",
    "Path",
    "HarmonicPath",
    "Line",
    "Sine",
    "Circle",
    "WaypointSpline",
    "RandomPath",
    "make_path",
    "path_scale",
    "PATH_NAMES",
    "reference_batch",
    "feasible_sine",
]

_N_PERIOD = 257  # points per period of the sine in feasible_sine (crests and zero crossings among them)


def _num(name, value, lo=None, lo_open=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    return v


def reference_batch(pp: np.ndarray, t) -> np.ndarray:
    """Reference (len(t), 6) for one packed path at the times t."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    pp2 = np.asarray(pp, dtype=np.float64).reshape(1, -1)
    return np.array([path_eval(pp2, 0, float(ti)) for ti in t])


class Path:
    """Base class of all paths."""

    name = "path"

    def sample(self, rng: np.random.Generator | None = None, vessel: VesselParams | None = None) -> np.ndarray:
        """The packed parameter vector (deterministic paths ignore ``rng`` and ``vessel``)."""
        return self._pack()

    def _pack(self) -> np.ndarray:
        raise NotImplementedError

    def reference(self, t) -> np.ndarray:
        """(6,) at a scalar t, or (n, 6) for an array of times: (x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d)."""
        out = reference_batch(self._pack(), t)
        return out[0] if np.ndim(t) == 0 else out

    def cross_track(self, x: float, y: float, s0: float | None = None, t_max: float = 1e4) -> float:
        """Signed distance [m] of (x, y) to the geometric path (positive to the left of travel).

        With ``s0`` the nearest point is searched locally from curve parameter s0 (as the env does);
        without, globally over s ∈ [0, t_max].
        """
        pp = self._pack()[None, :]
        if s0 is None:
            return float(nearest_global(pp, 0, float(x), float(y), 0.0, float(t_max), 4000)[1])
        return float(nearest(pp, 0, float(x), float(y), float(s0), 50)[1])


@dataclass(frozen=True)
class HarmonicPath(Path):
    """x_d = x0 + v_x t + Σ A sin(ω t + φ), y_d likewise; up to 3 terms per axis as (A [m], ω [rad/s], φ [rad])."""

    x0: float = 0.0  # m
    vx: float = 0.0  # m/s
    y0: float = 0.0  # m
    vy: float = 0.0  # m/s
    x_terms: tuple = ()
    y_terms: tuple = ()
    name = "harmonic"

    def __post_init__(self):
        for f in ("x0", "vx", "y0", "vy"):
            _num(f"{type(self).__name__}.{f}", getattr(self, f))
        for f in ("x_terms", "y_terms"):
            terms = tuple(tuple(float(v) for v in term) for term in getattr(self, f))
            if len(terms) > NH or any(len(term) != 3 for term in terms):
                raise ValueError(f"{f} must hold at most {NH} (A, omega, phi) triples, got {getattr(self, f)!r}")
            for term in terms:
                for v in term:
                    _num(f, v)
            object.__setattr__(self, f, terms)

    def _pack(self):
        pp = np.zeros(NPP)
        pp[PP_KIND] = KIND_HARMONIC
        pp[PP_H : PP_H + 4] = self.x0, self.vx, self.y0, self.vy
        for axis, terms in enumerate((self.x_terms, self.y_terms)):
            for j, (a, w, ph) in enumerate(terms):
                o = PP_H + 4 + 3 * NH * axis + 3 * j
                pp[o : o + 3] = a, w, ph
        return pp

    def scaled(self, length: float, speed: float) -> HarmonicPath:
        """Lengths × ``length``, speeds × ``speed`` (so time × length/speed)."""
        rate = speed / length

        def sc(terms):
            return tuple((a * length, w * rate, ph) for a, w, ph in terms)

        return HarmonicPath(
            self.x0 * length, self.vx * speed, self.y0 * length, self.vy * speed, sc(self.x_terms), sc(self.y_terms)
        )


def Line(start=(0.0, 0.0), velocity=(10.0, 1.0)) -> HarmonicPath:
    """A straight line p_d(t) = start + velocity·t (paper: start (0, 0), velocity (10, 1) m/s)."""
    return HarmonicPath(float(start[0]), float(velocity[0]), float(start[1]), float(velocity[1]))


def Sine(speed: float = 1.0, amplitude: float = 100.0, omega: float = 0.03) -> HarmonicPath:
    """x_d = speed·t, y_d = amplitude·sin(omega·t) (paper: 1 m/s, 100 m, 0.03 rad/s)."""
    return HarmonicPath(0.0, float(speed), 0.0, 0.0, (), ((float(amplitude), float(omega), 0.0),))


def Circle(
    center=(0.0, 0.0), radius: float = 100.0, speed: float = 5.0, phase: float = 0.0, counterclockwise: bool = True
) -> HarmonicPath:
    """A circle of ``radius`` [m] travelled at ``speed`` [m/s], starting at angle ``phase`` [rad]."""
    _num("Circle.radius", radius, 0.0, lo_open=True)
    _num("Circle.speed", speed, 0.0, lo_open=True)
    w = (1.0 if counterclockwise else -1.0) * speed / radius
    # x = cx + R cos(wt + φ) = cx + R sin(wt + φ + π/2);  y = cy + R sin(wt + φ)
    return HarmonicPath(
        float(center[0]), 0.0, float(center[1]), 0.0, ((radius, w, phase + 0.5 * math.pi),), ((radius, w, phase),)
    )


def _spline_pack(waypoints: np.ndarray, speed: float, t0: float = 0.0) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    wp = np.asarray(waypoints, dtype=float)
    chord = np.hypot(*np.diff(wp, axis=0).T)
    t = t0 + np.concatenate([[0.0], np.cumsum(chord)]) / speed
    # Clamped ends: start and finish along the first/last chord at the requested speed.
    d0 = (wp[1] - wp[0]) / chord[0] * speed
    d1 = (wp[-1] - wp[-2]) / chord[-1] * speed
    n = len(t) - 1
    pp = np.zeros(NPP)
    pp[PP_KIND] = KIND_SPLINE
    pp[PP_NSEG] = n
    pp[PP_BREAKS : PP_BREAKS + n + 1] = t
    # both axes in one spline (one banded solve with two right-hand sides: the same coefficients as one spline per
    # axis, bitwise on this project's machines, at a quarter of the time)
    c = CubicSpline(t, wp, bc_type=((1, d0), (1, d1))).c  # (4, n, 2): highest power first
    # segment j, axis a: its 4 coefficients, lowest power first, at PP_COEF + (2 j + a)·4
    pp[PP_COEF : PP_COEF + 8 * n].reshape(n, 2, 4)[:] = c[::-1].transpose(1, 2, 0)
    return pp


@dataclass(frozen=True)
class WaypointSpline(Path):
    """A C² cubic spline through waypoints [m], timed by chord length at ``speed`` [m/s].

    Parameterised by time t_i = (cumulative chord)/speed, with clamped end tangents, so the speed
    along it is close to ``speed``; beyond the last waypoint it continues straight.
    """

    waypoints: tuple = ((0.0, 0.0), (100.0, 0.0), (200.0, 100.0))
    speed: float = 5.0  # m/s
    name = "waypoints"

    def __post_init__(self):
        wp = np.asarray(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2 or not 2 <= len(wp) <= NSEG + 1:
            raise ValueError(f"WaypointSpline.waypoints must be 2 to {NSEG + 1} (x, y) pairs, got shape {wp.shape}")
        if not np.all(np.isfinite(wp)):
            raise ValueError("WaypointSpline.waypoints must be finite")
        if np.any(np.hypot(*np.diff(wp, axis=0).T) <= 0):
            raise ValueError("WaypointSpline.waypoints must not repeat consecutive points")
        _num("WaypointSpline.speed", self.speed, 0.0, lo_open=True)
        object.__setattr__(self, "waypoints", tuple(map(tuple, wp.tolist())))

    def _pack(self):
        return _spline_pack(np.asarray(self.waypoints), self.speed)


@dataclass(frozen=True)
class RandomPath(Path):
    """Seeded random smooth paths for training: a spline through random waypoints.

    From the start (0, 0) along a random initial course, each leg has length ``leg`` (in vessel
    lengths) and turns by a uniform angle within ±``max_turn``; the speed is uniform in
    ``speed_range`` × the vessel's design speed. Enough legs to cover ``duration`` seconds.

    With ``hull_feasible`` (default) the drawn waypoints are enlarged about the start by
    :func:`~usv_gym.paths.feasibility.bandwidth_stretch` for the vessel it is sampled for: on a hull whose course
    answers the wrong way first (CyberShip II) the path's yaw rate must stay below half the course zero, as the paper
    sine's does (:func:`feasible_sine`); on a minimum-phase hull (the paper's vessel, the Otter) nothing changes.
    The generator draws the same numbers either way.
    """

    leg: float = 8.0  # vessel lengths
    max_turn: float = math.radians(50.0)  # rad
    speed_range: tuple[float, float] = (0.5, 1.0)  # × u_design
    duration: float = 400.0  # s at the paper vessel's time scale (scaled by Scaling.from_paper(vessel))
    hull_feasible: bool = True  # enlarge the legs where the hull's course zero asks (bandwidth_stretch)
    name = "random"

    def __post_init__(self):
        _num("RandomPath.leg", self.leg, 0.0, lo_open=True)
        _num("RandomPath.max_turn", self.max_turn, 0.0)
        lo, hi = (float(v) for v in self.speed_range)
        if not 0.0 < lo <= hi:
            raise ValueError(f"RandomPath.speed_range must satisfy 0 < low <= high, got {self.speed_range!r}")

    def sample(self, rng: np.random.Generator | None = None, vessel: VesselParams | None = None) -> np.ndarray:
        if rng is None:
            raise ValueError("RandomPath.sample needs a numpy Generator (rng)")
        vessel = get_vessel(vessel or "paper")
        speed = vessel.u_design * rng.uniform(*self.speed_range)
        leg = self.leg * vessel.length
        length_s, speed_s = path_scale(vessel)
        total = speed * self.duration * length_s / speed_s
        n_legs = int(min(NSEG, max(2, math.ceil(total / leg) + 1)))
        course = rng.uniform(-math.pi, math.pi)
        pts = [np.zeros(2)]
        for _ in range(n_legs):
            pts.append(pts[-1] + leg * np.array([math.cos(course), math.sin(course)]))
            course += rng.uniform(-self.max_turn, self.max_turn)
        pts = np.array(pts)
        pp = _spline_pack(pts, speed)
        if self.hull_feasible and math.isfinite(course_zero(vessel, speed)):
            lam = bandwidth_stretch(vessel, pp, float(pp[PP_BREAKS + n_legs]))
            if lam > 1.0:
                pp = _spline_pack(pts * lam, speed)
        return pp

    def _pack(self):
        raise ValueError("RandomPath has no fixed realisation; call sample(rng, vessel)")


@functools.lru_cache(maxsize=64)
def feasible_sine(
    vessel: VesselParams, speed: float, amplitude: float, omega: float, current: float | None = None
) -> tuple[float, float]:
    """(speed [m/s], amplitude [m]) of the sine x_d = speed·t, y_d = amplitude·sin(omega·t) made feasible for
    ``vessel`` in a current of speed ``current`` [m/s] from any direction (default: the vessel's design current,
    :func:`~usv_gym.paths.feasibility.design_current`; 0 = calm water only), its period 2π/omega (the scenario's time
    scale) kept. Feasible: every point of the reference, and of its velocity through the water in the current, is a
    steady turn inside the box (:func:`~usv_gym.paths.feasibility.path_demand`).

    1. speed: on a hull with a right-half-plane course zero, raised to the lowest speed U with z(U) ≥ 2·omega
       (:func:`~usv_gym.paths.feasibility.course_zero`; the bound of :mod:`usv_gym.paths.feasibility`),
       the amplitude growing with it (the shape kept);
    2. speed against the current: where the sine is not feasible in the current, raised further, the amplitude of
       step 1 kept, to the lowest speed at which it is (bisection; up to the cruise speed ``u_design``). The
       crests are the sine's slowest points: with the current along them the hull crosses them at U − V through the
       water and must turn its velocity r U/(U − V), so only speed cures a current as fast as the crests;
    3. amplitude: the largest value ≤ the amplitude of step 1 (the sine's shape kept where it is
       feasible), whose fastest point is at most the hull's cruise speed ``u_design``, at which the reference is
       feasible over a period, by bisection.

    The sine comes back unchanged where it is feasible as given (the paper's vessel)."""
    from scipy.optimize import brentq

    v = get_vessel(vessel)
    speed, amplitude, omega = float(speed), float(amplitude), float(omega)
    if not (speed > 0.0 and amplitude >= 0.0 and omega > 0.0):
        raise ValueError(
            f"need speed > 0 [m/s], amplitude >= 0 [m], omega > 0 [rad/s]; got {speed!r}, {amplitude!r}, {omega!r}"
        )
    V = design_current(v) if current is None else float(current)
    if not (math.isfinite(V) and V >= 0.0):
        raise ValueError(f"current must be a finite speed >= 0 [m/s], got {current!r}")
    period = 2.0 * math.pi / omega

    def ok(U, A):
        return path_demand(v, Sine(U, A, omega).sample(), period, _N_PERIOD, current=V)["feasible"]

    def cruise(U):  # the fastest point (the zero crossings, U √(1 + (A ω/U)²)) at most the hull's cruise speed: the
        # rest of the box, up to the top speed, is the along-track feedback's (a faster sine left CyberShip II's surge
        # no room to catch up)
        return U * math.sqrt(max((v.u_design / U) ** 2 - 1.0, 0.0)) / omega

    U = speed
    u_box = v.steady_speed(TAU_SHARE * v.tau_max[0])  # the fastest steady speed inside the box
    if course_zero(v, U) < 2.0 * omega:
        if course_zero(v, u_box) < 2.0 * omega:
            U = u_box
        else:
            U = brentq(lambda x: course_zero(v, x) - 2.0 * omega, speed, u_box, xtol=1e-9)
    A1 = amplitude if U == speed else amplitude * U / speed
    u_hi = min(u_box, v.u_design)  # step 2's bracket: up to the cruise speed (a straight line there at u_design)
    if V > 0.0 and U < u_hi and not ok(U, min(A1, cruise(U))) and ok(u_hi, min(A1, cruise(u_hi))):
        lo, hi = U, u_hi
        while hi - lo > 1e-6 * hi:  # the lowest feasible speed, to 1e-6 of it
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ok(mid, min(A1, cruise(mid))) else (mid, hi)
        U = hi
    A_top = min(A1, cruise(U))
    if ok(U, A_top):
        return U, A_top
    lo, hi = 0.0, A_top
    for _ in range(30):  # to 1e-9 of the cap
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(U, mid) else (lo, mid)
    return U, lo


_WAYPOINTS = ((0, 0), (10, 0), (20, 5), (20, 15), (10, 20), (0, 15), (5, 5), (15, 0))  # × L, the waypoint preset


@functools.lru_cache(maxsize=64)
def _waypoint_stretch(vessel: VesselParams, speed: float) -> float:
    """λ of :func:`~usv_gym.paths.feasibility.bandwidth_stretch` for the waypoint preset on ``vessel`` at ``speed``."""
    if not math.isfinite(course_zero(vessel, speed)):
        return 1.0
    pp = WaypointSpline(tuple(map(tuple, np.array(_WAYPOINTS, dtype=float) * vessel.length)), speed).sample()
    return bandwidth_stretch(vessel, pp, float(pp[PP_BREAKS + int(pp[PP_NSEG])]))


def path_scale(vessel: VesselParams) -> tuple[float, float]:
    """(length, speed) scale factors from the paper's vessel to ``vessel`` (:meth:`Scaling.from_paper`)."""
    sc = Scaling.from_paper(vessel)
    return sc.length, sc.speed


PATH_NAMES = ("paper-line", "paper-sine", "circle", "waypoints", "random")


def make_path(spec, vessel: VesselParams, scaling: Scaling | None = None) -> Path:
    """A path from a preset name (scaled to ``vessel``) or a Path instance (used as given).

    The paper's two paths are carried to ``vessel`` by ``scaling`` (a scenario passes its own, from its
    reference vessel, so that the path and the initial state agree); without it, from the paper's vessel.
    """
    if isinstance(spec, Path):
        return spec
    if scaling is None:
        scaling = Scaling.from_paper(vessel)
    elif scaling.vessel != vessel:
        raise ValueError(f"scaling must end at the path's vessel {vessel.name!r}, got one to {scaling.vessel.name!r}")
    ls, us = scaling.length, scaling.speed
    L, U = vessel.length, vessel.u_design
    if spec == "paper-line":
        return Line((0.0, 0.0), (10.0, 1.0)).scaled(ls, us)
    if spec == "paper-sine":  # scaled, then made feasible for the hull (unchanged where it already is)
        sine = Sine(1.0, 100.0, 0.03).scaled(ls, us)
        speed, (amp, omega, _) = sine.vx, sine.y_terms[0]
        speed2, amp2 = feasible_sine(vessel, speed, amp, omega)
        return sine if (speed2, amp2) == (speed, amp) else Sine(speed2, amp2, omega)
    if spec == "circle":
        return Circle((0.0, 0.0), radius=10.0 * L, speed=0.6 * U, phase=-0.5 * math.pi)
    if spec == "waypoints":  # enlarged where the hull's course zero asks (1 on a minimum-phase hull)
        pts = np.array(_WAYPOINTS, dtype=float) * L
        lam = _waypoint_stretch(vessel, 0.6 * U)
        return WaypointSpline(tuple(map(tuple, pts if lam == 1.0 else pts * lam)), speed=0.6 * U)
    if spec == "random":
        return RandomPath()
    raise ValueError(f"path must be a Path instance or one of {PATH_NAMES}, got {spec!r}")
