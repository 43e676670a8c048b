"""The PNG figures of an evaluation: the paper's Figures 3–13 for the first seed of each scenario (paths,
tracking, position and velocity errors, control outputs, NDO estimate), the printed law (E1), the fixed-time
study and, when several seeds ran, per-episode box plots and RL-SMC's gain schedule.

Forces are plotted in kN (kN·m) for a vessel whose thrust limit is at least 10 kN, else in N (N·m); the
fixed-time study's distances are those of the vessel in use."""

from __future__ import annotations

import io
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .style import COLORS, LABELS
from .tables import write_output

__all__ = [
    "FIG_CONTROLLERS",
    "FIG_NUMBERS",
    "comparison_figures",
    "figure_jobs",
    "figure_processes",
    "force_units",
    "make_figures",
    "render",
    "split_jobs",
]

# Figure numbers of the paper for the two scenarios (Figures 3–7 line, 8–12 curve, 13 disturbance estimate)
FIG_NUMBERS = {
    "paper-line": {"path": 3, "tracking": 4, "position_error": 5, "velocity_error": 6, "control": 7},
    "paper-sine": {"path": 8, "tracking": 9, "position_error": 10, "velocity_error": 11, "control": 12},
}
FIG_CONTROLLERS = ("pid", "smc", "aismc-ndo", "rl-smc")  # the paper's comparison (+ RL-SMC when it exists)


def force_units(tau_max) -> tuple[str, str, float]:
    """(force unit, moment unit, divisor from N) for plotting the forces of a vessel with limits ``tau_max``."""
    return ("kN", "kN·m", 1e3) if float(tau_max[0]) >= 1e4 else ("N", "N·m", 1.0)


def comparison_figures(rows: Sequence[dict], results: Sequence, out: Path, save) -> None:
    """Per-episode box plots of each scenario that ran several seeds, and RL-SMC's gain multipliers."""
    import matplotlib.pyplot as plt

    metrics = ("iae", "rmse_ss", "xte_ss", "t_conv", "chattering_u", "chattering_r", "effort_u", "effort_r")
    for res in results:
        run = res.first  # the first seed's histories
        sc = run.scenario.name
        fig, axs = plt.subplots(2, 4, figsize=(15, 7))
        for ax, k in zip(axs.ravel(), metrics):
            data = [
                np.array([r[k] for r in rows if r["scenario"] == sc and r["controller"] == nm], dtype=float)
                for nm in run.names
            ]
            data = [d[np.isfinite(d)] for d in data]
            bp = ax.boxplot(data, showfliers=True, patch_artist=True, widths=0.6)
            for patch, nm in zip(bp["boxes"], run.names):
                patch.set_facecolor(COLORS.get(nm, "0.7"))
                patch.set_alpha(0.6)
            ax.set_xticks(
                range(1, len(run.names) + 1),
                [LABELS.get(nm, nm) for nm in run.names],
                rotation=30,
                ha="right",
                fontsize=7,
            )
            ax.set_title(k, fontsize=9)
            if k not in ("t_conv",) and all(len(d) and np.all(d > 0) for d in data):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{sc}: per-episode metrics over {len(res.seeds)} episodes")
        fig.tight_layout()
        save(fig, f"{sc}_boxplots.png")
        if "rl-smc" in run.names:
            ci = run.names.index("rl-smc")
            sig = run.signals[ci]
            mult = {k[5:]: v for k, v in sig.items() if k.startswith("mult_")}
            if not mult:
                continue
            tk = run.t[:-1]
            fig, axs = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
            for name, v in mult.items():
                axs[0].plot(tk, v, lw=1, label=name)
            axs[0].axhline(1.0, color="k", lw=0.6)
            axs[0].set(
                yscale="log",
                ylabel="gain multiplier θ/θ0",
                title=f"{sc} (seed {run.seeds[0]}): gains chosen by the RL-SMC policy",
            )
            axs[0].legend(fontsize=7, ncol=5)
            for nm in ("aismc-ndo", "aismc-ndo-tuned", "rl-smc"):
                if nm in run.names:
                    j = run.row(run.names.index(nm), 0)
                    axs[1].semilogy(
                        run.t, np.maximum(run.epos[:, j], 1e-4), color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm)
                    )
            axs[1].set(xlabel="t [s]", ylabel="position error [m]")
            axs[1].legend(fontsize=8)
            for a in axs:
                a.grid(alpha=0.3, which="both")
            save(fig, f"{sc}_rl_smc_gains.png")


