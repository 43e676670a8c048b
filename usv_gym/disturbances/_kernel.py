"""Compiled evaluation of every environmental disturbance, at any time and vessel state.

All disturbances are realised at reset as closed-form functions of (t, η, ν): sums of sinusoids
whose amplitudes, frequencies and phases were drawn from the env's generator. The dynamics kernel
can therefore evaluate them at the RK4 stage times exactly, and a batch of one equals any row of a
batch of thousands. Parameters are packed in a float64 vector (layout ``DP_*`` below).
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import called_row, inline_row, python_body, renamed, stack_array
from ..layout import VP_AFW, VP_ALW, VP_CB, VP_HULL_BEAM, VP_HULL_SPACING, VP_HULLS, VP_LENGTH

# flags
DP_SIN_ON, DP_CUR_ON, DP_WIND_ON, DP_WAVE_ON = 0, 1, 2, 3
# paper-style body-frame sinusoids: 3 channels × NS terms × (A [N or N·m], ω [rad/s], φ [rad])
NS = 2
DP_SIN = 4
# current: V̄ [m/s], β̄ [rad, direction it flows toward], V_min, V_max [m/s], then NC × (A, ω, φ) for V, NC × for β
NC = 4
DP_CUR = DP_SIN + 3 * NS * 3
# wind: V̄ [m/s], β̄ [rad, toward], c_x, c_y, c_n [-], ½ρ_a [kg/m³], then NG × (A [m/s], ω [rad/s], φ [rad])
NG = 10
DP_WIND = DP_CUR + 4 + 6 * NC
# waves: WAVE_FIELDS fields of NW components each, field by field (structure of arrays: component j's field f at
# DP_WAVE + f NW + j, so that the kernel's loops over the components read contiguous runs, no gathers): P [N/m],
# ω [rad/s], k [rad/m], β [rad, toward], φ [rad], q_drift [N/m²], k cos β, k sin β [rad/m], q_drift/k² [N]
# (written by :func:`usv_gym.disturbances.pack_waves`, the one place that derives the last three)
WAVE_FIELDS = 9
W_P, W_OM, W_K, W_BETA, W_PH, W_QD, W_KC, W_KS, W_QK = range(WAVE_FIELDS)
NW = 16
DP_WAVE = DP_WIND + 6 + 3 * NG
NDP = DP_WAVE + WAVE_FIELDS * NW
# Per-row scratch, ordered so that what every step reads and writes comes first, in a few cache lines (a
# 4096-vessel batch is bound by memory traffic). A scratch row must start zeroed (np.zeros): the kept entries
# are keyed by their argument, and garbage could match one.
# * filled by :func:`prepare_step` at the start of each step: that start (t [s], x [m], y [m]), the phase
#   recurrences' countdown (:data:`ANCHOR_EVERY`; see :func:`_anchor`), then the time-only parts at the three RK4
#   stage times (slots 0, 1, 2 = t, t + h, t + 2h), each (X [N], Y [N], N [N·m], V_cx, V_cy, V_wx, V_wy [m/s]);
# * the heading last evaluated (ψ [rad], sin ψ, cos ψ): a step's observation and the next step's first RK4
#   stage evaluate the same ψ when the heading is measured without noise (:func:`kept_sincos`);
# * NHOST entries the step kernel keeps beside them (``usv_gym.core.SC_PATH``: the cross-track search's cache);
# * per term of the time series (paper sinusoid 3 × NS, current 2 × NC, wind NG), the stage rotation
#   (z, sin z, cos z) of its phase increment z = ω h: constant while ω and the step are, so kept (:func:`_rotation`);
#   then the phase θ of the last step's start, 2z, and (sin, cos) of θ + 2z, the phase at that step's end, from
#   which the next step's start continues (:func:`_sines3`);
# * per wave component j, field by field (field f of component j at SC_WAVE + f NW + j, as the wave block of
#   ``dp``): the half wavenumber products h_x = ½ k_x L, h_y = ½ k_y B at the step's heading ψ_k, their (sin, cos),
#   (sin θ_j, cos θ_j) of the wave phase at the step's start, and θ_j; then padding to whole 64-byte lines per row.
SC_T0 = 0
SC_ANCHOR = SC_T0 + 3
SC_SERIES = SC_ANCHOR + 1
NSERIES = 7
SC_PSI = SC_SERIES + 3 * NSERIES
SC_HOST = SC_PSI + 3
NHOST = 7
SC_ROT = SC_HOST + NHOST
ROT_FIELDS = 7
ROT_SIN, ROT_CUR, ROT_WIND = 0, 3 * NS, 3 * NS + 2 * NC  # first term of each series
SC_WAVE = SC_ROT + ROT_FIELDS * (3 * NS + 2 * NC + NG)
SC_WAVE_FIELDS = 9
S_HX, S_HY, S_SHX, S_CHX, S_SHY, S_CHY, S_STH, S_CTH, S_TH = range(SC_WAVE_FIELDS)
ENV_SCRATCH = -(-(SC_WAVE + SC_WAVE_FIELDS * NW) // 8) * 8
# False in the calm builds (``*_calm`` below, bound by :func:`~usv_gym._numba.renamed`): numba prunes the
# wave branches before typing them, so a kernel for scenarios without waves never compiles the wave code
# (~1.5 s of a cold first step). Rows with waves must run the full builds (``Simulator`` switches to them).
WAVES = True
# Phase recurrences (exact in real arithmetic; each adds a rounding or two per step): the sin/cos of a phase at a
# step's start are carried from the last step's instead of calling libm, and taken from libm again ("anchored")
# every ANCHOR_EVERY steps of a row, at its first step after a reset and after any single evaluation (h = 0). A
# countdown below zero (ANCHOR_DIRECT) anchors at every step and evaluates the wave forces at each RK4 stage from
# libm and the plain formulas (:func:`_wave_forces_general`): the direct evaluation, which the tests compare with.
ANCHOR_EVERY = 64
ANCHOR_DIRECT = -1.0
# A series term continues from the last step's end phase only if its phase is that phase to within this [rad]
# (the same t, ω, φ: it differs by roundings); the first-order rotation by the difference d then errs by d²/2.
CHAIN_TOL = 1e-9


# Taylor coefficients (−1)^k/(2k+1)! and (−1)^k/(2k)!, k = 1…8 and 1…9
_S1, _S2, _S3, _S4, _S5, _S6, _S7, _S8 = (float((-1) ** k / math.factorial(2 * k + 1)) for k in range(1, 9))
_C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9 = (float((-1) ** k / math.factorial(2 * k)) for k in range(1, 10))


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def sincos_near(z):
    """(sin z, cos z) for the small phase increments inside one step, without a libm call.

    For |z| ≤ 1 the Taylor series to z¹⁷ / z¹⁸ (Horner in z²) has truncation error below 1e-17, under
    half an ulp of the result; larger arguments (a coarse dt on a fast-wave scale model) use libm.
    """
    if not abs(z) <= 1.0:
        return math.sin(z), math.cos(z)
    return _sincos_long(z)


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _sincos_long(z):
    """:func:`sincos_near`'s series to z¹⁷ / z¹⁸ (Horner in z²), with no range test: the callers check |z| ≤ 1."""
    w = z * z
    s = _S8
    s = _S7 + w * s
    s = _S6 + w * s
    s = _S5 + w * s
    s = _S4 + w * s
    s = _S3 + w * s
    s = _S2 + w * s
    s = _S1 + w * s
    c = _C9
    c = _C8 + w * c
    c = _C7 + w * c
    c = _C6 + w * c
    c = _C5 + w * c
    c = _C4 + w * c
    c = _C3 + w * c
    c = _C2 + w * c
    c = _C1 + w * c
    return z + z * w * s, 1.0 + w * c


