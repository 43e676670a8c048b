"""The one closed loop (usv_gym.closed_loop): its fused and Python forms agree bit for bit, and every user of it
(rollout, the evaluation runner, the gain-tuning core, RL-SMC) gets what the step-by-step loop gives."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import controllers
import usv_gym
from agents.gain_tuning import GainTuningCore
from usv_gym.closed_loop import ACC_CHAT, ACC_PREC, ClosedLoop, DecisionController, compiled_law
from usv_gym.core import Simulator, SimulatorLike
from usv_gym.evaluation.runner import EpisodeFault, run_scenario
from usv_gym.scenarios import make_scenario

NOISE = (0.5, 0.5, 0.01, 0.05, 0.05, 0.005)
# random path, sea state 4 (waves, wind, current), sensor noise, short episodes
SC = dict(sea_state=4, sensor_noise=NOISE, horizon=12.0)
PLANT = ("state", "meas", "tau", "ref", "tau_env", "epos", "xte", "code", "k", "s_ct", "noise", "obs")


def _sim(n: int, seed0: int = 500, **kw):
    sim = Simulator(make_scenario("random", **{**SC, **kw}), n)
    rngs = [seeding.np_random(seed0 + i)[0] for i in range(n)]
    for i, rng in enumerate(rngs):
        sim.reset_row(i, rng)
    return sim, rngs


def _pair(name: str, n: int = 3, rows=None, **kw):
    """Two identical set-ups of controller ``name`` on a simulator: fused and Python form."""
    out = []
    for fused in (True, False):
        sim, rngs = _sim(n, **kw)
        sl = rows or slice(0, n)
        c = controllers.make(name, sim.vessel)
        c.reset(sl.stop - sl.start)
        out.append((sim, c, ClosedLoop(sim, c, sl, rngs[sl], fused=fused)))
    return out


def _assert_same(a, b):
    (sa, ca, la), (sb, cb, lb) = a, b
    for name in PLANT:
        np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name), err_msg=name)
    for name in ("p", "cs", "obs", "out", "sig"):
        np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name), err_msg=name)
    np.testing.assert_array_equal(la.code_out, lb.code_out)
    np.testing.assert_array_equal(la.end_out, lb.end_out)
    acc_a, acc_b = np.delete(la.acc, ACC_PREC, axis=1), np.delete(lb.acc, ACC_PREC, axis=1)
    np.testing.assert_array_equal(acc_a, acc_b)
    # log1p: the kernel's libm call against numpy's, equal to rounding
    np.testing.assert_allclose(la.acc[:, ACC_PREC], lb.acc[:, ACC_PREC], rtol=1e-13)


@pytest.mark.parametrize("name", ["pid", "smc", "smc-sign", "aismc-ndo", "paper-literal"])
def test_fused_loop_equals_the_python_loop_for_each_compiled_controller(name):
    assert set(controllers.names()) >= {"pid", "smc", "smc-sign", "aismc-ndo", "paper-literal"}
    fused, python = _pair(name)
    assert fused[2].fused and not python[2].fused
    recs = [lp.record(60) for _, _, lp in (fused, python)]
    for k0, m in ((0, 7), (7, 20), (27, 33)):  # calls of different lengths, one record
        for (_, _, lp), rec in zip((fused, python), recs):
            lp.steps(m, record=rec, at=k0)
        _assert_same(fused, python)
    for key in ("epos", "xte", "tau", "state", "ref", "tau_env", "sig"):
        np.testing.assert_array_equal(getattr(recs[0], key), getattr(recs[1], key), err_msg=key)
    # the records are the plant's own values: the last step's are the arrays the plant holds now
    sim = fused[0]
    np.testing.assert_array_equal(recs[0].epos[-1], sim.epos)
    np.testing.assert_array_equal(recs[0].tau[-1], sim.tau)
    np.testing.assert_array_equal(recs[0].state[-1], sim.state[0])
    np.testing.assert_array_equal(recs[0].sig[-1], fused[1].sig[0])
    assert np.ptp(recs[0].epos, axis=0).min() > 0  # the vessels really moved


@pytest.mark.parametrize("fused", [True, False])
def test_a_record_writes_into_the_callers_arrays_what_it_would_keep(fused):
    """``out``: the run's own result arrays are the record's (evaluation.runner, one controller), written in place,
    with the same values as a record of its own, and without a new compile of the fused kernel (same typing)."""
    runs = []
    for into in (False, True):
        sim, rngs = _sim(3)
        c = controllers.make("aismc-ndo", sim.vessel)
        c.reset(3)
        lp = ClosedLoop(sim, c, rngs=rngs, fused=fused)
        full = {"epos": np.full((41, 3), np.nan), "xte": np.full((41, 3), np.nan), "tau": np.full((40, 3, 2), np.nan)}
        out = {"epos": full["epos"][1:], "xte": full["xte"][1:], "tau": full["tau"]} if into else None
        rec = lp.record(40, out=out)
        before = len(lp._kernel.kernels[0].signatures) if fused else 0
        lp.run(15, rec, at=0)
        lp.run(25, rec, at=15)
        if fused:
            assert len(lp._kernel.kernels[0].signatures) == before  # the views are typed as its own arrays
        runs.append((rec, full))
    (own, _), (into, full) = runs
    for key in ("epos", "xte", "tau"):
        assert np.shares_memory(getattr(into, key), full[key])
        np.testing.assert_array_equal(getattr(into, key), getattr(own, key), err_msg=key)
    assert np.isnan(full["epos"][0]).all() and not np.isnan(full["epos"][1:]).any()  # row 0 is the caller's
    sim, rngs = _sim(3)
    c = controllers.make("aismc-ndo", sim.vessel)
    c.reset(3)
    lp = ClosedLoop(sim, c, rngs=rngs)
    with pytest.raises(ValueError, match=r"out\['epos'\] must be .*shape \(40, 3\)"):
        lp.record(40, out={"epos": np.zeros((41, 3))})
    with pytest.raises(ValueError, match=r"out\['tau'\] must be .*not C-contiguous"):
        lp.record(40, out={"tau": np.zeros((40, 6, 2))[:, ::2]})


@pytest.mark.parametrize("fused", [True, False])
def test_chattering_sum_weighs_each_channel_of_the_recorded_commands(fused):
    # ACC_CHAT = Σ_steps w_u |Δτu|/τu_max + w_r |Δτr|/τr_max, recomputed here from the recorded τ series
    sums = {}
    for w in (1.0, 3.0):
        sim, rngs = _sim(3)
        c = controllers.make("aismc-ndo", sim.vessel)
        c.reset(3)
        lp = ClosedLoop(sim, c, rngs=rngs, fused=fused)
        lp.set_chattering_weights(w, 0.5)
        tau0 = sim.tau.copy()
        rec = lp.record(25)
        lp.steps(25, record=rec)
        d = np.abs(np.diff(np.concatenate([tau0[None], rec.tau]), axis=0)).sum(axis=0) / sim.vessel.tau_max
        np.testing.assert_allclose(lp.acc[:, ACC_CHAT], w * d[:, 0] + 0.5 * d[:, 1], rtol=1e-12)
        assert d.min() > 0  # both channels really moved
        sums[w] = lp.acc[:, ACC_CHAT].copy()
    assert np.all(sums[3.0] > sums[1.0])
    with pytest.raises(ValueError, match="chattering weight surge"):
        lp.set_chattering_weights(0.0)
    with pytest.raises(ValueError, match="chattering weight yaw"):
        lp.set_chattering_weights(1.0, float("nan"))


def test_a_loop_on_some_rows_leaves_the_other_rows_alone():
    fused, python = _pair("aismc-ndo", n=5, rows=slice(1, 4))
    before = fused[0].state.copy()
    for _, _, lp in (fused, python):
        lp.steps(25)
    _assert_same(fused, python)
    np.testing.assert_array_equal(fused[0].state[[0, 4]], before[[0, 4]])
    assert not np.array_equal(fused[0].state[1:4], before[1:4])


def test_the_loop_records_the_first_end_of_each_row():
    # lost after a few steps: a far start with lost_distance 1 vessel length
    fused, python = _pair("pid", lost_distance=1.0, initial_offset=(0.9, 0.95))
    for _, _, lp in (fused, python):
        lp.steps(200)
    _assert_same(fused, python)
    lp = fused[2]
    assert (lp.end_out > 0).all() and (lp.code_out == 2).all()  # CODE_LOST


class _Wrapped:
    """A Python controller (not fusable): a compiled controller called through plain Python."""

    def __init__(self, inner):
        self.inner = inner

    gains = property(lambda self: self.inner.gains)
    signals = property(lambda self: self.inner.signals)

    def reset(self, n=1):
        self.inner.reset(n)

    def bind_path(self, pp):  # a wrapper passes on what its controller needs to see
        if hasattr(self.inner, "bind_path"):
            self.inner.bind_path(pp)

    def __call__(self, meas, ref, dt):
        return self.inner(meas, ref, dt)

    def applied(self, tau):
        self.inner.applied(tau)


class _Tweaked(controllers.AISMCNDO):
    """A subclass whose Python call differs from its row law: it must not be fused."""

    def __call__(self, state, reference, dt):
        return 0.5 * super().__call__(state, reference, dt)


def test_only_unchanged_compiled_controllers_are_fused():
    assert compiled_law(controllers.make("smc")) is controllers.SMC
    assert compiled_law(_Wrapped(controllers.make("smc"))) is None
    assert compiled_law(_Tweaked()) is None


def test_run_scenario_gives_a_python_controller_exactly_the_fused_result():
    sc = make_scenario("random", **SC)
    make = {"aismc-ndo": controllers.make, "wrapped": lambda nm, v: _Wrapped(controllers.make("aismc-ndo", v))}
    fused = run_scenario(sc, ["aismc-ndo"], [3, 4], make=lambda nm, v: make["aismc-ndo"](nm, v))
    python = run_scenario(sc, ["wrapped"], [3, 4], make=lambda nm, v: make["wrapped"](nm, v))
    for key in ("epos", "xte", "tau", "end", "terminated", "state", "ref", "tau_env", "sea_state"):
        np.testing.assert_array_equal(getattr(fused, key), getattr(python, key), err_msg=key)
    assert list(fused.signals[0]) == list(python.signals[0]) == list(controllers.AISMCNDO.SIGNALS)
    for key, val in fused.signals[0].items():
        np.testing.assert_array_equal(val, python.signals[0][key], err_msg=key)


def test_run_scenario_rows_equal_the_vector_env_stepped_by_hand():
    """The runner (a simulator reset like make_vec's rows, the closed loop) against the env it replaced."""
    sc = make_scenario("random", **SC)
    seeds = [11, 12]
    run = run_scenario(sc, ["smc", "pid"], seeds)
    env = gym.make_vec("USVPathTracking-v0", num_envs=4, scenario=sc, autoreset_mode="Disabled")
    _, info = env.reset(seed=seeds * 2)
    cs = [controllers.make(nm, env.unwrapped.vessel) for nm in ("smc", "pid")]
    for c in cs:
        c.reset(2)
    tmax, dt = np.asarray(env.unwrapped.tau_max), env.unwrapped.dt
    a = np.zeros((4, 2))
    for k in range(sc.n_steps):
        for ci, c in enumerate(cs):
            sl = slice(2 * ci, 2 * ci + 2)
            a[sl] = c(info["measurement"][sl], info["reference"][sl], dt)
        _, _, _, _, info = env.step(a / tmax)
        for ci, c in enumerate(cs):
            c.applied(info["tau"][2 * ci : 2 * ci + 2])
        np.testing.assert_array_equal(run.epos[k + 1], info["position_error"])
        np.testing.assert_array_equal(run.tau[k], info["tau"])
    np.testing.assert_array_equal(run.state[-1], info["state"][[0, 2]])


def test_a_fault_of_a_python_controller_names_the_step():
    class Bad(_Wrapped):
        def __call__(self, meas, ref, dt):
            self.k = getattr(self, "k", 0) + 1
            tau = self.inner(meas, ref, dt)
            return tau * np.nan if self.k > 7 else tau

    sc = make_scenario("paper-line", horizon=5.0)
    with pytest.raises(EpisodeFault, match=r"ValueError at t = 0\.35 s: action must be finite"):
        run_scenario(
            sc,
            ["pid", "bad"],
            [0],
            make=lambda nm, v: controllers.make("pid", v) if nm == "pid" else Bad(controllers.make("pid", v)),
        )


def test_rollout_through_the_env_equals_the_fused_loop_on_the_simulator():
    kw = dict(scenario="random", **SC)
    traj = usv_gym.rollout(gym.make("USVPathTracking-v0", **kw), controllers.make("aismc-ndo"), seed=21)
    sim, rngs = _sim(1, seed0=21)
    c = controllers.make("aismc-ndo", sim.vessel)
    c.reset(1)
    lp = ClosedLoop(sim, c, rngs=rngs)
    rec = lp.record(sim.n_steps)
    lp.steps(sim.n_steps, record=rec)
    np.testing.assert_array_equal(traj.state[1:], rec.state)
    np.testing.assert_array_equal(traj.tau, rec.tau[:, 0])
    np.testing.assert_array_equal(traj.position_error[1:], rec.epos[:, 0])
    np.testing.assert_array_equal(traj.signals["s1"], rec.sig[:, controllers.AISMCNDO.SIGNALS.index("s1")])


class _Scheduler(DecisionController):
    """A decision hook without a policy: every 0.35 s it scales k_psi by the measured heading error's size and the
    last period's saturation (deterministic, depends on the state it is given)."""

    decision_period = 0.35

    def __init__(self, vessel="paper"):
        self.inner = controllers.make("aismc-ndo", vessel)
        self.decisions = 0
        self.reset(1)

    def start(self, dt):
        from controllers.aismc_ndo import A_KPSI

        self.j, self.k0 = A_KPSI, self.inner.p[:, A_KPSI].copy()

    def decide(self, meas, ref, sat_frac, dt):
        self.decisions += 1
        self.inner.p[:, self.j] = self.k0 * (1.0 + 0.3 * np.tanh(meas[:, 2]) - 0.2 * sat_frac[:, 1])

    def decision_signals(self):
        return {"k_psi": self.inner.p[:, self.j].copy()}


def test_a_decision_controller_fused_equals_its_per_step_calls():
    out = []
    for fused in (True, False):
        sim, rngs = _sim(3)
        c = _Scheduler(sim.vessel)
        c.reset(3)
        lp = ClosedLoop(sim, c, rngs=rngs, fused=fused)
        rec = lp.record(60)
        lp.run(25, rec)  # periods of 7 steps: the second call starts mid-period
        lp.run(35, rec)
        out.append((sim, c, lp, rec))
    (sa, ca, la, ra), (sb, cb, lb, rb) = out
    assert la.fused and not lb.fused
    assert ca.decisions == cb.decisions == 9  # steps 0, 7, ..., 56
    for name in PLANT:
        np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name), err_msg=name)
    np.testing.assert_array_equal(ca.inner.p, cb.inner.p)
    np.testing.assert_array_equal(ca.sat, cb.sat)
    for key in ("epos", "tau", "state", "sig"):
        np.testing.assert_array_equal(getattr(ra, key), getattr(rb, key), err_msg=key)
    np.testing.assert_array_equal(ra.signals["k_psi"], rb.signals["k_psi"])
    assert np.unique(ra.signals["k_psi"]).size > 1  # the decisions changed the gain


