"""Vessel parameters (3-DOF surge–sway–yaw) in Fossen's notation.

A vessel is a frozen :class:`VesselParams`. Its rigid-body and added-mass matrices, its damping
coefficients (SNAME notation: ``X_u`` = ∂X/∂u, ``X_uu`` = X_|u|u, ``Y_rv`` = Y_|r|v, …), its size
(for disturbances and scaling) and its actuator limits all live here, and nowhere else.

The equations that use these numbers are in :mod:`usv_gym.dynamics`.

Presets (:func:`get_vessel`):

``"djp-monohull"`` (alias ``"paper"``)
    The "monohull ship" of K. D. Do, Z.-P. Jiang and J. Pan (Automatica 40(6), 2004), which the
    paper mislabels as CyberShip II. Diagonal M and linear D. The source gives only the lumped
    M = diag(m11, m22, m33); it is split into a physical rigid body M_RB = diag(m, m, I_z) with
    m = m11, I_z = m33 (surge and yaw added mass neglected) and the sway added mass
    −Y_v̇ = m22 − m11. The motion depends only on the lumped M (docs/physics.md), so C(ν) in calm water
    is the paper's eq. (2) exactly, and the split makes a current act through ν_r everywhere
    (Fossen 2021, Property 10.1). Main dimensions are not in the source: L = 32 m, B = 8 m,
    T = 0.8 m and the windage areas are assumed (they only matter for the wind and wave models).
``"cybership2"``
    NTNU's 1:70 model of a supply ship (Skjetne, Smogeli, Fossen, MIC 25(1), 2004): full M with
    x_g, added mass, nonlinear damping. ``scale = 1/70``, so sea states are Froude-scaled to model
    scale.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ._numba import python_body
from .forces import coriolis_force, damping_force, damping_matrix

__all__ = ["VesselParams", "get_vessel", "VESSELS", "DJP_MONOHULL", "CYBERSHIP2", "NUMERIC_FIELDS", "RHO_WATER"]

RHO_WATER = 1025.0  # kg/m³, sea water: the wave loads and the displacement ∇ = m/ρ of every hull


def _check_finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    _check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _check_nonpositive(name: str, value: float) -> None:
    # Fossen's sign convention: added-mass and damping derivatives of a stable hull are ≤ 0.
    _check_finite(name, value)
    if value > 0.0:
        raise ValueError(f"{name} must be <= 0 (Fossen's sign convention for a stable hull), got {value!r}")


@dataclass(frozen=True)
class VesselParams:
    """Parameters of a 3-DOF vessel model (SI units).

    M = M_RB + M_A with M_RB = [[m11_rb, 0, 0], [0, m22_rb, m23_rb], [0, m23_rb, m33_rb]] and
    M_A = −[[X_udot, 0, 0], [0, Y_vdot, Y_rdot], [0, N_vdot, N_rdot]] (Fossen 2021, §6.3–6.4).
    The rigid body must be physical: m11_rb = m22_rb = m (and m23_rb = m·x_g), which makes the
    rigid-body part Galilean invariant (Fossen 2021, Property 10.1) so that a current acts through
    ν_r = ν − ν_c alone. A model identified only as a lumped M is entered with the surplus of
    m22 over m11 as sway added mass (see the paper vessel).
    """

    name: str
    # --- rigid body (kg, kg·m, kg·m²) ---
    m11_rb: float  # kg, surge mass
    m22_rb: float  # kg, sway mass
    m33_rb: float  # kg·m², yaw inertia about the body origin (I_z)
    m23_rb: float = 0.0  # kg·m, m·x_g
    # --- added mass (Fossen's sign convention: derivatives ≤ 0) ---
    X_udot: float = 0.0  # kg
    Y_vdot: float = 0.0  # kg
    Y_rdot: float = 0.0  # kg·m
    N_vdot: float = 0.0  # kg·m
    N_rdot: float = 0.0  # kg·m²
    # --- damping D(ν) = −[[X_u + X_uu|u| + X_uuu u², 0, 0], [0, Y_v + Y_vv|v| + Y_rv|r|, Y_r + Y_vr|v| + Y_rr|r|],
    #                      [0, N_v + N_vv|v| + N_rv|r|, N_r + N_vr|v| + N_rr|r|]]  (Skjetne et al. 2004, eq. 5) ---
    X_u: float = 0.0  # kg/s
    X_uu: float = 0.0  # kg/m       (X_|u|u)
    X_uuu: float = 0.0  # kg·s/m²
    Y_v: float = 0.0  # kg/s
    Y_vv: float = 0.0  # kg/m       (Y_|v|v)
    Y_rv: float = 0.0  # kg         (Y_|r|v)
    Y_r: float = 0.0  # kg·m/s
    Y_vr: float = 0.0  # kg         (Y_|v|r)
    Y_rr: float = 0.0  # kg·m       (Y_|r|r)
    N_v: float = 0.0  # kg·m/s
    N_vv: float = 0.0  # kg         (N_|v|v)
    N_rv: float = 0.0  # kg·m       (N_|r|v)
    N_r: float = 0.0  # kg·m²/s
    N_vr: float = 0.0  # kg·m       (N_|v|r)
    N_rr: float = 0.0  # kg·m²      (N_|r|r)
    # --- actuators ---
    tau_max: tuple[float, float] = (1.0, 1.0)  # (τu_max [N], τr_max [N·m]), symmetric limits
    # --- size and operating point (disturbance models, path and gain scaling) ---
    length: float = 1.0  # m, length overall L_oa
    beam: float = 0.3  # m, B
    draft: float = 0.1  # m, T
    # --- hull form (wave loads): ``hulls`` identical hulls of beam ``hull_beam`` whose centre lines are
    # ``hull_spacing`` apart (a catamaran: 2); a monohull (1) has hull_beam = B (None) and spacing 0 ---
    hulls: int = 1  # -, 1 (monohull) or 2 (catamaran)
    hull_beam: float | None = None  # m, beam of one hull; None = B for a monohull
    hull_spacing: float = 0.0  # m, distance between the two hulls' centre lines (0 for a monohull)
    # -, C_b the wave loads use (:attr:`wave_cb`); 0 = the physical ∇/(n L b T) from the displacement m/ρ
    wave_block_coefficient: float = 0.0
    area_frontal: float = 0.01  # m², projected frontal windage area A_FW
    area_lateral: float = 0.05  # m², projected lateral windage area A_LW
    u_design: float = 1.0  # m/s, cruise speed the paths are scaled to
    scale: float = 1.0  # model scale ratio λ (1 for full scale, 1/70 for CyberShip II)
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"VesselParams.name must be a non-empty string, got {self.name!r}")
        for f in (
            "m11_rb",
            "m22_rb",
            "m33_rb",
            "length",
            "beam",
            "draft",
            "area_frontal",
            "area_lateral",
            "u_design",
            "scale",
        ):
            _check_positive(f"VesselParams.{f}", getattr(self, f))
        _check_finite("VesselParams.m23_rb", self.m23_rb)
        self._check_hull_form()
        if self.m11_rb != self.m22_rb:
            raise ValueError(
                f"VesselParams.m22_rb must equal m11_rb (a rigid body has one mass m; put the rest of a "
                f"lumped sway mass into Y_vdot), got m11_rb={self.m11_rb!r}, m22_rb={self.m22_rb!r}"
            )
        for f in ("X_udot", "Y_vdot", "N_rdot", "X_u", "Y_v", "N_r"):
            _check_nonpositive(f"VesselParams.{f}", getattr(self, f))
        for f in (
            "Y_rdot",
            "N_vdot",
            "X_uu",
            "X_uuu",
            "Y_vv",
            "Y_rv",
            "Y_r",
            "Y_vr",
            "Y_rr",
            "N_v",
            "N_vv",
            "N_rv",
            "N_vr",
            "N_rr",
        ):
            _check_finite(f"VesselParams.{f}", getattr(self, f))
        if self.X_u == 0.0 and self.X_uu == 0.0 and self.X_uuu == 0.0:
            raise ValueError("VesselParams: surge damping is zero (X_u, X_uu, X_uuu); the hull would not be stable")
        tm = tuple(self.tau_max)
        if len(tm) != 2:
            raise ValueError(f"VesselParams.tau_max must be (tau_u_max [N], tau_r_max [N*m]), got {self.tau_max!r}")
        for i, v in enumerate(tm):
            _check_positive(f"VesselParams.tau_max[{i}]", float(v))
        object.__setattr__(self, "tau_max", (float(tm[0]), float(tm[1])))
        # M must be symmetric-definite enough to invert and have positive diagonal.
        M = self.M
        if np.any(np.diag(M) <= 0.0) or np.linalg.cond(M) > 1e12 or np.linalg.det(M) <= 0.0:
            raise ValueError(f"VesselParams {self.name!r}: mass matrix M = M_RB + M_A is not positive definite:\n{M}")

    def _check_hull_form(self) -> None:
        n = self.hulls
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) not in (1, 2):
            raise ValueError(f"VesselParams.hulls must be 1 (monohull) or 2 (catamaran), got {n!r}")
        object.__setattr__(self, "hulls", int(n))
        if self.hull_beam is None:
            if n == 2:
                raise ValueError(
                    "VesselParams.hull_beam (beam of one hull [m]) must be given for a catamaran (hulls=2)"
                )
            object.__setattr__(self, "hull_beam", float(self.beam))
        _check_positive("VesselParams.hull_beam", self.hull_beam)
        _check_finite("VesselParams.hull_spacing", self.hull_spacing)
        b, s, B = float(self.hull_beam), float(self.hull_spacing), self.beam
        if n == 1 and (s != 0.0 or b > B):
            raise ValueError(
                f"a monohull (hulls=1) has VesselParams.hull_spacing = 0 and hull_beam <= beam = {B!r} m, "
                f"got hull_spacing={s!r}, hull_beam={b!r}"
            )
        if n == 2 and not (b <= s and s + b <= B * (1.0 + 1e-12)):
            raise ValueError(
                f"VesselParams.hull_spacing of a catamaran must lie in [{b:g}, {B - b:g}] m, i.e. [hull_beam, "
                f"beam - hull_beam] (hulls apart, inside the overall beam), got {s!r}"
            )
        object.__setattr__(self, "hull_beam", b)
        object.__setattr__(self, "hull_spacing", s)
        _check_finite("VesselParams.wave_block_coefficient", self.wave_block_coefficient)
        if not 0.0 <= self.wave_block_coefficient <= 1.0:
            raise ValueError(
                f"VesselParams.wave_block_coefficient must be in [0, 1] (0: from the displacement), "
                f"got {self.wave_block_coefficient!r}"
            )

    @property
    def displacement(self) -> float:
        """Displaced volume ∇ = m/ρ [m³] of the floating hull (Archimedes; m = m11_rb, ρ = :data:`RHO_WATER`)."""
        return self.m11_rb / RHO_WATER

    @property
    def block_coefficient(self) -> float:
        """C_b = ∇ / (n L b T): the share of the hulls' boxes (n × L × hull_beam × T) that is displaced volume.

        The wave kernel integrates the Froude–Krylov pressure over these boxes and scales it by C_b, so that in
        long waves the force is ρ ∇ times the water-particle acceleration, whatever the box (docs/physics.md §5)."""
        return self.displacement / (self.hulls * self.length * self.hull_beam * self.draft)

    @property
    def wave_cb(self) -> float:
        """The C_b the wave kernel scales its box integral by: ``wave_block_coefficient`` if set (> 0), else the
        physical :attr:`block_coefficient`."""
        return self.wave_block_coefficient if self.wave_block_coefficient > 0.0 else self.block_coefficient

    # ------------------------------------------------------------------ matrices
    @property
    def M_RB(self) -> np.ndarray:
        """Rigid-body mass matrix [kg, kg·m, kg·m²] (Fossen 2021, eq. 6.7 reduced to 3-DOF)."""
        return np.array([[self.m11_rb, 0.0, 0.0], [0.0, self.m22_rb, self.m23_rb], [0.0, self.m23_rb, self.m33_rb]])

    @property
    def M_A(self) -> np.ndarray:
        """Added-mass matrix (Fossen 2021, §6.4): −[[X_u̇,0,0],[0,Y_v̇,Y_ṙ],[0,N_v̇,N_ṙ]]."""
        return -np.array([[self.X_udot, 0.0, 0.0], [0.0, self.Y_vdot, self.Y_rdot], [0.0, self.N_vdot, self.N_rdot]])

    @property
    def M(self) -> np.ndarray:
        """System inertia matrix M = M_RB + M_A."""
        return self.M_RB + self.M_A

    @property
    def M23_sym(self) -> float:
        """The symmetrised M23 = m x_g − ½(Y_ṙ + N_v̇) [kg·m] that C(ν) uses (Fossen 2021, eq. 6.55 for C_A)."""
        return self.m23_rb - 0.5 * (self.Y_rdot + self.N_vdot)

    def _damping_coefficients(self) -> tuple[float, ...]:
        return (
            self.X_u, self.X_uu, self.X_uuu,
            self.Y_v, self.Y_vv, self.Y_rv, self.Y_r, self.Y_vr, self.Y_rr,
            self.N_v, self.N_vv, self.N_rv, self.N_r, self.N_vr, self.N_rr,
        )  # fmt: skip

    def D(self, nu) -> np.ndarray:
        """Damping matrix D(ν) (linear + quadratic/cubic terms) at ν = (u, v, r) (``forces.damping_matrix``)."""
        u, v, r = (float(x) for x in nu)
        d11, d22, d23, d32, d33 = python_body(damping_matrix)(*self._damping_coefficients(), u, v, r)
        return np.array([[d11, 0.0, 0.0], [0.0, d22, d23], [0.0, d32, d33]])

    def damping_force(self, nu) -> np.ndarray:
        """D(ν)ν [N, N, N·m] at ν = (u, v, r), as the kernels compute it (:func:`usv_gym.forces.damping_force`)."""
        u, v, r = (float(x) for x in nu)
        return np.array(python_body(damping_force)(*self._damping_coefficients(), u, v, r))

    def coriolis_force(self, nu) -> np.ndarray:
        """C(ν)ν [N, N, N·m] at ν = (u, v, r) for the lumped M, as the kernels compute it
        (:func:`usv_gym.forces.coriolis_force`)."""
        u, v, r = (float(x) for x in nu)
        M = self.M
        return np.array(python_body(coriolis_force)(float(M[0, 0]), float(M[1, 1]), self.M23_sym, u, v, r))

    def nominal_diagonal(self) -> tuple[float, float, float, float, float, float]:
        """The diagonal model a diagonal-model controller assumes: (m11, m22, m33, d11, d22, d33).

        Masses are the diagonal of M; dampings are the *linear* diagonal terms (−X_u, −Y_v, −N_r).
        Everything else (off-diagonal inertia, nonlinear damping) is model error for the NDO to absorb.
        """
        M = self.M
        return (float(M[0, 0]), float(M[1, 1]), float(M[2, 2]), -self.X_u, -self.Y_v, -self.N_r)

    def surge_damping_force(self, u: float) -> float:
        """d(u)·u [N]: the thrust that holds a steady surge speed u in calm water with v = r = 0 (the surge
        row of :func:`usv_gym.forces.damping_force` at v = r = 0)."""
        return python_body(damping_force)(*self._damping_coefficients(), u, 0.0, 0.0)[0]

    def steady_speed(self, tau_u: float) -> float:
        """Steady surge speed [m/s] under constant τu [N] with v = r = 0 (solves τu = d(u)·u)."""
        from scipy.optimize import brentq

        if tau_u == 0.0:
            return 0.0
        sgn = 1.0 if tau_u > 0 else -1.0
        hi = 1.0
        while self.surge_damping_force(sgn * hi) * sgn < abs(tau_u):
            hi *= 2.0
        return sgn * brentq(lambda x: self.surge_damping_force(sgn * x) * sgn - abs(tau_u), 0.0, hi, xtol=1e-14)

    def replace(self, **changes) -> VesselParams:
        """A copy with fields changed (validated again). A monohull whose hull beam is its beam keeps it so when
        only ``beam`` changes."""
        if self.hulls == 1 and "beam" in changes and "hull_beam" not in changes and self.hull_beam == self.beam:
            changes["hull_beam"] = None
        return dataclasses.replace(self, **changes)

    def perturbed(self, mass_factor: float, damping_factor: float, name: str | None = None) -> VesselParams:
        """A copy with every inertia term scaled by ``mass_factor`` and every damping term by
        ``damping_factor`` (model-mismatch studies)."""
        _check_positive("mass_factor", mass_factor)
        _check_positive("damping_factor", damping_factor)
        mass = ("m11_rb", "m22_rb", "m33_rb", "m23_rb", "X_udot", "Y_vdot", "Y_rdot", "N_vdot", "N_rdot")
        damp = (
            "X_u",
            "X_uu",
            "X_uuu",
            "Y_v",
            "Y_vv",
            "Y_rv",
            "Y_r",
            "Y_vr",
            "Y_rr",
            "N_v",
            "N_vv",
            "N_rv",
            "N_r",
            "N_vr",
            "N_rr",
        )
        changes = {f: getattr(self, f) * mass_factor for f in mass}
        changes.update({f: getattr(self, f) * damping_factor for f in damp})
        return dataclasses.replace(self, name=name or f"{self.name}*", **changes)


#: The numeric fields of :class:`VesselParams` in declaration order, as (name, number of entries): what
#: :mod:`usv_gym.layout` packs for the kernels (``tau_max`` has two entries; ``name``, ``description`` none).
NUMERIC_FIELDS: tuple[tuple[str, int], ...] = tuple(
    (f.name, len(f.default) if isinstance(f.default, tuple) else 1)
    for f in dataclasses.fields(VesselParams)
    if f.type not in ("str", str)
)

# K. D. Do, Z.-P. Jiang, J. Pan (2004), "real data of a monohull ship": m11 = 1.2e5 kg, m22 = 1.779e5 kg,
# m33 = 6.36e7 kg·m², d11 = 2.15e4 kg/s, d22 = 1.47e5 kg/s, d33 = 8.02e6 kg·m²/s (lumped M). Split (module
# docstring): m = m11, I_z = m33, −Y_v̇ = m22 − m11 = 5.79e4 kg (0.48 m); only the sums enter the motion.
DJP_MONOHULL = VesselParams(
    name="djp-monohull",
    m11_rb=1.2e5,  # kg, m
    m22_rb=1.2e5,  # kg, m
    m33_rb=6.36e7,  # kg·m², I_z
    Y_vdot=-5.79e4,  # kg, m22 − m11
    X_u=-2.15e4,  # kg/s   (d11)
    Y_v=-1.47e5,  # kg/s   (d22)
    N_r=-8.02e6,  # kg·m²/s (d33)
    tau_max=(3.0e5, 2.0e6),  # N, N·m: 1.4× drag at 10 m/s; brakes r(0) = 0.5 rad/s
    length=32.0,  # m (assumed; not in the source)
    beam=8.0,  # m (assumed)
    draft=0.8,  # m (assumed)
    # Wave loads from the displacement (wave_block_coefficient = 0: C_b = ∇/(L B T) = 0.572, ∇ = m/ρ = 117 m³).
    # The former legacy full box (C_b = 1) drove this hull 1.75 × too hard (docs/physics.md §5, CHANGELOG).
    area_frontal=30.0,  # m² (assumed)
    area_lateral=100.0,  # m² (assumed)
    u_design=10.0,  # m/s: the paper's straight-line speed
    scale=1.0,
    description="Do, Jiang & Pan (2004) monohull ship; the paper's vessel (mislabelled CyberShip II there)",
)

# Skjetne, Smogeli, Fossen (2004), Tables 1–2; m = 23.8 kg, I_z = 1.76 kg·m², x_g = 0.046 m.
_CS2_M = 23.8  # kg
CYBERSHIP2 = VesselParams(
    name="cybership2",
    m11_rb=_CS2_M,
    m22_rb=_CS2_M,
    m33_rb=1.76,  # kg·m²
    m23_rb=_CS2_M * 0.046,  # kg·m (m·x_g)
    X_udot=-2.0,
    Y_vdot=-10.0,
    Y_rdot=0.0,
    N_vdot=0.0,
    N_rdot=-1.0,
    X_u=-0.72253,
    X_uu=-1.32742,
    X_uuu=-5.86643,
    Y_v=-0.88965,
    Y_vv=-36.47287,
    Y_rv=-0.805,
    Y_r=-7.250,
    Y_vr=-0.845,
    Y_rr=-3.450,
    N_v=0.03130,
    N_vv=3.95645,
    N_rv=0.130,
    N_r=-1.900,
    N_vr=0.080,
    N_rr=-0.750,
    # Model-scale limits in common use (±2 N surge, ±1.5 N·m yaw): top speed ≈ 0.58 m/s, steady r ≈ 0.63 rad/s.
    tau_max=(2.0, 1.5),
    length=1.255,  # m
    beam=0.29,  # m
    draft=0.08,  # m (from displacement 23.8 kg, C_b ≈ 0.8)
    area_frontal=0.012,  # m² (1:70 model of a supply ship superstructure, approximate)
    area_lateral=0.05,  # m² (approximate)
    u_design=0.3,  # m/s
    scale=1.0 / 70.0,
    description="CyberShip II, NTNU 1:70 supply-ship model (Skjetne et al. 2004)",
)

VESSELS: dict[str, VesselParams] = {"djp-monohull": DJP_MONOHULL, "paper": DJP_MONOHULL, "cybership2": CYBERSHIP2}


# ---- Otter USV (Maritime Robotics), 3-DOF reduction of T. I. Fossen's model in PythonVehicleSimulator
# (vehicles/otter.py, MIT) and Fossen (2021), Handbook, §§3, 6, 12. Derivation and sources: docs/otter.md.
def _otter() -> VesselParams:
    g, rho = 9.81, RHO_WATER  # m/s², kg/m³ (otter.py: 1025)
    L, B = 2.0, 1.08  # m, length and beam (otter.py; Maritime Robotics data sheet)
    m_hull, m_pay = 55.0, 25.0  # kg, hull and payload (otter.py)
    xg_hull, xp = 0.2, 0.05  # m, longitudinal CG of the hull and of the payload (otter.py)
    m = m_hull + m_pay  # 80 kg
    xg = (m_hull * xg_hull + m_pay * xp) / m  # m, CG with payload (y_g = 0)
    # I_z as otter.py defines it: m_hull R66² (R66 = L/4) + m_hull x_g² + m_pay x_p², then moved to the CO (+ m x_g²)
    iz = m_hull * (0.25 * L) ** 2 + m_hull * xg**2 + m_pay * xp**2
    m33_rb = iz + m * xg**2
    # added mass, "best practice" fractions of otter.py: X_u̇ = −0.1 m_hull, Y_v̇ = −1.5 m_hull, N_ṙ = −1.7 I_z
    x_udot, y_vdot, n_rdot = -0.1 * m_hull, -1.5 * m_hull, -1.7 * iz
    # linear damping: X_u from 2 × 24.4 kgf bollard thrust at U_max = 6 kn; sway and yaw time constants 1 s
    u_max = 6.0 * 0.5144  # m/s
    x_u = -24.4 * g / u_max
    y_v = -(m - y_vdot) / 1.0
    n_r = -(m33_rb - n_rdot) / 1.0
    # cross-flow drag of one pontoon (otter.py: strip theory over the length, pontoon beam 0.25 m, Hoerner C_D):
    # Y = −c ∫ |v + x r|(v + x r) dx, N = −c ∫ x |v + x r|(v + x r) dx over x ∈ [−L/2, L/2], c = ½ ρ T C_D,
    # reduced to the coefficients that are exact in the pure-sway, pure-yaw and small-cross-term limits
    b_pont, cb_pont = 0.25, 0.4  # m, -, pontoon beam and block coefficient (otter.py)
    draft = (m / rho) / (2.0 * cb_pont * b_pont * L)  # m
    # Hoerner's 2-D cross-flow coefficient at B/2T (otter.py's table, points around B/2T ≈ 0.64)
    bt = b_pont / (2.0 * draft)
    cd = float(np.interp(bt, [0.4933, 0.5585, 0.6464, 0.8336], [1.2108, 1.0836, 0.9986, 0.8796]))
    c = 0.5 * 1026.0 * draft * cd  # kg/m² (otter.py uses ρ = 1026 here)
    # the two pontoons' centre lines (waterline centroids) at y = ±0.395 m (otter.py), which is also the propeller arm
    y_pont = 0.395  # m
    # propellers: ±0.395 m from the centre line; per propeller thrust in [−13.6/2, 24.4/2] kgf (otter.py bollard data)
    arm, t_fwd, t_rev = y_pont, 0.5 * 24.4 * g, 0.5 * 13.6 * g
    # the largest symmetric box |τu| ≤ a, |τr| ≤ b inside the twin-propeller set {T1 + T2, arm (T2 − T1)}: the
    # reverse corners bind, a + b/arm ≤ 2 t_rev, so b = arm (2 t_rev − a). Design point from the speed need: the
    # paths cruise at u_design = 0.8 m/s (−X_u u = 62 N); a = 100 N gives a top speed of 1.29 m/s (1.6 u_design:
    # room for the along-track closing speed and the added resistance in waves) and leaves b = 13.2 N·m of yaw,
    # 10× the std of the sea-state-2 wave yaw moment (docs/otter.md compares a = 80 and 90 N)
    tau_u_max = 100.0
    tau_r_max = arm * (2.0 * t_rev - tau_u_max)
    assert tau_u_max + tau_r_max / arm <= 2.0 * t_rev + 1e-9 and 0.5 * (tau_u_max + tau_r_max / arm) <= t_fwd
    return VesselParams(
        name="otter",
        m11_rb=m,
        m22_rb=m,
        m33_rb=m33_rb,
        m23_rb=m * xg,
        X_udot=x_udot,
        Y_vdot=y_vdot,
        N_rdot=n_rdot,
        X_u=x_u,
        Y_v=y_v,
        Y_vv=-c * L,
        Y_rv=-c * L**2 / 2.0,
        N_r=n_r,
        N_vr=-c * L**3 / 6.0,
        N_rr=10.0 * n_r - c * L**4 / 32.0,  # otter.py's nonlinear yaw damping 10 N_r |r| r, plus cross-flow
        tau_max=(tau_u_max, tau_r_max),
        length=L,
        beam=B,
        draft=draft,
        hulls=2,  # catamaran: the wave loads act on two pontoons, not on the 1.08 m overall-beam box
        hull_beam=b_pont,
        hull_spacing=2.0 * y_pont,
        area_frontal=0.3,  # m² (assumed: beam × 0.28 m of hull and sensor mast above water)
        area_lateral=0.6,  # m² (assumed: length × 0.3 m)
        u_design=0.8,  # m/s (≈ 1.6 kn survey speed; 0.62 of the top speed inside the τ box)
        scale=1.0,  # a real 2 m vessel: sea states at full scale
        description="Otter USV (Maritime Robotics), 3-DOF reduction of Fossen's otter.py (PythonVehicleSimulator)",
    )


OTTER = _otter()
VESSELS["otter"] = OTTER


def get_vessel(vessel: str | VesselParams) -> VesselParams:
    """Resolve a preset name (``"djp-monohull"``/``"paper"``, ``"cybership2"``) or pass a VesselParams through."""
    if isinstance(vessel, VesselParams):
        return vessel
    if isinstance(vessel, str) and vessel in VESSELS:
        return VESSELS[vessel]
    raise ValueError(f"vessel must be a VesselParams or one of {sorted(VESSELS)}, got {vessel!r}")
