"""The build chooser compiles only the builds a batch needs, and which build runs never changes a result."""

import time

import numpy as np
import pytest
from numba import njit

from usv_gym import core
from usv_gym.core import KernelChooser, Simulator, is_ready
from usv_gym.scenarios import make_scenario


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
