"""The build chooser compiles only the builds a batch needs, and which build runs never changes a result."""

import time

import numpy as np
import pytest
from numba import njit

from usv_gym import core
from usv_gym._numba import called_row, inline_row, renamed
from usv_gym.core import KernelChooser, Simulator, is_ready
from usv_gym.disturbances._kernel import ENV_SCRATCH, NDP, _series3, _sines3_called
from usv_gym.scenarios import make_scenario
from usv_gym.vessels import DJP_MONOHULL


class Fake:
    """A stand-in build: counts its calls, sleeps ``first`` s on the first one (a compile) and ``each`` s after."""

    def __init__(self, first=0.0, each=0.0):
        self.calls, self.first, self.each = 0, first, each

    def __call__(self, *args):
        time.sleep(self.first if self.calls == 0 else self.each)
        self.calls += 1


def test_threaded_build_deferred_until_serial_time_is_spent():
    serial, parallel = Fake(first=0.05, each=0.002), Fake()
    ch = KernelChooser(serial, parallel, rows=256, defer=0.02)
    for _ in range(5):  # 5 × 2 ms after the untimed first call (the "compile"): still under 20 ms
        ch()
    assert (serial.calls, parallel.calls) == (5, 0)
    for _ in range(20):
        ch()
    assert parallel.calls > 0  # the budget was spent: the threaded build is compiled and tried
    assert serial.calls < 25


def test_without_deferral_the_threaded_build_runs_first():
    serial, parallel = Fake(), Fake()
    ch = KernelChooser(serial, parallel, rows=256)
    ch()
    assert (serial.calls, parallel.calls) == (0, 1)


def test_small_batches_never_touch_the_threaded_build():
    serial, parallel = Fake(), Fake()
    ch = KernelChooser(serial, parallel, rows=core.PARALLEL_MIN_ROWS - 1, defer=0.0)
    for _ in range(300):
        ch()
    assert (serial.calls, parallel.calls) == (300, 0)


def test_first_call_is_not_a_timing():
    # A first call that "compiles" for 0.2 s must not make the build look slow: the faster build wins.
    serial, parallel = Fake(first=0.2, each=0.0), Fake(first=0.2, each=0.003)
    ch = KernelChooser(serial, parallel, rows=256)
    for _ in range(200):
        ch()
    assert ch.current == 0 and ch.cost[0] < 0.05


def test_prepare_compiles_both_and_ends_the_deferral():
    serial, parallel = Fake(), Fake()
    ch = KernelChooser(serial, parallel, rows=256, defer=100.0)
    ch.prepare()
    assert (serial.calls, parallel.calls) == (1, 1) and ch.pending is None


def test_is_ready_sees_compiled_dispatchers():
    @njit(cache=False)
    def f(x):
        return x + 1.0

    assert not is_ready(f)
    f(1.0)
    assert is_ready(f)
    assert not is_ready(lambda: None)


def test_simulator_defers_the_threaded_build(monkeypatch):
    """A 256-vessel simulator whose threaded build is not cached steps with the serial build only."""

    def never(*args):
        raise AssertionError("threaded build called during the deferral")

    monkeypatch.setattr(core, "sim_step_parallel", never)
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", 1e9)
    sim = Simulator(make_scenario("paper-sine"), 256)
    rng = np.random.default_rng(0)
    for i in range(sim.n):
        sim.reset_row(i, rng)
    for _ in range(3):
        sim.step(np.zeros((256, 2)))
    assert sim.k.min() == 3


@pytest.mark.parametrize("scenario", ["paper-sine", "random"])
def test_prepare_kernels_leaves_the_state_alone_and_builds_agree(scenario, monkeypatch):
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", None)
    sims = []
    for build in (0, 1):
        sim = Simulator(make_scenario(scenario), 70)
        rng = np.random.default_rng(5)
        for i in range(sim.n):
            sim.reset_row(i, rng)
        before = sim.state.copy()
        sim.prepare_kernels()
        np.testing.assert_array_equal(sim.state, before)
        sim._kernel.fixed, sim._kernel.current = build == 0, build  # force one build
        sim._kernel.countdown = 10**9  # no probing of the other build
        a = np.random.default_rng(1).uniform(-1, 1, (70, 2))
        for _ in range(20):
            sim.step(a)
        sims.append(sim)
    for name in ("state", "obs", "reward", "tau_env", "xte"):
        np.testing.assert_array_equal(getattr(sims[0], name), getattr(sims[1], name))


# ------------------------------------------------------------------ one signature of the called rows for both builds
@called_row
def _probe_leaf(code, i):
    code[i] += 1


