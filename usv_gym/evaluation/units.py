"""Numbers for people: SI units chosen by magnitude (N or kN or MN, m or cm or mm) and 3 significant digits.

    fmt(0.00605)                 # '0.00605'
    quantity(0.00605, "m")       # '6.05 mm'
    quantity(2.15e5, "N")        # '215 kN'
    unit_for([217e3, 48.5e3], "N")   # ('kN', 1000.0): one unit (and its size) for a whole table column

Only the kinds below are rescaled (length, force, moment, length·time); other units pass through."""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["fmt", "quantity", "unit_for"]

# base unit → [(unit, its size in the base unit: divide SI values by it)], largest first
_SCALES = {
    "m": [("km", 1e3), ("m", 1.0), ("cm", 1e-2), ("mm", 1e-3)],
    "N": [("MN", 1e6), ("kN", 1e3), ("N", 1.0)],
    "N·m": [("MN·m", 1e6), ("kN·m", 1e3), ("N·m", 1.0)],
    "m·s": [("km·s", 1e3), ("m·s", 1.0), ("cm·s", 1e-2), ("mm·s", 1e-3)],
}


def fmt(x: float, nd: int = 3) -> str:
    """``nd`` significant digits; ∞ and nan spelled out; no exponent for |x| ≥ 10⁴ (printed whole)."""
    if not math.isfinite(x):
        return "∞" if x > 0 else "nan"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.0f}"


def unit_for(values: Iterable[float], unit: str) -> tuple[str, float]:
    """(unit, size) so that the largest finite |value| of ``values`` / size is in [1, 1000) where possible
    (kilometres only from 10 km, so a path error stays in metres); (``unit``, 1) for kinds not rescaled."""
    scales = _SCALES.get(unit)
    if scales is None:
        return unit, 1.0
    finite = [abs(float(v)) for v in values if math.isfinite(float(v))]
    top = max(finite, default=0.0)
    if top == 0.0:
        return unit, 1.0
    for name, size in scales:
        if name.startswith("k") and unit in ("m", "m·s") and top < 1e4:
            continue
        if top / size >= 1.0:
            return name, size
    return scales[-1]


def quantity(x: float, unit: str, nd: int = 3) -> str:
    """``x`` [SI ``unit``] in the unit its magnitude calls for, e.g. ``quantity(2.15e5, "N") == "215 kN"``."""
    name, size = unit_for([x], unit)
    return f"{fmt(x / size, nd)} {name}"
