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


def test_energy_entering_as_a_stated_input_is_credited_and_a_sample_jump_at_a_window_edge_tolerated():
    """judge's ``input_j``: a step of 0.01 J entering at 1 s (a required torque's step storing energy in
    a joint's spring) holds only when it is credited; ``edge_j``: a held reference's jump of 1e-6 J every
    3 records, whose feedforward follows it over the next period, is cut by a window ending between
    them, and tolerated only as an edge."""
    t = np.arange(0.0, 2.0, 1e-3)
    bound = np.zeros(len(t))
    hold = np.full(len(t), 1e-9)
    step = np.where(t >= 1.0, 0.01, 0.0)
    entering = np.diff(step, prepend=0.0)
    assert not judge(t, step, bound, hold).holds
    assert judge(t, step, bound, hold, input_j=entering).holds
    saw = 1e-6 * ((np.arange(len(t)) % 3) == 0) - 1e-6 / 3  # a jump every 3 records, paid back in between
    V = np.cumsum(saw)
    assert not judge(t, V, bound, hold).holds
    assert judge(t, V, bound, hold, edge_j=np.full(len(t), 1e-6)).holds


def test_a_run_at_rest_is_judged_above_the_rounding_of_its_records(monkeypatch):
    """judge: where every power and hold term is zero (collision with no friction compensation, at rest
    on the table at 12 s) V still moves by ~1e-13 J, its integration and rounding; RESOLUTION (1e-9 of
    V's largest value) is the floor below which a window's energy is not a verdict."""
    import jointsim.analysis.vdc_stability as vs

    t = np.arange(0.0, 1.0, 1e-3)
    zeros = np.zeros(len(t))
    V = 0.044 + 1e-13 * np.sin(40 * t)
    assert judge(t, V, zeros, zeros).holds
    assert not judge(t, V + 1e-7 * t, zeros, zeros).holds  # 0.1 uW created: above the floor (8.8 nW here)
    monkeypatch.setattr(vs, "RESOLUTION", 0.0)
    assert not judge(t, V, zeros, zeros).holds
