"""B8, cold start: what a new user waits for in a fresh clone with no compiled numba cache.

The clone is ``git clone`` of the caller's repository checked out at its ``HEAD`` commit (uncommitted
edits are not in it; the result says whether the caller's tree was dirty), in a temporary directory
that is removed afterwards. The caller's checkout is only read (``git rev-parse``, ``git clone`` from
it). Every measurement is a fresh subprocess of the same Python (same venv) with ``cwd`` and
``PYTHONPATH`` set to the clone and ``NUMBA_CACHE_DIR`` (and ``PYTHONDONTWRITEBYTECODE``) removed from
its environment, so numba caches
in the clone's own ``__pycache__`` directories, as for a user of a fresh clone; a cache elsewhere (the
caller's tree) is never read. "Cold" means the clone has no ``__pycache__`` at all (a fresh clone, or
:meth:`Clone.reset_caches`). Times are wall times of the whole subprocess, interpreter start and
imports included, each with the subprocess's CPU time (user + system, ``*_cpu_s``): on a shared machine the
wall time includes waiting for a core, the CPU time is what the start itself costs.

Why not an empty ``NUMBA_CACHE_DIR``: numba then caches there, but the project's cache guard
(``usv_gym._cache``) stamps that location only once it exists, so the second process finds an
unstamped cache, deletes it and compiles everything again (measured: 31.5 s, 30.5 s, then 1.2 s for
three single-env starts in a row). The in-tree cache is what a user of a clone gets.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

# The first single-env step and the first vector-env step, as a user writes them.
SINGLE_SNIPPET = """
import gymnasium as gym, usv_gym
env = gym.make("USVPathTracking-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
"""
VECTOR_SNIPPET = """
import gymnasium as gym, usv_gym
venv = gym.make_vec("USVPathTracking-v0", num_envs={n})
venv.reset(seed=0)
venv.step(venv.action_space.sample())
print(type(venv).__name__)
"""


class ColdStartError(RuntimeError):
    """A cold-start subprocess failed; the message has its command and the last line of its output."""


@dataclass
class Clone:
    """A fresh clone of ``source`` at ``commit`` in a temporary directory (a context manager that removes it)."""

    source: Path
    commit: str = ""
    source_dirty: bool = False
    path: Path = field(init=False)
    last_cpu: float = field(init=False, default=float("nan"))
    _tmp: tempfile.TemporaryDirectory = field(init=False, repr=False)

    def __enter__(self) -> Clone:
        src = Path(self.source).resolve()
        git = ["git", "-C", str(src)]
        self.commit = self.commit or _run([*git, "rev-parse", "HEAD"]).strip()
        status = _run([*git, "status", "--porcelain", "--untracked-files=no"])
        self.source_dirty = bool(status.strip())
        self._tmp = tempfile.TemporaryDirectory(prefix="usv-gym-coldstart-")
        self.path = Path(self._tmp.name) / "repo"
        # --no-hardlinks: the clone shares no file with the caller's object store; --no-checkout then a
        # detached checkout of the caller's HEAD (a worktree's HEAD is not the source repository's HEAD).
        _run(["git", "clone", "--quiet", "--no-hardlinks", "--no-checkout", str(src), str(self.path)])
        _run(["git", "-C", str(self.path), "checkout", "--quiet", "--detach", self.commit])
        return self

    def __exit__(self, *exc) -> None:
        self._tmp.cleanup()

    def caches(self) -> list[Path]:
        """The clone's ``__pycache__`` directories (bytecode and numba's kernel cache)."""
        return sorted(p for p in self.path.rglob("__pycache__") if ".git" not in p.relative_to(self.path).parts)

    def reset_caches(self) -> None:
        """Make the clone cold again: remove every ``__pycache__`` in it (as a fresh clone has none)."""
        for p in self.caches():
            shutil.rmtree(p)

    def env(self) -> dict:
        # As a user's shell: no cache redirection, and bytecode written (this machine's sessions set
        # PYTHONDONTWRITEBYTECODE, which would add the source compile to every "warm" start).
        drop = ("PYTHONPATH", "NUMBA_CACHE_DIR", "PYTHONDONTWRITEBYTECODE")
        env = {k: v for k, v in os.environ.items() if k not in drop}
        env.update(PYTHONPATH=str(self.path), MPLBACKEND="Agg")
        return env

    def timed(self, args: list[str], timeout: float = 3600.0) -> tuple[float, str]:
        """Run ``args`` in the clone; returns (wall seconds, stdout). Its CPU seconds are left in ``last_cpu``."""
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(
                args, cwd=self.path, env=self.env(), capture_output=True, text=True, timeout=timeout, check=False
            )
        except subprocess.TimeoutExpired:
            raise ColdStartError(f"{' '.join(args[:3])}... timed out after {timeout:.0f} s") from None
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        self.last_cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        if proc.returncode != 0:
            tail = ((proc.stderr or "") + (proc.stdout or "")).strip().splitlines()[-1:] or ["?"]
            raise ColdStartError(f"{' '.join(args[:3])}... exited with {proc.returncode}: {tail[0]}")
        return wall, proc.stdout

    def python(self, code: str) -> float:
        return self.timed([sys.executable, "-c", code])[0]


def _run(args: list[str]) -> str:
    proc = subprocess.run(args, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ColdStartError(f"{' '.join(args)} failed: {proc.stderr.strip()}")
    return proc.stdout


def measure(source: Path, n: int = 256, evaluate: bool = True) -> dict:
    """The B8 times [s] in one fresh clone: first single-env step (cold), first vector step right after it
    (the cache it left), a warm single-env start, then from cold again the first vector step and the first
    ``evaluate.py`` (and that run warm)."""
    with Clone(source) as c:
        out: dict = {"commit": c.commit, "source_dirty": c.source_dirty, "num_envs": n}

        def put(key: str, wall: float) -> None:
            out[key], out[key[: -len("_s")] + "_cpu_s"] = wall, c.last_cpu

        put("single_cold_s", c.python(SINGLE_SNIPPET))
        put("vector_after_single_s", c.python(VECTOR_SNIPPET.format(n=n)))
        put("single_warm_s", c.python(SINGLE_SNIPPET))  # what is left once compiled: imports, cache loads
        c.reset_caches()
        put("vector_cold_s", c.python(VECTOR_SNIPPET.format(n=n)))
        if evaluate:
            if not (c.path / "evaluate.py").exists():
                out["evaluate_note"] = "evaluate.py does not exist at this commit"
            else:
                c.reset_caches()
                for key in ("evaluate_cold_s", "evaluate_warm_s"):
                    with tempfile.TemporaryDirectory() as res:
                        put(key, c.timed([sys.executable, "evaluate.py", "--out", res])[0])
        return out


_PYTEST_TAIL = re.compile(r"(\d+) passed")


def measure_tests(source: Path, pytest_args: tuple[str, ...] = ("-q", "-p", "no:cacheprovider")) -> dict:
    """The default test run in a fresh clone, cold (empty numba cache) then warm (the cache it left):
    the compile share is (cold − warm) / cold."""
    with Clone(source) as c:
        args = [sys.executable, "-m", "pytest", *pytest_args]
        cold, out_cold = c.timed(args)
        warm, out_warm = c.timed(args)
        passed = [_PYTEST_TAIL.search(o) for o in (out_cold, out_warm)]
        return {
            "commit": c.commit,
            "source_dirty": c.source_dirty,
            "cold_s": cold,
            "warm_s": warm,
            "compile_share": (cold - warm) / cold if cold > 0 else None,
            "passed": [int(m.group(1)) if m else None for m in passed],
            "command": "python -m pytest " + " ".join(pytest_args),
        }


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.coldstart [--tests]``: print the B8 measurements as JSON."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m benchmarks.coldstart", description=__doc__.split("\n")[0])
    p.add_argument("--tests", action="store_true", help="also the default test run, cold and warm (minutes)")
    p.add_argument("--no-evaluate", action="store_true", help="skip the evaluate.py runs")
    args = p.parse_args(argv)
    root = Path(__file__).resolve().parents[1]
    out = {"B8": measure(root, evaluate=not args.no_evaluate)}
    if args.tests:
        out["B8T"] = measure_tests(root)
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):
        sys.exit(main())
