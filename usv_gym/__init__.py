"""usv-gym: path tracking for underactuated surface vessels, as Gymnasium environments.

``import usv_gym`` registers ``USVPathTracking-v0`` and ``USVGainTuning-v0`` (the RL-SMC gain tuner of
:mod:`agents.gain_tuning`), each with single and native vector entry points.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from . import _cache

_cache.check()  # before any kernel loads: drop cached kernels built from older sources

from .rollout import Trajectory, rollout  # noqa: E402  (after the cache check)
from .scenarios import SCENARIOS, Scenario, make_scenario  # noqa: E402
from .vessels import CYBERSHIP2, DJP_MONOHULL, VESSELS, VesselParams, get_vessel  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "CYBERSHIP2",
    "DJP_MONOHULL",
    "SCENARIOS",
    "Scenario",
    "Trajectory",
    "VESSELS",
    "VesselParams",
    "get_vessel",
    "make_scenario",
    "rollout",
    "__version__",
]

if "USVPathTracking-v0" not in registry:
    register(
        id="USVPathTracking-v0",
        entry_point="usv_gym.env:USVPathTrackingEnv",
        vector_entry_point="usv_gym.vector_env:USVPathTrackingVectorEnv",
        disable_env_checker=False,
    )
if "USVGainTuning-v0" not in registry:
    register(
        id="USVGainTuning-v0",
        entry_point="agents.gain_tuning:USVGainTuningEnv",
        vector_entry_point="agents.gain_tuning:USVGainTuningVectorEnv",
    )
