"""analysis.vdc_stability: paper B Eq. 20-23's bound judged over windows of records."""

import numpy as np
import pytest
from jointsim.analysis.vdc_stability import judge


def test_energy_created_beyond_the_bound_breaks_it_and_says_where():
    """analysis.vdc_stability.judge: V that follows the integral of its bound holds; 0.5 W more over
    0.2 s from 1 s does not, and the worst window is there."""
    t = np.arange(0.0, 2.0, 1e-3)
    bound = -0.1 * np.sin(3 * t) ** 2
    V = 1.0 + np.concatenate([[0.0], np.cumsum(0.5 * (bound[1:] + bound[:-1]) * np.diff(t))])
    hold = np.full(len(t), 1e-7)
    assert judge(t, V, bound, hold).holds
    broken = judge(t, V + 0.5 * np.clip(t - 1.0, 0.0, 0.2), bound, hold)
    assert not broken.holds and broken.worst_excess_w == pytest.approx(0.5, rel=0.05) and 0.99 <= broken.at_s <= 1.2
