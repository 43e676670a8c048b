"""``report.md``: what an evaluation found, written from its numbers and the vessel in use.

Every sentence is computed from the records (means, ratios, rankings, magnitudes with units chosen by
:mod:`.units`) or from the scenario and vessel (initial errors, reference speed, drag, guidance gains), so
no sentence can contradict the tables. The paper-reproduction part — the paper's Table 2 beside ours and
what reproduces — is written only for the paper's own setup (:func:`is_paper_setup`); any other run gets a
report titled by its scenarios and vessel.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from usv_gym.scenarios import PAPER_SCENARIOS, make_scenario
from usv_gym.vessels import DJP_MONOHULL

from .stats import RL_TARGETS, ROUGH_MIN, common_seeds, paired, ratio_ci, scenario_means, target_met
from .style import label
from .tables import write_output
from .units import fmt, quantity, unit_for

__all__ = ["PAPER_TABLE2", "comparison_text", "is_paper_setup", "report_text", "write_report"]

# The paper's Table 2 (docs/control_design.md §1.8): RMSE [m], IAE [m·s], t_c [s], chattering, effort ("N·m").
PAPER_TABLE2 = {
    "pid": (1.02, 31.4, 52, "High", 380),
    "smc": (0.61, 22.8, 37, "Medium", 295),
    "aismc-ndo": (0.33, 10.9, 20, "Low", 240),
}
PAPER_RMSE = (min(v[0] for v in PAPER_TABLE2.values()), max(v[0] for v in PAPER_TABLE2.values()))  # m
# fields a run may change and still be the paper's setup (they do not change the experiment, only its length)
_SETUP_FREE = {"name", "horizon", "steady_from", "dt", "vessel", "reference_vessel"}
# (metric, column title, SI unit) of the per-scenario tables
_COLUMNS = (
    ("rmse", "RMSE", "m"),
    ("iae", "IAE", "m·s"),
    ("rmse_ss", "RMSE_ss", "m"),
    ("iae_ss", "IAE_ss", "m·s"),
    ("xte_ss", "XTE_ss", "m"),
    ("t_conv", "t_c", "s"),
    ("chattering_u", "CI_u", "1/s"),
    ("chattering_r", "CI_r", "1/s"),
    ("effort_u", "mean abs τu", "N"),
    ("effort_r", "mean abs τr", "N·m"),
)
_COMPARED = ("iae", "rmse", "rmse_ss", "iae_ss", "xte_ss", "t_conv", "chattering_u", "chattering_r")
_COMPARED += ("effort_u", "effort_r")
_UNITS = {k: u for k, _, u in _COLUMNS}


def is_paper_setup(scenarios: Sequence) -> bool:
    """Whether every scenario is a paper scenario as the paper ran it: the paper's vessel and disturbance and
    initial state (only the horizon, the steady window and the control period may differ)."""
    for sc in scenarios:
        if sc.name not in PAPER_SCENARIOS:
            return False
        ref = make_scenario(sc.name)
        if sc.vessel_params != ref.vessel_params or sc.scales != ref.scales:
            return False
        for f in dataclasses.fields(sc):
            if f.name not in _SETUP_FREE and getattr(sc, f.name) != getattr(ref, f.name):
                return False
    return True


def _initial(sc) -> tuple[float, float]:
    """(initial position error [m], reference speed at t = 0 [m/s]) of a scenario's seed-0 episode (the reset of
    ``gymnasium.make("USVPathTracking-v0", scenario=sc).reset(seed=0)``, on its simulator: an env would start the
    step's compile-ahead helper for a step never taken)."""
    from gymnasium.utils import seeding

    from usv_gym.core import Simulator

    sim = Simulator(make_scenario(sc), 1)
    sim.reset_row(0, seeding.np_random(0)[0])
    return float(sim.epos[0]), float(math.hypot(sim.ref[0, 2], sim.ref[0, 3]))


def _span(x) -> str:
    """'5–20' for the range of ``x``, or '5' when it is one value."""
    lo, hi = fmt(float(np.min(x))), fmt(float(np.max(x)))
    return lo if lo == hi else f"{lo}–{hi}"


