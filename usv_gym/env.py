"""``USVPathTracking-v0``: an underactuated surface vessel tracking a time-parameterised path."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .core import CODE_NONFINITE, NOBS, OBS_CLIP, REWARD_TERMS, TERMINATION_REASONS, Simulator, SimulatorLike
from .scenarios import make_scenario

__all__ = ["USVPathTrackingEnv", "observation_space", "action_space"]


def observation_space() -> spaces.Box:
    high = np.full(NOBS, OBS_CLIP, dtype=np.float32)
    high[2:4] = 1.0
    high[9:11] = 1.0
    return spaces.Box(-high, high, dtype=np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def check_seed(seed):
    """A reset seed as a Python int (numpy integers accepted) or None; anything else raises ValueError."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")


def clear_nonfinite_force(sim, rows) -> None:
    """On a "non-finite state" termination the state keeps its last finite value, but the force felt
    over the failed step (``tau_env``) may have overflowed: its non-finite entries are reported as 0."""
    tau_env = getattr(sim, "tau_env", None)  # the gain-tuning core reports no tau_env
    if tau_env is None:
        return
    for i in rows:
        if sim.code[i] == CODE_NONFINITE:
            te = tau_env[i]
            te[~np.isfinite(te)] = 0.0


def check_action(a: np.ndarray, n: int, k: int = 2, single: bool = False) -> np.ndarray:
    """Actions as float64 (n, k); NaN or inf raises, values outside [-1, 1] are clipped downstream.

    The shape must be exactly (n, k): a transposed (k, n) or flat (n·k,) batch is refused, not
    reshaped (it would give rows each other's actions). ``single=True`` (a single env, n = 1) takes
    (k,) and also (1, k)."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (n, k) and not (single and arr.shape == (k,)):
        want = f"({k},) or (1, {k})" if single else f"({n}, {k})"
        raise ValueError(f"action must have shape {want}, got shape {np.shape(a)}")
    return _finite_actions(arr.reshape(n, k), a)


def _finite_actions(arr: np.ndarray, a) -> np.ndarray:
    """``arr`` (the actions ``a`` as float64), or a ValueError if an entry is NaN or inf. A finite sum means every
    entry is finite (one reduction); otherwise each entry is looked at, since finite entries can overflow the sum."""
    if not np.isfinite(arr.sum()) and not np.isfinite(arr).all():
        raise ValueError(f"action must be finite (no NaN or inf), got {a!r}")
    return arr


def check_action_into(a, out: np.ndarray) -> np.ndarray:
    """:func:`check_action` for a single env, written into ``out`` (1, k) float64 and returned.

    The common case, a float array of shape (k,), takes a fast path with the same checks (a fifth of
    the general one's time, which was a quarter of a single env's step); anything else goes through
    :func:`check_action`."""
    k = out.shape[1]
    if type(a) is np.ndarray and a.dtype.kind == "f" and a.shape == (k,):
        vals = a.tolist()
        if not all(map(math.isfinite, vals)):
            raise ValueError(f"action must be finite (no NaN or inf), got {a!r}")
        if k == 2:
            out[0, 0], out[0, 1] = vals
        else:
            out[0] = vals
        return out
    out[:] = check_action(a, 1, k, single=True)
    return out


def check_actions_into(a, out: np.ndarray) -> np.ndarray:
    """:func:`check_action` for a batch (n, k), written into ``out`` (n, k) float64 and returned: a float array of
    exactly that shape is cast into the buffer without allocating (at n = 4096 a fresh array cost ≈ 60 µs of
    page faults a step); anything else goes through :func:`check_action`. The caller owns ``out`` and may reuse
    it only once the step that read it is over."""
    if type(a) is np.ndarray and a.dtype.kind == "f" and a.shape == out.shape:
        np.copyto(out, a)
        return _finite_actions(out, a)
    out[:] = check_action(a, out.shape[0], out.shape[1])
    return out


class USVPathTrackingEnv(gym.Env):
    """Path tracking for an underactuated 3-DOF vessel under wind, waves and current.

    ## Description
    The vessel (state η = (x, y, ψ), ν = (u, v, r)) must follow a time-parameterised reference point
    p_d(t) with surge force τ_u and yaw moment τ_r only (no sway actuator). The plant is the general
    3-DOF model of Fossen (2021), integrated with RK4 at ``dt`` with τ held over the step and the
    disturbances evaluated at the stage times (:mod:`usv_gym.dynamics`). Scenarios
    (:mod:`usv_gym.scenarios`) choose the vessel, path, disturbance and initial state; any scenario
    field can be overridden by keyword.

    ## Action space
    ``Box(-1, 1, (2,), float32)``: normalised (τ_u, τ_r). τ = a·τ_max, then the actuator model
    (optional lag and rate limit, saturation always; :mod:`usv_gym.actuators`). Values outside
    [-1, 1] are clipped; NaN or inf raises ``ValueError``, and so does any shape but (2,) or (1, 2).

    ## Observation space
    ``Box(float32, (11,))``, normalised by the vessel length L and design speed U: body-frame
    position error / L (2), sin/cos of the heading relative to the path course (2), u/U, v/U, r·L/U
    (3), body-frame reference velocity / U (2), last applied τ / τ_max (2). Built from the
    *measurement* (the state plus optional sensor noise). Always finite. Details: :mod:`usv_gym.core`.

    ## Rewards
    Sum of named terms, reported in ``info["reward_terms"]``: ``tracking`` = −w_t·min(e_p/L, 10),
    ``effort`` = −w_e·½Σ(τ/τ_max)², ``smoothness`` = −w_s·½Σ(Δτ/τ_max)², ``termination`` = −w_lost
    when the episode terminates. Weights are the scenario fields ``reward_*`` (defaults 1, 0.01, 0.1, 100).

    ## Starting state
    The scenario's ``initial_state`` (scaled to the vessel), ``options={"initial_state": [x, y, ψ, u, v, r]}``
    (exact, SI units), or, for ``initial_state=None`` scenarios, a random offset from the path start.

    ## Episode end
    ``terminated`` when the position error exceeds ``lost_distance`` vessel lengths or the state
    becomes non-finite (``info["termination_reason"]`` says which); ``truncated`` at the scenario
    horizon (``horizon`` seconds for the reference vessel, scaled to this vessel). On a non-finite
    step the state keeps its last finite value and non-finite entries of ``tau_env`` are reported as 0,
    so observations, rewards and ``info`` stay finite.

    ## Info
    ``t`` [s], ``state`` (6,), ``measurement`` (6,), ``reference`` (6,: x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d),
    ``tau`` (2,: applied τ_u [N], τ_r [N·m]), ``tau_env`` (3,: environmental force felt over the last
    step, RK4-weighted, body frame, current included as an equivalent force), ``position_error`` [m],
    ``cross_track_error`` [m, + left of the path], ``reward_terms`` (dict), ``sea_state`` and, when
    terminated, ``termination_reason``.

    ## Arguments
    ``gymnasium.make("USVPathTracking-v0", scenario="paper-line", render_mode=None, **scenario_fields)``.
    Numbers may be Python or numpy scalars. Invalid fields raise ``ValueError`` naming the field and
    its range (:class:`usv_gym.scenarios.Scenario`); a ``sea_state`` other than the default 3 with a
    disturbance that does not read it (``"paper"``, ``"none"``, an instance) gives a ``UserWarning``.
    ``reset(seed=...)`` takes None or an integer >= 0.

    ## Version history
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}
    _action: np.ndarray | None = None  # the checked action (1, k), as the kernel reads it; made on first use

    def __init__(self, scenario="paper-line", render_mode: str | None = None, **overrides: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.scenario = make_scenario(scenario, **overrides)
        self.sim: SimulatorLike = Simulator(self.scenario, 1)
        self.sim.compile_ahead()  # a cold step's rows compile on the second core from now on
        self.render_mode = render_mode
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.scenario.dt)))
        self._steps = 0
        self._renderer = None
        self._track: list[tuple[float, float, float]] = []

    # ------------------------------------------------------------------ public attributes
    @property
    def vessel(self):
        """The nominal vessel (the plant may be perturbed per episode: see ``plant``)."""
        return self.sim.vessel

    @property
    def plant(self):
        return self.sim.plant[0]

    @property
    def tau_max(self) -> np.ndarray:
        return np.array(self.sim.vessel.tau_max)

    @property
    def state(self) -> np.ndarray:
        return self.sim.state[0].copy()

    @property
    def t(self) -> float:
        return float(self.sim.k[0]) * self.sim.dt

    @property
    def dt(self) -> float:
        return self.sim.dt

    @property
    def path(self):
        return self.sim.path

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=check_seed(seed))
        self.sim.reset_row(0, self.np_random, options)
        self._steps = 0
        if self.render_mode is not None:
            self._track = [tuple(self.sim.state[0, :3])]
        if self.render_mode == "human":
            self.render()
        return self.sim.obs[0].astype(np.float32), self._info(False)

    def step(self, action):
        sim = self.sim
        a = self._action
        if a is None:  # subclasses with other action spaces (the gain-tuning env) get theirs here
            a = self._action = np.zeros((1, self.action_space.shape[0]))
        a = check_action_into(action, a)
        if sim.env_draws_noise:
            sim.draw_noise(0, self.np_random)
        sim.step(a)
        self._steps += 1
        code = sim.code.item(0)
        terminated = code != 0
        truncated = not terminated and self._steps >= sim.n_steps
        reward = sim.reward.item(0)
        if self.render_mode is not None:
            self._track.append(tuple(sim.state[0, :3]))
            if self.render_mode == "human":
                self.render()
        if terminated:
            clear_nonfinite_force(sim, (0,))
        info = self._info(True)
        if terminated:
            info["termination_reason"] = TERMINATION_REASONS[code]
        return sim.obs[0].astype(np.float32), reward, terminated, truncated, info

    def _info(self, with_terms: bool) -> dict:
        sim = self.sim
        # .item(0) gives the same Python float/int as float(x[0]), without a numpy scalar in between
        return {
            "t": sim.k.item(0) * sim.dt,
            "state": sim.state[0].copy(),
            "measurement": sim.meas[0].copy(),
            "reference": sim.ref[0].copy(),
            "tau": sim.tau[0].copy(),
            "tau_env": sim.tau_env[0].copy(),
            "position_error": sim.epos.item(0),
            "cross_track_error": sim.xte.item(0),
            "reward_terms": dict(zip(REWARD_TERMS, sim.terms[0].tolist() if with_terms else (0.0, 0.0, 0.0, 0.0))),
            "sea_state": sim.sea_state.item(0),
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self, human=self.render_mode == "human")
        return self._renderer.draw(self._track)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
