"""Environmental disturbances: the paper's sinusoid, current, wind, waves, sea states, composites.

Each disturbance is a frozen, validated configuration. ``sample(rng, vessel)`` draws one realisation
from the env's generator and returns it packed for the compiled kernel
(:mod:`usv_gym.disturbances._kernel`, which holds every force equation). ``realise(rng, vessel)``
wraps the same vector in a :class:`Realisation` whose ``force(t, state)`` evaluates it from Python.

Every disturbance has ``enabled``; a disabled one (or ``NoDisturbance``) contributes exactly zero.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ..layout import pack_vessel
from ..vessels import RHO_WATER, VesselParams, get_vessel
from ._kernel import (
    DP_CUR,
    DP_CUR_ON,
    DP_SIN,
    DP_SIN_ON,
    DP_WAVE,
    DP_WAVE_ON,
    DP_WIND,
    DP_WIND_ON,
    ENV_SCRATCH,
    NC,
    NDP,
    NG,
    NS,
    NW,
    WAVE_FIELDS,
    env_forces,
)

__all__ = [
    "NDP",
    "Disturbance",
    "NoDisturbance",
    "PaperSinusoid",
    "Current",
    "Wind",
    "Waves",
    "SeaState",
    "Composite",
    "Realisation",
    "make_disturbance",
    "fixed_realisation",
    "jonswap",
    "harris",
    "SEA_STATE_TABLE",
    "DESIGN_SEA_STATE",
    "design_sea_state",
    "wind_at_height",
    "pm_peak_period",
    "dnv_gamma",
    "DISTURBANCE_NAMES",
    "pack_waves",
    "wave_fields",
]

G = 9.81  # m/s²
RHO_AIR = 1.226  # kg/m³ (Fossen 2021, §10.1)


def _finite(name: str, value, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        rng = f"> {lo}" if lo_open else f">= {lo}"
        raise ValueError(f"{name} must be {rng}" + (f" and <= {hi}" if hi is not None else "") + f", got {value!r}")
    if hi is not None and v > hi:
        raise ValueError(f"{name} must be <= {hi}" + (f" and >= {lo}" if lo is not None else "") + f", got {value!r}")
    return v


def _direction(rng: np.random.Generator, direction: float | None) -> float:
    return float(rng.uniform(-math.pi, math.pi)) if direction is None else float(direction)


class Realisation:
    """One drawn realisation of a disturbance: the packed parameters plus a Python force evaluator."""

    def __init__(self, params: np.ndarray, vessel: VesselParams):
        self.params = params
        self.vessel = vessel
        self._vp = pack_vessel(vessel)[None, :]
        self._scratch = np.empty((1, ENV_SCRATCH))

    def force(self, t: float, state) -> np.ndarray:
        """Body-frame environmental force (X [N], Y [N], N [N·m]) of the sinusoid, wind and waves."""
        return np.array(self._eval(t, state)[:3])

    def current(self, t: float, state) -> np.ndarray:
        """Body-frame current velocity (u_c, v_c) [m/s] at time t and heading state[2]."""
        return np.array(self._eval(t, state)[3:])

    def _eval(self, t, state):
        x, y, psi, u, v, r = (float(s) for s in state)
        dp = self.params[None, :]
        return env_forces(dp, self._scratch, self._vp, 0, float(t), x, y, psi, u, v)


@dataclass(frozen=True)
class Disturbance:
    """Base class: a configuration that draws packed realisations. ``enabled`` is keyword-only."""

    enabled: bool = field(default=True, kw_only=True)

    name = "disturbance"

    def sample(self, rng: np.random.Generator, vessel: VesselParams) -> np.ndarray:
        dp = np.zeros(NDP)
        if self.enabled:
            self._fill(dp, rng, vessel)
        return dp

    def realise(self, rng: np.random.Generator, vessel: VesselParams) -> Realisation:
        return Realisation(self.sample(rng, vessel), vessel)

    def _fill(self, dp: np.ndarray, rng: np.random.Generator, vessel: VesselParams) -> None:
        raise NotImplementedError

    def components(self) -> tuple[Disturbance, ...]:
        return (self,)


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """Calm water: no force, no current."""

    enabled: bool = field(default=False, kw_only=True)
    name = "none"

    def _fill(self, dp, rng, vessel):  # pragma: no cover - never enabled
        pass


@dataclass(frozen=True)
class PaperSinusoid(Disturbance):
    """The paper's τ_w(t) (Section 4), added to τ in the body frame:

    τwu = A_u (sin 0.2t + cos 0.5t) [N],  τwv = A_v (sin 0.1t + cos 0.4t) [N],  τwr = A_r (sin 0.5t + cos 0.3t) [N·m].

    ``time_scale`` stretches time (t → t/time_scale) for Froude-style scaling to another vessel.
    Deterministic: it draws nothing from the generator.
    """

    amplitudes: tuple[float, float, float] = (1e4, 1e2, 1e3)  # (N, N, N·m)
    time_scale: float = 1.0  # -, frequencies are divided by it
    name = "paper"

    def __post_init__(self):
        a = tuple(self.amplitudes)
        if len(a) != 3:
            raise ValueError(f"PaperSinusoid.amplitudes must have 3 entries (N, N, N*m), got {self.amplitudes!r}")
        object.__setattr__(
            self, "amplitudes", tuple(_finite(f"PaperSinusoid.amplitudes[{i}]", x, 0.0) for i, x in enumerate(a))
        )
        _finite("PaperSinusoid.time_scale", self.time_scale, 0.0, lo_open=True)

    def _fill(self, dp, rng, vessel):
        omegas = ((0.2, 0.5), (0.1, 0.4), (0.5, 0.3))  # rad/s
        for ch in range(3):
            for j in range(NS):
                o = DP_SIN + (ch * NS + j) * 3
                dp[o] = self.amplitudes[ch]
                dp[o + 1] = omegas[ch][j] / self.time_scale
                dp[o + 2] = 0.0 if j == 0 else 0.5 * math.pi  # cos z = sin(z + π/2)
        dp[DP_SIN_ON] = 1.0


@dataclass(frozen=True)
class Current(Disturbance):
    """Slowly varying ocean current acting through ν_r = ν − ν_c.

    V_c and β_c (direction the water flows toward, from x to y) fluctuate about their means as
    first-order Gauss–Markov processes with time constant ``time_constant`` (Fossen 2021, §8.3),
    realised as a sum of NC sinusoids drawn from the process spectrum; V_c is clipped to
    [0, ``speed_max``]. ``direction=None`` draws the mean direction uniformly.
    """

    speed: float = 0.3  # m/s, mean V_c
    direction: float | None = None  # rad
    speed_std: float = 0.05  # m/s
    direction_std: float = 0.1  # rad
    time_constant: float = 300.0  # s
    speed_max: float | None = None  # m/s (default 2 × speed + 3 σ)
    name = "current"

    def __post_init__(self):
        _finite("Current.speed", self.speed, 0.0)
        if self.direction is not None:
            _finite("Current.direction", self.direction)
        _finite("Current.speed_std", self.speed_std, 0.0)
        _finite("Current.direction_std", self.direction_std, 0.0)
        _finite("Current.time_constant", self.time_constant, 0.0, lo_open=True)
        if self.speed_max is not None:
            _finite("Current.speed_max", self.speed_max, 0.0)

    def _fill(self, dp, rng, vessel):
        o = DP_CUR
        dp[o] = self.speed
        dp[o + 1] = _direction(rng, self.direction)
        dp[o + 2] = 0.0
        dp[o + 3] = self.speed_max if self.speed_max is not None else 2.0 * self.speed + 3.0 * self.speed_std
        mu = 1.0 / self.time_constant
        for block, std in ((0, self.speed_std), (1, self.direction_std)):
            amp, om, ph = _gauss_markov_components(rng, std, mu, NC)
            base = o + 4 + 3 * NC * block
            dp[base : base + 3 * NC : 3], dp[base + 1 : base + 3 * NC : 3], dp[base + 2 : base + 3 * NC : 3] = (
                amp,
                om,
                ph,
            )
        dp[DP_CUR_ON] = 1.0 if self.speed > 0.0 or self.speed_std > 0.0 else 0.0


def _gauss_markov_components(rng, std: float, mu: float, n: int):
    """Sum-of-sinusoids realisation of x' = −μ x + w with stationary std ``std``.

    One-sided spectrum S(ω) = (2σ²/π) μ/(μ² + ω²); components at log-spaced, jittered frequencies
    in [0.05 μ, 20 μ], amplitudes √(2 S Δω), rescaled so the realisation's variance is exactly σ².
    """
    edges = np.geomspace(0.05 * mu, 20.0 * mu, n + 1)
    om = edges[:-1] + rng.uniform(0.0, 1.0, n) * np.diff(edges)
    s = (2.0 * std**2 / math.pi) * mu / (mu**2 + om**2)
    amp = np.sqrt(2.0 * s * np.diff(edges))
    var = 0.5 * np.sum(amp**2)
    if var > 0:
        amp *= std / math.sqrt(var)
    ph = rng.uniform(0.0, 2.0 * math.pi, n)
    return amp, om, ph


def harris(f, u10: float, length_scale: float = 1800.0, kappa: float = 0.0026):
    """Harris gust spectrum S(f) [m²/s²/Hz] at frequency f [Hz] for mean wind U10 [m/s] (Fossen 2021, §10.1)."""
    f = np.asarray(f, dtype=float)
    return 4.0 * kappa * length_scale * u10 / (2.0 + (length_scale * f / u10) ** 2) ** (5.0 / 6.0)


@dataclass(frozen=True)
class Wind(Disturbance):
    """Wind: mean speed and direction plus Harris-spectrum gusts, force from wind coefficients.

    V_w(t) = V̄ + Σ A_j sin(ω_j t + φ_j) with A_j from the Harris spectrum (κ = 0.0026, L = 1800 m;
    frequencies 0.001–0.2 Hz at full scale, stretched by 1/√λ at model scale λ). Force:
    τ_wind = ½ ρ_a V_rw² (−c_x cos γ A_FW, c_y sin γ A_LW, c_n sin 2γ A_LW L) (Fossen 2021, §10.1),
    with the relative wind computed from the vessel's ground velocity.
    """

    speed: float = 10.0  # m/s, mean wind speed at 10 m (at the vessel's own scale)
    direction: float | None = None  # rad, direction the wind blows toward
    gusts: bool = True
    cx: float = 0.7  # -, Fossen 2021 gives 0.50–0.90
    cy: float = 0.8  # -, 0.70–0.95
    cn: float = 0.1  # -, 0.05–0.20
    name = "wind"

    def __post_init__(self):
        _finite("Wind.speed", self.speed, 0.0)
        if self.direction is not None:
            _finite("Wind.direction", self.direction)
        _finite("Wind.cx", self.cx, 0.0, 2.0)
        _finite("Wind.cy", self.cy, 0.0, 2.0)
        _finite("Wind.cn", self.cn, 0.0, 1.0)

    def _fill(self, dp, rng, vessel):
        o = DP_WIND
        dp[o] = self.speed
        dp[o + 1] = _direction(rng, self.direction)
        dp[o + 2], dp[o + 3], dp[o + 4] = self.cx, self.cy, self.cn
        dp[o + 5] = 0.5 * RHO_AIR
        if self.gusts and self.speed > 0.0:
            lam = vessel.scale
            u_full = self.speed / math.sqrt(lam)  # the gust spectrum is defined at full scale
            edges = np.geomspace(0.001, 0.2, NG + 1)  # Hz, full scale
            f = edges[:-1] + rng.uniform(0.0, 1.0, NG) * np.diff(edges)
            amp = np.sqrt(2.0 * harris(f, u_full) * np.diff(edges)) * math.sqrt(lam)
            om = 2.0 * math.pi * f / math.sqrt(lam)
            ph = rng.uniform(0.0, 2.0 * math.pi, NG)
            base = o + 6
            dp[base : base + 3 * NG : 3], dp[base + 1 : base + 3 * NG : 3], dp[base + 2 : base + 3 * NG : 3] = (
                amp,
                om,
                ph,
            )
        dp[DP_WIND_ON] = 1.0 if self.speed > 0.0 else 0.0


def jonswap(omega, hs: float, tp: float, gamma: float = 3.3):
    """JONSWAP spectrum S(ω) [m²·s/rad] normalised so that 4√m0 = H_s (DNV-RP-C205, §3.5.5)."""
    omega = np.asarray(omega, dtype=float)
    tp, gamma = float(tp), float(gamma)  # floats: the normalisation's cache hashes them
    return _jonswap_shape(omega, 2.0 * math.pi / tp, gamma) * (hs / 4.0) ** 2 / _jonswap_m0(tp, gamma)


def _jonswap_shape(omega: np.ndarray, wp: float, gamma: float) -> np.ndarray:
    """The unnormalised JONSWAP shape ω⁻⁵ exp(−1.25 (ω_p/ω)⁴) γ^exp(−(ω − ω_p)² / (2σ²ω_p²)), σ = 0.07 for ω ≤ ω_p
    and 0.09 above (DNV-RP-C205, §3.5.5, without its normalising factor)."""
    sigma = np.where(omega <= wp, 0.07, 0.09)
    return (
        omega**-5.0 * np.exp(-1.25 * (wp / omega) ** 4) * gamma ** np.exp(-((omega - wp) ** 2) / (2 * sigma**2 * wp**2))
    )


@functools.lru_cache(maxsize=256)
def _jonswap_m0(tp: float, gamma: float) -> float:
    """m0 of :func:`_jonswap_shape` (trapezoid on a fine grid over [0.2, 6] ω_p), the same for every realisation of
    one (T_p, γ): kept, as a sea state's every reset asks for it."""
    wp = 2.0 * math.pi / tp
    w = np.linspace(0.2 * wp, 6.0 * wp, 4000)
    return np.trapezoid(_jonswap_shape(w, wp, gamma), w)


