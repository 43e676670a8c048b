"""The calm builds of the step kernel (issue 16, B8): the same step with the wave code pruned, so that the default
paper sine's first step does not compile it. They must give bit for bit what the full builds give on rows without
waves, and a Simulator must leave them for the full builds as soon as a row with waves is reset."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from usv_gym import core
from usv_gym.core import Simulator
from usv_gym.disturbances._kernel import DP_CUR_ON, DP_WAVE_ON, DP_WIND_ON
from usv_gym.scenarios import make_scenario


def _run(sc, n, steps, kernels=None, seed=0):
    """Rows reset from their own seeds, stepped with seeded random actions; the arrays afterwards."""
    sim = Simulator(sc, n)
    for i in range(n):
        sim.reset_row(i, np.random.default_rng(seed + i))
    if kernels is not None:  # force a build pair
        sim._kernel = core.KernelChooser(*kernels, n, defer=None)
    rng = np.random.default_rng(seed + 1000)
    for _ in range(steps):
        sim.step(rng.uniform(-1.0, 1.0, (n, 2)))
    return sim, [a.copy() for a in sim._arrays(np.zeros((n, 2)))]


@pytest.mark.parametrize("disturbance", ["paper", "current", "wind"])
def test_calm_builds_equal_the_full_builds_bitwise_without_waves(disturbance, monkeypatch):
    monkeypatch.setattr(core, "is_ready", lambda kernel: False)  # as in a fresh clone: nothing compiled or cached
    kw = {} if disturbance == "paper" else {"disturbance": disturbance}
    sc = make_scenario("random" if disturbance != "paper" else "paper-sine", **kw)
    sim, calm = _run(sc, 8, 150)
    assert not sim.waves and sim._kernel.kernels[0] is core.sim_step_calm  # the default: calm builds
    flag = {"paper": None, "current": DP_CUR_ON, "wind": DP_WIND_ON}[disturbance]
    assert flag is None or sim.dp[:, flag].all()  # the disturbance is really there
    _, full = _run(sc, 8, 150, kernels=(core.sim_step, core.sim_step_parallel))
    for a, b in zip(calm, full, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


def test_a_row_with_waves_switches_the_simulator_to_the_full_builds():
    sc = make_scenario("random", sea_state=4)
    sim, full = _run(sc, 4, 60)
    assert sim.dp[:, DP_WAVE_ON].all() and sim.waves and sim._kernel.kernels[0] is core.sim_step
    # the calm builds would have left the waves out: the switch is what keeps them in
    _, calm = _run(sc, 4, 60, kernels=(core.sim_step_calm, core.sim_step_calm_parallel))
    tau_env = 14  # the kernel's argument order (Simulator._arrays)
    assert not np.array_equal(full[tau_env], calm[tau_env])
    _, forced = _run(sc, 4, 60, kernels=(core.sim_step, core.sim_step_parallel))
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(full, forced, strict=True))


def test_the_switch_is_permanent_and_happens_at_the_first_wave_row(monkeypatch):
    monkeypatch.setattr(core, "is_ready", lambda kernel: False)
    sc = make_scenario("random", sea_state_range=(0, 5))
    probe = Simulator(sc, 1)
    waves = []
    for seed in range(60):
        probe.reset_row(0, np.random.default_rng(seed))
        waves.append(probe.dp[0, DP_WAVE_ON] != 0.0)
    order = sorted(range(60), key=lambda s: (waves[s], s))[:3] + list(range(60))  # calm draws first
    assert not waves[order[0]] and any(waves)
    sim = Simulator(sc, 1)
    assert sim.waves and sim._kernel.kernels[0] is core.sim_step  # this scenario can draw waves: full from the start
    sim.waves = False  # as for a scenario without waves, to test the switch itself
    sim._kernel = core.KernelChooser(core.sim_step_calm, core.sim_step_calm_parallel, 1, defer=None)
    for seed in order:
        before = sim.waves
        sim.reset_row(0, np.random.default_rng(seed))
        assert sim.waves == (before or waves[seed])
        assert sim._kernel.kernels[0] is (core.sim_step if sim.waves else core.sim_step_calm)
        sim.step(np.zeros((1, 2)))
    assert sim.waves


def test_a_ready_full_build_is_used_for_calm_scenarios_too(monkeypatch):
    # once the full builds are compiled or cached (a wave scenario ran before), a calm scenario needs no other compile
    _run(make_scenario("random", sea_state=4), 1, 1)
    assert core.is_ready(core.sim_step)
    sim = Simulator(make_scenario("paper-sine"), 4)
    assert sim.waves and sim._kernel.kernels[0] is core.sim_step
    monkeypatch.setattr(core, "is_ready", lambda kernel: False)
    assert Simulator(make_scenario("paper-sine"), 4)._kernel.kernels[0] is core.sim_step_calm


@pytest.mark.slow
def test_a_cold_paper_sine_step_compiles_no_wave_code(tmp_path):
    # numba prunes the wave branches of the calm builds before typing them: compiled from an empty cache, the first
    # paper-sine step must not compile the wave rows (with the full builds it does: the test's reason to exist)
    code = textwrap.dedent(
        """
        from numba.core import event
        names = set()
        class L(event.Listener):
            def on_start(self, e): names.add(e.data["dispatcher"].py_func.__name__)
            def on_end(self, e): pass
        event.register("numba:compile", L())
        import gymnasium as gym, usv_gym
        env = gym.make("USVPathTracking-v0")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        print(sorted(names))
        """
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert "_sim_step_calm" in out and "prepare_step_calm" in out
    assert "_start_waves" not in out and "_wave_forces_at" not in out, out
