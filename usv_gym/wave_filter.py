"""Wave filtering of a tracking error: its low-frequency part (the controller's) and its wave-frequency part.

A hull in waves moves at the encounter frequency whatever its controller does (first-order wave motion; the
position loops of a path-tracking controller are far slower than the waves, and a hull without a sway actuator
cannot cancel wave sway at all). Marine control practice keeps that motion out of the feedback and out of the
performance measure with a wave filter (Fossen 2021, *Handbook of Marine Craft Hydrodynamics and Motion
Control*, 2nd ed., §13.4 "wave filtering"; Balchen et al. 1976). Here the filter is an offline, zero-phase
analysis tool: it splits a recorded error into

    e = e_lf + e_wf,   e_lf = zero-phase Butterworth low-pass of e below ω_cut,   e_wf = e − e_lf

(forward–backward filtering, so e_lf has no lag and the split is exact by construction). With ω_cut = 0.3 ω_p,
the cut-off :func:`usv_gym.coverage.wave_motion_floor` uses, e_wf is the first-order wave motion the floor
estimates and e_lf what the guidance and inner loops are responsible for.

:func:`decompose_error` reports both parts over the steady window, the fraction of steady samples where the
wave-frequency part alone exceeds a threshold (L/32: the share of time no controller that leaves the waves
alone can meet the convergence criterion), and the convergence time of the raw and of the low-frequency error.
:func:`floor_along_reference` (per cell: :func:`floor_cells`) gives the other side: the first-order motion a hull
would have if its low-frequency motion were perfect, in the episode's own sea along its own reference, and whether
that motion alone (or its sway part, which no yaw moment cancels) ends above the threshold. The causal, in-the-loop
counterpart of the split is :func:`controllers.observers.wave_filter_row`.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import convergence_time

__all__ = ["low_pass", "split", "decompose_error", "decompose_cells", "floor_along_reference", "floor_cells"]


def _check(x, dt: float, w_cut: float) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim not in (1, 2) or a.shape[0] < 16 or not np.all(np.isfinite(a)):
        raise ValueError(f"x must be a finite (n,) or (n, k) series with n >= 16 samples, got shape {a.shape}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be > 0 [s], got {dt!r}")
    nyq = math.pi / dt
    if not (math.isfinite(w_cut) and 0.0 < w_cut < nyq):
        raise ValueError(f"w_cut must be in (0, π/dt = {nyq:.4g}) [rad/s], got {w_cut!r}")
    return a


def low_pass(x, dt: float, w_cut: float, order: int = 4) -> np.ndarray:
    """Zero-phase low-pass of ``x`` ((n,) or (n, k), sampled every ``dt`` [s]) below ``w_cut`` [rad/s]: a
    Butterworth filter of ``order`` run forward and backward (``scipy.signal.sosfiltfilt``; the amplitude response
    is |H(ω)|² = 1/(1 + (ω/ω_cut)^(2·order)), the phase is 0). Within two cut-off periods of either end the
    mirror padding lets a few per cent of a wave amplitude into the low-frequency part (tests/test_wave_filter.py)."""
    from scipy.signal import butter, sosfiltfilt

    a = _check(x, dt, w_cut)
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 10:
        raise ValueError(f"order must be an integer in [1, 10], got {order!r}")
    sos = butter(int(order), w_cut * dt / math.pi, btype="low", output="sos")  # Wn as a fraction of Nyquist
    # mirror (even) extension over two cut-off periods at each end. The default odd extension about the end value
    # makes the low-pass end on the last sample whatever its wave phase (the wave motion at the end of a run would
    # count as low-frequency error, and the end is where convergence is judged); the mirror keeps the local mean
    pad = min(a.shape[0] - 1, int(math.ceil(4.0 * math.pi / (w_cut * dt))))
    return sosfiltfilt(sos, a, axis=0, padtype="even", padlen=pad)


def split(x, dt: float, w_cut: float, order: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(low-frequency part, wave-frequency part) of ``x``; they add up to ``x`` exactly."""
    lf = low_pass(x, dt, w_cut, order)
    return lf, np.asarray(x, dtype=float) - lf


