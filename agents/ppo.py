"""Building, training, checkpointing and resuming the SB3 PPO gain tuner.

Configuration files are RL Zoo hyperparameter files (``agents/configs/*.yml``): a mapping from env id
to ``n_envs``, ``n_timesteps``, ``policy``, ``normalize``, ``policy_kwargs`` (a ``dict(...)`` string
as in RL Zoo) and PPO's keyword arguments; this project adds ``env_kwargs`` and
``eval_env_kwargs`` (keywords for ``gymnasium.make_vec``).

Every value is validated once, in :class:`TrainConfig` (a frozen dataclass): a bad one raises
:class:`ConfigError` naming the key and the allowed range. ``policy_kwargs`` is parsed with ``ast`` into
literals and a fixed table of names (:func:`parse_policy_kwargs`), never evaluated.

Everything a run writes goes to ``runs/<name>/`` atomically (temporary file, fsync, rename), so a
run killed at any point can be resumed from its last checkpoint:

    model.zip  best_model.zip  vecnormalize.pkl  best_vecnormalize.pkl  config.yml  run.json
    evaluations.npz  monitor.csv  training_curve.png  checkpoints/  checkpoints/latest.json

A new run refuses a directory that already holds one (``overwrite=True`` / ``--overwrite`` deletes train.py's
files first). A resumed run keeps ``monitor.csv`` (one row per training episode, with PPO's step count in
``total_timesteps``) and ``evaluations.npz`` up to its checkpoint and appends to them, continues the training
envs' generators from the states the checkpoint saved (``env_rngs_<N>_steps.json``; an older checkpoint without
them reseeds with seed + its step count, never seed + i again), and removes the
temporary files a killed process left. ``model.zip`` and the ``.pkl`` statistics are pickles (SB3's format):
loading one runs code it contains, so load only files you trust.
"""

from __future__ import annotations

import ast
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from usv_gym import seeds as seedlib
from usv_gym.cli import UsageError
from usv_gym.io import atomic_save, atomic_write, atomic_write_json, atomic_write_text, remove_stale_temp_files

__all__ = [
    "TrainConfig",
    "load_config",
    "train",
    "latest_checkpoint",
    "load_policy",
    "observation_normalizer",
    "parse_policy_kwargs",
    "format_policy_kwargs",
    "check_gain_env_kwargs",
    "check_envs",
    "check_resume",
    "prepare_run_dir",
    "check_run_name",
    "rollout_notice",
    "ConfigError",
    "DEFAULT_EVAL_EPISODES",
    "build_train_parser",
    "train_main",
    "train_task",
    "train_seeds",
    "parse_seed_list",
]

DEFAULT_CONFIG = Path(__file__).parent / "configs" / "ppo_gain_tuning.yml"
# In-training evaluation: the first n validation episodes (usv_gym.seeds.VALIDATION, 200000+), one env row per
# episode, reseeded before every evaluation, so every evaluation of every training seed sees the same episodes.
DEFAULT_EVAL_EPISODES = 50
DEFAULT_EVAL_FREQ = 100_000  # environment steps between evaluations (each ~9 s for 50 episodes on 2 cores)
_ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "policy_kwargs", "env_kwargs", "eval_env_kwargs"}


class ConfigError(UsageError, ValueError):
    """A configuration file or value, a run directory or a saved policy is invalid (the message, one line,
    names the key or file and what is allowed). A :class:`usv_gym.cli.UsageError`, so every CLI prints it as
    one line and exits with status 2."""


# ------------------------------------------------------------------------------------------- values


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_finite(v) -> bool:
    """A finite real number, tested without converting to float (a YAML integer of 400 digits is finite but
    ``float`` of it overflows)."""
    if not _is_real(v):
        return False
    return True if isinstance(v, (int, np.integer)) else math.isfinite(v)


def _is_integral(v) -> bool:
    return _is_finite(v) and (isinstance(v, (int, np.integer)) or float(v).is_integer())


class _Range:
    """An allowed value: a real or integer number in an interval (optionally None), or a bool."""

    def __init__(self, kind: str, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, optional=False):
        self.kind, self.lo, self.hi, self.lo_open, self.hi_open, self.optional = (
            kind,
            lo,
            hi,
            lo_open,
            hi_open,
            optional,
        )

    def describe(self) -> str:
        if self.kind == "bool":
            text = "true or false"
        else:
            noun = "an integer" if self.kind == "int" else "a finite number"
            if self.hi == math.inf:
                text = f"{noun} {'>' if self.lo_open else '>='} {_num(self.lo)}"
            else:
                lo, hi = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
                text = f"{noun} in {lo}{_num(self.lo)}, {_num(self.hi)}{hi}"
        return text + (" or null" if self.optional else "")

    def check(self, key: str, v):
        if v is None and self.optional:
            return None
        if self.kind == "bool":
            if isinstance(v, (bool, np.bool_)):
                return bool(v)
        elif _is_finite(v):
            # exact comparisons (Python compares int with float exactly): no float conversion before the bounds
            v = int(v) if isinstance(v, np.integer) else v
            ok_lo = v > self.lo if self.lo_open else v >= self.lo
            ok_hi = v < self.hi if self.hi_open else v <= self.hi
            if self.kind == "int" and not _is_integral(v):
                ok_lo = False
            if ok_lo and ok_hi:
                try:
                    return int(v) if self.kind == "int" else float(v)
                except OverflowError:  # an integer beyond float range, for an unbounded float key
                    pass
        raise ConfigError(f"{key} must be {self.describe()}, got {_short(v)}")


def _num(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _short(v) -> str:
    """``repr(v)``, shortened to one readable piece (a 400-digit integer is not echoed whole)."""
    text = repr(v)
    return text if len(text) <= 60 else f"{text[:25]}...{text[-10:]} ({len(text)} characters)"


def _unit(**kw):
    return _Range("float", 0.0, 1.0, **kw)


# PPO's keyword arguments that a config file may set, with their allowed values (SB3 2.x PPO).
PPO_HYPERPARAMETERS: dict[str, _Range] = {
    "learning_rate": _Range("float", 0.0, 1.0, lo_open=True),
    "n_steps": _Range("int", 1, 10_000_000),  # steps per env per rollout; n_steps × n_envs is bounded too
    "batch_size": _Range("int", 2, 10_000_000),  # SB3: > 1 (advantage normalisation needs two samples)
    "n_epochs": _Range("int", 1, 1_000_000),
    "gamma": _unit(),
    "gae_lambda": _unit(),
    "clip_range": _Range("float", 0.0, 1.0, lo_open=True),
    "clip_range_vf": _Range("float", 0.0, lo_open=True, optional=True),
    "normalize_advantage": _Range("bool"),
    "ent_coef": _Range("float", 0.0),
    "vf_coef": _Range("float", 0.0),
    "max_grad_norm": _Range("float", 0.0, lo_open=True),
    "use_sde": _Range("bool"),
    "sde_sample_freq": _Range("int", -1, 10_000_000),
    "target_kl": _Range("float", 0.0, lo_open=True, optional=True),
    "stats_window_size": _Range("int", 1, 1_000_000),
}
# PPO keywords train.py sets itself, and where from
_SET_BY_TRAIN = {
    "seed": "--seed",
    "device": "train.py (cpu)",
    "tensorboard_log": "--tensorboard",
    "verbose": "--verbose",
    "env": "train.py",
    "rollout_buffer_class": "not configurable",
    "rollout_buffer_kwargs": "not configurable",
    "_init_setup_model": "not configurable",
}
# VecNormalize's keywords a config's ``normalize`` may set
NORMALIZE_KEYS: dict[str, _Range] = {
    "norm_obs": _Range("bool"),
    "norm_reward": _Range("bool"),
    "clip_obs": _Range("float", 0.0, lo_open=True),
    "clip_reward": _Range("float", 0.0, lo_open=True),
    "gamma": _unit(),
    "epsilon": _Range("float", 0.0, lo_open=True),
}
POLICIES = ("MlpPolicy",)  # the observations are flat float32 vectors


# ------------------------------------------------------------------------------------------- policy_kwargs
#
# RL Zoo writes ``policy_kwargs`` as Python source, e.g. "dict(net_arch=[64, 64], activation_fn=nn.Tanh)", and
# evaluates it; evaluating a config file would run any code it holds. Here it is parsed with ``ast`` into
# literals (numbers, strings, booleans, None, lists, tuples, dict(...) / {...}) plus the fixed names below,
# and every key is checked against what SB3's ActorCriticPolicy accepts. Nothing in the string is executed.

ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU", "SELU", "CELU", "Sigmoid", "Softplus", "Mish")
OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD")
_ACT_PREFIXES = ("nn.", "th.nn.", "torch.nn.")
_OPT_PREFIXES = ("optim.", "th.optim.", "torch.optim.")
MAX_LAYER = 65536  # units per hidden layer (a typo like 6400000 would exhaust memory)


def _allowed_names() -> dict[str, tuple[str, str]]:
    """Dotted name → (kind, canonical name): ``nn.Tanh``, ``th.nn.Tanh``, ``torch.nn.Tanh``, ``th.optim.Adam``..."""
    out = {}
    for a in ACTIVATIONS:
        for p in _ACT_PREFIXES:
            out[p + a] = ("activation", "nn." + a)
    for o in OPTIMIZERS:
        for p in _OPT_PREFIXES:
            out[p + o] = ("optimizer", "th.optim." + o)
    return out


_NAMES = _allowed_names()


def _resolve_name(canonical: str):
    import torch

    kind, attr = canonical.split(".", 1)[0], canonical.rsplit(".", 1)[1]
    return getattr(torch.nn, attr) if kind == "nn" else getattr(torch.optim, attr)


class _Named:
    """A whitelisted name found in the string (resolved to the torch class after validation)."""

    def __init__(self, kind: str, canonical: str):
        self.kind, self.canonical = kind, canonical

    def __repr__(self):
        return self.canonical


def _literal(node: ast.AST, key: str):
    """A policy_kwargs value from its syntax tree: literals, containers, dict(...) and whitelisted names only."""
    if isinstance(node, ast.Constant) and (node.value is None or isinstance(node.value, (bool, int, float, str))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _literal(node.operand, key)
        if _is_real(v):
            return -v if isinstance(node.op, ast.USub) else v
    elif isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, key) for e in node.elts]
    elif isinstance(node, ast.Dict):
        if any(k is None or not (isinstance(k, ast.Constant) and isinstance(k.value, str)) for k in node.keys):
            raise ConfigError(f"{key}: dictionary keys must be strings, got {ast.unparse(node)!r}")
        return {k.value: _literal(v, f"{key}.{k.value}") for k, v in zip(node.keys, node.values, strict=True)}
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(kw.arg is None for kw in node.keywords):
            raise ConfigError(f"{key}: dict(...) takes keyword arguments only, got {ast.unparse(node)!r}")
        return {kw.arg: _literal(kw.value, f"{key}.{kw.arg}") for kw in node.keywords}
    elif isinstance(node, (ast.Attribute, ast.Name)):
        dotted = _dotted(node)
        if dotted in _NAMES:
            return _Named(*_NAMES[dotted])
    raise ConfigError(
        f"{key}: {ast.unparse(node)!r} is not allowed; policy_kwargs may hold numbers, strings, true/false/None, "
        f"lists, dict(...) and the names nn.<{'|'.join(ACTIVATIONS)}> or th.optim.<{'|'.join(OPTIMIZERS)}>"
    )


