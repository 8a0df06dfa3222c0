"""The hand-written numpy + scipy baseline of issue 9 integrates the same closed loop as jointsim."""

import numpy as np
from jointsim.benchmarks import joint_torque_solve_ivp as baseline
from jointsim.experiments import joint_torque


def test_baseline_and_compiled_engine_give_the_same_trajectories():
    t_end = 0.03  # the 20 N.m step at 10 ms and its transient
    b = baseline.simulate(t_end)
    r = joint_torque.build(**{"joint/tsens.noise": 0.0}).simulate(t_end=t_end, output_step=50e-6)
    assert np.allclose(r.time, b["t"], atol=1e-12)
    assert np.ptp(b["tau"]) > 20.0  # the step really happened
    for ours, theirs, tol in (("joint.tau", "tau", 1e-4), ("joint.tau_meas", "tau_meas", 1e-4),
                              ("joint/motor.i_q", "i_q", 1e-4), ("link.w", "w", 1e-6)):
        assert np.max(np.abs(r[ours] - b[theirs])) < tol, ours


def test_baseline_reads_si_parameters_from_the_toml():
    p = baseline.load()
    assert p.K == 72154.0 and abs(p.L - 0.575e-3) < 1e-12 and abs(p.kt - 0.1018) < 1e-12
