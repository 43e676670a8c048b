"""Controller names of one evaluation, resolved without touching the global :data:`controllers.CONTROLLERS`.

    registry = ControllerRegistry(model="runs/ppo_1")        # rl-smc from that policy, tuned gains if shipped
    run = run_scenario(scenario, ["aismc-ndo", "rl-smc"], seeds, make=registry)

A :class:`ControllerRegistry` knows the library's controllers (read from :data:`controllers.CONTROLLERS`
when a controller is built, so a factory registered there is found), plus two that come from files:

* ``"rl-smc"``: :class:`agents.rl_smc.RLSMC` (numpy inference, :data:`INFERENCE`) from a policy directory
  (model.zip + metadata.json, or a ``train.py`` run directory) or a model .zip with its metadata beside it; by
  default the policy shipped in ``agents/pretrained/``. Without a policy (or without the RL extra) the name is
  simply not offered.
* ``"aismc-ndo-tuned"``: the base controller with the fixed gains of a tuned-gains JSON file
  (``agents/pretrained/tuned_gains.json`` by default, written by :mod:`agents.tune_fixed`). A corrupt file
  is an error only when the name is used (:meth:`ControllerRegistry.check`, or building it).

The registry holds paths only, so it pickles: campaign workers get it with their task and build the same
controllers. :meth:`ControllerRegistry.policy_files` lists the files behind each name and
:meth:`ControllerRegistry.settings` how it is run, both part of a campaign's resume fingerprint
(:func:`usv_gym.evaluation.chunks.fingerprint`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import controllers
from usv_gym.cli import UsageError, one_line
from usv_gym.vessels import get_vessel

__all__ = ["ControllerRegistry", "PRETRAINED", "RL_SMC", "TUNED"]


def _pretrained_dir() -> Path:
    import agents  # the package only (its __init__ imports nothing heavy)

    return Path(agents.__file__).resolve().parent / "pretrained"


PRETRAINED = _pretrained_dir()  # the shipped policy and tuned gains
RL_SMC, TUNED = "rl-smc", "aismc-ndo-tuned"
# how an evaluation evaluates the RL-SMC policy: numpy from the SB3 zip's weights (no torch import, ≈ 5 s of every
# run; actions within ≈ 5e-7 of SB3's predict, metrics.csv unchanged), SB3 itself for a policy numpy does not read
INFERENCE = "numpy"


class ControllerRegistry:
    """Resolves controller names for one evaluation; call it as ``registry(name, vessel, **gains)``.

    ``model``: an RL-SMC policy (directory or .zip); given explicitly it must load, else :class:`UsageError`
    (a missing RL extra too). ``None``: the policy in ``pretrained`` if there is one. ``tuned_gains``: the
    tuned-gains file (default ``pretrained/tuned_gains.json``). ``pretrained``: the shipped-files directory."""

    def __init__(
        self,
        model: str | Path | None = None,
        tuned_gains: str | Path | None = None,
        pretrained: str | Path | None = None,
    ):
        self.pretrained = Path(PRETRAINED if pretrained is None else pretrained)
        self.model = None if model is None else Path(model)
        self.tuned_path = self.pretrained / "tuned_gains.json" if tuned_gains is None else Path(tuned_gains)
        self._rl: tuple[Path, Path | None] | None = self._find_policy()
        self._tuned, self._tuned_error = self._read_tuned()

    # ------------------------------------------------------------------------------------ rl-smc
    def _find_policy(self) -> tuple[Path, Path | None] | None:
        try:
            from agents.ppo import ConfigError
            from agents.rl_smc import RLSMC, pretrained_available
        except ImportError:  # the RL extra (stable-baselines3, torch) is not installed
            if self.model is not None:
                raise UsageError("RL-SMC needs the RL extra: pip install 'usv-gym[rl]'") from None
            return None
        if self.model is None:
            return (self.pretrained, None) if pretrained_available(self.pretrained) else None
        policy_dir, zip_path = (self.model, None) if self.model.is_dir() else (self.model.parent, self.model)
        try:  # fail now, with a one-line reason, rather than in the middle of a run
            RLSMC("paper", policy_dir, zip_path, inference=INFERENCE)
        except (ConfigError, OSError) as exc:
            raise UsageError(f"RL-SMC policy {self.model}: {one_line(exc)}") from None
        return policy_dir, zip_path

    def _build_rl_smc(self, vessel, **kw):
        from agents.ppo import ConfigError
        from agents.rl_smc import RLSMC

        policy_dir, zip_path = self._rl
        try:
            return RLSMC(vessel, policy_dir, zip_path, inference=INFERENCE, **kw)
        except (ConfigError, OSError) as exc:  # e.g. a corrupt shipped policy
            raise UsageError(f"rl-smc policy in {policy_dir}: {one_line(exc)}") from None

    # ------------------------------------------------------------------------------------ tuned gains
    def _read_tuned(self):
        path = self.tuned_path
        if not path.exists():
            return None, None
        try:
            data = json.loads(path.read_text())
            gains, vessel_name = dict(data["gains"]), data.get("vessel", "djp-monohull")
            base = data.get("base_controller", "aismc-ndo")
            controllers.make(base, vessel_name, **gains)  # validates the base name, the vessel and every gain
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            return None, f"{path} is corrupt: {one_line(exc) or type(exc).__name__}"
        return (base, vessel_name, gains), None

    def _build_tuned(self, vessel, **kw):
        if self._tuned_error is not None:
            raise UsageError(self._tuned_error)
        base, vessel_name, gains = self._tuned
        if vessel.name != get_vessel(vessel_name).name:
            raise UsageError(f"{TUNED} was tuned for {vessel_name!r}, not {vessel.name!r}")
        return controllers.make(base, vessel, **{**gains, **kw})

    # ------------------------------------------------------------------------------------ public
    def names(self) -> list[str]:
        """Every name this registry can build: the library's (:func:`controllers.names`), then rl-smc (if a
        policy) and the tuned gains (if the file exists, even corrupt: using it is the error), unless the library
        already has them (the files then take precedence when building)."""
        out = controllers.names()
        for name, available in ((RL_SMC, self._rl is not None), (TUNED, self._has_tuned)):
            if available and name not in out:
                out.append(name)
        return out

    @property
    def _has_tuned(self) -> bool:
        return self._tuned is not None or self._tuned_error is not None

    @property
    def has_rl_smc(self) -> bool:
        return self._rl is not None

    def rl_smc_vessel(self) -> str | None:
        """Name of the vessel the RL-SMC policy was trained on (the scenario of its record), where it applies;
        ``None`` without a policy."""
        if self._rl is None:
            return None
        from agents.ppo import ConfigError
        from agents.rl_smc import policy_vessel

        try:
            return policy_vessel(self._rl[0])
        except (ConfigError, OSError) as exc:
            raise UsageError(f"rl-smc policy in {self._rl[0]}: {one_line(exc)}") from None

    def check(self, names: Iterable[str]) -> list[str]:
        """``names`` as a list without duplicates, if every one can be built; else :class:`UsageError` naming
        the unknown ones and the valid names, or the corrupt tuned-gains file when it is asked for."""
        names = list(dict.fromkeys(names))
        valid = self.names()
        bad = [n for n in names if n not in valid]
        if bad or not names:
            hint = "" if self.has_rl_smc else " (rl-smc appears once agents/pretrained/ holds a policy)"
            raise UsageError(f"unknown controller(s) {bad}; valid: {valid}{hint}")
        if TUNED in names and self._tuned_error is not None:
            raise UsageError(self._tuned_error)
        return names

    def make(self, name: str, vessel, **gain_overrides):
        """Build controller ``name`` for ``vessel`` (the signature of :func:`controllers.make`)."""
        vessel = get_vessel(vessel)
        if name == RL_SMC and self._rl is not None:
            return self._build_rl_smc(vessel, **gain_overrides)
        if name == TUNED and self._has_tuned:
            return self._build_tuned(vessel, **gain_overrides)
        return controllers.make(name, vessel, **gain_overrides)

    __call__ = make

    def policy_files(self, names: Iterable[str]) -> dict[str, list[Path]]:
        """The files behind each of ``names`` (empty for the library's controllers): what else a run's rows
        depend on, hashed into the resume fingerprint."""
        out: dict[str, list[Path]] = {}
        for nm in names:
            files: list[Path] = []
            if nm == RL_SMC and self._rl is not None:
                policy_dir, zip_path = self._rl
                model_file = zip_path or policy_dir / "model.zip"  # (RLSMC reads the statistics beside the model)
                files = [model_file, model_file.with_name("vecnormalize.pkl"), policy_dir / "metadata.json"]
            elif nm == TUNED and self._has_tuned:
                files = [self.tuned_path]
            out[nm] = files
        return out

    def settings(self, names: Iterable[str]) -> dict[str, dict[str, str]]:
        """How each of ``names`` is run beyond its files (RL-SMC: its inference mode, :data:`INFERENCE`): part of
        a campaign's resume fingerprint, so chunks made another way are not mixed in."""
        return {nm: ({"inference": INFERENCE} if nm == RL_SMC and self._rl is not None else {}) for nm in names}

    def __repr__(self) -> str:
        return f"ControllerRegistry(model={self.model}, tuned_gains={self.tuned_path}, pretrained={self.pretrained})"
