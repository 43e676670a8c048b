"""The deployed RL-SMC controller: a trained PPO gain tuner driving AISMC-NDO, behind the controller protocol.

``RLSMC(vessel)`` loads ``agents/pretrained/`` (or any run directory) and behaves like any other
controller (``reset(n)``, ``ctrl(state, reference, dt) -> τ``, ``applied(τ)``, ``signals``), so
``usv_gym.rollout`` and ``evaluate.py`` treat it exactly like AISMC-NDO. Every ``action_period`` it
builds the same observation as ``USVGainTuning-v0`` (:func:`agents.gain_tuning.gain_observation`),
asks the policy (deterministic) for multipliers and applies them through the same
:class:`~agents.gain_tuning.GainSchedule`; in between, the inner controller runs at ``dt``. It is a
:class:`usv_gym.closed_loop.DecisionController`: the closed loop (evaluation) runs each period in between
as one fused compiled call of the inner controller and the plant, bit-identical to calling it per step.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from usv_gym.closed_loop import DecisionController
from usv_gym.vessels import VesselParams, get_vessel

from .gain_tuning import (
    CORE_KEYWORDS,
    N_EXTENDED,
    NOBS_BASE,
    ExtendedObservation,
    GainSchedule,
    _check_base_gains_feasible,
    base_controller_of,
    base_ratio,
    decision_grid,
    gain_observation,
    measured_position_error,
)
from .ppo import ConfigError, check_gain_env_kwargs, load_policy

__all__ = ["RLSMC", "PRETRAINED", "pretrained_available"]

PRETRAINED = Path(__file__).parent / "pretrained"


def pretrained_available(path: str | Path = PRETRAINED) -> bool:
    path = Path(path)
    return (path / "model.zip").exists() and (path / "metadata.json").exists()


def _policy_env_kwargs(policy_dir: Path) -> tuple[dict, dict, Path]:
    """(metadata, env_kwargs, the file they came from) of a shipped policy (metadata.json) or of a train.py run
    directory (config.yml), checked like a training config (:func:`agents.ppo.check_gain_env_kwargs`)."""
    meta_path, cfg_path = policy_dir / "metadata.json", policy_dir / "config.yml"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            env = meta["env_kwargs"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"RL-SMC policy description {meta_path} is corrupt: {type(exc).__name__}") from None
        if not isinstance(env, dict) or not all(isinstance(k, str) for k in env):
            raise ConfigError(f"{meta_path}: env_kwargs must be a mapping, got {env!r}")
        check_gain_env_kwargs(env, f"{meta_path.name} env_kwargs")
        _check_recorded(meta, env, meta_path)
        return meta, dict(env), meta_path
    if cfg_path.exists():
        from .ppo import load_config

        cfg = load_config(cfg_path)  # validates it
        run_path = policy_dir / "run.json"
        if run_path.is_file():  # a train.py run: what training recorded must still be config.yml's
            try:
                run = json.loads(run_path.read_text(encoding="utf-8"))
            except (OSError, ValueError, UnicodeDecodeError) as exc:
                raise ConfigError(f"{run_path} is corrupt: {type(exc).__name__}") from None
            if isinstance(run, dict):
                _check_recorded(run, dict(cfg.env_kwargs), run_path, against=cfg_path)
        return {"config": str(cfg_path)}, dict(cfg.env_kwargs), cfg_path
    raise ConfigError(f"no RL-SMC policy in {policy_dir} (expected metadata.json or a train.py config.yml)")


def _check_recorded(record: dict, env: dict, where: Path, against: Path | None = None) -> None:
    """The base controller, gain names and env keywords recorded at train time (run.json, and metadata.json
    written from it by agents.ship) must be those the policy is now described with. A description without the
    record (the policy shipped before train.py recorded it) is used as it is: its env_kwargs are then the only
    description, checked against the model's sizes by :func:`_check_policy_matches`."""
    from .ppo import policy_record

    now = policy_record(env)
    for key in ("base_controller", "gain_names", "env_kwargs"):
        if key in record and where.name == "metadata.json" and key == "env_kwargs":
            continue  # metadata.json's env_kwargs is itself the record
        if key in record and record[key] != now[key]:
            src = f"{against}: {key} is {now[key]!r}" if against else f"{where}: env_kwargs give {key} {now[key]!r}"
            raise ConfigError(f"{src}, but the policy was trained with {record[key]!r} ({where.name})")


def _check_policy_matches(model, env: dict, where: str) -> tuple[str, ...]:
    """The policy's observation and action sizes must be those of the gain set the description names; returns
    the gain names. (Two gain sets of the same size cannot be told apart from the model alone.)"""
    from .gain_tuning import _gain_sets

    base = env.get("base_controller", "aismc-ndo")
    table = _gain_sets()[base]
    names = tuple(env["gain_names"]) if env.get("gain_names") is not None else tuple(table)
    unknown = [g for g in names if g not in table]
    if unknown:
        raise ConfigError(f"{where}: gain_names {unknown} are not tunable for {base}; valid: {list(table)}")
    k = len(names)
    act, obs = tuple(model.action_space.shape or ()), tuple(model.observation_space.shape or ())
    nobs = NOBS_BASE + k + (N_EXTENDED if env.get("observation", "default") == "extended" else 0)
    if act != (k,) or obs != (nobs,):
        raise ConfigError(
            f"{where} does not match the model: base_controller {base!r} with {k} gains {list(names)} needs actions "
            f"of shape ({k},) and observations ({nobs},), the model has {act} and {obs}"
        )
    return names


