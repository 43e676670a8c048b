"""The deployed RL-SMC controller: a trained PPO gain tuner driving AISMC-NDO, behind the controller protocol.

``RLSMC(vessel)`` loads ``agents/pretrained/`` (or any run directory) and behaves like any other
controller (``reset(n)``, ``ctrl(state, reference, dt) -> τ``, ``applied(τ)``, ``signals``), so
``usv_gym.rollout`` and ``evaluate.py`` treat it exactly like AISMC-NDO. Every ``action_period`` it
builds the same observation as ``USVGainTuning-v0`` (:func:`agents.gain_tuning.gain_observation`),
asks the policy (deterministic) for multipliers and applies them through the same
:class:`~agents.gain_tuning.GainSchedule`; in between, the inner controller runs at ``dt``. It is a
:class:`usv_gym.closed_loop.DecisionController`: the closed loop (evaluation) runs each period in between
as one fused compiled call of the inner controller and the plant, bit-identical to calling it per step.
The policy is SB3's model, or (``inference="numpy"``) the same weights read from its zip and evaluated with
numpy (:class:`NumpyPolicy`), which spares the torch import.
"""

from __future__ import annotations

import base64
import io
import json
import math
import pickle
import zipfile
from collections import OrderedDict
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
from .ppo import ConfigError, check_gain_env_kwargs, load_policy, observation_normalizer

__all__ = ["RLSMC", "PRETRAINED", "NumpyPolicy", "load_inference_policy", "pretrained_available"]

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


def _training_scenario(env: dict, source: Path):
    """The scenario a policy was trained on, from its env keywords (the tuner's scenario and its overrides)."""
    from usv_gym.scenarios import make_scenario

    scen = {k: v for k, v in env.items() if k not in CORE_KEYWORDS}
    try:
        return make_scenario(env.get("scenario", "random"), **scen)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{source}: scenario: {exc}") from None


def policy_vessel(policy_dir: str | Path = PRETRAINED) -> str:
    """Name of the vessel a policy (a policy or train.py run directory) was trained on, read from its record: the
    vessel where it applies."""
    _, env, source = _policy_env_kwargs(Path(policy_dir))
    return _training_scenario(env, source).vessel_params.name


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


# ---------------------------------------------------------------------------------------------- numpy inference
# A deterministic action of SB3's MlpPolicy is a few matrix products: evaluating them with numpy spares the
# torch and SB3 imports and SB3's model construction (≈ 5–6 s of every `python evaluate.py`). The weights are read
# from the SB3 zip itself (policy.pth, torch's zip format: a pickle whose tensors point into raw little-endian
# storage files), so SB3's save stays the one source of them. Only what this reader understands is read this way;
# anything else (another architecture, a custom extractor, gSDE, a corrupt file) is loaded by SB3.

_ACTIVATIONS = {"Tanh": np.tanh, "ReLU": lambda x: np.maximum(x, 0.0)}
_POLICY_KWARGS = {"net_arch", "activation_fn", "log_std_init", "ortho_init", "share_features_extractor"}
_POLICY_KWARGS |= {"optimizer_class", "optimizer_kwargs"}  # training only: no effect on a deterministic action
_STORAGES = {"FloatStorage": "f4", "DoubleStorage": "f8", "HalfStorage": "f2"}


class _NotReadable(Exception):
    """The files are not something :class:`NumpyPolicy` reads (SB3 then loads them, and reports any error)."""


class _Ref:
    """A torch or SB3 name met in a pickle, kept as a name: nothing is imported or called."""

    def __init__(self, module: str, name: str):
        self.module, self.name = module, name

    def __call__(self, *args, **kwargs):
        raise _NotReadable(f"{self.module}.{self.name} would have to run")


class _Stats:
    """Stand-in for SB3's ``VecNormalize`` and ``RunningMeanStd``: their pickled attributes, nothing else."""

    def __setstate__(self, state):
        if not isinstance(state, dict):
            raise _NotReadable("unexpected statistics state")
        self.__dict__.update(state)