def _dotted(node: ast.AST) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def _net_arch(v, key):
    def layers(x, k):
        if not isinstance(x, list) or not all(_is_integral(n) and 1 <= n <= MAX_LAYER for n in x):
            raise ConfigError(f"{k} must be a list of layer sizes (integers in [1, {MAX_LAYER}]), got {_short(x)}")
        return [int(n) for n in x]

    if isinstance(v, dict):
        bad = sorted(set(v) - {"pi", "vf"})
        if bad or not v:
            raise ConfigError(f"{key} as a dict must have keys pi and/or vf (SB3 2.x), got {sorted(v)}")
        return {k: layers(x, f"{key}.{k}") for k, x in v.items()}
    return layers(v, key)


def _named(kind):
    def check(v, key):
        if isinstance(v, str) and v in _NAMES:  # YAML mapping form: activation_fn: nn.Tanh
            v = _Named(*_NAMES[v])
        elif isinstance(v, type):  # a TrainConfig built in Python with the class itself
            hit = [c for c in {c for _, c in _NAMES.values()} if _resolve_name(c) is v]
            v = _Named(kind, hit[0]) if hit else v
        if not (isinstance(v, _Named) and v.kind == kind):
            names = ACTIVATIONS if kind == "activation" else OPTIMIZERS
            prefix = "nn." if kind == "activation" else "th.optim."
            raise ConfigError(f"{key} must be one of {[prefix + n for n in names]}, got {v!r}")
        return v

    return check


def _kwargs_dict(v, key):
    """optimizer_kwargs, first pass: a mapping of names to numbers, booleans or lists of numbers (checked
    against the optimizer's own signature in :func:`_check_optimizer_kwargs`)."""
    if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
        raise ConfigError(f"{key} must be a mapping of names to numbers or true/false, got {_short(v)}")
    return dict(v)


# optimizer keywords a config may not set: SB3 passes ``params`` and ``lr`` itself (lr is learning_rate), the
# others select device-specific implementations (a CPU run would fail or change numerics silently)
_OPTIMIZER_FIXED = {"self", "params", "lr", "foreach", "fused", "capturable", "differentiable"}


def optimizer_keywords(canonical: str) -> dict[str, Any]:
    """Keyword → default of the torch optimizer ``canonical`` (``th.optim.Adam``...) that optimizer_kwargs may set
    (from its signature, without ``params``, ``lr`` and the implementation switches)."""
    import inspect

    sig = inspect.signature(_resolve_name(canonical).__init__)
    return {
        k: p.default
        for k, p in sig.parameters.items()
        if k not in _OPTIMIZER_FIXED
        and p.default is not inspect.Parameter.empty
        and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def _check_optimizer_kwargs(d: dict) -> None:
    """optimizer_kwargs against the optimizer chosen (default Adam, as SB3): known keywords only, each value of
    the kind its default has (true/false, a finite number >= 0, a list of as many finite numbers), then the
    optimizer is built once on a dummy parameter so torch's own range checks (betas < 1, nesterov needs
    momentum...) are a one-line error now rather than a traceback when PPO starts."""
    kw = d.get("optimizer_kwargs")
    if not kw:
        return
    opt = d.get("optimizer_class")
    canonical = opt.canonical if isinstance(opt, _Named) else "th.optim.Adam"
    allowed = optimizer_keywords(canonical)
    for k, x in kw.items():
        key = f"policy_kwargs.optimizer_kwargs.{k}"
        if k == "lr":
            raise ConfigError(f"{key} cannot be set (SB3 sets the optimizer's lr from learning_rate; set that)")
        if k not in allowed:
            raise ConfigError(
                f"policy_kwargs.optimizer_kwargs: {canonical} takes no keyword {k!r}; allowed: {sorted(allowed)}"
            )
        default = allowed[k]
        if isinstance(default, bool):
            ok = isinstance(x, (bool, np.bool_))
            what = "true or false"
        elif isinstance(default, (tuple, list)):
            ok = (
                isinstance(x, (list, tuple))
                and len(x) == len(default)
                and all(_is_finite(e) and 0 <= e < 1e6 for e in x)
            )
            what = f"a list of {len(default)} finite numbers >= 0"
        else:
            ok = _is_finite(x) and 0 <= x <= 1e6
            what = "a finite number in [0, 1e6]"
        if not ok:
            raise ConfigError(f"{key} must be {what}, got {_short(x)}")
    import torch

    args = {k: (tuple(float(e) for e in x) if isinstance(x, (list, tuple)) else x) for k, x in kw.items()}
    try:
        _resolve_name(canonical)([torch.zeros(1, requires_grad=True)], lr=1e-3, **args)
    except (ValueError, TypeError, RuntimeError) as exc:
        raise ConfigError(f"policy_kwargs.optimizer_kwargs rejected by {canonical}: {_reason(exc)}") from None


# an upper bound on the policy's size (weights of the actor and critic MLPs): beyond it a typo such as
# net_arch=[65536]*3 (8.6e9 weights, 34 GB) would exhaust memory instead of failing
MAX_POLICY_PARAMETERS = 10_000_000


def policy_parameter_count(policy_kwargs: dict, obs_dim: int = 1, act_dim: int = 1) -> int:
    """Trainable parameters of SB3's MlpPolicy with these (validated) policy_kwargs: actor and critic MLPs
    (SB3 2.x: a list ``net_arch`` gives both the same layers, default pi = vf = [64, 64]), the action head,
    the value head and the log-std vector. With the default dims 1 it is a lower bound."""
    arch = policy_kwargs.get("net_arch", {"pi": [64, 64], "vf": [64, 64]})
    pi, vf = (arch.get("pi", []), arch.get("vf", [])) if isinstance(arch, dict) else (arch, arch)

    def mlp(layers, n_in):
        total = 0
        for n in layers:
            total += n_in * n + n
            n_in = n
        return total, n_in

    p_pi, last_pi = mlp(pi, obs_dim)
    p_vf, last_vf = mlp(vf, obs_dim)
    return int(p_pi + p_vf + last_pi * act_dim + act_dim + last_vf + 1 + act_dim)


def check_policy_size(policy_kwargs: dict, obs_dim: int = 1, act_dim: int = 1) -> int:
    """Refuse a policy above :data:`MAX_POLICY_PARAMETERS` parameters (:class:`ConfigError` naming net_arch)."""
    n = policy_parameter_count(policy_kwargs, obs_dim, act_dim)
    if n > MAX_POLICY_PARAMETERS:
        raise ConfigError(
            f"policy_kwargs.net_arch gives {n:.3g} parameters (observations {obs_dim}, actions {act_dim}); at most "
            f"{MAX_POLICY_PARAMETERS:.0e} are allowed"
        )
    return n


def _range_check(r):
    return lambda v, key: r.check(key, v)


# ActorCriticPolicy's keyword arguments (SB3 2.x) that a config may set
POLICY_KWARGS = {
    "net_arch": _net_arch,
    "activation_fn": _named("activation"),
    "ortho_init": _range_check(_Range("bool")),
    "log_std_init": _range_check(_Range("float", -20.0, 20.0)),
    "full_std": _range_check(_Range("bool")),
    "use_expln": _range_check(_Range("bool")),
    "squash_output": _range_check(_Range("bool")),
    "share_features_extractor": _range_check(_Range("bool")),
    "optimizer_class": _named("optimizer"),
    "optimizer_kwargs": _kwargs_dict,
}


def _validate_policy_kwargs(d) -> dict:
    if not isinstance(d, dict):
        raise ConfigError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {type(d).__name__}")
    unknown = sorted(str(k) for k in set(d) - set(POLICY_KWARGS))
    if unknown:
        raise ConfigError(f"policy_kwargs: unknown key(s) {unknown}; allowed: {sorted(POLICY_KWARGS)}")
    out = {k: POLICY_KWARGS[k](v, f"policy_kwargs.{k}") for k, v in d.items()}
    _check_optimizer_kwargs(out)
    check_policy_size(out)
    return out


def _canonical_policy_kwargs(value: Any) -> dict:
    """policy_kwargs (None, a mapping, or an RL Zoo ``dict(...)``/``{...}`` string) → validated dict whose
    whitelisted names are :class:`_Named` placeholders. Never evaluates the string."""
    if value is None:
        return {}
    if isinstance(value, str):
        if len(value) > 10_000:
            raise ConfigError(f"policy_kwargs is too long ({len(value)} characters, at most 10000)")
        try:
            tree = ast.parse(value.strip(), mode="eval")
            value = _literal(tree.body, "policy_kwargs")
        except SyntaxError as exc:
            raise ConfigError(f"policy_kwargs is not a valid dict(...) expression: {exc.msg}") from None
        except (ValueError, RecursionError, MemoryError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"policy_kwargs is not a valid dict(...) expression: {type(exc).__name__}") from None
        if not isinstance(value, dict):
            raise ConfigError(f"policy_kwargs must be a dict(...) or {{...}} expression, got {ast.unparse(tree)!r}")
    return _validate_policy_kwargs(value)


def parse_policy_kwargs(value: Any) -> dict:
    """The one parser of ``policy_kwargs``: validated keyword arguments for SB3's ``ActorCriticPolicy``, with the
    whitelisted names resolved to torch classes. Raises :class:`ConfigError` (one line, naming the key and what is
    allowed) for anything else; nothing in a string is executed."""

    def resolve(v):
        if isinstance(v, _Named):
            return _resolve_name(v.canonical)
        if isinstance(v, dict):
            return {k: resolve(x) for k, x in v.items()}
        if isinstance(v, list):
            return [resolve(x) for x in v]
        return v

    return resolve(_canonical_policy_kwargs(value))


def format_policy_kwargs(value: Any) -> str | None:
    """The RL Zoo ``dict(...)`` string of ``policy_kwargs`` (validated; ``parse_policy_kwargs`` reads it back)."""
    d = _canonical_policy_kwargs(value)
    if not d:
        return None

    def fmt(v):
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={fmt(x)}" for k, x in v.items()) + ")"
        if isinstance(v, list):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(v)

    return fmt(d)


