"""Reference paths: closed forms, derivative consistency, continuity, cross-track distance, scaling."""

import math

import numpy as np
import pytest

from usv_gym.paths import Circle, RandomPath, Sine, WaypointSpline, feasible_sine, make_path, path_scale
from usv_gym.paths._kernel import NPC, nearest, nearest_cached, path_eval
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, get_vessel


def test_paper_line_and_sine_closed_form():
    line = make_path("paper-line", DJP_MONOHULL)
    sine = make_path("paper-sine", DJP_MONOHULL)
    for t in (0.0, 3.3, 150.0):
        np.testing.assert_allclose(line.reference(t), [10 * t, t, 10, 1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(
            sine.reference(t),
            [t, 100 * math.sin(0.03 * t), 1, 3 * math.cos(0.03 * t), 0, -0.09 * math.sin(0.03 * t)],
            atol=1e-12,
        )


def _paths():
    rng = np.random.default_rng(4)
    rp = RandomPath().sample(rng, DJP_MONOHULL)
    return {
        "circle": Circle(radius=50.0, speed=4.0).sample(),
        "waypoints": make_path("waypoints", DJP_MONOHULL).sample(),
        "random": rp,
        "sine": make_path("paper-sine", DJP_MONOHULL).sample(),
    }


@pytest.mark.parametrize("name", ["circle", "waypoints", "random", "sine"])
def test_derivatives_match_finite_differences(name):
    pp = _paths()[name][None, :]
    h = 1e-4
    for t in np.linspace(0.5, 250.0, 40):
        r = np.array(path_eval(pp, 0, t))
        rp = np.array(path_eval(pp, 0, t + h))
        rm = np.array(path_eval(pp, 0, t - h))
        np.testing.assert_allclose((rp[:2] - rm[:2]) / (2 * h), r[2:4], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose((rp[2:4] - rm[2:4]) / (2 * h), r[4:6], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", ["waypoints", "random"])
def test_spline_is_continuous_at_breakpoints(name):
    from usv_gym.paths._kernel import PP_BREAKS, PP_NSEG

    p = _paths()[name]
    pp = p[None, :]
    n = int(p[PP_NSEG])
    for b in p[PP_BREAKS + 1 : PP_BREAKS + n]:
        lo = np.array(path_eval(pp, 0, b - 1e-9))
        hi = np.array(path_eval(pp, 0, b + 1e-9))
        np.testing.assert_allclose(lo, hi, atol=1e-5)


def test_cross_track_on_line_is_closed_form():
    line = make_path("paper-line", DJP_MONOHULL)
    th = math.atan2(1, 10)
    for x, y in [(40, 20), (100, -30), (500, 60)]:
        assert line.cross_track(x, y) == pytest.approx(-math.sin(th) * x + math.cos(th) * y, abs=1e-9)


def test_cross_track_on_circle_positive_inside_for_ccw():
    c = Circle(center=(5.0, -3.0), radius=40.0, speed=2.0)
    for ang, rad in [(0.3, 35.0), (2.0, 47.0), (-1.0, 40.0)]:
        x, y = 5 + rad * math.cos(ang), -3 + rad * math.sin(ang)
        assert c.cross_track(x, y) == pytest.approx(40.0 - rad, abs=1e-7)


def test_local_nearest_tracks_a_moving_point_on_sine():
    sine = make_path("paper-sine", DJP_MONOHULL).sample()[None, :]
    s = 0.0
    for t in np.arange(0, 300, 0.05):
        x, y = t + 0.5, 100 * math.sin(0.03 * t) - 2.0
        s, d = nearest(sine, 0, x, y, s, 2)
    # the final nearest-point distance agrees with a dense brute-force search
    ts = np.linspace(250, 320, 200001)
    dist = np.min(np.hypot(ts - x, 100 * np.sin(0.03 * ts) - y))
    assert abs(d) == pytest.approx(dist, rel=1e-6)


@pytest.mark.parametrize("name", ["circle", "waypoints", "random", "sine"])
def test_cached_search_equals_the_plain_search_bit_for_bit(name):
    # The step's search reuses the last search's final path evaluation; it must return exactly what a
    # fresh search from the same s returns, along a moving point (and after its cache is emptied).
    pp = _paths()[name][None, :]
    cache = np.full((1, 3 + NPC), np.nan)  # the cache starts at column 3
    s_plain = s_cached = 0.0
    for j, t in enumerate(np.arange(0.0, 200.0, 0.05)):
        x, y = path_eval(pp, 0, t)[:2]
        x, y = x + 3.0 * math.sin(0.1 * t), y - 2.0
        if j == 2000:
            cache[0, 3] = np.nan
        s_plain, d_plain = nearest(pp, 0, x, y, s_plain, 2)
        s_cached, d_cached = nearest_cached(pp, cache, 3, 0, x, y, s_cached, 2)
        assert (s_cached, d_cached) == (s_plain, d_plain)
        assert cache[0, 3] == s_plain and tuple(cache[0, 4:]) == path_eval(pp, 0, s_plain)


def test_the_search_cache_is_emptied_when_a_row_gets_a_new_path():
    from usv_gym.core import SC_PATH, Simulator
    from usv_gym.scenarios import make_scenario

    sim = Simulator(make_scenario("paper-sine", path="random"), 2)
    assert np.isnan(sim.scratch[:, SC_PATH]).all()
    for i in range(2):
        sim.reset_row(i, np.random.default_rng(i))
    sim.step(np.zeros((2, 2)))
    assert np.array_equal(sim.scratch[:, SC_PATH], sim.s_ct)
    sim.reset_row(0, np.random.default_rng(5))
    assert np.isnan(sim.scratch[0, SC_PATH]) and sim.scratch[1, SC_PATH] == sim.s_ct[1]


def test_random_path_seeded_and_bounded_speed():
    a = RandomPath().sample(np.random.default_rng(9), DJP_MONOHULL)
    b = RandomPath().sample(np.random.default_rng(9), DJP_MONOHULL)
    c = RandomPath().sample(np.random.default_rng(10), DJP_MONOHULL)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    pp = a[None, :]
    speeds = [math.hypot(*path_eval(pp, 0, t)[2:4]) for t in np.linspace(0, 400, 400)]
    assert 0.3 * DJP_MONOHULL.u_design < min(speeds) and max(speeds) < 1.3 * DJP_MONOHULL.u_design


def test_paths_scale_with_the_vessel():
    line = make_path("paper-line", CYBERSHIP2)
    ref = line.reference(0.0)
    # speed scaled by U_design ratio (0.3/10), geometry by the length ratio
    assert math.hypot(ref[2], ref[3]) == pytest.approx(math.hypot(10, 1) * 0.03)
    circ = make_path("circle", CYBERSHIP2)
    assert math.hypot(*circ.reference(0.0)[:2]) == pytest.approx(10 * CYBERSHIP2.length)


def test_path_validation():
    with pytest.raises(ValueError, match="radius"):
        Circle(radius=0.0)
    with pytest.raises(ValueError, match="waypoints"):
        WaypointSpline(waypoints=((0, 0),))
    with pytest.raises(ValueError, match="path must be"):
        make_path("spiral", DJP_MONOHULL)
    with pytest.raises(ValueError, match="rng"):
        RandomPath().sample(None, DJP_MONOHULL)


# --- the paper sine against the current of the vessel's design sea state (issue 14) ---------------------------


def _brute_water_turn(U, A, w, V, nt=2001, nth=1801):
    """max over t and current direction θ of the water-relative turn |w × ẇ|/|w|² and min |w| of the sine
    x = U t, y = A sin ωt in a current of speed V (w = ṗ_d − V_c, ẇ = p̈_d), on a plain grid (not the library's)."""
    t = np.linspace(0.0, 2.0 * math.pi / w, nt)[:, None]
    th = np.linspace(0.0, 2.0 * math.pi, nth)[None, :]
    wx, wy = U - V * np.cos(th), A * w * np.cos(w * t) - V * np.sin(th)
    ay = -A * w * w * np.sin(w * t)
    w2 = wx * wx + wy * wy
    return float(np.max(np.abs(wx * ay) / w2)), float(np.sqrt(w2.min()))


def test_path_demand_in_a_current_is_the_closed_form_crest_turn():
    # at a crest (ground speed U, no tangential acceleration) a current V along the velocity leaves U − V through the
    # water and turns it at A ω²/(U − V), the worst of every direction and time (checked on a fine grid)
    from usv_gym.paths.feasibility import path_demand, steady_turn

    otter = get_vessel("otter")
    U, A, w, V = 0.3, 6.25, 0.0384, 0.14
    d = path_demand(otter, Sine(U, A, w).sample(), 2.0 * math.pi / w, 257, current=V)
    r_brute, w_brute = _brute_water_turn(U, A, w, V)
    assert r_brute == pytest.approx(A * w * w / (U - V), rel=1e-6) and w_brute == pytest.approx(U - V, abs=1e-9)
    assert d["W_min"] == pytest.approx(U - V, rel=1e-12) and d["r_max"] == pytest.approx(r_brute, rel=1e-9)
    assert d["W_max"] == pytest.approx(math.hypot(U, A * w) + V, rel=1e-12)  # the current against the fastest point
    _, _, tr = steady_turn(otter, U - V, A * w * w / (U - V))
    assert d["tau_r_max"] >= abs(tr) * (1.0 - 1e-9) and d["tau_r_max"] == pytest.approx(abs(tr), rel=0.02)
    # no current: the calm-water demand, unchanged (the ground speed and yaw rate)
    calm = path_demand(otter, Sine(U, A, w).sample(), 2.0 * math.pi / w, 257)
    assert calm["W_min"] == calm["U_min"] == pytest.approx(U) and calm["r_max"] == pytest.approx(A * w * w / U)
    assert calm == path_demand(otter, Sine(U, A, w).sample(), 2.0 * math.pi / w, 257, current=0.0)


def test_a_current_as_fast_as_the_slowest_point_stops_the_hull_in_the_water():
    from usv_gym.paths.feasibility import path_demand

    otter = get_vessel("otter")
    pp, T = Sine(0.08, 5.952, 0.0384).sample(), 2.0 * math.pi / 0.0384  # the Otter's preset before the rule
    assert path_demand(otter, pp, T, 257)["feasible"]  # feasible in calm water ...
    for V in (0.08, 0.1, 0.14):  # ... but not in a current ≥ its crest speed, nor one between crest and fastest speed
        d = path_demand(otter, pp, T, 257, current=V)
        assert not d["feasible"] and d["W_min"] == 0.0 and math.isinf(d["r_max"])
    # a current slower than the crests: no stop, a feasibility decided by the turn
    assert path_demand(otter, pp, T, 257, current=0.01)["W_min"] == pytest.approx(0.07)
    with pytest.raises(ValueError, match="current"):
        path_demand(otter, pp, T, 257, current=-0.1)
    with pytest.raises(ValueError, match="current"):
        path_demand(otter, pp, T, 257, current=math.nan)


def test_design_current_is_the_design_sea_state_current_at_the_vessel_scale():
    from usv_gym import coverage
    from usv_gym.disturbances import design_sea_state
    from usv_gym.paths.feasibility import design_current

    # one definition: the coverage matrix's rough column is the paths' design sea state
    assert all(coverage.rough_sea_state(n) == design_sea_state(n) for n in coverage.VESSELS)
    assert design_sea_state("otter") == 2 and design_sea_state("cybership2") == design_sea_state("paper") == 3
    # docs/physics.md §6: 0.1 m/s in sea state 2, 0.2 m/s in sea state 3, σ = 0.2 V_c; speeds × √λ for a model
    assert design_current("otter") == pytest.approx(0.1 + 2.0 * 0.02, rel=1e-12)
    assert design_current("paper") == pytest.approx(0.2 + 2.0 * 0.04, rel=1e-12)
    cs2 = get_vessel("cybership2")
    assert design_current(cs2) == pytest.approx((0.2 + 2.0 * 0.04) * math.sqrt(cs2.scale), rel=1e-12)


@pytest.mark.parametrize("name", ["paper", "cybership2", "otter"])
def test_the_preset_sine_outruns_the_design_current(name):
    # the slowest point of every vessel's paper sine (its crests, at the x-speed) is faster than the current of the
    # vessel's design sea state, and its velocity through the water is a feasible steady turn in every direction.
    # Fails on the old preset: the Otter's crests at 0.08 m/s against 0.14 m/s.
    from usv_gym.paths.feasibility import design_current, path_demand

    v = get_vessel(name)
    sine = make_path("paper-sine", v)
    (A, w, _) = sine.y_terms[0]
    V = design_current(v)
    assert sine.vx > V
    d = path_demand(v, sine.sample(), 2.0 * math.pi / w, 257, current=V)
    assert d["feasible"] and d["W_min"] == pytest.approx(sine.vx - V)


def test_the_otter_sine_is_the_slowest_feasible_one_with_the_paper_amplitude():
    # the Otter (minimum phase, calm-feasible) keeps the paper's sine scaled to it (amplitude 100 m × L/32, period
    # 2π/0.03 s × the time scale) and is only made faster, to the lowest x-speed feasible in the design current
    from usv_gym.paths.feasibility import design_current, path_demand

    otter = get_vessel("otter")
    raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(otter))
    sine = make_path("paper-sine", otter)
    (A, w, _), (A0, w0, _) = sine.y_terms[0], raw.y_terms[0]
    assert A == A0 == pytest.approx(100.0 * otter.length / 32.0) and w == w0
    V, T = design_current(otter), 2.0 * math.pi / w

    def feasible(U):
        return path_demand(otter, Sine(U, A, w).sample(), T, 257, current=V)["feasible"]

    assert feasible(sine.vx) and not feasible(sine.vx * (1.0 - 1e-4))
    # in calm water alone (current=0) the old preset: the x-speed kept, the amplitude flattened to fit the yaw box
    assert feasible_sine(otter, raw.vx, A0, w0, current=0.0) == pytest.approx((raw.vx, 5.952), abs=1e-3)
    with pytest.raises(ValueError, match="current"):
        feasible_sine(otter, raw.vx, A0, w0, current=-1.0)


def test_the_current_changes_no_sine_that_already_outruns_it():
    # the paper vessel's and CyberShip II's sines are feasible through the water as they are: the calm-water rule's
    # result, bit for bit (results/paper and the CyberShip II cells reproduced)
    for name in ("paper", "cybership2"):
        v = get_vessel(name)
        raw = Sine(1.0, 100.0, 0.03).scaled(*path_scale(v))
        (A, w, _) = raw.y_terms[0]
        assert feasible_sine(v, raw.vx, A, w) == feasible_sine(v, raw.vx, A, w, current=0.0)
    assert make_path("paper-sine", get_vessel("paper")) == Sine(1.0, 100.0, 0.03)


def _newton_with_square_roots(pp, px, py, s, iters, taken=None):
    """The local search as first written (paths._kernel._newton before the squared tests), in plain Python: the
    step limited to (|e| + 1e-9)/|ṙ| and the exit when |step|·|ṙ| < 1e-10, both with their square roots.
    ``taken`` (a dict) counts the limits that bound and the exits taken."""
    taken = {} if taken is None else taken
    r = path_eval(pp, 0, s)
    for _ in range(iters):
        xd, yd, dx, dy, ddx, ddy = r
        ex, ey = xd - px, yd - py
        g = ex * dx + ey * dy
        v2 = dx * dx + dy * dy
        h = v2 + ex * ddx + ey * ddy
        if v2 < 1e-300:
            break
        step = -g / h if h > 0.25 * v2 else -g / v2
        lim = (math.sqrt(ex * ex + ey * ey) + 1e-9) / math.sqrt(v2)
        taken["limit"] = taken.get("limit", 0) + (abs(step) > lim)
        step = min(max(step, -lim), lim)
        s = max(s + step, 0.0)
        r = path_eval(pp, 0, s)
        if abs(step) * math.sqrt(v2) < 1e-10:
            taken["exit"] = taken.get("exit", 0) + 1
            break
    ex, ey = px - r[0], py - r[1]
    d = math.sqrt(ex * ex + ey * ey)
    return s, (d if r[2] * ey - r[3] * ex >= 0.0 else -d)


@pytest.mark.parametrize("name", ["circle", "waypoints", "random", "sine"])
def test_the_search_decides_its_limit_and_exit_as_the_square_roots_would(name):
    # The kernel decides |step| ≤ lim and the exit test on squares when they are clear by a margin: the same
    # numbers as the square roots, near the path (the exit taken), far from it (the limit active) and on it.
    pp = _paths()[name][None, :]
    rng = np.random.default_rng(7)
    taken = {}
    for _ in range(600):
        t = rng.uniform(0.0, 150.0)
        x, y = path_eval(pp, 0, t)[:2]
        scale = rng.choice([0.0, 1e-9, 0.5, 5.0, 200.0])
        px, py = x + scale * rng.standard_normal(), y + scale * rng.standard_normal()
        s0 = max(t + rng.choice([0.0, 1.0, 30.0]) * rng.standard_normal(), 0.0)
        for iters in (1, 2, 20):
            assert nearest(pp, 0, px, py, s0, iters) == _newton_with_square_roots(pp, px, py, s0, iters, taken)
    assert taken["limit"] > 50 and taken["exit"] > 50, taken  # both branches exercised