# The phase increments the branch-free loops rotate by (the long series, exact to half an ulp for |z| ≤ 1); a step
# with any beyond it (a fast vessel in the short waves of a low sea state: k Δx of radians) takes the general loops,
# whose rotations call libm there (sincos_near). A range-reduced series in the vectorised loops instead (z = n π/2 + r)
# cost ≈ 15 % more instructions there on every step and gained nothing measurable on USVGainTuning-v0.
PHASE_FAST = 1.0


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _sinc_dsinc(z, sz, cz):
    """(sin z / z, d/dz sin z / z) from sz = sin z, cz = cos z (series near 0); one division. As written: the direct
    mode's (the reference); the kernel's stages use :func:`_sinc_dsinc_pair`."""
    if abs(z) < 1e-3:
        return 1.0 - z * z / 6.0, -z / 3.0 + z * z * z / 30.0
    inv = 1.0 / z
    sinc = sz * inv
    return sinc, (cz - sinc) * inv  # (z cos z − sin z)/z²


_SIXTH, _THIRD, _THIRTIETH = 1.0 / 6.0, 1.0 / 3.0, 1.0 / 30.0


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _sinc_dsinc_pair(hx, shx, chx, hy, shy, chy):
    """:func:`_sinc_dsinc` of h_x and of h_y (sinc_x, sinc′_x, sinc_y, sinc′_y) with one division for both
    (1/h_x = h_y/(h_x h_y)) and none by a constant (1/6, 1/3, 1/30 as factors): a division costs a vector
    loop several multiplications' time. Both branches are evaluated and one selected (no jump: the wave loop stays
    branch-free, so LLVM vectorises it). Within 2 ulp of :func:`_sinc_dsinc`'s numbers."""
    near_x, near_y = abs(hx) < 1e-3, abs(hy) < 1e-3
    ax = 1.0 if near_x else hx  # the series is selected there: keep the shared reciprocal finite
    ay = 1.0 if near_y else hy
    r = 1.0 / (ax * ay)
    ix, iy = ay * r, ax * r  # 1/h_x, 1/h_y
    sinc_x = shx * ix
    sinc_y = shy * iy
    dsinc_x = (chx - sinc_x) * ix  # (z cos z − sin z)/z²
    dsinc_y = (chy - sinc_y) * iy
    wx, wy = hx * hx, hy * hy
    return (
        (1.0 - wx * _SIXTH) if near_x else sinc_x,
        (hx * (wx * _THIRTIETH - _THIRD)) if near_x else dsinc_x,
        (1.0 - wy * _SIXTH) if near_y else sinc_y,
        (hy * (wy * _THIRTIETH - _THIRD)) if near_y else dsinc_y,
    )


