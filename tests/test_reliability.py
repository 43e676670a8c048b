"""Property-based and soak tests of the simulator, and determinism across processes."""

import json
import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usv_gym.dynamics import rk4_step, state_derivative
from usv_gym.paths import RandomPath
from usv_gym.paths._kernel import path_eval
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL

finite = dict(allow_nan=False, allow_infinity=False)


def _box(vessel):
    U, L = vessel.u_design, vessel.length
    return st.tuples(
        st.floats(-1e4 * L, 1e4 * L, **finite),
        st.floats(-1e4 * L, 1e4 * L, **finite),
        st.floats(-50.0, 50.0, **finite),
        st.floats(-3 * U, 3 * U, **finite),
        st.floats(-U, U, **finite),
        st.floats(-3 * U / L, 3 * U / L, **finite),
    )


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2], ids=lambda v: v.name)
def test_derivatives_finite_in_physical_box(vessel):
    @settings(max_examples=200, deadline=None)
    @given(_box(vessel), st.floats(-1, 1, **finite), st.floats(-1, 1, **finite), st.floats(0, 1e4, **finite))
    def check(X, au, ar, t):
        d = state_derivative(vessel, np.array(X), (au * vessel.tau_max[0], ar * vessel.tau_max[1]), t)
        assert np.all(np.isfinite(d))

    check()


def _kinetic(vessel, X):
    nu = np.asarray(X[3:])
    return 0.5 * nu @ vessel.M @ nu


@settings(max_examples=60, deadline=None)
@given(_box(DJP_MONOHULL))
def test_calm_zero_input_kinetic_energy_never_increases(X):
    # dT/dt = −νᵀ D ν ≤ 0 for the paper vessel's positive diagonal D (C(ν) is skew-symmetric).
    v = DJP_MONOHULL
    X = np.array(X)
    T = _kinetic(v, X)
    for k in range(40):
        X, _ = rk4_step(v, X, (0.0, 0.0), 0.05 * k, 0.05)
        T_new = _kinetic(v, X)
        assert T_new <= T * (1 + 1e-12) + 1e-12
        T = T_new


def test_cybership2_identified_damping_is_not_dissipative_everywhere():
    # A property of the published CyberShip II model, not of this code: its linear damping D_L has an
    # indefinite symmetric part (Y_r = −7.25 against Y_v = −0.89, N_r = −1.9), so for small opposite-signed
    # (v, r) the damping feeds energy in. The energy property above is therefore stated for the paper vessel.
    nu = np.array([0.0, 0.01, -0.01])
    assert nu @ CYBERSHIP2.D(nu) @ nu < 0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_random_paths_are_continuous_with_continuous_derivatives(seed):
    pp = RandomPath().sample(np.random.default_rng(seed), DJP_MONOHULL)[None, :]
    ts = np.linspace(0.0, 500.0, 2001)
    h = 1e-7
    for t in ts[::50]:
        a = np.array(path_eval(pp, 0, t - h))
        b = np.array(path_eval(pp, 0, t + h))
        assert np.all(np.abs(b[:4] - a[:4]) < 1e-3)  # position and velocity continuous
    refs = np.array([path_eval(pp, 0, t) for t in ts])
    assert np.all(np.isfinite(refs))
    step = np.abs(np.diff(refs[:, :2], axis=0)).max()
    assert step <= 1.3 * DJP_MONOHULL.u_design * (ts[1] - ts[0])


def _soak(n_steps):
    env = gym.make("USVPathTracking-v0", scenario="random", sea_state=6)
    obs, _ = env.reset(seed=123)
    rng = np.random.default_rng(0)
    space = env.observation_space
    episodes = 0
    for a in rng.uniform(-1, 1, (n_steps, 2)):
        obs, r, term, trunc, info = env.step(a)
        assert np.all(np.isfinite(obs)) and space.contains(obs) and math.isfinite(r)
        assert np.all(np.isfinite(info["state"])) and np.all(np.isfinite(info["tau_env"]))
        assert np.all(np.abs(info["tau"]) <= env.unwrapped.tau_max)
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
    return episodes


def test_soak_sea_state_6_short():
    assert _soak(10_000) >= 1


@pytest.mark.slow
def test_soak_sea_state_6_full():
    assert _soak(100_000) >= 10


