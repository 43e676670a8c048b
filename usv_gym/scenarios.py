"""Named scenario presets: vessel, path, disturbance, initial state, horizon, actuator and reward settings.

A :class:`Scenario` is a frozen, validated configuration; every field can be overridden by a keyword
to ``gymnasium.make("USVPathTracking-v0", scenario=..., **fields)``.

Numbers that depend on the vessel's size (initial state, horizon, steady window, paper disturbance)
are written for ``reference_vessel`` (the paper's vessel for the presets) and scaled to the chosen
vessel: lengths by L/L_ref, speeds by U_design/U_ref, times by their ratio, forces by τ_max.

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
from dataclasses import dataclass, fields

from .disturbances import DISTURBANCE_NAMES, Disturbance
from .paths import PATH_NAMES, Path
from .vessels import VESSELS, VesselParams, get_vessel

__all__ = ["Scenario", "SCENARIOS", "get_scenario", "make_scenario"]


def _bad(name, value, allowed):
    return ValueError(f"{name} must be {allowed}, got {value!r}")


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))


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
    """Everything that defines an episode. Units: SI (m, s, rad, N, N·m)."""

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
        for nm, n in _SEQ_FIELDS.items():  # a scalar or string where a tuple belongs: ValueError, not TypeError
            val = getattr(self, nm)
            if val is not None and (isinstance(val, (str, bytes)) or not hasattr(val, "__len__") or len(val) != n):
                raise _bad(nm, val, f"a sequence of {n} numbers" + (" or None" if nm in _OPTIONAL else ""))
        if not isinstance(self.vessel, VesselParams) and self.vessel not in VESSELS:
            raise _bad("vessel", self.vessel, f"a VesselParams or one of {sorted(VESSELS)}")
        if self.reference_vessel not in VESSELS:
            raise _bad("reference_vessel", self.reference_vessel, f"one of {sorted(VESSELS)}")
        if not isinstance(self.path, Path) and self.path not in PATH_NAMES:
            raise _bad("path", self.path, f"a usv_gym.paths.Path or one of {PATH_NAMES}")
        if not isinstance(self.disturbance, Disturbance):
            names = self.disturbance.split("+") if isinstance(self.disturbance, str) else self.disturbance
            if not isinstance(names, (list, tuple)) or any(n not in DISTURBANCE_NAMES for n in names):
                raise _bad(
                    "disturbance",
                    self.disturbance,
                    f"a Disturbance or names from {DISTURBANCE_NAMES} (joined with '+')",
                )
        if self.sea_state is not None and (
            isinstance(self.sea_state, bool) or not isinstance(self.sea_state, int) or not 0 <= self.sea_state <= 6
        ):
            raise _bad("sea_state", self.sea_state, "an integer in 0..6 or None (random)")
        lo, hi = self.sea_state_range
        if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi <= 6):
            raise _bad("sea_state_range", self.sea_state_range, "(low, high) integers with 0 <= low <= high <= 6")
        if len(self.paper_amplitudes) != 3 or not all(_is_num(a) and a >= 0 for a in self.paper_amplitudes):
            raise _bad("paper_amplitudes", self.paper_amplitudes, "3 finite numbers >= 0 (N, N, N*m)")
        if self.initial_state is not None:
            st = tuple(self.initial_state)
            if len(st) != 6 or not all(_is_num(x) for x in st):
                raise _bad("initial_state", self.initial_state, "6 finite numbers (x, y, psi, u, v, r) or None")
            object.__setattr__(self, "initial_state", tuple(float(x) for x in st))
        for nm, (a, b) in (("initial_offset", self.initial_offset), ("initial_speed", self.initial_speed)):
            if not (_is_num(a) and _is_num(b) and 0 <= a <= b):
                raise _bad(nm, (a, b), "(low, high) with 0 <= low <= high")
        if not (_is_num(self.initial_heading_error) and 0 <= self.initial_heading_error <= math.pi):
            raise _bad("initial_heading_error", self.initial_heading_error, "a number in [0, pi] rad")
        if not (_is_num(self.dt) and 0 < self.dt <= 1.0):
            raise _bad("dt", self.dt, "a number in (0, 1] s")
        if not (_is_num(self.horizon) and self.horizon >= self.dt):
            raise _bad("horizon", self.horizon, f"a number >= dt = {self.dt} s")
        if not (_is_num(self.steady_from) and self.steady_from >= 0):
            raise _bad("steady_from", self.steady_from, "a number >= 0 s (a window beyond the horizon is empty)")
        if not (_is_num(self.actuator_lag) and self.actuator_lag >= 0):
            raise _bad("actuator_lag", self.actuator_lag, "a number >= 0 s (0 = off)")
        if self.actuator_rate is not None and (
            len(self.actuator_rate) != 2 or not all(_is_num(x) and x > 0 for x in self.actuator_rate)
        ):
            raise _bad("actuator_rate", self.actuator_rate, "None or (tau_u_rate > 0 [N/s], tau_r_rate > 0 [N*m/s])")
        if self.sensor_noise is not None and (
            len(self.sensor_noise) != 6 or not all(_is_num(x) and x >= 0 for x in self.sensor_noise)
        ):
            raise _bad("sensor_noise", self.sensor_noise, "None or 6 standard deviations >= 0")
        if not (_is_num(self.model_mismatch) and 0 <= self.model_mismatch < 1):
            raise _bad("model_mismatch", self.model_mismatch, "a number in [0, 1)")
        if not (_is_num(self.lost_distance) and self.lost_distance > 0):
            raise _bad("lost_distance", self.lost_distance, "a number > 0 (vessel lengths)")
        for nm in ("reward_tracking", "reward_effort", "reward_smoothness", "reward_lost"):
            if not (_is_num(getattr(self, nm)) and getattr(self, nm) >= 0):
                raise _bad(nm, getattr(self, nm), "a number >= 0")

    # ---------------------------------------------------------------------------- scaling
    @property
    def vessel_params(self) -> VesselParams:
        return get_vessel(self.vessel)

    @property
    def scales(self) -> tuple[float, float, float]:
        """(length, speed, time) factors from the reference vessel to the chosen vessel."""
        ref, ves = get_vessel(self.reference_vessel), self.vessel_params
        ls, us = ves.length / ref.length, ves.u_design / ref.u_design
        return ls, us, ls / us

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
        ls, us, ts = self.scales
        x, y, psi, u, v, r = self.initial_state
        return (x * ls, y * ls, psi, u * us, v * us, r / ts)

    def scaled_paper_amplitudes(self) -> tuple[float, float, float]:
        ref, ves = get_vessel(self.reference_vessel), self.vessel_params
        ku, kr = ves.tau_max[0] / ref.tau_max[0], ves.tau_max[1] / ref.tau_max[1]
        a = self.paper_amplitudes
        return (a[0] * ku, a[1] * ku, a[2] * kr)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed; unknown names raise ValueError listing the valid ones."""
        valid = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown}; valid fields: {sorted(valid)}")
        return dataclasses.replace(self, **changes)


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