def decompose_error(t, err_xy, w_cut: float, threshold: float, steady_from: float, order: int = 4, course=None) -> dict:
    """Split the horizontal position error ``err_xy`` ((n, 2) [m], earth frame, at times ``t`` [s], uniform step)
    into its low- and wave-frequency parts (:func:`split`) and measure them against ``threshold`` [m].

    Returns (distances are norms of the 2-D parts, "ss" = the steady window t ≥ ``steady_from``):
    ``rmse_ss`` (raw), ``rmse_lf_ss``, ``rmse_wf_ss`` [m]; ``max_lf_ss``, ``p99_wf_ss`` [m];
    ``frac_wf_above`` (share of steady samples with |e_wf| > threshold); ``frac_raw_above``;
    ``t_conv`` and ``t_conv_lf`` [s] (from when the raw / low-frequency error stays below ``threshold``; inf if
    never). With ``course`` (the path course χ_p(t) [rad], (n,)) the wave part is also resolved along and across
    the path: ``rmse_wf_along_ss``, ``rmse_wf_cross_ss`` [m] and ``frac_wf_cross_above``, the share of steady
    samples where the cross-track wave motion alone exceeds ``threshold`` (on a hull steered by a yaw moment
    alone this is wave sway, which no controller cancels at wave frequency)."""
    tt = np.asarray(t, dtype=float)
    e = np.asarray(err_xy, dtype=float)
    if e.ndim != 2 or e.shape[1] != 2 or tt.shape != (e.shape[0],):
        raise ValueError(f"err_xy must be (n, 2) and t (n,), got {e.shape} and {tt.shape}")
    if not (math.isfinite(threshold) and threshold > 0.0):
        raise ValueError(f"threshold must be > 0 [m], got {threshold!r}")
    dt = float(np.mean(np.diff(tt))) if len(tt) > 1 else math.nan
    if not (dt > 0.0 and np.allclose(np.diff(tt), dt, rtol=1e-6, atol=1e-9)):
        raise ValueError("t must be increasing with a uniform step")
    lf, wf = split(e, dt, w_cut, order)
    d, d_lf, d_wf = np.hypot(e[:, 0], e[:, 1]), np.hypot(lf[:, 0], lf[:, 1]), np.hypot(wf[:, 0], wf[:, 1])
    ss = tt >= steady_from
    if not np.any(ss):
        raise ValueError(f"steady_from = {steady_from!r} s leaves no sample (t ends at {tt[-1]:.4g} s)")

    def rms(z):
        return float(np.sqrt(np.mean(z[ss] ** 2)))

    out = {}
    if course is not None:
        chi = np.asarray(course, dtype=float)
        if chi.shape != tt.shape or not np.all(np.isfinite(chi)):
            raise ValueError(f"course must be a finite (n,) series like t, got shape {chi.shape}")
        along = wf[:, 0] * np.cos(chi) + wf[:, 1] * np.sin(chi)  # the wave part in the path frame of χ_p
        cross = -wf[:, 0] * np.sin(chi) + wf[:, 1] * np.cos(chi)
        out = {
            "rmse_wf_along_ss": rms(along),
            "rmse_wf_cross_ss": rms(cross),
            "frac_wf_cross_above": float(np.mean(np.abs(cross[ss]) > threshold)),
        }
    return out | {
        "rmse_ss": rms(d),
        "rmse_lf_ss": rms(d_lf),
        "rmse_wf_ss": rms(d_wf),
        "max_lf_ss": float(d_lf[ss].max()),
        "p99_wf_ss": float(np.quantile(d_wf[ss], 0.99)),
        "frac_wf_above": float(np.mean(d_wf[ss] > threshold)),
        "frac_raw_above": float(np.mean(d[ss] > threshold)),
        "t_conv": float(convergence_time(tt, d, threshold)),
        "t_conv_lf": float(convergence_time(tt, d_lf, threshold)),
    }


