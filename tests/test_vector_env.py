"""The native vector env equals N single envs, and its autoreset modes behave as documented."""

import gymnasium as gym
import numpy as np
import pytest

from usv_gym import core
from usv_gym.core import CODE_NONFINITE, PARALLEL_MIN_ROWS, Simulator
from usv_gym.env import USVPathTrackingEnv
from usv_gym.scenarios import make_scenario


@pytest.mark.parametrize("n", [3, PARALLEL_MIN_ROWS + 2])  # serial and threaded kernels
def test_vector_equals_single_envs_step_for_step(n, monkeypatch):
    monkeypatch.setattr(core, "THREADED_COMPILE_AFTER_S", None)  # the threaded build from the first step
    kwargs = dict(scenario="random", horizon=20.0)  # short horizon: the run crosses autoresets
    venv = gym.make_vec("USVPathTracking-v0", num_envs=n, **kwargs)
    singles = [gym.make("USVPathTracking-v0", **kwargs) for _ in range(n)]
    seed = 100
    vo, _ = venv.reset(seed=seed)
    so = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(vo, so)
    rng = np.random.default_rng(0)
    pending = np.zeros(n, bool)
    resets = 0
    for _ in range(500):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        vo, vr, vt, vtr, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            if pending[i]:  # Gymnasium's NEXT_STEP autoreset: this step resets sub-env i
                o, _ = e.reset()
                r, t, tr = 0.0, False, False
            else:
                o, r, t, tr, info = e.step(a[i])
                np.testing.assert_array_equal(vinfo["state"][i], info["state"])
                np.testing.assert_array_equal(vinfo["tau_env"][i], info["tau_env"])
            assert np.array_equal(vo[i], o), i
            assert vr[i] == r and vt[i] == t and vtr[i] == tr
        resets += int(pending.sum())
        pending = vt | vtr
    assert resets >= n  # every sub-env went through at least one autoreset


def test_vector_info_layout():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=4)
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.zeros((4, 2)))
    assert info["state"].shape == (4, 6) and info["_state"].all()
    assert info["reward_terms"]["tracking"].shape == (4,)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("noise", [None, (0.5, 0.5, 0.01, 0.05, 0.05, 0.001)])
def test_vector_info_has_the_single_envs_keys_and_values_with_masks(noise):
    kwargs = dict(scenario="random", sensor_noise=noise)
    venv = gym.make_vec("USVPathTracking-v0", num_envs=3, **kwargs)
    single = gym.make("USVPathTracking-v0", **kwargs)
    venv.reset(seed=7)
    single.reset(seed=8)  # sub-env 1
    a = np.array([[0.2, -0.1], [0.7, 0.3], [-1.0, 1.0]])
    for _ in range(3):
        *_, vinfo = venv.step(a)
        *_, info = single.step(a[1])
    assert set(vinfo) == set(info) | {"_" + k for k in info}
    for k, v in info.items():
        assert vinfo["_" + k].tolist() == [True] * 3
        if k == "reward_terms":
            assert set(vinfo[k]) == set(v) | {"_" + t for t in v}
            assert all(vinfo[k][t][1] == v[t] for t in v)
        else:
            np.testing.assert_array_equal(vinfo[k][1], v)
    before = vinfo["state"].copy(), vinfo["reward_terms"]["tracking"].copy(), vinfo["t"].copy()
    venv.step(a)  # the info's arrays are its own: the next step does not change them
    assert np.array_equal(before[0], vinfo["state"]) and np.array_equal(before[1], vinfo["reward_terms"]["tracking"])
    assert np.array_equal(before[2], vinfo["t"])


def test_same_step_autoreset_reports_final_obs():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, horizon=1.0, autoreset_mode="SameStep")
    venv.reset(seed=0)
    for _ in range(20):
        obs, r, te, tr, info = venv.step(np.zeros((2, 2)))
    assert tr.all() and info["_final_obs"].all()
    assert info["final_obs"][0].shape == obs[0].shape
    assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is already the next episode's first
    assert info["final_info"]["t"][0] == pytest.approx(1.0)
    # next step continues the fresh episode
    _, _, te, tr, info = venv.step(np.zeros((2, 2)))
    assert not tr.any() and info["t"][0] == pytest.approx(0.05)