class _VecNormalizeState(_Stats):
    pass


class _RunningMeanStdState(_Stats):
    pass


_STAT_CLASSES = {
    ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"): _VecNormalizeState,
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"): _RunningMeanStdState,
}


class _Unpickler(pickle.Unpickler):
    """Resolves numpy, gymnasium's spaces and OrderedDict; torch/SB3 names become :class:`_Ref` (or the two
    statistics stand-ins); every other global is refused. Tensors are rebuilt as numpy arrays over the zip's
    storage files (``storages``: key → bytes, ``byteorder``: ``"<"`` or ``">"``)."""

    def __init__(self, data: bytes, storages=None, byteorder: str = "<"):
        super().__init__(io.BytesIO(data))
        self.storages, self.byteorder = storages, byteorder

    def find_class(self, module, name):
        if (module, name) in _STAT_CLASSES:
            return _STAT_CLASSES[(module, name)]
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return self._rebuild_tensor
        if module == "numpy" or module.startswith(("numpy.", "gymnasium.spaces")):
            return super().find_class(module, name)
        if module.split(".")[0] in ("torch", "stable_baselines3"):
            return _Ref(module, name)
        raise _NotReadable(f"global {module}.{name}")

    def persistent_load(self, pid):
        # torch's zip format: ('storage', storage type, key, location, number of elements)
        if self.storages is None or not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise _NotReadable("unexpected persistent id")
        kind, key, numel = pid[1], str(pid[2]), int(pid[4])
        if not isinstance(kind, _Ref) or kind.name not in _STORAGES or key not in self.storages:
            raise _NotReadable(f"storage {getattr(kind, 'name', kind)!r}")
        arr = np.frombuffer(self.storages[key], dtype=self.byteorder + _STORAGES[kind.name])
        if arr.size < numel:
            raise _NotReadable("truncated storage")
        return arr[:numel]

    @staticmethod
    def _rebuild_tensor(storage, offset, size, stride, requires_grad=False, hooks=None, metadata=None):
        size, stride = tuple(int(n) for n in size), tuple(int(n) for n in stride)
        end = int(offset) + sum((n - 1) * s for n, s in zip(size, stride)) + 1 if all(size) else int(offset)
        if not isinstance(storage, np.ndarray) or int(offset) < 0 or end > storage.size:
            raise _NotReadable("tensor outside its storage")
        view = np.lib.stride_tricks.as_strided(
            storage[int(offset) :], size, tuple(s * storage.itemsize for s in stride), writeable=False
        )
        return np.array(view, dtype=storage.dtype.newbyteorder("="))


def _loads(data: bytes, **kw):
    try:
        return _Unpickler(data, **kw).load()
    except _NotReadable:
        raise
    except Exception as exc:  # a truncated or foreign pickle
        raise _NotReadable(f"{type(exc).__name__}") from None


def _read_state_dict(policy_pth: bytes) -> dict[str, np.ndarray]:
    """The state dict saved by ``torch.save`` (zip format) as numpy arrays, without torch."""
    with zipfile.ZipFile(io.BytesIO(policy_pth)) as z:
        names = z.namelist()
        pkl = [n for n in names if n.endswith("/data.pkl")]
        if len(pkl) != 1:
            raise _NotReadable("not torch's zip format")
        root = pkl[0][: -len("data.pkl")]
        order = z.read(root + "byteorder").decode().strip() if root + "byteorder" in names else "little"
        prefix = root + "data/"
        storages = {n[len(prefix) :]: z.read(n) for n in names if n.startswith(prefix)}
        state = _loads(z.read(pkl[0]), storages=storages, byteorder="<" if order == "little" else ">")
    if not isinstance(state, dict) or not all(isinstance(v, np.ndarray) for v in state.values()):
        raise _NotReadable("policy.pth is not a state dict of tensors")
    return dict(state)


