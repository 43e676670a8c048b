"""Actuator model between the commanded and the applied generalised force.

Order, per channel, once per control step of length dt [s]:

1. the normalised command a ∈ [-1, 1] (actions outside are clipped) is scaled to τ_cmd = a·τ_max;
2. optional first-order lag T_a [s], discretised exactly for a held command:
   τ ← τ_prev + (1 − e^{−dt/T_a})(τ_cmd − τ_prev);
3. optional rate limit |τ − τ_prev| ≤ τ̇_max·dt (τ̇_max in N/s or N·m/s);
4. saturation |τ| ≤ τ_max (always).

The applied τ is then held over the step (zero-order hold) by the integrator.
"""

from __future__ import annotations

import math

from ._numba import called_row

__all__ = ["actuate"]


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def actuate(tau_prev, a, tau_max, dt, lag, rate):
    """Applied force after lag, rate limit and saturation (``lag`` ≤ 0 or ``rate`` ≤ 0 disables them)."""
    a = min(max(a, -1.0), 1.0)
    tau = a * tau_max
    if lag > 0.0:
        tau = tau_prev + (1.0 - math.exp(-dt / lag)) * (tau - tau_prev)
    if rate > 0.0:
        step = rate * dt
        tau = min(max(tau, tau_prev - step), tau_prev + step)
    return min(max(tau, -tau_max), tau_max)