def _paper_gaps() -> str:
    """Table 2's full-run RMSE and t_c of AISMC-NDO / SMC / PID, e.g. '0.33 / 0.61 / 1.02 m; 20 / 37 / 52 s'."""
    rows = [PAPER_TABLE2[n] for n in ("aismc-ndo", "smc", "pid")]
    return f"{' / '.join(f'{r[0]:g}' for r in rows)} m; {' / '.join(f'{r[2]:g}' for r in rows)} s"


def _times(other: float, mine: float, whose: str) -> str:
    """'26× lower than PID's' / '1.3× higher than SMC's' for my value against another's."""
    if not (math.isfinite(other) and math.isfinite(mine)) or other <= 0 or mine <= 0:
        return f"not comparable with {whose}"
    r = other / mine
    word, r = ("lower", r) if r >= 1 else ("higher", 1 / r)
    return f"{r:.0f}× {word} than {whose}" if r >= 10 else f"{r:.1f}× {word} than {whose}"


def _where(lo: float, hi: float, band: tuple[float, float]) -> str:
    """Where the range [lo, hi] lies against ``band``."""
    if hi < band[0] / 3:
        return "far below"
    if hi < band[0]:
        return "below"
    if lo > 3 * band[1]:
        return "far above"
    if lo > band[1]:
        return "above"
    return "within or overlapping"


# ---------------------------------------------------------------------------------------------- the parts
def _intro(campaign, results, command: str) -> list[str]:
    scen = [res.scenario for res in results]
    steady = sorted({fmt(sc.steady_from_s) for sc in scen})
    dts = sorted({fmt(sc.dt) for sc in scen})
    thr = sorted({quantity(campaign.threshold_for(sc), "m") for sc in scen})
    how = "as given" if campaign.threshold is not None else f"the default, 1 m × L / {fmt(DJP_MONOHULL.length)} m"
    vessels = []
    for v in {sc.vessel_params.name: sc.vessel_params for sc in scen}.values():
        vessels.append(
            f"{v.name} (L = {quantity(v.length, 'm')}, τ_max = {quantity(v.tau_max[0], 'N')}, "
            f"{quantity(v.tau_max[1], 'N·m')})"
        )
    return [
        f"Produced by `{command}`. Vessel: {', '.join(vessels)}. Metrics as defined in docs/control_design.md §5, "
        f"at the control period of each scenario ({' / '.join(dts)} s); RMSE and IAE on the position error to the "
        "time-parameterised reference point; the steady window is t ≥ steady_from "
        f"({' / '.join(steady)} s); t_c is the first time after which the error stays below the threshold "
        f"({' / '.join(thr)}, {how}). Chattering index CI = (1/T)Σ|Δτ|/τ_max [1/s]; effort = mean |τ|. Where "
        "several seeds were run the tables show the mean over seeds (metrics.csv has every row).\n"
    ]


def _table2(results, facts: dict) -> list[str]:
    parts = []
    for res in results:
        sc = res.scenario
        e0, _ = facts[sc.name]
        T = sc.n_steps * sc.dt
        # an error closing at speed ≤ v from e0 has ∫e² ≥ e0³/(3v) (e0 ≤ vT): RMSE ≥ √(e0³/(3vT))
        v_need = e0**3 / (3.0 * T * PAPER_RMSE[0] ** 2)
        parts.append((sc, e0, T, v_need))
    top = max(
        res.scenario.vessel_params.steady_speed(res.scenario.vessel_params.tau_max[0]) + facts[res.scenario.name][1]
        for res in results
    )
    need = "; ".join(
        f"{sc.name}: e0 = {quantity(e0, 'm')} over {fmt(T)} s needs ≥ {v:,.0f} m/s" for sc, e0, T, v in parts
    )
    possible = all(v <= top for *_, v in parts)
    verdict = (
        "so Table 2's RMSE could be a full-run RMSE"
        if possible
        else f"far beyond the vessel's top speed plus the reference's (≈ {fmt(top)} m/s), so Table 2's RMSE cannot be "
        "a full-run RMSE and the comparable numbers are our steady-window columns"
    )
    L = [
        "## The paper's Table 2 beside ours\n",
        "The paper does not say which scenario or time window Table 2 uses (docs/control_design.md E14). An error "
        "that starts at e0 and closes at a speed of at most v has a full-run RMSE over T of at least √(e0³/(3vT)); "
        f"a full-run RMSE of {PAPER_RMSE[0]} m would need a closing speed v ({need}), {verdict}.\n",
        "| controller | paper RMSE [m] | paper IAE [m·s] | paper t_c [s] | paper chattering | paper effort |",
        "|---|---|---|---|---|---|",
    ]
    for nm, (rm, ia, tc, ch, ef) in PAPER_TABLE2.items():
        L.append(f'| {label(nm)} | {rm} | {ia} | {tc} | {ch} | {ef} "N·m" |')
    L.append("")
    return L