def _serialized(data: dict, key: str):
    item = data.get(key)
    if not (isinstance(item, dict) and ":serialized:" in item):
        raise _NotReadable(f"no {key}")
    return _loads(base64.b64decode(item[":serialized:"]))


class NumpyPolicy:
    """The deterministic action of a saved SB3 PPO ``MlpPolicy`` (Box observations and actions), with numpy.

    The same layers as SB3's actor (flatten → ``mlp_extractor.policy_net`` → ``action_net`` → the Gaussian's
    mode, clipped to the action space as ``predict`` does), evaluated in float64 from the float32 weights and
    returned as float32: equal to SB3's float32 ``predict`` to ≈ 5e-7 (its own results move by as much with the
    batch size), and the same for a row whatever the batch. ``predict`` has SB3's signature (deterministic only).
    Build it with :meth:`load` (or :func:`load_inference_policy`)."""

    def __init__(self, layers, action_net, activation: str, observation_space, action_space):
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in layers]
        self.action_w, self.action_b = (np.asarray(a, np.float64) for a in action_net)
        self.activation = activation
        self._act = _ACTIVATIONS[activation]
        self.observation_space, self.action_space = observation_space, action_space
        self._low = np.asarray(action_space.low, np.float32)
        self._high = np.asarray(action_space.high, np.float32)

    @classmethod
    def load(cls, model_path: str | Path) -> NumpyPolicy:
        """Read ``model_path`` (an SB3 PPO zip); :class:`_NotReadable` when it is not a policy this class
        evaluates exactly as SB3 does."""
        from gymnasium import spaces

        try:
            with zipfile.ZipFile(model_path) as z:
                data, policy_pth = json.loads(z.read("data")), z.read("policy.pth")
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise _NotReadable(type(exc).__name__) from None
        if not isinstance(data, dict):
            raise _NotReadable("data")
        pclass = _serialized(data, "policy_class")
        if not (isinstance(pclass, _Ref) and pclass.name in ("ActorCriticPolicy", "MlpPolicy")):
            raise _NotReadable(f"policy class {getattr(pclass, 'name', pclass)!r}")
        kwargs = _serialized(data, "policy_kwargs") if "policy_kwargs" in data else {}
        if not isinstance(kwargs, dict) or set(kwargs) - _POLICY_KWARGS or data.get("use_sde", False):
            raise _NotReadable("policy keywords")
        act = kwargs.get("activation_fn", _Ref("torch.nn.modules.activation", "Tanh"))
        if not (isinstance(act, _Ref) and act.module.startswith("torch.nn") and act.name in _ACTIVATIONS):
            raise _NotReadable("activation")
        obs_space, act_space = _serialized(data, "observation_space"), _serialized(data, "action_space")
        flat = [isinstance(s, spaces.Box) and len(s.shape) == 1 for s in (obs_space, act_space)]
        if not all(flat):
            raise _NotReadable("spaces")
        sd = _read_state_dict(policy_pth)
        pi = sorted(
            int(k.split(".")[2]) for k in sd if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight")
        )
        if pi != list(range(0, 2 * len(pi), 2)):  # Linear, activation, Linear, activation, ...
            raise _NotReadable("policy_net layout")
        layers = [(sd[f"mlp_extractor.policy_net.{i}.weight"], sd[f"mlp_extractor.policy_net.{i}.bias"]) for i in pi]
        head = (sd["action_net.weight"], sd["action_net.bias"]) if "action_net.weight" in sd else None
        expected = {f"mlp_extractor.policy_net.{i}.{p}" for i in pi for p in ("weight", "bias")}
        if head is None or not expected <= set(sd):
            raise _NotReadable("weights")
        n = obs_space.shape[0]
        for w, b in [*layers, head]:  # each layer must take the previous one's width
            if w.ndim != 2 or w.shape[1] != n or b.shape != (w.shape[0],):
                raise _NotReadable("layer sizes")
            n = w.shape[0]
        if n != act_space.shape[0]:
            raise _NotReadable("action size")
        return cls(layers, head, act.name, obs_space, act_space)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """(actions, state) as SB3's ``predict(observation, deterministic=True)``: a batch (n, n_obs) gives (n,
        n_act), one observation (n_obs,) gives (n_act,)."""
        if not deterministic:
            raise ValueError("NumpyPolicy gives deterministic actions only (deterministic=True)")
        x = np.asarray(observation, dtype=np.float32)  # SB3 feeds the policy float32
        single = x.shape == self.observation_space.shape
        h = x.reshape(-1, self.observation_space.shape[0]).astype(np.float64)
        for w, b in self.layers:
            h = self._act(h @ w.T + b)
        a = np.clip((h @ self.action_w.T + self.action_b).astype(np.float32), self._low, self._high)
        return (a[0] if single else a), state


