#!/usr/bin/env python
"""Evaluate controllers on usv-gym scenarios; with no arguments, reproduce the paper (docs/control_design.md §5–6).

    python evaluate.py                                   # both paper scenarios × all controllers → results/paper/
    python evaluate.py --scenarios robustness --seeds 0-99 --controllers smc,aismc-ndo   # → runs/evaluate/<slug>/
    python evaluate.py --scenarios random --seeds 100200-100299 --update-results         # → results/random/

A thin command line over :mod:`usv_gym.evaluation` (what is computed and written is documented there). Any run
but the plain one writes ``runs/evaluate/<slug>/`` or ``--out``, never ``results/`` without ``--update-results``.
"""

from __future__ import annotations

import argparse
import ast
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from anywhere, before the package is (re)installed
    sys.path.insert(0, str(ROOT))

import usv_gym  # noqa: E402, F401  (registers the env ids)
from usv_gym.cli import OneLineArgumentParser, UsageError, one_line  # noqa: E402
from usv_gym.evaluation import campaign as cmp  # noqa: E402
from usv_gym.evaluation import outputs  # noqa: E402
from usv_gym.evaluation.lock import LOCK_NAME  # noqa: E402
from usv_gym.evaluation.registry import ControllerRegistry  # noqa: E402
from usv_gym.parallel import BACKENDS, CONNECT_TIMEOUT  # noqa: E402
from usv_gym.scenarios import SCENARIOS  # noqa: E402
from usv_gym.seeds import evaluation_seed_warning  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"  # the shipped policy and tuned gains
# flags that change how a run executes or where it writes, not its numbers: left out of the report's command
_EXECUTION_FLAGS = {"--out": 1, "--quiet": 0, "--resume": 0, "--update-results": 0, "--chunk-size": 1}
_EXECUTION_FLAGS |= {"--backend": 1, "--workers": 1, "--scheduler": 1, "--scheduler-timeout": 1}