def _scenario_table(rows, res, paper: bool) -> list[str]:
    sc = res.scenario.name
    means = [(nm, scenario_means(rows, sc, nm)) for nm in res.names]
    means = [(nm, m) for nm, m in means if m is not None]
    units = {k: unit_for([m[k] for _, m in means], u) for k, _, u in _COLUMNS}
    L = [f"### {sc} (ours)\n" if paper else f"### {sc}: mean over seeds\n"]
    L.append("| controller | " + " | ".join(f"{title} [{units[k][0]}]" for k, title, _ in _COLUMNS) + " |")
    L.append("|---|" + "---|" * len(_COLUMNS))
    for nm, m in means:
        L.append(f"| {label(nm)} | " + " | ".join(fmt(m[k] / units[k][1]) for k, _, _ in _COLUMNS) + " |")
    lost = _lost_text(rows, sc, res.names)
    if lost:
        L.append(lost)
    L.append("")
    return L


def _lost_text(rows: Sequence[dict], sc: str, names: Sequence[str]) -> str:
    """'lost: k of n' per controller that lost episodes, and how many are left out of the steady-window means."""
    parts, nan_total, failed = [], 0, 0
    for nm in names:
        m = scenario_means(rows, sc, nm)
        if m is not None and m["lost"]:
            parts.append(f"{label(nm)} {m['lost']} of {m['n']}")
            nan_total += m["no_steady"]
        failed += sum(1 for r in rows if r["scenario"] == sc and r["controller"] == nm and r["error"])
    if not parts:
        return ""
    text = (
        f"\nLost (terminated before the horizon): {', '.join(parts)} episodes. Their metrics cover the run up to "
        "termination; "
    )
    text += (
        f"the {nan_total} episode(s) that ended before the steady window have NaN steady-window metrics, left out "
        "of the means above."
        if nan_total
        else "none ended before the steady window."
    )
    if failed:
        text += f" {failed} episode(s) failed with a controller error (metrics NaN; see the error column)."
    return text


def _guidance(results) -> tuple[float, float]:
    """(k [m/s], C [m²]) of AISMC-NDO's guidance on the first scenario's vessel."""
    import controllers

    g = controllers.make("aismc-ndo", results[0].scenario.vessel_params).gains
    return float(g.k), float(g.C)