@dataclass(frozen=True)
class Waves(Disturbance):
    """Irregular waves: JONSWAP spectrum, first-order (wave-frequency) forces and mean drift.

    NW components at jittered frequencies over [0.6 ω_p, 3 ω_p], amplitudes √(2 S Δω) rescaled so the
    realisation has exactly 4√m0 = H_s, random phases, directions spread normally by ``spreading``
    about the mean. Deep water (k = ω²/g). Forces: Froude–Krylov on the vessel's hulls (boxes of one hull's beam,
    scaled to the displaced volume; two pontoons for a catamaran) and mean drift (see the kernel).
    """

    hs: float = 1.0  # m, significant wave height
    tp: float = 6.0  # s, peak period
    direction: float | None = None  # rad, mean direction of propagation
    gamma: float = 3.3  # -, JONSWAP peak enhancement
    spreading: float = 0.3  # rad, std of component directions (0 = long-crested)
    name = "waves"

    def __post_init__(self):
        _finite("Waves.hs", self.hs, 0.0)
        _finite("Waves.tp", self.tp, 0.0, lo_open=True)
        if self.direction is not None:
            _finite("Waves.direction", self.direction)
        _finite("Waves.gamma", self.gamma, 1.0, 10.0)
        _finite("Waves.spreading", self.spreading, 0.0, math.pi)

    def _fill(self, dp, rng, vessel):
        beta0 = _direction(rng, self.direction)
        wp = 2.0 * math.pi / self.tp
        edges = np.linspace(0.6 * wp, 3.0 * wp, NW + 1)
        om = edges[:-1] + rng.uniform(0.0, 1.0, NW) * np.diff(edges)
        amp = np.sqrt(2.0 * jonswap(om, max(self.hs, 1e-12), self.tp, self.gamma) * np.diff(edges))
        amp *= (self.hs / 4.0) / math.sqrt(0.5 * np.sum(amp**2))  # exact H_s for this realisation
        ph = rng.uniform(0.0, 2.0 * math.pi, NW)
        beta = beta0 + self.spreading * rng.standard_normal(NW)
        k = om**2 / G
        T = vessel.draft
        P = RHO_WATER * G * amp * (1.0 - np.exp(-k * T)) / k
        qd = 0.5 * RHO_WATER * G * amp**2 * (1.0 - np.exp(-2.0 * k * T))  # crude reflection factor R(k)
        pack_waves(dp, P, om, k, beta, ph, qd)
        dp[DP_WAVE_ON] = 1.0 if self.hs > 0.0 else 0.0


