"""The hydrodynamic force terms of the 3-DOF model, each written once.

Each term is one numba function on scalars, inlined into every kernel that uses it (the plant's
:func:`usv_gym.dynamics.derivatives_at`, the controllers' row laws and the observer) and called as plain
Python (:func:`usv_gym._numba.python_body`) by :class:`~usv_gym.vessels.VesselParams` (matrices, calm-water balance).
Equation numbers: Fossen (2021), *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.;
the damping law of Skjetne, Smogeli & Fossen (2004), eq. 5; the paper's model, its eq. (2). Signs:
C(ν)ν and D(ν)ν are the terms on the left of M ν̇ + C(ν)ν + D(ν)ν = τ (docs/models.md).

The expressions keep the operation order of the code they replaced, so that every kernel's result is
unchanged to the last bit.
"""

from __future__ import annotations

from ._numba import inline_row

__all__ = ["coriolis_force", "damping_force", "damping_matrix", "diagonal_coriolis_damping"]


@inline_row
def damping_matrix(X_u, X_uu, X_uuu, Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr, N_v, N_vv, N_rv, N_r, N_vr, N_rr, u, v, r):
    """The non-zero entries (d11, d22, d23, d32, d33) of the damping matrix at ν = (u, v, r) (Skjetne et al.
    2004, eq. 5; SNAME coefficients ≤ 0 for a stable hull, so d11, d22, d33 ≥ 0):

        D(ν) = −[[X_u + X_|u|u |u| + X_uuu u², 0, 0],
                 [0, Y_v + Y_|v|v |v| + Y_|r|v |r|, Y_r + Y_|v|r |v| + Y_|r|r |r|],
                 [0, N_v + N_|v|v |v| + N_|r|v |r|, N_r + N_|v|r |v| + N_|r|r |r|]]
    """
    au, av, ar = abs(u), abs(v), abs(r)
    return (
        -(X_u + X_uu * au + X_uuu * u * u),
        -(Y_v + Y_vv * av + Y_rv * ar),
        -(Y_r + Y_vr * av + Y_rr * ar),
        -(N_v + N_vv * av + N_rv * ar),
        -(N_r + N_vr * av + N_rr * ar),
    )


@inline_row
def damping_force(X_u, X_uu, X_uuu, Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr, N_v, N_vv, N_rv, N_r, N_vr, N_rr, u, v, r):
    """D(ν)ν [N, N, N·m] (Skjetne et al. 2004, eq. 5; linear for the paper vessel), from :func:`damping_matrix`."""
    d11, d22, d23, d32, d33 = damping_matrix(
        X_u, X_uu, X_uuu, Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr, N_v, N_vv, N_rv, N_r, N_vr, N_rr, u, v, r
    )
    return d11 * u, d22 * v + d23 * r, d32 * v + d33 * r


@inline_row
def coriolis_force(m11, m22, m23, u, v, r):
    """C(ν)ν [N, N, N·m] for the lumped M = M_RB + M_A: C_RB (Fossen 2021, eq. 6.43 reduced to 3-DOF) plus
    C_A (eq. 6.55 reduced to surge–sway–yaw, symmetrised M_A), with M11, M22 [kg] and the symmetrised
    M23 = m x_g − ½(Y_ṙ + N_v̇) [kg·m]:

        C(ν)ν = (−(M22 v + M23 r) r,  M11 u r,  (M22 v + M23 r) u − M11 u v).

    With diagonal M it is the paper's eq. (2), C(ν)ν = (−m22 v r, m11 u r, (m22 − m11) u v)."""
    a = m22 * v + m23 * r
    b = m11 * u
    return -a * r, b * r, a * u - b * v


@inline_row
def diagonal_coriolis_damping(m11, m22, d11, d22, d33, u, v, r):
    """The controllers' nominal model (the paper's eq. 2: diagonal M = diag(m11, m22, m33), linear damping
    D = diag(d11, d22, d33)): its C(ν)ν and D ν, per channel, as (Cu, Cv, Cr [N, N, N·m], Du, Dv, Dr).

        C(ν)ν = (−m22 v r, m11 u r, (m22 − m11) u v),   D ν = (d11 u, d22 v, d33 r)

    A model-based law cancels them (τ = m α̇ + C(ν)ν + D ν − …); the observer's model is m ν̇ = f(ν) + τ + d
    with f(ν) = −C(ν)ν − D ν. Returned apart, not summed, so that each user keeps its own operation order.
    """
    return -m22 * v * r, m11 * u * r, (m22 - m11) * u * v, d11 * u, d22 * v, d33 * r