@inline_row
def _anchor(scratch, i, h):
    """Whether the step of row i starting now may carry its phases' sin/cos on from the last step's (True) or
    takes them from libm (False, "anchored"): every :data:`ANCHOR_EVERY` steps, at a row's first step (a zeroed
    or reset countdown) and at every step in the direct mode (a negative countdown). A single evaluation (h = 0)
    is anchored, and so is the next step after it."""
    n = scratch[i, SC_ANCHOR]
    if n < 0.0:  # ANCHOR_DIRECT
        return False
    if not h > 0.0:
        scratch[i, SC_ANCHOR] = 0.0
        return False
    if n > 0.0:
        scratch[i, SC_ANCHOR] = n - 1.0
        return True
    scratch[i, SC_ANCHOR] = ANCHOR_EVERY - 1.0
    return False


@called_row  # called, not inlined: inlined into every stage and kernel it made the first compile ~3× longer
def prepare_step(dp, scratch, vp, i, t, h, x, y, psi):
    """Start of a step of row i at (t [s], x [m], y [m], ψ [rad]): everything the stages reuse, into ``scratch``.

    The wave quantities (:func:`_start_waves`) and the time-only parts at t, t + h, t + 2h
    (:func:`_series3`; RK4 uses h = dt/2; h = 0 for a single evaluation)."""
    carry = _anchor(scratch, i, h)
    if WAVES and dp[i, DP_WAVE_ON] != 0.0:
        _start_waves(dp, scratch, vp, i, t, x, y, psi, carry)
    _series3(dp, scratch, i, t, h, carry)


# The wave quantities of a step's start (the scratch row's wave block, field by field), built on the stack of
# :func:`_start_waves` and then copied: a loop that writes the scratch row while reading it is not vectorised.
_start_terms = stack_array(SC_WAVE_FIELDS * NW)


@called_row  # called, not inlined: one call per wave step, and numba need not copy its 16-component loop
def _start_waves(dp, scratch, vp, i, t, x, y, psi, carry):
    """The wave quantities at the start of a step (heading ψ_k, time t, position (x, y)), which each RK4
    stage then rotates to its own heading, time and position in :func:`env_forces_at` (so that the
    step stays fourth-order) without calling libm again.

    ``carry``: the sin/cos of h_x, h_y and θ are those kept from the last step's start rotated by the change of
    each angle since then (angle addition; the angles themselves are computed afresh, so only the sin/cos carry
    roundings, a few ulp per step until the next anchor); else libm (:func:`_start_waves_general`). The carried
    rotations run in a loop with no jump (LLVM vectorises it): the heading's series for |z| ≤ 1/8 and the phase's
    long series for |z| ≤ PHASE_FAST, the numbers of :func:`_start_waves_general`, which takes over when any
    increment is beyond those ranges (or NaN)."""
    if not carry:
        _start_waves_general(dp, scratch, vp, i, t, x, y, psi, carry)
        return
    L, B = vp[i, VP_LENGTH], vp[i, VP_HULL_BEAM]  # B: the beam of one hull (a catamaran's pontoon)
    sp, cp = kept_sincos(scratch, i, SC_PSI, psi)  # the first RK4 stage evaluates the same ψ_k
    st = _start_terms()
    far = 0
    for j in range(NW):
        w, q = DP_WAVE + j, SC_WAVE + j  # component j's field f: dp[i, w + f NW], scratch[i, q + f NW]
        kcb, ksb = dp[i, w + W_KC * NW], dp[i, w + W_KS * NW]
        hx, hy = _start_angles(kcb, ksb, cp, sp, L, B)
        th = _phase_advance(dp[i, w + W_OM * NW], kcb, ksb, t, x, y) + dp[i, w + W_PH * NW]
        z1 = hx - scratch[i, q + S_HX * NW]
        z2 = hy - scratch[i, q + S_HY * NW]
        z3 = th - scratch[i, q + S_TH * NW]
        far += (not abs(z1) <= 0.125) + (not abs(z2) <= 0.125) + (not abs(z3) <= PHASE_FAST)
        sd, cd = _sincos_series(z1)
        shx, chx = _rotate(scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW], sd, cd)
        sd, cd = _sincos_series(z2)
        shy, chy = _rotate(scratch[i, q + S_SHY * NW], scratch[i, q + S_CHY * NW], sd, cd)
        sd, cd = _sincos_long(z3)
        sth, cth = _rotate(scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW], sd, cd)
        st[S_HX * NW + j], st[S_HY * NW + j], st[S_TH * NW + j] = hx, hy, th
        st[S_SHX * NW + j], st[S_CHX * NW + j] = shx, chx
        st[S_SHY * NW + j], st[S_CHY * NW + j] = shy, chy
        st[S_STH * NW + j], st[S_CTH * NW + j] = sth, cth
    if far:
        _start_waves_general(dp, scratch, vp, i, t, x, y, psi, carry)
        return
    for k in range(SC_WAVE_FIELDS * NW):
        scratch[i, SC_WAVE + k] = st[k]
    scratch[i, SC_T0], scratch[i, SC_T0 + 1], scratch[i, SC_T0 + 2] = t, x, y


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _phase_advance(om, kcb, ksb, t, x, y):
    """ω t − k·p [rad] of a wave component (k·p = k cos β x + k sin β y): its phase θ = ω t − k·p + φ less φ, and,
    over increments (Δt, Δx, Δy), the change of θ between two points of a step."""
    return om * t - (kcb * x + ksb * y)


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _start_angles(kcb, ksb, cp, sp, L, B):
    """(h_x, h_y) = (½ k cos μ L, ½ k sin μ B) at heading ψ (cp = cos ψ, sp = sin ψ), μ = β − ψ."""
    return 0.5 * L * (kcb * cp + ksb * sp), 0.5 * B * (ksb * cp - kcb * sp)