@pytest.mark.skipif(
    not __import__("agents.rl_smc", fromlist=["x"]).pretrained_available(), reason="no shipped RL-SMC policy"
)
def test_rl_smc_fused_equals_its_per_step_calls():
    from agents.rl_smc import RLSMC

    sc = make_scenario("random", **SC)
    fused = run_scenario(sc, ["rl-smc"], [5, 6], make=lambda nm, v: RLSMC(v))
    python = run_scenario(sc, ["rl-smc"], [5, 6], make=lambda nm, v: _Wrapped(RLSMC(v)))
    for key in ("epos", "xte", "tau", "end", "state", "ref", "tau_env"):
        np.testing.assert_array_equal(getattr(fused, key), getattr(python, key), err_msg=key)
    assert list(fused.signals[0]) == list(python.signals[0])
    for key, val in fused.signals[0].items():
        np.testing.assert_array_equal(val, python.signals[0][key], err_msg=key)


def test_simulators_implement_the_protocol_explicitly():
    sim = Simulator(make_scenario("paper-line"), 2)
    noisy = Simulator(make_scenario("paper-line", sensor_noise=NOISE), 2)
    core = GainTuningCore(2, scenario="paper-line", sensor_noise=NOISE)
    for s in (sim, noisy, core):
        assert isinstance(s, SimulatorLike)
    assert isinstance(core, SimulatorLike) and SimulatorLike in type(core).__mro__
    # who draws the sensor noise: the env for a noisy Simulator, nobody for a quiet one, the core itself
    assert (sim.env_draws_noise, noisy.env_draws_noise, core.env_draws_noise) == (False, True, False)
    env = gym.make("USVGainTuning-v0", scenario="paper-line", sensor_noise=NOISE).unwrapped
    assert env.sim is env.core and isinstance(env.sim, GainTuningCore)
    assert not hasattr(env.core, "_noise_std")


