"""Named scenario presets: vessel, path, disturbance, initial state, horizon, actuator and reward settings.

A :class:`Scenario` is a frozen, validated configuration; every field can be overridden by a keyword
to ``gymnasium.make("USVPathTracking-v0", scenario=..., **fields)``.

Numbers that depend on the vessel's size (initial state, horizon, steady window, paper disturbance, and
the paper's two paths) are written for ``reference_vessel`` (the paper's vessel for the presets) and
scaled to the chosen vessel by one :class:`~usv_gym.scaling.Scaling` (:attr:`Scenario.scaling`):
lengths by L/L_ref, speeds by U_design/U_ref, times by their ratio, forces by τ_max.

Presets:

``"paper-line"``  the paper's §4 straight line x_d = 10t, y_d = t; X0 = (40, 20, 0, 0, 0, 0); 200 s.
``"paper-sine"``  the paper's curve x_d = t, y_d = 100 sin 0.03t; X0 = (25, 0, 0, 0, 0, 0.5); 300 s.
                  Both with the paper's sinusoidal disturbance on the paper's vessel.
``"random"``      training distribution: random smooth path, sea state 0–5, random initial offset
                  of 0.5–3 vessel lengths and heading error ≤ 45°, ±20 % plant mismatch on M and D; 300 s.
``"robustness"``  the paper's sine with sea state 4 and ±20 % mismatch: a harder benchmark than the paper's.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from dataclasses import dataclass, fields

import numpy as np

from .disturbances import DISTURBANCE_NAMES, Disturbance
from .paths import PATH_NAMES, Path
from .scaling import Scaling
from .vessels import VESSELS, VesselParams, get_vessel

__all__ = ["PAPER_SCENARIOS", "Scenario", "SCENARIOS", "get_scenario", "make_scenario"]


def _bad(name, value, allowed):
    return ValueError(f"{name} must be {allowed}, got {value!r}")


def _is_num(x) -> bool:
    """A finite real number: Python or numpy ints and floats (not bools), small enough for a float."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:  # an int beyond the float range
        return False


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_))


def _plain(x):
    """numpy scalars as Python numbers (the fields are documented as int / float)."""
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return x


# Bounds of the fields that would otherwise overflow to non-finite observations or rewards.
DT_MIN = 1e-9  # s: smallest control period (the soak tests cover 1e-9 to 1 s)
MAX_STEPS = 1e12  # horizon / dt: beyond this an episode could never end, and step counts lose precision
MAX_OFFSET = 1e4  # vessel lengths: largest random initial offset
MAX_SPEED = 10.0  # × reference speed: largest random initial speed
MAX_WEIGHT = 1e6  # reward weights: keeps every reward finite even in float32 (SB3)
# which names of usv_gym.disturbances.make_disturbance read the sea state
_SEA_STATE_PARTS = ("sea-state", "current", "wind", "waves")


_SEQ_FIELDS = {
    "sea_state_range": 2,
    "paper_amplitudes": 3,
    "initial_state": 6,
    "initial_offset": 2,
    "initial_speed": 2,
    "actuator_rate": 2,
    "sensor_noise": 6,
}
_OPTIONAL = ("initial_state", "actuator_rate", "sensor_noise")