@called_row  # called, not inlined: the anchored steps' (libm) and the far increments' path of _start_waves
def _start_waves_general(dp, scratch, vp, i, t, x, y, psi, carry):
    """:func:`_start_waves` for any increment: with ``carry`` the kept sin/cos rotated (:func:`sincos_small` for the
    heading's angles, :func:`sincos_near` for the phase's), else libm."""
    L, B = vp[i, VP_LENGTH], vp[i, VP_HULL_BEAM]
    sp, cp = kept_sincos(scratch, i, SC_PSI, psi)
    for j in range(NW):
        w, q = DP_WAVE + j, SC_WAVE + j
        kcb, ksb = dp[i, w + W_KC * NW], dp[i, w + W_KS * NW]
        hx, hy = _start_angles(kcb, ksb, cp, sp, L, B)
        th = _phase_advance(dp[i, w + W_OM * NW], kcb, ksb, t, x, y) + dp[i, w + W_PH * NW]
        if carry:
            sd, cd = sincos_small(hx - scratch[i, q + S_HX * NW])
            shx, chx = _rotate(scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW], sd, cd)
            sd, cd = sincos_small(hy - scratch[i, q + S_HY * NW])
            shy, chy = _rotate(scratch[i, q + S_SHY * NW], scratch[i, q + S_CHY * NW], sd, cd)
            sd, cd = sincos_near(th - scratch[i, q + S_TH * NW])
            sth, cth = _rotate(scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW], sd, cd)
        else:
            shx, chx = math.sin(hx), math.cos(hx)
            shy, chy = math.sin(hy), math.cos(hy)
            sth, cth = math.sin(th), math.cos(th)
        scratch[i, q + S_HX * NW], scratch[i, q + S_HY * NW] = hx, hy
        scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW] = shx, chx
        scratch[i, q + S_SHY * NW], scratch[i, q + S_CHY * NW] = shy, chy
        scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW] = sth, cth
        scratch[i, q + S_TH * NW] = th
    scratch[i, SC_T0], scratch[i, SC_T0 + 1], scratch[i, SC_T0 + 2] = t, x, y


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def sincos_small(z):
    """(sin z, cos z) for the tiny heading increments of the wave angles within a step: for |z| ≤ 1/8
    the series to z⁹ / z¹⁰ has truncation error below 3e-18; larger arguments use :func:`sincos_near`."""
    if not abs(z) <= 0.125:
        return sincos_near(z)
    return _sincos_series(z)


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _sincos_series(z):
    """:func:`sincos_small`'s series for |z| ≤ 1/8 (the same numbers there), with no range test: the caller checks
    the range (:func:`_wave_forces_at` counts the arguments beyond it and then takes the general path)."""
    w = z * z
    s = _S4
    s = _S3 + w * s
    s = _S2 + w * s
    s = _S1 + w * s
    c = _C5
    c = _C4 + w * c
    c = _C3 + w * c
    c = _C2 + w * c
    c = _C1 + w * c
    return z + z * w * s, 1.0 + w * c


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _rotate(s0, c0, sd, cd):
    """(sin(θ0 + z), cos(θ0 + z)) from s0 = sin θ0, c0 = cos θ0 and sd = sin z, cd = cos z."""
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@inline_row
def _rotation(scratch, i, q, z):
    """:func:`sincos_near` of z, kept in ``scratch[i, q : q + 3]`` as (z, sin z, cos z) and reused while z is the
    same (the same numbers: sincos_near is a function of z alone). z = 0 is not kept, so that a zeroed scratch
    row never reads as a kept (0, 0, 0)."""
    if z == scratch[i, q] and z != 0.0:
        return scratch[i, q + 1], scratch[i, q + 2]
    sd, cd = sincos_near(z)
    scratch[i, q], scratch[i, q + 1], scratch[i, q + 2] = z, sd, cd
    return sd, cd


@inline_row
def kept_sincos(scratch, i, q, a):
    """(sin a, cos a) by libm, kept in ``scratch[i, q : q + 3]`` as (a, sin a, cos a) and reused while a is the
    same (the same numbers). a = 0 is not kept, so that a zeroed scratch row never reads as a kept value."""
    if a == scratch[i, q] and a != 0.0:
        return scratch[i, q + 1], scratch[i, q + 2]
    sa, ca = math.sin(a), math.cos(a)
    scratch[i, q], scratch[i, q + 1], scratch[i, q + 2] = a, sa, ca
    return sa, ca


