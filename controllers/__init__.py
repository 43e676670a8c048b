"""Controllers for ``USVPathTracking-v0``: PID, SMC (boundary layer / sign), AISMC-NDO and the paper's literal law.

All share one protocol (:mod:`controllers.base`) and one guidance (:mod:`controllers.guidance`)::

    ctrl = controllers.make("aismc-ndo", "paper", k=2.0, C=20.0)   # name, nominal vessel, gain overrides
    ctrl.reset(n)                                                  # batch of n vessels
    tau = ctrl(state, reference, dt)                               # (6,)/(n, 6) → (2,)/(n, 2) [N, N·m]

New entries (e.g. the RL-tuned ``"rl-smc"`` backed by a pretrained policy) are added with :func:`register`.
"""

from __future__ import annotations

from collections.abc import Callable

from usv_gym.vessels import VesselParams, get_vessel

from .aismc_ndo import AISMCNDO, AISMCGains
from .base import Controller, ControllerProtocol
from .guidance import GuidanceGains
from .observers import NDO, NDOGains
from .paper_literal import PaperLiteral, PaperLiteralGains
from .pid import PID, PIDGains
from .smc import SMC, SMCGains

__all__ = [
    "AISMCGains",
    "AISMCNDO",
    "Controller",
    "ControllerProtocol",
    "GuidanceGains",
    "NDO",
    "NDOGains",
    "PID",
    "PIDGains",
    "PaperLiteral",
    "PaperLiteralGains",
    "SMC",
    "SMCGains",
    "CONTROLLERS",
    "make",
    "register",
    "names",
]


def _factory(cls, **fixed):
    def build(vessel: VesselParams, **overrides):
        base = cls.default_gains(vessel)
        return cls(vessel, base.replace(**{**fixed, **overrides}))

    return build


# name → factory(vessel, **gain_overrides); the order is the order of evaluate.py's tables.
CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "pid": _factory(PID),
    "smc": _factory(SMC, switching="sat"),
    "smc-sign": _factory(SMC, switching="sign"),
    "aismc-ndo": _factory(AISMCNDO),
    "paper-literal": _factory(PaperLiteral),
}


def names() -> list[str]:
    """Valid controller names."""
    return list(CONTROLLERS)


def register(name: str, factory: Callable[..., Controller], overwrite: bool = False) -> None:
    """Add a controller ``factory(vessel: VesselParams, **gain_overrides) -> controller`` under ``name``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"controller name must be a non-empty string, got {name!r}")
    if name in CONTROLLERS and not overwrite:
        raise ValueError(f"controller {name!r} is already registered (pass overwrite=True to replace it)")
    CONTROLLERS[name] = factory


def make(name: str, vessel: VesselParams | str = "paper", **gain_overrides):
    """Build controller ``name`` for the nominal model ``vessel`` (a preset name or VesselParams) with that
    vessel's default gains, changed by ``gain_overrides`` (validated)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; valid names: {names()}")
    return CONTROLLERS[name](get_vessel(vessel), **gain_overrides)
