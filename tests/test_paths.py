"""Reference paths: closed forms, derivative consistency, continuity, cross-track distance, scaling."""

import math

import numpy as np
import pytest

from usv_gym.paths import Circle, RandomPath, WaypointSpline, make_path
from usv_gym.paths._kernel import NPC, nearest, nearest_cached, path_eval
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL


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