@inline_row
def _probe_sim_row(
    state, meas, tau, action, k, s_ct, vp, dp, pp, cf, noise, scratch, obs, ref, tau_env, terms, reward, epos, xte,
    code, i,
):  # fmt: skip
    _probe_leaf(code, i)


@inline_row
def _probe_ctrl_row(law, meas, ref, dt, p, cs, ob, out, sig, i):
    _probe_leaf(cs[:, 0], i)


@inline_row
def _probe_no_applied(law, ob, tau, i):
    pass


@inline_row
def _probe_no_preview(law, pp, k, dt, p, cs, i):
    pass


def _index_types(dispatcher) -> set:
    return {str(sig[-1]) for sig in dispatcher.signatures}


@pytest.mark.skipif(not hasattr(_probe_leaf, "signatures"), reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
def test_threaded_templates_call_rows_with_the_serial_builds_index_type():
    """prange's index is unsigned in a threaded build: without the cast to int64 each called row (prepare_step,
    path_eval, the controllers' rows...) would be compiled a second time for a uint64 index."""
    from usv_gym import closed_loop

    n = 5
    code = np.zeros(n, dtype=np.int8)
    rows = np.zeros((n, 6))
    args = (rows, *(rows,) * 18, code)  # sim_step's 20 arrays: only state's length and code are read here
    for build in (njit, njit(parallel=True)):
        k = build(renamed(core._sim_step, "_probe", sim_row=_probe_sim_row))
        k(*args)
    np.testing.assert_array_equal(code, 2)
    assert _index_types(_probe_leaf) == {"int64"}

    bind = {"_sim_row": _probe_sim_row, "_ctrl_row": _probe_ctrl_row, "_applied_row": _probe_no_applied}
    bind["_preview_row"] = _probe_no_preview
    cs = np.zeros((n, 2))
    none2, none3 = np.zeros((0, n)), np.zeros((0, n, 2))
    fused_args = (
        0, 3, 0.1, False, np.zeros((1, 2)), np.ones(4), 1.0, np.zeros((n, 0, 6)), rows, cs, rows, rows, rows,
        *(rows,) * 17, np.zeros(n), np.zeros(n), code, np.zeros((n, 6)), code.copy(), np.zeros(n, dtype=np.int64),
        none2, none2, none3, np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 3)), np.zeros((0, 6)),
    )  # fmt: skip
    for build in (njit, njit(parallel=True)):
        build(renamed(closed_loop._fused, "_probe", **bind))(*fused_args)
    np.testing.assert_array_equal(cs[:, 0], 2 * 3)  # 3 substeps per call, two calls
    assert _index_types(_probe_leaf) == {"int64"}


def _series_probe(dp, scratch, i, t, h):
    _series3(dp, scratch, i, t, h, h > 0.0)  # carry: a run-time bool, as prepare_step passes it


@pytest.mark.skipif(not hasattr(_probe_leaf, "signatures"), reason="numba is disabled (NUMBA_DISABLE_JIT=1)")
def test_the_called_series_sums_compile_once_for_all_their_call_sites():
    """A called function is compiled once per distinct literal argument: the current's two sums and the wind's
    pass their ints as run-time values, so one build serves the three call sites. Counted as the builds this
    probe adds (other tests in the same process may have compiled the function for their own argument types
    already), and no build may take a literal."""
    from numba.core import types

    before = set(_sines3_called.signatures)
    njit(renamed(_series_probe, "_fresh"))(np.zeros((1, NDP)), np.zeros((1, ENV_SCRATCH)), 0, 0.0, 0.05)
    added = set(_sines3_called.signatures) - before
    assert len(added) <= 1 and len(_sines3_called.signatures) >= 1
    assert not [a for sig in _sines3_called.signatures for a in sig if isinstance(a, types.Literal)]


def _aismc_loop(n: int = 6):
    from gymnasium.utils import seeding

    import controllers
    from usv_gym.closed_loop import ClosedLoop

    sim = Simulator(make_scenario("random", sea_state=4, horizon=12.0), n)
    rngs = [seeding.np_random(700 + i)[0] for i in range(n)]
    for i, rng in enumerate(rngs):
        sim.reset_row(i, rng)
    c = controllers.make("aismc-ndo", sim.vessel)
    c.reset(n)
    return sim, c, ClosedLoop(sim, c, rngs=rngs)


def test_closed_loop_defers_its_threaded_fused_build(monkeypatch):
    """A fused loop of enough rows whose threaded build is not cached runs the serial build only (evaluate.py's
    studies never run long enough to pay for compiling it)."""
    monkeypatch.setattr(core, "is_ready", lambda kernel: False)
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", 1e9)
    sim, _, loop = _aismc_loop()
    assert loop.fused and not loop._kernel.fixed
    for _ in range(3):
        loop.steps(5)
    assert loop._kernel.called == [True, False]
    assert sim.k.min() == 15


