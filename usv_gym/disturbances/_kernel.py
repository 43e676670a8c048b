"""Compiled evaluation of every environmental disturbance, at any time and vessel state.

All disturbances are realised at reset as closed-form functions of (t, η, ν): sums of sinusoids
whose amplitudes, frequencies and phases were drawn from the env's generator. The dynamics kernel
can therefore evaluate them at the RK4 stage times exactly, and a batch of one equals any row of a
batch of thousands. Parameters are packed in a float64 vector (layout ``DP_*`` below).
"""

from __future__ import annotations

import math

from numba import njit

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
# waves: NW × (P [N/m], ω [rad/s], k [rad/m], β [rad, toward], φ [rad], q_drift [N/m²], k cos β, k sin β)
WAVE_FIELDS = 8
NW = 16
DP_WAVE = DP_WIND + 6 + 3 * NG
NDP = DP_WAVE + WAVE_FIELDS * NW
# per-step scratch: NW × (A_X, A_Y, A_N) frozen hull transfer functions + mean drift (X, Y, N)
ENV_SCRATCH = 3 * NW + 3

# indices into the packed vessel vector (duplicated from dynamics to avoid an import cycle)
_VP_LENGTH, _VP_BEAM, _VP_AFW, _VP_ALW = 32, 33, 35, 36


@njit(cache=True, error_model="numpy", inline="always")
def _sinc(z):
    if abs(z) < 1e-4:
        return 1.0 - z * z / 6.0
    return math.sin(z) / z


@njit(cache=True, error_model="numpy", inline="always")
def _dsinc(z):
    """d/dz (sin z / z)."""
    if abs(z) < 1e-3:
        return -z / 3.0 + z * z * z / 30.0
    return (z * math.cos(z) - math.sin(z)) / (z * z)


@njit(cache=True, error_model="numpy", inline="always")
def freeze_wave_rao(dp, scratch, vp, psi, i):
    """Froude–Krylov force transfer functions of a box hull (L × B × T) for each wave component.

    For an incident component η = a cos θ0, θ0 = ωt − k(x cos β + y sin β) + φ, and μ = β − ψ,
    integrating the linear dynamic pressure ρ g a e^{kz} over the hull's vertical faces gives
    (Faltinsen 1990, *Sea Loads on Ships and Offshore Structures*, §3, Froude–Krylov part only):

        X = −2 P B sin(k_x L/2) sinc(k_y B/2) sin θ0
        Y = −2 P L sin(k_y B/2) sinc(k_x L/2) sin θ0
        N =  P [B² sin(k_x L/2) sinc′(k_y B/2) − L² sin(k_y B/2) sinc′(k_x L/2)] cos θ0

    with P = ρ g a (1 − e^{−kT})/k, k_x = k cos μ, k_y = k sin μ. The heading-dependent factors are
    frozen at ψ_k for one step (ψ changes by |r|·dt ≲ 0.6° per step); the phases θ0 still follow the
    RK4 stage times and positions, so the encounter frequency is exact. The mean drift force of a
    wall-sided hull is ½ρ g a² R(k) per metre of projected length, pushing along the wave direction.
    """
    if dp[i, DP_WAVE_ON] == 0.0:
        return
    L, B = vp[i, _VP_LENGTH], vp[i, _VP_BEAM]
    xd = 0.0
    yd = 0.0
    for j in range(NW):
        o = DP_WAVE + WAVE_FIELDS * j
        P, k, beta, qd = dp[i, o], dp[i, o + 2], dp[i, o + 3], dp[i, o + 5]
        mu = beta - psi
        cm, sm = math.cos(mu), math.sin(mu)
        hx, hy = 0.5 * k * cm * L, 0.5 * k * sm * B
        shx, shy = math.sin(hx), math.sin(hy)
        scratch[i, 3 * j] = -2.0 * P * B * shx * _sinc(hy)
        scratch[i, 3 * j + 1] = -2.0 * P * L * shy * _sinc(hx)
        scratch[i, 3 * j + 2] = P * (B * B * shx * _dsinc(hy) - L * L * shy * _dsinc(hx))
        xd += qd * B * cm * abs(cm)
        yd += qd * L * sm * abs(sm)
    scratch[i, 3 * NW] = xd
    scratch[i, 3 * NW + 1] = yd
    scratch[i, 3 * NW + 2] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def env_series(dp, i, t):
    """The parts of row i's disturbances that depend on time only, at t [s].

    Returns (X, Y, N) of the paper-style sinusoids [N, N, N·m], the current's speed V_c [m/s] and
    direction β_c [rad], and the wind speed V_w [m/s] (mean plus gusts); zeros for parts that are off.
    RK4 evaluates these once per distinct stage time (t, t + dt/2, t + dt), not once per stage.
    """
    sx = 0.0
    sy = 0.0
    sn = 0.0
    if dp[i, DP_SIN_ON] != 0.0:
        # Paper Section 4: τw(t) = A (sin ω1 t + cos ω2 t) per channel, written as Σ A sin(ω t + φ).
        for ch in range(3):
            acc = 0.0
            for j in range(NS):
                o = DP_SIN + (ch * NS + j) * 3
                acc += dp[i, o] * math.sin(dp[i, o + 1] * t + dp[i, o + 2])
            if ch == 0:
                sx += acc
            elif ch == 1:
                sy += acc
            else:
                sn += acc
    vcur = 0.0
    bcur = 0.0
    if dp[i, DP_CUR_ON] != 0.0:
        # Slowly varying current: spectral realisation of a first-order Gauss–Markov process
        # (Fossen 2021, §8.3), V_c kept within [V_min, V_max].
        o = DP_CUR
        vcur = dp[i, o]
        bcur = dp[i, o + 1]
        for j in range(NC):
            q = o + 4 + 3 * j
            vcur += dp[i, q] * math.sin(dp[i, q + 1] * t + dp[i, q + 2])
            q2 = o + 4 + 3 * NC + 3 * j
            bcur += dp[i, q2] * math.sin(dp[i, q2 + 1] * t + dp[i, q2 + 2])
        vcur = min(max(vcur, dp[i, o + 2]), dp[i, o + 3])
    vw = 0.0
    if dp[i, DP_WIND_ON] != 0.0:
        o = DP_WIND
        vw = dp[i, o]
        for j in range(NG):
            q = o + 6 + 3 * j
            vw += dp[i, q] * math.sin(dp[i, q + 1] * t + dp[i, q + 2])
        vw = max(vw, 0.0)
    return sx, sy, sn, vcur, bcur, vw