# ---------------------------------------------------------------------------------------------- figures
def make_figures(
    results: Sequence, study: dict | None, out: Path, rows: Sequence[dict] | None = None, processes: int | None = None
) -> list[str]:
    """Every figure; the histories come from the first seed of each scenario (``ScenarioResult.first``).

    ``processes``: how many processes draw them (default :func:`figure_processes`: 2 where a second one can be
    forked and a second core is free to run it, else 1). The files are the same bytes whichever draws them; a
    helper process that fails has its share drawn again here."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    jobs = figure_jobs(results, study)
    render(jobs, Path(out), figure_processes() if processes is None else processes)
    written = [name for name, _, _ in jobs]
    if rows is not None and any(len(res.seeds) > 1 for res in results):

        def save(fig, name):
            _save(plt, fig, Path(out) / name)
            written.append(name)

        comparison_figures(rows, [res for res in results if len(res.seeds) > 1 and res.first is not None], out, save)
    return written


def figure_processes() -> int:
    """2 where the figures can be split with a forked process (Linux) and this process may use 2 cores, else 1."""
    import multiprocessing
    import os

    if not sys.platform.startswith("linux") or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if multiprocessing.current_process().daemon:  # a daemonic process (a Dask worker's) may not start children
        return 1
    return 2 if len(os.sched_getaffinity(0)) >= 2 else 1


def _save(plt, fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write_output(path, buf.getvalue())


def _draw_share(jobs, out: Path) -> None:
    import matplotlib.pyplot as plt

    for name, _, draw in jobs:
        _save(plt, draw(), out / name)


def _child(jobs, out: Path) -> None:
    """A forked helper's whole life: its figures, then exit 0; any failure exits 1 (no traceback: the parent
    draws the share again and raises whatever is wrong itself)."""
    try:
        _draw_share(jobs, out)
    except BaseException:
        sys.exit(1)


def split_jobs(jobs: Sequence, parts: int) -> list[list]:
    """``jobs`` (name, weight, draw) dealt to ``parts`` shares, each job to the lightest share so far (ties: the
    first); each share keeps the jobs' order."""
    shares: list[list] = [[] for _ in range(max(1, parts))]
    load = [0.0] * len(shares)
    for job in jobs:
        k = load.index(min(load))
        shares[k].append(job)
        load[k] += job[1]
    return shares


def render(jobs: Sequence, out: Path, processes: int = 1) -> None:
    """Draw and write every job; with ``processes`` = 2, a forked process draws the second share meanwhile (the
    figures do not depend on which process draws them: each is its own matplotlib figure from the same data)."""
    import multiprocessing
    import warnings

    shares = split_jobs(jobs, 2 if processes >= 2 and len(jobs) > 1 else 1)
    if len(shares) == 1:
        _draw_share(shares[0], out)
        return
    with warnings.catch_warnings():
        # Python >= 3.12 warns about fork() in a process with threads (tqdm's monitor, numba's pool): the child
        # only draws with matplotlib and writes files, and takes no lock those threads hold
        warnings.simplefilter("ignore", DeprecationWarning)
        helper = multiprocessing.get_context("fork").Process(target=_child, args=(shares[1], out), daemon=True)
        try:
            helper.start()
        except (OSError, AssertionError):  # no process to spare (or a daemonic caller): draw everything here
            _draw_share(jobs, out)
            return
    try:
        _draw_share(shares[0], out)
    finally:
        helper.join()
    if helper.exitcode != 0:  # killed or failed: draw its share here (an error then surfaces in this process)
        _draw_share(shares[1], out)


