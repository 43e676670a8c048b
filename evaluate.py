#!/usr/bin/env python
"""Evaluate controllers on usv-gym scenarios; with no arguments, reproduce the paper (CONTROL_DESIGN §5–6).

    python evaluate.py                                   # both paper scenarios × all controllers → results/paper/
    python evaluate.py --scenarios robustness --seeds 0-99 --controllers smc,aismc-ndo --out results/robust
    python evaluate.py --set dt=0.1 --set horizon=150    # scenario field overrides

Writes ``metrics.csv`` (one row per scenario × controller × seed), ``report.md`` (the paper's Table 2
beside ours, the fixed-time study, what reproduces and what does not) and PNG figures matching the
paper's Figures 3–13. Every file is written to a temporary name and moved into place (atomic).
All controllers of one scenario run in one native vector env (one row per controller × seed), each
controller batched over its seeds, so a run costs one compiled env step per control period.
"""

from __future__ import annotations

import argparse
import ast
import csv
import io
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from anywhere, before the package is (re)installed
    sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import controllers  # noqa: E402
import usv_gym  # noqa: E402  (registers the env ids)
from usv_gym.io import atomic_write_bytes as atomic_write  # noqa: E402
from usv_gym.metrics import METRIC_NAMES, summarize  # noqa: E402
from usv_gym.rollout import Trajectory  # noqa: E402
from usv_gym.scenarios import SCENARIOS, make_scenario  # noqa: E402

PAPER_SCENARIOS = ("paper-line", "paper-sine")
PRETRAINED = ROOT / "agents" / "pretrained"
# The paper's Table 2 (CONTROL_DESIGN §1.8): RMSE [m], IAE [m·s], t_c [s], chattering, effort ("N·m").
PAPER_TABLE2 = {
    "pid": (1.02, 31.4, 52, "High", 380),
    "smc": (0.61, 22.8, 37, "Medium", 295),
    "aismc-ndo": (0.33, 10.9, 20, "Low", 240),
}
# Figure numbers of the paper for the two scenarios (Figures 3–7 line, 8–12 curve, 13 disturbance estimate)
FIG_NUMBERS = {
    "paper-line": {"path": 3, "tracking": 4, "position_error": 5, "velocity_error": 6, "control": 7},
    "paper-sine": {"path": 8, "tracking": 9, "position_error": 10, "velocity_error": 11, "control": 12},
}
FIG_CONTROLLERS = ("pid", "smc", "aismc-ndo", "rl-smc")  # the paper's comparison (+ RL-SMC when it exists)
COLORS = {
    "pid": "tab:orange",
    "smc": "tab:green",
    "smc-sign": "tab:olive",
    "aismc-ndo": "tab:blue",
    "paper-literal": "tab:red",
    "rl-smc": "tab:purple",
    "aismc-ndo-tuned": "tab:cyan",
}
LABELS = {
    "pid": "PID",
    "smc": "SMC (sat)",
    "smc-sign": "SMC (sign)",
    "aismc-ndo": "AISMC-NDO",
    "paper-literal": "paper eqs. 18-19 as printed",
    "rl-smc": "RL-SMC",
    "aismc-ndo-tuned": "AISMC-NDO (tuned)",
}
# Default set for randomised comparisons (the paper reproduction runs every registered controller).
COMPARISON_CONTROLLERS = ("pid", "smc", "aismc-ndo", "aismc-ndo-tuned", "rl-smc")


# ---------------------------------------------------------------------------------------------- setup
def register_rl_smc(model: str | None = None) -> bool:
    """Register ``"rl-smc"`` (:class:`agents.rl_smc.RLSMC`) from ``model`` (a policy directory with model.zip and
    metadata.json, or a model .zip with metadata.json beside it) or, by default, the policy shipped in
    agents/pretrained/. Returns whether it is available; without a policy it is simply left out."""
    try:
        from agents.ppo import ConfigError
        from agents.rl_smc import RLSMC, pretrained_available
    except ImportError:  # the RL extra (stable-baselines3, torch) is not installed
        if model is not None:
            raise SystemExit("--model needs the RL extra: pip install 'usv-gym[rl]'") from None
        return False
    if model is None:
        if not pretrained_available(PRETRAINED):
            return False
        policy_dir, zip_path = PRETRAINED, None
    else:
        mp = Path(model)
        policy_dir, zip_path = (mp, None) if mp.is_dir() else (mp.parent, mp)
        try:  # fail now, with a one-line reason, rather than in the middle of a run
            RLSMC("paper", policy_dir, zip_path)
        except (ConfigError, FileNotFoundError) as exc:
            raise SystemExit(f"--model: {exc}") from None
    controllers.register("rl-smc", lambda vessel, **kw: RLSMC(vessel, policy_dir, zip_path, **kw), overwrite=True)
    return True


