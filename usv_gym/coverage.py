"""Coverage matrix: every vessel × path preset × controller × {calm, rough} from random starts.

Each cell runs the scenario ``paper-line`` with its path replaced, ``initial_state=None`` (a random start
0.5–3 L off the path, heading error ≤ 45°), a horizon of :data:`HORIZON` reference seconds (scaled to the
vessel like every scenario number) and the steady window over its second half. "Rough" is sea state 3,
or 2 for full-scale small craft listed in :data:`ROUGH_SEA_STATE` (the Otter). Criteria (issue 14):

* converged: the position error stays below L/32 from some time on (``t_conv`` finite);
* SMC, AISMC-NDO and RL-SMC: steady-window RMSE ≤ 0.05 L calm, ≤ 0.15 L rough; PID: converged.

RL-SMC (the shipped policy, or ``model``) runs where it applies: on the vessel it was trained on (its record's
scenario), not on the others, whose cells stay empty.

All cells of one (vessel, path, condition) run as one batch of the native vector env (every controller
sees the same seeds, hence the same paths, starts and sea). Public API::

    rows = run_matrix(vessels, paths, controllers, conditions, seeds)   # list of dicts, one per episode
    cells = aggregate(rows)                                              # one dict per cell (worst seed)
    write_matrix(rows, out_dir)                                          # CSV + markdown + heat-map PNG
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Sequence

import numpy as np

from .disturbances import DESIGN_SEA_STATE, design_sea_state
from .io import atomic_save, atomic_write_text
from .metrics import convergence_time, rmse, steady_mask
from .paths import PATH_NAMES
from .scenarios import make_scenario
from .vessels import get_vessel

__all__ = [
    "VESSELS",
    "PATHS",
    "CONTROLLERS",
    "RL_SMC",
    "CONDITIONS",
    "HORIZON",
    "ROUGH_SEA_STATE",
    "RMSE_LIMIT",
    "cell_scenario",
    "run_group",
    "run_matrix",
    "aggregate",
    "passes",
    "write_matrix",
    "wave_frequency_motion",
    "wave_motion_floor",
    "current_error_std",
    "current_reach",
]

VESSELS = ("djp-monohull", "cybership2", "otter")
PATHS = PATH_NAMES
CONTROLLERS = ("pid", "smc", "aismc-ndo")  # the analytic controllers, on every vessel
RL_SMC = "rl-smc"  # the learned gain schedule, on its training vessel only (run_matrix)
CONDITIONS = ("calm", "rough")
HORIZON = 300.0  # s for the paper's vessel (the "random" scenario's horizon), scaled to each hull
ROUGH_SEA_STATE = DESIGN_SEA_STATE  # the vessels' design sea states (usv_gym.disturbances); every other vessel: 3
RMSE_LIMIT = {"calm": 0.05, "rough": 0.15}  # × L, steady-window RMSE for SMC and AISMC-NDO
CONVERGENCE_FRACTION = 1.0 / 32.0  # × L
LATE_FRACTION = 0.9  # a pass whose worst seed converges after this share of the run is marked marginal (‡)


def rough_sea_state(vessel: str) -> int:
    """The rough column's sea state: the vessel's design sea state (:func:`usv_gym.disturbances.design_sea_state`)."""
    return design_sea_state(vessel)


def cell_scenario(vessel: str, path: str, condition: str) -> dict:
    """Scenario keywords of one cell (for ``gymnasium.make("USVPathTracking-v0", **kw)`` or the vector env)."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    kw = dict(
        scenario="paper-line",
        vessel=vessel,
        path=path,
        disturbance="none",
        initial_state=None,
        horizon=HORIZON,
        steady_from=0.5 * HORIZON,
    )
    if condition == "rough":  # calm passes no sea state (the env warns that disturbance="none" ignores one)
        kw.update(disturbance="sea-state", sea_state=rough_sea_state(vessel))
    return kw


