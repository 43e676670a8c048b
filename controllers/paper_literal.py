"""The paper's control laws (18)–(21) as printed, to demonstrate error E1 (docs/control_design.md §1.5, §2).

    s1 = ue + λ1 ∫ue,  s2 = ve + λ2 ∫ve                                       (16)
    λ̇1 = γλ ue² − σλ λ1,  λ̇2 = γλ ve² − σλ λ2                                 (17)
    τu = −k1 s1 − d̂1 sign(s1) + m11(α̇u − λ1 ue − λ̇1 ∫ue) + d11 u              (18)
    τr = −k2 s2 − d̂2 sign(s2) + m22(α̇v − λ2 ve − λ̇2 ∫ve) + d22 v              (19)  ← sway terms drive τr (E1)
    d̂̇1 = γ1|s1| + κ1 ṡ1,  d̂̇2 = γ2|s2| + κ2 ṡ2,  d̂(0) = 1 N                   (20)-(21)

The paper gives only k1 = k2 = 1 (raw SI) and k, C; γλ, σλ, γ1, γ2, κ1, κ2 and λ(0) are not given
(E8) and are filled in here with small documented values. Two departures keep the run finite and
comparable, neither of which rescues the law: λ is projected onto [0, lam_max] (the printed (17) is
unbounded, E7) and τ is saturated like every other controller. The paper defines no heading
reference; the shared guidance is called only for αu, αv and their derivatives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from .base import Controller, compile_pair, guard_row, saturate
from .guidance import (
    NCSG,
    NPG,
    P_D11,
    P_D22,
    P_M11,
    P_M22,
    P_TRMAX,
    P_TUMAX,
    GuidanceGains,
    guidance_row,
    pack_guidance,
)

__all__ = ["PaperLiteral", "PaperLiteralGains"]

(E_K1, E_K2, E_LAM0, E_LAMMAX, E_GL, E_SL, E_G1, E_G2, E_KAP1, E_KAP2, E_DH0) = range(NPG, NPG + 11)
NP_LIT = NPG + 11
F_IU, F_IV, F_LAM1, F_LAM2, F_DH1, F_DH2, F_S1P, F_S2P, F_INIT = range(NCSG, NCSG + 9)
NCS_LIT = NCSG + 9

LIT_SIGNALS = (
    "s1",
    "s2",
    "ue",
    "ve",
    "alpha_u",
    "alpha_v",
    "lambda1",
    "lambda2",
    "d_hat1",
    "d_hat2",
    "sat_u",
    "sat_r",
    "W",
    "fault",
)


@dataclass(frozen=True)
class PaperLiteralGains(GuidanceGains):
    """Gains of the printed law, in the paper's raw SI units."""

    k1: float = 1.0  # N·s/m, paper §4
    k2: float = 1.0  # paper §4 (printed as a yaw gain, used on the sway surface)
    lam0: float = 0.1  # 1/s, λ1(0) = λ2(0) (not given in the paper)
    lam_max: float = 1.0  # 1/s, projection bound (not in the paper; (17) is unbounded, E7)
    gamma_lam: float = 0.05  # s/m², γλ (not given)
    sigma_lam: float = 0.1  # 1/s, σλ (not given)
    gamma1: float = 1.0  # N/m, γ1 (not given)
    gamma2: float = 1.0  # γ2 (not given)
    kappa1: float = 0.0  # N·s/m, κ1 (the proofs use 0)
    kappa2: float = 0.0  # κ2
    d_hat0: float = 1.0  # N, d̂1(0) = d̂2(0) (paper §3)

    _RANGES: ClassVar = {
        **GuidanceGains._RANGES,
        **{
            n: (0.0, math.inf, False, False)
            for n in (
                "k1",
                "k2",
                "lam0",
                "lam_max",
                "gamma_lam",
                "sigma_lam",
                "gamma1",
                "gamma2",
                "kappa1",
                "kappa2",
                "d_hat0",
            )
        },
    }
    _DIMS: ClassVar = dict(GuidanceGains._DIMS)

    def _check(self) -> None:
        super()._check()
        if self.lam0 > self.lam_max:
            raise ValueError(f"PaperLiteralGains.lam0 must be in [0, lam_max = {self.lam_max}], got {self.lam0}")


