"""Step-response metrics (overshoot, settling time, steady error, RMS tracking error): checked
against python-control's step_info on a simulated response, and refused when y has not settled."""

import control
import numpy as np
import pytest
from jointsim.analysis.step_response import step_response
from jointsim.experiments import rotor_pd


@pytest.fixture(scope="module")
def response():
    return rotor_pd.build().simulate(t_end=4.0)


def test_metrics_agree_with_python_control_step_info(response):
    r = response
    sr = step_response(r.time, r["plant.phi"], r["ref.y"])
    k = int(np.flatnonzero(r["ref.y"] != r["ref.y"][0])[0])  # the reference steps at 0.1 s
    info = control.step_info(r["plant.phi"][k:], T=r.time[k:] - r.time[k], SettlingTimeThreshold=0.02)
    assert sr.settled and sr.note == ""
    assert sr.overshoot_pct == pytest.approx(info["Overshoot"], rel=1e-6)
    assert sr.settling_time_s == pytest.approx(info["SettlingTime"], abs=1e-9)
    # P action against the rotor's spring (k = 1, kp = 2): the level is kp / (kp + k) of the step
    assert sr.steady_error == pytest.approx(1.0 - info["SteadyStateValue"], abs=1e-6)
    assert sr.steady_error == pytest.approx(1 / 3, rel=1e-3)
    e = r["ref.y"][k:] - r["plant.phi"][k:]
    assert sr.rms_error == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-2)


def test_an_unsettled_response_has_no_settling_figures(response):
    r = response
    short = r.time <= 0.25  # still ringing: the peak is at 0.19 s
    sr = step_response(r.time[short], r["plant.phi"][short], r["ref.y"][short])
    assert not sr.settled and "not settled" in sr.note
    assert np.isnan(sr.overshoot_pct) and np.isnan(sr.settling_time_s) and np.isnan(sr.steady_error)
    assert np.isfinite(sr.rms_error)
    cols = sr.columns("plant.phi")
    assert cols["plant.phi.settled"] == 0 and set(cols) == {
        "plant.phi.overshoot_pct", "plant.phi.settling_time_s", "plant.phi.steady_error", "plant.phi.rms_error",
        "plant.phi.settled"}


def test_a_response_that_never_moves_says_so():
    t = np.linspace(0, 1, 101)
    sr = step_response(t, np.zeros_like(t), (t > 0.1).astype(float))
    assert not sr.settled and "does not move" in sr.note and sr.rms_error > 0.9