def wave_frequency_motion(force, dt: float, mass: float, damping: float, w_cut: float) -> np.ndarray:
    """Position response [m] of m ẍ + d ẋ = F(t) to the part of the force series ``force`` [N] (step ``dt`` [s])
    above ``w_cut`` [rad/s]: x(ω) = F(ω)/(−m ω² + i ω d) for ω > w_cut, 0 below (the low-frequency part is the
    controller's). Periodic (FFT) response: the series should span many wave periods."""
    f = np.asarray(force, dtype=float)
    if f.ndim != 1 or len(f) < 4 or not np.all(np.isfinite(f)):
        raise ValueError("force must be a finite 1-D series of at least 4 samples")
    if not (dt > 0.0 and mass > 0.0 and damping >= 0.0 and w_cut >= 0.0):
        raise ValueError(
            f"need dt > 0 [s], mass > 0 [kg], damping >= 0 [kg/s], w_cut >= 0 [rad/s]; "
            f"got dt={dt!r}, mass={mass!r}, damping={damping!r}, w_cut={w_cut!r}"
        )
    w = 2.0 * math.pi * np.fft.rfftfreq(len(f), dt)
    F = np.fft.rfft(f)
    H = np.zeros_like(F)
    hi = w > w_cut
    H[hi] = 1.0 / (-mass * w[hi] ** 2 + 1j * w[hi] * damping)
    return np.fft.irfft(F * H, len(f))


def wave_motion_floor(vessel: str, sea_state: int, heading: float, periods: float = 300.0, seed: int = 0) -> dict:
    """The first-order (wave-frequency) motion of ``vessel`` whose low-frequency motion is perfectly controlled.

    The env's own wave model (:class:`usv_gym.disturbances.Waves` of the sea state, Froude-scaled for a model)
    is evaluated along a straight run at the design speed, at ``heading`` [rad] relative to the mean wave
    direction (0 = following, π/2 = beam), over ``periods`` peak periods. The surge and sway forces above
    0.3 ω_p drive the rigid-body inertia with added mass and the linear damping (:func:`wave_frequency_motion`);
    everything below is left to the controller. Sway above the wave cut-off is beyond any controller of a hull
    without a sway actuator (a yaw moment moves the position only through the course loop), so the sway part is
    a hard floor. Returns standard deviations [m] of surge and sway motion, the RMS of the horizontal
    displacement, its 99th percentile, L/32 and the fraction of time the displacement exceeds L/32.
    """
    from .disturbances import SeaState

    ves = get_vessel(vessel)
    waves = SeaState(sea_state).parts(ves, 0.0)[0]
    real = waves.realise(np.random.default_rng(seed), ves)
    wp = 2.0 * math.pi / max(waves.tp, 1e-12)
    dt = waves.tp / 20.0
    t = np.arange(int(periods * 20)) * dt
    U = ves.u_design
    c, s = math.cos(heading), math.sin(heading)
    F = np.array([real.force(tt, (U * tt * c, U * tt * s, heading, U, 0.0, 0.0)) for tt in t])
    M = ves.M
    x = wave_frequency_motion(F[:, 0] - F[:, 0].mean(), dt, float(M[0, 0]), -ves.X_u, 0.3 * wp)
    y = wave_frequency_motion(F[:, 1] - F[:, 1].mean(), dt, float(M[1, 1]), -ves.Y_v, 0.3 * wp)
    d = np.hypot(x, y)
    L32 = CONVERGENCE_FRACTION * ves.length
    return {
        "hs": waves.hs,
        "tp": waves.tp,
        "surge_std": float(x.std()),
        "sway_std": float(y.std()),
        "rms": float(np.sqrt(np.mean(d * d))),
        "p99": float(np.quantile(d, 0.99)),
        "L_over_32": L32,
        "fraction_above": float(np.mean(d > L32)),
    }


