"""PID baseline (docs/control_design.md §4): no model terms; gains from pole placement on the nominal linear models.

    surge PI(D) on ue:  τu = −Kp_u ue − Ki_u ∫ue − Kd_u u̇e
        m11 s² + (d11 + Kp_u) s + Ki_u = m11 (s + ωu)²  ⇒  Kp_u = 2ωu m11 − d11,  Ki_u = ωu² m11
    heading PID:        τr = −Kp_ψ ψe − Ki_ψ ∫ψe − Kd_ψ (r − ψ̇d)      (D on the rate error: no derivative kick)
        m33 s³ + (d33 + Kd_ψ) s² + Kp_ψ s + Ki_ψ = m33 (s + ωψ)³
        ⇒  Kd_ψ = 3ωψ m33 − d33,  Kp_ψ = 3ωψ² m33,  Ki_ψ = ωψ³ m33

ψd and αu come from the shared guidance (§3.2), so only the inner loop differs from SMC/AISMC-NDO.
Anti-windup: conditional integration (a saturated channel's integrator is frozen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from usv_gym.vessels import VesselParams

from .base import Controller, compile_pair, guard_row, saturate
from .guidance import (
    NCSG,
    NPG,
    P_TRMAX,
    P_TUMAX,
    GuidanceGains,
    guidance_preview_row,
    guidance_row,
    pack_guidance,
    wrap,
)
from .observers import NWF_P, NWF_S, WAVE_FILTER_DIMS, WAVE_FILTER_RANGES, pack_wave_filter, wave_filtered_feedback

__all__ = ["PID", "PIDGains"]

B_KPU, B_KIU, B_KDU, B_KPP, B_KIP, B_KDP = range(NPG, NPG + 6)
B_WF = NPG + 6  # the wave filter's NWF_P parameters and its three channel switches (as in controllers.smc)
NP_PID = B_WF + NWF_P + 3
D_IU, D_IP, D_UEPREV, D_INIT = range(NCSG, NCSG + 4)
D_WF = NCSG + 4  # the wave filter's NWF_S state columns
NCS_PID = D_WF + NWF_S

PID_SIGNALS = (
    "ue",
    "ve",
    "psi_d",
    "psi_e",
    "alpha_u",
    "alpha_v",
    "int_u",
    "int_psi",
    "sat_u",
    "sat_r",
    "W",
    "Ug",
    "fault",
)


@dataclass(frozen=True)
class PIDGains(GuidanceGains):
    """PID design bandwidths (§4); the SI gains follow from the controller's nominal model (:meth:`si`)."""

    omega_u: float = 0.5  # rad/s, surge closed-loop double pole
    omega_psi: float = 0.3  # rad/s, heading closed-loop triple pole (≥ 0.5 oscillates on the paper's curve)
    kd_u: float = 0.0  # kg (N per m/s²), surge derivative gain on u̇e (off by default)
    # causal wave filter of the feedback (controllers.observers.wave_filtered_feedback; 0 = off), as in SMCGains
    wave_w: float = 0.0  # rad/s, notch frequency ω_n
    wave_zeta: float = 0.1  # -, notch zero damping ζ_z
    wave_zeta_p: float = 0.5  # -, notch pole damping ζ_p
    wave_guidance: bool = True  # the guidance sees the filtered (x, y, ψ, u, v, r)
    wave_heading: bool = True  # the heading PID sees the filtered ψ, r
    wave_surge: bool = False  # the surge PI sees the filtered u

    _RANGES: ClassVar = {
        **GuidanceGains._RANGES,
        **WAVE_FILTER_RANGES,
        "omega_u": (0.0, math.inf, True, False),
        "omega_psi": (0.0, math.inf, True, False),
        "kd_u": (0.0, math.inf, False, False),
    }
    _DIMS: ClassVar = {**GuidanceGains._DIMS, **WAVE_FILTER_DIMS, "omega_u": (0, -1), "omega_psi": (0, -1)}

    def si(self, vessel: VesselParams) -> dict[str, float]:
        """SI gains for the nominal model of ``vessel``: Kp_u [N·s/m], Ki_u [N/m], Kd_u [kg],
        Kp_psi [N·m/rad], Ki_psi [N·m/(rad·s)], Kd_psi [N·m·s/rad] (clipped at 0 for a heavily damped hull)."""
        m11, _, m33, d11, _, d33 = vessel.nominal_diagonal()
        wu, wp = self.omega_u, self.omega_psi
        return {
            "Kp_u": max(2.0 * wu * m11 - d11, 0.0),
            "Ki_u": wu * wu * m11,
            "Kd_u": self.kd_u,
            "Kp_psi": 3.0 * wp * wp * m33,
            "Ki_psi": wp**3 * m33,
            "Kd_psi": max(3.0 * wp * m33 - d33, 0.0),
        }