def _verdict(rows: Sequence[dict], results, facts: dict) -> str:
    names = {r["controller"] for r in rows}
    scen = [res.scenario.name for res in results]
    out = ["## What reproduces and what does not\n"]
    if not {"pid", "smc", "aismc-ndo"} <= names:
        out.append("(Run with pid, smc and aismc-ndo for the comparison.)\n")
        return "\n".join(out)
    k, C = _guidance(results)
    ss, full = [], []
    for sc in scen:
        a, s, p = (scenario_means(rows, sc, n) for n in ("aismc-ndo", "smc", "pid"))
        if a is None or s is None or p is None:
            continue
        ss += [a["rmse_ss"], s["rmse_ss"], p["rmse_ss"]]
        full += [a["rmse"], s["rmse"], p["rmse"]]
        order_ss = a["rmse_ss"] < s["rmse_ss"] < p["rmse_ss"]
        smoother = "lower" if a["chattering_r"] < p["chattering_r"] else "higher"
        out.append(
            f"- **{sc}, steady window**: RMSE_ss AISMC-NDO {quantity(a['rmse_ss'], 'm')}, SMC "
            f"{quantity(s['rmse_ss'], 'm')}, PID {quantity(p['rmse_ss'], 'm')} — the paper's ranking AISMC-NDO < SMC "
            f"< PID {'reproduces' if order_ss else 'does NOT reproduce'}; AISMC-NDO's is "
            f"{_times(p['rmse_ss'], a['rmse_ss'], 'PID')} and {_times(s['rmse_ss'], a['rmse_ss'], 'SMC (sat)')}, with "
            f"a {smoother} chattering index than PID ({fmt(a['chattering_r'])} vs {fmt(p['chattering_r'])} 1/s in yaw)."
        )
        rm = [a["rmse"], s["rmse"], p["rmse"]]
        spread = max(rm) / min(rm) - 1 if min(rm) > 0 else math.inf
        text = (
            f"- **{sc}, full run / transient**: RMSE {' / '.join(quantity(x, 'm') for x in rm)} and t_c "
            f"{fmt(a['t_conv'])} / {fmt(s['t_conv'])} / {fmt(p['t_conv'])} s (AISMC-NDO / SMC / PID)."
        )
        order = rm[0] < rm[1] < rm[2]
        text += f" The paper's full-run ranking AISMC-NDO < SMC < PID {'reproduces' if order else 'does NOT reproduce'}"
        if spread < 0.1:
            text += (
                f"; the three full-run RMSEs are within {spread:.0%} of each other: the transient is set by the shared "
                f"guidance (k = {fmt(k)} m/s, C = {fmt(C)} m²) and the actuator limits rather than by the inner loop, "
                f"so the paper's gaps ({_paper_gaps()}) do not reproduce."
            )
        else:
            text += f"; they differ by up to {spread:.0%}."
        out.append(text)
    if ss and full:
        lo_ss, hi_ss = np.nanmin(ss), np.nanmax(ss)
        lo_f, hi_f = np.nanmin(full), np.nanmax(full)
        w_ss, w_f = _where(lo_ss, hi_ss, PAPER_RMSE), _where(lo_f, hi_f, PAPER_RMSE)
        text = (
            f"- **Magnitudes**: our steady-window RMSEs ({quantity(lo_ss, 'm')}–{quantity(hi_ss, 'm')}) are {w_ss} "
            f"the paper's {PAPER_RMSE[0]}–{PAPER_RMSE[1]} m, and our full-run RMSEs ({quantity(lo_f, 'm')}–"
            f"{quantity(hi_f, 'm')}) are {w_f} them; "
        )
        outside = "overlapping" not in w_ss and "overlapping" not in w_f
        text += "Table 2 matches neither window (E14)." if outside else "Table 2's window is undefined (E14)."
        vessel = results[0].scenario.vessel_params
        speed = max(u for _, u in facts.values())
        drag = vessel.surge_damping_force(speed)
        efforts = [ef for *_, ef in PAPER_TABLE2.values()]
        if drag > max(efforts):
            text += (
                f' The paper\'s effort of {min(efforts)}–{max(efforts)} "N·m" cannot hold {fmt(speed)} m/s (the '
                f"reference speed) against {quantity(drag, 'N')} of drag."
            )
        out.append(text)
    if "smc-sign" in names:
        cs = [(scenario_means(rows, sc, "smc-sign"), scenario_means(rows, sc, "smc")) for sc in scen]
        cs = [(x, y) for x, y in cs if x and y]
        txt = ", ".join(f"{fmt(x['chattering_u'])} vs {fmt(y['chattering_u'])} 1/s" for x, y in cs)
        chatters = all(x["chattering_u"] > 3 * y["chattering_u"] for x, y in cs)
        verb = "chatters" if chatters else "does not chatter much more than SMC (sat)"
        out.append(
            f"- **Chattering**: the classical sign-switching SMC {verb} (surge CI {txt} for SMC with a boundary layer)."
        )
        am = [(scenario_means(rows, sc, "aismc-ndo"), scenario_means(rows, sc, "smc")) for sc in scen]
        ratio = max(x["chattering_u"] / y["chattering_u"] for x, y in am if x and y and y["chattering_u"] > 0)
        smooth = "as smooth as SMC (sat)" if ratio <= 1.2 else "rougher than SMC (sat)"
        out[-1] += f" AISMC-NDO's surge CI is at most {ratio:.2f}× SMC (sat)'s: {smooth}."
    if "paper-literal" in names:
        lit = [(sc, scenario_means(rows, sc, "paper-literal")) for sc in scen]
        lit = [(sc, m) for sc, m in lit if m]
        txt = "; ".join(f"{sc}: RMSE_ss {quantity(m['rmse_ss'], 'm')}, t_c {fmt(m['t_conv'])}" for sc, m in lit)
        never = all(not math.isfinite(m["t_conv"]) for _, m in lit)
        head = "does not converge" if never else "converges on some runs"
        out.append(
            f"- **The printed law (eqs. 18–19) {head}** ({txt}): its yaw moment is computed from the sway channel "
            "(m22, d22, ve), which τr does not actuate (error E1)."
        )
    if "rl-smc" in names:  # the learned controller against the analytic one it schedules, scenario by scenario
        parts, lost = [], []
        for sc in scen:
            r, a = scenario_means(rows, sc, "rl-smc"), scenario_means(rows, sc, "aismc-ndo")
            if not (r and a):
                continue
            parts.append(
                f"{sc}: RMSE_ss {quantity(r['rmse_ss'], 'm')} vs AISMC-NDO {quantity(a['rmse_ss'], 'm')}, t_c "
                f"{fmt(r['t_conv'])} s"
            )
            if not math.isfinite(r["t_conv"]):
                lost.append(sc)
        if parts:
            head = f"does not converge on {', '.join(lost)}" if lost else "converges on every paper scenario"
            out.append(
                f"- **RL-SMC (the shipped policy) {head}** ({'; '.join(parts)}). It schedules the gains of AISMC-NDO "
                "around the base gains it was trained on, on the `random` scenario (README, RL-SMC)."
            )
    out.append(
        "- **Why the design differs from the paper**: the printed equations cannot be implemented as they stand "
        '(docs/control_design.md §2: E1 yaw law on the sway channel, E2 missing Coriolis term, E5 the "NDO" is not an '
        "observer, E6/E7 ill-posed adaptation, E8 missing and unscaled gains). We implement the corrected design "
        f"of §3 with the paper's guidance (k = {fmt(k)}, C = {fmt(C)}) shared by every controller.\n"
    )
    return "\n".join(out)


