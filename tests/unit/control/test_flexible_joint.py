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
    rate = 1.857 * 5000.0 * 5.0 / K  # B x the integral's rate lam_i (theta_d - theta), in B ddtheta_r
    assert abs(early - k * 5000.0 * 5.0 / K * 0.1 - rate) < 0.01
    assert abs(step_stuck_drive(1.0, lam_i=5000.0) - proportional - 20.0) < 1e-9  # clamped at tau_i_max = 20 N.m,
    # where the integral stops and its rate leaves ddtheta_r
    assert abs(step_stuck_drive(1.0, lam_i=5000.0, tau_i_max=8.0) - proportional - 8.0) < 1e-9


def required_motor_motion(jc: AdaptiveJointController, t: float, q_d_measured: float) -> tuple[float, float]:
    """(dtheta_r, ddtheta_r) of ``jc`` at ``t`` on a made-up motion: the link swings, the spring's torque
    varies about a constant tau_r, the motor moves with the spring (theta = q + tau / K, as the torque
    sensor reads it), e_int is the integral of theta_d - theta; q_d is the link angle itself
    (``q_d_measured``) or a reference of its own, with its rates dq_d, ddq_d."""
    m = jc.model
    K, tau_r = 72154.0, 20.0
    q, dq = 0.3 * np.sin(2 * t), 0.6 * np.cos(2 * t)
    tau, dtau = 20 * np.sin(t - 0.05), 20 * np.cos(t - 0.05)
    theta, dtheta = q + tau / K, dq + dtau / K
    spring_part = (tau_r * t + 20 * np.cos(t - 0.05)) / K  # the integral of (tau_r - tau) / K
    if q_d_measured:
        q_d, dq_d, ddq_d, e_int = q, 0.4 * np.cos(1.5 * t), -0.6 * np.sin(1.5 * t), spring_part
    else:
        q_d, dq_d, ddq_d = 0.2 * np.sin(3 * t), 0.6 * np.cos(3 * t), -1.8 * np.sin(3 * t)
        e_int = -0.2 / 3 * np.cos(3 * t) + 0.15 * np.cos(2 * t) + spring_part
    u = {"q": q, "dq": dq, "theta": theta, "dtheta": dtheta, "tau": tau, "q_d": q_d, "dq_d": dq_d, "ddq_d": ddq_d,
         "tau_r": tau_r, "dtau_r": 0.0}
    law = jc._law({"K_hat": np.asarray(jc.values["K_nominal"]), "e_int": e_int},
                  {k: u.get(k, 0.0) for k in m.u_layout.slices}, jc.values)
    return float(law["s"]) + dtheta, float(law["ddth_r"])


def test_the_required_motor_acceleration_is_the_rate_of_the_required_motor_speed():
    """Paper B's V (Eq. 20) needs ddtheta_r = d/dt dtheta_r in B ddtheta_r (Eq. 19). With q_d the measured
    link angle (paper B's arm: the impedance sets the contact behaviour), theta_d moves with dq, not
    with the required speed dq_d: the old law's lam_m (dq_d - dq) cross term made V rise by 0.04 W
    during the collision's push. The integral's rate lam_i (theta_d - theta) belongs there too. Checked
    against a central difference of dtheta_r (tau_r constant: the law neglects its rate / K)."""
    for measured in (1.0, 0.0):
        jc = AdaptiveJointController("jc", PaperBFriction(), external_tau_r=True, mode=0.0, lam_i=5000.0,
                                     tau_i_max=1e9, q_d_measured=measured)
        for t in (0.3, 1.1, 2.0):
            h = 1e-5
            speed = [required_motor_motion(jc, t + d, measured)[0] for d in (h, -h)]
            rate = (speed[0] - speed[1]) / (2 * h)
            assert abs(required_motor_motion(jc, t, measured)[1] - rate) < 1e-6 * max(1.0, abs(rate)), (measured, t)