# ------------------------------------------------------------------------------------------- config


def _parse_normalize(value: Any) -> dict | None:
    if value in (None, False):
        return None
    if value is True:
        return {}
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            raise ConfigError(f"normalize must be true/false or a dict literal string, got {value!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"normalize must be true/false or a dict, got {value!r}")
    unknown = sorted(str(k) for k in set(value) - set(NORMALIZE_KEYS))
    if unknown:
        raise ConfigError(f"normalize: unknown key(s) {unknown}; allowed: {sorted(NORMALIZE_KEYS)}")
    return {k: NORMALIZE_KEYS[k].check(f"normalize.{k}", v) for k, v in value.items()}


def check_gain_env_kwargs(kw: dict, where: str = "env_kwargs") -> None:
    """The gain-tuning keywords whose bad values the env would accept silently or crash on: ``gain_names``
    (a non-empty list of distinct names, not a plain string), ``max_log_rate`` (None or > 0), ``action_period``
    and ``c`` (> 0, a named box ``"default"``/``"wide"`` or a mapping gain → number; see
    :func:`agents.gain_tuning.log_range`). Shared by train.py's config and RL-SMC's metadata.json."""
    if "gain_names" in kw and kw["gain_names"] is not None:
        g = kw["gain_names"]
        if not isinstance(g, (list, tuple)) or not g or not all(isinstance(x, str) for x in g) or len(set(g)) != len(g):
            raise ConfigError(f"{where}.gain_names must be a non-empty list of distinct gain names, got {g!r}")
    for key, r in (
        ("max_log_rate", _Range("float", 0.0, lo_open=True, optional=True)),
        ("action_period", _Range("float", 0.0, lo_open=True)),
        ("bandwidth_ratio_max", _Range("float", 1.0, lo_open=True)),
    ):
        if key in kw:
            r.check(f"{where}.{key}", kw[key])
    if "c" in kw:  # a number, a named box ("default", "wide") or a mapping gain → number
        from .gain_tuning import _gain_sets, log_range

        names = kw.get("gain_names") or list(_gain_sets().get(kw.get("base_controller", "aismc-ndo"), {}))
        c = kw["c"]
        if not isinstance(c, (str, dict)):
            _Range("float", 0.0, lo_open=True).check(f"{where}.c", c)
        try:
            log_range(thaw(c) if isinstance(c, dict) else c, names)
        except ValueError as exc:
            raise ConfigError(f"{where}.c: {exc}") from None
    if "base_controller" in kw:
        from .gain_tuning import GAIN_SETS

        if kw["base_controller"] not in GAIN_SETS:
            raise ConfigError(
                f"{where}.base_controller must be one of {list(GAIN_SETS)}, got {kw['base_controller']!r}"
            )


MAX_ENVS = 4096  # parallel environments (each holds its own state, buffers and generators)
MAX_ROLLOUT = 10_000_000  # n_steps × n_envs: the rollout buffer holds this many samples (observations, actions...)


class FrozenDict(dict):
    """A read-only ``dict`` (TrainConfig's mappings, so a validated value cannot be changed afterwards): mutation
    raises ``TypeError``. A ``dict`` subclass, so ``**cfg.ppo``, ``json`` and SB3 take it; nested mappings are
    frozen too and lists become tuples."""

    def _refuse(self, *args, **kwargs):
        raise TypeError("TrainConfig mappings are read-only (validated once); build a new TrainConfig instead")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __hash__(self):
        return hash(tuple(sorted(self.items(), key=lambda kv: kv[0])))


def freeze(v):
    """``v`` with every mapping a :class:`FrozenDict` and every list a tuple (recursively)."""
    if isinstance(v, dict):
        return FrozenDict({k: freeze(x) for k, x in v.items()})
    if isinstance(v, (list, tuple)):
        return tuple(freeze(x) for x in v)
    return v


def thaw(v):
    """The plain ``dict``/``list`` copy of a frozen value (for YAML, and for callers that modify what they get)."""
    if isinstance(v, dict):
        return {k: thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [thaw(x) for x in v]
    return v


@dataclass(frozen=True)
class TrainConfig:
    """A validated training configuration (RL Zoo entry). Every field is checked at construction; a bad value
    raises :class:`ConfigError` naming the key and the allowed range. ``policy_kwargs`` is kept as its canonical
    ``dict(...)`` string (:func:`parse_policy_kwargs` turns it into keyword arguments)."""

    env_id: str
    n_envs: int = 8
    n_timesteps: int = 100_000
    policy: str = "MlpPolicy"
    normalize: dict | None = field(default_factory=dict)
    policy_kwargs: str | dict | None = None
    ppo: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    eval_env_kwargs: dict = field(default_factory=dict)

    def __post_init__(self):
        put = object.__setattr__
        put(self, "n_envs", _Range("int", 1, MAX_ENVS).check("n_envs", self.n_envs))
        put(self, "n_timesteps", _Range("int", 1).check("n_timesteps", self.n_timesteps))
        if self.policy not in POLICIES:
            raise ConfigError(f"policy must be one of {list(POLICIES)}, got {self.policy!r}")
        if self.normalize is not None:
            put(self, "normalize", _parse_normalize(self.normalize))
        if self.normalize is not None:
            put(self, "normalize", freeze(self.normalize))
        if not isinstance(self.ppo, dict):
            raise ConfigError(f"PPO hyperparameters must be a mapping, got {self.ppo!r}")
        ppo = {}
        for k, v in self.ppo.items():
            if k in _SET_BY_TRAIN:
                raise ConfigError(f"{k} cannot be set in a config file (set by {_SET_BY_TRAIN[k]})")
            if k not in PPO_HYPERPARAMETERS:
                raise ConfigError(
                    f"unknown PPO hyperparameter {k!r}; valid: {sorted(set(PPO_HYPERPARAMETERS) | _ZOO_KEYS)}"
                )
            ppo[k] = PPO_HYPERPARAMETERS[k].check(k, v)
        put(self, "ppo", freeze(ppo))
        if ppo.get("n_steps", 2048) * self.n_envs < 2:
            raise ConfigError(f"n_steps × n_envs must be >= 2 (SB3), got {ppo.get('n_steps', 2048)} × {self.n_envs}")
        if ppo.get("n_steps", 2048) * self.n_envs > MAX_ROLLOUT:
            raise ConfigError(
                f"n_steps × n_envs (the rollout buffer's samples) must be <= {MAX_ROLLOUT:.0e}, got "
                f"{ppo.get('n_steps', 2048)} × {self.n_envs} = {ppo.get('n_steps', 2048) * self.n_envs:.3g}"
            )
        for key in ("env_kwargs", "eval_env_kwargs"):
            v = getattr(self, key)
            if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
                raise ConfigError(f"{key} must be a mapping of keyword names to values, got {_short(v)}")
            put(self, key, freeze(v))
        check_gain_env_kwargs(self.env_kwargs, "env_kwargs")
        check_gain_env_kwargs({**self.env_kwargs, **self.eval_env_kwargs}, "eval_env_kwargs")
        pk = _canonical_policy_kwargs(
            thaw(self.policy_kwargs) if isinstance(self.policy_kwargs, dict) else self.policy_kwargs
        )
        if pk.get("squash_output") and not ppo.get("use_sde", False):
            raise ConfigError("policy_kwargs.squash_output can be true only with use_sde: true (SB3)")
        put(self, "policy_kwargs", format_policy_kwargs(pk))

    @property
    def rollout(self) -> int:
        """Environment steps of one PPO rollout (n_steps × n_envs): PPO learns in whole rollouts."""
        return self.ppo.get("n_steps", 2048) * self.n_envs

    def to_zoo(self) -> dict:
        entry = {
            "n_envs": self.n_envs,
            "n_timesteps": self.n_timesteps,
            "policy": self.policy,
            "normalize": repr(thaw(self.normalize)) if self.normalize is not None else False,
        }
        if self.policy_kwargs is not None:
            entry["policy_kwargs"] = self.policy_kwargs
        entry.update(thaw(self.ppo))
        entry["env_kwargs"] = thaw(self.env_kwargs)
        entry["eval_env_kwargs"] = thaw(self.eval_env_kwargs)
        return {self.env_id: entry}


def load_config(path: str | os.PathLike | None = None, env_id: str | None = None) -> TrainConfig:
    """Read an RL Zoo-style YAML file; ``env_id`` picks the entry when the file has several."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a directory") from None
    except OSError as exc:
        raise ConfigError(f"config file {path} cannot be read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config file {path} is not UTF-8 text") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"config file {path} must map an env id to hyperparameters (RL Zoo format)")
    if env_id is None:
        if len(data) != 1:
            raise ConfigError(f"config file {path} has several entries {sorted(map(str, data))}; choose one with --env")
        env_id = next(iter(data))
    if env_id not in data:
        raise ConfigError(f"config file {path} has no entry {env_id!r}; entries: {sorted(map(str, data))}")
    entry = data[env_id]
    if entry is None:
        entry = {}
    if not isinstance(entry, dict):
        raise ConfigError(
            f"config file {path}: entry {env_id!r} must be a mapping of hyperparameters, got a {type(entry).__name__}"
        )
    entry = dict(entry)
    if not all(isinstance(k, str) for k in entry):
        raise ConfigError(f"config file {path}: entry {env_id!r} has non-string keys {sorted(map(str, entry))}")
    kw = {k: entry.pop(k) for k in list(entry) if k in _ZOO_KEYS}
    for k in ("env_kwargs", "eval_env_kwargs"):
        if kw.get(k) is None:
            kw.pop(k, None)
    if "normalize" in kw and kw["normalize"] is False:
        kw["normalize"] = None
    return TrainConfig(env_id=str(env_id), ppo=entry, **kw)


def check_envs(cfg: TrainConfig) -> None:
    """Build the training and evaluation envs once, so a bad ``env_kwargs`` entry (unknown scenario, negative
    horizon, an ``action_period`` that is not a whole number of control steps or does not divide the horizon)
    is a one-line :class:`ConfigError` now rather than a traceback, or a silently shortened last decision, later."""
    import gymnasium as gym

    import usv_gym  # noqa: F401  (registers the env ids)

    for key, kw in (
        ("env_kwargs", thaw(cfg.env_kwargs)),
        ("eval_env_kwargs", thaw({**cfg.env_kwargs, **cfg.eval_env_kwargs})),
    ):
        try:
            env = gym.make(cfg.env_id, **kw)
        except gym.error.Error as exc:
            raise ConfigError(f"env id {cfg.env_id!r}: {exc}") from None
        except (ValueError, TypeError, KeyError, OverflowError) as exc:
            raise ConfigError(f"{key}: {exc}") from None
        try:
            core = getattr(env.unwrapped, "core", None)
            if core is not None and hasattr(core, "substeps"):
                period = float(kw.get("action_period", core.action_period))
                if not math.isclose(core.substeps * core.dt, period, rel_tol=1e-9, abs_tol=1e-12):
                    raise ConfigError(
                        f"{key}.action_period must be a whole number of control steps (dt = {core.dt:g} s), "
                        f"got {period!r}"
                    )
                if core.sim.n_steps % core.substeps:
                    raise ConfigError(
                        f"{key}.action_period must divide the horizon ({core.sim.n_steps} control steps of "
                        f"{core.dt:g} s), got {period!r} s = {core.substeps} steps"
                    )
        finally:
            env.close()


def check_tensorboard(tensorboard) -> None:
    """--tensorboard needs the ``tensorboard`` package (SB3 imports it only when logging starts, after the run
    directory was written): refuse now, in one line."""
    import importlib.util

    if tensorboard is not None and importlib.util.find_spec("tensorboard") is None:
        raise ConfigError(
            f"--tensorboard {tensorboard}: the tensorboard package is not installed (pip install tensorboard)"
        )


def check_run_name(name: str) -> str:
    """A run name must be one safe path component (letters, digits, '.', '_', '-', '+', '='; not starting with
    '.' or '-'), so ``--out/<name>`` stays inside ``--out``."""
    import re

    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._+=-]{0,199}", name):
        raise ConfigError(
            f"--name must be a single directory name (letters, digits, '.', '_', '-', '+', '='; no '/', not "
            f"starting with '.' or '-'), got {name!r}"
        )
    return name


# what train.py writes into a run directory (--overwrite deletes these and nothing else)
RUN_FILES = (
    "model.zip",
    "best_model.zip",
    "vecnormalize.pkl",
    "best_vecnormalize.pkl",
    "config.yml",
    "evaluations.npz",
    "monitor.csv",
    "training_curve.png",
    "run.json",
)


def prepare_run_dir(run_dir: str | os.PathLike, resume: bool = False, overwrite: bool = False) -> Path:
    """Create (or check) a run directory before training and remove temporary files a killed run left behind.

    A new run refuses a directory that already holds files (a second run would mix its checkpoints, evaluations
    and monitor with the first one's) unless ``overwrite``, which deletes train.py's files there first (and
    refuses if the directory holds anything else). Raises :class:`ConfigError` if the location is not writable.
    """
    import shutil

    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise ConfigError(f"run directory {run_dir} exists and is not a directory")
    if not resume and run_dir.is_dir() and any(run_dir.iterdir()):
        if not overwrite:
            raise ConfigError(
                f"run directory {run_dir} already exists; continue it with --resume {run_dir}, choose a new --name, "
                "or pass --overwrite to delete it and start again"
            )
        ours = set(RUN_FILES) | {"checkpoints"}
        foreign = sorted(p.name for p in run_dir.iterdir() if p.name not in ours and not _is_temp(p))
        if foreign:
            raise ConfigError(
                f"--overwrite: {run_dir} holds files train.py did not write ({', '.join(foreign[:5])}); "
                "not deleting it, choose a new --name"
            )
        try:
            for p in run_dir.iterdir():
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        except OSError as exc:
            raise ConfigError(f"--overwrite: cannot clear {run_dir}: {exc.strerror or exc}") from None
    try:
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        atomic_write_text(run_dir / "checkpoints" / ".write-test", "")
        (run_dir / "checkpoints" / ".write-test").unlink()
        for d in (run_dir, run_dir / "checkpoints"):
            remove_stale_temp_files(d)
    except OSError as exc:
        raise ConfigError(f"run directory {run_dir} is not writable: {exc.strerror or exc}") from None
    return run_dir


def _is_temp(p: Path) -> bool:
    from usv_gym.io import is_temp_file

    return is_temp_file(p)


def rollout_notice(cfg: TrainConfig, total: int, start: int = 0, n_envs: int | None = None) -> str | None:
    """PPO collects whole rollouts (n_steps × n_envs steps): the message saying where a run asked to stop at
    ``total`` will really stop, or None if that is ``total``."""
    rollout = cfg.ppo.get("n_steps", 2048) * int(n_envs or cfg.n_envs)
    remaining = total - start
    if remaining <= 0 or remaining % rollout == 0:
        return None
    end = start + math.ceil(remaining / rollout) * rollout
    return (
        f"total timesteps {total} is not a whole number of rollouts (n_steps × n_envs = {rollout}"
        + (f", from step {start}" if start else "")
        + f"); PPO learns in whole rollouts, so the run stops at {end} timesteps"
    )


# ------------------------------------------------------------------------------------------- callbacks


def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    class AtomicCheckpoint(BaseCallback):
        """Every ``save_freq`` vector steps: model + VecNormalize statistics, then ``latest.json`` (written last)."""

        def __init__(self, run_dir: Path, save_freq: int, keep: int = 3):
            super().__init__()
            self.dir = run_dir / "checkpoints"
            self.save_freq = max(1, int(save_freq))
            self.keep = keep

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                self.save()
            return True

        def save(self) -> Path:
            n = self.model.num_timesteps
            model_path = self.dir / f"model_{n}_steps.zip"
            atomic_save(model_path, self.model.save)
            venv = self.model.get_vec_normalize_env()
            stats_path = None
            if venv is not None:
                stats_path = self.dir / f"vecnormalize_{n}_steps.pkl"
                atomic_save(stats_path, venv.save)
            rng_path = None
            states = env_rng_states(self.training_env)
            if states is not None:
                rng_path = self.dir / f"env_rngs_{n}_steps.json"
                atomic_write_json(rng_path, states, allow_nan=False)
            atomic_write_json(
                self.dir / "latest.json",
                {
                    "timesteps": n,
                    "model": model_path.name,
                    "vecnormalize": stats_path.name if stats_path else None,
                    "env_rngs": rng_path.name if rng_path else None,
                },
            )
            # keep the newest ``keep`` checkpoints (by step; never the one latest.json names)
            old = sorted(_checkpoint_steps(self.dir))[: -self.keep]
            for k in old:
                if k == n:
                    continue
                (self.dir / f"model_{k}_steps.zip").unlink(missing_ok=True)
                (self.dir / f"vecnormalize_{k}_steps.pkl").unlink(missing_ok=True)
                (self.dir / f"env_rngs_{k}_steps.json").unlink(missing_ok=True)
            return model_path

    class EpisodeLog(BaseCallback):
        """``monitor.csv`` (SB3 Monitor format plus the run's true step): one row per finished training episode,
        ``r`` (return), ``l`` (length), ``t`` (wall seconds since the run began, over all sessions) and
        ``total_timesteps`` (PPO's step count when it ended). Appended, so a resumed run keeps its history."""

        def __init__(self, run_dir: Path, resume_from: int | None, wall_before: float):
            super().__init__()
            self.path = run_dir / "monitor.csv"
            self.wall_before = wall_before
            self.t0 = time.time()
            self._f = None
            self.resume_from = resume_from

        def _on_training_start(self) -> None:
            _prepare_monitor(self.path, self.resume_from)
            self._f = open(self.path, "a", encoding="utf-8")

        def _on_step(self) -> bool:
            rows = []
            for info in self.locals.get("infos", ()):
                ep = info.get("episode")
                if ep is not None:
                    t = self.wall_before + time.time() - self.t0
                    rows.append(f"{float(ep['r']):.6g},{int(ep['l'])},{t:.6g},{int(self.model.num_timesteps)}\n")
            if rows:
                self._f.write("".join(rows))
                self._f.flush()
            return True

        def close(self) -> None:
            if self._f is not None:
                self._f.close()
                self._f = None

        def _on_training_end(self) -> None:
            self.close()

    class AtomicEval(BaseCallback):
        """Deterministic evaluation every ``eval_freq`` vector steps; best model and history saved atomically."""

        def __init__(self, eval_env, run_dir: Path, eval_freq: int, n_eval_episodes: int, resume_from=None):
            super().__init__()
            self.eval_env = eval_env
            self.run_dir = run_dir
            self.eval_freq = max(1, int(eval_freq))
            self.n_eval_episodes = n_eval_episodes
            self.timesteps: list[int] = []
            self.results: list[list[float]] = []
            self.lengths: list[list[int]] = []
            self.best = -np.inf
            path = run_dir / "evaluations.npz"
            if resume_from is not None and path.exists():  # resuming: keep the history up to the checkpoint
                try:
                    with np.load(path) as d:
                        keep = d["timesteps"] <= resume_from
                        self.timesteps = d["timesteps"][keep].tolist()
                        self.results = d["results"][keep].tolist()
                        self.lengths = d["ep_lengths"][keep].tolist()
                except (OSError, ValueError, KeyError, IndexError, EOFError):
                    self.timesteps, self.results, self.lengths = [], [], []
                if self.results:
                    self.best = float(np.max(np.mean(np.array(self.results), axis=1)))

        def _on_step(self) -> bool:
            if self.n_calls % self.eval_freq == 0:
                self.evaluate()
            return True

        def evaluate(self) -> float:
            if self.model.get_vec_normalize_env() is not None:
                sync_envs_normalization(self.training_env, self.eval_env)
            self.eval_env.seed(self._eval_seed)
            rewards, lengths = evaluate_policy(
                self.model,
                self.eval_env,
                n_eval_episodes=self.n_eval_episodes,
                deterministic=True,
                return_episode_rewards=True,
                warn=False,
            )
            self.timesteps.append(int(self.model.num_timesteps))
            self.results.append([float(r) for r in rewards])
            self.lengths.append([int(n) for n in lengths])
            with atomic_write(self.run_dir / "evaluations.npz", "wb") as f:
                np.savez(
                    f,
                    timesteps=np.array(self.timesteps),
                    results=np.array(self.results),
                    ep_lengths=np.array(self.lengths),
                )
            mean = float(np.mean(rewards))
            self.logger.record("eval/mean_reward", mean)
            if mean > self.best:
                self.best = mean
                atomic_save(self.run_dir / "best_model.zip", self.model.save)
                venv = self.model.get_vec_normalize_env()
                if venv is not None:
                    atomic_save(self.run_dir / "best_vecnormalize.pkl", venv.save)
            return mean

        _eval_seed = 0

    return AtomicCheckpoint, AtomicEval, EpisodeLog


# ------------------------------------------------------------------------------------------- training


def latest_checkpoint(run_dir: str | os.PathLike) -> dict | None:
    """The last complete checkpoint of a run (``checkpoints/latest.json``), or None if there is none or the
    record is corrupt."""
    d = Path(run_dir) / "checkpoints"
    try:
        info = json.loads((d / "latest.json").read_text())
        n, model, stats = int(info["timesteps"]), info["model"], info.get("vecnormalize")
        if not isinstance(model, str) or not (stats is None or isinstance(stats, str)):
            return None
        if Path(model).name != model or (stats is not None and Path(stats).name != stats):
            return None  # a checkpoint record names files inside checkpoints/ only
    except (OSError, ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return None
    if not (d / model).is_file():
        return None
    rngs = info.get("env_rngs")
    rngs = d / rngs if isinstance(rngs, str) and Path(rngs).name == rngs and (d / rngs).is_file() else None
    return {**info, "timesteps": n, "model": d / model, "vecnormalize": d / stats if stats else None, "env_rngs": rngs}


def check_resume(run_dir: str | os.PathLike) -> dict:
    """--resume: the run's last checkpoint (model and normalisation statistics) must load; returns it or
    raises :class:`ConfigError` with a one-line reason."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"--resume: {run_dir} is not a run directory")
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        raise ConfigError(
            f"--resume: no complete checkpoint in {run_dir / 'checkpoints'} (latest.json missing or corrupt)"
        )
    try:
        load_policy(ckpt["model"], ckpt.get("vecnormalize"))
    except ConfigError as exc:
        raise ConfigError(f"--resume: checkpoint in {run_dir / 'checkpoints'} cannot be loaded: {exc}") from None
    return ckpt


def _checkpoint_steps(directory: Path) -> list[int]:
    steps = []
    for p in directory.glob("model_*_steps.zip"):
        try:
            steps.append(int(p.stem.split("_")[1]))
        except (IndexError, ValueError):
            continue
    return steps


def _drop_orphan_checkpoints(run_dir: Path, upto: int) -> None:
    """Resuming from step ``upto``: checkpoints written after it (by a process killed before it updated
    latest.json) belong to a discarded branch; delete them so rotation never keeps them over new ones."""
    d = run_dir / "checkpoints"
    for k in _checkpoint_steps(d):
        if k > upto:
            (d / f"model_{k}_steps.zip").unlink(missing_ok=True)
            (d / f"vecnormalize_{k}_steps.pkl").unlink(missing_ok=True)
            (d / f"env_rngs_{k}_steps.json").unlink(missing_ok=True)


def _native_rngs(venv):
    """The list of per-env generators of the native vector env inside SB3's wrappers (VecNormalize, VecMonitor,
    :class:`usv_gym.sb3.SB3VecEnv`), or None."""
    from usv_gym.sb3 import SB3VecEnv

    for _ in range(10):
        if isinstance(venv, SB3VecEnv) or not hasattr(venv, "venv"):
            break
        venv = venv.venv
    if not isinstance(venv, SB3VecEnv):
        return venv, None
    inner = getattr(venv.venv, "unwrapped", None)
    rngs = getattr(inner, "_rngs", None)
    return (venv, rngs) if isinstance(rngs, list) else (venv, None)


def env_rng_states(venv) -> list | None:
    """The bit-generator states of the training envs' generators (JSON-able), or None if unavailable."""
    _, rngs = _native_rngs(venv)
    if rngs is None or any(g is None for g in rngs):
        return None
    return [g.bit_generator.state for g in rngs]


def restore_env_rngs(venv, states) -> bool:
    """Continue the training envs' generators from ``states`` (:func:`env_rng_states`) instead of reseeding them
    with seed + i, so a resumed run does not replay the episodes it began with. False if they do not fit."""
    sb3env, rngs = _native_rngs(venv)
    if rngs is None or not isinstance(states, list) or len(states) != len(rngs):
        return False
    try:
        gens = []
        for st in states:
            bg = getattr(np.random, st["bit_generator"])()
            bg.state = st
            gens.append(np.random.Generator(bg))
    except (AttributeError, KeyError, TypeError, ValueError):
        return False
    rngs[:] = gens
    sb3env._seeds = [None] * len(rngs)  # SB3VecEnv.reset: no seeds → the generators continue
    return True


MONITOR_COLUMNS = ("r", "l", "t", "total_timesteps")


def _prepare_monitor(path: Path, resume_from: int | None) -> None:
    """A fresh run starts ``monitor.csv`` with its header; a resumed one keeps the rows logged up to the
    checkpoint it resumes from (rows after it came from work the kill discarded) and appends."""
    header = "#" + json.dumps({"t_start": time.time(), "format": "usv-gym monitor 1"}) + "\n"
    header += ",".join(MONITOR_COLUMNS) + "\n"
    keep: list[str] = []
    if resume_from is not None and path.exists():
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
        if len(lines) >= 2 and lines[0].startswith("#"):
            header = lines[0] + "\n" + ",".join(MONITOR_COLUMNS) + "\n"
            old_cols = lines[1].split(",")
            for ln in lines[2:]:
                f = ln.split(",")
                if len(f) != len(old_cols):
                    continue  # a torn last line
                row = dict(zip(old_cols, f, strict=True))
                try:
                    step = int(row["total_timesteps"]) if row.get("total_timesteps") else None
                    float(row["r"]), int(row["l"])
                except (KeyError, ValueError):
                    continue
                if step is not None and step > resume_from:
                    continue
                keep.append(",".join([row["r"], row["l"], row.get("t", ""), "" if step is None else str(step)]))
    atomic_write_text(path, header + "".join(ln + "\n" for ln in keep))


def read_monitor(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """``monitor.csv`` as arrays ``r``, ``l`` and ``total_timesteps`` (NaN where unknown: SB3-format files)."""
    r, lengths, steps = [], [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        lines = f.read().splitlines()
    cols = lines[1].split(",") if len(lines) > 1 else []
    for ln in lines[2:]:
        fields = ln.split(",")
        if len(fields) != len(cols):
            continue  # a torn line
        row = dict(zip(cols, fields, strict=True))
        try:
            vals = (float(row["r"]), int(float(row["l"])), float(row.get("total_timesteps") or "nan"))
        except (KeyError, ValueError):
            continue
        r.append(vals[0])
        lengths.append(vals[1])
        steps.append(vals[2])
    return {"r": np.array(r, dtype=float), "l": np.array(lengths, dtype=int), "total_timesteps": np.array(steps)}


def monitor_points(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(step, return) of each training episode, as training_curve.png plots them: the step is PPO's step count
    when the episode ended (it continues across --resume); SB3-format rows without it fall back to the
    cumulative episode length."""
    d = read_monitor(path)
    return np.where(np.isfinite(d["total_timesteps"]), d["total_timesteps"], np.cumsum(d["l"])), d["r"]


def _make_envs(cfg: TrainConfig, n_envs: int, seed: int, n_eval_envs: int):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from usv_gym.sb3 import make_sb3_vec_env

    train_env = VecMonitor(make_sb3_vec_env(cfg.env_id, n_envs=n_envs, seed=seed, **thaw(cfg.env_kwargs)))
    eval_kwargs = thaw({**cfg.env_kwargs, **cfg.eval_env_kwargs})
    v0 = seedlib.VALIDATION.start
    eval_env = VecMonitor(make_sb3_vec_env(cfg.env_id, n_envs=n_eval_envs, seed=v0, **eval_kwargs))
    if cfg.normalize is not None:
        gamma = cfg.ppo.get("gamma", 0.99)
        norm = {"gamma": gamma, **thaw(cfg.normalize)}
        train_env = VecNormalize(train_env, **norm)
        eval_env = VecNormalize(
            eval_env, training=False, norm_reward=False, **{k: v for k, v in norm.items() if k not in ("norm_reward",)}
        )
    return train_env, eval_env


def train(
    cfg: TrainConfig,
    run_dir: str | os.PathLike,
    *,
    total_timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    resume: bool = False,
    overwrite: bool = False,
    tensorboard: str | None = None,
    eval_freq: int = DEFAULT_EVAL_FREQ,
    n_eval_episodes: int = DEFAULT_EVAL_EPISODES,
    checkpoint_freq: int = 20_000,
    torch_threads: int = 1,
    progress_bar: bool = True,
    command: str = "",
    verbose: int = 0,
    notify=None,
) -> dict:
    """Train (or resume) PPO on ``cfg`` and write the run directory. Returns the run's metadata.

    ``eval_freq`` and ``checkpoint_freq`` are in total environment steps (over all envs). A new run refuses a
    directory that already holds a run unless ``overwrite`` (see :func:`prepare_run_dir`). ``notify(message)``
    receives notices such as :func:`rollout_notice` (default: ``warnings.warn``).
    On KeyboardInterrupt (SIGINT) a checkpoint is written before re-raising.
    """
    import dataclasses
    import warnings

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    notify = notify or (lambda msg: warnings.warn(msg, stacklevel=3))
    torch.set_num_threads(int(torch_threads))
    run_dir = Path(run_dir)
    total = int(total_timesteps or cfg.n_timesteps)
    n_envs = int(n_envs or cfg.n_envs)
    if total < 1:
        raise ConfigError(f"total_timesteps must be >= 1, got {total}")
    check_tensorboard(tensorboard)
    ckpt = latest_checkpoint(run_dir) if resume else None
    if resume and ckpt is None:
        raise ConfigError(f"--resume: no checkpoint found in {run_dir / 'checkpoints'}")
    prepare_run_dir(run_dir, resume=resume, overwrite=overwrite)
    if ckpt is not None:
        _drop_orphan_checkpoints(run_dir, ckpt["timesteps"])
    meta_path = run_dir / "run.json"
    meta = {}
    if resume and meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
        except (ValueError, UnicodeDecodeError):
            meta = {}
        meta = meta if isinstance(meta, dict) else {}
    cfg = dataclasses.replace(cfg, n_envs=n_envs, n_timesteps=total)
    if resume and "seed" in meta:
        seed = int(meta["seed"])  # the run keeps its own seed (evaluation episodes stay the same)
    notice = rollout_notice(cfg, total, ckpt["timesteps"] if ckpt else 0)
    if notice:
        notify(notice)
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(cfg.to_zoo(), sort_keys=False))

    n_eval_envs = max(1, int(n_eval_episodes))  # one row per validation episode: a fresh generator each
    try:
        train_env, eval_env = _make_envs(cfg, n_envs, seed, n_eval_envs)
        obs_shape, act_shape = train_env.observation_space.shape, train_env.action_space.shape
        check_policy_size(_canonical_policy_kwargs(cfg.policy_kwargs), int(np.prod(obs_shape)), int(np.prod(act_shape)))
        if ckpt is not None:
            if ckpt.get("vecnormalize") is not None and isinstance(train_env, VecNormalize):
                stats = VecNormalize.load(str(ckpt["vecnormalize"]), train_env.venv)
                stats.training = True
                train_env = stats
            model = PPO.load(str(ckpt["model"]), env=train_env, device="cpu", tensorboard_log=tensorboard)
            restored = False
            if ckpt.get("env_rngs"):
                try:
                    restored = restore_env_rngs(train_env, json.loads(Path(ckpt["env_rngs"]).read_text()))
                except (OSError, ValueError):
                    restored = False
            if not restored:  # an older checkpoint: a seed offset by the steps done, never seed + i again
                train_env.seed(seed + int(ckpt["timesteps"]))
        else:
            model = PPO(
                cfg.policy,
                train_env,
                seed=seed,
                device="cpu",
                tensorboard_log=tensorboard,
                verbose=verbose,
                policy_kwargs=parse_policy_kwargs(cfg.policy_kwargs),
                **thaw(cfg.ppo),
            )
    except MemoryError:
        raise ConfigError(
            f"not enough memory to build the envs and PPO (n_envs {n_envs}, n_steps {cfg.ppo.get('n_steps', 2048)}, "
            f"policy_kwargs {cfg.policy_kwargs}); lower them"
        ) from None
    Checkpoint, Eval, EpisodeLog = _callbacks()
    checkpoint = Checkpoint(run_dir, max(1, checkpoint_freq // n_envs))
    resume_from = ckpt["timesteps"] if ckpt else None
    evaluator = Eval(eval_env, run_dir, max(1, eval_freq // n_envs), n_eval_episodes, resume_from)
    evaluator._eval_seed = seedlib.VALIDATION.start
    remaining = total - model.num_timesteps
    t0 = time.time()
    wall_before = float(meta.get("wall_time_s", 0.0) or 0.0)
    episodes = EpisodeLog(run_dir, resume_from, wall_before)
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=[episodes, checkpoint, evaluator],
                progress_bar=progress_bar,
                reset_num_timesteps=ckpt is None,
                tb_log_name=run_dir.name,
            )
    except KeyboardInterrupt:
        episodes.close()
        checkpoint.save()
        _write_meta(
            meta_path, meta, model, cfg, seed, command, wall_before + time.time() - t0, evaluator, interrupted=True
        )
        raise
    finally:
        episodes.close()
    if not evaluator.timesteps or evaluator.timesteps[-1] != model.num_timesteps:
        evaluator.evaluate()
    checkpoint.save()
    atomic_save(run_dir / "model.zip", model.save)
    if isinstance(model.get_vec_normalize_env(), VecNormalize):
        atomic_save(run_dir / "vecnormalize.pkl", model.get_vec_normalize_env().save)
    meta = _write_meta(meta_path, meta, model, cfg, seed, command, wall_before + time.time() - t0, evaluator)
    plot_training_curve(run_dir)
    train_env.close()
    eval_env.close()
    return meta


def _write_meta(path, meta, model, cfg, seed, command, wall, evaluator, interrupted=False) -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    results = np.array(evaluator.results) if evaluator.results else np.zeros((0, 1))

    def finite_or_none(x):
        return float(x) if x is not None and math.isfinite(x) else None

    meta = {
        **meta,
        "env_id": cfg.env_id,
        # what the policy was trained on: agents.ship and RL-SMC compare these with config.yml / metadata.json
        **policy_record(cfg.env_kwargs),
        "command": command,
        "seed": seed,
        "timesteps": int(model.num_timesteps),
        "target_timesteps": cfg.n_timesteps,
        "n_envs": cfg.n_envs,
        "wall_time_s": round(wall, 1),
        "interrupted": interrupted,
        "eval_mean_reward_last": finite_or_none(results[-1].mean()) if len(results) else None,
        "eval_mean_reward_best": finite_or_none(results.mean(axis=1).max()) if len(results) else None,
        # the in-training evaluation's episodes: validation seeds (usv_gym.seeds), never held-out ones
        "eval_seeds": [seedlib.VALIDATION.start, seedlib.VALIDATION.start + evaluator.n_eval_episodes - 1],
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "gymnasium": gymnasium.__version__,
            "numpy": np.__version__,
        },
        "cpu_count": os.cpu_count(),
    }
    atomic_write_json(path, meta, allow_nan=False)
    return meta


def policy_record(env_kwargs) -> dict:
    """What a trained gain-tuning policy depends on beyond its network: the env keywords it was trained with,
    its base controller and the gain names it outputs multipliers for (resolved: ``None`` means all of the
    base controller's set). Stored in run.json at train time and copied into metadata.json by agents.ship."""
    from .gain_tuning import _gain_sets, _resolve_base_gains

    env = thaw(env_kwargs)
    base = env.get("base_controller", "aismc-ndo")
    names = env.get("gain_names")
    try:  # the residual's base gains as values (a base_gains file may be re-tuned after training)
        base_gains = _resolve_base_gains(env.get("base_gains"), base) or None
    except ValueError as exc:
        raise ConfigError(f"env_kwargs.base_gains: {exc}") from None
    return {
        "env_kwargs": env,
        "base_controller": base,
        "gain_names": list(names) if names is not None else list(_gain_sets()[base]),
        "base_gains": base_gains,
    }


def plot_training_curve(run_dir: str | os.PathLike) -> Path:
    """``training_curve.png``: episode returns during training (monitor) and deterministic evaluations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    mon = run_dir / "monitor.csv"
    if mon.exists():
        steps, returns = monitor_points(mon)
        if len(steps):
            ax.plot(steps, returns, ".", ms=2, alpha=0.3, color="tab:blue", label="training episodes")
            if len(steps) >= 20:
                w = max(5, len(steps) // 50)
                smooth = np.convolve(returns, np.ones(w) / w, mode="valid")
                ax.plot(steps[w - 1 :], smooth, color="tab:blue", lw=1.5, label=f"training (mean of {w})")
    ev = run_dir / "evaluations.npz"
    if ev.exists():
        d = np.load(ev)
        if len(d["timesteps"]):
            m, s = d["results"].mean(axis=1), d["results"].std(axis=1)
            n_val = d["results"].shape[1]
            ax.errorbar(
                d["timesteps"],
                m,
                yerr=s,
                color="tab:red",
                marker="o",
                ms=3,
                capsize=2,
                label=f"validation (deterministic; {n_val} episodes, seeds {seedlib.VALIDATION.start}+)",
            )
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(f"PPO training: {run_dir.name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = run_dir / "training_curve.png"
    atomic_save(out, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out


def load_policy(model_path: str | os.PathLike, vecnormalize_path: str | os.PathLike | None = None):
    """Load a saved PPO model (and its observation normalisation) for inference.

    Returns ``(model, normalize)`` where ``normalize(obs)`` applies the saved statistics (identity if none).
    Raises :class:`ConfigError` with a one-line reason for a missing, truncated or corrupt file, a statistics
    file that is not SB3's ``VecNormalize``, or statistics whose size does not match the model's observation.

    Both files are pickles (SB3's format): loading one runs code it contains, so load only files you trust.
    """
    import pickle

    from gymnasium import spaces
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    model_path = Path(model_path)
    if not model_path.is_file():
        raise ConfigError(f"model file not found: {model_path}")
    try:
        model = PPO.load(str(model_path), device="cpu")
    except Exception as exc:  # a truncated or foreign file fails in zipfile, torch, pickle or SB3's checks
        raise ConfigError(f"model file {model_path} is not a loadable SB3 PPO model: {_reason(exc)}") from None
    obs_space = model.observation_space
    if not (isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1):
        raise ConfigError(f"model file {model_path}: expected a flat Box observation space, got {obs_space}")
    if vecnormalize_path is None:
        return model, lambda obs: obs
    vecnormalize_path = Path(vecnormalize_path)
    if not vecnormalize_path.is_file():
        raise ConfigError(f"normalisation statistics not found: {vecnormalize_path}")
    try:
        with open(vecnormalize_path, "rb") as f:
            vn = pickle.load(f)
    except Exception as exc:
        raise ConfigError(f"statistics file {vecnormalize_path} is corrupt: {_reason(exc)}") from None
    if not isinstance(vn, VecNormalize):
        raise ConfigError(
            f"statistics file {vecnormalize_path} is not SB3 VecNormalize statistics (it holds a {type(vn).__name__})"
        )
    return model, observation_normalizer(vn, obs_space.shape, vecnormalize_path, model_path.name)


def observation_normalizer(vn, obs_shape: tuple, vecnormalize_path, model_name: str):
    """``normalize(obs)`` from SB3 ``VecNormalize`` statistics ``vn`` (its ``norm_obs``, ``obs_rms.mean``/``var``,
    ``epsilon``, ``clip_obs``) for a model taking observations of ``obs_shape``; identity when ``norm_obs`` is off.
    Raises :class:`ConfigError` for incomplete, mis-sized or non-finite statistics. (The one normalisation of a
    deployed policy: :func:`load_policy` and :mod:`agents.rl_smc`'s numpy reader both use it.)"""
    if not getattr(vn, "norm_obs", True):
        return lambda obs: obs
    try:
        mean = np.asarray(vn.obs_rms.mean, dtype=np.float64)
        var = np.asarray(vn.obs_rms.var, dtype=np.float64)
        eps, clip = float(vn.epsilon), float(vn.clip_obs)
    except (AttributeError, TypeError, ValueError) as exc:
        raise ConfigError(f"statistics file {vecnormalize_path} is incomplete: {_reason(exc)}") from None
    if mean.shape != obs_shape or var.shape != obs_shape:
        raise ConfigError(
            f"statistics file {vecnormalize_path} is for observations of shape {mean.shape}, but model "
            f"{model_name} takes {obs_shape}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0) and eps > 0 and clip > 0):
        raise ConfigError(f"statistics file {vecnormalize_path} holds non-finite or negative statistics")

    def normalize(obs):
        return np.clip((obs - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)

    return normalize


def _reason(exc: BaseException) -> str:
    """``ExcType: first line of the message`` (one line, at most 200 characters)."""
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg[:200]}" if msg else type(exc).__name__


# ------------------------------------------------------------------------------------------- command line


def build_train_parser():
    """train.py's argument parser (every flag explained in ``--help``)."""
    import argparse

    from usv_gym.cli import OneLineArgumentParser
    from usv_gym.parallel import BACKENDS

    p = OneLineArgumentParser(
        prog="train.py",
        description="Train PPO to tune the gains of the AISMC-NDO controller (RL-SMC). Writes runs/<name>/ with "
        "model.zip, best_model.zip, vecnormalize.pkl, config.yml, evaluations.npz, training_curve.png and "
        "checkpoints/ (atomically, so an interrupted run can be resumed). Training seeds must lie in the training "
        f"range {seedlib.TRAINING.start}-{seedlib.TRAINING.stop - 1} (usv_gym.seeds); the best model is chosen on "
        "validation episodes, never on held-out ones. Bad flags, a missing or corrupt config, checkpoint or model, "
        "an existing run directory, an unsafe --name or an unwritable --out exit with status 2 and a one-line "
        "message. model.zip and vecnormalize.pkl are pickles: resume only runs you trust.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add = p.add_argument
    add(
        "--config",
        type=Path,
        default=None,
        help="RL Zoo-style YAML hyperparameter file (default: agents/configs/ppo_gain_tuning.yml; with "
        "--resume: the run's own config.yml); every value is checked (policy_kwargs is parsed, never executed)",
    )
    add("--env", default=None, help="which entry (env id) of the config file to use, if it has several")
    add(
        "--total-timesteps",
        type=int,
        default=None,
        help="total environment steps of the run (with --resume: the new total, counted from 0); PPO learns in "
        "whole rollouts of n_steps × n_envs steps, so a total that is not a multiple is rounded up (a note says so)",
    )
    add("--n-envs", type=int, default=None, help="parallel environments in the native vector env")
    add("--seed", type=int, default=0, help="seed of PPO and of the training envs (sub-env i: seed + i)")
    add("--out", type=Path, default=Path("runs"), help="directory that holds the run directories")
    add(
        "--name",
        default=None,
        help="run directory name under --out, a single directory name (letters, digits, '.', '_', '-', '+', '='; "
        "no '/'; default: <config stem>-seed<seed>; with --seeds: <config stem>)",
    )
    add(
        "--overwrite",
        action="store_true",
        help="if the run directory already holds a run, delete train.py's files there and start again (without "
        "it, an existing run directory is refused: continue it with --resume or choose a new --name)",
    )
    add(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its last checkpoint (timesteps, normalisation, evaluation history "
        "and monitor.csv kept). Checkpoints are pickles (SB3's model.zip, VecNormalize's .pkl): loading one "
        "runs any code it contains, so resume only run directories you trust",
    )
    add("--tensorboard", type=Path, default=None, metavar="DIR", help="also log to TensorBoard in DIR")
    add(
        "--eval-freq",
        type=int,
        default=DEFAULT_EVAL_FREQ,
        help="evaluate every this many environment steps (deterministic policy, validation episodes); the best "
        "evaluation is saved as best_model.zip. One evaluation of 50 episodes takes about 9 s on 2 cores: 25 of "
        "them in a 2.5M-step run",
    )
    add(
        "--eval-episodes",
        type=int,
        default=DEFAULT_EVAL_EPISODES,
        help=f"validation episodes per evaluation: seeds {seedlib.VALIDATION.start}, {seedlib.VALIDATION.start + 1}, "
        "... (the same episodes every time and for every training seed, one env row each)",
    )
    add("--checkpoint-freq", type=int, default=20_000, help="checkpoint every this many environment steps")
    add("--torch-threads", type=int, default=1, help="torch CPU threads (1 is fastest for small MLPs)")
    add("--no-progress", action="store_true", help="disable the progress bar")
    add("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    add(
        "--seeds",
        default=None,
        help="train several seeds as separate tasks ('0,1,2' or '0-4'); each writes its own "
        "<out>/<name or config stem>/seed<k>/ (replaces --seed; not with --resume)",
    )
    add(
        "--backend",
        choices=BACKENDS,
        default="serial",
        help="where the --seeds tasks run: this process, local worker processes, or a Dask cluster "
        "(pip install 'usv-gym[distributed]'); a failed task is retried",
    )
    add("--workers", type=int, default=None, help="worker processes (processes backend or LocalCluster)")
    add(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="with --backend dask: an existing scheduler 'tcp://host:8786' or a scheduler file (*.json); "
        "default: a LocalCluster",
    )
    return p


def parse_seed_list(text: str) -> list[int]:
    """'0,1,2' or '0-4' (or a mix) → distinct non-negative integers, in order."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                seeds.extend(range(int(a), int(b) + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ConfigError(f"--seeds must be integers like '0,1,2' or '0-4', got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds must list non-negative integers, got {text!r}")
    return list(dict.fromkeys(seeds))


def default_run_name(config, suffix: str = "") -> str:
    """<config stem><suffix>, checked like --name (a config '.x.yml' would otherwise make a hidden directory)."""
    name = f"{Path(config).stem if config else DEFAULT_CONFIG.stem}{suffix}"
    try:
        return check_run_name(name)
    except ConfigError:
        raise ConfigError(
            f"the default run name {name!r} (from the --config file name) is not a safe directory name; pass --name"
        ) from None


def train_task(task: dict) -> dict:
    """One seed of a ``--seeds`` run (the unit of work of every backend); returns the run's metadata."""
    cfg = load_config(task["config"], task["env"])
    return train(cfg, Path(task["run_dir"]), **task["train_kwargs"])


def _train_kwargs(args, command: str) -> dict:
    return dict(
        total_timesteps=args.total_timesteps,
        n_envs=args.n_envs,
        tensorboard=str(args.tensorboard) if args.tensorboard else None,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        torch_threads=args.torch_threads,
        command=command,
        verbose=args.verbose,
    )


def train_seeds(args, config, command: str) -> list[dict]:
    """``--seeds``: one training per seed on the chosen backend, each in ``<out>/<name>/seed<k>/``, collected as
    they finish. Every run directory is refused (or, with --overwrite, cleared) before any task starts."""
    from usv_gym.parallel import BackendError, run_tasks

    if args.resume is not None:
        raise ConfigError("--seeds cannot be combined with --resume; resume each run directory on its own")
    seeds = parse_seed_list(args.seeds) if args.seeds is not None else [args.seed]
    group = args.out / (check_run_name(args.name) if args.name else default_run_name(config))
    run_dirs = [group / f"seed{k}" for k in seeds]
    for d in run_dirs:
        prepare_run_dir(d, overwrite=args.overwrite)
    kw = {**_train_kwargs(args, command), "resume": False, "overwrite": True, "progress_bar": False}
    tasks = [
        {
            "config": str(config) if config else None,
            "env": args.env,
            "run_dir": str(d),
            "train_kwargs": {**kw, "seed": k},
        }
        for k, d in zip(seeds, run_dirs, strict=True)
    ]

    def arrived(i, meta):
        print(
            f"seed {seeds[i]}: {tasks[i]['run_dir']}: {meta['timesteps']} timesteps in {meta['wall_time_s']} s, "
            f"best validation return {meta['eval_mean_reward_best']}",
            flush=True,
        )

    try:
        metas = run_tasks(train_task, tasks, args.backend, args.workers, args.scheduler, on_result=arrived)
    except BackendError as exc:
        raise ConfigError(str(exc)) from None
    plot_seed_curves(group)
    return metas


def plot_seed_curves(group: str | os.PathLike) -> Path:
    """``<group>/training_curves.png``: the validation curve (mean deterministic return over the validation
    episodes) of every ``seed<k>/`` run of a ``--seeds`` directory, on one axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    group = Path(group)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    n_val = None
    for d in sorted(group.glob("seed*"), key=lambda p: (len(p.name), p.name)):
        ev = d / "evaluations.npz"
        if ev.is_file():
            with np.load(ev) as e:
                if len(e["timesteps"]):
                    ax.plot(e["timesteps"], e["results"].mean(axis=1), marker="o", ms=2, lw=1, label=d.name)
                    n_val = e["results"].shape[1]
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean validation return")
    ax.set_title(
        f"PPO training, all seeds: {group.name} (validation: {n_val} episodes, seeds {seedlib.VALIDATION.start}+)"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = group / "training_curves.png"
    atomic_save(out, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out


def train_main(argv: list[str] | None = None) -> int:
    """train.py: parse, check everything that can be checked before a run starts, train (one seed or several)."""
    import shlex
    import sys

    from usv_gym.cli import one_line

    args = build_train_parser().parse_args(argv)
    run_dir = None
    try:
        for name in ("total_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq", "torch_threads"):
            v = getattr(args, name)
            if v is not None and v < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
        if args.workers is not None and args.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {args.workers}")
        if args.eval_episodes > MAX_ENVS:
            raise ConfigError(f"--eval-episodes must be <= {MAX_ENVS} (one env row each), got {args.eval_episodes}")
        if args.name is not None:
            check_run_name(args.name)
        check_tensorboard(args.tensorboard)
        several = args.seeds is not None or args.backend != "serial"
        if args.resume is not None:
            if args.overwrite:
                raise ConfigError("--overwrite cannot be combined with --resume")
            run_dir = args.resume
            if not run_dir.is_dir():
                raise ConfigError(f"--resume: {run_dir} is not a run directory")
            config = args.config or run_dir / "config.yml"
            if not config.exists():  # e.g. an empty directory: say what is missing for a resume
                check_resume(run_dir)
        else:
            config = args.config
            if not several:
                run_dir = args.out / (args.name or default_run_name(config, f"-seed{args.seed}"))
        cfg = load_config(config, args.env)
        check_envs(cfg)
        if args.resume is not None:
            check_resume(run_dir)
        else:
            run_seeds = parse_seed_list(args.seeds) if args.seeds is not None else [args.seed]
            try:
                seedlib.check_training_seeds(run_seeds, int(args.n_envs or cfg.n_envs))
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
        command = "python train.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
        if several:
            train_seeds(args, config, command.strip())
            return 0
        meta = train(
            cfg,
            run_dir,
            **_train_kwargs(args, command.strip()),
            seed=args.seed,
            resume=args.resume is not None,
            overwrite=args.overwrite,
            progress_bar=not args.no_progress,
            notify=lambda msg: print(f"train.py: note: {one_line(msg)}", file=sys.stderr, flush=True),
        )
    except ConfigError as exc:
        print(f"train.py: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up or --out became read-only mid-run
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"train.py: error: cannot write {where}{one_line(exc.strerror or exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"train.py: interrupted; checkpoint written, resume with: python train.py --resume {run_dir}",
            file=sys.stderr,
        )
        return 130
    print(
        f"run written to {run_dir}: {meta['timesteps']} timesteps in {meta['wall_time_s']} s, "
        f"best validation return {meta['eval_mean_reward_best']}"
    )
    return 0