def test_vector_seed_list_and_errors():
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, scenario="random")
    a, _ = venv.reset(seed=[5, 9])
    b, _ = gym.make("USVPathTracking-v0", scenario="random").reset(seed=9)
    assert np.array_equal(a[1], b)
    with pytest.raises(ValueError, match="seed must be"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.make_vec("USVPathTracking-v0", num_envs=2, autoreset_mode="Sometimes")


def _paper_sine_envs(k: int, num_envs: int, seed: int) -> list:
    """``k`` native paper-sine vector envs of ``num_envs`` rows, each reset with ``seed``."""
    envs = [
        gym.make_vec(
            "USVPathTracking-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", scenario="paper-sine"
        )
        for _ in range(k)
    ]
    for e in envs:
        e.reset(seed=seed)
    return envs


def test_actions_cast_into_the_reused_buffer_equal_the_general_check():
    # A float array of shape (n, 2) is cast into one buffer the env reuses; any other form (lists, ints) takes the
    # general check. Both must step identically, leave the caller's array alone and refuse non-finite entries.
    envs = _paper_sine_envs(2, num_envs=3, seed=5)
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        keep = a.copy()
        fast = envs[0].step(a)
        slow = envs[1].step(a.tolist())
        assert np.array_equal(a, keep)
        assert fast[0].tobytes() == slow[0].tobytes() and fast[1].tobytes() == slow[1].tobytes()
    bad = np.zeros((3, 2), dtype=np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        envs[0].step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        envs[0].step(np.zeros((2, 3)))


def _arrays_in(x, path="") -> list[tuple[str, np.ndarray]]:
    """Every numeric ndarray in what a step returns (nested info dicts, final_obs' object arrays)."""
    if isinstance(x, dict):
        return [a for k, v in x.items() for a in _arrays_in(v, f"{path}/{k}")]
    if isinstance(x, (tuple, list)):
        return [a for k, v in enumerate(x) for a in _arrays_in(v, f"{path}/{k}")]
    if isinstance(x, np.ndarray):
        if x.dtype == object:
            return [a for k, v in enumerate(x) for a in _arrays_in(v, f"{path}[{k}]")]
        return [(path, x)]
    return []


@pytest.mark.parametrize("step_info", [True, False])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_what_a_step_returns_is_the_callers_own(mode, step_info):
    # Observations, rewards, flags and every info array must be fresh: no later step (nor an autoreset, nor a
    # termination) may write into them, and none may overlap the simulator's or the env's own arrays (which the
    # next step overwrites) or another returned array (a caller may scale its rewards in place). The exception, by
    # design: the outputs the kernel wrote straight into the step's info arrays (Simulator.OUTPUTS) are the
    # simulator's until the next step, which gets new ones; from then on (and after any reset) they overlap nothing.
    venv = gym.make_vec(
        "USVPathTracking-v0", num_envs=3, autoreset_mode=mode, scenario="random", horizon=1.0, lost_distance=1.0
    )
    env = venv.unwrapped
    env.step_info = step_info
    venv.reset(seed=3)
    rng = np.random.default_rng(0)
    kept, ends = [], 0
    for t in range(40):
        if t == 10:  # a row whose state overflows: the non-finite termination's path
            venv.reset(options={"initial_state": [1e300, -1e300, 0.1, 1e300, -1e300, 1e300]})
        env.step_info = step_info != (t % 10 == 5)  # a step with the other setting now and then
        out = venv.step(rng.uniform(-1.5, 1.5, (3, 2)).astype(np.float32))
        ends += int((out[2] | out[3]).sum())
        arrays = _arrays_in(out)
        assert {p for p, _ in arrays} >= {"/0", "/1", "/2", "/3"}
        if env.step_info:
            assert {"/4/state", "/4/t", "/4/reward_terms/tracking", "/4/tau_env", "/4/sea_state"} <= {
                p for p, _ in arrays
            }
        owned = [a for a in vars(env.sim).values() if isinstance(a, np.ndarray)]
        owned += [a for a in vars(env).values() if isinstance(a, np.ndarray)]
        lent = {id(getattr(env.sim, name)) for name in Simulator.OUTPUTS} if env._lent else set()
        masks = {id(a) for p, a in arrays if p.rsplit("/", 1)[-1].startswith("_")}  # _key masks: shared by design
        fresh = [(p, a) for p, a in arrays if id(a) not in masks]
        for p, a in fresh:
            assert not any(np.shares_memory(a, b) for b in owned if id(b) not in lent), p
            if any(id(b) in lent and np.shares_memory(a, b) for b in owned):  # only as the array itself
                assert id(a) in lent and p.rsplit("/", 1)[-1] in _LENT_KEYS, p
        for p, a, _ in (x for step in kept for x in step):  # what earlier steps returned: nothing owns it now
            assert not any(np.shares_memory(a, b) for b in owned), p
        for j, (p, a) in enumerate(fresh):
            for q, b in fresh[j + 1 :]:
                assert a is b or not np.shares_memory(a, b), (p, q)
        kept.append([(p, a, a.copy()) for p, a in fresh])
    assert ends >= 4
    for t, step in enumerate(kept):
        for p, a, copy in step:
            assert np.array_equal(a, copy, equal_nan=True), (t, p)


_LENT_KEYS = {"measurement", "reference", "tau_env", "position_error", "cross_track_error", "1"}  # "1": the rewards


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_what_the_caller_writes_into_a_step_changes_no_later_step(mode):
    # The caller owns what a step returns: overwriting all of it (NaN) after every step, resets included, leaves
    # every later step as it is without the writes (byte for byte). It catches a step that reads back what the
    # previous one handed out (its measurement, reference, τ_env, errors, rewards are the simulator's arrays until
    # the next step: Simulator.OUTPUTS), or a reset that writes into them. A masked reset's info rows outside its
    # mask are not the reset's (their _key mask is False): compared where the mask is True.
    def run(scribble: bool) -> list:
        venv = gym.make_vec(
            "USVPathTracking-v0", num_envs=5, autoreset_mode=mode, scenario="random", horizon=1.5, lost_distance=1.5
        )
        rng = np.random.default_rng(1)
        seen = [[(p, a.tobytes()) for p, a in _arrays_in(venv.reset(seed=2))]]
        for t in range(60):
            if mode == "Disabled" and t % 9 == 8:
                out = venv.reset(options={"reset_mask": np.arange(5) % 2 == t % 2})
            elif t == 20:  # a row whose state overflows: the non-finite termination's path
                out = venv.reset(options={"initial_state": [1e300, -1e300, 0.1, 1e300, -1e300, 1e300]})
            else:
                out = venv.step(rng.uniform(-1.5, 1.5, (5, 2)))
            arrays = _arrays_in(out)
            info_mask = out[-1].get("_t") if len(out) == 2 else None
            seen.append([(p, a.tobytes() if info_mask is None or a.shape[:1] != (5,) else a[info_mask].tobytes())
                         for p, a in arrays])  # fmt: skip
            if scribble:
                for p, a in arrays:
                    if p.rsplit("/", 1)[-1].startswith("_"):  # the _key masks: shared, read-only by convention
                        continue
                    if a.dtype.kind == "f":
                        a[...] = np.nan
                    elif a.dtype.kind in "iub":
                        a[...] = 1
        return seen

    assert run(True) == run(False)


def test_same_step_final_info_is_the_ending_steps_info():
    # SameStep mode resets the rows that end in the step itself: its final_info must still be what the step computed
    # (bytes of every array), as the NextStep env's info on that step, although the resets write the simulator's
    # arrays and the kernel wrote those outputs into the info's own arrays (they are the simulator's until reclaimed).
    kw = dict(num_envs=4, scenario="random", horizon=2.0, lost_distance=1.5)
    envs = [gym.make_vec("USVPathTracking-v0", autoreset_mode=m, **kw) for m in ("SameStep", "NextStep")]
    for e in envs:
        e.reset(seed=4)
    rng = np.random.default_rng(2)
    for _ in range(200):
        a = rng.uniform(-1, 1, (4, 2))
        (_, _, te, tr, info), (_, _, te2, tr2, want) = (e.step(a) for e in envs)
        assert np.array_equal(te | tr, te2 | tr2)
        if (te | tr).any():
            break
    assert (te | tr).any() and not (te | tr).all()
    got = [(p, a.tobytes()) for p, a in _arrays_in(info["final_info"])]
    assert got == [(p, a.tobytes()) for p, a in _arrays_in(want)]
    fresh = [b for p, b in _arrays_in(info) if not p.startswith("/final_info") and not p.rsplit("/", 1)[-1][:1] == "_"]
    assert not any(np.shares_memory(a, b) for p, a in _arrays_in(info["final_info"]) if p[1] != "_" for b in fresh)


def test_out_of_range_actions_are_clipped_on_every_action_path():
    # The compiled cast of a C-ordered float array and the general check (lists, other layouts, byte orders) pass
    # actions outside [-1, 1] on to the actuator, which saturates them: 3 steps as 1, -7 as -1.
    envs = _paper_sine_envs(5, num_envs=2, seed=1)
    big = np.array([[3.0, -7.0], [0.5, 2.0]])
    unit = np.clip(big, -1, 1)
    forms = [
        unit.astype(np.float32),  # fast path
        big.astype(np.float32),  # fast path
        big,  # fast path, float64
        np.asfortranarray(big),  # general: not C-ordered
        big.astype(">f8"),  # general: big-endian
    ]
    outs = [e.step(a) for e, a in zip(envs, forms)]
    for o in outs[1:]:
        assert o[0].tobytes() == outs[0][0].tobytes() and o[1].tobytes() == outs[0][1].tobytes()
    for a in (np.array([[np.inf, 0.0], [0.0, 0.0]]), np.asfortranarray([[0.0, 0.0], [np.nan, 0.0]])):
        with pytest.raises(ValueError, match=r"action must be finite \(no NaN or inf\)"):
            envs[0].step(a)


def test_a_nonfinite_termination_reports_a_finite_force_in_next_step_mode():
    # As the single env: tau_env's non-finite entries reported as 0, on the step it terminates; then the row resets.
    kw = dict(scenario="paper-sine", disturbance="current")  # the current's force overflows with the velocity
    x0 = [[0, 0, 0, 1, 0, 0], [0, 0, 0, 1e200, 0, 0]]
    sim = Simulator(make_scenario(**kw), 1)
    sim.reset_row(0, np.random.default_rng(0), {"initial_state": x0[1]})
    sim.step(np.ones((1, 2)))
    assert sim.code[0] == CODE_NONFINITE and not np.isfinite(sim.tau_env).all()  # what the env must not report
    venv = gym.make_vec("USVPathTracking-v0", num_envs=2, **kw)
    single = USVPathTrackingEnv(**kw)
    venv.reset(seed=0, options={"initial_state": x0})
    single.reset(seed=1, options={"initial_state": x0[1]})
    obs, r, te, tr, info = venv.step(np.ones((2, 2)))
    so, sr, ste, _, sinfo = single.step(np.ones(2))
    assert list(te) == [False, True] and ste and info["termination_reason"][1] == sinfo["termination_reason"]
    np.testing.assert_array_equal(info["tau_env"][1], sinfo["tau_env"])
    assert np.all(np.isfinite(info["tau_env"])) and np.array_equal(obs[1], so) and r[1] == sr
    obs, r, te, tr, info = venv.step(np.ones((2, 2)))  # the reset step
    assert np.array_equal(obs[1], single.reset()[0]) and r[1] == 0.0 and not te[1] and info["t"][1] == 0.0


@pytest.mark.parametrize("next_step", [True, False])
def test_the_post_step_pass_equals_its_numpy_form(next_step):
    # _post.post against the numpy expressions it replaced (the env's step before it), bit for bit, on random rows:
    # pending resets, truncation at the horizon, terminations (lost and non-finite, with a NaN/inf force).
    from usv_gym import _post

    rng = np.random.default_rng(5)
    n, n_steps = 97, 10
    code = rng.choice([0, 0, 0, 1, 2], n).astype(np.int8)
    reward = rng.standard_normal(n)
    steps = rng.integers(0, n_steps + 1, n)
    pending = rng.random(n) < 0.2
    obs, state, meas, ref = (rng.standard_normal((n, m)) * 50 for m in (11, 6, 6, 6))
    tau, tau_env, terms = rng.standard_normal((n, 2)), rng.standard_normal((n, 3)), rng.standard_normal((n, 4))
    tau_env[rng.random((n, 3)) < 0.3] = np.inf
    tau_env[rng.random((n, 3)) < 0.3] = np.nan
    epos, xte, k = rng.standard_normal(n), rng.standard_normal(n), rng.integers(0, 10**6, n)
    sea, dt = rng.integers(0, 6, n), 0.05
    # the numpy form
    want_steps = np.where(pending, 0, steps + 1)
    te = (code != 0) & ~pending
    tr = (want_steps >= n_steps) & ~te & ~pending
    want_rewards = np.where(pending, 0.0, reward)
    want_env = tau_env.copy()
    for i in np.flatnonzero(te & (code == CODE_NONFINITE)):
        want_env[i][~np.isfinite(want_env[i])] = 0.0
    want_pending = te | tr if next_step else pending.copy()
    inputs = [x.copy() if isinstance(x, np.ndarray) else x for x in (code, reward, steps, pending, tau_env)]
    # the compiled pass, as the env's step calls it: the kernel wrote the measurement, reference, τ_env, errors and
    # reward into the info's own arrays (Simulator.OUTPUTS), which the pass leaves alone (but τ_env's clearing)
    got = np.empty((2, n), dtype=bool)
    obs32, rows6, tau_out = np.empty((n, 11), np.float32), np.full((3, n, 6), 7.0), np.empty((n, 2))
    rows6[1], rows6[2] = meas, ref
    scalars, sea_out = np.full((_post.INFO_ROWS, n), 7.0), np.empty(n, np.int64)
    scalars[_post.IR_EPOS], scalars[_post.IR_XTE], scalars[_post.IR_REWARD] = epos, xte, reward
    counts = _post.post(
        code, scalars[_post.IR_REWARD], steps, n_steps, pending, next_step, got[0], got[1], obs, state, tau, tau_env,
        terms, k, dt, sea, obs32, rows6, tau_out, scalars, sea_out,
    )  # fmt: skip
    assert counts == (te.sum(), (te | tr).sum()) and te.any() and tr.any()
    assert np.array_equal(got[0], te) and np.array_equal(got[1], tr) and np.array_equal(steps, want_steps)
    assert np.array_equal(pending, want_pending)
    assert obs32.tobytes() == obs.astype(np.float32).tobytes()
    assert rows6.tobytes() == np.stack([state, meas, ref]).tobytes() and tau_out.tobytes() == tau.tobytes()
    assert tau_env.tobytes() == want_env.tobytes()  # cleared in place, as clear_nonfinite_force does
    rows = (k * dt, epos, xte, *terms.T, want_rewards)
    assert scalars.tobytes() == np.stack(rows).tobytes() and np.array_equal(sea_out, sea)
    # its numpy form (run while the compile-ahead helper compiles post): the same bytes everywhere
    n_code, n_reward, n_steps0, n_pending, n_env = inputs
    n_got, n_obs32, n_rows6 = np.empty((2, n), dtype=bool), np.empty((n, 11), np.float32), np.full((3, n, 6), 7.0)
    n_rows6[1], n_rows6[2] = meas, ref
    n_tau, n_scalars, n_sea = np.empty((n, 2)), np.full((_post.INFO_ROWS, n), 7.0), np.empty(n, np.int64)
    n_scalars[_post.IR_EPOS], n_scalars[_post.IR_XTE], n_scalars[_post.IR_REWARD] = epos, xte, n_reward
    n_counts = _post.post_numpy(
        n_code, n_scalars[_post.IR_REWARD], n_steps0, n_steps, n_pending, next_step, n_got[0], n_got[1], obs, state,
        tau, n_env, terms, k, dt, sea, n_obs32, n_rows6, n_tau, n_scalars, n_sea,
    )  # fmt: skip
    assert n_counts == counts
    for x, y in [(n_got, got), (n_obs32, obs32), (n_rows6, rows6), (n_tau, tau_out), (n_scalars, scalars)]:
        assert x.tobytes() == y.tobytes()
    for x, y in [(n_sea, sea_out), (n_env, tau_env), (n_steps0, steps), (n_pending, pending)]:
        assert x.tobytes() == y.tobytes()
    # fill (every array copied) and fill_lent (the copies post makes), after a reset of the pending rows
    env_in = tau_env.copy()
    env_in[rng.random((n, 3)) < 0.3] = np.nan
    full = [np.empty((n, 11), np.float32), np.empty((3, n, 6)), np.empty((n, 2)), np.empty((n, 3))]
    full += [np.empty((_post.INFO_ROWS, n)), np.empty(n, np.int64)]
    tau_env = env_in.copy()
    _post.fill(obs, state, meas, ref, tau, tau_env, epos, xte, terms, k, dt, sea, code, got[0], want_rewards, *full)
    want_env = env_in.copy()
    for i in np.flatnonzero(te & (code == CODE_NONFINITE)):
        want_env[i][~np.isfinite(want_env[i])] = 0.0
    assert tau_env.tobytes() == full[3].tobytes() == want_env.tobytes()
    assert full[0].tobytes() == obs32.tobytes() and full[1].tobytes() == rows6.tobytes()
    assert full[2].tobytes() == tau.tobytes() and full[4].tobytes() == scalars.tobytes()
    lent = [
        np.empty((n, 11), np.float32),
        np.full((3, n, 6), 7.0),
        np.empty((n, 2)),
        np.full((_post.INFO_ROWS, n), 7.0),
    ]
    lent += [np.empty(n, np.int64)]
    lent_env = env_in.copy()
    _post.fill_lent(got[0], code, lent_env, obs, state, tau, terms, k, dt, sea, *lent)
    assert lent_env.tobytes() == tau_env.tobytes() and lent[0].tobytes() == obs32.tobytes()
    assert lent[1][0].tobytes() == state.tobytes() and (lent[1][1:] == 7.0).all() and lent[2].tobytes() == tau.tobytes()
    for r in (_post.IR_T, _post.IR_TRACK, _post.IR_EFFORT, _post.IR_SMOOTH, _post.IR_TERM):
        assert lent[3][r].tobytes() == scalars[r].tobytes()
    assert (lent[3][[_post.IR_EPOS, _post.IR_XTE, _post.IR_REWARD]] == 7.0).all() and np.array_equal(lent[4], sea)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_the_steps_while_the_compile_ahead_helper_runs_equal_the_compiled_ones(mode, monkeypatch):
    # While its helper compiles the post-step kernels, the env checks actions and runs post in numpy
    # (_helper_done False): the same bytes as the compiled passes, terminations, resets and list actions included.
    from usv_gym.vector_env import USVPathTrackingVectorEnv

    def run(helper_running: bool) -> list:
        monkeypatch.setattr(USVPathTrackingVectorEnv, "_helper_done", lambda self: not helper_running)
        venv = gym.make_vec(
            "USVPathTracking-v0", num_envs=6, autoreset_mode=mode, scenario="random", horizon=2.0, lost_distance=1.5
        )
        venv.unwrapped._helper = 1  # "started": asks _helper_done on every step
        rng = np.random.default_rng(3)
        seen = [[(p, a.tobytes()) for p, a in _arrays_in(venv.reset(seed=5))]]
        ends = 0
        for t in range(80):
            a = rng.uniform(-1.5, 1.5, (6, 2)).astype(np.float32)
            out = venv.step(a.tolist() if t % 5 == 0 else a)
            ends += int(out[2].sum()) + int(out[3].sum())
            seen.append([(p, a.tobytes()) for p, a in _arrays_in(out)])
        assert ends >= 3
        return seen

    got, want = run(True), run(False)
    assert got == want
    with pytest.raises(ValueError, match=r"action must be finite"):
        monkeypatch.setattr(USVPathTrackingVectorEnv, "_helper_done", lambda self: False)
        venv = gym.make_vec("USVPathTracking-v0", num_envs=2)
        venv.unwrapped._helper = 1
        venv.reset(seed=0)
        venv.step(np.array([[np.nan, 0.0], [0.0, 0.0]], dtype=np.float32))


def test_a_subclass_with_its_own_step_info_gets_it_on_every_step():
    # The compiled post-step writes the class's own info; a subclass that overrides _step_info (as the docs allow
    # for _info) must get its override on the common step too, not only on the steps that reset rows.
    from usv_gym.vector_env import USVPathTrackingVectorEnv

    class Mine(USVPathTrackingVectorEnv):
        def _step_info(self, reasons):
            return {"mine": reasons}

    venv = Mine(num_envs=3, horizon=1.0)
    venv.reset(seed=0)
    seen = 0
    for _ in range(30):
        _, _, term, trunc, info = venv.step(np.zeros((3, 2), dtype=np.float32))
        assert set(info) <= {"mine", "final_obs", "_final_obs", "final_info", "_final_info"}, sorted(info)
        seen += "mine" in info
    assert seen == 30


def test_waiting_for_the_compile_ahead_helper_ends_the_numpy_forms(monkeypatch):
    # A benchmark waits for the env's helper before timing: after the wait the step runs the compiled passes.
    from usv_gym.vector_env import USVPathTrackingVectorEnv

    joined = []

    class Helper:
        pid = 12345

        def is_alive(self):
            return not joined

        def join(self, timeout=None):
            joined.append(timeout)

    import os

    monkeypatch.setattr(core, "_HELPERS", [(os.getpid(), Helper())])
    venv = USVPathTrackingVectorEnv(num_envs=2)
    venv._helper = Helper.pid
    assert not venv._helper_done()  # alive: the numpy forms
    venv.wait_for_compile_ahead(timeout=5.0)
    assert joined == [5.0] and venv._helper_done() and venv._helper is None
