"""The batched reset (``Simulator.reset_rows``) and what it reuses: gymnasium's generators made in bulk, the
disturbance of each sea-state level built once, the rows written together. Each is compared with the plain
construction it replaces: gymnasium's ``seeding.np_random``, ``make_disturbance`` per row, ``reset_row`` per row."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import error
from gymnasium.utils import seeding

from usv_gym import _seeding
from usv_gym.core import Simulator
from usv_gym.disturbances import fixed_realisation, make_disturbance
from usv_gym.paths._kernel import path_eval
from usv_gym.scenarios import SCENARIOS, make_scenario
from usv_gym.vector_env import USVPathTrackingVectorEnv

ROW_ARRAYS = (
    "state", "meas", "tau", "k", "s_ct", "vp", "dp", "pp", "noise", "scratch", "obs", "ref", "tau_env", "terms",
    "reward", "epos", "xte", "code", "sea_state",
)  # fmt: skip
NOISE = (0.5, 0.5, 0.01, 0.05, 0.05, 0.005)


def _same_generator(a: np.random.Generator, b: np.random.Generator) -> None:
    assert type(a.bit_generator) is type(b.bit_generator)
    assert a.bit_generator.state == b.bit_generator.state
    for draw in (lambda g: g.random(7), lambda g: g.integers(0, 2**40, 5), lambda g: g.standard_normal(3)):
        assert draw(a).tobytes() == draw(b).tobytes()


# ---------------------------------------------------------------- seeding
EDGE_SEEDS = [0, 1, 2, 3, 41, 255, 256, 65535, 65536, 2**31 - 1, 2**31, 2**32 - 2, 2**32 - 1]


def test_seed_words_are_seedsequences():
    """The bulk hash gives SeedSequence's own PCG64 state words (a hash that skipped a mixing round, a wrong constant
    or a wrong word order would not)."""
    seeds = EDGE_SEEDS + list(range(1000, 3000)) + list(np.random.default_rng(5).integers(0, 2**32, 2000))
    words = _seeding._pcg64_words(np.array(seeds, dtype=np.uint32))
    want = np.stack([np.random.SeedSequence(int(s)).generate_state(4, np.uint64) for s in seeds])
    assert words.dtype == np.uint64 and words.tobytes() == want.tobytes()


@pytest.mark.parametrize("seeds", [EDGE_SEEDS, list(range(100, 140)), [7, 3, 7, 2**32, 2**70, 9, 10, 11, 12, 13]])
def test_np_randoms_equals_gymnasium(seeds):
    """Same bit generator, state and stream as ``seeding.np_random`` for every seed (ints beyond 32 bits take
    gymnasium's own path, in the same list)."""
    assert len(seeds) >= _seeding.BULK_MIN
    for g, s in zip(_seeding.np_randoms(seeds), seeds):
        _same_generator(g, seeding.np_random(s)[0])


def test_np_randoms_few_seeds_and_none():
    """Below BULK_MIN every seed is gymnasium's call; None gives fresh entropy (two are different), as gymnasium's."""
    for g, s in zip(_seeding.np_randoms([5, 6]), [5, 6]):
        _same_generator(g, seeding.np_random(s)[0])
    gens = _seeding.np_randoms([None] * 3 + list(range(20)))
    assert all(isinstance(g.bit_generator, np.random.PCG64) for g in gens)
    assert gens[0].bit_generator.state != gens[1].bit_generator.state
    for g, s in zip(gens[3:], range(20)):
        _same_generator(g, seeding.np_random(s)[0])


@pytest.mark.parametrize("bad", [-1, 1.5, np.int64(3), "3"])
def test_np_randoms_bad_seed_is_gymnasiums_error(bad):
    with pytest.raises(error.Error) as want:
        seeding.np_random(bad)
    with pytest.raises(error.Error) as got:
        _seeding.np_randoms(list(range(20)) + [bad])
    assert str(got.value) == str(want.value)


def test_bulk_generator_seed_sequence_behaves_as_gymnasiums():
    """What a user may ask of the generator besides its stream: its seed sequence's entropy, spawned children,
    other state sizes, and a pickled or deep-copied generator (which carries the real SeedSequence)."""
    g, ref = _seeding.np_randoms(range(20))[9], seeding.np_random(9)[0]
    assert g.bit_generator.seed_seq.entropy == ref.bit_generator.seed_seq.entropy == 9
    assert (
        g.bit_generator.seed_seq.generate_state(3).tobytes() == ref.bit_generator.seed_seq.generate_state(3).tobytes()
    )
    for a, b in zip(g.spawn(2), ref.spawn(2)):
        _same_generator(a, b)
    g.random(3), ref.random(3)
    for clone in (pickle.loads(pickle.dumps(g)), copy.deepcopy(g)):
        assert isinstance(clone.bit_generator.seed_seq, np.random.SeedSequence)
        assert clone.bit_generator.seed_seq.n_children_spawned == 2
        _same_generator(clone, copy.deepcopy(ref))


def test_vector_env_generators_are_gymnasiums():
    env = USVPathTrackingVectorEnv(12, scenario="paper-sine")
    env.reset(seed=40)
    for i, g in enumerate(env._rngs):
        _same_generator(g, seeding.np_random(40 + i)[0])


# ---------------------------------------------------------------- the disturbance of each level, built once
def _scenarios():
    out = []
    for name in SCENARIOS:
        out.append((name, {}))
        out.append((name, {"vessel": "cybership2"}))
    return out + [
        ("paper-line", {"disturbance": "sea-state", "sea_state": None}),
        ("paper-sine", {"disturbance": "wind+current"}),
    ]


@pytest.mark.parametrize("name, kw", _scenarios())
def test_cached_disturbances_give_the_rows_a_fresh_build_gives(name, kw):
    """Each row's dp (and path, sea state) equals replaying its generator through the construction the old reset did
    for every row: draw the plant factors, the path, the level, then ``make_disturbance`` anew at that level and
    sample it; then the start and the sensor noise, and nothing more. A cache keyed without the level (or a
    realisation kept for a level that draws) fails, and so does a reset that draws the noise before the start."""
    sc = make_scenario(name, **{"sensor_noise": NOISE, **kw})
    n = 24
    sim = Simulator(sc, n)
    seeds = list(range(300, 300 + n))
    gens = _seeding.np_randoms(seeds)
    sim.reset_rows(range(n), gens)
    vessel = sim.vessel
    lo, hi = sc.sea_state_range
    levels = set()
    for i, s in enumerate(seeds):
        rng = seeding.np_random(s)[0]
        if sc.model_mismatch > 0:
            rng.uniform(-1, 1, 2)
        pp = sim.path.sample(rng, vessel)
        level = sc.sea_state if sc.sea_state is not None else int(rng.integers(lo, hi + 1))
        dist = make_disturbance(
            sc.disturbance, vessel, sea_state=level, paper_amplitudes=sc.scaled_paper_amplitudes(),
            time_scale=sc.scales[2],
        )  # fmt: skip
        dp = dist.sample(rng, vessel)
        levels.add(level)
        assert sim.sea_state[i] == level
        assert sim.pp[i].tobytes() == pp.tobytes()
        assert sim.dp[i].tobytes() == dp.tobytes(), (name, kw, level)
        # then the start (a drawn one: offset, bearing, heading error, speed factor, in that order) and the noise
        if sc.initial_state is None:
            x, y, xd, yd = pp_start = path_eval(sim.pp, i, 0.0)[:4]
            course = math.atan2(yd, xd)
            dist = vessel.length * rng.uniform(*sc.initial_offset)
            bearing = rng.uniform(-math.pi, math.pi)
            psi = course + rng.uniform(-sc.initial_heading_error, sc.initial_heading_error)
            u = math.hypot(xd, yd) * rng.uniform(*sc.initial_speed)
            x0 = np.array([x + dist * math.cos(bearing), y + dist * math.sin(bearing), psi, u, 0.0, 0.0])
            assert sim.state[i].tobytes() == x0.tobytes(), pp_start
        noise = np.asarray(NOISE) * rng.standard_normal(6)
        assert sim.noise[i].tobytes() == noise.tobytes()
        assert gens[i].bit_generator.state == rng.bit_generator.state  # nothing else drawn
    if sc.sea_state is None:
        assert len(levels) > 2  # the rows cover several levels
    lo, hi = (sc.sea_state, sc.sea_state) if sc.sea_state is not None else (lo, hi)
    plan = sim._reset_plan()
    assert sorted(plan.levels) == list(range(lo, hi + 1))
    for level, (dist, fixed) in plan.levels.items():  # every level, drawn by a row or not
        fresh = make_disturbance(
            sc.disturbance, vessel, sea_state=level, paper_amplitudes=sc.scaled_paper_amplitudes(),
            time_scale=sc.scales[2],
        )  # fmt: skip
        want = fresh.sample(np.random.default_rng(9), vessel)
        assert dist.sample(np.random.default_rng(9), vessel).tobytes() == want.tobytes()
        if fixed is not None:
            assert fixed.tobytes() == want.tobytes()


def test_fixed_realisation_only_where_nothing_is_drawn():
    v = make_scenario("paper-sine").vessel_params
    assert fixed_realisation(make_disturbance("paper", v), v) is not None
    assert fixed_realisation(make_disturbance("sea-state", v, sea_state=0), v) is not None
    for spec, level in (("sea-state", 1), ("waves", 3), ("paper+current", 3)):
        assert fixed_realisation(make_disturbance(spec, v, sea_state=level), v) is None


# ---------------------------------------------------------------- the batch equals one reset_row per row
CASES = [
    ("paper-sine", {}),
    ("paper-line", {}),
    ("paper-sine", {"vessel": "cybership2"}),
    ("paper-sine", {"vessel": "otter"}),
    ("paper-sine", {"sensor_noise": NOISE}),
    ("paper-sine", {"initial_state": None}),
    ("robustness", {}),
    ("random", {}),
]


def _per_row(sc, n, rows, seeds, starts):
    """The reference: a fresh simulator, one ``reset_row`` per row with gymnasium's generator of its seed; returns
    it and the generators (as the resets left them)."""
    sim, gens = Simulator(sc, n), {}
    for i in rows:
        opts = None if starts is None else {"initial_state": starts if starts.ndim == 1 else starts[i]}
        gens[i] = seeding.np_random(seeds[i])[0]
        sim.reset_row(int(i), gens[i], opts)
    return sim, gens


def _assert_rows_equal(a: Simulator, b: Simulator, rows) -> None:
    for name in ROW_ARRAYS:
        x, y = getattr(a, name)[rows], getattr(b, name)[rows]
        assert x.tobytes() == y.tobytes(), name
    assert [repr(a.plant[i]) for i in rows] == [repr(b.plant[i]) for i in rows]


@pytest.mark.parametrize("name, kw", CASES)
@pytest.mark.parametrize("which", ["all", "mask", "one", "few"])
@pytest.mark.parametrize("start", ["scenario", "common", "per-row"])
def test_batched_reset_equals_reset_row(name, kw, which, start):
    """``reset_rows`` (through the vector env's reset: all rows, a mask, one row, a few rows; the scenario's start,
    one start for all, a start per row) leaves every row byte for byte as ``reset_row`` of that row alone, including
    its generator's state afterwards. A batch that copied one row's observation to rows whose noise or plant differ,
    or wrote a row's draws out of order, fails."""
    sc = make_scenario(name, **kw)
    n = 3 if name == "random" else 12
    rows = {
        "all": np.arange(n),
        "mask": np.array([0, 2, 3, 7, 8, 9, 11]) % n,
        "one": np.array([n - 2]),
        "few": np.array([1, 2]),
    }[which]
    rows = np.unique(rows)
    mask = np.zeros(n, dtype=bool)
    mask[rows] = True
    starts = {"scenario": None, "common": np.array([30.0, -5.0, 0.1, 1.0, 0.0, 0.0])}.get(start)
    if start == "per-row":
        starts = np.array([30.0, -5.0, 0.1, 1.0, 0.0, 0.0]) + np.arange(n)[:, None] * np.array(
            [0.7, 0.3, 0.01, 0, 0, 0]
        )
    seeds = list(range(70, 70 + n))
    env = USVPathTrackingVectorEnv(n, scenario=sc)
    opts = {} if which == "all" else {"reset_mask": mask}
    if starts is not None:
        opts["initial_state"] = starts
    env.reset(seed=70, options=opts)
    ref, gens = _per_row(sc, n, rows, seeds, starts)
    _assert_rows_equal(env.sim, ref, rows)
    for i in rows:
        _same_generator(env._rngs[i], gens[i])


def test_autoreset_rows_equal_reset_row():
    """The step's autoreset (one call for the rows that ended) equals a reset_row of each from its own generator."""
    n = 6
    for name in ("paper-sine", "random"):
        sc = make_scenario(name, sensor_noise=NOISE)
        env = USVPathTrackingVectorEnv(n, scenario=sc)
        env.reset(seed=3)
        env.step(np.zeros((n, 2)))
        rows = np.array([1, 4])
        gens = [copy.deepcopy(env._rngs[i]) for i in rows]
        ref = copy.deepcopy(env.sim)
        env._reset_rows(rows, env._rngs)
        for i, g in zip(rows, gens):
            ref.reset_row(int(i), g)
        _assert_rows_equal(env.sim, ref, np.arange(n))


def test_preset_start_beyond_lost_distance_changes_no_row():
    """On a path that draws nothing the preset start is checked before any row changes (same message)."""
    env = USVPathTrackingVectorEnv(5, scenario="paper-line", lost_distance=0.5)
    before = {a: getattr(env.sim, a).tobytes() for a in ROW_ARRAYS}
    rngs = list(env._rngs)
    with pytest.raises(ValueError, match=r"initial position error 44.72 m is beyond lost_distance = 0.5 L"):
        env.reset(seed=0)
    assert {a: getattr(env.sim, a).tobytes() for a in ROW_ARRAYS} == before
    assert all(a is b for a, b in zip(env._rngs, rngs))  # no generator reseeded either
    single = gym.make("USVPathTracking-v0", scenario="paper-line", lost_distance=0.5)
    with pytest.raises(ValueError, match=r"initial position error 44.72 m is beyond lost_distance = 0.5 L"):
        single.reset(seed=0)


def test_reset_option_errors_unchanged():
    sim = Simulator(make_scenario("paper-sine"), 2)
    with pytest.raises(ValueError, match=r"^unknown reset option\(s\) \['warp'\]; valid: \['initial_state'\]$"):
        sim.reset_row(0, np.random.default_rng(0), {"warp": 1})
    with pytest.raises(ValueError, match=r"^options\['initial_state'\] must be 6 finite numbers"):
        sim.reset_row(0, np.random.default_rng(0), {"initial_state": [1.0, 2.0]})
    env = USVPathTrackingVectorEnv(2, scenario="paper-sine")
    env.reset(seed=5)
    states = [g.bit_generator.state for g in env._rngs]
    with pytest.raises(ValueError, match=r"^unknown reset option\(s\) \['warp'\]; valid: \['initial_state'\]$"):
        env.reset(seed=0, options={"warp": 1})
    assert [g.bit_generator.state for g in env._rngs] == states  # raised before any generator was reseeded


def test_plan_follows_a_replaced_path_and_checks_start_rows():
    """What a reset reuses is rebuilt when the simulator's path is replaced; a start per row must match the rows."""
    from usv_gym.paths import Line

    sim = Simulator(make_scenario("paper-sine"), 3)
    sim.reset_rows(range(3), _seeding.np_randoms([1, 2, 3]))
    sim.path = Line((0.0, 5.0), (3.0, 0.5))
    sim.reset_rows(range(3), _seeding.np_randoms([1, 2, 3]))
    assert sim.pp[2].tobytes() == sim.path.sample().tobytes()
    with pytest.raises(ValueError, match=r"initial_state must be \(6,\) or \(2, 6\)"):
        sim.reset_rows([0, 1], _seeding.np_randoms([1, 2]), np.zeros((3, 6)))


def test_spline_pack_equals_one_spline_per_axis():
    """The waypoint spline's packed coefficients (both axes in one CubicSpline) equal one spline per axis, the
    construction they replace, on random waypoint sets of 2 to 20 points."""
    from scipy.interpolate import CubicSpline

    from usv_gym.paths import _spline_pack
    from usv_gym.paths._kernel import PP_COEF

    rng = np.random.default_rng(4)
    for _ in range(300):
        pts = np.cumsum(rng.normal(size=(int(rng.integers(2, 21)), 2)) * rng.uniform(0.1, 100.0), axis=0)
        speed = rng.uniform(0.1, 20.0)
        pp = _spline_pack(pts, speed)
        chord = np.hypot(*np.diff(pts, axis=0).T)
        t = np.concatenate([[0.0], np.cumsum(chord)]) / speed
        d0, d1 = (pts[1] - pts[0]) / chord[0] * speed, (pts[-1] - pts[-2]) / chord[-1] * speed
        for axis in range(2):
            c = CubicSpline(t, pts[:, axis], bc_type=((1, d0[axis]), (1, d1[axis]))).c
            for j in range(len(t) - 1):
                o = PP_COEF + (j * 2 + axis) * 4
                np.testing.assert_allclose(pp[o : o + 4], c[::-1, j], rtol=1e-13, atol=1e-13 * np.abs(c[:, j]).max())