def _study_text(st: dict, speed: float | None) -> str:
    ls = st.get("length_scale", 1.0)
    d, tc, lb = st["distance"] * ls, st["t_conv"], st["lower_bound"]
    thr = st.get("threshold", 1.0)
    dist = ", ".join(fmt(x) for x in sorted(set(d.tolist())))
    out = [
        "## The fixed-time claim\n",
        f"AISMC-NDO on the paper line from initial distances [{dist}] m (in the direction of the paper's initial "
        f"offset) × initial headings {sorted(set(st['heading_deg'].round().tolist()))}°, at rest, horizon "
        f"{st['horizon']:.0f} s, one batch of {d.size} vessels; t_c to {quantity(thr, 'm')}. A fixed-time controller "
        "would converge within one bound T_max for every initial condition.\n",
        "| distance [m] | t_c min [s] | t_c max [s] | ideal-guidance time [s] |",
        "|---|---|---|---|",
    ]
    for di in sorted(set(d.tolist())):
        m = d == di
        out.append(f"| {fmt(di)} | {fmt(np.min(tc[m]))} | {fmt(np.max(tc[m]))} | {fmt(lb[m][0])} |")
    fin = np.isfinite(tc)
    if fin.sum() >= 2:
        big = d >= 50 * ls
        slope = np.polyfit(d[fin & big], tc[fin & big], 1)[0] if (fin & big).sum() >= 2 else float("nan")
        near = fin & (d <= 20 * ls)
        ref = f"the {fmt(speed)} m/s reference" if speed is not None else "the moving reference"
        headings = len(set(st["heading_deg"].round().tolist()))

        def varies(sel) -> bool:  # t_c spread over headings at one distance by more than half
            return any(np.ptp(tc[sel & (d == x)]) > 0.5 * np.min(tc[sel & (d == x)]) for x in set(d[sel].tolist()))

        if headings < 2:
            spread = ""
        elif not varies(fin):
            spread = " and hardly depends on the initial heading"
        elif near.any() and varies(near):
            spread = (
                f" and depends on the initial heading (at {_span(d[near])} m the heading "
                f"alone spreads t_c over {_span(tc[near])} s: turning round at the "
                f"yaw-rate limit, then catching up with {ref})"
            )
        else:
            spread = " and depends on the initial heading"
        beat = fin & (tc < lb)
        beaten = (
            f"; {int(beat.sum())} of {d.size} initial conditions beat it (a vessel starting ahead of the moving "
            "reference can)"
            if beat.any()
            else "; none of these initial conditions beats it"
        )
        far, close = np.median(tc[fin & (d == d[fin].max())]), np.median(tc[fin & (d == d[fin].min())])
        grows = math.isfinite(slope) and slope > 0 and far > 2 * close
        trend = (
            f"The convergence time grows with the initial distance (≈ {slope:.2f} s per metre beyond "
            f"{fmt(50 * ls)} m, i.e. a closing speed of ≈ {1 / slope:.2f} m/s against k = {st['k']:g} m/s)"
            if grows
            else f"The convergence time does not grow markedly with the initial distance (median {fmt(close)} s at "
            f"{fmt(d[fin].min())} m, {fmt(far)} s at {fmt(d[fin].max())} m)"
        )
        claim = (
            "**The paper's fixed-time claim (convergence in a time independent of the initial conditions) is not "
            "supported** (docs/control_design.md E4); the honest statement is practical (UUB) stability with a "
            "convergence time set by k and the actuator limits."
            if grows
            else "Over this grid the data do not contradict a bound independent of the initial distance."
        )
        out.append(
            f"\n{trend}{spread}. The ideal-guidance column is [F(e0) − F({fmt(thr)})]/k (§5), the time with "
            f"perfect velocity tracking{beaten}. The guidance ė = −k e/√(e² + C) predicts linear closing far "
            f"from the path and exponential decay near it. {claim}\n"
        )
    if (~fin).any():
        out.append(f"{int((~fin).sum())} initial condition(s) did not converge within the horizon.\n")
    return "\n".join(out)