def current_error_std(sigma: float, corner: float, w_b: float, drift_estimate: bool = True) -> float:
    """Stationary std [m] of the cross-track error e of ė = −ω_b e + (c − ĉ) driven by a first-order Gauss–Markov
    current fluctuation c (std ``sigma`` [m/s], corner ``corner`` = 1/T_c [1/s]; ċ = −a c + w), with the LOS law's
    drift estimate ĉ̇ = γ_c e at γ_c = ω_b²/8 (``controllers.defaults``: damping ratio √2), i.e.
    e/c = s/(s² + ω_b s + γ_c), or without it (e/c = 1/(s + ω_b): σ²/(ω_b(ω_b + a)) in closed form). Exact, from the
    Lyapunov equation of the state (c, e, ĉ)."""
    from scipy.linalg import solve_continuous_lyapunov

    if not (sigma >= 0.0 and corner > 0.0 and w_b > 0.0 and math.isfinite(sigma + corner + w_b)):
        raise ValueError(
            f"need sigma >= 0 [m/s], corner > 0 [1/s], w_b > 0 [rad/s]; got {sigma!r}, {corner!r}, {w_b!r}"
        )
    g = w_b * w_b / 8.0 if drift_estimate else 0.0
    A = np.array([[-corner, 0.0, 0.0], [1.0, -w_b, -1.0], [0.0, g, 0.0]])
    if not drift_estimate:
        A[2, 2] = -1.0  # ĉ ≡ 0 (decoupled, stable)
        A[1, 2] = 0.0
    Q = np.zeros((3, 3))
    Q[0, 0] = 2.0 * corner * sigma * sigma  # white-noise intensity of a process with variance σ²
    P = solve_continuous_lyapunov(A, -Q)
    return float(math.sqrt(max(P[1, 1], 0.0)))


def current_reach(vessel: str, sea_state: int = 3) -> dict:
    """How far the rough sea state's current is from what a hull steered by yaw moment alone can reject.

    The current's fluctuation (:class:`usv_gym.disturbances.SeaState` part, Froude-scaled: speed std σ_V, direction
    std σ_β about the mean V_c, time constant T_c) acts across the path with σ_c = √(σ_V² + (V_c σ_β)²). Through the
    LOS cross-track loop of the vessel's default design (ω_b = U/Δ at the design speed, with the drift estimate) it
    leaves ``sigma_e`` (:func:`current_error_std`); ``w_needed`` is the ω_b at which 3σ_e = L/32 (the convergence
    threshold), ``w_allowed`` = z/2, the bandwidth bound of the course's right-half-plane zero at the design speed
    (∞ on a minimum-phase hull; :func:`usv_gym.paths.feasibility.course_zero`). Lengths in m, rates in rad/s."""
    from scipy.optimize import brentq

    from controllers.defaults import design

    from .disturbances import SeaState
    from .paths.feasibility import course_zero

    ves = get_vessel(vessel)
    cur = SeaState(sea_state).parts(ves, 0.0)[2]
    sigma = math.hypot(cur.speed_std, cur.speed * cur.direction_std)
    a = 1.0 / cur.time_constant
    U = ves.u_design
    w_b = U / float(design(ves)["delta"])
    thr = CONVERGENCE_FRACTION * ves.length
    se = current_error_std(sigma, a, w_b)
    need = brentq(lambda w: 3.0 * current_error_std(sigma, a, w) - thr, 1e-4, 1e3) if sigma > 0.0 else 0.0
    return {
        "sigma_c": sigma,
        "time_constant": cur.time_constant,
        "w_b": w_b,
        "sigma_e": se,
        "sigma_e_L": se / ves.length,
        "w_needed": need,
        "w_allowed": 0.5 * course_zero(ves, U),
    }


def _notes(vessels) -> list[str]:
    """Numbers that put a rough column out of reach (hulls with a right-half-plane course zero only)."""
    out = []
    for v in vessels:
        r = current_reach(v, rough_sea_state(v))
        if math.isfinite(r["w_allowed"]):
            out.append(
                f"{get_vessel(v).name}, rough: the current's fluctuation (σ {r['sigma_c']:.4f} m/s, T_c "
                f"{r['time_constant']:.1f} s) leaves σ_e = {r['sigma_e_L']:.3f} L across the path at the LOS loop's "
                f"{r['w_b']:.3f} rad/s; 3σ_e ≤ L/32 needs {r['w_needed']:.2f} rad/s, "
                f"{r['w_needed'] / r['w_allowed']:.0f} × the {r['w_allowed']:.3f} rad/s (z/2) its right-half-plane "
                "course zero allows "
                "(usv_gym.coverage.current_reach; docs/controllers.md)."
            )
    return out