def decompose_cells(
    vessel: str,
    paths=None,
    condition: str = "rough",
    controllers=("pid", "smc", "aismc-ndo"),
    seeds=(0, 1, 2),
    w_cut_ratio: float = 0.3,
    gains: dict[str, dict] | None = None,
) -> list[dict]:
    """:func:`decompose_error` for every coverage-matrix cell of ``vessel`` (:mod:`usv_gym.coverage`: same
    scenario, random start, steady window and L/32 threshold), one dict per (path, controller, seed).

    The cut-off is ``w_cut_ratio`` × the peak frequency of the sea state the cell draws (0.3 ω_p, as
    :func:`usv_gym.coverage.wave_motion_floor`). Distances are also given per length L (keys ending ``_L``).
    Each seed runs alone, since the runner keeps full histories for its first seed only."""
    import controllers as ctrl_mod  # the library's controllers package (not a dependency of usv_gym's core)

    from . import coverage
    from .disturbances import SeaState
    from .evaluation.runner import run_scenario
    from .scenarios import make_scenario
    from .vessels import get_vessel

    ves = get_vessel(vessel)
    # the rough sea state's peak period, also for calm cells (no waves: the same band, so the columns compare)
    tp = SeaState(coverage.rough_sea_state(vessel)).parts(ves, 0.0)[0].tp
    if not (math.isfinite(w_cut_ratio) and w_cut_ratio > 0.0):
        raise ValueError(f"w_cut_ratio must be > 0, got {w_cut_ratio!r}")
    w_cut = w_cut_ratio * 2.0 * math.pi / tp
    L = ves.length
    thr = coverage.CONVERGENCE_FRACTION * L
    gains = gains or {}
    names = list(controllers)
    out = []
    for path in coverage.PATHS if paths is None else paths:
        kw = coverage.cell_scenario(vessel, path, condition)
        sc = make_scenario(kw.pop("scenario"), **kw)
        for seed in seeds:
            run = run_scenario(sc, names, [int(seed)], make=lambda nm, v: ctrl_mod.make(nm, v, **gains.get(nm, {})))
            for ci, name in enumerate(names):
                m = int(run.end[ci]) + 1  # a lost run is judged on what it ran
                e = run.state[:m, ci, :2] - run.ref[:m, ci, :2]
                chi = np.arctan2(run.ref[:m, ci, 3], run.ref[:m, ci, 2])  # path course from the reference velocity
                d = decompose_error(run.t[:m], e, w_cut, thr, sc.steady_from_s, course=chi)
                d.update({k + "_L": v / L for k, v in d.items() if k.startswith(("rmse", "max", "p99"))})
                d.update(
                    vessel=ves.name,
                    path=path,
                    controller=name,
                    condition=condition,
                    seed=int(seed),
                    w_cut=w_cut,
                    lost=bool(run.terminated[ci]),
                )
                out.append(d)
    return out


