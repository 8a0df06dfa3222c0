"""simulate(snapshot_times=...): the complete engine state at chosen times of one run, each equal to
the final state of a run that ends there (so one run serves several operating points)."""

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.experiments import arm_free_swing


def test_each_snapshot_is_the_final_state_of_a_run_ending_there():
    d = arm_free_swing.build()
    times = (0.01, 0.03, 0.05)
    run = d.simulate(t_end=0.05, snapshot_times=times)
    assert sorted(run.snapshots) == list(times)
    for t in times:
        assert np.array_equal(run.snapshots[t], d.simulate(t_end=t).final_state), t
    assert np.array_equal(run.snapshots[0.05], run.final_state)


def test_snapshot_times_off_the_grid_or_outside_the_run_are_refused():
    d = arm_free_swing.build()
    for bad in (0.0101, 0.06, 0.0):
        with pytest.raises(ModelError, match="snapshot time"):
            d.simulate(t_end=0.05, snapshot_times=(bad,))
    with pytest.raises(ModelError, match="needs the compiled engine"):
        d.simulate(t_end=0.05, engine="stepwise", snapshot_times=(0.01,))



def test_analysis_states_come_from_one_compiled_run():
    from jointsim.analysis.report import _states_at

    d = arm_free_swing.build()
    states = _states_at(d, [0.01, 0.03], native=False)
    for t in (0.01, 0.03):
        assert np.array_equal(states[t], d.simulate(t_end=t).final_state), t
