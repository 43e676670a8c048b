"""The envs' compile-ahead helper (usv_gym.core.Simulator.compile_ahead): a cold first step's called rows are
compiled by a forked helper into numba's cache, the step kernel's own compile loads them (compiling none of them
again), the results are those of any other build, and a helper that cannot start or fails changes nothing."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import usv_gym  # noqa: F401  (registers the envs)
from usv_gym import core
from usv_gym.core import Simulator, compile_rows_ahead
from usv_gym.scenarios import make_scenario

ROOT = Path(__file__).resolve().parents[1]
NO_JIT = os.environ.get("NUMBA_DISABLE_JIT") == "1"

_FIRST_STEP = """
import json, sys
sys.path.insert(0, {root!r})
import numpy as np
import gymnasium as gym, usv_gym
from usv_gym import core
core.COMPILE_AHEAD = {ahead}
kw = {kwargs!r}
vec = "num_envs" in kw
env = gym.make_vec("USVPathTracking-v0", **kw) if vec else gym.make("USVPathTracking-v0", **kw)
sim = env.unwrapped.sim
helpers = [h for _, h in core._HELPERS]
for h in helpers:  # the test waits for it: every row is then in the cache
    h.join()
rows = sim.ahead_rows()
from usv_gym import _post
post_rows = _post.ahead_rows() if vec else []
kernel = sim._kernel.kernels[0]
env.reset(seed=3)
for k in range(40):
    a = np.tile([np.sin(0.1 * k), np.cos(0.07 * k)], (sim.n, 1))
    env.step(a if vec else a[0])
print(json.dumps({{
    "helpers": [h.exitcode for h in helpers],
    "rows": [[d.__name__, sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values()),
              [str(s) for s in d.signatures], str(tuple(sig))] for d, sig in rows],
    "post_rows": [[d.__name__, sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values()),
                   [str(s) for s in d.signatures], str(tuple(sig))] for d, sig in post_rows],
    "kernel": [kernel.__name__, sum(kernel.stats.cache_misses.values())],
    "state": sim.state.tobytes().hex(), "obs": sim.obs.tobytes().hex(),
}}))
"""


def _first_step(tmp_path, ahead: bool, **kwargs) -> dict:
    """A cold first reset and 40 steps in a subprocess with a private, empty numba cache (everything compiles there)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / f"numba-cache-{ahead}"))
    code = _FIRST_STEP.format(root=str(ROOT), ahead=ahead, kwargs=kwargs)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def _same_in_this_process(out: dict, n: int, **kwargs) -> None:
    """The subprocess's state and observation equal this process's (the project's cache: builds compiled elsewhere)."""
    env = (
        gym.make_vec("USVPathTracking-v0", num_envs=n, **kwargs) if n > 1 else gym.make("USVPathTracking-v0", **kwargs)
    )
    sim = env.unwrapped.sim
    env.reset(seed=3)
    for k in range(40):
        a = np.tile([np.sin(0.1 * k), np.cos(0.07 * k)], (n, 1))
        env.step(a[0] if n == 1 else a)
    assert sim.state.tobytes().hex() == out["state"]
    assert sim.obs.tobytes().hex() == out["obs"]


def _check_loaded(out: dict) -> None:
    assert out["helpers"] == [0], out["helpers"]  # one helper, which compiled its whole list
    assert out["kernel"][1] >= 1, out["kernel"]  # the step kernel itself compiled in the process
    for name, hits, misses, sigs, sig in out["rows"]:
        # loaded from the helper's cache entry (a hit for exactly its signature), never compiled here, and the only
        # build the kernel links (a row typed otherwise by the kernel would be a second, compiled signature)
        assert hits >= 1 and misses == 0 and sigs == [sig], (name, hits, misses, sigs, sig)


@pytest.mark.skipif(NO_JIT, reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2 or not sys.platform.startswith("linux"), reason="needs 2 cores")
def test_the_first_step_loads_the_rows_the_helper_compiled(tmp_path):
    """Default env (paper sine, calm build), empty cache: the helper compiles every row of ``ahead_rows``, the first
    reset and step compile the step kernel but load each of those rows, and the results equal this process's."""
    out = _first_step(tmp_path, True)
    _check_loaded(out)
    assert [r[0] for r in out["rows"]][:2] == ["observe", "prepare_step_calm"]
    _same_in_this_process(out, 1)


