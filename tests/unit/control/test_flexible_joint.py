"""The flexible-joint controller of paper B Eq. 18-19: its torque-error integral and anti-windup."""

import numpy as np
from jointsim.components.control.flexible_joint import AdaptiveJointController
from jointsim.components.physics.friction import PaperBFriction


def step_stuck_drive(seconds: float, **params) -> float:
    """tau_m after ``seconds`` with the drive stuck (no motion) and 5 N.m of torque asked but not seen."""
    jc = AdaptiveJointController("jc", PaperBFriction(), external_tau_r=True, mode=0.0, **params)
    m = jc.model
    p, x = jc.parameter_vector, jc.state_start()
    u = np.zeros(m.u_layout.size)
    u[m.u_layout.slices["tau_r"]] = 5.0  # q, dq, theta, dtheta, tau (= 0) and the references stay 0
    for _ in range(int(round(seconds / jc.sample_period))):
        x = np.asarray(m.dyn(0.0, x, u, p)).ravel()
    return float(np.asarray(m.out(0.0, x, u, p)).ravel()[m.y_layout.slices["tau_m"]][0])


def test_integral_pushes_a_stuck_drive_until_its_clamp():
    K, k, lam_m = 72154.0, 150.0, 60.0
    proportional = 5.0 + k * lam_m * 5.0 / K  # Eq. 19 with theta = q + tau / K
    assert abs(step_stuck_drive(1.0) - proportional) < 1e-9  # Eq. 19 as printed (no integral): the error stays
    early = step_stuck_drive(0.1, lam_i=5000.0) - proportional  # k lam_i (5 / K) t = 5.2 N.m at 0.1 s
    assert abs(early - k * 5000.0 * 5.0 / K * 0.1) < 0.01
    assert abs(step_stuck_drive(1.0, lam_i=5000.0) - proportional - 20.0) < 1e-9  # clamped at tau_i_max = 20 N.m
    assert abs(step_stuck_drive(1.0, lam_i=5000.0, tau_i_max=8.0) - proportional - 8.0) < 1e-9
