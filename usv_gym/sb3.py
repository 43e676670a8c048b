"""Adapter from this package's native vector envs to a Stable-Baselines3 ``VecEnv``.

SB3 expects same-step autoreset with the last observation in ``infos[i]["terminal_observation"]``
and ``infos[i]["TimeLimit.truncated"]`` for time limits; a terminated sub-env's info also carries
``termination_reason``. :class:`SB3VecEnv` runs the native vector
env in ``"SameStep"`` mode and translates, without any per-env Python stepping.

    from stable_baselines3 import PPO
    from usv_gym.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env("USVPathTracking-v0", n_envs=8, seed=0, scenario="random")
    PPO("MlpPolicy", venv).learn(10_000)

stable-baselines3 is imported only when this module is used (extra ``[rl]``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("usv_gym.sb3 needs stable-baselines3: pip install 'usv-gym[rl]'") from exc

__all__ = ["SB3VecEnv", "make_sb3_vec_env"]


class SB3VecEnv(VecEnv):
    """Wrap a native ``gymnasium.vector.VectorEnv`` of this package (created with autoreset_mode="SameStep").

    ``info_keys`` names per-env scalar info entries to copy into SB3's per-env info dicts (e.g.
    ``("position_error",)``); by default only what SB3 needs is passed, for speed: then the native env (when
    ``venv`` is one, not wrapped) is told not to build its per-step info arrays at all
    (``USVPathTrackingVectorEnv.step_info = False``; its observations, rewards and flags do not change).
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: tuple[str, ...] = ()):
        mode = venv.metadata.get("autoreset_mode")
        if mode is not gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with autoreset_mode=SameStep, got {mode}")
        self.venv = venv
        self.info_keys = tuple(info_keys)
        if not self.info_keys and venv.unwrapped is venv and hasattr(venv, "step_info"):
            venv.step_info = False  # SB3 reads only final_obs and termination_reason (no wrapper reads the rest)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else [s if s is not None else None for s in self._seeds]
        if seeds is not None and any(s is None for s in seeds):
            raise ValueError("SB3VecEnv.seed: give every sub-env a seed (call seed(int))")
        opts = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=seeds, options=opts)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key in self.info_keys:
            vals = info[key]
            for i in range(self.num_envs):
                infos[i][key] = vals[i]
        if np.count_nonzero(dones):  # (not dones.any(): ≈ 0.7 µs against 0.26 µs on 8 flags)
            final_obs = info["final_obs"]
            reasons = info.get("termination_reason")
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final_obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                if terminated[i]:
                    infos[i]["termination_reason"] = reasons[i]
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(
    env_id: str = "USVPathTracking-v0",
    n_envs: int = 8,
    seed: int | None = None,
    info_keys: tuple[str, ...] = (),
    **kwargs: Any,
) -> SB3VecEnv:
    """``gymnasium.make_vec(env_id, n_envs, autoreset_mode="SameStep", **kwargs)`` wrapped for SB3."""
    import usv_gym  # noqa: F401  (registers the ids)

    venv = gym.make_vec(
        env_id,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
        **kwargs,
    )
    env = SB3VecEnv(venv, info_keys=info_keys)
    if seed is not None:
        env.seed(seed)
    return env