_DETERMINISM_SCRIPT = textwrap.dedent(
    """
    import hashlib, json, sys
    import numpy as np, gymnasium as gym, usv_gym
    SEED = 7
    out = {}
    env = gym.make("USVPathTracking-v0", scenario="random")
    obs, _ = env.reset(seed=SEED)
    h = hashlib.sha256(obs.tobytes())
    for a in np.random.default_rng(1).uniform(-1, 1, (600, 2)):
        obs, r, te, tr, info = env.step(a)
        h.update(obs.tobytes()); h.update(info["state"].tobytes()); h.update(np.float64(r).tobytes())
        if te or tr:
            obs, _ = env.reset()
    out["single"] = h.hexdigest()
    venv = gym.make_vec("USVPathTracking-v0", num_envs=70, scenario="random")
    obs, _ = venv.reset(seed=SEED)
    h = hashlib.sha256(obs.tobytes())
    for a in np.random.default_rng(2).uniform(-1, 1, (300, 70, 2)):
        obs, r, te, tr, info = venv.step(a)
        h.update(obs.tobytes()); h.update(info["state"].tobytes()); h.update(r.tobytes())
    out["vector"] = h.hexdigest()

    def digest(traj):
        h = hashlib.sha256()
        for arr in (traj.state, traj.measurement, traj.reference, traj.tau, traj.tau_env, traj.reward):
            h.update(np.ascontiguousarray(arr).tobytes())
        for name in sorted(traj.signals):
            h.update(name.encode()); h.update(np.ascontiguousarray(traj.signals[name]).tobytes())
        return h.hexdigest()

    import controllers
    env = gym.make("USVPathTracking-v0", scenario="random", horizon=60.0)
    out["aismc-ndo"] = digest(usv_gym.rollout(env, controllers.make("aismc-ndo"), seed=SEED))
    try:
        from agents.rl_smc import RLSMC, pretrained_available
    except ImportError:
        pass
    else:
        if pretrained_available():
            out["rl-smc"] = digest(usv_gym.rollout(env, RLSMC("paper"), seed=SEED))
    print(json.dumps(out))
    """
)


def _run_script(script):
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_bitwise_determinism_across_processes():
    # single env, vector env, and full closed-loop rollouts (AISMC-NDO; RL-SMC with the shipped policy)
    a = _run_script(_DETERMINISM_SCRIPT)
    b = _run_script(_DETERMINISM_SCRIPT)
    assert {"single", "vector", "aismc-ndo", "rl-smc"} <= set(a)
    assert a == b
    c = _run_script(_DETERMINISM_SCRIPT.replace("SEED = 7", "SEED = 8"))
    assert set(c) == set(a) and all(c[k] != a[k] for k in a)  # another seed: other disturbances and paths


# ------------------------------------------------------------------------------------------ controllers
def _registry():
    """Every controller evaluate.py knows, including rl-smc and aismc-ndo-tuned when agents/pretrained/ ships them."""
    from usv_gym.evaluation import ControllerRegistry

    return ControllerRegistry()


def _controller_names():
    return _registry().names()


@pytest.fixture(scope="module")
def all_controllers():
    """Each controller; one that previews the path ahead (RL-SMC's extended observation) gets a real path."""
    from usv_gym.core import Simulator
    from usv_gym.scenarios import make_scenario

    make = _registry()
    out = {name: make(name, "paper") for name in _controller_names()}
    sim = Simulator(make_scenario("random"), 1)
    sim.reset_row(0, np.random.default_rng(0))
    for ctrl in out.values():
        if hasattr(ctrl, "bind_path"):
            ctrl.bind_path(sim.pp)
    return out


def _ref_box(vessel):
    U, L = vessel.u_design, vessel.length
    return st.tuples(
        st.floats(-1e4 * L, 1e4 * L, **finite),
        st.floats(-1e4 * L, 1e4 * L, **finite),
        st.floats(-3 * U, 3 * U, **finite),
        st.floats(-3 * U, 3 * U, **finite),
        st.floats(-U / 10, U / 10, **finite),
        st.floats(-U / 10, U / 10, **finite),
    )


def test_every_registered_controller_is_checked():
    assert {"pid", "smc", "smc-sign", "aismc-ndo", "paper-literal"} <= set(_controller_names())