def comparison_text(rows: Sequence[dict], summary: Sequence[dict], results) -> str:
    """Mean [95 % CI] of every metric over the episodes of each scenario, and RL-SMC's paired targets."""
    L = ["## Comparison over episodes\n"]
    for res in results:
        sc = res.scenario.name
        cell = {(r["controller"], r["metric"]): r for r in summary if r["scenario"] == sc}
        units = {
            k: unit_for([cell[(nm, k)]["mean"] for nm in res.names if (nm, k) in cell], _UNITS[k]) for k in _COMPARED
        }
        L.append(f"### {sc}: mean [95 % CI] over {len(res.seeds)} episodes (seeds {res.seeds[0]}–{res.seeds[-1]})\n")
        L.append("| controller | " + " | ".join(f"{k} [{units[k][0]}]" for k in _COMPARED) + " | lost |")
        L.append("|---|" + "---|" * (len(_COMPARED) + 1))
        for ci, nm in enumerate(res.names):
            cells = []
            for k in _COMPARED:
                r, size = cell[(nm, k)], units[k][1]
                text = f"{fmt(r['mean'] / size)} [{fmt(r['ci95_low'] / size)}, {fmt(r['ci95_high'] / size)}]"
                never = r["n"] - r["n_finite"] - r["n_nan"]
                if never:
                    text += f" ({never} never)"
                if r["n_nan"]:
                    text += f" ({r['n_nan']} NaN excluded)"
                cells.append(text)
            lost = int(res.terminated[ci * len(res.seeds) : (ci + 1) * len(res.seeds)].sum())
            L.append(f"| {label(nm)} | " + " | ".join(cells) + f" | {lost} of {len(res.seeds)} |")
        L.append("")
        L.append(
            "Means and CIs are over the finite values only: an episode lost before the steady window has NaN "
            "steady-window metrics, a failed controller NaN everywhere (counted as 'NaN excluded'); "
            "'never' counts t_conv = ∞.\n"
        )
        if {"rl-smc", "aismc-ndo"} <= set(res.names):
            L.append(
                "#### RL-SMC against its targets (paired over the same episodes; ratio of means, 95 % bootstrap CI)\n"
            )
            L.append("| quantity | ratio RL-SMC / reference | 95 % CI | target | met |")
            L.append("|---|---|---|---|---|")
            names = {"tuned": "aismc-ndo-tuned", "default": "aismc-ndo"}
            for metric, subset, ref, limit in RL_TARGETS:
                if names[ref] not in res.names:
                    continue
                x, y = paired(rows, sc, "rl-smc", names[ref], metric)
                where = f"{metric} vs {label(names[ref])}"
                if subset == "rough":
                    sea = {r["seed"]: r.get("sea_state") for r in rows if r["scenario"] == sc}
                    common = common_seeds(rows, sc, "rl-smc", names[ref])
                    keep = np.array([sea[k] not in (None, "") and float(sea[k]) >= ROUGH_MIN for k in common])
                    x, y, where = x[keep], y[keep], f"{where}, sea state ≥ {ROUGH_MIN} ({int(keep.sum())} episodes)"
                ratio, lo, hi = ratio_ci(x, y)
                met = "yes" if target_met(metric, ref, limit, ratio, hi) else "**no**"
                extra = " and CI < 1" if (metric, ref) == ("iae", "tuned") else ""
                L.append(f"| {where} | {ratio:.3f} | [{lo:.3f}, {hi:.3f}] | ≤ {limit:.2f}{extra} | {met} |")
            L.append("")
    return "\n".join(L)