def pack_waves(dp, P, omega, k, beta, phase, q_drift) -> None:
    """Write NW wave components into a disturbance vector's wave block (layout ``_kernel.W_*``: field by field),
    with the fields the kernel derives from them: the wave vector (k cos β, k sin β) [rad/m] and q_drift/k² [N].

    P [N/m] pressure factor ρ g a (1 − e^{−kT})/k, ω [rad/s], k [rad/m], β [rad, toward], φ [rad], q_drift [N/m²]:
    arrays (or scalars) of NW entries each. The wave flag is the caller's."""
    k = np.broadcast_to(np.asarray(k, dtype=float), (NW,))
    beta = np.broadcast_to(np.asarray(beta, dtype=float), (NW,))
    q_drift = np.broadcast_to(np.asarray(q_drift, dtype=float), (NW,))
    fields = (P, omega, k, beta, phase, q_drift, k * np.cos(beta), k * np.sin(beta), q_drift / (k * k))
    for f_i, arr in enumerate(fields):
        dp[DP_WAVE + f_i * NW : DP_WAVE + (f_i + 1) * NW] = arr


def wave_fields(dp) -> np.ndarray:
    """The wave block of a disturbance vector as a (WAVE_FIELDS, NW) view: row f is field f (``_kernel.W_*``) of
    every component."""
    return dp[DP_WAVE : DP_WAVE + WAVE_FIELDS * NW].reshape(WAVE_FIELDS, NW)