def test_controllers_sharing_one_fused_kernel_give_their_own_kernels_results():
    """run_scenario runs every compiled controller through one shared fused kernel (one compile of the plant's row
    instead of one per controller); each controller's rows are bitwise those of its own kernel, run alone."""
    from usv_gym.closed_loop import fused_kernels_for, shared_laws

    names = ["pid", "smc", "aismc-ndo", "paper-literal"]
    sc = make_scenario("random", **SC)
    ctrls = [controllers.make(nm, "paper") for nm in names]
    laws = shared_laws(ctrls)
    assert laws == tuple(type(c) for c in ctrls) and len(set(laws)) == 4
    together = run_scenario(sc, names, [3, 4])
    for ci, nm in enumerate(names):
        alone = run_scenario(sc, [nm], [3, 4])
        sl = slice(2 * ci, 2 * ci + 2)
        for key in ("epos", "xte", "tau"):  # rows on axis 1
            np.testing.assert_array_equal(getattr(together, key)[:, sl], getattr(alone, key), err_msg=f"{nm} {key}")
        np.testing.assert_array_equal(together.end[sl], alone.end)
        for key in ("state", "ref", "tau_env"):
            np.testing.assert_array_equal(getattr(together, key)[:, ci], getattr(alone, key)[:, 0], err_msg=key)
        for key, val in alone.signals[0].items():
            np.testing.assert_array_equal(together.signals[ci][key], val, err_msg=key)
    # the loops of a run share the kernel; a loop whose class is not among the laws keeps its own
    sim, rngs = _sim(4)
    loops = []
    for j, c in enumerate(ctrls[:2]):
        c.reset(2)
        loops.append(ClosedLoop(sim, c, slice(2 * j, 2 * j + 2), rngs[2 * j : 2 * j + 2], laws=laws))
    assert loops[0]._kernel.kernels == loops[1]._kernel.kernels == fused_kernels_for(laws)  # the same dispatchers
    assert (loops[0]._law_index, loops[1]._law_index) == (0, 1)
    own = ClosedLoop(sim, ctrls[0], slice(0, 2), rngs[:2], laws=laws[1:])
    assert own._kernel.kernels != loops[0]._kernel.kernels and own._law_index == 0
    with pytest.raises(ValueError, match="laws must be 1 to 6 distinct"):
        fused_kernels_for((laws[0], laws[0]))