@inline_row
def _sines3(dp, scratch, i, o, n, t, h, col, rot, carry):
    """Store Σ_j A_j sin(ω_j τ + φ_j) over the n (A, ω, φ) triples at dp[i, o:] in series column ``col``
    of the three slots τ = t, t + h, t + 2h. At t the sine and cosine of each term are libm's, or with
    ``carry`` those of the last step's end phase θ' + 2z' when θ is that phase to within CHAIN_TOL (one
    first-order rotation by the difference: exact to d²/2); the later times rotate them by ω h
    (:func:`sincos_near`, kept per term from rotation slot ``rot`` on)."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for j in range(n):
        q = o + 3 * j
        amp, om = dp[i, q], dp[i, q + 1]
        th = om * t + dp[i, q + 2]
        r = SC_ROT + ROT_FIELDS * (rot + j)
        d = (th - scratch[i, r + 3]) - scratch[i, r + 4]
        if carry and abs(d) <= CHAIN_TOL:
            se, ce = scratch[i, r + 5], scratch[i, r + 6]
            s0, c0 = se + ce * d, ce - se * d
        else:
            s0, c0 = math.sin(th), math.cos(th)
        z = om * h
        sd, cd = _rotation(scratch, i, r, z)
        s1, c1 = s0 * cd + c0 * sd, c0 * cd - s0 * sd
        s2, c2 = s1 * cd + c1 * sd, c1 * cd - s1 * sd
        if h > 0.0:  # the step's end phase θ + 2z, where the next step's start continues (a single evaluation: not)
            scratch[i, r + 3], scratch[i, r + 4], scratch[i, r + 5], scratch[i, r + 6] = th, 2.0 * z, s2, c2
        a0 += amp * s0
        a1 += amp * s1
        a2 += amp * s2
    scratch[i, SC_SERIES + col] = a0
    scratch[i, SC_SERIES + NSERIES + col] = a1
    scratch[i, SC_SERIES + 2 * NSERIES + col] = a2


# The current's and the wind's sums, called rather than inlined (three IR copies fewer to compile; their
# scenarios are dominated by other work). The ints are passed as run-time values (np.int64): a called function
# is compiled once per distinct literal argument.
_sines3_called = called_row(renamed(python_body(_sines3), "_called"))


@inline_row
def _zero_series(scratch, i, c0, c1):
    """Zero series columns c0 … c1 − 1 of the three slots (a part that is off)."""
    for k in range(3):
        for c in range(c0, c1):
            scratch[i, SC_SERIES + NSERIES * k + c] = 0.0


@inline_row
def _series3(dp, scratch, i, t, h, carry):
    """The parts of row i's disturbances that depend on time only, into the three series slots.

    Per slot: the paper-style sinusoids (X [N], Y [N], N [N·m]), then the current and the wind velocity
    in the earth frame (V_cx, V_cy, V_wx, V_wy [m/s]); zeros for parts that are off. Each column is stored once
    (a sum starts at +0.0, so it is never −0.0 and stores what 0.0 + sum gave when the slots were zeroed first).
    """
    if dp[i, DP_SIN_ON] != 0.0:
        # Paper Section 4: τw(t) = A (sin ω1 t + cos ω2 t) per channel, written as Σ A sin(ω t + φ).
        for ch in range(3):
            _sines3(dp, scratch, i, DP_SIN + 3 * NS * ch, NS, t, h, ch, ROT_SIN + NS * ch, carry)
    else:
        _zero_series(scratch, i, 0, 3)
    if dp[i, DP_CUR_ON] == 0.0:
        _zero_series(scratch, i, 3, 5)
    else:
        # Slowly varying current: spectral realisation of a first-order Gauss–Markov process
        # (Fossen 2021, §8.3), V_c kept within [V_min, V_max]; β_c the direction it flows toward.
        # Columns 3 and 4 first receive the sums for V_c and β_c, then hold the velocity.
        o = DP_CUR
        _sines3_called(dp, scratch, i, o + 4, np.int64(NC), t, h, np.int64(3), np.int64(ROT_CUR), carry)
        _sines3_called(dp, scratch, i, o + 4 + 3 * NC, np.int64(NC), t, h, np.int64(4), np.int64(ROT_CUR + NC), carry)
        for k in range(3):
            c = SC_SERIES + NSERIES * k
            vc = min(max(dp[i, o] + scratch[i, c + 3], dp[i, o + 2]), dp[i, o + 3])
            bc = dp[i, o + 1] + scratch[i, c + 4]
            scratch[i, c + 3], scratch[i, c + 4] = vc * math.cos(bc), vc * math.sin(bc)
    if dp[i, DP_WIND_ON] == 0.0:
        _zero_series(scratch, i, 5, NSERIES)
    else:
        # Mean wind plus Harris-spectrum gusts, along the mean direction β̄_w (toward).
        o = DP_WIND
        _sines3_called(dp, scratch, i, o + 6, np.int64(NG), t, h, np.int64(5), np.int64(ROT_WIND), carry)
        cb, sb = math.cos(dp[i, o + 1]), math.sin(dp[i, o + 1])
        for k in range(3):
            c = SC_SERIES + NSERIES * k
            vw = max(dp[i, o] + scratch[i, c + 5], 0.0)
            scratch[i, c + 5], scratch[i, c + 6] = vw * cb, vw * sb


# Each wave component's terms at a stage, on the stack of :func:`_wave_forces_at` (at WT_* NW + j): X₁ / sin θ,
# Y₁ / sin θ, N₁ / cos θ (a monohull's), sin θ, cos θ, the drift's q cos μ|cos μ| and q sin μ|sin μ|, k sin μ.
WT_AX, WT_AY, WT_AN, WT_STH, WT_CTH, WT_XD, WT_YD, WT_KY = range(8)
_wave_terms = stack_array(8 * NW)


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _body_wavenumber(kcb, ksb, cpsi, spsi):
    """(k_x, k_y) = (k cos μ, k sin μ): the wave vector (k cos β, k sin β) in the body frame at heading ψ
    (μ = β − ψ, the encounter angle), from cpsi = cos ψ and spsi = sin ψ."""
    return kcb * cpsi + ksb * spsi, ksb * cpsi - kcb * spsi


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _wave_component(wt, j, P, qk, L, B, kx, ky, hx, hy, shx, chx, shy, chy, sth, cth):
    """One component's terms of :func:`_wave_forces_general` at this stage, into ``wt`` (the same expressions; the
    layout ``WT_*``)."""
    sinc_x, dsinc_x, sinc_y, dsinc_y = _sinc_dsinc_pair(hx, shx, chx, hy, shy, chy)
    wt[WT_AX * NW + j] = -2.0 * P * B * shx * sinc_y
    wt[WT_AY * NW + j] = -2.0 * P * L * shy * sinc_x
    wt[WT_AN * NW + j] = P * (B * B * shx * dsinc_y - L * L * shy * dsinc_x)
    wt[WT_STH * NW + j] = sth
    wt[WT_CTH * NW + j] = cth
    wt[WT_XD * NW + j] = qk * kx * abs(kx)
    wt[WT_YD * NW + j] = qk * ky * abs(ky)
    wt[WT_KY * NW + j] = ky


@called_row  # called, not inlined: inlined into every stage and kernel it made the first compile ~3× longer
def _wave_forces_at(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, fx, fy, fn):
    """(fx, fy, fn) plus the Froude-Krylov and drift forces of the waves (see :func:`env_forces_at`): the numbers of
    :func:`_wave_forces_general`, bit for bit, computed so that the loop over the components has no jump and no
    running sum, which LLVM then vectorises: each component's terms into a work array on the stack
    (:func:`_wave_component`), the twin hulls' factor in a second loop, then the sums in the general path's order.
    A heading rotation beyond 1/8 (a fast turn of a long hull in short waves) or a phase rotation beyond PHASE_FAST
    (where the general path's rotations call libm, :func:`sincos_near`), or a NaN, sends the stage to the general
    path, and so does the direct mode."""
    if scratch[i, SC_ANCHOR] < 0.0:  # ANCHOR_DIRECT: the reference evaluation
        return _wave_forces_general(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, fx, fy, fn)
    L, B = vp[i, VP_LENGTH], vp[i, VP_HULL_BEAM]
    nh, s = vp[i, VP_HULLS], 0.5 * vp[i, VP_HULL_SPACING]
    cb = nh * vp[i, VP_CB]
    wt = _wave_terms()  # not the scratch row: a loop writing into an array it reads is not vectorised
    if slot == 0:  # the step's start: the kept sin/cos (the loops differ only in where those come from)
        for j in range(NW):
            w, q = DP_WAVE + j, SC_WAVE + j
            kcb, ksb = dp[i, w + W_KC * NW], dp[i, w + W_KS * NW]
            kx, ky = _body_wavenumber(kcb, ksb, cpsi, spsi)
            _wave_component(
                wt, j, cb * dp[i, w + W_P * NW], dp[i, w + W_QK * NW], L, B, kx, ky, 0.5 * L * kx, 0.5 * B * ky,
                scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW], scratch[i, q + S_SHY * NW],
                scratch[i, q + S_CHY * NW], scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW],
            )  # fmt: skip
    else:
        tt, dx, dy = t - scratch[i, SC_T0], x - scratch[i, SC_T0 + 1], y - scratch[i, SC_T0 + 2]
        far = 0  # rotations beyond the series' range (or NaN)
        for j in range(NW):
            w, q = DP_WAVE + j, SC_WAVE + j
            kcb, ksb = dp[i, w + W_KC * NW], dp[i, w + W_KS * NW]
            kx, ky = _body_wavenumber(kcb, ksb, cpsi, spsi)
            hx, hy = 0.5 * L * kx, 0.5 * B * ky
            z1 = hx - scratch[i, q + S_HX * NW]
            z2 = hy - scratch[i, q + S_HY * NW]
            z3 = _phase_advance(dp[i, w + W_OM * NW], kcb, ksb, tt, dx, dy)
            far += (not abs(z1) <= 0.125) + (not abs(z2) <= 0.125) + (not abs(z3) <= PHASE_FAST)
            sd, cd = _sincos_series(z1)  # heading increments: tiny
            shx, chx = _rotate(scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW], sd, cd)
            sd, cd = _sincos_series(z2)
            shy, chy = _rotate(scratch[i, q + S_SHY * NW], scratch[i, q + S_CHY * NW], sd, cd)
            sd, cd = _sincos_long(z3)  # the phase increments: ω 2h − k·Δx, up to PHASE_FAST
            sth, cth = _rotate(scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW], sd, cd)
            P, qk = cb * dp[i, w + W_P * NW], dp[i, w + W_QK * NW]
            _wave_component(wt, j, P, qk, L, B, kx, ky, hx, hy, shx, chx, shy, chy, sth, cth)
        if far:
            return _wave_forces_general(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, fx, fy, fn)
    if s != 0.0:  # twin hulls: the general path's factor (sincos_small of |k_y s|, small for any wave felt)
        for j in range(NW):
            ss, cs = sincos_small(wt[WT_KY * NW + j] * s)
            ax = wt[WT_AX * NW + j]
            wt[WT_AN * NW + j] = wt[WT_AN * NW + j] * cs + ax * s * ss
            wt[WT_AX * NW + j] = ax * cs
            wt[WT_AY * NW + j] *= cs
    xd = 0.0
    yd = 0.0
    for j in range(NW):  # the general path's order of summation
        fx += wt[WT_AX * NW + j] * wt[WT_STH * NW + j]
        fy += wt[WT_AY * NW + j] * wt[WT_STH * NW + j]
        fn += wt[WT_AN * NW + j] * wt[WT_CTH * NW + j]
        xd += wt[WT_XD * NW + j]
        yd += wt[WT_YD * NW + j]
    fx += nh * B * xd
    fy += L * yd
    return fx, fy, fn


@called_row  # called, not inlined: inlined into every stage and kernel it made the first compile ~3× longer
def _wave_forces_general(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, fx, fy, fn):
    """(fx, fy, fn) plus the Froude-Krylov and drift forces of the waves (see :func:`env_forces_at`); any stage
    rotation (:func:`_wave_forces_at` computes the same numbers faster when they are all small)."""
    # Froude–Krylov force of each wave component on the hull, −∮ p n dS = ρ ∫_V ∂u/∂t dV (linear waves; Faltinsen
    # 1990, *Sea Loads on Ships and Offshore Structures*, §3, Froude–Krylov part only; no diffraction, no
    # radiation). The integral is taken over each hull's box L × b × T (b the beam of one hull) and scaled by the
    # block coefficient C_b = ∇/(n L b T), so that in long waves it is ρ ∇ times the water-particle acceleration
    # (docs/physics.md §5). For an incident component η = a cos θ, θ = ωt − k(x cos β + y sin β) + φ, μ = β − ψ,
    # one box centred on the body origin gets
    #   X₁ = −2 P b sin(h_x) sinc(h_y) sin θ,   Y₁ = −2 P L sin(h_y) sinc(h_x) sin θ,
    #   N₁ =  P [b² sin(h_x) sinc′(h_y) − L² sin(h_y) sinc′(h_x)] cos θ,
    # P = ρ g a (1 − e^{−kT})/k, h_x = ½ k L cos μ, h_y = ½ k b sin μ. Two hulls at y = ±s see the phases θ ∓ k_y s,
    # k_y = k sin μ, so their sum is 2 cos(k_y s) (X₁, Y₁, N₁) plus the moment of their opposite surge forces about
    # the centre line, −4 P b s sin(h_x) sinc(h_y) sin(k_y s) cos θ (n hulls: n cos(k_y s), −2 n P b s ...; s = 0
    # for a monohull). Mean drift of a wall-sided hull (Maruo; Faltinsen 1990, §5): q = ½ ρ g a² R²,
    # R² = 1 − e^{−2kT}, on each face's projected length, X̄ = Σ q n b cos μ |cos μ| (the n bows),
    # Ȳ = Σ q L sin μ |sin μ| (the weather hull's side; the lee hull of a catamaran is taken as sheltered),
    # pushing along the wave direction.
    # Every factor is evaluated at this stage's heading, time and position: the angles stored at the
    # step's start (slot 0) are rotated by the stage's small increments (sincos_small for the heading's: its series
    # is exact to half an ulp up to 1/8, and it takes sincos_near beyond; sincos_near for the phase's).
    # In the direct mode (a row's countdown at ANCHOR_DIRECT: the reference the tests compare with) every sin/cos is
    # libm's of the stage's own angle and sinc by _sinc_dsinc, the formulas as written above.
    direct = scratch[i, SC_ANCHOR] < 0.0
    L, B = vp[i, VP_LENGTH], vp[i, VP_HULL_BEAM]
    nh, s = vp[i, VP_HULLS], 0.5 * vp[i, VP_HULL_SPACING]
    cb = nh * vp[i, VP_CB]  # n C_b: n boxes, each holding C_b of its volume (exactly 1 for a legacy full box)
    tt, dx, dy = t - scratch[i, SC_T0], x - scratch[i, SC_T0 + 1], y - scratch[i, SC_T0 + 2]
    xd = 0.0
    yd = 0.0
    for j in range(NW):
        w, q = DP_WAVE + j, SC_WAVE + j
        P, qk = cb * dp[i, w + W_P * NW], dp[i, w + W_QK * NW]
        kcb, ksb = dp[i, w + W_KC * NW], dp[i, w + W_KS * NW]
        kx, ky = _body_wavenumber(kcb, ksb, cpsi, spsi)  # k cos μ, k sin μ
        hx, hy = 0.5 * L * kx, 0.5 * B * ky
        if direct:
            th = _phase_advance(dp[i, w + W_OM * NW], kcb, ksb, t, x, y) + dp[i, w + W_PH * NW]
            shx, chx = math.sin(hx), math.cos(hx)
            shy, chy = math.sin(hy), math.cos(hy)
            sth, cth = math.sin(th), math.cos(th)
            sinc_x, dsinc_x = _sinc_dsinc(hx, shx, chx)
            sinc_y, dsinc_y = _sinc_dsinc(hy, shy, chy)
        else:
            shx, chx = scratch[i, q + S_SHX * NW], scratch[i, q + S_CHX * NW]
            shy, chy = scratch[i, q + S_SHY * NW], scratch[i, q + S_CHY * NW]
            sth, cth = scratch[i, q + S_STH * NW], scratch[i, q + S_CTH * NW]
            if slot != 0:
                sd, cd = sincos_small(hx - scratch[i, q + S_HX * NW])
                shx, chx = _rotate(shx, chx, sd, cd)
                sd, cd = sincos_small(hy - scratch[i, q + S_HY * NW])
                shy, chy = _rotate(shy, chy, sd, cd)
                sd, cd = sincos_near(_phase_advance(dp[i, w + W_OM * NW], kcb, ksb, tt, dx, dy))
                sth, cth = _rotate(sth, cth, sd, cd)
            sinc_x, dsinc_x, sinc_y, dsinc_y = _sinc_dsinc_pair(hx, shx, chx, hy, shy, chy)
        ax = -2.0 * P * B * shx * sinc_y  # X₁ / sin θ
        ay = -2.0 * P * L * shy * sinc_x  # Y₁ / sin θ
        an = P * (B * B * shx * dsinc_y - L * L * shy * dsinc_x)  # N₁ / cos θ
        if s != 0.0:  # twin hulls: |k_y s| ≤ k s is small for any wave the hull feels (series, no libm)
            ss, cs = (math.sin(ky * s), math.cos(ky * s)) if direct else sincos_small(ky * s)
            an = an * cs + ax * s * ss  # ax s sin(k_y s) = −2 P b s sin(h_x) sinc(h_y) sin(k_y s)
            ax *= cs
            ay *= cs
        fx += ax * sth
        fy += ay * sth
        fn += an * cth
        xd += qk * kx * abs(kx)  # q cos μ |cos μ|
        yd += qk * ky * abs(ky)
    fx += nh * B * xd
    fy += L * yd
    return fx, fy, fn


@inline_row
def env_forces_at(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, u, v):
    """Body-frame environmental forces (X [N], Y [N], N [N·m]) and body-frame current (u_c, v_c) [m/s] on
    row i at a stage of the step prepared by :func:`prepare_step`: time t [s] (``slot`` 0, 1, 2 for
    t0, t0 + h, t0 + 2h), position (x, y) [m], heading as cos ψ, sin ψ, velocity (u, v) [m/s]."""
    c = SC_SERIES + NSERIES * slot
    fx, fy, fn = scratch[i, c], scratch[i, c + 1], scratch[i, c + 2]
    vcx, vcy, vwx, vwy = scratch[i, c + 3], scratch[i, c + 4], scratch[i, c + 5], scratch[i, c + 6]
    uc = 0.0
    vc = 0.0
    if dp[i, DP_CUR_ON] != 0.0:
        # The current enters the dynamics through ν_r = ν − ν_c, ν_c = R(ψ)ᵀ V_c (body frame).
        uc = cpsi * vcx + spsi * vcy
        vc = -spsi * vcx + cpsi * vcy
    if dp[i, DP_WIND_ON] != 0.0:
        # τ_wind = ½ ρ_a V_rw² (C_X A_FW, C_Y A_LW, C_N A_LW L_oa) with C_X = −c_x cos γ, C_Y = c_y sin γ,
        # C_N = c_n sin 2γ and γ = −atan2(v_rw, u_rw) (Fossen 2021, §10.1). Written without atan2:
        # V_rw² cos γ = V_rw u_rw, V_rw² sin γ = −V_rw v_rw, V_rw² sin 2γ = −2 u_rw v_rw.
        o = DP_WIND
        urw = u - (cpsi * vwx + spsi * vwy)
        vrw = v - (-spsi * vwx + cpsi * vwy)
        vrel = math.sqrt(urw * urw + vrw * vrw)
        half_rho = dp[i, o + 5]
        fx += -half_rho * dp[i, o + 2] * vp[i, VP_AFW] * vrel * urw
        fy += -half_rho * dp[i, o + 3] * vp[i, VP_ALW] * vrel * vrw
        fn += -2.0 * half_rho * dp[i, o + 4] * vp[i, VP_ALW] * vp[i, VP_LENGTH] * urw * vrw
    if WAVES and dp[i, DP_WAVE_ON] != 0.0:
        fx, fy, fn = _wave_forces_at(dp, scratch, vp, i, t, slot, x, y, cpsi, spsi, fx, fy, fn)
    return fx, fy, fn, uc, vc


@inline_row
def env_forces(dp, scratch, vp, i, t, x, y, psi, u, v):
    """Body-frame environmental forces (X [N], Y [N], N [N·m]) and body-frame current (u_c, v_c) [m/s] on
    row i at time t [s] and state (x, y [m], ψ [rad], u, v [m/s]): a single evaluation."""
    prepare_step(dp, scratch, vp, i, t, 0.0, x, y, psi)
    return env_forces_at(dp, scratch, vp, i, t, 0, x, y, math.cos(psi), math.sin(psi), u, v)


# The calm builds: the same code with the wave branches pruned (see :data:`WAVES`).
prepare_step_calm = called_row(renamed(python_body(prepare_step), "_calm", WAVES=False))
env_forces_at_calm = inline_row(renamed(python_body(env_forces_at), "_calm", WAVES=False))
