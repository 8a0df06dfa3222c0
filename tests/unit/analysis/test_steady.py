"""analysis.steady: a steady value only once the signal has settled, with the evidence."""

import numpy as np
import pytest
from jointsim.analysis.steady import steady_state

T = np.arange(0.0, 2.5, 1e-3)


def test_a_decaying_response_settles_at_its_level():
    y = 10.0 + 5.0 * np.exp(-T / 0.1) * np.cos(2 * np.pi * 30 * T)
    s = steady_state(T, y, 0.0)
    assert s.settled and s.value == pytest.approx(10.0, abs=0.05) and s.reason == ""
    assert 0.2 < s.since_s < 0.5  # 5 exp(-t/0.1) < 0.5 from t = 0.23 s


def test_sustained_ripple_on_the_mean_is_not_steady():
    """Issue 15 item 3: 13.7 N of ripple on a 7.6 N mean passed the old late-vs-mid ripple test."""
    y = 7.6 + 6.85 * np.sin(2 * np.pi * 80 * T)
    s = steady_state(T, y, 0.0)
    assert not s.settled and np.isnan(s.value)
    assert s.ripple == pytest.approx(13.7, rel=0.01) and "outside" in s.reason


def test_a_climbing_force_is_not_steady_and_reports_its_drift():
    """Issue 15 item 1: 11.8 N at 1 s, 15.8 N at 2.5 s: a trend, not a steady force."""
    y = 11.8 + (15.8 - 11.8) / 1.5 * (T - 1.0)
    s = steady_state(T, y, 1.0)
    assert not s.settled and np.isnan(s.value)
    assert s.drift_per_s == pytest.approx(2.667, rel=1e-3)


def test_a_slow_trend_inside_the_band_is_still_a_trend():
    y = 10.0 + 0.4 * T  # 1 N over the run: inside +-5 % of 10.5 N for the last 0.5 s, but moving
    s = steady_state(T, y, 0.0, min_window=0.5)
    assert not s.settled and "drifting" in s.reason


def test_too_short_and_not_finite_are_said():
    assert "shorter" in steady_state(T, np.ones_like(T), 2.3).reason
    y = np.ones_like(T)
    y[2000:] = np.nan
    assert "not finite" in steady_state(T, y, 0.0).reason


def test_a_slow_approach_inside_the_band_settles_where_it_turns_flat():
    """The held push force of paper B 6.4: 9.5 N rising to 10.1 N inside the +-10 % band over 2 s, then
    flat for 3 s. Settled from where the rest is flat, at the flat level; a creep at the same rate all
    the way (no flat end) stays a trend however late one starts."""
    t = np.arange(20.0, 25.0, 1e-3)
    y = np.where(t < 22.0, 9.5 + 0.3 * (t - 20.0), 10.1)
    s = steady_state(t, y, 20.0, rel_band=0.1, min_window=2.0)
    assert s.settled and 20.5 < s.since_s <= 22.0 and s.value == pytest.approx(10.1, abs=0.1)
    creep = steady_state(t, 9.5 + 0.12 * (t - 20.0), 20.0, rel_band=0.1, min_window=2.0)
    assert not creep.settled and "drifting" in creep.reason