@pytest.mark.parametrize("name", _controller_names())
def test_every_controller_tau_finite_and_within_limits(all_controllers, name):
    import controllers

    v = DJP_MONOHULL
    tau_max = np.asarray(v.tau_max)
    ctrl = all_controllers[name]

    @settings(max_examples=25 if name == "rl-smc" else 60, deadline=None, derandomize=True)
    @given(st.lists(st.tuples(_box(v), _ref_box(v)), min_size=1, max_size=4), st.sampled_from([0.01, 0.05, 0.2]))
    def check(calls, dt):
        ctrl.reset(1)
        for X, ref in calls:
            tau = np.asarray(ctrl(np.array(X), np.array(ref), dt))
            assert tau.shape == (2,) and np.all(np.isfinite(tau)), (X, ref, tau)
            assert np.all(np.abs(tau) <= tau_max), tau
            if isinstance(ctrl, controllers.Controller):
                assert ctrl.signals["fault"][0] == 0.0, (X, ref)  # internals stayed finite
            if hasattr(ctrl, "applied"):
                ctrl.applied(tau)

    check()


def test_nonfinite_internal_state_is_reset_and_reported():
    import controllers

    X = np.array([[40.0, 20.0, 0.3, 2.0, 0.1, 0.01]] * 3)
    ref = np.array([[0.0, 0.0, 10.0, 1.0, 0.0, 0.0]] * 3)
    make = _registry()
    for name in make.names():
        c = make(name, "paper")
        if not isinstance(c, controllers.Controller):
            continue
        for n in (3, controllers.base.PARALLEL_MIN_ROWS + 1):  # serial and threaded kernels
            Xn, refn = np.resize(X, (n, 6)), np.resize(ref, (n, 6))
            c.reset(n)
            twin = make(name, "paper")  # the same batch without the fault
            twin.reset(n)
            c(Xn, refn, 0.05)
            twin(Xn, refn, 0.05)
            assert np.all(c.signals["fault"] == 0.0)
            c.cs[1, :] = np.nan  # integrators, adaptive gains, heading state
            if c.obs.shape[1] > 1:
                c.obs[2, 0] = np.inf  # the NDO estimate
            tau = c(Xn, refn, 0.05)
            assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= np.asarray(c.vessel.tau_max)), name
            expect = np.zeros(n)
            expect[1] = 1.0
            if c.obs.shape[1] > 1:
                expect[2] = 1.0
            np.testing.assert_array_equal(c.signals["fault"], expect, err_msg=name)
            assert np.all(np.isfinite(c.cs)) and np.all(np.isfinite(c.obs)), name
            # the reset rows behave like freshly reset vessels: the same τ as a new controller's first call
            fresh = make(name, "paper")
            fresh.reset(1)
            np.testing.assert_array_equal(tau[1], fresh(Xn[1], refn[1], 0.05), err_msg=name)
            twin_tau = twin(Xn, refn, 0.05)
            np.testing.assert_array_equal(tau[0], twin_tau[0], err_msg=name)  # other rows are unaffected
            np.testing.assert_array_equal(c.cs[0], twin.cs[0], err_msg=name)
            c(Xn, refn, 0.05)
            assert np.all(c.signals["fault"] == 0.0), name  # reported on the reset step only


def test_nan_measurement_does_not_poison_the_controller():
    import controllers

    X = np.array([40.0, 20.0, 0.3, 2.0, 0.1, 0.01])
    ref = np.array([0.0, 0.0, 10.0, 1.0, 0.0, 0.0])
    poisoned = set()
    for name in ("pid", "smc", "smc-sign", "aismc-ndo", "paper-literal"):
        c = controllers.make(name, "paper")
        a = c(X, ref, 0.05)
        bad = c(np.full(6, np.nan), ref, 0.05)  # a sensor glitch
        assert np.all(np.isfinite(bad)), name
        corrupted = not (np.all(np.isfinite(c.cs)) and np.all(np.isfinite(c.obs)))
        if corrupted:
            poisoned.add(name)
        after = c(X, ref, 0.05)  # internals the glitch made non-finite are reset on the next step
        assert c.signals["fault"][0] == float(corrupted) and np.all(np.isfinite(after)), name
        assert np.all(np.isfinite(c.cs)) and np.all(np.isfinite(c.obs)), name
        c(X, ref, 0.05)
        assert c.signals["fault"][0] == 0.0, name
        c.reset(1)
        np.testing.assert_array_equal(c(X, ref, 0.05), a)
    assert {"pid", "aismc-ndo", "paper-literal"} <= poisoned  # integrators / NDO take the NaN: the guard matters