@pytest.mark.slow
@pytest.mark.skipif(NO_JIT, reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
def test_without_the_helper_the_first_step_compiles_the_rows_itself(tmp_path):
    """The control: COMPILE_AHEAD off, no helper, every row compiled in the process (what the fast test rules out),
    and the same numbers."""
    out = _first_step(tmp_path, False)
    assert out["helpers"] == []
    assert all(misses >= 1 and hits == 0 for _, hits, misses, _, _ in out["rows"]), out["rows"]
    _same_in_this_process(out, 1)


@pytest.mark.slow
@pytest.mark.skipif(NO_JIT, reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2 or not sys.platform.startswith("linux"), reason="needs 2 cores")
def test_the_wave_build_and_the_vector_env_load_the_rows_the_helper_compiled(tmp_path):
    """The full build (the ``random`` scenario draws waves: its rows include the wave forces) in the native vector
    env: the same, for that build's list."""
    out = _first_step(tmp_path, True, num_envs=4, scenario="random")
    _check_loaded(out)
    _check_post_loaded(out)
    assert "_wave_forces_at" in [r[0] for r in out["rows"]]
    _same_in_this_process(out, 4, scenario="random")


def _check_post_loaded(out: dict) -> None:
    """The vector env's post-step kernels: none compiled in the process; the two the env calls from Python (the
    float32 action check and ``post``) loaded from the helper's cache entry for exactly their signature (``post``'s
    called passes are linked into its cache entry, so they are not looked up at all)."""
    names = [r[0] for r in out["post_rows"]]
    assert names == ["_fill_copies", "_clear_nonfinite", "_flags", "_post", "_check_actions", "_check_actions"], names
    listed = {}
    for name, _, _, _, sig in out["post_rows"]:
        listed.setdefault(name, []).append(sig)
    for name, hits, misses, sigs, _ in out["post_rows"]:
        assert misses == 0, (name, misses)
        if name in ("_post", "_check_actions"):  # every build the env used is one the helper compiled
            assert hits >= 1 and sigs and set(sigs) <= set(listed[name]), (name, hits, sigs, listed[name])


def test_the_vector_env_hands_its_post_step_kernels_to_the_helper(monkeypatch):
    """Also when the step kernel is ready (the first vector step after a single env's: before, no helper started
    and the first step compiled ``post`` itself, ≈ 2.5 s), the helper gets the post-step kernels, after the step's
    rows when those are needed too; and their signatures are those the env's step calls them with."""
    from usv_gym import _post

    lists = []
    monkeypatch.setattr(core, "compile_rows_ahead", lambda rows: lists.append(rows))
    monkeypatch.setattr(core, "_HELPERS", [])
    ready = core.is_ready
    post_kernels = {d for d, _ in _post.ahead_rows()}
    monkeypatch.setattr(core, "is_ready", lambda k: k not in post_kernels and ready(k))
    core.Simulator(make_scenario("paper-sine"), 4).prepare_kernels()  # the serial step kernel is ready now
    venv = gym.make_vec("USVPathTracking-v0", num_envs=4, scenario="paper-sine")
    assert len(lists) == 1 and [d for d, _ in lists[0]] == [d for d, _ in _post.ahead_rows()]
    monkeypatch.setattr(core, "is_ready", lambda k: False)  # a cold cache: the step's rows, then the post kernels
    cold = gym.make_vec("USVPathTracking-v0", num_envs=4, scenario="paper-sine")
    sim_rows = cold.unwrapped.sim.ahead_rows()
    assert [d for d, _ in lists[1]] == [d for d, _ in sim_rows] + [d for d, _ in _post.ahead_rows()]
    monkeypatch.undo()
    if NO_JIT:
        return
    venv.reset(seed=0)
    venv.step(np.zeros((4, 2), dtype=np.float32))
    venv.step(np.zeros((4, 2)))
    for d, sig in _post.ahead_rows():
        if d in (_post.post, _post.check_actions):
            assert tuple(sig) in [tuple(s) for s in d.signatures], d


def _probe_ok(x, i):
    x[i] += 2.0


def _probe_bad(x, i):
    return x.no_such_attribute + i  # fails typing for any argument


def _probes(suffix):
    from usv_gym._numba import called_row, renamed

    good = called_row(renamed(_probe_ok, "_ahead" + suffix))
    bad = called_row(renamed(_probe_bad, "_ahead" + suffix))
    for d in (good, bad):
        d._cache.flush()  # numba's cache of it emptied (an earlier run of this test filled it)
    return good, bad


@pytest.mark.skipif(NO_JIT, reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2 or not sys.platform.startswith("linux"), reason="needs 2 cores")
def test_a_failing_helper_exits_and_the_caller_compiles_what_is_missing():
    from numba import typeof

    good, bad = _probes("_fail")
    x = np.zeros(3)
    helper = compile_rows_ahead([(bad, (typeof(x), typeof(1))), (good, (typeof(x), typeof(1)))])
    assert helper is not None and helper.daemon
    helper.join()
    assert helper.exitcode == 1  # the bad row stopped it before the good one
    assert not core.is_ready(good) and not good.overloads
    good(x, 1)  # compiled here instead
    assert x[1] == 2.0 and good.stats.cache_misses


@pytest.mark.skipif(NO_JIT, reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
def test_no_helper_where_it_cannot_run(monkeypatch):
    from numba import typeof

    good, _ = _probes("_none")
    rows = [(good, (typeof(np.zeros(3)), typeof(1)))]
    # a daemonic process (a Dask or SubprocVecEnv worker) may not start children
    monkeypatch.setattr(multiprocessing, "current_process", lambda: type("P", (), {"daemon": True})())
    assert compile_rows_ahead(rows) is None
    monkeypatch.undo()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})  # one usable core
    assert compile_rows_ahead(rows) is None
    monkeypatch.undo()
    monkeypatch.setattr(sys, "platform", "darwin")  # no fork without its caveats
    assert compile_rows_ahead(rows) is None
    monkeypatch.undo()
    good(np.zeros(3), 0)
    assert compile_rows_ahead(rows) is None  # nothing left to compile
    assert good.stats.cache_misses  # and nothing was forked for it: compiled here