# ---- sea states -------------------------------------------------------------------------------------
# One table: "Open ocean annual sea state occurrences for the North Atlantic", S. L. Bales (1983),
# "Designing ships to the natural environment", Naval Engineers Journal 95(2); the NATO standard
# environment (Bales, Lee & Voelker 1981, DTNSRDC/SPD-0919-01; STANAG 4194). Per sea state: H_s range and
# mean [m]; sustained wind speed range and mean [kn] at 19.5 m above the surface; modal (peak) period T_p,
# 5–95 % range and most probable value [s]. Row "0–1" is used for sea state 1.
KNOT = 1852.0 / 3600.0  # m/s
_BALES_NORTH_ATLANTIC = {
    1: ((0.0, 0.1), 0.05, (0.0, 6.0), 3.0, None, None),
    2: ((0.1, 0.5), 0.3, (7.0, 10.0), 8.5, (3.3, 12.8), 7.5),
    3: ((0.5, 1.25), 0.88, (11.0, 16.0), 13.5, (5.0, 14.8), 7.5),
    4: ((1.25, 2.5), 1.88, (17.0, 21.0), 19.0, (6.1, 15.2), 8.8),
    5: ((2.5, 4.0), 3.25, (22.0, 27.0), 24.5, (8.3, 15.5), 9.7),
    6: ((4.0, 6.0), 5.0, (28.0, 47.0), 37.5, (9.8, 16.2), 12.4),
}
# Mean current per sea state [m/s, full scale]: this project's own assumption (currents are not driven by
# the local sea state; these only make harder sea states harder), not part of the table.
_SEA_CURRENT = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)


