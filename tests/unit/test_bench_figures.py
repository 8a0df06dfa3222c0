"""The bench's accuracy gate of the real-time configuration: it cannot pass on a figure it did not reach, and
allows a figure no more than the tolerance or the experiment's own RK4 runs' distance from a fine RK4 run."""

import math

from jointsim.bench import ACCURACY_FIGURES, ACCURACY_TOLERANCE, accuracy_gate, tab4_deviation


def test_a_figure_the_fast_run_does_not_reach_fails_the_gate():
    reference = {k: 1.0 for k in ACCURACY_FIGURES}
    fast = {k: 1.01 for k in ACCURACY_FIGURES}
    dev, worst = tab4_deviation(fast, reference)
    assert math.isclose(dev, 0.01, rel_tol=1e-9)
    fast["push_force_n"] = float("nan")  # not settled in the fast run: was skipped, since NaN never wins max()
    assert tab4_deviation(fast, reference) == (float("inf"), "push_force_n")
    reference["push_force_n"] = float("nan")  # reached by neither run (a short run): not compared
    assert tab4_deviation(fast, reference)[0] < 0.02


def test_the_gate_allows_a_figure_as_far_as_the_own_rk4_runs_land_and_no_farther():
    fine = {k: 1.0 for k in ACCURACY_FIGURES}
    default = dict(fine, response_time_s=1.13)  # the RK4 run at its step: 13 % from RK4 at half the step
    reseeded = dict(fine, response_time_s=0.95, force_overshoot=1.07)  # another sensor-noise seed
    fast = dict(fine, response_time_s=0.9)
    gate = accuracy_gate(fast, [default, reseeded], fine)
    assert gate["passed"] and gate["figure"] == "response_time_s" and math.isclose(gate["allowed"], 0.13)
    fast["response_time_s"] = 0.86  # farther from the fine run than any own run is
    assert not accuracy_gate(fast, [default, reseeded], fine)["passed"]
    fast = dict(fine, force_overshoot=1.065)  # within what the other seed moves it
    assert accuracy_gate(fast, [default, reseeded], fine)["passed"]
    assert not accuracy_gate(fast, [default], fine)["passed"]  # without that seed: only the 5 %
    fast = dict(fine, peak_force_n=1 + 1.2 * ACCURACY_TOLERANCE)  # elsewhere the tolerance holds
    gate = accuracy_gate(fast, [default, reseeded], fine)
    assert not gate["passed"] and gate["figure"] == "peak_force_n"
    fast = dict(fine, push_force_n=float("nan"))  # not settled in the fast run, settled in the RK4 runs
    assert not accuracy_gate(fast, [default, reseeded], fine)["passed"]


def test_an_own_run_that_does_not_reach_a_figure_does_not_widen_its_allowance():
    """A re-seeded RK4 run whose push force did not settle (NaN) made that figure's allowance infinite,
    so any fast run passed on it: the gate let semi-implicit Euler through on the new collision scenario."""
    fine = {k: 1.0 for k in ACCURACY_FIGURES}
    unsettled = dict(fine, push_force_n=float("nan"))
    fast = dict(fine, push_force_n=1.5)  # 50 % off the fine run
    gate = accuracy_gate(fast, [fine, unsettled], fine)
    assert not gate["passed"] and gate["figure"] == "push_force_n" and gate["allowed"] == ACCURACY_TOLERANCE