def parse_seeds(text: str) -> list[int]:
    """'0-99' → 0..99, '1,5,7' → [1, 5, 7], mixtures like '0-3,10' allowed."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, "")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise argparse.ArgumentTypeError(f"seed range {part!r} is empty")
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected non-negative integers or ranges like '0-99', got {part!r}"
            ) from None
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"--seeds must list non-negative integers, got {text!r}")
    return list(dict.fromkeys(seeds))


def parse_overrides(items: list[str]) -> dict:
    """``FIELD=VALUE`` items as a dict, values parsed as Python literals (else kept as strings)."""
    out = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set expects FIELD=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        try:
            out[key.strip()] = ast.literal_eval(val)
        except (ValueError, SyntaxError):
            out[key.strip()] = val  # plain strings, e.g. vessel=cybership2
    return out


def _numbers(positive: bool):
    def parse(text: str) -> list[float]:
        try:
            vals = [float(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if not vals or not all(math.isfinite(v) and (v > 0 or not positive) for v in vals):
            kind = "positive finite" if positive else "finite"
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind} numbers, got {text!r}")
        return vals

    return parse


def _positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return v

    return parse


_HELP = {
    "controllers": "comma-separated controller names. Default for the paper scenarios: every controller but "
    "aismc-ndo-tuned (with rl-smc if agents/pretrained/ holds a policy); for other scenarios: "
    f"{','.join(cmp.COMPARISON_CONTROLLERS)} (aismc-ndo-tuned: the fixed gains of agents/pretrained/tuned_gains.json)",
    "seeds": "episode seeds, used by randomised scenarios (paths, sea states, mismatch): a range '0-99', a list "
    "'1,5,7' or both '0-9,42'. Deterministic scenarios give identical rows",
    "out": "output directory (default: results/paper for the plain paper run, else runs/evaluate/<scenarios>"
    "[__<overrides, seeds, controllers...>]); inside results/ only with --update-results (or for the plain paper "
    f"run). One evaluation at a time: a running one holds {LOCK_NAME} there (with its PID) and a second one into the "
    "same directory exits with status 2 naming that PID; a lock left by a killed run is taken over. An --out that "
    "cannot be written exits with status 2",
    "update-results": "regenerate committed results on purpose: without --out, write results/paper (paper "
    "scenarios) or results/<scenarios>; and allow an --out inside results/",
    "set": "override a scenario field for every scenario, e.g. --set dt=0.1 --set sea_state=4 --set "
    "vessel=cybership2 (repeatable; values parsed as Python literals)",
    "study-distances": "initial distances [m] of the fixed-time study (for the paper vessel, scaled by length for "
    "others; paper-line reference)",
    "threshold": "convergence threshold [m] (default 1 m for the paper vessel, scaled by length for others)",
    "model": "RL-SMC policy to evaluate as 'rl-smc': a run directory or policy directory (model.zip + "
    "metadata.json) or a model .zip (default: the shipped agents/pretrained/). model.zip and vecnormalize.pkl are "
    "pickles: loading them runs any code they contain, so pass only files you trust",
    "chunk-size": "seeds per chunk: each scenario's seeds run in chunks of this many, and each finished chunk's "
    "per-episode metrics are written atomically to <out>/episodes/<scenario>/<chunk>.json. Analytic controllers' "
    "results do not depend on it, nor do RL-SMC's with its numpy inference (a policy that falls back to SB3 agrees "
    "to ~1e-7 relative: torch float32 batching). Default: automatic "
    f"(deterministic), about {cmp.CHUNK_ROW_STEPS:.0e} (row × step) per chunk, a few seconds of work",
    "resume": "continue an interrupted run into the same --out: reuse every chunk in <out>/episodes/ made with the "
    "same settings (scenario fields, controllers, threshold, policy files; give the same --chunk-size) and run only "
    "the missing ones, so the outputs equal an uninterrupted run's. A file in a chunk's place that is not a valid "
    "chunk is named in a warning on stderr and recomputed. Without it every chunk is rerun",
    "backend": "where the chunks run: 'serial' (this process), 'processes' (local worker processes) or 'dask' (a "
    "Dask cluster, see --scheduler; needs pip install 'usv-gym[distributed]'). Results are identical for every "
    "backend and worker count. Default: processes when a scenario has several chunks and more than 16 episodes, "
    "else serial",
    "workers": "worker processes for --backend processes, or for the LocalCluster that --backend dask starts when "
    "no --scheduler is given (default: the usable CPU cores)",
    "scheduler": "with --backend dask: an existing scheduler ('tcp://host:8786') or a scheduler file (*.json, e.g. "
    "from dask-jobqueue or dask-mpi); without it a LocalCluster is started. A missing or unreadable file fails at "
    "once; a scheduler that does not answer, or has no worker, within --scheduler-timeout fails then (status 2)",
    "scheduler-timeout": "with --scheduler: seconds to wait for the Dask scheduler to answer and to have at least "
    "one worker",
    "quiet": "no progress bar and no notes on stderr (warnings, e.g. a rejected chunk file, are still printed)",
    "matrix": "run the coverage matrix instead (vessels x path presets x pid/smc/aismc-ndo x {calm, rough}, random "
    "starts, and rl-smc (--model, default the shipped policy) on the vessel its policy was trained on; "
    "usv_gym.coverage) over --seeds (default here 0-2) and write episodes.csv, matrix.csv, matrix.md and "
    "matrix.png into --out (default results/matrix for seeds 0-2, else runs/evaluate/matrix__seeds<seeds>)",
}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="evaluate.py",
        description="Closed-loop evaluation of the usv-gym controllers (library: usv_gym.evaluation). With no "
        "arguments: the paper reproduction (paper-line and paper-sine × every controller) into results/paper/; other "
        "runs into runs/evaluate/<slug>/ or --out. Per-episode results are written chunk by chunk to <out>/episodes/ "
        "(see --chunk-size, --resume). metrics.csv has one row per episode: scenario, controller, seed, vessel, "
        "sea_state (empty when the disturbance ignores it), lost (terminated before the horizon; steady-window metrics "
        "are nan if it ended before steady_from), the metrics, and error (a controller's exception: that episode only "
        "fails, the run goes on). summary.csv counts lost episodes (n_lost) and the NaN left out of each mean (n_nan). "
        "Bad input exits with status 2 and a one-line message.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add, h = p.add_argument, _HELP
    add("--scenarios", default=",".join(cmp.PAPER_SCENARIOS), help=f"comma-separated presets from {sorted(SCENARIOS)}")
    add("--controllers", default=None, help=h["controllers"])
    add("--seeds", default="0", type=parse_seeds, help=h["seeds"])
    add("--out", default=None, help=h["out"])
    add("--update-results", action="store_true", help=h["update-results"])
    add("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE", help=h["set"])
    add("--no-figures", action="store_true", help="skip the PNG figures")
    add("--no-study", action="store_true", help="skip the fixed-time study (convergence vs initial state)")
    add("--study-distances", default="5,10,20,50,100,200,350,500", type=_numbers(True), help=h["study-distances"])
    add("--study-headings", default="0,90,180,270", type=_numbers(False), help="initial headings [deg] of the study")
    add("--threshold", type=_positive(float), default=None, help=h["threshold"])
    add("--model", default=None, help=h["model"])
    add("--chunk-size", type=_positive(int), default=None, metavar="SEEDS", help=h["chunk-size"])
    add("--resume", action="store_true", help=h["resume"])
    add("--backend", choices=BACKENDS, default=None, help=h["backend"])
    add("--workers", type=_positive(int), default=None, help=h["workers"])
    add("--scheduler", default=None, metavar="ADDRESS", help=h["scheduler"])
    timeout = {"type": _positive(float), "default": CONNECT_TIMEOUT, "metavar": "SECONDS"}
    add("--scheduler-timeout", **timeout, help=h["scheduler-timeout"])
    add("--quiet", action="store_true", help=h["quiet"])
    add("--matrix", action="store_true", help=h["matrix"])
    return p


def reproduce_command(argv: list[str]) -> str:
    """The command line without the flags that do not change the numbers (output place, execution, verbosity)."""
    kept, skip = [], 0
    for a in argv:
        if skip:
            skip -= 1
        elif a.split("=", 1)[0] in _EXECUTION_FLAGS:
            skip = 0 if "=" in a else _EXECUTION_FLAGS[a]
        else:
            kept.append(a)
    return " ".join(["python evaluate.py", *kept])


def main(argv: list[str] | None = None) -> int:
    """The command line; bad input prints one line ``evaluate.py: error: ...`` and returns 2."""
    try:
        return _main(sys.argv[1:] if argv is None else list(argv))
    except UsageError as exc:
        print(f"evaluate.py: error: {one_line(exc)}", file=sys.stderr)
        return 2


def _run_matrix(args) -> int:
    """``--matrix``: the coverage matrix of :mod:`usv_gym.coverage` (the logic lives there)."""
    from usv_gym import coverage

    seeds = list(args.seeds) if list(args.seeds) != [0] else [0, 1, 2]  # --seeds default 0 means: 0-2 here
    default = outputs.matrix_out(seeds, ROOT, args.update_results)
    out = outputs.check_out(Path(args.out) if args.out else default, ROOT, default, args.update_results)
    rows = coverage.run_matrix(seeds=seeds, progress=None if args.quiet else _note, model=args.model)
    print(open(coverage.write_matrix(rows, out, figure=not args.no_figures)["markdown"], encoding="utf-8").read())
    return 0


def _note(msg: str) -> None:
    print(msg, file=sys.stderr)


def _main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.matrix:
        return _run_matrix(args)
    try:
        registry = ControllerRegistry(model=args.model, pretrained=PRETRAINED)
    except UsageError as exc:
        raise UsageError(f"--model: {exc}") from None
    split = lambda text: None if text is None else tuple(text.split(","))  # noqa: E731
    campaign = cmp.Campaign(
        scenarios=split(args.scenarios), controllers=split(args.controllers), seeds=tuple(args.seeds),
        overrides=parse_overrides(args.overrides), threshold=args.threshold, model=args.model,
        study=not args.no_study, study_distances=tuple(args.study_distances),
        study_headings=tuple(args.study_headings), figures=not args.no_figures,
    ).resolved(registry)  # fmt: skip
    default = outputs.default_out(campaign, registry, ROOT, args.update_results)
    allowed = default if outputs.is_default(campaign, registry) or args.update_results else None
    out = outputs.check_out(Path(args.out) if args.out else default, ROOT, allowed, args.update_results)
    for sc in campaign.scenarios:  # in-sample numbers for a fitted controller are said, even with --quiet
        warn = evaluation_seed_warning(campaign.seeds, campaign.controllers, sc not in cmp.PAPER_SCENARIOS)
        if warn:
            print(f"evaluate.py: warning: {sc}: {warn}", file=sys.stderr)
    note = None if args.quiet else _note
    how = {k: getattr(args, k) for k in ("resume", "chunk_size", "backend", "workers", "scheduler")}
    how |= {"timeout": args.scheduler_timeout, "progress": not args.quiet, "note": note}
    res = cmp.run_campaign(campaign, out, registry=registry, command=reproduce_command(argv), **how)
    if note is not None:
        note(f"wrote {out / 'metrics.csv'}, {out / 'report.md'} and {len(res.files) - 3} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
