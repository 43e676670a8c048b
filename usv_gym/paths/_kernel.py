"""Compiled evaluation of time-parameterised reference paths and of the signed cross-track distance.

Every function takes the batch of packed paths and a row index i.

Two representations cover every path the package builds:

* harmonic: x_d(t) = x0 + v_x t + Σ A sin(ω t + φ), likewise y_d (lines, the paper's sine, circles);
* spline: a C² piecewise cubic in t through waypoints, extended as a straight line past its ends.

Layout of the packed float64 vector: ``PP_*`` below.
"""

from __future__ import annotations

import math

from .._numba import called_row, compiled, inline_row

PP_KIND = 0
KIND_HARMONIC, KIND_SPLINE = 0, 1
NH = 3  # harmonic terms per axis
PP_H = 1  # x0, vx, y0, vy, then NH × (A, ω, φ) for x, NH × for y
NSEG = 64  # maximum spline segments
PP_NSEG = 1
PP_BREAKS = 2  # NSEG + 1 breakpoints [s]
PP_COEF = PP_BREAKS + NSEG + 1  # per segment, per axis: c0 + c1 τ + c2 τ² + c3 τ³
NPP = PP_COEF + NSEG * 2 * 4


@inline_row
def _harmonic_axis(pp, i, o, t):
    p, dp, ddp = 0.0, 0.0, 0.0
    for j in range(NH):
        q = o + 3 * j
        a, w = pp[i, q], pp[i, q + 1]
        if a != 0.0:
            arg = w * t + pp[i, q + 2]
            sa, ca = math.sin(arg), math.cos(arg)
            p += a * sa
            dp += a * w * ca
            ddp -= a * w * w * sa
    return p, dp, ddp


@inline_row
def _spline_axis(pp, i, t, axis):
    n = int(pp[i, PP_NSEG])
    b0 = pp[i, PP_BREAKS]
    bn = pp[i, PP_BREAKS + n]
    if t <= b0:
        seg, tau, extrap = 0, 0.0, t - b0
    elif t >= bn:
        seg, tau, extrap = n - 1, bn - pp[i, PP_BREAKS + n - 1], t - bn
    else:
        lo, hi = 0, n  # binary search: breaks[lo] <= t < breaks[hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if pp[i, PP_BREAKS + mid] <= t:
                lo = mid
            else:
                hi = mid
        seg, tau, extrap = lo, t - pp[i, PP_BREAKS + lo], 0.0
    o = PP_COEF + (seg * 2 + axis) * 4
    c0, c1, c2, c3 = pp[i, o], pp[i, o + 1], pp[i, o + 2], pp[i, o + 3]
    p = c0 + tau * (c1 + tau * (c2 + tau * c3))
    d = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    dd = 2.0 * c2 + 6.0 * tau * c3
    if extrap != 0.0:  # straight continuation at the end velocity
        return p + d * extrap, d, 0.0
    return p, d, dd


@called_row  # called, not inlined: inlined into every kernel it made the first compile ~3× longer
def path_eval(pp, i, t):
    """(x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d) at time t [s] (m, m/s, m/s²)."""
    if pp[i, PP_KIND] == KIND_HARMONIC:
        hx = _harmonic_axis(pp, i, PP_H + 4, t)
        hy = _harmonic_axis(pp, i, PP_H + 4 + 3 * NH, t)
        return (
            pp[i, PP_H] + pp[i, PP_H + 1] * t + hx[0],
            pp[i, PP_H + 2] + pp[i, PP_H + 3] * t + hy[0],
            pp[i, PP_H + 1] + hx[1],
            pp[i, PP_H + 3] + hy[1],
            hx[2],
            hy[2],
        )
    sx = _spline_axis(pp, i, t, 0)
    sy = _spline_axis(pp, i, t, 1)
    return sx[0], sy[0], sx[1], sy[1], sx[2], sy[2]