def test_the_fused_loops_threaded_build_equals_its_serial_build(monkeypatch):
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", None)
    runs = []
    for build in (0, 1):
        sim, c, loop = _aismc_loop()
        loop._kernel.fixed, loop._kernel.current = build == 0, build  # force one build
        loop._kernel.countdown = 10**9  # no probing of the other build
        for _ in range(4):
            loop.steps(10)
        assert loop._kernel.called[1] == (build == 1)  # the threaded build ran (or did not)
        runs.append((sim, c, loop))
    (sa, ca, la), (sb, cb, lb) = runs
    for name in ("state", "meas", "tau", "ref", "tau_env", "epos", "xte", "code", "obs", "scratch"):
        np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name), err_msg=name)
    for name in ("cs", "obs", "out", "sig"):
        np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name), err_msg=name)
    np.testing.assert_array_equal(la.acc, lb.acc)
    assert np.ptp(sa.state[:, 0]) > 0


def test_the_reset_search_is_the_plain_search_from_the_best_grid_point_without_its_dispatcher():
    """nearest_global refines with nearest's own Newton iteration written out (a reset then compiles one
    dispatcher fewer) and gives exactly what nearest gives from the grid's best point."""
    from usv_gym._numba import python_body
    from usv_gym.paths import make_path
    from usv_gym.paths._kernel import nearest, nearest_global, path_eval

    assert "nearest" not in python_body(nearest_global).__code__.co_names
    pp = make_path("random", DJP_MONOHULL).sample(np.random.default_rng(3), DJP_MONOHULL)[None, :]
    for x, y in ((3.0, -20.0), (150.0, 40.0), (-30.0, 5.0)):
        s, d = nearest_global(pp, 0, x, y, 0.0, 300.0, 400)
        grid = [(path_eval(pp, 0, 300.0 * j / 400)[:2], 300.0 * j / 400) for j in range(401)]
        best = min(grid, key=lambda g: (g[0][0] - x) ** 2 + (g[0][1] - y) ** 2)[1]
        assert (s, d) == nearest(pp, 0, x, y, best, 20)


def test_the_step_prefetch_changes_nothing_and_stays_inside_its_batch():
    # prefetch (usv_gym._numba) is a hint: a compiled loop that prefetches every line of an array, and rows beyond
    # it, leaves the array as it was; the step kernel requests only rows inside the batch (i + PREFETCH_AHEAD < n)
    from usv_gym._numba import prefetch

    @njit
    def touch(a, rows):
        for i in range(rows):
            for c in range(0, a.shape[1] + 16, 8):
                prefetch(a, i, c)
        return a[0, 0]

    a = np.arange(12.0).reshape(3, 4)
    assert touch(a, 6) == 0.0 and np.array_equal(a, np.arange(12.0).reshape(3, 4))
    # and a batch stepped with it equals its rows stepped one by one (no prefetch: i + PREFETCH_AHEAD ≥ 1 = n)
    sims = [Simulator(make_scenario("paper-sine"), n) for n in (5, 1)]
    for i in range(5):
        sims[0].reset_row(i, np.random.default_rng(i))
    actions = np.random.default_rng(9).uniform(-1.0, 1.0, (5, 2))
    rows = []
    for i in range(5):
        sims[1].reset_row(0, np.random.default_rng(i))
        for _ in range(30):
            sims[1].step(actions[i : i + 1])
        rows.append((sims[1].state[0].copy(), sims[1].obs[0].copy(), sims[1].xte[0]))
    for _ in range(30):
        sims[0].step(actions)
    for i in range(5):
        assert np.array_equal(sims[0].state[i], rows[i][0]) and np.array_equal(sims[0].obs[i], rows[i][1])
        assert sims[0].xte[i] == rows[i][2]
    assert core.PREFETCH_AHEAD >= 1


def test_the_build_in_use_is_left_soon_after_it_becomes_slower():
    # The chooser times the build in use on one call in TIMED_EVERY only: when that build becomes slow (another
    # process takes the second core, say), it still switches within a few timed calls, not at the next probe.
    serial, parallel = Fake(each=0.0), Fake(each=0.0005)
    ch = KernelChooser(serial, parallel, rows=256)
    for _ in range(100):  # past the first probe: the serial build wins
        ch()
    assert ch.current == 0 and ch.interval == 64 and ch.countdown > 2 * core.TIMED_EVERY + 2
    serial.each = 0.004  # now 8× slower than the threaded build
    before = parallel.calls
    for _ in range(2 * core.TIMED_EVERY + 1):  # well before the next probe
        ch()
    assert ch.current == 1 and parallel.calls > before