def _pid_row(state, ref, dt, p, cs, ob, out, sig, i):
    guard_row(p, cs, ob, sig, i)  # a non-finite internal state is reset ("fault" = 1)
    x, y, psi, u, v, r = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
    # wave-filtered measurement where its channel switch is on (the identity while the filter is off)
    gx, gy, gp, gu, gv, gr, hp, hr, hu = wave_filtered_feedback(
        p, cs, i, B_WF, D_WF, dt, x, y, psi, u, v, r, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3]
    )
    xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug = guidance_row(
        p, cs, i, dt, gx, gy, gp, gu, gv, gr, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5]
    )
    ue = hu - au
    psie = wrap(hp - psid)
    Iu, Ip = cs[i, D_IU], cs[i, D_IP]
    ue_dot = (ue - cs[i, D_UEPREV]) / dt if cs[i, D_INIT] != 0.0 else 0.0
    tu = -p[i, B_KPU] * ue - p[i, B_KIU] * Iu - p[i, B_KDU] * ue_dot
    tr = -p[i, B_KPP] * psie - p[i, B_KIP] * Ip - p[i, B_KDP] * (hr - psid_dot)
    out[i, 0], out[i, 1], sat_u, sat_r = saturate(tu, tr, p[i, P_TUMAX], p[i, P_TRMAX])
    if not sat_u:  # conditional integration
        cs[i, D_IU] = Iu + dt * ue
    if not sat_r:
        cs[i, D_IP] = Ip + dt * psie
    cs[i, D_UEPREV] = ue
    cs[i, D_INIT] = 1.0
    sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], sig[i, 4], sig[i, 5] = ue, v - av, psid, psie, au, av
    sig[i, 6], sig[i, 7], sig[i, 8], sig[i, 9], sig[i, 10], sig[i, 11] = (
        Iu,
        Ip,
        (1.0 if sat_u else 0.0),
        (1.0 if sat_r else 0.0),
        W,
        Ug,
    )


_pid_row, _pid_kernel, _pid_kernel_parallel = compile_pair(_pid_row)


class PID(Controller):
    """PID (§4) on the shared guidance and heading reference."""

    name = "pid"
    SIGNALS = PID_SIGNALS
    NCS = NCS_PID
    _row = staticmethod(_pid_row)
    _preview_row = staticmethod(guidance_preview_row)  # the LOS path preview (controllers.guidance)
    _kernel = staticmethod(_pid_kernel)
    _kernel_parallel = staticmethod(_pid_kernel_parallel)
    _gains_cls = PIDGains

    def _pack(self):
        p = pack_guidance(self._gains, self.vessel, NP_PID)
        si = self._gains.si(self.vessel)
        p[B_KPU], p[B_KIU], p[B_KDU] = si["Kp_u"], si["Ki_u"], si["Kd_u"]
        p[B_KPP], p[B_KIP], p[B_KDP] = si["Kp_psi"], si["Ki_psi"], si["Kd_psi"]
        pack_wave_filter(p, B_WF, self._gains)
        return p