def test_an_evaluation_with_its_study_builds_one_fused_kernel():
    """evaluate.py's controllers and its fixed-time study use one fused kernel (each kernel links and optimises the
    plant's row again: ≈ 1.5 s of a cold run per kernel)."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import tempfile\n"
        "from usv_gym import closed_loop\n"
        "from usv_gym.evaluation import Campaign, run_campaign\n"
        "c = Campaign(scenarios=('paper-line',), controllers=('pid', 'smc', 'aismc-ndo'), figures=False,\n"
        "             overrides={'horizon': 6.0, 'steady_from': 3.0}, study_distances=(5.0,), study_headings=(0.0,))\n"
        "res = run_campaign(c, out=tempfile.mkdtemp(), progress=False, note=None)\n"
        "assert res.study is not None\n"
        "keys = [key if isinstance(key, tuple) else (key,) for key in closed_loop._FUSED_KERNELS]\n"
        "print([[k.__name__ for k in key] for key in keys])\n"
    )
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "[['PID', 'SMC', 'AISMCNDO']]"


_AHEAD_CHECK = """
import sys
sys.path.insert(0, {root!r})
import controllers
from usv_gym import closed_loop
from usv_gym.closed_loop import ClosedLoop, ahead_rows, compile_ahead, shared_laws
from usv_gym.evaluation.runner import run_scenario
from usv_gym.scenarios import make_scenario
closed_loop.COMPILE_AHEAD = {ahead}
names = ["pid", "aismc-ndo", "paper-literal"]
sc = make_scenario("paper-line", horizon=2.0)
run_scenario(sc, names, [0])  # the shared kernel and its rows: compiled here ({fresh}) or loaded
from tests.test_closed_loop import _sim
sim, rngs = _sim(3)
ctrls = [controllers.make(nm, sim.vessel) for nm in names]
loops = []
for j, c in enumerate(ctrls):
    c.reset(1)
    loops.append(ClosedLoop(sim, c, slice(j, j + 1), rngs[j : j + 1], laws=shared_laws(ctrls)))
