"""Scaling from a reference vessel to another vessel: the one place the factors are computed.

Numbers written for one hull (a scenario's initial state, horizon and steady window, the paper's paths,
a controller's default gains, evaluate's 1 m convergence threshold) are carried to another hull by
Froude-like similarity on its size and cruise speed:

    length  λ_L = L / L_ref            (m → m)
    speed   λ_U = U_d / U_d,ref        (m/s → m/s; U_d = VesselParams.u_design)
    time    λ_T = λ_L / λ_U            (s → s)
    force   λ_τ = τ_max / τ_max,ref    (per channel: N → N, N·m → N·m)

so a position (x, y) scales by λ_L, a velocity (u, v) by λ_U, a yaw rate r by 1/λ_T, and a quantity of
SI dimension m^a s^b by λ_L^a λ_T^b. For the reference vessel itself every factor is exactly 1.

``Scaling.of(scenario)`` is the scaling of a :class:`~usv_gym.scenarios.Scenario` (from its
``reference_vessel`` to its vessel); ``Scaling.from_paper(vessel)`` starts at the paper's vessel (for
numbers the paper defines on it: its paths, its gains, its convergence threshold).
"""

from __future__ import annotations

from dataclasses import dataclass

from .vessels import DJP_MONOHULL, VesselParams, get_vessel

__all__ = ["Scaling"]


@dataclass(frozen=True)
class Scaling:
    """Similarity factors from ``reference`` to ``vessel`` (see the module docstring)."""

    reference: VesselParams
    vessel: VesselParams

    def __post_init__(self) -> None:
        for name in ("reference", "vessel"):
            value = getattr(self, name)
            if not isinstance(value, VesselParams):
                object.__setattr__(self, name, get_vessel(value))  # a preset name; raises ValueError otherwise

    @classmethod
    def between(cls, reference: VesselParams | str, vessel: VesselParams | str) -> Scaling:
        """From ``reference`` to ``vessel`` (each a VesselParams or a preset name)."""
        return cls(get_vessel(reference), get_vessel(vessel))

    @classmethod
    def from_paper(cls, vessel: VesselParams | str) -> Scaling:
        """From the paper's vessel (Do, Jiang & Pan's monohull) to ``vessel``."""
        return cls(DJP_MONOHULL, get_vessel(vessel))

    @classmethod
    def of(cls, scenario) -> Scaling:
        """A scenario's scaling: from its ``reference_vessel`` to its vessel."""
        return cls(get_vessel(scenario.reference_vessel), scenario.vessel_params)

    # ---------------------------------------------------------------- factors
    @property
    def length(self) -> float:
        """λ_L = L / L_ref [-]."""
        return self.vessel.length / self.reference.length

    @property
    def speed(self) -> float:
        """λ_U = U_d / U_d,ref [-]."""
        return self.vessel.u_design / self.reference.u_design

    @property
    def time(self) -> float:
        """λ_T = λ_L / λ_U [-]."""
        return self.length / self.speed

    @property
    def force(self) -> tuple[float, float]:
        """(λ_τu, λ_τr): the ratios of the actuator limits τ_max, surge [N] and yaw [N·m]."""
        return self.vessel.tau_max[0] / self.reference.tau_max[0], self.vessel.tau_max[1] / self.reference.tau_max[1]

    @property
    def factors(self) -> tuple[float, float, float]:
        """(λ_L, λ_U, λ_T)."""
        ls, us = self.length, self.speed
        return ls, us, ls / us

    # ---------------------------------------------------------------- quantities
    def distance(self, metres: float) -> float:
        """A length [m] written for the reference vessel, on the vessel (e.g. the paper's 1 m threshold,
        ``Scaling.from_paper(v).distance(1.0)`` = L/32 m)."""
        return metres * self.length

    def duration(self, seconds: float) -> float:
        """A time [s] written for the reference vessel, on the vessel."""
        return seconds * self.time

    def dimensional(self, value: float, length_exp: float, time_exp: float) -> float:
        """A quantity of SI dimension m^a s^b written for the reference vessel, on the vessel:
        value × λ_L^a × λ_T^b (the controllers' gain scaling)."""
        return value * self.length**length_exp * self.time**time_exp

    def state(self, state) -> tuple[float, float, float, float, float, float]:
        """A state (x, y [m], ψ [rad], u, v [m/s], r [rad/s]) written for the reference vessel, on the vessel."""
        ls, us, ts = self.factors
        x, y, psi, u, v, r = state
        return (x * ls, y * ls, psi, u * us, v * us, r / ts)

    def forces(self, tau) -> tuple[float, ...]:
        """Body-frame forces (X [N], Y [N], N [N·m]) written for the reference vessel, on the vessel
        (X and Y by the surge τ_max ratio, N by the yaw one)."""
        ku, kr = self.force
        return (tau[0] * ku, tau[1] * ku, tau[2] * kr)