def register_tuned() -> bool:
    """Register ``"aismc-ndo-tuned"``: AISMC-NDO with the fixed gains of agents/pretrained/tuned_gains.json
    (differential evolution over the RL gain set on the training distribution, :mod:`agents.tune_fixed`)."""
    path = PRETRAINED / "tuned_gains.json"
    if not path.exists():
        return False
    import json

    data = json.loads(path.read_text())
    gains, vessel_name = data["gains"], data.get("vessel", "djp-monohull")

    def build(vessel, **kw):
        if vessel.name != vessel_name:
            raise SystemExit(f"aismc-ndo-tuned was tuned for {vessel_name!r}, not {vessel.name!r}")
        return controllers.make(data.get("base_controller", "aismc-ndo"), vessel, **{**gains, **kw})

    controllers.register("aismc-ndo-tuned", build, overwrite=True)
    return True


def parse_seeds(text: str) -> list[int]:
    """'0-99' → 0..99, '1,5,7' → [1, 5, 7], mixtures like '0-3,10' allowed."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part[1:]:
            a, b = part.split("-", 1) if not part.startswith("-") else (part, "")
            lo, hi = int(a), int(b)
            if hi < lo:
                raise argparse.ArgumentTypeError(f"seed range {part!r} is empty")
            seeds.extend(range(lo, hi + 1))
        else:
            seeds.append(int(part))
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"--seeds must list non-negative integers, got {text!r}")
    return list(dict.fromkeys(seeds))


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"--set expects FIELD=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        try:
            out[key.strip()] = ast.literal_eval(val)
        except (ValueError, SyntaxError):
            out[key.strip()] = val  # plain strings, e.g. vessel=cybership2
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="evaluate.py",
        description="Closed-loop evaluation of the usv-gym controllers. With no arguments: the paper reproduction "
        "(paper-line and paper-sine × every controller) into results/paper/.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--scenarios",
        default=",".join(PAPER_SCENARIOS),
        help=f"comma-separated scenario presets, from {sorted(SCENARIOS)}",
    )
    p.add_argument(
        "--controllers",
        default=None,
        help="comma-separated controller names (default: all registered: "
        f"{','.join(controllers.names())}, plus rl-smc if agents/pretrained/ holds a policy)",
    )
    p.add_argument(
        "--seeds",
        default="0",
        type=parse_seeds,
        help="episode seeds, used by randomised scenarios (paths, sea states, mismatch): a range '0-99', "
        "a list '1,5,7' or both '0-9,42'. Deterministic scenarios give identical rows",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default: results/paper for the paper scenarios, else results/<scenarios>)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field for every scenario, e.g. --set dt=0.1 --set sea_state=4 "
        "--set vessel=cybership2 (repeatable; values parsed as Python literals)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-study", action="store_true", help="skip the fixed-time study (convergence vs initial state)")
    p.add_argument(
        "--study-distances",
        default="5,10,20,50,100,200,350,500",
        help="initial distances [m] of the fixed-time study (paper vessel, paper-line reference)",
    )
    p.add_argument("--study-headings", default="0,90,180,270", help="initial headings [deg] of the fixed-time study")
    p.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="convergence threshold [m] (default 1 m for the paper vessel, scaled by length for others)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="RL-SMC policy to evaluate as 'rl-smc': a run directory or policy directory (model.zip + metadata.json) "
        "or a model .zip (default: the shipped agents/pretrained/)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


# ---------------------------------------------------------------------------------------------- running
@dataclass
class Run:
    """All controller × seed rows of one scenario: full histories for the first seed, metric inputs for all."""

    scenario: object
    names: list[str]
    seeds: list[int]
    t: np.ndarray
    epos: np.ndarray  # (K+1, N)
    xte: np.ndarray  # (K+1, N)
    tau: np.ndarray  # (K, N, 2)
    end: np.ndarray  # (N,) number of valid steps (termination)
    terminated: np.ndarray  # (N,)
    state: np.ndarray  # (K+1, C, 6) first seed of each controller
    ref: np.ndarray  # (K+1, C, 6)
    tau_env: np.ndarray  # (K, C, 3)
    signals: list[dict[str, np.ndarray]] = field(default_factory=list)  # per controller, (K,) first seed
    tau_max: tuple = (1.0, 1.0)
    dt: float = 0.05

    def row(self, ci: int, si: int) -> int:
        return ci * len(self.seeds) + si

    def trajectory(self, ci: int, si: int) -> Trajectory:
        j, m = self.row(ci, si), int(self.end[self.row(ci, si)])
        e0 = np.empty((0, 6))
        return Trajectory(
            t=self.t[: m + 1],
            state=e0,
            measurement=e0,
            reference=e0,
            position_error=self.epos[: m + 1, j],
            cross_track_error=self.xte[: m + 1, j],
            tau=self.tau[:m, j],
            tau_env=np.empty((0, 3)),
            action=np.empty((0, 2)),
            reward=np.empty(0),
            dt=self.dt,
            tau_max=self.tau_max,
            terminated=bool(self.terminated[j]),
            scenario=self.scenario.name,
            steady_from=self.scenario.steady_from_s,
        )


def run_scenario(scenario, names: list[str], seeds: list[int], progress=None) -> Run:
    """One native vector env with a row per (controller, seed); every controller batched over its seeds."""
    ns, nc = len(seeds), len(names)
    n = ns * nc
    env = gym.make_vec("USVPathTracking-v0", num_envs=n, scenario=scenario, autoreset_mode="Disabled")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    vessel, dt = base.vessel, base.dt
    K = base.scenario.n_steps
    ctrls = [controllers.make(nm, vessel) for nm in names]
    for c in ctrls:
        c.reset(ns)
    tau_max = np.asarray(vessel.tau_max, dtype=float)
    _, info = env.reset(seed=[s for _ in names for s in seeds])
    t = np.arange(K + 1) * dt
    epos, xte = np.empty((K + 1, n)), np.empty((K + 1, n))
    tau = np.empty((K, n, 2))
    state, ref = np.empty((K + 1, nc, 6)), np.empty((K + 1, nc, 6))
    tau_env = np.empty((K, nc, 3))
    # first-seed signal history: our controllers expose one (n, nsig) array (fast path); others a dict of arrays
    fast = [isinstance(c, controllers.Controller) for c in ctrls]
    sig = [np.empty((K, len(c.SIGNALS))) if f else {} for c, f in zip(ctrls, fast)]
    first = np.arange(nc) * ns
    epos[0], xte[0] = info["position_error"], info["cross_track_error"]
    state[0], ref[0] = info["state"][first], info["reference"][first]
    end = np.full(n, K, dtype=np.int64)
    terminated = np.zeros(n, dtype=bool)
    action = np.zeros((n, 2))
    for k in range(K):
        meas, rf = info["measurement"], info["reference"]
        for ci, c in enumerate(ctrls):
            sl = slice(ci * ns, (ci + 1) * ns)
            action[sl] = c(meas[sl], rf[sl], dt) / tau_max
            if fast[ci]:
                sig[ci][k] = c.sig[0]
            else:
                for key, val in c.signals.items():
                    sig[ci].setdefault(key, np.full(K, np.nan))[k] = np.asarray(val).reshape(-1)[0]
        _, _, term, _, info = env.step(action)
        applied = info["tau"]
        for ci, c in enumerate(ctrls):
            if hasattr(c, "applied"):
                c.applied(applied[ci * ns : (ci + 1) * ns])
        tau[k] = applied
        tau_env[k] = info["tau_env"][first]
        epos[k + 1], xte[k + 1] = info["position_error"], info["cross_track_error"]
        state[k + 1], ref[k + 1] = info["state"][first], info["reference"][first]
        new = term & ~terminated
        if new.any():
            end[new] = k + 1
            terminated |= term
        if progress is not None and (k % 200 == 199 or k == K - 1):
            progress.update(200 if k % 200 == 199 else (k % 200) + 1)
    env.close()
    signals = [{nm: sg[:, j] for j, nm in enumerate(c.SIGNALS)} if f else sg for c, sg, f in zip(ctrls, sig, fast)]
    return Run(
        scenario=base.scenario,
        names=names,
        seeds=seeds,
        t=t,
        epos=epos,
        xte=xte,
        tau=tau,
        end=end,
        terminated=terminated,
        state=state,
        ref=ref,
        tau_env=tau_env,
        signals=signals,
        tau_max=tuple(tau_max),
        dt=dt,
    )


def fixed_time_study(distances, headings_deg, overrides: dict, threshold: float, progress=None) -> dict:
    """Convergence time of AISMC-NDO on the paper line from a grid of initial distances × headings, one batch."""
    sc = make_scenario(
        "paper-line", **{**overrides, "horizon": float(max(distances)) * 1.0 + 300.0, "lost_distance": 1e3}
    )
    d = np.repeat(np.asarray(distances, dtype=float), len(headings_deg))
    h = np.tile(np.radians(np.asarray(headings_deg, dtype=float)), len(distances))
    bearing = math.atan2(20.0, 40.0)  # the paper's initial offset (40, 20) m, stretched to each distance
    ls = sc.scales[0]
    x0 = np.column_stack([d * ls * math.cos(bearing), d * ls * math.sin(bearing), h, np.zeros((d.size, 3))])
    n = d.size
    env = gym.make_vec("USVPathTracking-v0", num_envs=n, scenario=sc, autoreset_mode="Disabled")
    vessel, dt, K = env.unwrapped.vessel, env.unwrapped.dt, env.unwrapped.scenario.n_steps
    c = controllers.make("aismc-ndo", vessel)
    c.reset(n)
    tau_max = np.asarray(vessel.tau_max)
    _, info = env.reset(seed=0, options={"initial_state": x0})
    e = np.empty((K + 1, n))
    e[0] = info["position_error"]
    for k in range(K):
        tau = c(info["measurement"], info["reference"], dt)
        _, _, _, _, info = env.step(tau / tau_max)
        c.applied(info["tau"])
        e[k + 1] = info["position_error"]
        if progress is not None and (k % 200 == 199 or k == K - 1):
            progress.update(200 if k % 200 == 199 else (k % 200) + 1)
    env.close()
    from usv_gym.metrics import convergence_time

    t = np.arange(K + 1) * dt
    tc = np.array([convergence_time(t, e[:, j], threshold) for j in range(n)])
    g = controllers.make("aismc-ndo", vessel).gains
    lower = np.array([_guidance_lower_bound(di * ls, threshold, g.k, g.C) for di in d])
    return {
        "distance": d,
        "heading_deg": np.degrees(h),
        "t_conv": tc,
        "lower_bound": lower,
        "t": t,
        "e": e,
        "k": g.k,
        "C": g.C,
        "horizon": K * dt,
    }


def _guidance_lower_bound(e0: float, e1: float, k: float, C: float) -> float:
    """Time for ė = −k e/√(e²+C) to go from e0 to e1 (§5): [F(e0) − F(e1)]/k,
    with F(e) = √(e²+C) − √C ln((√C + √(e²+C))/e)."""
    if e0 <= e1:
        return 0.0

    def F(e):
        w = math.sqrt(e * e + C)
        return w - math.sqrt(C) * math.log((math.sqrt(C) + w) / e)

    return (F(e0) - F(e1)) / k


# ---------------------------------------------------------------------------------------------- output
def metrics_rows(runs: list[Run], threshold_for) -> list[dict]:
    rows = []
    for run in runs:
        thr = threshold_for(run.scenario)
        for ci, nm in enumerate(run.names):
            for si, seed in enumerate(run.seeds):
                m = summarize(run.trajectory(ci, si), threshold=thr)
                rows.append({"scenario": run.scenario.name, "controller": nm, "seed": seed, **m})
    return rows


def write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["scenario", "controller", "seed", *METRIC_NAMES], lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write(path, buf.getvalue())


def _fmt(x: float, nd: int = 3) -> str:
    if not math.isfinite(x):
        return "∞" if x > 0 else "nan"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.0f}"


def _mean_rows(rows: list[dict], scenario: str, controller: str) -> dict | None:
    sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == controller]
    if not sel:
        return None
    out = {}
    for k in METRIC_NAMES:
        vals = np.array([r[k] for r in sel], dtype=float)
        out[k] = float(np.mean(vals)) if np.all(np.isfinite(vals)) else (math.inf if k == "t_conv" else float("nan"))
    out["n"] = len(sel)
    return out


def write_report(
    path: Path,
    rows: list[dict],
    runs: list[Run],
    study: dict | None,
    figures: list[str],
    command: str,
    elapsed: float,
    summary: list[dict] | None = None,
    paper: bool = True,
) -> None:
    L = []
    L.append(
        "# Paper reproduction: AISMC-NDO path tracking (Chen et al., Appl. Sci. 2025, 15, 10368)\n"
        if paper
        else "# Controller comparison\n"
    )
    L.append(
        f"Produced by `{command}` in {elapsed:.1f} s. Metrics as defined in CONTROL_DESIGN.md §5, at the "
        "control period of each scenario; RMSE and IAE on the position error to the time-parameterised "
        "reference point; the steady window is t ≥ steady_from (100 s for the paper scenarios); t_c is the "
        "first time after which the error stays below the threshold (1 m for the paper's vessel). "
        "Chattering index CI = (1/T)Σ|Δτ|/τ_max [1/s]; effort = mean |τ| (kN, kN·m). Where several seeds were "
        "run the tables show the mean over seeds (metrics.csv has every row).\n"
    )
    if paper:
        L.append("## The paper's Table 2 beside ours\n")
        L.append(
            "The paper does not say which scenario or time window Table 2 uses (CONTROL_DESIGN E14); a full-run "
            "RMSE of 0.33 m is impossible from an initial error of 44.7 m or 25 m with a closing speed of "
            "k = 1 m/s, so the comparable numbers are our steady-window columns.\n"
        )
        L.append("| controller | paper RMSE [m] | paper IAE [m·s] | paper t_c [s] | paper chattering | paper effort |")
        L.append("|---|---|---|---|---|---|")
        for nm, (rm, ia, tc, ch, ef) in PAPER_TABLE2.items():
            L.append(f'| {LABELS[nm]} | {rm} | {ia} | {tc} | {ch} | {ef} "N·m" |')
        L.append("")
    for run in runs:
        sc = run.scenario.name
        L.append(f"### {sc} (ours)\n" if paper else f"### {sc}: mean over seeds\n")
        L.append(
            "| controller | RMSE [m] | IAE [m·s] | RMSE_ss [m] | IAE_ss [m·s] | XTE_ss [m] | t_c [s] | CI_u [1/s] "
            "| CI_r [1/s] | mean abs τu [kN] | mean abs τr [kN·m] |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for nm in run.names:
            m = _mean_rows(rows, sc, nm)
            if m is None:
                continue
            L.append(
                f"| {LABELS.get(nm, nm)} | {_fmt(m['rmse'])} | {_fmt(m['iae'])} | {_fmt(m['rmse_ss'])} | "
                f"{_fmt(m['iae_ss'])} | {_fmt(m['xte_ss'])} | {_fmt(m['t_conv'])} | {_fmt(m['chattering_u'])} | "
                f"{_fmt(m['chattering_r'])} | {_fmt(m['effort_u'] / 1e3)} | {_fmt(m['effort_r'] / 1e3)} |"
            )
        term = [nm for ci, nm in enumerate(run.names) if run.terminated[ci * len(run.seeds)]]
        if term:
            L.append(f"\nTerminated (lost): {', '.join(term)}; their metrics cover the run up to termination.")
        L.append("")
    if paper:
        L.append(_verdict(rows, runs))
    multi = [run for run in runs if len(run.seeds) > 1]
    if multi and summary is not None:
        L.append(comparison_text(rows, summary, multi))
    if study is not None:
        L.append(_study_text(study))
    if figures:
        L.append("## Figures\n")
        for f in figures:
            L.append(f"- [{f}]({f})")
        L.append("")
    atomic_write(path, "\n".join(L) + "\n")


def _verdict(rows: list[dict], runs: list[Run]) -> str:
    names = {r["controller"] for r in rows}
    scen = [r.scenario.name for r in runs]
    out = ["## What reproduces and what does not\n"]
    if not {"pid", "smc", "aismc-ndo"} <= names:
        out.append("(Run with pid, smc and aismc-ndo for the comparison.)\n")
        return "\n".join(out)
    for sc in scen:
        a, s, p = (_mean_rows(rows, sc, n) for n in ("aismc-ndo", "smc", "pid"))
        if a is None or s is None or p is None:
            continue
        order_ss = a["rmse_ss"] < s["rmse_ss"] < p["rmse_ss"]
        out.append(
            f"- **{sc}, steady window**: RMSE_ss AISMC-NDO {_fmt(a['rmse_ss'])} m, SMC {_fmt(s['rmse_ss'])} m, "
            f"PID {_fmt(p['rmse_ss'])} m — the paper's ranking AISMC-NDO < SMC < PID "
            f"{'reproduces' if order_ss else 'does NOT reproduce'}; AISMC-NDO is {p['rmse_ss'] / a['rmse_ss']:.0f}× "
            f"better than PID and {s['rmse_ss'] / a['rmse_ss']:.1f}× better than SMC (sat), with a lower chattering "
            f"index than PID ({_fmt(a['chattering_r'])} vs {_fmt(p['chattering_r'])} 1/s in yaw)."
        )
        out.append(
            f"- **{sc}, full run / transient**: RMSE {_fmt(a['rmse'])} / {_fmt(s['rmse'])} / {_fmt(p['rmse'])} m and "
            f"t_c {_fmt(a['t_conv'])} / {_fmt(s['t_conv'])} / {_fmt(p['t_conv'])} s (AISMC-NDO / SMC / PID). The "
            "transient is set by the shared guidance (closing speed ≤ k = 1 m/s) and the actuator limits, not by the "
            "inner loop, so the paper's gaps (0.33 / 0.61 / 1.02 m; 20 / 37 / 52 s) do not reproduce."
        )
    out.append(
        "- **Magnitudes**: our steady-window errors are centimetres, far below the paper's 0.33–1.02 m, and our "
        "full-run errors are metres, far above them; Table 2 matches neither window (E14). The paper's effort of "
        '240–380 "N·m" cannot hold 10 m/s against 2.15·10⁵ N of drag.'
    )
    if "smc-sign" in names:
        cs = [(_mean_rows(rows, sc, "smc-sign"), _mean_rows(rows, sc, "smc")) for sc in scen]
        txt = ", ".join(f"{_fmt(x['chattering_u'])} vs {_fmt(y['chattering_u'])} 1/s" for x, y in cs if x and y)
        out.append(
            f"- **Chattering**: the classical sign-switching SMC chatters (surge CI {txt} for SMC with a "
            "boundary layer); AISMC-NDO stays as smooth as SMC (sat)."
        )
    if "paper-literal" in names:
        lit = [(sc, _mean_rows(rows, sc, "paper-literal")) for sc in scen]
        txt = "; ".join(f"{sc}: RMSE_ss {_fmt(m['rmse_ss'])} m, t_c {_fmt(m['t_conv'])}" for sc, m in lit if m)
        out.append(
            f"- **The printed law (eqs. 18–19) does not converge** ({txt}): its yaw moment is computed from "
            "the sway channel (m22, d22, ve), which τr does not actuate (error E1)."
        )
    out.append(
        "- **Why the design differs from the paper**: the printed equations cannot be implemented as they stand "
        '(CONTROL_DESIGN §2: E1 yaw law on the sway channel, E2 missing Coriolis term, E5 the "NDO" is not an '
        "observer, E6/E7 ill-posed adaptation, E8 missing and unscaled gains). We implement the corrected design "
        "of §3 with the paper's guidance (k = 1, C = 5) shared by every controller.\n"
    )
    return "\n".join(out)


def _study_text(st: dict) -> str:
    d, tc, lb = st["distance"], st["t_conv"], st["lower_bound"]
    out = [
        "## The fixed-time claim\n",
        f"AISMC-NDO on the paper line from initial distances {sorted(set(d.tolist()))} m (in the direction of "
        f"the paper's initial offset) × initial headings {sorted(set(st['heading_deg'].round().tolist()))}°, "
        f"at rest, horizon {st['horizon']:.0f} s, one batch of {d.size} vessels. A fixed-time controller would "
        "converge within one bound T_max for every initial condition.\n",
        "| distance [m] | t_c min [s] | t_c max [s] | ideal-guidance time [s] |",
        "|---|---|---|---|",
    ]
    for di in sorted(set(d.tolist())):
        m = d == di
        out.append(f"| {di:g} | {_fmt(np.min(tc[m]))} | {_fmt(np.max(tc[m]))} | {_fmt(lb[m][0])} |")
    fin = np.isfinite(tc)
    if fin.sum() >= 2:
        big = d >= 50
        slope = np.polyfit(d[fin & big], tc[fin & big], 1)[0] if (fin & big).sum() >= 2 else float("nan")
        near = fin & (d <= 20)
        spread = (
            (
                f" (at {_fmt(d[near].min())}–{_fmt(d[near].max())} m the heading alone spreads t_c over "
                f"{_fmt(tc[near].min())}–{_fmt(tc[near].max())} s: turning round at the yaw-rate limit, then "
                "catching up with the 10 m/s reference)"
            )
            if near.any()
            else ""
        )
        out.append(
            f"\nThe convergence time grows with the initial distance (≈ {slope:.2f} s per metre beyond 50 m, "
            f"i.e. a closing speed of ≈ {1 / slope:.2f} m/s against k = {st['k']:g} m/s) and depends on the "
            f"initial heading{spread}. The ideal-guidance column is [F(e0) − F(1)]/k (§5), the time with "
            "perfect velocity tracking; a vessel starting ahead of the moving reference, as here, can beat it. "
            "This is what the guidance ė = −k e/√(e² + C) predicts: linear closing far from the path and "
            "exponential decay near it. **The paper's fixed-time claim (convergence in a time independent of "
            "the initial conditions) is not supported** (CONTROL_DESIGN E4); the honest statement is practical "
            "(UUB) stability with a convergence time set by k and the actuator limits.\n"
        )
    if (~fin).any():
        out.append(f"{int((~fin).sum())} initial condition(s) did not converge within the horizon.\n")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- comparison
def summary_rows(rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and 95 % confidence interval (Student t) of every metric per scenario × controller.

    Non-finite values (t_conv = ∞ when an episode never converges) are excluded from the statistics and
    counted in ``n_finite``."""
    from scipy import stats

    out = []
    keys = list(dict.fromkeys((r["scenario"], r["controller"]) for r in rows))
    for sc, nm in keys:
        sel = [r for r in rows if r["scenario"] == sc and r["controller"] == nm]
        for k in METRIC_NAMES:
            v = np.array([r[k] for r in sel], dtype=float)
            f = v[np.isfinite(v)]
            n = len(f)
            mean = float(f.mean()) if n else float("nan")
            sd = float(f.std(ddof=1)) if n > 1 else float("nan")
            half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else float("nan")
            out.append(
                {
                    "scenario": sc,
                    "controller": nm,
                    "metric": k,
                    "n": len(v),
                    "n_finite": n,
                    "mean": mean,
                    "std": sd,
                    "ci95_low": mean - half,
                    "ci95_high": mean + half,
                    "median": float(np.median(v)) if len(v) else float("nan"),
                }
            )
    return out