class RLSMC(DecisionController):
    """PPO-scheduled gains on top of an analytic controller (default AISMC-NDO).

    A :class:`usv_gym.closed_loop.DecisionController`: every ``decision_period`` (the policy's ``action_period``)
    :meth:`decide` builds the tuner's observation, asks the policy and moves the gains; the closed loop runs the
    period in between as one fused call of the inner controller, and a per-step caller gets the same order."""

    name = "rl-smc"

    def __init__(
        self, vessel: VesselParams | str = "paper", policy_dir: str | Path = PRETRAINED, model: str | Path | None = None
    ):
        self.vessel = get_vessel(vessel)
        policy_dir = Path(policy_dir)
        self.meta, env, source = _policy_env_kwargs(policy_dir)
        if env.get("mode", "gains") != "gains":
            raise ConfigError("RLSMC deploys gain-mode policies only (mode='gains')")
        model_path = Path(model) if model is not None else policy_dir / "model.zip"
        # model.zip ↔ vecnormalize.pkl, best_model.zip ↔ best_vecnormalize.pkl, model_N_steps ↔ vecnormalize_N_steps
        stats = model_path.with_name(model_path.stem.replace("model", "vecnormalize") + ".pkl")
        self.model, self.normalize = load_policy(model_path, stats if stats.exists() else None)
        self.extended = env.get("observation", "default") == "extended"
        _check_policy_matches(self.model, env, str(source))
        self.base = env.get("base_controller", "aismc-ndo")
        overrides = dict(env.get("controller_gains") or {})
        try:
            # the base gains the policy was trained on: the values recorded when it was shipped (a later
            # re-tuning of agents/pretrained/tuned_gains.json must not move them), else resolved as training did
            recorded = self.meta.get("base_gains") if isinstance(self.meta.get("base_gains"), dict) else None
            spec = dict(recorded) if recorded else env.get("base_gains")
            self.inner, self.base_gains = base_controller_of(self.base, self.vessel, overrides, spec)
            ratio_max = float(env.get("bandwidth_ratio_max", 1.34))
            ratio = base_ratio(self.base, self.vessel, overrides, self.inner, self.base_gains, ratio_max)
        except (ValueError, TypeError, KeyError) as exc:
            raise ConfigError(f"{source}: {exc}") from None
        self.action_period = self.decision_period = float(env.get("action_period", 1.0))
        c, rate = env.get("c", math.log(2.0)), env.get("max_log_rate")
        self._sched_args = (self.base, env.get("gain_names"), c, rate, ratio)
        # the time-since-convergence scale of the extended observation: half the *training* episode's horizon
        from usv_gym.scenarios import make_scenario

        scen = {k: v for k, v in env.items() if k not in CORE_KEYWORDS}
        try:
            sc = make_scenario(env.get("scenario", "random"), **scen)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{source}: scenario: {exc}") from None
        sub, n_decisions = decision_grid(sc.dt, sc.n_steps, self.action_period)
        self._horizon = n_decisions * sub * sc.dt  # [s] as GainTuningCore counts it
        self.ext: ExtendedObservation | None = None
        self.schedule: GainSchedule | None = None
        self.reset(1)

    def reset(self, n: int = 1) -> None:
        super().reset(n)
        self.schedule = None  # built at the first step, when dt is known

    def start(self, dt: float) -> None:
        self.schedule = GainSchedule(self.inner, *self._sched_args, dt)
        self.schedule.resize(self.n)
        if self.base_gains:
            _check_base_gains_feasible(self.schedule)
        self.schedule.apply()
        if self.extended:
            k = len(self.schedule.names)
            self.ext = ExtendedObservation(self.n, self.vessel, self.action_period, self._horizon, NOBS_BASE + k)

    def decide(self, meas: np.ndarray, ref: np.ndarray, sat_frac: np.ndarray, dt: float) -> None:
        """The tuner's observation (:func:`agents.gain_tuning.gain_observation`) → deterministic policy action →
        :meth:`GainSchedule.update` (rate-limited, constrained gains into the inner controller)."""
        obs = gain_observation(
            meas, ref, self.inner.sig, self.inner.SIGNALS, sat_frac, self.schedule.log / self.schedule.c, self.vessel
        )
        if self.ext is not None:
            if self.path is None or self.path.shape[0] != self.n:
                raise RuntimeError(
                    "this RL-SMC policy observes the reference ahead (observation='extended'): run it through "
                    "usv_gym.closed_loop.ClosedLoop or usv_gym.rollout, or call bind_path(sim.pp) with the plant's "
                    f"path parameters for its {self.n} rows"
                )
            full = np.zeros((self.n, obs.shape[1] + N_EXTENDED))
            full[:, : obs.shape[1]] = obs
            epos, t = measured_position_error(meas, ref), np.full(self.n, self.count * dt)
            if self.count == 0:  # the episode's first decision: the env's reset observation
                self.ext.reset_rows(np.arange(self.n), full, epos, t, self.path)
            else:
                self.ext.update(full, epos, t, self.path)
            obs = full
        action, _ = self.model.predict(self.normalize(obs.astype(np.float32)), deterministic=True)
        self.schedule.update(np.asarray(action, dtype=np.float64).reshape(self.n, -1))

    def decision_signals(self) -> dict[str, np.ndarray]:
        if self.schedule is None:
            return {}
        mult = np.exp(self.schedule.log)
        return {f"mult_{name}": mult[:, j] for j, name in enumerate(self.schedule.names)}