def wind_at_height(speed: float, height: float, ref_height: float = 19.5) -> float:
    """Wind speed [m/s] at ``height`` [m] from the speed at ``ref_height`` [m] by the 1/7 power law
    V2 = V1 (h2/h1)^(1/7), the conversion the table's source prescribes."""
    return speed * (height / ref_height) ** (1.0 / 7.0)


def pm_peak_period(u195: float) -> float:
    """Peak period [s] of a fully developed Pierson–Moskowitz sea for wind U_19.5 [m/s]:
    ω_p = 0.877 g / U_19.5 (Pierson & Moskowitz 1964)."""
    return 2.0 * math.pi * u195 / (0.877 * G)


def dnv_gamma(hs: float, tp: float) -> float:
    """JONSWAP peak-enhancement γ recommended for given H_s [m] and T_p [s] (DNV-RP-C205, §3.5.5.5):
    5 for T_p/√H_s ≤ 3.6, exp(5.75 − 1.15 T_p/√H_s) up to 5, and 1 (Pierson–Moskowitz) beyond."""
    ratio = tp / math.sqrt(hs)
    if ratio <= 3.6:
        return 5.0
    if ratio < 5.0:
        return math.exp(5.75 - 1.15 * ratio)
    return 1.0


def _sea_state_row(level: int) -> dict:
    if level == 0:
        return {"hs": 0.0, "tp": 1.0, "gamma": 1.0, "wind": 0.0, "wind_19_5": 0.0, "current": 0.0,
                "hs_range": (0.0, 0.0), "tp_range": (1.0, 1.0), "wind_range": (0.0, 0.0)}  # fmt: skip
    hs_range, hs, wind_range, wind_kn, tp_range, tp = _BALES_NORTH_ATLANTIC[level]
    u195 = wind_kn * KNOT
    if tp is None:  # the table gives no period for sea state 0–1: a fully developed sea for its wind
        tp = pm_peak_period(u195)
        tp_range = (tp, tp)
    return {
        "hs": hs,
        "tp": tp,
        "gamma": dnv_gamma(hs, tp),
        "wind": wind_at_height(u195, 10.0),  # m/s at 10 m, the height the wind model is defined at
        "wind_19_5": u195,
        "current": _SEA_CURRENT[level],
        "hs_range": hs_range,
        "tp_range": tp_range,
        "wind_range": tuple(wind_at_height(w * KNOT, 10.0) for w in wind_range),
    }


