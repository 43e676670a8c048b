"""Native vector version of ``USVPathTracking-v0``: N vessels stepped as arrays by the same kernel."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .core import TERMINATION_REASONS, Simulator, SimulatorLike
from .env import action_space, check_actions_into, check_seed, clear_nonfinite_force, observation_space
from .scenarios import make_scenario

__all__ = ["USVPathTrackingVectorEnv"]


def _with_reasons(info: dict, reasons: np.ndarray | None) -> dict:
    if reasons is not None:
        info["termination_reason"], info["_termination_reason"] = reasons, reasons != ""
    return info


class USVPathTrackingVectorEnv(VectorEnv):
    """N independent copies of :class:`~usv_gym.env.USVPathTrackingEnv`, computed together.

    ``gymnasium.make_vec("USVPathTracking-v0", num_envs=N, **same_keywords_as_make)``.

    * Same equations: the single env is this simulator with N = 1, so rows agree bit for bit.
    * Seeding: ``reset(seed=s)`` seeds sub-env i with ``s + i`` (a list gives one seed each), the
      convention of ``SyncVectorEnv``; sub-env i then equals a single env reset with ``seed=s + i``.
    * Autoreset: ``autoreset_mode="NextStep"`` (default, Gymnasium's): the step after a sub-env ends
      resets it, ignores its action and returns its first observation with reward 0 and
      ``terminated = truncated = False``. ``"SameStep"``: a sub-env that ends is reset in the same
      step; its last observation and info are in ``info["final_obs"]`` / ``info["final_info"]``
      (with masks ``_final_obs``/``_final_info``). ``"Disabled"``: call ``reset(options={"reset_mask": m})``
      with m a bool array of N (a sub-env that is not reset keeps being stepped past its end). In every
      mode sub-env i's sequence of observations, rewards and flags equals a single env reset with
      ``seed=s + i`` once and then ``reset()`` (no seed) after each end, stepping the same actions.
    * Info: every key of the single env's info as an array with a leading N axis, each with its
      ``_key`` mask; ``termination_reason`` (object array, "" where not terminated) on steps where a
      sub-env terminated, read before any autoreset (in ``"SameStep"`` mode also in ``final_info``).
    * Actions must have shape exactly (N, 2); ``reset`` options ``initial_state`` (6,) or (N, 6).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    # False: ``step`` returns only ``termination_reason`` (and in SameStep mode ``final_obs``) in its info, not the
    # per-step arrays; set by :class:`usv_gym.sb3.SB3VecEnv`, which reads nothing else (≈ 15–30 µs of a step).
    step_info = True

    def __init__(
        self,
        num_envs: int = 1,
        scenario="paper-line",
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ):
        if render_mode is not None:
            raise ValueError(
                "the native vector env does not render; use gymnasium.make(...) single envs with render_mode"
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {autoreset_mode!r}"
            ) from None
        self.scenario = make_scenario(scenario, **overrides)
        self.sim: SimulatorLike = Simulator(self.scenario, num_envs)
        self.sim.compile_ahead()  # a cold step's rows compile on the second core from now on
        self.num_envs = self.sim.n
        self.render_mode = None
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._mask = np.ones(self.num_envs, dtype=bool)

    # ---------------------------------------------------------------- attributes
    @property
    def vessel(self):
        return self.sim.vessel

    @property
    def tau_max(self) -> np.ndarray:
        return np.array(self.sim.vessel.tau_max)

    @property
    def state(self) -> np.ndarray:
        return self.sim.state.copy()

    @property
    def t(self) -> np.ndarray:
        return self.sim.t

    @property
    def dt(self) -> float:
        return self.sim.dt

    # ---------------------------------------------------------------- API
    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seeds = [check_seed(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple, np.ndarray)) and len(seed) == n:
            try:
                seeds = [check_seed(s) for s in seed]
            except ValueError:
                raise ValueError(f"seed must be None, an int >= 0 or a list of {n} such ints, got {seed!r}") from None
        else:
            raise ValueError(f"seed must be None, an int >= 0 or a list of {n} ints, got {seed!r}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            m = np.asarray(mask)
            if m.shape != (n,) or m.dtype != bool:
                raise ValueError(
                    f"options['reset_mask'] must be {n} booleans (one per sub-env), got shape {m.shape} of {m.dtype}"
                )
            mask = m
        rows = range(n) if mask is None else np.flatnonzero(mask)
        raw = options.pop("initial_state", None)
        init = None
        if raw is not None:
            try:
                init = np.asarray(raw, dtype=np.float64)
            except (TypeError, ValueError):  # ragged or not numbers
                init = np.array(np.nan)
            if init.shape not in ((6,), (n, 6)) or not np.isfinite(init).all():
                raise ValueError(
                    f"options['initial_state'] must be 6 finite numbers (x, y, psi, u, v, r) or an ({n}, 6) array "
                    f"of them, got {raw!r}"
                )
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            row_opts = {} if init is None else {"initial_state": init if init.ndim == 1 else init[i]}
            if options:
                row_opts.update(options)
            self.sim.reset_row(int(i), self._rngs[i], row_opts)
            self._steps[i] = 0
            self._needs_reset[i] = False
        return self.sim.obs.astype(np.float32), self._info(np.ones(n, dtype=bool) if mask is None else mask)

    def step(self, actions):
        sim, n = self.sim, self.num_envs
        a = check_actions_into(actions, self._action_buffer())  # the kernel reads it during this step only
        mode = self.autoreset_mode
        # NEXT_STEP: rows that ended last step are reset below, after the kernel (which steps every row);
        # they draw no step noise, so each row's generator is consumed exactly as by a single env.
        # (np.count_nonzero rather than .any(): a third of the time on these small arrays.)
        pending = self._needs_reset if mode is AutoresetMode.NEXT_STEP else None
        if pending is not None and not np.count_nonzero(pending):
            pending = None
        self._advance(a, None if pending is None else ~pending)
        self._steps += 1
        terminated = sim.code != 0
        truncated = self._steps >= sim.n_steps
        truncated &= ~terminated
        rewards = sim.reward.copy()
        if pending is not None:
            rows = np.flatnonzero(pending)
            for i in rows:
                sim.reset_row(int(i), self._rngs[i])
                self._steps[i] = 0
            rewards[rows] = 0.0
            terminated[rows] = False
            truncated[rows] = False
        # Read the termination codes now: a SAME_STEP autoreset below clears them.
        reasons = self._reasons(terminated) if np.count_nonzero(terminated) else None
        if reasons is not None:
            clear_nonfinite_force(sim, np.flatnonzero(terminated))
        info = self._step_info(reasons)
        done = terminated | truncated
        if mode is AutoresetMode.NEXT_STEP:
            self._needs_reset = done  # a fresh array, not returned
        elif mode is AutoresetMode.SAME_STEP and np.count_nonzero(done):
            rows = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            for i in rows:
                final_obs[i] = sim.obs[i].astype(np.float32)
                sim.reset_row(int(i), self._rngs[i])
                self._steps[i] = 0
            final_info = info  # the step's info (reasons included); the returned one shows the fresh rows
            info = self._step_info(reasons)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return sim.obs.astype(np.float32), rewards, terminated, truncated, info

    def _action_buffer(self) -> np.ndarray:
        """The float64 (N, k) array the actions are cast into, made on first use (subclasses with their own
        ``__init__`` and action size get theirs too)."""
        buf = getattr(self, "_action", None)
        shape = (self.num_envs, self.single_action_space.shape[0])
        if buf is None or buf.shape != shape:
            buf = self._action = np.zeros(shape)
        return buf

    def _advance(self, a: np.ndarray, live: np.ndarray | None) -> None:
        """One step of every row; step noise is drawn for the ``live`` rows (all when None)."""
        sim = self.sim
        if sim.env_draws_noise:
            for i in range(self.num_envs) if live is None else np.flatnonzero(live):
                sim.draw_noise(int(i), self._rngs[i])
        sim.step(a, live)

    def _reasons(self, terminated: np.ndarray) -> np.ndarray | None:
        """``termination_reason`` per row ("" where not terminated), None if no row terminated."""
        if not np.count_nonzero(terminated):
            return None
        reasons = np.full(self.num_envs, "", dtype=object)
        for i in np.flatnonzero(terminated):
            reasons[i] = TERMINATION_REASONS[int(self.sim.code[i])]
        return reasons

    def _step_info(self, reasons) -> dict:
        """The info a step returns: :meth:`_info`, or only the termination reasons when ``step_info`` is off."""
        return self._info(self._mask, reasons) if self.step_info else _with_reasons({}, reasons)

    def _info(self, mask: np.ndarray, reasons: np.ndarray | None = None) -> dict:
        # Written out as literals (a third of the time of building the same dicts from key tuples); every
        # array is the caller's own (a copy), every mask the same read-only-by-convention array.
        sim = self.sim
        track, effort, smooth, term = sim.terms.T.copy()  # one copy; each term a contiguous row of it
        info = {
            "t": sim.k * sim.dt,
            "state": sim.state.copy(),
            "measurement": sim.meas.copy(),
            "reference": sim.ref.copy(),
            "tau": sim.tau.copy(),
            "tau_env": sim.tau_env.copy(),
            "position_error": sim.epos.copy(),
            "cross_track_error": sim.xte.copy(),
            "reward_terms": {
                "tracking": track,
                "effort": effort,
                "smoothness": smooth,
                "termination": term,
                "_tracking": mask,
                "_effort": mask,
                "_smoothness": mask,
                "_termination": mask,
            },
            "sea_state": sim.sea_state.copy(),
            "_t": mask,
            "_state": mask,
            "_measurement": mask,
            "_reference": mask,
            "_tau": mask,
            "_tau_env": mask,
            "_position_error": mask,
            "_cross_track_error": mask,
            "_reward_terms": mask,
            "_sea_state": mask,
        }
        if reasons is not None:
            info["termination_reason"], info["_termination_reason"] = reasons, reasons != ""
        return info

    def close_extras(self, **kwargs):
        pass