def run_group(
    vessel: str,
    path: str,
    condition: str,
    controllers: Sequence[str],
    seeds: Sequence[int],
    gains: dict[str, dict] | None = None,
    registry=None,
) -> list[dict]:
    """Every controller × seed of one (vessel, path, condition), as one batch of the evaluation runner (the
    library's closed loop). One dict per episode.
    ``gains`` maps a controller name to gain overrides for :func:`controllers.make` (to measure a design change).
    ``registry``: a :class:`usv_gym.evaluation.registry.ControllerRegistry` that builds the controllers (needed
    for ``rl-smc``); default :func:`controllers.make`."""
    from .evaluation.runner import run_scenario

    if registry is None:
        import controllers as ctrl_mod  # the library's controllers package (not a dependency of usv_gym's core)

        registry = ctrl_mod.make

    seeds = [int(s) for s in seeds]
    nc, ns = len(controllers), len(seeds)
    if nc == 0 or ns == 0:
        raise ValueError("controllers and seeds must not be empty")
    kw = cell_scenario(vessel, path, condition)
    scenario = make_scenario(kw.pop("scenario"), **kw)
    gains = gains or {}
    unknown = sorted(set(gains) - set(controllers))
    if unknown:
        raise ValueError(f"gains names controllers {unknown} that are not in controllers={list(controllers)}")
    # the library's one closed loop: every controller batched over the seeds, rows (controller, seed)
    run = run_scenario(scenario, list(controllers), seeds, make=lambda nm, v: registry(nm, v, **gains.get(nm, {})))
    ves = scenario.vessel_params
    L = ves.length
    n_steps, dt = len(run.t) - 1, run.dt
    lost = run.terminated
    steps = np.arange(n_steps + 1)[:, None]
    e = np.where(lost[None, :] & (steps >= run.end[None, :]), np.inf, run.epos)  # a lost row: ∞ from its end on
    t = np.arange(n_steps + 1) * dt
    m = steady_mask(t, scenario.steady_from_s)
    out = []
    for j, name in enumerate(controllers):
        for q, seed in enumerate(seeds):
            col = e[:, j * ns + q]
            tc = convergence_time(t, col, CONVERGENCE_FRACTION * L)
            out.append(
                {
                    "vessel": ves.name,
                    "path": path,
                    "controller": name,
                    "condition": condition,
                    "sea_state": rough_sea_state(vessel) if condition == "rough" else 0,
                    "seed": seed,
                    "e0_L": float(col[0] / L),
                    "rmse_ss_L": float(rmse(col[m]) / L) if np.all(np.isfinite(col[m])) else math.inf,
                    "t_conv": float(tc),
                    "horizon_s": float(t[-1]),
                    "converged": bool(math.isfinite(tc)),
                    "lost": bool(lost[j * ns + q]),
                }
            )
    return out


def run_matrix(
    vessels: Iterable[str] = VESSELS,
    paths: Iterable[str] = PATHS,
    controllers: Sequence[str] = CONTROLLERS,
    conditions: Iterable[str] = CONDITIONS,
    seeds: Sequence[int] = (0,),
    progress=None,
    gains: dict[str, dict] | None = None,
    rl_smc: bool = True,
    model: str | os.PathLike | None = None,
) -> list[dict]:
    """All cells (see :func:`run_group`, also for ``gains``); ``progress(msg)`` is called after each group if given.

    ``rl_smc``: add :data:`RL_SMC` (the policy ``model``, default the shipped one; skipped without a policy or the
    RL extra). RL-SMC, added so or listed in ``controllers``, runs only on the vessel it was trained on, where it
    applies."""
    if not isinstance(rl_smc, bool):
        raise ValueError(f"rl_smc must be True or False, got {rl_smc!r}")
    analytic = [c for c in controllers if c != RL_SMC]
    rl_vessel, registry = None, None
    if rl_smc or RL_SMC in controllers:
        from .evaluation.registry import ControllerRegistry

        registry = ControllerRegistry(model=model)
        rl_vessel = registry.rl_smc_vessel()
    rows = []
    for v in vessels:
        ctrls = analytic + ([RL_SMC] if get_vessel(v).name == rl_vessel else [])
        for p in paths:
            for cond in conditions:
                t0 = time.perf_counter()
                rows += run_group(v, p, cond, ctrls, seeds, gains, registry)
                if progress is not None:
                    progress(f"{get_vessel(v).name} {p} {cond}: {time.perf_counter() - t0:.1f} s")
    return rows