def _literal_row(state, ref, dt, p, cs, ob, out, sig, i):
    guard_row(p, cs, ob, sig, i)  # a non-finite internal state is reset ("fault" = 1)
    x, y, psi, u, v, r = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5]
    xe, ye, W, au, av, aud, avd, psid, psid_dot, psid_dd, Ug = guidance_row(
        p, cs, i, dt, x, y, psi, u, v, r, ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4], ref[i, 5]
    )
    m11, m22, d11, d22 = p[i, P_M11], p[i, P_M22], p[i, P_D11], p[i, P_D22]
    ue, ve = u - au, v - av  # (13)-(15)
    Iu, Iv = cs[i, F_IU], cs[i, F_IV]
    lam1, lam2 = cs[i, F_LAM1], cs[i, F_LAM2]
    s1, s2 = ue + lam1 * Iu, ve + lam2 * Iv  # (16)
    lmax = p[i, E_LAMMAX]
    l1d = p[i, E_GL] * ue * ue - p[i, E_SL] * lam1  # (17)
    l2d = p[i, E_GL] * ve * ve - p[i, E_SL] * lam2
    if lam1 >= lmax and l1d > 0.0:
        l1d = 0.0
    if lam2 >= lmax and l2d > 0.0:
        l2d = 0.0
    dh1, dh2 = cs[i, F_DH1], cs[i, F_DH2]
    sg1 = 1.0 if s1 > 0.0 else (-1.0 if s1 < 0.0 else 0.0)
    sg2 = 1.0 if s2 > 0.0 else (-1.0 if s2 < 0.0 else 0.0)
    tu = -p[i, E_K1] * s1 - dh1 * sg1 + m11 * (aud - lam1 * ue - l1d * Iu) + d11 * u  # (18)
    tr = -p[i, E_K2] * s2 - dh2 * sg2 + m22 * (avd - lam2 * ve - l2d * Iv) + d22 * v  # (19), as printed
    out[i, 0], out[i, 1], sat_u, sat_r = saturate(tu, tr, p[i, P_TUMAX], p[i, P_TRMAX])
    first = cs[i, F_INIT] == 0.0
    ds1 = 0.0 if first else s1 - cs[i, F_S1P]  # κ ṡ integrates to κ Δs (E6)
    ds2 = 0.0 if first else s2 - cs[i, F_S2P]
    if not sat_u:
        cs[i, F_IU] = Iu + dt * ue
        cs[i, F_LAM1] = min(max(lam1 + dt * l1d, 0.0), lmax)
        cs[i, F_DH1] = dh1 + dt * p[i, E_G1] * abs(s1) + p[i, E_KAP1] * ds1  # (20)
    if not sat_r:
        cs[i, F_IV] = Iv + dt * ve
        cs[i, F_LAM2] = min(max(lam2 + dt * l2d, 0.0), lmax)
        cs[i, F_DH2] = dh2 + dt * p[i, E_G2] * abs(s2) + p[i, E_KAP2] * ds2  # (21)
    cs[i, F_S1P], cs[i, F_S2P], cs[i, F_INIT] = s1, s2, 1.0
    sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], sig[i, 4], sig[i, 5] = s1, s2, ue, ve, au, av
    sig[i, 6], sig[i, 7], sig[i, 8], sig[i, 9] = lam1, lam2, dh1, dh2
    sig[i, 10], sig[i, 11], sig[i, 12] = (1.0 if sat_u else 0.0), (1.0 if sat_r else 0.0), W


_lit_row, _lit_kernel, _lit_kernel_parallel = compile_pair(_literal_row)


class PaperLiteral(Controller):
    """Eqs. (18)–(21) exactly as printed (with the gaps filled, see the module docstring). Does not converge (E1)."""

    name = "paper-literal"
    SIGNALS = LIT_SIGNALS
    NCS = NCS_LIT
    _row = staticmethod(_lit_row)
    _kernel = staticmethod(_lit_kernel)
    _kernel_parallel = staticmethod(_lit_kernel_parallel)
    _gains_cls = PaperLiteralGains

    def _pack(self):
        g: PaperLiteralGains = self._gains
        p = pack_guidance(g, self.vessel, NP_LIT)
        p[E_K1], p[E_K2], p[E_LAM0], p[E_LAMMAX], p[E_GL], p[E_SL] = (
            g.k1,
            g.k2,
            g.lam0,
            g.lam_max,
            g.gamma_lam,
            g.sigma_lam,
        )
        p[E_G1], p[E_G2], p[E_KAP1], p[E_KAP2], p[E_DH0] = g.gamma1, g.gamma2, g.kappa1, g.kappa2, g.d_hat0
        return p

    def _init_state(self, cs0) -> None:
        g: PaperLiteralGains = self._gains
        cs0[F_LAM1] = cs0[F_LAM2] = g.lam0
        cs0[F_DH1] = cs0[F_DH2] = g.d_hat0