def load_inference_policy(model_path: str | Path, stats_path: str | Path | None, inference: str = "sb3"):
    """``(policy, normalize)`` for deployment: ``inference="sb3"`` is :func:`agents.ppo.load_policy` (SB3's model);
    ``"numpy"`` reads the same files into a :class:`NumpyPolicy` (no torch) when it can, and else falls back to
    SB3, which also gives every error for a missing or corrupt file. Both use the same statistics checks
    (:func:`agents.ppo.observation_normalizer`)."""
    if inference not in ("sb3", "numpy"):
        raise ValueError(f"inference must be 'sb3' or 'numpy', got {inference!r}")
    if inference == "numpy" and Path(model_path).is_file() and (stats_path is None or Path(stats_path).is_file()):
        try:
            policy = NumpyPolicy.load(model_path)
            vn = None
            if stats_path is not None:
                vn = _loads(Path(stats_path).read_bytes())
                if not isinstance(vn, _VecNormalizeState):
                    raise _NotReadable("statistics")
        except (_NotReadable, OSError):
            pass
        else:
            if vn is None:
                return policy, lambda obs: obs
            return policy, observation_normalizer(vn, policy.observation_space.shape, stats_path, Path(model_path).name)
    return load_policy(model_path, stats_path)


class RLSMC(DecisionController):
    """PPO-scheduled gains on top of an analytic controller (default AISMC-NDO).

    A :class:`usv_gym.closed_loop.DecisionController`: every ``decision_period`` (the policy's ``action_period``)
    :meth:`decide` builds the tuner's observation, asks the policy and moves the gains; the closed loop runs the
    period in between as one fused call of the inner controller, and a per-step caller gets the same order.

    ``inference``: ``"sb3"`` (default) asks SB3's loaded model, bitwise what training's ``predict`` gives;
    ``"numpy"`` evaluates the same weights with :class:`NumpyPolicy` (no torch import; actions within ≈ 5e-7 of
    SB3's), falling back to SB3 for a policy it does not read. ``evaluate.py`` uses ``"numpy"``."""

    name = "rl-smc"

    def __init__(
        self,
        vessel: VesselParams | str = "paper",
        policy_dir: str | Path = PRETRAINED,
        model: str | Path | None = None,
        inference: str = "sb3",
    ):
        self.vessel = get_vessel(vessel)
        policy_dir = Path(policy_dir)
        self.meta, env, source = _policy_env_kwargs(policy_dir)
        if env.get("mode", "gains") != "gains":
            raise ConfigError("RLSMC deploys gain-mode policies only (mode='gains')")
        model_path = Path(model) if model is not None else policy_dir / "model.zip"
        # model.zip ↔ vecnormalize.pkl, best_model.zip ↔ best_vecnormalize.pkl, model_N_steps ↔ vecnormalize_N_steps
        stats = model_path.with_name(model_path.stem.replace("model", "vecnormalize") + ".pkl")
        self.model, self.normalize = load_inference_policy(model_path, stats if stats.exists() else None, inference)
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
        sc = _training_scenario(env, source)
        self.trained_vessel = sc.vessel_params.name  # where the policy applies: the vessel it was trained on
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
