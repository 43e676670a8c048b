"""usv_gym.metrics: each metric against a closed-form value (docs/control_design.md §5)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from usv_gym import metrics as M


def test_rmse_and_rms():
    assert M.rmse([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    assert M.rms(np.full(10, -2.0)) == pytest.approx(2.0)
    with pytest.raises(ValueError):
        M.rmse([])


def test_iae_rectangle_rule():
    assert M.iae(np.ones(200), 0.05) == pytest.approx(10.0)
    assert M.iae([-1.0, 1.0], 0.5) == pytest.approx(1.0)  # absolute value
    with pytest.raises(ValueError, match="dt"):
        M.iae([1.0], 0.0)


def test_convergence_time_cases():
    t = np.arange(0.0, 10.01, 0.5)
    e = np.maximum(10.0 - 2.0 * t, 0.1)  # drops below 1 m for t > 4.5 s and stays
    assert M.convergence_time(t, e, 1.0) == pytest.approx(5.0)
    e2 = e.copy()
    e2[15] = 3.0  # a late excursion resets the clock
    assert M.convergence_time(t, e2, 1.0) == pytest.approx(t[16])
    assert math.isinf(M.convergence_time(t, np.full_like(t, 2.0), 1.0))  # never
    e3 = e.copy()
    e3[-1] = 1.5  # above at the very end
    assert math.isinf(M.convergence_time(t, e3, 1.0))
    assert M.convergence_time(t, np.full_like(t, 0.1), 1.0) == 0.0  # converged from the start
    e4 = e.copy()
    e4[12] = np.nan  # NaN is not "below the threshold"
    assert M.convergence_time(t, e4, 1.0) == pytest.approx(t[13])


def test_chattering_index_square_wave():
    # τ alternates between ±τ_max every step for 10 s at dt = 0.05: each step traverses 2 τ_max
    k = 200
    tau = np.column_stack([np.where(np.arange(k) % 2 == 0, 1.0, -1.0) * 3e5, np.full(k, 5e5)])
    ci = M.chattering_index(tau, (3e5, 2e6), duration=10.0)
    assert ci[0] == pytest.approx(2.0 * (k - 1) / 10.0)
    assert ci[1] == 0.0  # constant channel
    with pytest.raises(ValueError):
        M.chattering_index(tau, (3e5,), 10.0)


def test_control_effort():
    tau = np.array([[1.0, -2.0], [-3.0, 4.0]])
    np.testing.assert_allclose(M.control_effort(tau), [2.0, 3.0])


def test_summarize_keys_and_windows():
    dt = 0.05
    t = np.arange(0, 4001) * dt  # 200 s
    e = np.where(t < 100.0, 10.0, 0.5)
    xte = np.where(t < 100.0, 5.0, -0.2)
    tau = np.column_stack([np.full(4000, 2e5), np.zeros(4000)])
    tr = SimpleNamespace(
        t=t, position_error=e, cross_track_error=xte, tau=tau, tau_max=(3e5, 2e6), dt=dt, steady_from=100.0
    )
    m = M.summarize(tr)
    assert set(m) == set(M.METRIC_NAMES)
    assert m["rmse_ss"] == pytest.approx(0.5)
    assert m["xte_ss"] == pytest.approx(0.2)
    assert m["iae_ss"] == pytest.approx(0.5 * 100.0)
    assert m["iae"] == pytest.approx(10.0 * 100.0 + 0.5 * 100.0)
    assert m["rmse"] == pytest.approx(math.sqrt((2000 * 100.0 + 2001 * 0.25) / 4001))
    assert m["t_conv"] == pytest.approx(100.0)
    assert m["chattering_u"] == 0.0 and m["chattering_r"] == 0.0
    assert m["effort_u"] == pytest.approx(2e5)
    # an explicit steady window overrides the trajectory's own
    assert M.summarize(tr, steady_from=0.0)["rmse_ss"] == pytest.approx(m["rmse"])
    # a coarser threshold converges earlier
    assert M.summarize(tr, threshold=20.0)["t_conv"] == 0.0
    with pytest.raises(ValueError, match="steady_from"):
        M.steady_mask(t, 500.0)  # the bare mask still refuses an empty window


def test_episode_lost_before_the_steady_window_gives_nan_steady_metrics():
    """A lost episode is a result (issue 11 item 2): no exception, NaN steady metrics, the rest over what exists."""
    dt = 0.05
    t = np.arange(0, 201) * dt  # ended (lost) at 10 s, before steady_from = 100 s
    e = 2.0 + t  # diverging
    xte = 0.5 * e
    tau = np.column_stack([np.where(np.arange(200) % 2, 3e5, -3e5), np.full(200, 1e6)])
    tr = SimpleNamespace(
        t=t, position_error=e, cross_track_error=xte, tau=tau, tau_max=(3e5, 2e6), dt=dt, steady_from=100.0
    )
    m = M.summarize(tr)
    assert set(m) == set(M.METRIC_NAMES)
    for k in M.STEADY_METRICS:
        assert math.isnan(m[k]), k
    others = [k for k in M.METRIC_NAMES if k not in M.STEADY_METRICS]
    assert all(not math.isnan(m[k]) for k in others)
    assert m["rmse"] == pytest.approx(math.sqrt(np.mean(e**2)))
    assert m["iae"] == pytest.approx(np.sum(e[:-1]) * dt)
    assert math.isinf(m["t_conv"])
    assert m["chattering_u"] == pytest.approx(199 * 2.0 / 10.0)  # 199 full-range reversals of 2 τmax over 10 s
    # lost after steady_from: the steady window is what exists of it, divergence included
    m2 = M.summarize(tr, steady_from=5.0)
    assert m2["rmse_ss"] == pytest.approx(math.sqrt(np.mean(e[t >= 5.0 - 1e-9] ** 2)))
