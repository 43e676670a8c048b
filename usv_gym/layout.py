"""The packed vessel vector the kernels read, generated from :class:`~usv_gym.vessels.VesselParams`' fields.

One row ``vp[i]`` (float64, length :data:`NVP`) per vessel: first the derived entries the equations of
motion need (:data:`DERIVED`: M⁻¹ and the lumped inertias of C(ν)), then every numeric field of
``VesselParams`` in declaration order (a tuple field such as ``tau_max`` takes one entry per element).
The indices are computed here once from the dataclass, so a new coefficient moves the indices after it
and every reader (dynamics, disturbances, the simulator) follows: nothing is numbered by hand.

The ``VP_*`` names are plain module-level ints, which numba freezes into the kernels as constants (and
which the kernel-cache guard follows to this file and to ``vessels.py``). This module imports no kernel,
so the dynamics and the disturbance kernels both import it without an import cycle.
"""

from __future__ import annotations

import numpy as np

from .vessels import NUMERIC_FIELDS, VesselParams

__all__ = ["DERIVED", "FIELD_INDEX", "NVP", "layout", "pack_vessel"]

# Derived entries (name, width): M⁻¹ row-major [1/kg, ...]; the lumped M = M_RB + M_A entries M11, M22 [kg],
# the symmetrised M23 = m x_g − ½(Y_ṙ + N_v̇) [kg·m] used by C(ν_r) (Fossen 2021, eq. 6.55 for C_A) and
# M32 = m x_g − N_v̇ [kg·m] (row 3 of M) used for M ν̇_c in the reported current force; the block coefficient
# C_b = ∇/(n L b T) [-] that scales the wave kernel's box-hull Froude–Krylov integral to the displaced volume
# (VesselParams.wave_cb: the physical value unless wave_block_coefficient overrides it).
DERIVED: tuple[tuple[str, int], ...] = (("MINV", 9), ("M11", 1), ("M22", 1), ("M23", 1), ("M32", 1), ("CB", 1))


def layout(fields: tuple[tuple[str, int], ...], derived: tuple[tuple[str, int], ...] = DERIVED) -> dict[str, int]:
    """Name → first index for the derived entries followed by ``fields`` ((name, width) pairs), and ``"NVP"``
    → the total length. Pure: a test can lay out a changed field list and compare."""
    out: dict[str, int] = {}
    k = 0
    for name, width in (*derived, *fields):
        if name in out or width < 1:
            raise ValueError(f"layout: duplicate or empty entry {name!r} (width {width})")
        out[name] = k
        k += width
    out["NVP"] = k
    return out


FIELD_INDEX: dict[str, int] = layout(NUMERIC_FIELDS)
NVP = FIELD_INDEX["NVP"]

# ---- the indices the kernels read (module-level ints: numba constants) ------------------------------
VP_MINV = FIELD_INDEX["MINV"]  # 9 entries, M⁻¹ row-major
VP_M11, VP_M22 = FIELD_INDEX["M11"], FIELD_INDEX["M22"]  # kg
VP_M23, VP_M32 = FIELD_INDEX["M23"], FIELD_INDEX["M32"]  # kg·m
# damping coefficients (Skjetne et al. 2004, eq. 5; SNAME notation, see VesselParams)
VP_X_U, VP_X_UU, VP_X_UUU = FIELD_INDEX["X_u"], FIELD_INDEX["X_uu"], FIELD_INDEX["X_uuu"]
VP_Y_V, VP_Y_VV, VP_Y_RV = FIELD_INDEX["Y_v"], FIELD_INDEX["Y_vv"], FIELD_INDEX["Y_rv"]
VP_Y_R, VP_Y_VR, VP_Y_RR = FIELD_INDEX["Y_r"], FIELD_INDEX["Y_vr"], FIELD_INDEX["Y_rr"]
VP_N_V, VP_N_VV, VP_N_RV = FIELD_INDEX["N_v"], FIELD_INDEX["N_vv"], FIELD_INDEX["N_rv"]
VP_N_R, VP_N_VR, VP_N_RR = FIELD_INDEX["N_r"], FIELD_INDEX["N_vr"], FIELD_INDEX["N_rr"]
# actuator limits: the two elements of the tau_max field
VP_TAUMAX_U = FIELD_INDEX["tau_max"]  # N
VP_TAUMAX_R = VP_TAUMAX_U + 1  # N·m
# size (disturbance models)
VP_LENGTH, VP_BEAM, VP_DRAFT = FIELD_INDEX["length"], FIELD_INDEX["beam"], FIELD_INDEX["draft"]  # m
VP_AFW, VP_ALW = FIELD_INDEX["area_frontal"], FIELD_INDEX["area_lateral"]  # m²
# hull form (wave loads): number of hulls [-], beam of one hull [m], centre-line spacing [m]; C_b [-]
VP_HULLS, VP_HULL_BEAM, VP_HULL_SPACING = FIELD_INDEX["hulls"], FIELD_INDEX["hull_beam"], FIELD_INDEX["hull_spacing"]
VP_CB = FIELD_INDEX["CB"]


def pack_vessel(vessel: VesselParams) -> np.ndarray:
    """Pack a VesselParams into the float64 vector the kernels read."""
    p = np.zeros(NVP)
    M = vessel.M
    p[VP_MINV : VP_MINV + 9] = np.linalg.inv(M).ravel()
    p[VP_M11], p[VP_M22], p[VP_M32] = M[0, 0], M[1, 1], M[2, 1]
    p[VP_M23] = vessel.M23_sym  # symmetrised, as C_A needs
    p[VP_CB] = vessel.wave_cb
    for name, width in NUMERIC_FIELDS:
        k = FIELD_INDEX[name]
        p[k : k + width] = getattr(vessel, name)
    return p
