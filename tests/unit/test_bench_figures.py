"""The bench's accuracy gate of the real-time configuration cannot pass on a figure it did not reach."""

import math

from jointsim.bench import ACCURACY_FIGURES, tab4_deviation


def test_a_figure_the_fast_run_does_not_reach_fails_the_gate():
    reference = {k: 1.0 for k in ACCURACY_FIGURES}
    fast = {k: 1.01 for k in ACCURACY_FIGURES}
    dev, worst = tab4_deviation(fast, reference)
    assert math.isclose(dev, 0.01, rel_tol=1e-9)
    fast["push_force_n"] = float("nan")  # not settled in the fast run: was skipped, since NaN never wins max()
    assert tab4_deviation(fast, reference) == (float("inf"), "push_force_n")
    reference["push_force_n"] = float("nan")  # reached by neither run (a short run): not compared
    assert tab4_deviation(fast, reference)[0] < 0.02