def passes(row: dict) -> bool:
    """The issue-14 criterion for one episode (or aggregated cell): converged, and for every controller but PID
    the steady RMSE within :data:`RMSE_LIMIT`."""
    if not row["converged"] or row.get("lost", False):
        return False
    if row["controller"] == "pid":
        return True
    return row["rmse_ss_L"] <= RMSE_LIMIT[row["condition"]]


def aggregate(rows: Iterable[dict]) -> list[dict]:
    """One dict per cell over its seeds: worst (max) steady RMSE / L, all-seeds convergence, pass count."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault((r["vessel"], r["path"], r["controller"], r["condition"]), []).append(r)
    out = []
    for (v, p, c, cond), rs in cells.items():
        worst = max(r["rmse_ss_L"] for r in rs)
        cell = {
            "vessel": v,
            "path": p,
            "controller": c,
            "condition": cond,
            "seeds": len(rs),
            "rmse_ss_L_max": worst,
            "rmse_ss_L_mean": float(np.mean([r["rmse_ss_L"] for r in rs])),
            "converged": all(r["converged"] for r in rs),
            "lost": any(r["lost"] for r in rs),
            "passed": sum(passes(r) for r in rs),
            "t_conv_max": max(r["t_conv"] for r in rs),  # s, the worst seed's (inf: one never converged)
        }
        # marginal: converged on every seed, but one only in the run's last (1 − LATE_FRACTION); the criterion
        # (below L/32 until the end of a finite run) counts it, the mark says how little margin it has
        horizon = max(r.get("horizon_s", math.inf) for r in rs)  # (rows written before horizon_s: never late)
        cell["late"] = bool(cell["converged"] and cell["t_conv_max"] > LATE_FRACTION * horizon)
        out.append(cell)
    return out


def _csv(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = [",".join(keys)]
    for r in rows:
        lines.append(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys))
    return "\n".join(lines) + "\n"


def _markdown(cells: list[dict]) -> str:
    ctrls = list(dict.fromkeys(c["controller"] for c in cells))
    conds = list(dict.fromkeys(c["condition"] for c in cells))
    head = "| vessel | path | " + " | ".join(f"{c} {d}" for d in conds for c in ctrls) + " |"
    lines = [
        "Steady-window RMSE / L (worst seed); `✗` = not converged below L/32 on every seed, "
        "`!` = over the RMSE limit (0.05 L calm, 0.15 L rough; all but PID); `–` = not run (RL-SMC runs on the "
        "vessel its policy was trained on); `‡` = converged on every seed, but on one only in the run's "
        f"last {1 - LATE_FRACTION:.0%}.",
        "",
        head,
        "|" + "---|" * (2 + len(ctrls) * len(conds)),
    ]
    index = {(c["vessel"], c["path"], c["controller"], c["condition"]): c for c in cells}
    for v, p in dict.fromkeys((c["vessel"], c["path"]) for c in cells):
        vals = []
        for d in conds:
            for c in ctrls:
                cell = index.get((v, p, c, d))
                if cell is None:
                    vals.append("–")
                    continue
                x = cell["rmse_ss_L_max"]
                mark = "" if cell["converged"] else " ✗"
                mark += " ‡" if cell.get("late") else ""
                if c != "pid" and x > RMSE_LIMIT[d]:  # both marks when a cell misses both criteria
                    mark += " !" if cell["converged"] else "!"
                vals.append(("lost" if math.isinf(x) else f"{x:.3f}") + mark)
        lines.append(f"| {v} | {p} | " + " | ".join(vals) + " |")
    n_pass = sum(c["passed"] == c["seeds"] for c in cells)
    n_late = sum(c["passed"] == c["seeds"] and c.get("late", False) for c in cells)
    lines += ["", f"{n_pass} of {len(cells)} cells meet the criteria on every seed ({n_late} of them marginally, ‡)."]
    if any(c["condition"] == "rough" for c in cells):
        notes = _notes(dict.fromkeys(c["vessel"] for c in cells))
        if notes:
            lines += ["", "Notes:", ""] + [f"* {n}" for n in notes]
    return "\n".join(lines) + "\n"


def _heatmap(cells: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrls = list(dict.fromkeys(c["controller"] for c in cells))
    conds = list(dict.fromkeys(c["condition"] for c in cells))
    rows_vp = list(dict.fromkeys((c["vessel"], c["path"]) for c in cells))
    cols = [(c, d) for d in conds for c in ctrls]
    index = {(c["vessel"], c["path"], c["controller"], c["condition"]): c for c in cells}
    z = np.full((len(rows_vp), len(cols)), np.nan)
    for a, (v, p) in enumerate(rows_vp):
        for b, (c, d) in enumerate(cols):
            cell = index.get((v, p, c, d))
            if cell is not None:
                z[a, b] = min(cell["rmse_ss_L_max"], 10.0)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cols), 0.8 + 0.32 * len(rows_vp)))
    im = ax.imshow(np.log10(np.clip(z, 1e-3, None)), cmap="viridis", vmin=-3, vmax=1, aspect="auto")
    for a, (v, p) in enumerate(rows_vp):
        for b, (c, d) in enumerate(cols):
            cell = index.get((v, p, c, d))
            if cell is None:
                continue
            txt = f"{cell['rmse_ss_L_max']:.3f}" if math.isfinite(cell["rmse_ss_L_max"]) else "lost"
            txt += "\n" + ("✗" if not cell["converged"] else "‡" if cell.get("late") else "")
            if c != "pid" and cell["rmse_ss_L_max"] > RMSE_LIMIT[d]:
                txt += "!"
            ax.text(b, a, txt, ha="center", va="center", fontsize=6, color="w" if z[a, b] < 0.05 else "k")
    ax.set_xticks(range(len(cols)), [f"{c}\n{d}" for c, d in cols], fontsize=7)
    ax.set_yticks(range(len(rows_vp)), [f"{v} / {p}" for v, p in rows_vp], fontsize=7)
    ax.set_title(
        "steady-window RMSE / L (worst seed); ✗ = not converged below L/32, ! = over the RMSE limit,\n"
        f"‡ = on some seed converged only in the run's last {1 - LATE_FRACTION:.0%}; blank = not run",
        fontsize=8,
    )
    fig.colorbar(im, ax=ax, label="log10(RMSE / L)")
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=130, format="png"))
    plt.close(fig)


def write_matrix(rows: list[dict], out_dir: str | os.PathLike, figure: bool = True) -> dict[str, str]:
    """Write ``episodes.csv`` (one row per episode), ``matrix.csv`` (one per cell), ``matrix.md`` and
    ``matrix.png`` (heat map) into ``out_dir``; returns their paths."""
    if not rows:
        raise ValueError("rows must not be empty")
    os.makedirs(out_dir, exist_ok=True)
    cells = aggregate(rows)
    paths = {
        "episodes": os.path.join(out_dir, "episodes.csv"),
        "matrix": os.path.join(out_dir, "matrix.csv"),
        "markdown": os.path.join(out_dir, "matrix.md"),
    }
    atomic_write_text(paths["episodes"], _csv(rows))
    atomic_write_text(paths["matrix"], _csv(cells))
    atomic_write_text(paths["markdown"], _markdown(cells))
    if figure:
        paths["figure"] = os.path.join(out_dir, "matrix.png")
        _heatmap(cells, paths["figure"])
    return paths