rows = ahead_rows(loops)
assert len(rows) == 4 and rows[0][0].__name__ == "sim_row_called", rows  # the plant's row first
checked = 0
for dispatcher, sig in rows:
    got = [tuple(s) for s in dispatcher.signatures]
    if got or {fresh}:  # a row the kernel linked in this process has exactly the helper's signature
        assert got == [sig], (dispatcher.__name__, got, sig)
        checked += 1
assert compile_ahead(loops) is None  # nothing left to compile: no helper
print(checked)
"""


def _ahead_check(tmp_path, fresh: bool) -> int:
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ)
    if fresh:  # a private, empty numba cache: the fused kernel and every row compile in that process
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    code = _AHEAD_CHECK.format(root=root, ahead=not fresh, fresh=fresh)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return int(res.stdout.strip().splitlines()[-1])


def test_the_rows_compiled_ahead_are_typed_as_the_fused_kernel_calls_them_smoke(tmp_path):
    """compile_ahead's helper compiles each called row for exactly the signature the fused kernel links (else the
    kernel would compile a second build and the helper's work would be lost). With the project's cache the kernel
    is usually loaded, and its rows with it, so only rows compiled in the process are compared (the slow test
    compiles all of them)."""
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        pytest.skip("numba is disabled (NUMBA_DISABLE_JIT=1)")
    assert _ahead_check(tmp_path, fresh=False) >= 0


@pytest.mark.slow
def test_the_rows_compiled_ahead_are_typed_as_the_fused_kernel_calls_them(tmp_path):
    """The same from an empty private cache: every row is compiled by the kernel's own compile and compared."""
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        pytest.skip("numba is disabled (NUMBA_DISABLE_JIT=1)")
    assert _ahead_check(tmp_path, fresh=True) == 4


def _ahead_probe(x, i):
    x[i] += 1.0


def test_a_forked_helper_compiles_into_the_cache_this_process_reads():
    import multiprocessing

    from numba import typeof

    from usv_gym import core
    from usv_gym._numba import called_row, renamed
    from usv_gym.core import _compile_rows  # the helper's body

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("needs fork")
    d = called_row(renamed(_ahead_probe, "_fresh"))
    if not hasattr(d, "signatures"):
        pytest.skip("numba is disabled (NUMBA_DISABLE_JIT=1)")
    d._cache.flush()  # numba's cache of it emptied (an earlier run of this test filled it)
    x = np.zeros(3)
    assert not core.is_ready(d)
    helper = multiprocessing.get_context("fork").Process(target=_compile_rows, args=([(d, (typeof(x), typeof(1)))],))
    helper.start()
    helper.join()
    assert helper.exitcode == 0 and core.is_ready(d) and not d.overloads  # on disk, not compiled here
    d(x, 1)
    assert x[1] == 1.0 and [tuple(s) for s in d.signatures] == [(typeof(x), typeof(1))]
