"""Mutation testing of the physics: do the physics tests notice a wrong sign, operator or constant?

A small AST-level mutation runner (numba-compatible: the tests run with ``NUMBA_DISABLE_JIT=1``, so a
mutant costs a Python test run, not a recompilation). It enumerates mutation sites in the physics
sources, applies one mutation at a time to a scratch copy of the package, runs the physics tests
there with ``-x`` under a per-mutant timeout and records the outcome:

* ``killed``: a test failed (or errored); ``timeout``: the run exceeded the timeout (counted as killed,
  as mutmut does); ``survived``: every test passed.

Mutation operators: ``+`` ↔ ``-``, ``*`` ↔ ``/``, removal of a unary minus, float literals scaled by 1.1
and by 0.5, and comparison swaps (``<`` ↔ ``<=``, ``>`` ↔ ``>=``, ``==`` ↔ ``!=``). Functions that are not
physics (input validation, name resolution, plumbing) and the vessels' assumed, unreferenced sizes and
operating limits are not mutated; see ``SKIP_FUNCTIONS`` and ``SKIP_KEYWORDS``.

Results are appended to a JSON-lines file as they come (one line per mutant, flushed), so a long run
never loses what it has done; ``--resume`` skips mutants already in the file.

Example (the sample reported in docs/testing.md)::

    python tools/mutate_physics.py --sample 150 --seed 13 --out mutants.jsonl
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGETS = (
    "usv_gym/dynamics.py",
    "usv_gym/forces.py",
    "usv_gym/vessels.py",
    "usv_gym/disturbances/__init__.py",
    "usv_gym/disturbances/_kernel.py",
)
PHYSICS_TESTS = ("tests/test_physics_validation.py", "tests/test_dynamics.py", "tests/test_disturbances.py")
# Not physics: input validation, lookup and conversion plumbing, and the fast-path guard of a series.
SKIP_FUNCTIONS = {
    "_check_finite",
    "_check_positive",
    "_check_nonpositive",
    "__post_init__",
    "_finite",
    "_direction",
    "get_vessel",
    "make_disturbance",
    "replace",
    "components",
    "_as_dp",
    "rk4_step",
    "state_derivative",
    "steady_speed",
    "surge_damping_force",
    "nominal_diagonal",
    "perturbed",
    "D",
    "diagonal_coriolis_damping",  # the controllers' nominal model, not the plant (tests/test_controllers.py)
}
# Vessel fields that are assumptions of this project without an independent reference (sizes, windage
# areas, actuator limits, design speed): a changed value is a different vessel, not wrong physics.
SKIP_KEYWORDS = {"length", "beam", "draft", "area_frontal", "area_lateral", "u_design", "tau_max", "description"}

_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
_CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq, ast.NotEq: ast.Eq}
_SYMBOL = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">",
           ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}  # fmt: skip


@dataclass(frozen=True)
class Mutant:
    file: str
    index: int  # position of the site in the deterministic walk of the file's AST
    kind: str  # binop, unary, const, compare
    variant: str  # what it becomes
    line: int
    function: str
    text: str  # the original source fragment

    @property
    def key(self) -> str:
        return f"{self.file}:{self.index}:{self.variant}"


def _walk(tree):
    """Nodes in a deterministic order with the enclosing function name and whether they are skipped."""
    out = []

    def visit(node, func, skipped):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            func = node.name
            skipped = skipped or func in SKIP_FUNCTIONS
        if isinstance(node, ast.keyword) and node.arg in SKIP_KEYWORDS:
            skipped = True
        if isinstance(node, ast.Expr) and isinstance(getattr(node, "value", None), ast.Constant):
            return  # docstrings
        if isinstance(node, ast.Subscript):
            visit(node.value, func, skipped)  # indices are layout, not physics
            return
        out.append((node, func, skipped))
        for child in ast.iter_child_nodes(node):
            visit(child, func, skipped)

    visit(tree, "<module>", False)
    return out


def _variants(node):
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAP:
        return "binop", [_SYMBOL[_BINOP_SWAP[type(node.op)]]]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return "unary", ["drop -"]
    if isinstance(node, ast.Constant) and type(node.value) is float and node.value != 0.0:
        return "const", ["*1.1", "*0.5"]
    if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _CMP_SWAP:
        return "compare", [_SYMBOL[_CMP_SWAP[type(node.ops[0])]]]
    return None, []


def enumerate_mutants(root: Path = ROOT) -> list[Mutant]:
    mutants = []
    for rel in TARGETS:
        src = (root / rel).read_text()
        tree = ast.parse(src)
        for idx, (node, func, skipped) in enumerate(_walk(tree)):
            kind, variants = _variants(node)
            if skipped or not variants:
                continue
            text = ast.get_source_segment(src, node) or ast.unparse(node)
            for var in variants:
                mutants.append(Mutant(rel, idx, kind, var, node.lineno, func, " ".join(text.split())[:80]))
    return mutants


def apply(src: str, m: Mutant) -> str:
    """The source of ``m.file`` with mutant ``m`` applied (regenerated with ast.unparse)."""
    tree = ast.parse(src)
    node = _walk(tree)[m.index][0]
    if m.kind == "binop":
        node.op = _BINOP_SWAP[type(node.op)]()
    elif m.kind == "compare":
        node.ops = [_CMP_SWAP[type(node.ops[0])]()]
    elif m.kind == "const":
        node.value = node.value * (1.1 if m.variant == "*1.1" else 0.5)
    elif m.kind == "unary":
        # replace the UnaryOp by its operand inside its parent
        for parent in ast.walk(tree):
            for field, value in ast.iter_fields(parent):
                if value is node:
                    setattr(parent, field, node.operand)
                elif isinstance(value, list):
                    for i, v in enumerate(value):
                        if v is node:
                            value[i] = node.operand
    return ast.unparse(ast.fix_missing_locations(tree))


def _scratch_copy() -> Path:
    d = Path(tempfile.mkdtemp(prefix="usv_mutants_"))
    for name in ("usv_gym", "tests", "controllers", "agents", "docs"):
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, d / name, ignore=shutil.ignore_patterns("__pycache__", "pretrained"))
    shutil.copy(ROOT / "pyproject.toml", d / "pyproject.toml")
    return d


def _preload() -> None:
    """Import the heavy third-party modules once in this process (with the JIT off), so that each
    forked test run starts in well under a second; usv_gym itself is imported only in the children."""
    os.environ["NUMBA_DISABLE_JIT"] = "1"
    os.environ["PYTHONDONTWRITEBYTECODE"] = "1"
    import gymnasium  # noqa: F401
    import numba  # noqa: F401
    import numpy  # noqa: F401
    import pytest  # noqa: F401
    import scipy.integrate
    import scipy.optimize
    import scipy.special  # noqa: F401

    try:
        import wavespectra.construct.frequency  # noqa: F401
    except ImportError:  # pragma: no cover - the JONSWAP comparison is then skipped
        pass


def run_tests(work: Path, timeout: float, tests=PHYSICS_TESTS) -> tuple[str, float, str]:
    """Run the physics tests of the scratch copy in a forked child; (status, seconds, first failure)."""
    log = work / "_mutant_log.txt"
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # child: fresh usv_gym from the scratch copy, JIT off
        try:
            os.chdir(work)
            sys.path.insert(0, str(work))
            fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            import pytest

            rc = pytest.main([*tests, "-x", "-q", "-p", "no:cacheprovider", "-o", "addopts=", "-m", "not slow"])
            sys.stdout.flush()
            os._exit(int(rc))
        except BaseException:
            os._exit(3)
    status = None
    while status is None:
        done, code = os.waitpid(pid, os.WNOHANG)
        if done:
            status = "survived" if os.waitstatus_to_exitcode(code) == 0 else "killed"
        elif time.perf_counter() - t0 > timeout:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            status = "timeout"
        else:
            time.sleep(0.05)
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.startswith(("FAILED", "ERROR"))]
    return status, time.perf_counter() - t0, (lines[0][:160] if lines else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--sample", type=int, default=0, help="test a uniform random sample of this many mutants (0 = all)")
    ap.add_argument("--seed", type=int, default=13, help="seed of the sample")
    ap.add_argument("--only", default="", help="comma-separated mutant keys (file:index:variant) to run")
    ap.add_argument("--timeout", type=float, default=600.0, help="per-mutant timeout [s]")
    ap.add_argument("--out", default="mutants.jsonl", help="results, one JSON line per mutant (appended)")
    ap.add_argument("--resume", action="store_true", help="skip mutants already recorded in --out")
    args = ap.parse_args(argv)
    if args.sample < 0 or args.timeout <= 0:
        print("error: --sample must be >= 0 and --timeout > 0", file=sys.stderr)
        return 2
    work = _scratch_copy()  # sources and tests are read from this snapshot only, so the tree may change meanwhile
    originals = {rel: (work / rel).read_text() for rel in TARGETS}
    mutants = enumerate_mutants(work)
    if args.list:
        shutil.rmtree(work, ignore_errors=True)
        for m in mutants:
            print(f"{m.key:45s} {m.kind:8s} {m.variant:7s} {m.function:24s} L{m.line}: {m.text}")
        print(f"{len(mutants)} mutants", file=sys.stderr)
        return 0
    if args.only:
        keys = set(args.only.split(","))
        chosen = [m for m in mutants if m.key in keys]
    elif args.sample:
        # random order, so that a run stopped early is still a uniform sample
        chosen = random.Random(args.seed).sample(mutants, min(args.sample, len(mutants)))
    else:
        chosen = mutants
    done = set()
    if args.resume and os.path.exists(args.out):
        with open(args.out) as f:
            done = {json.loads(line)["key"] for line in f if line.strip()}
    _preload()
    try:
        status, dt, _ = run_tests(work, args.timeout)
        if status != "survived":
            print(f"error: the physics tests do not pass on the unmutated code ({status})", file=sys.stderr)
            return 1
        print(f"baseline: physics tests pass in {dt:.0f} s; {len(chosen)} of {len(mutants)} mutants", flush=True)
        for n, m in enumerate(chosen, 1):
            if m.key in done:
                continue
            target = work / m.file
            original = originals[m.file]
            target.write_text(apply(original, m))
            try:
                status, dt, why = run_tests(work, args.timeout)
            finally:
                target.write_text(original)
            rec = {**m.__dict__, "key": m.key, "status": status, "seconds": round(dt, 1), "first_failure": why}
            with open(args.out, "a") as f:
                f.write(json.dumps(rec) + "\n")
                f.flush()
                os.fsync(f.fileno())
            print(f"[{n}/{len(chosen)}] {status:8s} {dt:6.1f}s {m.key} {m.variant} L{m.line} {m.text}", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    with open(args.out) as f:
        recs = [json.loads(line) for line in f if line.strip()]
    killed = sum(r["status"] in ("killed", "timeout") for r in recs)
    print(f"score: {killed}/{len(recs)} killed ({100.0 * killed / max(len(recs), 1):.1f} %)")
    for r in recs:
        if r["status"] == "survived":
            print(f"  survived: {r['key']} {r['variant']} ({r['function']}, L{r['line']}): {r['text']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