#: Full-scale sea states 0–6: H_s [m], most probable T_p [s], JONSWAP γ (DNV rule, = 1: Pierson–Moskowitz),
#: mean wind at 10 m [m/s] (and at 19.5 m), the project's current [m/s], and the table's ranges.
SEA_STATE_TABLE: dict[int, dict] = {lvl: _sea_state_row(lvl) for lvl in range(7)}


@dataclass(frozen=True)
class SeaState(Disturbance):
    """A consistent combination of waves, wind and current for sea state ``level`` (0–6).

    Waves: JONSWAP with the table's mean H_s, most probable T_p and DNV's γ for that pair (γ = 1 for
    every row: the open-ocean most probable periods are long, so the spectrum is Pierson–Moskowitz);
    wind: the table's mean wind converted from 19.5 m to 10 m. Values in :data:`SEA_STATE_TABLE` are
    full scale; for a model of scale λ (``vessel.scale``) they
    are Froude-scaled: H_s·λ, T_p·√λ, wind and current speeds ·√λ. Wind and waves share a mean
    direction (drawn from the generator); the current's direction is drawn independently.
    """

    level: int = 3
    direction: float | None = None  # rad, wind/wave direction (toward); None = random
    name = "sea-state"

    def __post_init__(self):
        if (
            isinstance(self.level, bool)
            or not isinstance(self.level, (int, np.integer))
            or not 0 <= int(self.level) <= 6
        ):
            raise ValueError(f"sea_state (SeaState.level) must be an integer in 0..6, got {self.level!r}")
        object.__setattr__(self, "level", int(self.level))

    def parts(self, vessel: VesselParams, direction: float) -> tuple[Disturbance, ...]:
        row = SEA_STATE_TABLE[self.level]
        lam = vessel.scale
        sq = math.sqrt(lam)
        return (
            Waves(hs=row["hs"] * lam, tp=row["tp"] * sq, direction=direction, gamma=row["gamma"]),
            Wind(speed=row["wind"] * sq, direction=direction),
            Current(speed=row["current"] * sq, speed_std=0.2 * row["current"] * sq, time_constant=300.0 * sq),
        )

    def _fill(self, dp, rng, vessel):
        if self.level == 0:
            return
        direction = _direction(rng, self.direction)
        for part in self.parts(vessel, direction):
            part._fill(dp, rng, vessel)


#: The sea state each vessel is designed to work in, by name; every other vessel: sea state 3 (a ship, or a model in
#: Froude-scaled sea state 3). A full-scale 2 m craft is held to sea state 2 (H_s 0.3 m): the Otter (docs/otter.md).
DESIGN_SEA_STATE: dict[str, int] = {"otter": 2}


def design_sea_state(vessel: VesselParams | str) -> int:
    """The design sea state of ``vessel`` (:data:`DESIGN_SEA_STATE`, else 3): the coverage matrix's rough condition
    (``usv_gym.coverage``) and the current its preset paths are made feasible against
    (``usv_gym.paths.feasibility``)."""
    return DESIGN_SEA_STATE.get(get_vessel(vessel).name, 3)