# ---------------------------------------------------------------------------------------------- the report
def report_text(campaign, rows, results, study, figures: Sequence[str], command: str, summary) -> str:
    """The whole report as markdown (see the module docstring)."""
    scen = [res.scenario for res in results]
    paper = is_paper_setup(scen)
    facts = {sc.name: _initial(sc) for sc in scen if sc.name in PAPER_SCENARIOS}
    if paper:
        title = "# Paper reproduction: AISMC-NDO path tracking (Chen et al., Appl. Sci. 2025, 15, 10368)\n"
    else:
        vessels = ", ".join(dict.fromkeys(sc.vessel_params.name for sc in scen))
        title = f"# Controller comparison: {', '.join(sc.name for sc in scen)} ({vessels})\n"
    L = [title, *_intro(campaign, results, command)]
    if paper:
        L += _table2(results, facts)
    for res in results:
        L += _scenario_table(rows, res, paper)
    if paper:
        L.append(_verdict(rows, results, facts))
    multi = [res for res in results if len(res.seeds) > 1]
    if multi and summary is not None:
        L.append(comparison_text(rows, summary, multi))
    if study is not None:
        line = study.get("scenario")
        speed = _initial(line)[1] if line is not None else None
        L.append(_study_text(study, speed))
    if figures:
        L.append("## Figures\n")
        L += [f"- [{f}]({f})" for f in figures]
        L.append("")
    return "\n".join(L) + "\n"


def write_report(path: Path, campaign, rows, results, study, figures, command: str, summary) -> None:
    """Write :func:`report_text` to ``path``, atomically."""
    write_output(path, report_text(campaign, rows, results, study, figures, command, summary))