@dataclass(frozen=True)
class Scenario:
    """Everything that defines an episode. Units: SI (m, s, rad, N, N·m).

    Validated on construction: a bad value raises ``ValueError`` naming the field and its range;
    numbers may be Python or numpy scalars (stored as Python ones), sequences tuples, lists or 1-D
    arrays. Fields that could overflow into non-finite observations or rewards are bounded: ``dt`` in
    [1e-9, 1] s, at most 1e12 steps per episode, ``initial_offset`` <= 1e4 vessel lengths,
    ``initial_speed`` <= 10 × the reference speed, ``sensor_noise`` <= (10 L, 10 L, π, 10 U, 10 U,
    10 U/L) (beyond which the observation saturates at its clip anyway), reward weights <= 1e6.
    ``sea_state`` is read only by the ``"sea-state"``, ``"current"``, ``"wind"`` and ``"waves"``
    disturbances: a value other than the default 3 (or None, random) with any other disturbance gives
    a ``UserWarning`` naming both fields, since it would have no effect.
    """

    name: str = "custom"
    vessel: str | VesselParams = "paper"
    path: str | Path = "paper-line"
    disturbance: str | Disturbance | tuple = "paper"  # name, "a+b", tuple of names, or a Disturbance
    sea_state: int | None = 3  # 0..6; None = drawn from sea_state_range at each reset
    sea_state_range: tuple[int, int] = (0, 5)
    paper_amplitudes: tuple[float, float, float] = (1e4, 1e2, 1e3)  # N, N, N·m (for the reference vessel)
    initial_state: tuple | None = None  # (x, y, ψ, u, v, r) for the reference vessel; None = random
    initial_offset: tuple[float, float] = (0.5, 3.0)  # vessel lengths (random initial state)
    initial_heading_error: float = math.pi / 4  # rad, max |ψ0 − χ_d(0)| (random initial state)
    initial_speed: tuple[float, float] = (0.0, 1.0)  # × reference speed (random initial state)
    horizon: float = 200.0  # s, for the reference vessel
    dt: float = 0.05  # s, control period = integration step
    steady_from: float = 100.0  # s, start of the steady window for metrics (reference vessel)
    actuator_lag: float = 0.0  # s, first-order lag time constant (0 = off)
    actuator_rate: tuple[float, float] | None = None  # (N/s, N·m/s) rate limits; None = off
    sensor_noise: tuple | None = None  # std of (x, y, ψ, u, v, r) measurement noise [m, m, rad, m/s, m/s, rad/s]
    model_mismatch: float = 0.0  # plant M and D scaled by independent factors in 1 ± this, per reset
    lost_distance: float = 20.0  # vessel lengths: position error beyond this ends the episode
    reward_tracking: float = 1.0  # weight on position error / L
    reward_effort: float = 0.01  # weight on mean (τ/τ_max)²
    reward_smoothness: float = 0.1  # weight on mean (Δτ/τ_max)²
    reward_lost: float = 100.0  # penalty when the episode terminates
    reference_vessel: str = "paper"  # vessel the size-dependent numbers above are written for

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise _bad("name", self.name, "a string")
        for nm, n in _SEQ_FIELDS.items():  # a scalar, string or mapping where a tuple belongs: ValueError
            val = getattr(self, nm)
            if val is None:
                continue
            if not isinstance(val, (list, tuple, np.ndarray)) or getattr(val, "ndim", 1) != 1 or len(val) != n:
                raise _bad(nm, val, f"a sequence of {n} numbers" + (" or None" if nm in _OPTIONAL else ""))
            object.__setattr__(self, nm, tuple(_plain(x) for x in val))
        for f in fields(self):  # numpy scalars are numbers: store them as the Python ones
            object.__setattr__(self, f.name, _plain(getattr(self, f.name)))
        if not isinstance(self.vessel, VesselParams) and not (isinstance(self.vessel, str) and self.vessel in VESSELS):
            raise _bad("vessel", self.vessel, f"a VesselParams or one of {sorted(VESSELS)}")
        if not (isinstance(self.reference_vessel, str) and self.reference_vessel in VESSELS):
            raise _bad("reference_vessel", self.reference_vessel, f"one of {sorted(VESSELS)}")
        if not isinstance(self.path, Path) and not (isinstance(self.path, str) and self.path in PATH_NAMES):
            raise _bad("path", self.path, f"a usv_gym.paths.Path or one of {PATH_NAMES}")
        names = ()
        if not isinstance(self.disturbance, Disturbance):
            names = self.disturbance.split("+") if isinstance(self.disturbance, str) else self.disturbance
            if not isinstance(names, (list, tuple)) or any(
                not isinstance(n, str) or n not in DISTURBANCE_NAMES for n in names
            ):
                raise _bad(
                    "disturbance",
                    self.disturbance,
                    f"a Disturbance or names from {DISTURBANCE_NAMES} (joined with '+')",
                )
        if self.sea_state is not None and not (_is_int(self.sea_state) and 0 <= self.sea_state <= 6):
            raise _bad("sea_state", self.sea_state, "an integer in 0..6 or None (random)")
        lo, hi = self.sea_state_range
        if not (_is_int(lo) and _is_int(hi) and 0 <= lo <= hi <= 6):
            raise _bad("sea_state_range", self.sea_state_range, "(low, high) integers with 0 <= low <= high <= 6")
        if len(self.paper_amplitudes) != 3 or not all(_is_num(a) and a >= 0 for a in self.paper_amplitudes):
            raise _bad("paper_amplitudes", self.paper_amplitudes, "3 finite numbers >= 0 (N, N, N*m)")
        if self.initial_state is not None:
            st = tuple(self.initial_state)
            if len(st) != 6 or not all(_is_num(x) for x in st):
                raise _bad("initial_state", self.initial_state, "6 finite numbers (x, y, psi, u, v, r) or None")
            object.__setattr__(self, "initial_state", tuple(float(x) for x in st))
        for nm, (a, b), top, unit in (
            ("initial_offset", self.initial_offset, MAX_OFFSET, "vessel lengths"),
            ("initial_speed", self.initial_speed, MAX_SPEED, "x reference speed"),
        ):
            if not (_is_num(a) and _is_num(b) and 0 <= a <= b <= top):
                raise _bad(nm, (a, b), f"(low, high) with 0 <= low <= high <= {top:g} ({unit})")
        if not (_is_num(self.initial_heading_error) and 0 <= self.initial_heading_error <= math.pi):
            raise _bad("initial_heading_error", self.initial_heading_error, "a number in [0, pi] rad")
        if not (_is_num(self.dt) and DT_MIN <= self.dt <= 1.0):
            raise _bad("dt", self.dt, f"a number in [{DT_MIN:g}, 1] s")
        top = MAX_STEPS * self.dt / self.scales[2]  # horizon is written for the reference vessel
        if not (_is_num(self.horizon) and self.dt <= self.horizon <= top):
            raise _bad("horizon", self.horizon, f"a number in [dt, {MAX_STEPS:g} steps] = [{self.dt}, {top:g}] s")
        if not (_is_num(self.steady_from) and self.steady_from >= 0):
            raise _bad("steady_from", self.steady_from, "a number >= 0 s (a window beyond the horizon is empty)")
        if not (_is_num(self.actuator_lag) and self.actuator_lag >= 0):
            raise _bad("actuator_lag", self.actuator_lag, "a number >= 0 s (0 = off)")
        if self.actuator_rate is not None and (
            len(self.actuator_rate) != 2 or not all(_is_num(x) and x > 0 for x in self.actuator_rate)
        ):
            raise _bad("actuator_rate", self.actuator_rate, "None or (tau_u_rate > 0 [N/s], tau_r_rate > 0 [N*m/s])")
        if self.sensor_noise is not None:
            ves = self.vessel_params
            L, U = ves.length, ves.u_design
            # Beyond these the noisy observation entry saturates at its clip (±10) anyway; far beyond, the
            # measurement would overflow.
            top = (10 * L, 10 * L, math.pi, 10 * U, 10 * U, 10 * U / L)
            if not all(_is_num(x) and 0 <= x <= m for x, m in zip(self.sensor_noise, top)):
                raise _bad(
                    "sensor_noise",
                    self.sensor_noise,
                    "None or 6 standard deviations (x, y, psi, u, v, r) in [0, (10 L, 10 L, pi, 10 U, 10 U, 10 U/L)]"
                    f" = [0, ({', '.join(f'{m:.4g}' for m in top)})] for this vessel",
                )
        if not (_is_num(self.model_mismatch) and 0 <= self.model_mismatch < 1):
            raise _bad("model_mismatch", self.model_mismatch, "a number in [0, 1)")
        if not (_is_num(self.lost_distance) and self.lost_distance > 0):
            raise _bad("lost_distance", self.lost_distance, "a number > 0 (vessel lengths)")
        for nm in ("reward_tracking", "reward_effort", "reward_smoothness", "reward_lost"):
            if not (_is_num(getattr(self, nm)) and 0 <= getattr(self, nm) <= MAX_WEIGHT):
                raise _bad(nm, getattr(self, nm), f"a number in [0, {MAX_WEIGHT:g}]")
        if isinstance(self.disturbance, Disturbance) or not any(n in _SEA_STATE_PARTS for n in names):
            if self.sea_state != 3:  # the default is silent: the paper presets leave it at 3
                level = "random (sea_state=None)" if self.sea_state is None else f"sea_state={self.sea_state}"
                warnings.warn(
                    f"{level} has no effect with disturbance={self.disturbance!r}: only the disturbances "
                    f"{_SEA_STATE_PARTS} read the sea state (use e.g. disturbance='sea-state')",
                    UserWarning,
                    stacklevel=_stacklevel(),
                )

    # ---------------------------------------------------------------------------- scaling
    @property
    def vessel_params(self) -> VesselParams:
        return get_vessel(self.vessel)

    @property
    def scaling(self) -> Scaling:
        """The :class:`~usv_gym.scaling.Scaling` from ``reference_vessel`` to the vessel: what every
        size-dependent number of the scenario (including the paper's paths) is carried by."""
        return Scaling.of(self)

    @property
    def scales(self) -> tuple[float, float, float]:
        """(length, speed, time) factors from the reference vessel to the chosen vessel."""
        return self.scaling.factors

    @property
    def horizon_s(self) -> float:
        """Horizon [s] for the chosen vessel."""
        return self.horizon * self.scales[2]

    @property
    def steady_from_s(self) -> float:
        return self.steady_from * self.scales[2]

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.horizon_s / self.dt)))

    def scaled_initial_state(self) -> tuple | None:
        if self.initial_state is None:
            return None
        return self.scaling.state(self.initial_state)

    def scaled_paper_amplitudes(self) -> tuple[float, float, float]:
        return self.scaling.forces(self.paper_amplitudes)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed; unknown names raise ValueError listing the valid ones."""
        valid = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown}; valid fields: {sorted(valid)}")
        return dataclasses.replace(self, **changes)


def _stacklevel() -> int:
    """The stack level of the first frame outside this package and Gymnasium (where the user's call is)."""
    import sys

    f, level = sys._getframe(1), 1
    while f.f_back is not None and (
        f.f_globals.get("__name__", "").startswith(("usv_gym", "gymnasium", "dataclasses", "agents.gain"))
        or f.f_code.co_filename == "<string>"  # the dataclass's generated __init__
    ):
        f, level = f.f_back, level + 1
    return level


PAPER_SCENARIOS = ("paper-line", "paper-sine")  # the paper's own two set-ups (its Table 2)

SCENARIOS: dict[str, Scenario] = {
    "paper-line": Scenario(
        name="paper-line",
        path="paper-line",
        disturbance="paper",
        initial_state=(40.0, 20.0, 0.0, 0.0, 0.0, 0.0),
        horizon=200.0,
        steady_from=100.0,
    ),
    "paper-sine": Scenario(
        name="paper-sine",
        path="paper-sine",
        disturbance="paper",
        initial_state=(25.0, 0.0, 0.0, 0.0, 0.0, 0.5),
        horizon=300.0,
        steady_from=100.0,
    ),
    "random": Scenario(
        name="random",
        path="random",
        disturbance="sea-state",
        sea_state=None,
        sea_state_range=(0, 5),
        initial_state=None,
        horizon=300.0,
        steady_from=100.0,
        model_mismatch=0.2,
    ),
    "robustness": Scenario(
        name="robustness",
        path="paper-sine",
        disturbance="sea-state",
        sea_state=4,
        initial_state=(25.0, 0.0, 0.0, 0.0, 0.0, 0.5),
        horizon=300.0,
        steady_from=100.0,
        model_mismatch=0.2,
    ),
}


def get_scenario(scenario: str | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str) and scenario in SCENARIOS:
        return SCENARIOS[scenario]
    raise ValueError(f"scenario must be a Scenario or one of {sorted(SCENARIOS)}, got {scenario!r}")


def make_scenario(scenario: str | Scenario = "paper-line", **overrides) -> Scenario:
    """A preset (or Scenario) with keyword overrides applied and validated."""
    sc = get_scenario(scenario)
    return sc.replace(**overrides) if overrides else sc