_BLOCK_FLAG = {"paper": DP_SIN_ON, "current": DP_CUR_ON, "wind": DP_WIND_ON, "waves": DP_WAVE_ON}


@dataclass(frozen=True)
class Composite(Disturbance):
    """Several disturbances acting together (each kind at most once; a SeaState counts as waves, wind and current)."""

    parts: tuple[Disturbance, ...] = field(default_factory=tuple)
    name = "composite"

    def __post_init__(self):
        parts = tuple(self.parts)
        kinds: list[str] = []
        for p in parts:
            if not isinstance(p, Disturbance):
                raise ValueError(f"Composite parts must be Disturbance instances, got {p!r}")
            kinds += (
                ["waves", "wind", "current"] if isinstance(p, SeaState) else [p.name] if p.name in _BLOCK_FLAG else []
            )
        dup = {k for k in kinds if kinds.count(k) > 1}
        if dup:
            raise ValueError(f"Composite: each disturbance kind may appear once; repeated: {sorted(dup)}")
        object.__setattr__(self, "parts", parts)

    def _fill(self, dp, rng, vessel):
        for p in self.parts:
            if p.enabled:
                p._fill(dp, rng, vessel)

    def components(self):
        return self.parts


DISTURBANCE_NAMES = ("none", "paper", "current", "wind", "waves", "sea-state")


def make_disturbance(
    spec,
    vessel: VesselParams,
    *,
    sea_state: int | None = 3,
    paper_amplitudes=(1e4, 1e2, 1e3),
    time_scale: float = 1.0,
) -> Disturbance:
    """Build a disturbance from a name, a ``"a+b"`` combination of names, a list of names, or an instance.

    Names: ``"none"``, ``"paper"`` (:class:`PaperSinusoid` with ``paper_amplitudes`` and ``time_scale``),
    ``"sea-state"`` (:class:`SeaState` at ``sea_state``), and ``"current"``, ``"wind"``, ``"waves"``:
    the matching part of that sea state (level 3 if ``sea_state`` is 0 or None), scaled to ``vessel``.
    """
    if isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str):
        names = [s.strip() for s in spec.split("+")]
    elif isinstance(spec, (list, tuple)):
        names = list(spec)
    else:
        raise ValueError(
            f"disturbance must be a Disturbance, a name or a list of names from {DISTURBANCE_NAMES}, got {spec!r}"
        )
    level = SeaState(3 if sea_state is None else sea_state).level
    single = dict((p.name, p) for p in SeaState(level or 3).parts(vessel, None))
    parts: list[Disturbance] = []
    for n in names:
        if n == "none":
            continue
        if n == "paper":
            parts.append(PaperSinusoid(amplitudes=tuple(paper_amplitudes), time_scale=time_scale))
        elif n == "sea-state":
            parts.append(SeaState(level))
        elif n in single:
            parts.append(single[n])
        else:
            raise ValueError(f"unknown disturbance {n!r}; valid names: {DISTURBANCE_NAMES} (combine with '+')")
    if not parts:
        return NoDisturbance()
    return parts[0] if len(parts) == 1 else Composite(tuple(parts))


_LIBRARY_KINDS = (NoDisturbance, PaperSinusoid, Current, Wind, Waves, SeaState, Composite)


def _library_made(d: Disturbance) -> bool:
    if type(d) not in _LIBRARY_KINDS:
        return False
    return all(_library_made(p) for p in d.parts) if type(d) is Composite else True


def fixed_realisation(dist: Disturbance, vessel: VesselParams) -> np.ndarray | None:
    """The packed realisation ``dist.sample(rng, vessel)`` returns whatever the generator, when it draws nothing from
    it (the paper's sinusoid, calm water, sea state 0, a disabled part, a composite of those), else None. Told by a
    draw from a throwaway generator: a sample that leaves the generator's state as it was read nothing from it, and
    the library's own classes read nothing else (an instance of another class, which might, gives None)."""
    if not _library_made(dist):
        return None
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    dp = dist.sample(rng, vessel)
    return dp if rng.bit_generator.state == before else None