def test_an_env_is_made_when_the_helper_cannot_be(monkeypatch):
    """``compile_ahead`` is only a head start: a cached kernel starts no helper, and a failing row list or an
    unavailable fork leaves the env as it would be."""
    sim = Simulator(make_scenario("paper-sine"), 1)
    if not NO_JIT:
        sim.step(np.zeros((1, 2)))  # compiled (or loaded) here
        assert sim.compile_ahead() is None  # the step kernel is ready: nothing to do
    monkeypatch.setattr(core, "is_ready", lambda k: False)

    def broken():
        raise RuntimeError("no rows")

    monkeypatch.setattr(sim, "ahead_rows", broken)
    assert sim.compile_ahead() is None
    monkeypatch.setattr(core, "compile_rows_ahead", lambda rows: None)
    monkeypatch.setattr(core, "COMPILE_AHEAD", True)
    env = gym.make("USVPathTracking-v0")
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(env.step(np.zeros(2))[0]))
    monkeypatch.setattr(core, "COMPILE_AHEAD", False)
    assert Simulator(make_scenario("paper-sine"), 1).compile_ahead() is None


@pytest.mark.parametrize("name", ["paper-line", "paper-sine", "random"])
def test_the_reports_initial_error_is_the_envs_seed_0_reset(name):
    """``evaluation.report._initial`` resets a simulator instead of an env (no helper for a step never taken): the
    same numbers as ``gymnasium.make(...).reset(seed=0)``'s info."""
    import math

    from usv_gym.evaluation.report import _initial

    sc = make_scenario(name)
    _, info = gym.make("USVPathTracking-v0", scenario=sc).reset(seed=0)
    ref = info["reference"]
    assert _initial(sc) == (info["position_error"], math.hypot(ref[2], ref[3]))


def test_a_helper_inherited_through_fork_neither_blocks_nor_breaks_a_new_one(monkeypatch):
    """A process forked while its parent's helper ran (a Pool worker, say) inherits the helper's record: it is not
    that process's child (multiprocessing raises on ``is_alive``), so it is dropped, and this process may start
    its own; a live helper of this process blocks a second one."""

    class Inherited:
        def is_alive(self):
            raise AssertionError("can only test a child process")

    class Running:
        def is_alive(self):
            return True

    sim = Simulator(make_scenario("paper-sine"), 1)
    started = object()
    monkeypatch.setattr(core, "is_ready", lambda k: False)
    monkeypatch.setattr(core, "compile_rows_ahead", lambda rows: started)
    monkeypatch.setattr(core, "_HELPERS", [(os.getpid() + 1, Inherited())])
    assert sim.compile_ahead() is started
    assert core._HELPERS == [(os.getpid(), started)]
    monkeypatch.setattr(core, "_HELPERS", [(os.getpid(), Running())])
    assert sim.compile_ahead() is None