def figure_jobs(results: Sequence, study: dict | None) -> list[tuple[str, float, Callable]]:
    """The figures of :func:`make_figures` (all but the multi-seed comparison) as (file name, weight: the number
    of axes, a function drawing the figure and returning it), in the order the report lists them."""
    import matplotlib.pyplot as plt

    jobs: list[tuple[str, float, Callable]] = []
    runs = [res.first for res in results if res.first is not None]  # None: every controller failed

    def job(name, weight):
        def add(draw):
            jobs.append((name, float(weight), draw))
            return draw

        return add

    for run in runs:
        sc = run.scenario.name
        nums = FIG_NUMBERS.get(sc, {})

        def fname(kind, sc=sc, nums=nums):
            return f"fig{nums[kind]:02d}_{sc}_{kind}.png" if kind in nums else f"{sc}_{kind}.png"

        sel = [(ci, nm) for ci, nm in enumerate(run.names) if nm in FIG_CONTROLLERS] or list(enumerate(run.names))
        t, tk = run.t, run.t[:-1]
        ref = run.ref[:, 0]

        @job(fname("path"), 1)
        def _paths(run=run, sc=sc, sel=sel, ref=ref):  # Fig. 3 / 8
            fig, ax = plt.subplots(figsize=(7, 4.5))
            ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
            for ci, nm in sel:
                m = int(run.end[run.row(ci, 0)])
                ax.plot(
                    run.state[: m + 1, ci, 0],
                    run.state[: m + 1, ci, 1],
                    color=COLORS.get(nm),
                    lw=1,
                    label=LABELS.get(nm, nm),
                )
            ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{sc}: paths")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
            return fig

        @job(fname("tracking"), 3)
        def _tracking(run=run, sc=sc, sel=sel, ref=ref, t=t, tk=tk):  # position and yaw tracking (Fig. 4 / 9)
            fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
            axs[0].plot(t, ref[:, 0], "k--", lw=1.2, label="reference")
            axs[1].plot(t, ref[:, 1], "k--", lw=1.2)
            for ci, nm in sel:
                axs[0].plot(t, run.state[:, ci, 0], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
                axs[1].plot(t, run.state[:, ci, 1], color=COLORS.get(nm), lw=1)
                axs[2].plot(t, np.unwrap(run.state[:, ci, 2]), color=COLORS.get(nm), lw=1)
                if "psi_d" in run.signals[ci]:
                    axs[2].plot(tk, np.unwrap(run.signals[ci]["psi_d"]), color=COLORS.get(nm), lw=0.8, ls=":")
            axs[0].set_ylabel("x [m]")
            axs[1].set_ylabel("y [m]")
            axs[2].set(ylabel="ψ (solid), ψd (dotted) [rad]", xlabel="t [s]")
            axs[0].legend(fontsize=8)
            axs[0].set_title(f"{sc}: position and yaw tracking")
            for a in axs:
                a.grid(alpha=0.3)
            return fig

        @job(fname("position_error"), 3)
        def _position_errors(run=run, sc=sc, sel=sel, ref=ref, t=t):
            # position errors (Fig. 5 / 10), plus |e_p| on a log scale so the steady-state floors are visible
            fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
            for ci, nm in sel:
                axs[0].plot(t, run.state[:, ci, 0] - ref[:, 0], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
                axs[1].plot(t, run.state[:, ci, 1] - ref[:, 1], color=COLORS.get(nm), lw=1)
                axs[2].semilogy(t, np.maximum(run.epos[:, run.row(ci, 0)], 1e-4), color=COLORS.get(nm), lw=1)
            axs[2].axvline(run.scenario.steady_from_s, color="k", lw=0.8, ls=":")
            axs[0].set_ylabel("xe [m]")
            axs[1].set_ylabel("ye [m]")
            axs[2].set(ylabel="‖e_p‖ [m] (steady window →)", xlabel="t [s]")
            axs[0].set_title(f"{sc}: position errors")
            axs[0].legend(fontsize=8)
            for a in axs:
                a.grid(alpha=0.3)
            return fig

        @job(fname("velocity_error"), 2)
        def _velocity_errors(run=run, sc=sc, sel=sel, tk=tk):  # Fig. 6 / 11
            fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
            for ci, nm in sel:
                s = run.signals[ci]
                if "ue" in s:
                    axs[0].plot(tk, s["ue"], color=COLORS.get(nm), lw=1, label=LABELS.get(nm, nm))
                    axs[1].plot(tk, s["ve"], color=COLORS.get(nm), lw=1)
            axs[0].set_ylabel("ue = u − αu [m/s]")
            axs[1].set(ylabel="ve = v − αv [m/s]", xlabel="t [s]")
            axs[0].set_title(f"{sc}: velocity errors")
            axs[0].legend(fontsize=8)
            for a in axs:
                a.grid(alpha=0.3)
            return fig

        @job(fname("control"), 2)
        def _control(run=run, sc=sc, sel=sel, tk=tk):  # control outputs (Fig. 7 / 12)
            fu, mu, div = force_units(run.tau_max)
            fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
            for ci, nm in sel:
                tau = run.tau[:, run.row(ci, 0)]
                axs[0].plot(tk, tau[:, 0] / div, color=COLORS.get(nm), lw=0.8, label=LABELS.get(nm, nm))
                axs[1].plot(tk, tau[:, 1] / div, color=COLORS.get(nm), lw=0.8)
            axs[0].set_ylabel(f"τu [{fu}]")
            axs[1].set(ylabel=f"τr [{mu}]", xlabel="t [s]")
            axs[0].set_title(f"{sc}: control outputs (applied)")
            axs[0].legend(fontsize=8)
            for a in axs:
                a.grid(alpha=0.3)
            return fig

        if "paper-literal" in run.names:

            @job(f"{sc}_paper_literal_E1.png", 2)
            def _printed_law(run=run, sc=sc, ref=ref, t=t):  # the printed law (E1)
                ci = run.names.index("paper-literal")
                m = int(run.end[run.row(ci, 0)])
                fig, axs = plt.subplots(1, 2, figsize=(10, 4))
                axs[0].plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
                axs[0].plot(
                    run.state[: m + 1, ci, 0],
                    run.state[: m + 1, ci, 1],
                    color=COLORS["paper-literal"],
                    lw=1,
                    label=LABELS["paper-literal"],
                )
                axs[0].set(xlabel="x [m]", ylabel="y [m]")
                axs[0].legend(fontsize=8)
                axs[1].semilogy(t[: m + 1], run.epos[: m + 1, run.row(ci, 0)], color=COLORS["paper-literal"], lw=1)
                if "aismc-ndo" in run.names:
                    axs[1].semilogy(
                        t,
                        run.epos[:, run.row(run.names.index("aismc-ndo"), 0)],
                        color=COLORS["aismc-ndo"],
                        lw=1,
                        label="AISMC-NDO",
                    )
                    axs[1].legend(fontsize=8)
                axs[1].set(xlabel="t [s]", ylabel="position error [m]")
                fig.suptitle(f"{sc}: the paper's eqs. (18)-(19) as printed do not converge (E1)")
                for a in axs:
                    a.grid(alpha=0.3)
                return fig

    # true disturbance vs NDO estimate (Fig. 13): the first scenario that ran AISMC-NDO
    for run in runs:
        if "aismc-ndo" not in run.names:
            continue
        num = "fig13_" if run.scenario.name in FIG_NUMBERS else ""

        @job(f"{num}{run.scenario.name}_disturbance_estimate.png", 3)
        def _disturbance(run=run):
            ci = run.names.index("aismc-ndo")
            s = run.signals[ci]
            tk = run.t[:-1]
            fu, mu, div = force_units(run.tau_max)
            fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
            # d̂ computed at t_k estimates the force felt over [t_{k−1}, t_k]
            for a, j, key, unit in (
                (axs[0], 0, "d_hat_u", f"surge [{fu}]"),
                (axs[1], 1, "d_hat_v", f"sway [{fu}]"),
                (axs[2], 2, "d_hat_r", f"yaw [{mu}]"),
            ):
                a.plot(tk[1:], run.tau_env[:-1, ci, j] / div, "k", lw=1.2, label="true τw (env)")
                a.plot(tk[1:], s[key][1:] / div, color=COLORS["aismc-ndo"], lw=1, ls="--", label="NDO estimate d̂")
                a.set_ylabel(unit)
                a.grid(alpha=0.3)
            axs[0].legend(fontsize=8)
            axs[0].set_title(f"{run.scenario.name}: external disturbance and NDO estimate (AISMC-NDO)")
            axs[2].set_xlabel("t [s]")
            return fig

        break
    if study is not None:

        @job("fixed_time_study.png", 2)
        def _study():
            fig, axs = plt.subplots(1, 2, figsize=(11, 4))
            # distances for the vessel in use (the study's grid is written for the paper vessel)
            d = study["distance"] * study.get("length_scale", 1.0)
            tc, h, thr = study["t_conv"], study["heading_deg"], study.get("threshold", 1.0)
            for hh in sorted(set(h.round().tolist())):
                m = np.isclose(h, hh)
                axs[0].plot(d[m], np.where(np.isfinite(tc[m]), tc[m], np.nan), "o-", ms=4, label=f"ψ0 = {hh:g}°")
            du = np.array(sorted(set(d.tolist())))
            lb = [study["lower_bound"][d == x][0] for x in du]
            axs[0].plot(du, lb, "k--", lw=1, label=f"ideal guidance [F(e0) − F({thr:g})]/k")
            axs[0].set(
                xscale="log",
                yscale="log",
                xlabel="initial distance [m]",
                ylabel=f"t_c ({thr:g} m) [s]",
                title="AISMC-NDO convergence time vs initial state",
            )
            axs[0].legend(fontsize=8)
            axs[0].grid(alpha=0.3, which="both")
            for j in np.flatnonzero(np.isclose(h, h[0])):
                axs[1].semilogy(study["t"], np.maximum(study["e"][:, j], 1e-3), lw=1, label=f"{d[j]:.3g} m")
            axs[1].axhline(thr, color="k", lw=0.8, ls=":")
            axs[1].set(xlabel="t [s]", ylabel="position error [m]", title=f"ψ0 = {h[0]:g}°")
            axs[1].legend(fontsize=7, ncol=2)
            axs[1].grid(alpha=0.3)
            return fig

    return jobs
