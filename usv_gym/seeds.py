"""Episode seeds: which ranges train, tune, select and report — one place, disjoint, checked by the CLIs.

An *episode seed* s is the seed of the fresh generator an env row is reset with (``env.reset(seed=s)``); it
fixes the episode (path, sea state, initial condition, model mismatch, sensor noise) of randomised scenarios.

==============  ===================  ==================================================================
range           seeds                used by
==============  ===================  ==================================================================
``TRAINING``    0 – 99 999           PPO training (``train.py --seed k``: sub-env i is seeded k + i once
                                     and its generator continues, so k + n_envs ≤ 100 000)
``HELD_OUT``    100 000 – 199 999    the final tables only, each slice opened once (``evaluate.py
                                     --scenarios random --seeds 100200-100299``: the shipped RL-SMC's;
                                     100000–100199 were opened by earlier protocols); never for tuning,
                                     selection or headroom
``VALIDATION``  200 000 – 299 999    selection and diagnosis: PPO's in-training evaluation (the same
                                     first episodes every time), choosing a training seed,
                                     ``agents.headroom``, the tuned-vs-default report of the tuner
``TUNER``       300 000 – 399 999    the fixed-gain tuner's objective episodes (``agents.tune_fixed``)
==============  ===================  ==================================================================

The paper scenarios are deterministic: their seed only draws sensor noise, and no range applies.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "TRAINING",
    "HELD_OUT",
    "VALIDATION",
    "TUNER",
    "RANGES",
    "range_of",
    "check_not_held_out",
    "check_training_seeds",
    "evaluation_seed_warning",
    "validation_seeds",
    "tuner_seeds",
]

TRAINING = range(0, 100_000)
HELD_OUT = range(100_000, 200_000)
VALIDATION = range(200_000, 300_000)
TUNER = range(300_000, 400_000)
RANGES = {"training": TRAINING, "held-out": HELD_OUT, "validation": VALIDATION, "tuner": TUNER}


def range_of(seed: int) -> str | None:
    """The name of the range holding ``seed`` (a key of :data:`RANGES`), or None outside every range."""
    for name, r in RANGES.items():
        if seed in r:
            return name
    return None


def _first(r: range, n: int, what: str) -> list[int]:
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= len(r):
        raise ValueError(f"{what} must be an integer in [1, {len(r)}], got {n!r}")
    return list(r[:n])


def validation_seeds(n: int) -> list[int]:
    """The first ``n`` validation episode seeds (200000, 200001, ...): every selection uses the same ones."""
    return _first(VALIDATION, n, "the number of validation episodes")


def tuner_seeds(n: int) -> list[int]:
    """The first ``n`` tuner episode seeds (300000, 300001, ...)."""
    return _first(TUNER, n, "the number of tuner episodes")


def check_not_held_out(seeds: Iterable[int], what: str) -> None:
    """Raise ValueError if any of ``seeds`` is held-out (tuning or selecting on them would bias the final table)."""
    bad = [s for s in seeds if s in HELD_OUT]
    if bad:
        raise ValueError(
            f"{what} {bad[:3]}{'...' if len(bad) > 3 else ''} are held-out seeds "
            f"({HELD_OUT.start}-{HELD_OUT.stop - 1}), kept for the final tables; use training seeds "
            f"{TRAINING.start}-{TRAINING.stop - 1}, validation {VALIDATION.start}-{VALIDATION.stop - 1} or tuner "
            f"{TUNER.start}-{TUNER.stop - 1} (usv_gym.seeds)"
        )


def check_training_seeds(seeds: Iterable[int], n_envs: int) -> None:
    """PPO run seeds k: every sub-env seed k + i (i < n_envs) must lie in :data:`TRAINING`."""
    bad = [k for k in seeds if not (k in TRAINING and k + n_envs - 1 in TRAINING)]
    if bad:
        raise ValueError(
            f"training seed {bad[0]} is outside the training range: sub-env i is seeded seed + i, so seeds "
            f"must lie in {TRAINING.start}-{TRAINING.stop - n_envs} with n_envs {n_envs} "
            f"(held-out {HELD_OUT.start}-{HELD_OUT.stop - 1} and validation {VALIDATION.start}-"
            f"{VALIDATION.stop - 1} are never trained on; usv_gym.seeds)"
        )


def evaluation_seed_warning(seeds: Iterable[int], controllers: Iterable[str], randomised: bool) -> str | None:
    """A one-line warning when a learned or tuned controller (``rl-smc``, ``*-tuned``) is evaluated on a
    randomised scenario's seeds it was fitted or selected on (training, tuner or validation ranges), else None.
    For ``evaluate.py``: its numbers would be in-sample, not the held-out comparison."""
    if not randomised:
        return None
    fitted = [c for c in controllers if c == "rl-smc" or c.endswith("-tuned")]
    if not fitted:
        return None
    seen = sorted({range_of(s) for s in seeds} - {"held-out", None})
    if not seen:
        return None
    return (
        f"{', '.join(fitted)} evaluated on {'/'.join(seen)} seeds, which training, tuning or selection used: "
        f"the numbers are in-sample; the held-out comparison uses seeds {HELD_OUT.start}-{HELD_OUT.stop - 1} "
        "(usv_gym.seeds)"
    )