def floor_along_reference(scenario, seed: int, w_cut_ratio: float = 0.3, pad: float = 120.0) -> dict:
    """The first-order wave motion of a hull that tracks the reference of ``scenario`` perfectly at low frequency,
    in the sea and on the path the episode of ``seed`` draws (the env's own reset: the same waves, wind, current and,
    for the random preset, the same path as the coverage matrix's episode of that seed).

    Along the reference p_d(t) with the hull's heading on the path course χ_p(t) and its speed U_p(t), the
    environmental surge and sway forces (:class:`usv_gym.disturbances.Realisation`) above ``w_cut_ratio`` × ω_p
    drive the rigid-body inertia with added mass and the linear damping (:func:`usv_gym.coverage.wave_frequency_motion`,
    as :func:`usv_gym.coverage.wave_motion_floor` does on a straight run); everything below is the controller's.
    That motion is the least raw error any controller steering by thrust and yaw moment alone leaves: its sway part
    no yaw moment cancels at wave frequency, and its surge part only a thrust loop faster than the waves could. The
    series runs ``pad`` [s] past the horizon so the periodic (FFT) response does not fold the start into the end,
    where convergence is judged.

    Returns, over the scenario's steady window: ``rms``, ``along_rms``, ``cross_rms``, ``max`` [m] of the floor; the
    share of steady samples above L/32 (``frac_above``), the floor's own convergence time ``t_conv`` [s] (inf: a
    controller that leaves the wave-frequency motion alone ends above L/32 on this episode) and its last time above
    L/32 (``t_last``); the same for the cross-track (sway) part alone, the hard floor (``cross_max``,
    ``cross_frac_above``, ``cross_t_conv``, ``cross_t_last``: with ``cross_t_conv`` = inf no controller without a sway
    force meets the raw convergence criterion on this episode)."""
    from gymnasium.utils import seeding

    from . import coverage
    from .core import Simulator
    from .disturbances import Realisation, SeaState
    from .metrics import convergence_time
    from .paths._kernel import path_eval

    sc = scenario
    sim = Simulator(sc, 1)
    sim.reset_row(0, seeding.np_random(int(seed))[0], None)
    ves = sim.vessel
    L = ves.length
    thr = coverage.CONVERGENCE_FRACTION * L
    dt = sim.dt
    n = sim.n_steps + 1
    t = np.arange(n + int(math.ceil(pad / dt))) * dt
    real = Realisation(sim.dp[0].copy(), ves)
    pp = sim.pp[:1].copy()
    F = np.zeros((len(t), 2))
    for k, tk in enumerate(t):
        xd, yd, vx, vy, _, _ = path_eval(pp, 0, float(tk))
        F[k] = real.force(float(tk), (xd, yd, math.atan2(vy, vx), math.hypot(vx, vy), 0.0, 0.0))[:2]
    level = int(sim.sea_state[0]) if getattr(sc, "disturbance", "none") != "none" else 0
    tp = SeaState(level if level > 0 else 3).parts(ves, 0.0)[0].tp
    w_cut = w_cut_ratio * 2.0 * math.pi / tp
    M = ves.M
    along = coverage.wave_frequency_motion(F[:, 0] - F[:, 0].mean(), dt, float(M[0, 0]), -ves.X_u, w_cut)[:n]
    cross = coverage.wave_frequency_motion(F[:, 1] - F[:, 1].mean(), dt, float(M[1, 1]), -ves.Y_v, w_cut)[:n]
    d = np.hypot(along, cross)
    tt = t[:n]
    ss = tt >= sc.steady_from_s
    above = np.nonzero(d > thr)[0]
    c_above = np.nonzero(np.abs(cross) > thr)[0]
    return {
        "cross_max": float(np.abs(cross[ss]).max()),
        "cross_frac_above": float(np.mean(np.abs(cross[ss]) > thr)),
        "cross_t_conv": float(convergence_time(tt, np.abs(cross), thr)),
        "cross_t_last": float(tt[c_above[-1]]) if len(c_above) else 0.0,
        "rms": float(np.sqrt(np.mean(d[ss] ** 2))),
        "along_rms": float(np.sqrt(np.mean(along[ss] ** 2))),
        "cross_rms": float(np.sqrt(np.mean(cross[ss] ** 2))),
        "max": float(d[ss].max()),
        "frac_above": float(np.mean(d[ss] > thr)),
        "t_conv": float(convergence_time(tt, d, thr)),
        "t_last": float(tt[above[-1]]) if len(above) else 0.0,
        "w_cut": w_cut,
    }


def floor_cells(vessel: str, paths=None, seeds=(0, 1, 2), condition: str = "rough") -> list[dict]:
    """:func:`floor_along_reference` for every coverage-matrix path of ``vessel`` and seed (the floor is the same for
    every controller: it depends on the episode's path and sea, not on the control). One dict per (path, seed), with
    the distances also per length L (keys ending ``_L``)."""
    from . import coverage
    from .scenarios import make_scenario
    from .vessels import get_vessel

    L = get_vessel(vessel).length
    out = []
    for path in coverage.PATHS if paths is None else paths:
        kw = coverage.cell_scenario(vessel, path, condition)
        sc = make_scenario(kw.pop("scenario"), **kw)
        for seed in seeds:
            f = floor_along_reference(sc, int(seed))
            f.update({k + "_L": f[k] / L for k in ("rms", "along_rms", "cross_rms", "max", "cross_max")})
            f.update(vessel=get_vessel(vessel).name, path=path, condition=condition, seed=int(seed))
            out.append(f)
    return out
