"""Compare two ``metrics.csv`` files number by number (issue 16's numerics rule for non-bitwise speed-ups).

``python -m benchmarks.compare_metrics results/paper/metrics.csv /tmp/perf-paper/metrics.csv`` prints the largest
relative difference of any number and exits 0 when every number agrees to ``--digits`` significant digits (and
every other field, the header and the row count are equal), 1 otherwise; user errors exit 2.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _round(x: float, digits: int) -> str:
    return f"{x:.{digits}g}"


def compare(a: Path, b: Path, digits: int = 6) -> tuple[bool, float, list[str]]:
    """(all equal to ``digits`` significant digits, max relative difference, the differences found)."""
    ra = list(csv.reader(a.open(newline="")))
    rb = list(csv.reader(b.open(newline="")))
    problems: list[str] = []
    if not ra or not rb or ra[0] != rb[0]:
        return False, math.inf, [f"headers differ: {ra[:1]} against {rb[:1]}"]
    if len(ra) != len(rb):
        return False, math.inf, [f"{len(ra) - 1} rows against {len(rb) - 1}"]
    header, worst = ra[0], 0.0
    for n, (x, y) in enumerate(zip(ra[1:], rb[1:]), start=2):
        for col, u, v in zip(header, x, y):
            fu, fv = _number(u), _number(v)
            if fu is None or fv is None or not (math.isfinite(fu) and math.isfinite(fv)):
                if u != v:
                    problems.append(f"line {n}, {col}: {u!r} against {v!r}")
                continue
            rel = 0.0 if fu == fv else abs(fu - fv) / max(abs(fu), abs(fv))
            worst = max(worst, rel)
            if _round(fu, digits) != _round(fv, digits):
                problems.append(f"line {n}, {col}: {u} against {v} (relative {rel:.3g})")
    return not problems, worst, problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.compare_metrics", description=__doc__.split("\n\n")[0])
    p.add_argument("reference", type=Path, help="the committed metrics.csv (e.g. results/paper/metrics.csv)")
    p.add_argument("candidate", type=Path, help="the metrics.csv of the run to check")
    p.add_argument("--digits", type=int, default=6, help="significant digits every number must agree to (1-17)")
    args = p.parse_args(argv)
    if not 1 <= args.digits <= 17:
        print(f"error: --digits must be in 1..17, got {args.digits}", file=sys.stderr)
        return 2
    for f in (args.reference, args.candidate):
        if not f.is_file():
            print(f"error: no such file: {f}", file=sys.stderr)
            return 2
    ok, worst, problems = compare(args.reference, args.candidate, args.digits)
    for line in problems:
        print(line)
    print(f"max relative difference {worst:.3g}; {'equal' if ok else 'NOT equal'} to {args.digits} significant digits")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
