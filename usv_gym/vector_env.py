"""Native vector version of ``USVPathTracking-v0``: N vessels stepped as arrays by the same kernel."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _post, core
from ._seeding import np_randoms
from .core import TERMINATION_REASONS, Simulator, SimulatorLike
from .env import (
    _finite_actions,
    action_space,
    check_actions_into,
    check_seed,
    clear_nonfinite_force,
    observation_space,
)
from .scenarios import make_scenario

__all__ = ["USVPathTrackingVectorEnv"]

_FAST_ACTION_DTYPES = frozenset((np.dtype(np.float32), np.dtype(np.float64)))  # _post.check_actions's
_INT64, _BOOL, _FLOAT32 = np.dtype(np.int64), np.dtype(bool), np.dtype(np.float32)


def _with_reasons(info: dict, reasons: np.ndarray | None) -> dict:
    if reasons is not None:
        info["termination_reason"], info["_termination_reason"] = reasons, reasons != ""
    return info


def _info_dict(t, state, meas, ref, tau, tau_env, epos, xte, track, effort, smooth, term, sea, mask, reasons) -> dict:
    """The vector env's info dict (one statement of its keys for every path: the compiled step, the step with rows
    reset, ``reset``): Gymnasium's vector-info layout, each key with its ``_key`` mask. Written as a literal (a third
    of the time of building it from key tuples)."""
    info = {
        "t": t,
        "state": state,
        "measurement": meas,
        "reference": ref,
        "tau": tau,
        "tau_env": tau_env,
        "position_error": epos,
        "cross_track_error": xte,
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
        "sea_state": sea,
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
    _n_pending = 0  # NEXT_STEP mode: how many rows ended last step (True in _needs_reset), reset by the next step
    _own_info: bool | None = None  # see _compiled_info (class defaults: a subclass may have its own __init__)
    _action: np.ndarray | None = None  # the kernel's float64 action buffer (_action_buffer), made on first use
    _lent = False  # whether the simulator's Simulator.OUTPUTS are the arrays the last step returned (_reclaim)
    _shapes: tuple | None = None  # _info_arrays'
    _helper: int | None = None  # the pid of the compile-ahead helper this env started, until it ends (_helper_done)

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
        # a cold step's rows and the post-step kernels compile on the second core from now on
        helper = self.sim.compile_ahead(_post.ahead_rows())
        self._helper = None if helper is None else helper.pid  # (a pid: the env stays picklable)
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
        self._reclaim()  # (vpy) the resets below must not write the arrays the last step returned
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seeds = list(range(check_seed(seed), check_seed(seed) + n))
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
        if options and len(rows):  # the simulator's own message (it names the only row option)
            raise ValueError(f"unknown reset option(s) {sorted(options)}; valid: ['initial_state']")
        # Reseeded generators are kept only once the rows are reset: a reset that raises changes no generator either.
        rngs = list(self._rngs)
        fresh = [i for i in rows if seeds[i] is not None or rngs[i] is None]
        for i, g in zip(fresh, np_randoms([seeds[i] for i in fresh])):  # gymnasium's generators, made in bulk
            rngs[i] = g
        self._reset_rows(rows, rngs, init)
        self._rngs[:] = rngs
        sel = slice(None) if mask is None else rows
        self._steps[sel] = 0
        self._needs_reset[sel] = False
        self._n_pending = int(np.count_nonzero(self._needs_reset))
        return self.sim.obs.astype(np.float32), self._info(np.ones(n, dtype=bool) if mask is None else mask)

    def _reset_rows(self, rows, rngs: list, init: np.ndarray | None = None) -> None:
        """Reset ``rows`` from ``rngs`` (one generator per sub-env; the autoreset passes the env's own, not reseeded),
        from ``init`` (one (6,) start, an (N, 6) array of them, or None: the scenario's start): one call of the
        simulator's :meth:`~usv_gym.core.Simulator.reset_rows` (another simulator, or a subclass's own ``reset_row``:
        a call per row)."""
        sim = self.sim
        if type(sim).reset_row is Simulator.reset_row:
            sim.reset_rows(rows, [rngs[i] for i in rows], init if init is None or init.ndim == 1 else init[rows])
        else:
            for i in rows:
                row_opts = {} if init is None else {"initial_state": init if init.ndim == 1 else init[i]}
                sim.reset_row(int(i), rngs[i], row_opts)

    def step(self, actions):
        sim = self.sim
        # while this env's compile-ahead helper runs, the numpy forms of the two passes it is compiling
        compiled = self._helper is None or self._helper_done()
        a = self._check_actions(actions) if compiled else check_actions_into(actions, self._action_buffer())
        mode = self.autoreset_mode
        next_step = mode is AutoresetMode.NEXT_STEP
        # NEXT_STEP: rows that ended last step are reset below, after the kernel (which steps every row);
        # they draw no step noise, so each row's generator is consumed exactly as by a single env.
        pending = self._needs_reset  # all False outside NEXT_STEP mode; _post.flags writes the next step's
        rows = np.flatnonzero(pending) if self._n_pending else None
        n = self.num_envs
        flag_rows = np.empty((2, n), _BOOL)
        terminated, truncated = flag_rows[0], flag_rows[1]
        if self.step_info and self._compiled_info():
            # The kernel writes the outputs it computes afresh (Simulator.OUTPUTS) straight into this step's info
            # arrays, which become the simulator's until the next step: only the state, τ, t, the reward terms, the
            # sea state and the float32 observation are copied. Nothing writes them after this step returns (the
            # next step gets new ones; a reset or a SAME_STEP autoreset first gives the simulator copies: _reclaim).
            blocks = self._info_arrays()
            rows6, tau, tau_env, scalars, sea = blocks
            meas, ref = rows6[1], rows6[2]
            rewards, epos, xte = scalars[_post.IR_REWARD], scalars[_post.IR_EPOS], scalars[_post.IR_XTE]
            self._advance(a, None if rows is None else ~pending, (meas, ref, tau_env, rewards, epos, xte))
            self._lent = True
            obs = np.empty(sim.obs.shape, _FLOAT32)
            if rows is None:  # the common step: one compiled call after the kernel
                n_term, n_done = (_post.post if compiled else _post.post_numpy)(
                    sim.code, rewards, self._steps, sim.n_steps, pending, next_step, terminated, truncated, sim.obs,
                    sim.state, sim.tau, tau_env, sim.terms, sim.k, sim.dt, sim.sea_state, obs, rows6, tau, scalars,
                    sea,
                )  # fmt: skip
                if next_step:
                    self._n_pending = n_done
            else:  # rows to reset first (NEXT_STEP): the bookkeeping, the resets (into this step's arrays), the rest
                n_term, n_done = _post.flags(
                    sim.code, rewards, self._steps, sim.n_steps, pending, next_step, terminated, truncated, rewards
                )
                self._n_pending = n_done
                self._reset_rows(rows, self._rngs)  # their step count, reward and flags are 0 already
                _post.fill_lent(
                    terminated, sim.code, tau_env, sim.obs, sim.state, sim.tau, sim.terms, sim.k, sim.dt,
                    sim.sea_state, obs, rows6, tau, scalars, sea,
                )  # fmt: skip
            # Read the termination codes now: a SAME_STEP autoreset below clears them.
            reasons = self._reasons(terminated) if n_term else None
            info = self._info_over(rows6[0], meas, ref, tau, tau_env, scalars, epos, xte, sea, reasons)
        else:
            self._reclaim()
            self._advance(a, None if rows is None else ~pending)
            rewards = np.empty(n)
            if rows is None:  # no info arrays (step_info off: the SB3 adapter) or a subclass's own info
                obs = np.empty(sim.obs.shape, dtype=np.float32)
                n_term, n_done = _post.post_obs(
                    sim.code, sim.reward, self._steps, sim.n_steps, pending, next_step, terminated, truncated,
                    rewards, sim.obs, obs,
                )  # fmt: skip
                if next_step:
                    self._n_pending = n_done
                reasons = self._reasons(terminated) if n_term else None
                if reasons is not None:
                    clear_nonfinite_force(sim, np.flatnonzero(terminated))
                info = self._step_info(reasons)
            else:  # rows to reset first (NEXT_STEP): the bookkeeping, the resets, then the observation and info
                n_term, n_done = _post.flags(
                    sim.code, sim.reward, self._steps, sim.n_steps, pending, next_step, terminated, truncated,
                    rewards,
                )  # fmt: skip
                self._n_pending = n_done
                self._reset_rows(rows, self._rngs)  # their step count, reward and flags are 0 already
                reasons = self._reasons(terminated) if n_term else None
                if reasons is not None:
                    clear_nonfinite_force(sim, np.flatnonzero(terminated))
                obs, info = self._observe(rewards, terminated, reasons)
        if mode is AutoresetMode.SAME_STEP and n_done:
            self._reclaim()  # the resets below write the simulator's arrays: not those in final_info
            done = terminated | truncated
            final_obs = np.full(n, None, dtype=object)
            ended = np.flatnonzero(done)
            for i in ended:
                final_obs[i] = obs[i].copy()  # its own (11,) array, as before (a row would keep the whole batch)
            self._reset_rows(ended, self._rngs)
            self._steps[ended] = 0
            final_info = info  # the step's info (reasons included); the returned one shows the fresh rows
            obs, info = self._observe(rewards, terminated, reasons)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done
        return obs, rewards, terminated, truncated, info

    def _helper_done(self) -> bool:
        """Whether the compile-ahead helper this env started has ended (then forgotten): until it has, the first
        steps run :func:`usv_gym.env.check_actions_into` and :func:`_post.post_numpy` (the same outputs) instead of
        compiling what the helper is compiling on the other core (a first vector step after a single env's: ≈ 3.7
        s → ≈ 1.2 s). A helper that failed leaves the rest to this process, as before."""
        for pid, helper in core._HELPERS:
            if pid == os.getpid() and helper.pid == self._helper and helper.is_alive():
                return False
        self._helper = None
        return True

    def wait_for_compile_ahead(self, timeout: float | None = 600.0) -> None:
        """Wait (at most ``timeout`` s) for the compile-ahead helper this env started, so that every later step runs
        the compiled passes (benchmarks call it before timing; the steps meanwhile run their numpy forms)."""
        for pid, helper in core._HELPERS:
            if pid == os.getpid() and helper.pid == self._helper:
                helper.join(timeout)

    def _reclaim(self) -> None:
        """Give the simulator its own copies of the outputs a step handed to its caller (see :meth:`step`), before
        anything but the next step writes them: a reset, a step without info arrays."""
        if self._lent:
            sim = self.sim
            for name in Simulator.OUTPUTS:
                setattr(sim, name, getattr(sim, name).copy())
            self._lent = False

    def _check_actions(self, actions) -> np.ndarray:
        """The actions checked (shape (N, k), finite) and cast into the float64 buffer the kernel reads: a C-ordered
        float32 or float64 array of that shape in one compiled pass, anything else through
        :func:`usv_gym.env.check_actions_into` (the same checks and errors). Values outside [-1, 1] are passed on:
        the actuator clips them."""
        out = self._action
        if out is None:
            out = self._action_buffer()
        if (
            type(actions) is np.ndarray
            and actions.shape == out.shape
            and actions.dtype in _FAST_ACTION_DTYPES
            and actions.flags.c_contiguous
        ):
            if not _post.check_actions(actions, out):
                _finite_actions(out, actions)  # raises the single env's error
            return out
        return check_actions_into(actions, out)

    def _compiled_info(self) -> bool:
        """Whether the step's info is this class's, from a :class:`~usv_gym.core.Simulator` (then :func:`_post.fill`
        writes it); a subclass with its own ``_info``, ``_step_info`` or simulator (the gain-tuning env) gets
        its own. Decided once per env (its class and simulator do not change)."""
        own = self._own_info
        if own is None:
            cls = type(self)
            own = self._own_info = (
                cls._info is USVPathTrackingVectorEnv._info
                and cls._step_info is USVPathTrackingVectorEnv._step_info
                and type(self.sim) is Simulator
            )
        return own

    def _info_arrays(self) -> tuple:
        """Fresh arrays for a step's info (the arguments of :func:`_post.fill` after ``obs32``): state, measurement
        and reference as one (3, N, 6) block, τ, τ_env, the per-env scalars as one (:data:`_post.INFO_ROWS`, N)
        block, the sea state. (Shapes made once: ≈ 40 ns less per array.)"""
        shapes = self._shapes
        if shapes is None:
            n = self.num_envs
            shapes = self._shapes = ((3, n, 6), (n, 2), (n, 3), (_post.INFO_ROWS, n), (n,))
        empty = np.empty
        return empty(shapes[0]), empty(shapes[1]), empty(shapes[2]), empty(shapes[3]), empty(shapes[4], _INT64)

    def _observe(self, rewards: np.ndarray, terminated: np.ndarray, reasons) -> tuple[np.ndarray, dict]:
        """(float32 observation, info) of the rows as they are now, in fresh arrays."""
        sim = self.sim
        obs = np.empty(sim.obs.shape, dtype=np.float32)
        if self.step_info and self._compiled_info():
            info_arrays = self._info_arrays()
            _post.fill(
                sim.obs, sim.state, sim.meas, sim.ref, sim.tau, sim.tau_env, sim.epos, sim.xte, sim.terms, sim.k,
                sim.dt, sim.sea_state, sim.code, terminated, rewards, obs, *info_arrays,
            )  # fmt: skip
            rows6, tau, tau_env, scalars, sea = info_arrays
            epos, xte = scalars[_post.IR_EPOS], scalars[_post.IR_XTE]
            return obs, self._info_over(rows6[0], rows6[1], rows6[2], tau, tau_env, scalars, epos, xte, sea, reasons)
        _post.fill_obs(sim.obs, obs)
        return obs, self._step_info(reasons)

    def _info_over(self, state, meas, ref, tau, tau_env, scalars, epos, xte, sea, reasons) -> dict:
        """:func:`_info_dict` over these arrays and the rows of ``scalars``, with this env's mask."""
        p = _post
        return _info_dict(
            scalars[p.IR_T], state, meas, ref, tau, tau_env, epos, xte, scalars[p.IR_TRACK], scalars[p.IR_EFFORT],
            scalars[p.IR_SMOOTH], scalars[p.IR_TERM], sea, self._mask, reasons,
        )  # fmt: skip

    def _action_buffer(self) -> np.ndarray:
        """The float64 (N, k) array the actions are cast into, made on first use (subclasses with their own
        ``__init__`` and action size get theirs too)."""
        buf = getattr(self, "_action", None)
        shape = (self.num_envs, self.single_action_space.shape[0])
        if buf is None or buf.shape != shape:
            buf = self._action = np.zeros(shape)
        return buf

    def _advance(self, a: np.ndarray, live: np.ndarray | None, out: tuple | None = None) -> None:
        """One step of every row; step noise is drawn for the ``live`` rows (all when None). ``out``: the arrays
        :meth:`usv_gym.core.Simulator.step` writes its outputs into (a :class:`~usv_gym.core.Simulator` only)."""
        sim = self.sim
        if sim.env_draws_noise:
            for i in range(self.num_envs) if live is None else np.flatnonzero(live):
                sim.draw_noise(int(i), self._rngs[i])
        if out is None:
            sim.step(a, live)
        else:
            sim.step(a, live, out)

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
        # every array is the caller's own (a copy), every mask the same read-only-by-convention array
        sim = self.sim
        track, effort, smooth, term = sim.terms.T.copy()  # one copy; each term a contiguous row of it
        return _info_dict(
            sim.k * sim.dt, sim.state.copy(), sim.meas.copy(), sim.ref.copy(), sim.tau.copy(), sim.tau_env.copy(),
            sim.epos.copy(), sim.xte.copy(), track, effort, smooth, term, sim.sea_state.copy(), mask, reasons,
        )  # fmt: skip

    def close_extras(self, **kwargs):
        pass
