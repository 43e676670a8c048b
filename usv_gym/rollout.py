"""Run one episode with a controller or a policy and keep the whole trajectory."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .closed_loop import EnvPlant, python_steps

__all__ = ["Trajectory", "rollout", "is_controller"]


@dataclass
class Trajectory:
    """One episode. Arrays over the K+1 sample instants t_0..t_K (``t``, ``state``, ``measurement``,
    ``reference``, ``position_error``, ``cross_track_error``) or over the K steps (``tau``: applied
    τ over [t_k, t_k+1]; ``tau_env``: environmental force felt over that step; ``action``; ``reward``;
    ``signals``: the controller's internal signals computed at t_k)."""

    t: np.ndarray
    state: np.ndarray
    measurement: np.ndarray
    reference: np.ndarray
    position_error: np.ndarray
    cross_track_error: np.ndarray
    tau: np.ndarray
    tau_env: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    dt: float = 0.05
    tau_max: tuple[float, float] = (1.0, 1.0)
    terminated: bool = False
    truncated: bool = False
    termination_reason: str = ""
    scenario: str = ""
    steady_from: float = 0.0
    sea_state: int = 0

    @property
    def n_steps(self) -> int:
        return len(self.tau)

    def save(self, path) -> None:
        """Write the trajectory to an ``.npz`` file (signals prefixed ``sig_``)."""
        arrays = {
            k: getattr(self, k)
            for k in (
                "t",
                "state",
                "measurement",
                "reference",
                "position_error",
                "cross_track_error",
                "tau",
                "tau_env",
                "action",
                "reward",
            )
        }
        arrays.update({f"sig_{k}": v for k, v in self.signals.items()})
        np.savez_compressed(path, **arrays)


def is_controller(policy: Any) -> bool:
    """A controller has ``reset(n)``, ``gains`` and is called as ``policy(state, reference, dt) -> τ``."""
    return callable(getattr(policy, "reset", None)) and hasattr(policy, "gains") and callable(policy)


def rollout(
    env, policy: Callable, seed: int | None = None, options: dict | None = None, max_steps: int | None = None
) -> Trajectory:
    """Run one episode of a single env (``gymnasium.make`` result or bare env) and record it.

    ``policy`` is either a controller (see :func:`is_controller`): it gets the measurement and
    reference from ``info`` and returns τ in SI units, which is turned into the action τ/τ_max;
    after each step ``policy.applied(info["tau"])`` is called if it exists, so observers see the
    applied force; its ``signals`` mapping (if any) is recorded. Or any callable ``obs -> action``.
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=options)
    n = base.sim.n_steps if max_steps is None else int(max_steps)
    dt = base.dt
    tau_max = np.asarray(base.tau_max, dtype=float)
    ctrl = is_controller(policy)
    if ctrl:
        policy.reset(1)
        bind = getattr(policy, "bind_path", None)  # a DecisionController that looks at the reference ahead
        if callable(bind) and hasattr(base.sim, "pp"):
            bind(base.sim.pp)
    K = n + 1
    t = np.empty(K)
    state, meas, ref = np.empty((K, 6)), np.empty((K, 6)), np.empty((K, 6))
    epos, xte = np.empty(K), np.empty(K)
    tau, tau_env, act, rew = np.empty((n, 2)), np.empty((n, 3)), np.empty((n, 2)), np.empty(n)
    signals: dict[str, np.ndarray] = {}

    def record(j, inf):
        t[j] = inf["t"]
        state[j], meas[j], ref[j] = inf["state"], inf["measurement"], inf["reference"]
        epos[j], xte[j] = inf["position_error"], inf["cross_track_error"]

    record(0, info)
    terminated = truncated = False
    reason = ""
    k = 0
    if ctrl:  # the closed loop's Python form (usv_gym.closed_loop), through env.step so wrappers apply

        def commanded(s, tau_cmd, action):
            act[s] = action
            sig = getattr(policy, "signals", None)
            if sig:
                for name, val in sig.items():
                    v = np.asarray(val, dtype=float).reshape(-1)
                    if name not in signals:
                        signals[name] = np.full((n,) + (v.shape if v.size > 1 else ()), np.nan)
                    signals[name][s] = v if v.size > 1 else v[0]

        def stepped(s) -> bool:
            rew[s] = plant.reward
            tau[s], tau_env[s] = plant.info["tau"], plant.info["tau_env"]
            record(s + 1, plant.info)
            return plant.terminated or plant.truncated

        plant = EnvPlant(env, info)
        k = python_steps(policy, plant, n, dt, tau_max, commanded=commanded, stepped=stepped) - 1
        info, terminated, truncated = plant.info, plant.terminated, plant.truncated
        if terminated or truncated:
            reason = info.get("termination_reason", "")
    else:  # an agent: obs -> action
        for k in range(n):
            action = np.asarray(policy(obs), dtype=float).reshape(2)
            obs, r, terminated, truncated, info = env.step(action)
            act[k], rew[k] = action, r
            tau[k], tau_env[k] = info["tau"], info["tau_env"]
            record(k + 1, info)
            if terminated or truncated:
                reason = info.get("termination_reason", "")
                break
    m = k + 1
    sc = base.scenario
    return Trajectory(
        t=t[: m + 1],
        state=state[: m + 1],
        measurement=meas[: m + 1],
        reference=ref[: m + 1],
        position_error=epos[: m + 1],
        cross_track_error=xte[: m + 1],
        tau=tau[:m],
        tau_env=tau_env[:m],
        action=act[:m],
        reward=rew[:m],
        signals={k_: v[:m] for k_, v in signals.items()},
        dt=dt,
        tau_max=tuple(tau_max),
        terminated=bool(terminated),
        truncated=bool(truncated),
        termination_reason=reason,
        scenario=sc.name,
        steady_from=sc.steady_from_s,
        sea_state=int(info.get("sea_state", 0)),
    )