@njit(cache=True, error_model="numpy", inline="always")
def env_forces_at(dp, scratch, vp, i, t, series, x, y, psi, u, v, r):
    """:func:`env_forces` with the time-only parts given: ``series = env_series(dp, i, t)``."""
    fx, fy, fn, vcur, bcur, vw = series
    uc = 0.0
    vc = 0.0
    if dp[i, DP_CUR_ON] != 0.0:
        # The current enters the dynamics through ν_r = ν − ν_c (body frame).
        uc = vcur * math.cos(bcur - psi)
        vc = vcur * math.sin(bcur - psi)
    if dp[i, DP_WIND_ON] != 0.0:
        # τ_wind = ½ ρ_a V_rw² (C_X A_FW, C_Y A_LW, C_N A_LW L_oa) with C_X = −c_x cos γ, C_Y = c_y sin γ,
        # C_N = c_n sin 2γ and γ = −atan2(v_rw, u_rw) (Fossen 2021, §10.1). Written without atan2:
        # V_rw² cos γ = V_rw u_rw, V_rw² sin γ = −V_rw v_rw, V_rw² sin 2γ = −2 u_rw v_rw.
        o = DP_WIND
        bw = dp[i, o + 1]
        urw = u - vw * math.cos(bw - psi)
        vrw = v - vw * math.sin(bw - psi)
        vrel = math.sqrt(urw * urw + vrw * vrw)
        half_rho = dp[i, o + 5]
        fx += -half_rho * dp[i, o + 2] * vp[i, _VP_AFW] * vrel * urw
        fy += -half_rho * dp[i, o + 3] * vp[i, _VP_ALW] * vrel * vrw
        fn += -2.0 * half_rho * dp[i, o + 4] * vp[i, _VP_ALW] * vp[i, _VP_LENGTH] * urw * vrw
    if dp[i, DP_WAVE_ON] != 0.0:
        for j in range(NW):
            o = DP_WAVE + WAVE_FIELDS * j
            th = dp[i, o + 1] * t - (dp[i, o + 6] * x + dp[i, o + 7] * y) + dp[i, o + 4]
            sth, cth = math.sin(th), math.cos(th)
            fx += scratch[i, 3 * j] * sth
            fy += scratch[i, 3 * j + 1] * sth
            fn += scratch[i, 3 * j + 2] * cth
        fx += scratch[i, 3 * NW]
        fy += scratch[i, 3 * NW + 1]
        fn += scratch[i, 3 * NW + 2]
    return fx, fy, fn, uc, vc


@njit(cache=True, error_model="numpy", inline="always")
def env_forces(dp, scratch, vp, i, t, x, y, psi, u, v, r):
    """Body-frame environmental forces (X [N], Y [N], N [N·m]) and body-frame current (u_c, v_c) [m/s] on row i."""
    return env_forces_at(dp, scratch, vp, i, t, env_series(dp, i, t), x, y, psi, u, v, r)
