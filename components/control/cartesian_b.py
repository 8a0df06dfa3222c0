"""Paper B's Cartesian impedance controllers in task coordinates, x = [x, y, z, Ry] for the 4-DOF
arm (Tab. 3) and the tool pose [x, y, z, roll, pitch, yaw] for a URDF arm: VDC (Eq. 7-11),
classical (Eq. 6, with Lambda and mu) and the curtailed classical law of the experiment (without
Lambda and mu). Target impedance (Eq. 1)
with dx = x - x_d: the robot's tip force is F_imp = -D ddx - K dx.

Required motion (Eq. 7, in task space): dx_r = dx_d - lam dx, ddx_r = ddx_d - lam d(dx), mapped
to joints with the task Jacobian: dq_r = J^-1 dx_r, ddq_r = J^-1 (ddx_r - dJ dq_r) (least-norm
for a redundant arm). Outputs the
required joint torque ``tau_r`` and the joint references ``q_d, dq_d, ddq_d`` (q_d by one Newton
step of inverse kinematics per sample) and the required joint motion ``dq_r, ddq_r``. The joint
controllers (Eq. 18-19) realise tau_r around the measured link angle: theta_d = q + tau_r / K with
the required rates, so the impedance, not a joint position loop, sets the contact behaviour."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, ModelError, Parameter, SymDict
from jointsim.components.physics.serial_arm import SerialArm
from jointsim.components.ports import Quantity

from .impedance import TaskPosition, TaskVelocity, sized_parameters, solve, spd_parameter
from .vdc import VDCChain

TaskAcceleration = Quantity("TaskAcceleration", "m/s2|rad/s2", 4)
DEG = np.pi / 180
# paper B Tab. 3: x, y, z stiffness 1300 N/m, damping 10 N s/m; Ry 5 N m/deg, 1 N m s/deg
K_PAPER_B = np.diag([1300.0, 1300.0, 1300.0, 5.0 / DEG]).tolist()
D_PAPER_B = np.diag([10.0, 10.0, 10.0, 1.0 / DEG]).tolist()
LAWS = ("vdc", "classical", "curtailed")


class CartesianImpedanceB(Block):
    cartesian_period = 200e-6  # 5 kHz (paper B Tab. 4)

    def __init__(self, name: str, arm: SerialArm, law: str = "vdc", **params: Any) -> None:
        if law not in LAWS:
            raise ModelError(f"block {name}: law '{law}' must be one of {', '.join(LAWS)}")
        self.arm, self.law = arm, law
        self.m = arm.task_size
        self.vdc = VDCChain.of(arm)
        self.parameters = (
            spd_parameter("K", K_PAPER_B, "N/m|N.m/rad", "target stiffness (paper B Tab. 3)"),
            spd_parameter("D", D_PAPER_B, "N.s/m|N.m.s/rad", "target damping (paper B Tab. 3)"),
            # lambda = 0 by default: the impedance (Eq. 1) alone sets the position behaviour; with
            # lambda > 0, x - x_d in a static contact keeps demanding motion, which the joint
            # velocity loop turns into extra contact force beyond K dx
            Parameter("lam", 0.0, "1/s", "required-motion gain lambda (Eq. 7)", lower=0.0),
            # VDC's velocity feedback (Zhu's VDC: f* = f_r + K_D (V_r - V)), in joint space; 0: Eq. 10 as
            # printed. It damps e = dq_r - dq inside paper B's V (Eq. 20: -e^T k_v e in the links' part)
            Parameter("k_v", (0.0, 0.0, 0.0, 0.0), "N.m.s/rad", "velocity feedback k_v (dq_r - dq) in tau_r (VDC only)",
                      lower=0.0),
            Parameter("q0", (0.0, 0.0, 0.0, 0.0), "rad", "start of the inverse-kinematics iteration"),
        )
        self.parameters = sized_parameters(self.parameters, self.m, arm.n)  # another arm: sized to it
        super().__init__(name, sample_period=self.cartesian_period, **params)

    def declare(self) -> None:
        n, m = self.arm.n, self.m
        position, speed, acceleration, effort = (self.arm.joint_quantity(k) for k in
                                                 ("position", "speed", "acceleration", "effort"))
        self.add_input("q", position)
        self.add_input("dq", speed)
        self.add_input("x_d", TaskPosition(m))
        self.add_input("dx_d", TaskVelocity(m), default=0.0)
        self.add_input("ddx_d", TaskAcceleration(m), default=0.0)
        self.add_output("tau_r", effort, description="required joint torques")
        self.add_output("q_d", position)
        self.add_output("dq_d", speed)
        self.add_output("ddq_d", acceleration)
        self.add_output("dq_r", speed, description="required joint speeds (Eq. 7)")
        self.add_output("ddq_r", acceleration)
        self.add_output("f_hat", None, size=m, description="estimated external force D ddx + K dx (Eq. 24)")
        self.add_state("q_ik", None, size=n, start="q0", bound=1e3)

    def _law(self, x: SymDict, u: SymDict, p: SymDict) -> dict[str, Any]:
        arm, q, dq = self.arm, u["q"], u["dq"]
        xt = arm.task_expr(q)
        J = ca.jacobian(xt, q)
        dJ = ca.jtimes(J, q, dq)
        dx = ca.mtimes(J, dq)
        e, de = xt - u["x_d"], dx - u["dx_d"]
        F_imp = -ca.mtimes(p["D"], de) - ca.mtimes(p["K"], e)  # the robot's tip force (Eq. 1)
        dx_r = u["dx_d"] - p["lam"] * e
        ddx_r = u["ddx_d"] - p["lam"] * de
        dq_r = solve(J, dx_r)
        ddq_r = solve(J, ddx_r - ca.mtimes(dJ, dq_r))
        g = ca.DM(arm.gravity_vector)
        if self.law == "vdc":
            T = ca.substitute(arm.T_expr, arm.q, q)
            R = T[:3, :3]
            w = arm.task_wrench_expr(q, F_imp)  # the task forces as a wrench at the tool, base frame
            f6 = ca.vertcat(ca.mtimes(R.T, w[:3]), ca.mtimes(R.T, w[3:]))  # tip wrench in the tool frame
            tau = self.vdc.required_torque(q, dq, dq_r, ddq_r, f6, g) + p["k_v"] * (dq_r - dq)
        else:
            grav = arm.rnea(q, ca.SX.zeros(arm.n), ca.SX.zeros(arm.n), g)
            F = solve(J.T, grav) + F_imp
            if self.law == "classical":  # Eq. 6: + Lambda ddx_r + mu dx_r
                M = ca.substitute(arm.M_expr, arm.q, q)
                C = arm.coriolis_expr(q, dq)
                Ji = ca.inv(J) if J.shape[0] == J.shape[1] else ca.pinv(J)
                Lam = ca.mtimes([Ji.T, M, Ji])
                mu = ca.mtimes([Ji.T, C - ca.mtimes([M, Ji, dJ]), Ji])
                F = F + ca.mtimes(Lam, ddx_r) + ca.mtimes(mu, dx_r)
            tau = ca.mtimes(J.T, F)
        xq = arm.task_expr(x["q_ik"])
        Jq = ca.jacobian(xq, x["q_ik"])
        dq_d = solve(Jq, u["dx_d"])
        ddq_d = solve(Jq, u["ddx_d"] - ca.mtimes(ca.jtimes(Jq, x["q_ik"], dq_d), dq_d))
        f_hat = ca.mtimes(p["D"], de) + ca.mtimes(p["K"], e)  # Eq. 24
        return {"tau": tau, "dq_d": dq_d, "ddq_d": ddq_d, "f_hat": f_hat, "xq": xq, "Jq": Jq,
                "dq_r": dq_r, "ddq_r": ddq_r}

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        return {"tau_r": law["tau"], "q_d": x["q_ik"], "dq_d": law["dq_d"], "ddq_d": law["ddq_d"],
                "f_hat": law["f_hat"], "dq_r": law["dq_r"], "ddq_r": law["ddq_r"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        return {"q_ik": x["q_ik"] + solve(law["Jq"], u["x_d"] - law["xq"])}


class TaskKinematics(Block):
    """The task coordinates x (the arm's ``task_expr``) and dx = J dq from the link angles and
    speeds (stateless)."""

    def __init__(self, name: str, arm: SerialArm) -> None:
        self.arm = arm
        super().__init__(name)

    def declare(self) -> None:
        m = self.arm.task_size
        self.add_input("q", self.arm.joint_quantity("position"))
        self.add_input("dq", self.arm.joint_quantity("speed"))
        self.add_output("x", TaskPosition(m))
        self.add_output("dx", TaskVelocity(m))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xt = self.arm.task_expr(u["q"])
        return {"x": xt, "dx": ca.mtimes(ca.jacobian(xt, u["q"]), u["dq"])}
