"""The current margin of every path preset on every vessel (usv_gym.paths.feasibility.current_margin).

A preset must be faster everywhere than the current of its vessel's design sea state (mean + 2σ,
``feasibility.design_current``), and its velocity through that current, from any direction, must stay a feasible
sequence of steady turns: otherwise the hull stops in the water somewhere and no yaw-steered controller follows it.
``feasible_sine`` sizes the paper sine that way; these tests check the circle, waypoint and random presets too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_gym.coverage import PATHS, VESSELS, cell_scenario
from usv_gym.paths import Circle, make_path
from usv_gym.paths.feasibility import TAU_SHARE, current_margin, design_current, steady_turn
from usv_gym.scenarios import make_scenario
from usv_gym.vessels import get_vessel

RANDOM_SEEDS = (0, 1, 2, 3)


def _horizon(vessel: str, path: str) -> tuple[float, object]:
    """(horizon [s], scaling) of the coverage matrix's rough cell of (vessel, path): the run the preset must survive."""
    kw = cell_scenario(vessel, path, "rough")
    sc = make_scenario(kw.pop("scenario"), **kw)
    return sc.horizon_s, sc.scaling


def assert_outruns_design_current(vessel, pp: np.ndarray, horizon: float, what: str) -> dict:
    """The check: ``pp`` keeps a positive speed margin over the design current and is feasible through the water."""
    m = current_margin(vessel, pp, horizon)
    assert m["margin"] > 0.0, (
        f"{what}: slowest reference speed {m['U_min']:.4f} m/s <= design current {m['current']:.4f} m/s "
        f"(margin {m['margin']:.4f} m/s): the current stops the hull in the water"
    )
    assert m["feasible"], (
        f"{what}: not a feasible steady turn through a {m['current']:.4f} m/s current (r_max {m['r_max']:.4f} rad/s, "
        f"beta_max {math.degrees(m['beta_max']):.1f} deg, tau_u {m['tau_u_max']:.4g}, tau_r {m['tau_r_max']:.4g})"
    )
    return m


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("vessel", VESSELS)
def test_every_preset_outruns_its_design_current(vessel, path):
    v = get_vessel(vessel)
    horizon, scaling = _horizon(vessel, path)
    seeds = RANDOM_SEEDS if path == "random" else (0,)
    for seed in seeds:
        pp = make_path(path, v, scaling).sample(np.random.default_rng(seed), v)
        m = assert_outruns_design_current(v, pp, horizon, f"{v.name} {path} seed {seed}")
        # the slowest water speed is the current along the slowest point (the worst direction is searched)
        assert m["W_min"] == pytest.approx(m["U_min"] - m["current"], rel=1e-9, abs=1e-12)


def test_a_rigged_slow_preset_fails_the_check():
    # the circle preset (0.6 u_design) on an Otter cruising at 0.2 m/s: 0.12 m/s against its 0.14 m/s design current
    slow = get_vessel("otter").replace(u_design=0.2)
    horizon, _ = _horizon("otter", "circle")
    pp = make_path("circle", slow).sample(None, slow)
    m = current_margin(slow, pp, horizon)
    assert m["calm_feasible"]  # in calm water it is a fine path: only the current makes it fail
    assert m["U_min"] == pytest.approx(0.6 * 0.2) and m["margin"] == pytest.approx(0.12 - design_current(slow))
    assert not m["feasible"] and m["r_max"] == math.inf
    with pytest.raises(AssertionError, match="stops the hull in the water"):
        assert_outruns_design_current(slow, pp, horizon, "rigged otter circle")


def test_a_preset_faster_than_the_current_can_still_turn_too_fast_through_it():
    # a circle of radius R at speed U with the current V along its velocity turns through the water at
    # r U/(U − V) (r = U/R, zero tangential acceleration everywhere): the largest rate over every direction
    otter = get_vessel("otter")
    V = design_current(otter)
    U, R = 0.2, 2.5  # r = 0.08 rad/s: a steady turn well inside the box in calm water
    pp = Circle((0.0, 0.0), radius=R, speed=U).sample()
    m = current_margin(otter, pp, 2.0 * math.pi * R / U)
    assert m["calm_feasible"] and m["margin"] == pytest.approx(U - V)
    assert m["r_max"] == pytest.approx((U / R) * U / (U - V), rel=1e-9)
    # that turn at U − V asks more yaw moment than the feasible share of the box
    _, _, tr = steady_turn(otter, U - V, m["r_max"])
    assert not (abs(tr) <= TAU_SHARE * otter.tau_max[1])
    assert not m["feasible"]
    with pytest.raises(AssertionError, match="not a feasible steady turn"):
        assert_outruns_design_current(otter, pp, 2.0 * math.pi * R / U, "tight otter circle")


def test_no_current_is_the_calm_water_check_and_bad_currents_are_rejected():
    otter = get_vessel("otter")
    pp = make_path("circle", otter).sample(None, otter)
    m = current_margin(otter, pp, 100.0, current=0.0)
    assert m["feasible"] == m["calm_feasible"] is True and m["speed_ratio"] == math.inf
    assert m["margin"] == pytest.approx(0.6 * otter.u_design)
    for bad in (-0.1, math.nan, math.inf, "0.1", True):  # not a speed: a string, a flag
        with pytest.raises(ValueError, match="current"):
            current_margin(otter, pp, 100.0, current=bad)