@inline_row
def _newton(pp, i, px, py, s, iters, r):
    """Local nearest point by Newton on the curve parameter from ``s``, where r = :func:`path_eval` at s.

    Each step is limited so it cannot jump to a distant branch. Returns (s*, signed distance [m], r at s*):
    every exit leaves r evaluated at the returned s*, so a caller may keep it for the next search from s*."""
    for _ in range(iters):
        xd, yd, dx, dy, ddx, ddy = r
        ex, ey = xd - px, yd - py
        g = ex * dx + ey * dy  # ½ d/ds |r(s) − p|²
        v2 = dx * dx + dy * dy
        h = v2 + ex * ddx + ey * ddy
        if v2 < 1e-300:
            break
        step = -g / h if h > 0.25 * v2 else -g / v2
        # The limit |step| ≤ lim = (|e| + 1e-9)/|ṙ| and the exit test |step|·|ṙ| < 1e-10, decided on squares when
        # they are clear by a margin far beyond the roundings (then exactly as the square roots would decide; two
        # sqrt and a division off each iteration's chain), with the square roots otherwise (or for NaN).
        e2 = ex * ex + ey * ey
        sv = step * step * v2
        if not sv <= 0.999 * e2:
            lim = (math.sqrt(e2) + 1e-9) / math.sqrt(v2)
            step = min(max(step, -lim), lim)
            sv = step * step * v2
        s = max(s + step, 0.0)
        r = path_eval(pp, i, s)
        if sv < 0.999e-20 or (not sv > 1.001e-20 and abs(step) * math.sqrt(v2) < 1e-10):
            break
    xd, yd, dx, dy = r[0], r[1], r[2], r[3]
    ex, ey = px - xd, py - yd
    d = math.sqrt(ex * ex + ey * ey)
    cross = dx * ey - dy * ex
    return s, (d if cross >= 0.0 else -d), r


@compiled
def nearest(pp, i, px, py, s, iters):
    """Local nearest point of the geometric path to (px, py), by Newton on the curve parameter s ≥ 0.

    Warm-started from ``s``; each step is limited so it cannot jump to a distant branch. Returns
    (s*, signed distance [m]); the distance is positive when the point is to the left of the path's
    direction of travel (so e_ct = −sin θ x + cos θ y on the line of direction θ, docs/control_design.md §5).
    """
    s, d, _ = _newton(pp, i, px, py, s, iters, path_eval(pp, i, s))
    return s, d


# Columns of a per-row cache of the path at the last searched point (in a caller's array, from column c):
# the curve parameter s* [s] (NaN: empty), then path_eval at s* (m, m/s, m/s²).
PC_S = 0
NPC = 7


@called_row  # called, not inlined: it holds three path evaluations
def nearest_cached(pp, cache, c, i, px, py, s, iters):
    """:func:`nearest` for a step's search, which starts where the last one ended.

    The last search's final evaluation is path_eval at exactly the s* it returned, kept in
    ``cache[i, c : c + 7]``; a search from that s reuses it instead of evaluating it again (the same
    numbers, one path evaluation fewer). The entry is used only when its s equals ``s`` and is
    overwritten by every search; whoever changes row i's path must empty it (``cache[i, c] = NaN``).
    Returns (s*, signed distance [m])."""
    if cache[i, c + PC_S] == s:  # NaN (empty) never equals
        r = (cache[i, c + 1], cache[i, c + 2], cache[i, c + 3], cache[i, c + 4], cache[i, c + 5], cache[i, c + 6])
    else:
        r = path_eval(pp, i, s)
    s, d, r = _newton(pp, i, px, py, s, iters, r)
    cache[i, c + PC_S] = s
    for j in range(6):
        cache[i, c + 1 + j] = r[j]
    return s, d


@compiled
def nearest_global(pp, i, px, py, t_lo, t_hi, n_grid):
    """Nearest point by a grid search over [t_lo, t_hi] followed by Newton refinement (for resets)."""
    best_s, best_d2 = t_lo, 1e300
    for j in range(n_grid + 1):
        s = t_lo + (t_hi - t_lo) * j / n_grid
        xd, yd, _, _, _, _ = path_eval(pp, i, s)
        d2 = (xd - px) ** 2 + (yd - py) ** 2
        if d2 < best_d2:
            best_s, best_d2 = s, d2
    # :func:`nearest` from best_s, written out: a reset then compiles one dispatcher fewer (``nearest`` itself is
    # not used by the step, which calls :func:`nearest_cached`)
    s, d, _ = _newton(pp, i, px, py, best_s, 20, path_eval(pp, i, best_s))
    return s, d