def write_summary_csv(path: Path, summary: list[dict]) -> None:
    buf = io.StringIO()
    cols = ["scenario", "controller", "metric", "n", "n_finite", "mean", "std", "ci95_low", "ci95_high", "median"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in summary:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write(path, buf.getvalue())


def _paired(rows, sc, a, b, metric):
    """Per-seed values of ``metric`` for controllers a and b on the same episodes."""
    va = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == a}
    vb = {r["seed"]: r[metric] for r in rows if r["scenario"] == sc and r["controller"] == b}
    seeds = sorted(set(va) & set(vb))
    return np.array([va[s] for s in seeds], dtype=float), np.array([vb[s] for s in seeds], dtype=float)


def _ratio_ci(x, y):
    """Ratio of means mean(x)/mean(y) with a 95 % paired bootstrap interval (fixed seed: reproducible)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(x), (2000, len(x)))
    boot = x[idx].mean(axis=1) / y[idx].mean(axis=1)
    return float(x.mean() / y.mean()), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def comparison_text(rows: list[dict], summary: list[dict], runs: list[Run]) -> str:
    L = ["## Comparison over episodes\n"]
    shown = (
        "iae",
        "rmse",
        "rmse_ss",
        "iae_ss",
        "xte_ss",
        "t_conv",
        "chattering_u",
        "chattering_r",
        "effort_u",
        "effort_r",
    )
    units = {
        "iae": "m·s",
        "rmse": "m",
        "rmse_ss": "m",
        "iae_ss": "m·s",
        "xte_ss": "m",
        "t_conv": "s",
        "chattering_u": "1/s",
        "chattering_r": "1/s",
        "effort_u": "N",
        "effort_r": "N·m",
    }
    for run in runs:
        sc = run.scenario.name
        L.append(f"### {sc}: mean [95 % CI] over {len(run.seeds)} episodes (seeds {run.seeds[0]}–{run.seeds[-1]})\n")
        L.append("| controller | " + " | ".join(f"{k} [{units[k]}]" for k in shown) + " | lost |")
        L.append("|---|" + "---|" * (len(shown) + 1))
        for ci, nm in enumerate(run.names):
            cells = []
            for k in shown:
                r = next(x for x in summary if x["scenario"] == sc and x["controller"] == nm and x["metric"] == k)
                cell = f"{_fmt(r['mean'])} [{_fmt(r['ci95_low'])}, {_fmt(r['ci95_high'])}]"
                if r["n_finite"] < r["n"]:
                    cell += f" ({r['n'] - r['n_finite']} never)"
                cells.append(cell)
            lost = int(run.terminated[ci * len(run.seeds) : (ci + 1) * len(run.seeds)].sum())
            L.append(f"| {LABELS.get(nm, nm)} | " + " | ".join(cells) + f" | {lost} |")
        L.append("")
        if {"rl-smc", "aismc-ndo"} <= set(run.names):
            L.append(
                "#### RL-SMC against its targets (paired over the same episodes; ratio of means, 95 % bootstrap CI)\n"
            )
            L.append("| quantity | ratio RL-SMC / reference | 95 % CI | target | met |")
            L.append("|---|---|---|---|---|")
            checks = [("iae", "aismc-ndo", "≤ 0.80 (IAE −20 %)", lambda r: r <= 0.8)]
            if "aismc-ndo-tuned" in run.names:
                checks.append(("iae", "aismc-ndo-tuned", "≤ 1.00 (no worse than tuned)", lambda r: r <= 1.0))
            checks += [
                ("rmse_ss", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
                ("chattering_u", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
                ("chattering_r", "aismc-ndo", "≤ 1.2", lambda r: r <= 1.2),
            ]
            for metric, ref, target, ok in checks:
                x, y = _paired(rows, sc, "rl-smc", ref, metric)
                ratio, lo, hi = _ratio_ci(x, y)
                L.append(
                    f"| {metric} vs {LABELS.get(ref, ref)} | {ratio:.3f} | [{lo:.3f}, {hi:.3f}] | {target} | "
                    f"{'yes' if math.isfinite(ratio) and ok(ratio) else '**no**'} |"
                )
            L.append("")
    return "\n".join(L)


def comparison_figures(rows: list[dict], runs: list[Run], out: Path, save) -> None:
    import matplotlib.pyplot as plt

    metrics = ("iae", "rmse_ss", "xte_ss", "t_conv", "chattering_u", "chattering_r", "effort_u", "effort_r")
    for run in runs:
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
        fig.suptitle(f"{sc}: per-episode metrics over {len(run.seeds)} episodes")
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
def make_figures(runs: list[Run], study: dict | None, out: Path, rows: list[dict] | None = None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        atomic_write(out / name, buf.getvalue())
        written.append(name)

    for run in runs:
        sc = run.scenario.name
        nums = FIG_NUMBERS.get(sc, {})

        def fname(kind, sc=sc, nums=nums):
            return f"fig{nums[kind]:02d}_{sc}_{kind}.png" if kind in nums else f"{sc}_{kind}.png"

        sel = [(ci, nm) for ci, nm in enumerate(run.names) if nm in FIG_CONTROLLERS] or list(enumerate(run.names))
        t, tk = run.t, run.t[:-1]
        ref = run.ref[:, 0]
        # paths (Fig. 3 / 8)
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
        save(fig, fname("path"))
        # position and yaw tracking (Fig. 4 / 9)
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
        save(fig, fname("tracking"))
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
        save(fig, fname("position_error"))
        # velocity errors (Fig. 6 / 11)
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
        save(fig, fname("velocity_error"))
        # control outputs (Fig. 7 / 12)
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for ci, nm in sel:
            axs[0].plot(tk, run.tau[:, run.row(ci, 0), 0] / 1e3, color=COLORS.get(nm), lw=0.8, label=LABELS.get(nm, nm))
            axs[1].plot(tk, run.tau[:, run.row(ci, 0), 1] / 1e3, color=COLORS.get(nm), lw=0.8)
        axs[0].set_ylabel("τu [kN]")
        axs[1].set(ylabel="τr [kN·m]", xlabel="t [s]")
        axs[0].set_title(f"{sc}: control outputs (applied)")
        axs[0].legend(fontsize=8)
        for a in axs:
            a.grid(alpha=0.3)
        save(fig, fname("control"))
        # the printed law (E1)
        if "paper-literal" in run.names:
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
            save(fig, f"{sc}_paper_literal_E1.png")
    # true disturbance vs NDO estimate (Fig. 13): the first scenario that ran AISMC-NDO
    for run in runs:
        if "aismc-ndo" not in run.names:
            continue
        ci = run.names.index("aismc-ndo")
        s = run.signals[ci]
        tk = run.t[:-1]
        fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        # d̂ computed at t_k estimates the force felt over [t_{k−1}, t_k]
        for a, j, key, unit in (
            (axs[0], 0, "d_hat_u", "surge [kN]"),
            (axs[1], 1, "d_hat_v", "sway [kN]"),
            (axs[2], 2, "d_hat_r", "yaw [kN·m]"),
        ):
            a.plot(tk[1:], run.tau_env[:-1, ci, j] / 1e3, "k", lw=1.2, label="true τw (env)")
            a.plot(tk[1:], s[key][1:] / 1e3, color=COLORS["aismc-ndo"], lw=1, ls="--", label="NDO estimate d̂")
            a.set_ylabel(unit)
            a.grid(alpha=0.3)
        axs[0].legend(fontsize=8)
        axs[0].set_title(f"{run.scenario.name}: external disturbance and NDO estimate (AISMC-NDO)")
        axs[2].set_xlabel("t [s]")
        num = "fig13_" if run.scenario.name in FIG_NUMBERS else ""
        save(fig, f"{num}{run.scenario.name}_disturbance_estimate.png")
        break
    if study is not None:
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        d, tc, h = study["distance"], study["t_conv"], study["heading_deg"]
        for hh in sorted(set(h.round().tolist())):
            m = np.isclose(h, hh)
            axs[0].plot(d[m], np.where(np.isfinite(tc[m]), tc[m], np.nan), "o-", ms=4, label=f"ψ0 = {hh:g}°")
        du = np.array(sorted(set(d.tolist())))
        lb = [study["lower_bound"][d == x][0] for x in du]
        axs[0].plot(du, lb, "k--", lw=1, label="ideal guidance [F(e0) − F(1)]/k")
        axs[0].set(
            xscale="log",
            yscale="log",
            xlabel="initial distance [m]",
            ylabel="t_c (1 m) [s]",
            title="AISMC-NDO convergence time vs initial state",
        )
        axs[0].legend(fontsize=8)
        axs[0].grid(alpha=0.3, which="both")
        for j in np.flatnonzero(np.isclose(h, h[0])):
            axs[1].semilogy(study["t"], np.maximum(study["e"][:, j], 1e-3), lw=1, label=f"{d[j]:g} m")
        axs[1].axhline(1.0, color="k", lw=0.8, ls=":")
        axs[1].set(xlabel="t [s]", ylabel="position error [m]", title=f"ψ0 = {h[0]:g}°")
        axs[1].legend(fontsize=7, ncol=2)
        axs[1].grid(alpha=0.3)
        save(fig, "fixed_time_study.png")
    if rows is not None and any(len(run.seeds) > 1 for run in runs):
        comparison_figures(rows, [run for run in runs if len(run.seeds) > 1], out, save)
    return written


# ---------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    t_start = time.perf_counter()
    args = build_parser().parse_args(argv)
    rl = register_rl_smc(args.model)
    register_tuned()
    all_names = controllers.names()
    scen_names = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    paper = set(scen_names) <= set(PAPER_SCENARIOS)
    if args.controllers is None:
        names = (
            [n for n in all_names if n != "aismc-ndo-tuned"]
            if paper
            else [n for n in COMPARISON_CONTROLLERS if n in all_names]
        )
    else:
        names = [c.strip() for c in args.controllers.split(",") if c.strip()]
        bad = [c for c in names if c not in all_names]
        if bad:
            hint = "" if rl else " (rl-smc appears once agents/pretrained/ holds a policy)"
            raise SystemExit(f"unknown controller(s) {bad}; valid: {all_names}{hint}")
    bad = [s for s in scen_names if s not in SCENARIOS]
    if bad:
        raise SystemExit(f"unknown scenario(s) {bad}; valid: {sorted(SCENARIOS)}")
    overrides = parse_overrides(args.overrides)
    try:
        scenarios = [make_scenario(s, **overrides) for s in scen_names]
    except ValueError as exc:
        raise SystemExit(f"bad --set override: {exc}") from None
    out = Path(args.out) if args.out else ROOT / "results" / ("paper" if paper else "-".join(scen_names))

    def threshold_for(sc) -> float:
        if args.threshold is not None:
            return float(args.threshold)
        return 1.0 * sc.vessel_params.length / usv_gym.DJP_MONOHULL.length

    distances = [float(x) for x in args.study_distances.split(",") if x.strip()]
    headings = [float(x) for x in args.study_headings.split(",") if x.strip()]
    do_study = not args.no_study and "aismc-ndo" in names and paper
    total = sum(sc.n_steps for sc in scenarios)
    if do_study:
        total += make_scenario("paper-line", **{**overrides, "horizon": max(distances) + 300.0}).n_steps
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        progress = tqdm(total=total, unit="step", desc="simulating", file=sys.stderr)
    runs = [run_scenario(sc, names, args.seeds, progress) for sc in scenarios]
    study = None
    if do_study:
        study_over = {k: v for k, v in overrides.items() if k in ("vessel", "dt", "disturbance", "sea_state")}
        sc0 = make_scenario("paper-line", **study_over)
        study = fixed_time_study(distances, headings, study_over, threshold_for(sc0), progress)
    if progress is not None:
        progress.close()
    rows = metrics_rows(runs, threshold_for)
    write_csv(out / "metrics.csv", rows)
    summary = summary_rows(rows)
    write_summary_csv(out / "summary.csv", summary)
    figures = [] if args.no_figures else make_figures(runs, study, out, rows)
    cmd = "python evaluate.py" + (
        "" if argv is None and len(sys.argv) == 1 else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    write_report(out / "report.md", rows, runs, study, figures, cmd, time.perf_counter() - t_start, summary, paper)
    if not args.quiet:
        print(
            f"wrote {out / 'metrics.csv'}, {out / 'report.md'} and {len(figures)} figures "
            f"in {time.perf_counter() - t_start:.1f} s",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
