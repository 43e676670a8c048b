"""Names and colours of the controllers in tables and figures (one place, so they agree)."""

from __future__ import annotations

__all__ = ["COLORS", "LABELS", "label"]

COLORS = {
    "pid": "tab:orange",
    "smc": "tab:green",
    "smc-sign": "tab:olive",
    "aismc-ndo": "tab:blue",
    "paper-literal": "tab:red",
    "rl-smc": "tab:purple",
    "aismc-ndo-tuned": "tab:cyan",
}
LABELS = {
    "pid": "PID",
    "smc": "SMC (sat)",
    "smc-sign": "SMC (sign)",
    "aismc-ndo": "AISMC-NDO",
    "paper-literal": "paper eqs. 18-19 as printed",
    "rl-smc": "RL-SMC",
    "aismc-ndo-tuned": "AISMC-NDO (tuned)",
}
# Default set for randomised comparisons (the paper reproduction runs every registered controller).


def label(name: str) -> str:
    """The display name of controller ``name`` (the name itself for controllers not listed)."""
    return LABELS.get(name, name)
