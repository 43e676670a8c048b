"""The 3-DOF equations of motion and the RK4 step: the one place they are written.

State X = (η, ν) = (x [m], y [m], ψ [rad], u [m/s], v [m/s], r [rad/s]); input τ = (τu [N], 0, τr [N·m])
(no sway actuator). Fossen (2021), *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.:

    η̇ = R(ψ) ν                                                                    (eq. 2.40, 3-DOF)
    M_RB ν̇ + C_RB(ν) ν + M_A ν̇_r + C_A(ν_r) ν_r + D(ν_r) ν_r = τ + τ_wind + τ_wave   (§10.3, eq. 10.x)
    ν_r = ν − ν_c,  ν_c = R(ψ)ᵀ V_c = (u_c, v_c, 0),  ν̇_c = (r v_c, −r u_c, 0)       (irrotational current)

For a physical rigid body (m11_rb = m22_rb = m, m23_rb = m x_g) the rigid-body part is Galilean
invariant, M_RB ν̇_c + C_RB(ν)ν − C_RB(ν_r)ν_r = 0 (Fossen 2021, Property 10.1), so the equation is
exactly

    M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r = τ + τ_wind + τ_wave,   ν̇ = ν̇_r + ν̇_c,   M = M_RB + M_A, C = C_RB + C_A,

which is what the kernel integrates. It needs only the lumped M (how it splits into M_RB and M_A does
not enter), and in a constant current the motion relative to the water is the calm-water motion. In
calm water (ν_c = 0) with diagonal M it is the paper's eq. (2) exactly. The slowly varying current's
own acceleration R(ψ)ᵀ V̇_c is neglected (Fossen 2021, §10.3: V̇_c ≈ 0); see docs/physics.md.

Everything here is a numba kernel over a batch axis, so the single env (a batch of one), the vector
env, the controllers' evaluation loops and the tests all run the same compiled code. The per-vessel
parameters are packed into a float64 vector by :func:`~usv_gym.layout.pack_vessel` (layout ``VP_*``,
generated from the fields of ``VesselParams``); the force terms C(ν)ν and D(ν)ν are in :mod:`usv_gym.forces`.
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import called_row, compiled, inline_row, python_body, renamed
from .disturbances._kernel import (
    ENV_SCRATCH,
    NDP,
    SC_ANCHOR,
    SC_PSI,
    _rotate,
    env_forces_at,
    env_forces_at_calm,
    kept_sincos,
    prepare_step,
    prepare_step_calm,
    sincos_small,
)
from .forces import coriolis_force, damping_force
from .layout import (
    NVP,
    VP_M11,
    VP_M22,
    VP_M23,
    VP_M32,
    VP_MINV,
    VP_N_R,
    VP_N_RR,
    VP_N_RV,
    VP_N_V,
    VP_N_VR,
    VP_N_VV,
    VP_TAUMAX_R,
    VP_TAUMAX_U,
    VP_X_U,
    VP_X_UU,
    VP_X_UUU,
    VP_Y_R,
    VP_Y_RR,
    VP_Y_RV,
    VP_Y_V,
    VP_Y_VR,
    VP_Y_VV,
    pack_vessel,
)
from .vessels import VesselParams

__all__ = [
    "NVP",
    "VP_TAUMAX_R",
    "VP_TAUMAX_U",
    "pack_vessel",
    "derivatives",
    "derivatives_at",
    "rk4_batch",
    "rk4_row",
    "state_derivative",
    "rk4_step",
]


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _damping_force(vp, i, u, v, r):
    """D(ν)ν [N, N, N·m] of vessel i (:func:`usv_gym.forces.damping_force`)."""
    return damping_force(
        vp[i, VP_X_U], vp[i, VP_X_UU], vp[i, VP_X_UUU],
        vp[i, VP_Y_V], vp[i, VP_Y_VV], vp[i, VP_Y_RV], vp[i, VP_Y_R], vp[i, VP_Y_VR], vp[i, VP_Y_RR],
        vp[i, VP_N_V], vp[i, VP_N_VV], vp[i, VP_N_RV], vp[i, VP_N_R], vp[i, VP_N_VR], vp[i, VP_N_RR],
        u, v, r,
    )  # fmt: skip


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _coriolis_force(vp, i, u, v, r):
    """C(ν)ν [N, N, N·m] of vessel i for the lumped M (:func:`usv_gym.forces.coriolis_force`)."""
    return coriolis_force(vp[i, VP_M11], vp[i, VP_M22], vp[i, VP_M23], u, v, r)


@called_row  # a leaf: LLVM inlines it, numba need not copy its IR into every caller
def _diagonal_linear(vp, i):
    """Whether vessel i has a diagonal M and linear, uncoupled damping (the paper's eq. 2 model): every coefficient
    that :func:`_forces` drops for it is exactly 0 (a NaN in any of them: False, the general terms; a NaN in a kept one
    gives NaN on either path)."""
    m = VP_MINV
    z = abs(vp[i, m + 1]) + abs(vp[i, m + 2]) + abs(vp[i, m + 3]) + abs(vp[i, m + 5]) + abs(vp[i, m + 6])
    z += abs(vp[i, m + 7]) + abs(vp[i, VP_M23]) + abs(vp[i, VP_X_UU]) + abs(vp[i, VP_X_UUU])
    z += abs(vp[i, VP_Y_VV]) + abs(vp[i, VP_Y_RV]) + abs(vp[i, VP_Y_R]) + abs(vp[i, VP_Y_VR]) + abs(vp[i, VP_Y_RR])
    z += abs(vp[i, VP_N_V]) + abs(vp[i, VP_N_VV]) + abs(vp[i, VP_N_RV]) + abs(vp[i, VP_N_VR]) + abs(vp[i, VP_N_RR])
    return z == 0.0


@inline_row
def _forces(vp, i, lin, u, v, r):
    """C(ν)ν and D(ν)ν of vessel i, (C_x, C_y, C_n, D_x, D_y, D_n) [N, N, N·m]. With ``lin``
    (:func:`_diagonal_linear`) the same expressions with their zero coefficients left out: the same numbers for
    finite ν (up to the sign of a zero), a quarter of the operations."""
    if lin:
        a = vp[i, VP_M22] * v  # M22 v + M23 r with M23 = 0 (usv_gym.forces.coriolis_force)
        b = vp[i, VP_M11] * u
        # d11 u, d22 v + d23 r, d32 v + d33 r with d11 = −X_u, d22 = −Y_v, d33 = −N_r, d23 = d32 = 0 (damping_matrix)
        return -a * r, b * r, a * u - b * v, -vp[i, VP_X_U] * u, -vp[i, VP_Y_V] * v, -vp[i, VP_N_R] * r
    c_x, c_y, c_n = _coriolis_force(vp, i, u, v, r)
    d_x, d_y, d_n = _damping_force(vp, i, u, v, r)
    return c_x, c_y, c_n, d_x, d_y, d_n


@inline_row
def derivatives(vp, dp, scratch, i, t, x, y, psi, u, v, r, tau_u, tau_r):
    """Ẋ = f(t, X, τ) for vessel i of the packed arrays; also returns the equivalent environmental force.

    Returns (ẋ, ẏ, ψ̇, u̇, v̇, ṙ, τenv_X, τenv_Y, τenv_N). The environmental force is the sum of the
    applied disturbance forces (sinusoid, wind, waves) and the force-equivalent of the current
    (the change in C_A and D caused by ν_r ≠ ν): exactly what an ideal observer would estimate.
    A single evaluation; inside a step, RK4 calls :func:`derivatives_at` on the prepared step.
    """
    prepare_step(dp, scratch, vp, i, t, 0.0, x, y, psi)
    c, s = math.cos(psi), math.sin(psi)
    return derivatives_at(vp, dp, scratch, i, t, 0, x, y, c, s, u, v, r, tau_u, tau_r, _diagonal_linear(vp, i))


@inline_row
def derivatives_at(vp, dp, scratch, i, t, slot, x, y, c, s, u, v, r, tau_u, tau_r, lin):
    """:func:`derivatives` at a stage of a step prepared by
    :func:`~usv_gym.disturbances._kernel.prepare_step` (``slot`` 0, 1, 2 = t0, t0 + h, t0 + 2h), with the heading
    given as c = cos ψ, s = sin ψ, and ``lin`` = :func:`_diagonal_linear` of the vessel."""
    fx_env, fy_env, fn_env, uc, vc = env_forces_at(dp, scratch, vp, i, t, slot, x, y, c, s, u, v)
    ur, vr_ = u - uc, v - vc  # ν_r (r_r = r: the current is irrotational)
    # M ν̇_r = τ + τ_env − C(ν_r)ν_r − D(ν_r)ν_r (module docstring; Fossen 2021, §10.3)
    c_x, c_y, c_n, d_x, d_y, d_n = _forces(vp, i, lin, ur, vr_, r)
    f1 = tau_u - c_x - d_x + fx_env
    f2 = -c_y - d_y + fy_env
    f3 = tau_r - c_n - d_n + fn_env
    m = VP_MINV
    if lin:  # diagonal M⁻¹: the off-diagonal products are exact zeros
        du, dv, dr = vp[i, m + 0] * f1, vp[i, m + 4] * f2, vp[i, m + 8] * f3
    else:
        du = vp[i, m + 0] * f1 + vp[i, m + 1] * f2 + vp[i, m + 2] * f3
        dv = vp[i, m + 3] * f1 + vp[i, m + 4] * f2 + vp[i, m + 5] * f3
        dr = vp[i, m + 6] * f1 + vp[i, m + 7] * f2 + vp[i, m + 8] * f3
    if uc != 0.0 or vc != 0.0:
        # ν̇ = ν̇_r + ν̇_c with ν̇_c = (r v_c, −r u_c, 0) for a current fixed in the earth frame.
        du += r * vc
        dv -= r * uc
        # Report the current as the force a model in ground velocity would need:
        # τ_cur = M ν̇_c + [C(ν)ν + D(ν)ν] − [C(ν_r)ν_r + D(ν_r)ν_r].
        c0_x, c0_y, c0_n, d0_x, d0_y, d0_n = _forces(vp, i, lin, u, v, r)
        fx_env += vp[i, VP_M11] * r * vc + c0_x + d0_x - c_x - d_x
        fy_env += -vp[i, VP_M22] * r * uc + c0_y + d0_y - c_y - d_y
        fn_env += -vp[i, VP_M32] * r * uc + c0_n + d0_n - c_n - d_n
    # η̇ = R(ψ)ν (paper eq. 2; Fossen 2021, eq. 2.40)
    return u * c - v * s, u * s + v * c, r, du, dv, dr, fx_env, fy_env, fn_env


@inline_row
def rk4_row(state, tau, t, dt, vp, dp, scratch, tau_env, i):
    """One classical RK4 step of length dt [s] for row i of the batch arrays, in place.

    τ is held over the step (zero-order hold); disturbances are evaluated at the stage times
    t, t + dt/2, t + dt/2, t + dt (the time-only parts once per distinct time, see ``prepare_step``).
    ``tau_env`` row i receives the RK4-weighted mean of the environmental force over the step (the
    force the vessel actually felt). If the new state is not finite the row is left unchanged
    and False is returned. (Rows are addressed by index, not as views, so that threads never touch
    shared reference counts.)
    """
    h2, h6 = 0.5 * dt, dt / 6.0
    x0, y0, s0, u0, v0, r0 = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
    tu, tr = tau[i, 0], tau[i, 1]
    # wave transfer functions at ψ_k, wave phases at X_k, time-only parts at t, t + dt/2 (stages 2, 3), t + dt
    prepare_step(dp, scratch, vp, i, t, h2, x0, y0, s0)
    # Stage j evaluates f at X_k + c_j·h·k_{j−1} (c = 0, ½, ½, 1) and adds b_j·k_j (b = 1, 2, 2, 1) to the
    # sums of Σ b_j k_j. Written as a loop, not four copies, so that the compiled body stays small.
    kx = ky = ks = ku = kv = kr = 0.0  # k_{j−1}
    ax = ay = a_s = au = av = ar = ex = ey = en = 0.0  # Σ b_j k_j (state derivative, environmental force)
    sp0 = cp0 = 0.0
    direct = scratch[i, SC_ANCHOR] < 0.0  # the direct mode of the phase recurrences: every heading from libm
    lin = _diagonal_linear(vp, i)
    for j in range(4):
        c = 0.0 if j == 0 else (h2 if j < 3 else dt)
        slot = 0 if j == 0 else (1 if j < 3 else 2)
        psi = s0 + c * ks
        if j == 0:  # ψ_k: often evaluated already, by the last step's observation (kept_sincos)
            sp, cp = kept_sincos(scratch, i, SC_PSI, psi)
            sp0, cp0 = sp, cp
        elif direct:
            sp, cp = math.sin(psi), math.cos(psi)
        else:  # ψ_k + c k_ψ: ψ_k's sin/cos rotated by the stage's small increment (angle addition, no libm)
            sd, cd = sincos_small(c * ks)
            sp, cp = _rotate(sp0, cp0, sd, cd)
        kx, ky, ks, ku, kv, kr, fx, fy, fn = derivatives_at(
            vp, dp, scratch, i, t + c, slot, x0 + c * kx, y0 + c * ky, cp, sp, u0 + c * ku, v0 + c * kv,
            r0 + c * kr, tu, tr, lin,
        )  # fmt: skip
        b = 1.0 if j == 0 or j == 3 else 2.0
        ax, ay, a_s, au, av, ar = ax + b * kx, ay + b * ky, a_s + b * ks, au + b * ku, av + b * kv, ar + b * kr
        ex, ey, en = ex + b * fx, ey + b * fy, en + b * fn
    nx, ny, ns = x0 + h6 * ax, y0 + h6 * ay, s0 + h6 * a_s
    nu, nv, nr = u0 + h6 * au, v0 + h6 * av, r0 + h6 * ar
    tau_env[i, 0], tau_env[i, 1], tau_env[i, 2] = ex / 6.0, ey / 6.0, en / 6.0
    if not math.isfinite(nx + ny + ns + nu + nv + nr):
        return False
    state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5] = nx, ny, ns, nu, nv, nr
    return True


# The calm builds (no wave code compiled; see usv_gym.disturbances._kernel.WAVES): for rows without waves only.
derivatives_at_calm = inline_row(renamed(python_body(derivatives_at), "_calm", env_forces_at=env_forces_at_calm))
rk4_row_calm = inline_row(
    renamed(python_body(rk4_row), "_calm", prepare_step=prepare_step_calm, derivatives_at=derivatives_at_calm)
)


@compiled
def rk4_batch(state, tau, t, dt, vp, dp, out_tau_env):
    """:func:`rk4_row` for every row; returns a bool array, False where the step was not finite."""
    n = state.shape[0]
    ok = np.ones(n, dtype=np.bool_)
    scratch = np.zeros((n, ENV_SCRATCH))  # zeroed: its kept entries (SC_ROT, SC_PSI) must not start as garbage
    for i in range(n):
        ok[i] = rk4_row(state, tau, t[i], dt, vp, dp, scratch, out_tau_env, i)
    return ok


# ---- convenience wrappers for one vessel (tests, users); they call the kernels above --------------


def _as_dp(disturbance_params):
    if disturbance_params is None:
        return np.zeros(NDP)
    return np.asarray(disturbance_params, dtype=np.float64)


def state_derivative(vessel: VesselParams, state, tau, t: float = 0.0, disturbance_params=None) -> np.ndarray:
    """Ẋ (6,) for one vessel at state X (6,) under τ = (τu [N], τr [N·m]).

    ``disturbance_params`` is a packed vector from a disturbance's ``sample``/``params`` (None = calm).
    Returns the derivative only; see :func:`derivatives` for the environmental force as well.
    """
    vp = pack_vessel(vessel)
    dp = _as_dp(disturbance_params)
    scratch = np.zeros((1, ENV_SCRATCH))
    X = np.asarray(state, dtype=np.float64)
    out = derivatives(vp[None, :], dp[None, :], scratch, 0, float(t), *X, float(tau[0]), float(tau[1]))
    return np.array(out[:6])


def rk4_step(vessel: VesselParams, state, tau, t: float, dt: float, disturbance_params=None):
    """One RK4 step for one vessel. Returns (new state (6,), mean environmental force (3,))."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
    st = np.array(state, dtype=np.float64).reshape(1, 6)
    tau_env = np.zeros((1, 3))
    rk4_batch(
        st,
        np.array(tau, dtype=np.float64).reshape(1, 2),
        np.array([float(t)]),
        float(dt),
        pack_vessel(vessel)[None, :],
        _as_dp(disturbance_params)[None, :],
        tau_env,
    )
    return st[0], tau_env[0]
