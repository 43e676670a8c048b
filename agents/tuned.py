"""The shipped fixed-gain baseline's file, ``agents/pretrained/tuned_gains.json``: where it is and how it is read.

A leaf module (no import of the gain env), so that :mod:`agents.gain_tuning` (``base_gains="tuned"``) and
:mod:`agents.tune_fixed` (which writes it) can both use it without an import cycle."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["TUNED_PATH", "load_tuned"]

TUNED_PATH = Path(__file__).parent / "pretrained" / "tuned_gains.json"


def load_tuned(path: str | Path = TUNED_PATH) -> dict:
    """The stored tuned gains: ``{"gains": {name: value}, ...}``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no tuned gains at {path}; run python -m agents.tune_fixed --install")
    return json.loads(path.read_text())
