"""Paper A's joint-torque-based Cartesian impedance schemes (Fig. 1-4, Eq. 1-5) for any serial arm
(physics.serial_arm), in its task coordinates: x = [x, y, z, pitch] for paper B's 4-DOF arm (Tab. 3:
x, y, z, Ry), the tool pose [x, y, z, roll, pitch, yaw] for a URDF arm; plus the gravity and
friction compensation blocks any scheme can use.

Conventions: F is the task force the robot applies (on the environment); from the joint torque
sensors, F = J^-T (tau - g(q)) (no end-effector sensor). Target impedance (Eq. 1):
F_d = K (x_f - x) + D (dx_f - dx) (reference acceleration zero). Every scheme outputs the motor
torque command (link side) ``tau``; FB-JS-IC outputs the desired joint torque ``tau_d`` for
the per-joint torque loops (components.control.JointTorquePD).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict, symmetric_positive_definite
from jointsim.components.discrete import lowpass
from jointsim.components.physics.friction import stribeck_curve
from jointsim.components.physics.serial_arm import SerialArm
from jointsim.components.ports import AngularVelocity, Quantity, Torque

TaskPosition = Quantity("TaskPosition", "m|rad", 4)  # [x, y, z, pitch]
TaskVelocity = Quantity("TaskVelocity", "m/s|rad/s", 4)

# Paper A Sec. 3: commanded stiffness 5000, 5000, 500 N/m in x, y, z; pitch stiffness assumed.
K_PAPER_A = np.diag([5000.0, 5000.0, 500.0, 50.0]).tolist()
D_DEFAULT = np.diag([300.0, 300.0, 100.0, 5.0]).tolist()  # assumed: ~critical for ~5 kg at the tool
M_DEFAULT = np.diag([5.0, 5.0, 5.0, 0.05]).tolist()  # admittance mass (Eq. 2), assumed


def solve(A: Any, b: Any) -> Any:
    """A^-1 b, or the least-squares / least-norm solution where A is not square (a redundant arm)."""
    return ca.solve(A, b) if A.shape[0] == A.shape[1] else ca.mtimes(ca.pinv(A), b)


def sized(prm: Parameter, m: int, n: int) -> Parameter:
    """A paper default (4 task coordinates [x, y, z, pitch], 4 joints) for an arm of ``m`` task
    coordinates and ``n`` joints: task matrices keep x, y, z and give every rotation the pitch's
    value (our assumption); per-joint values repeat the last joint's."""
    arr = np.asarray(prm.default, float)
    if arr.ndim == 2:
        diag = np.diag(arr)
        new = np.diag(np.concatenate([diag[:3], np.full(m - 3, diag[3])]) if m >= 3 else diag[:m]).tolist()
        return replace(prm, default=new)
    if arr.ndim == 1 and arr.size == 4:
        return replace(prm, default=tuple(np.concatenate([arr, np.full(max(n - 4, 0), arr[-1])])[:n]))
    return prm


def sized_parameters(parameters: tuple[Parameter, ...], m: int, n: int) -> tuple[Parameter, ...]:
    """``parameters`` with every paper default (``sized``) for ``m`` task coordinates and ``n`` joints;
    paper B's arm (4, 4) keeps them as they are."""
    return parameters if (m, n) == (4, 4) else tuple(sized(prm, m, n) for prm in parameters)


def spd_parameter(name: str, default: Any, unit: str, text: str) -> Parameter:
    """A matrix parameter that must be symmetric positive definite (stiffness, damping, inertia)."""
    return Parameter(name, default, unit, text, check=symmetric_positive_definite)


class _TaskController(Block):
    """Shared part: kinematics of the arm, inputs q, dq, measured joint torque tau, tau_g, x_f, dx_f."""

    cartesian_period = 200e-6  # paper B Tab. 4: Cartesian controller at 5 kHz
    parameters: tuple[Parameter, ...] = (
        spd_parameter("K", K_PAPER_A, "N/m|N.m/rad", "target stiffness (Eq. 1)"),
        spd_parameter("D", D_DEFAULT, "N.s/m|N.m.s/rad", "target damping (Eq. 1)"),
    )

    def __init__(self, name: str, arm: SerialArm, sample_period: float | None = None, **params: Any) -> None:
        self.arm = arm
        self.m = arm.task_size
        self.parameters = sized_parameters(type(self).parameters, self.m, arm.n)  # another arm: sized to it
        super().__init__(name, sample_period=sample_period or self.cartesian_period, **params)

    def declare(self) -> None:
        position, speed, effort = (self.arm.joint_quantity(k) for k in ("position", "speed", "effort"))
        self.add_input("q", position, description="link angles (encoders)")
        self.add_input("dq", speed, description="link speeds")
        self.add_input("tau_meas", effort, default=0.0, description="measured joint torques")
        self.add_input("tau_g", effort, default=0.0, description="gravity compensation g(q)")
        self.add_input("theta", position, default=0.0, description="motor-side angles (link side)")
        self.add_input("dtheta", speed, default=0.0, description="motor-side speeds")
        self.add_input("x_ref", TaskPosition(self.m))
        self.add_input("dx_ref", TaskVelocity(self.m), default=0.0)
        self.add_output("tau", effort, description="motor torque command (link side)")
        self.declare_states()

    def declare_states(self) -> None:
        """Scheme-specific states."""

    def kinematics(self, q: Any) -> tuple[Any, Any]:
        x = self.arm.task_expr(q)
        return x, ca.jacobian(x, q)

    def measured_force(self, J: Any, u: SymDict) -> Any:
        """F = J^-T (tau - g): the task force the robot applies, from joint torques."""
        return solve(J.T, u["tau_meas"] - u["tau_g"])

    def target_force(self, x: Any, dx: Any, u: SymDict, p: SymDict) -> Any:
        return ca.mtimes(p["K"], u["x_ref"] - x) + ca.mtimes(p["D"], u["dx_ref"] - dx)


class FBCSIC(_TaskController):
    """FB-CS-IC (paper A Fig. 1): F_d from Eq. 1, F = J^-T tau (low-pass filtered), Cartesian
    PI force controller with feedforward U = F_d + kp (F_d - F) + ki int(F_d - F),
    tau = J^T U + g."""

    # Gains: half of the smallest tested pair that diverges in free space on the flexible arm with
    # friction compensation on (the force loop contains the lightly damped joint resonance, with no
    # inner torque loop to damp it); chosen before any contact run. Issue 15 re-applied the rule
    # after the compensation stopped extrapolating its Stribeck term (whose steep slope below the
    # identified speeds had damped the resonance): kp 0.125, ki 2.5 diverges within 1.1 s
    # (tests/system/test_impact.py), so 0.0625, 1.25 (it was 0.25, 5).
    parameters = _TaskController.parameters + (
        Parameter("kp_f", 0.0625, "1", "force loop proportional gain", lower=0.0),
        Parameter("ki_f", 1.25, "1/s", "force loop integral gain", lower=0.0),
        Parameter("f_filter", 200.0, "Hz", "force estimate low-pass", positive=True),
    )

    def declare_states(self) -> None:
        self.add_state("F", None, size=self.m)
        self.add_state("integral", None, size=self.m, bound=1e6)

    def _law(self, x: SymDict, u: SymDict, p: SymDict) -> tuple[Any, Any, Any]:
        xt, J = self.kinematics(u["q"])
        Fd = self.target_force(xt, ca.mtimes(J, u["dq"]), u, p)
        e = Fd - x["F"]
        U = Fd + p["kp_f"] * e + p["ki_f"] * x["integral"]
        return ca.mtimes(J.T, U) + u["tau_g"], e, J

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"tau": self._law(x, u, p)[0]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        _, e, J = self._law(x, u, p)
        return {"F": lowpass(x["F"], self.measured_force(J, u), p["f_filter"], self.sample_period),
                "integral": x["integral"] + self.sample_period * e}


class FBJSIC(_TaskController):
    """FB-JS-IC (paper A Fig. 2): tau_d = J^T F_d + g, tracked by a joint torque PD per joint
    (no F = J^-T tau needed). Outputs ``tau`` = tau_d."""

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xt, J = self.kinematics(u["q"])
        Fd = self.target_force(xt, ca.mtimes(J, u["dq"]), u, p)
        return {"tau": ca.mtimes(J.T, Fd) + u["tau_g"]}


class _Admittance(_TaskController):
    """Admittance filter (paper A Eq. 2): M ddx_a + D dx_a + K x_a = F, x_d = x_f - x_a, integrated
    semi-implicitly at the controller's rate."""

    parameters = _TaskController.parameters + (spd_parameter("M", M_DEFAULT, "kg|kg.m2", "target inertia (Eq. 2)"),)

    def declare_states(self) -> None:
        self.add_state("x_a", None, size=self.m, bound=10.0)
        self.add_state("v_a", None, size=self.m, bound=1e3)

    def admittance_update(self, x: SymDict, u: SymDict, p: SymDict, J: Any) -> SymDict:
        ts = self.sample_period
        F = self.measured_force(J, u)
        acc = ca.solve(p["M"], F - ca.mtimes(p["D"], x["v_a"]) - ca.mtimes(p["K"], x["x_a"]))
        v1 = x["v_a"] + ts * acc
        return {"x_a": x["x_a"] + ts * v1, "v_a": v1}


class PBCSIC(_Admittance):
    """PB-CS-IC (paper A Fig. 3): admittance filter, then a Cartesian PD position loop:
    tau = J^T (Kp (x_d - x) + Kd (dx_d - dx)) + g."""

    parameters = _Admittance.parameters + (
        # the stiffest Cartesian position loop (halving from 1e4 N/m, damping ~ sqrt(Kp)) that is stable
        # in free space on these flexible joints with and without friction compensation: the loop is
        # non-collocated through the joint springs. Issue 15 re-applied the rule after the compensation
        # stopped extrapolating its Stribeck term: 5000 and 2500 N/m now diverge with it (tests)
        spd_parameter("Kp", np.diag([1250.0, 1250.0, 1250.0, 50.0]).tolist(), "N/m|N.m/rad", "position loop stiffness"),
        spd_parameter("Kd", np.diag([100.0, 100.0, 100.0, 2.0]).tolist(), "N.s/m|N.m.s/rad", "position loop damping"),
    )

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xt, J = self.kinematics(u["q"])
        xd, dxd = u["x_ref"] - x["x_a"], u["dx_ref"] - x["v_a"]
        U = ca.mtimes(p["Kp"], xd - xt) + ca.mtimes(p["Kd"], dxd - ca.mtimes(J, u["dq"]))
        return {"tau": ca.mtimes(J.T, U) + u["tau_g"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.admittance_update(x, u, p, self.kinematics(u["q"])[1])


class PBJSIC(_Admittance):
    """PB-JS-IC (paper A Fig. 4): admittance filter, inverse kinematics q_d = ik(x_d) (one Newton
    step per sample, tracking), and a high-gain joint position PD. On flexible joints the PD acts
    on the motor-side angle (collocated, as a joint controller does), with the spring's gravity
    deflection added to the target (paper B Eq. 18): theta_d = q_d + g / K_joint,
    tau = Kq (theta_d - theta) + Dq (dq_d - dtheta) + g."""

    parameters = _Admittance.parameters + (
        Parameter("Kq", (2e4, 2e4, 1e4, 2e3), "N.m/rad", "joint position gains", positive=True),
        Parameter("Dq", (400.0, 400.0, 150.0, 30.0), "N.m.s/rad", "joint damping gains", lower=0.0),
        Parameter("K_joint", (72154.0, 72154.0, 58128.0, 58128.0), "N.m/rad", "joint stiffness", positive=True),
        Parameter("q0", (0.0, 0.0, 0.0, 0.0), "rad", "start of the inverse-kinematics iteration"),
    )

    def declare_states(self) -> None:
        super().declare_states()
        self.add_state("q_d", None, size=self.arm.n, start="q0", bound=1e3)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        _, Jd = self.kinematics(x["q_d"])
        dqd = solve(Jd, u["dx_ref"] - x["v_a"])
        theta_d = x["q_d"] + u["tau_g"] / p["K_joint"]
        tau = p["Kq"] * (theta_d - u["theta"]) + p["Dq"] * (dqd - u["dtheta"]) + u["tau_g"]
        return {"tau": tau}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        new = self.admittance_update(x, u, p, self.kinematics(u["q"])[1])
        xd = u["x_ref"] - new["x_a"]
        xq, Jd = self.kinematics(x["q_d"])
        return {**new, "q_d": x["q_d"] + solve(Jd, xd - xq)}


class StiffnessControl(_TaskController):
    """Stiffness control (paper A Eq. 3-5): the Cartesian impedance mapped to joint space,
    K_j = J^T K J - (dJ^T/dq) K dx, D_j = J^T D J (local meaning only), dx = x_f - x, with
    q_d = ik(x_f) tracked by one Newton step per sample: tau = K_j (q_d - q) + D_j (dq_d - dq) + g.
    (The sign of the dJ^T/dq term follows from differentiating J^T K (x_f - x(q)).)"""

    parameters = _TaskController.parameters + (
        Parameter("q0", (0.0, 0.0, 0.0, 0.0), "rad", "start of the inverse-kinematics iteration"),
    )

    def declare_states(self) -> None:
        self.add_state("q_d", None, size=self.arm.n, start="q0", bound=1e3)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        q = u["q"]
        xt, J = self.kinematics(q)
        F = ca.mtimes(p["K"], u["x_ref"] - xt)
        Fs = ca.SX.sym("Fs", self.m)
        qs = ca.SX.sym("qs", self.arm.n)
        _, Js = self.kinematics(qs)
        dJtF = ca.Function("dJtF", [qs, Fs], [ca.jacobian(ca.mtimes(Js.T, Fs), qs)])
        Kj = ca.mtimes([J.T, p["K"], J]) - dJtF(q, F)
        Dj = ca.mtimes([J.T, p["D"], J])
        _, Jd = self.kinematics(x["q_d"])
        dqd = solve(Jd, u["dx_ref"])
        return {"tau": ca.mtimes(Kj, x["q_d"] - q) + ca.mtimes(Dj, dqd - u["dq"]) + u["tau_g"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xq, Jd = self.kinematics(x["q_d"])
        return {"q_d": x["q_d"] + solve(Jd, u["x_ref"] - xq)}


class GravityCompensation(Block):
    """tau_g = g(q) from the arm model (continuous: evaluated wherever it is read)."""

    def __init__(self, name: str, arm: SerialArm) -> None:
        self.arm = arm
        super().__init__(name)

    def declare(self) -> None:
        self.add_input("q", self.arm.joint_quantity("position"))
        self.add_output("tau_g", self.arm.joint_quantity("effort"))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        arm = self.arm
        return {"tau_g": arm.rnea(u["q"], ca.SX.zeros(arm.n), ca.SX.zeros(arm.n), ca.DM(arm.gravity_vector))}


class FrictionCompensation(Block):
    """tau_fc from an identified Stribeck model (paper A Eq. 6, Tab. 2 layout: a, b, c, d per
    joint and direction) at the measured motor-side speed. The model is used only where it was
    identified (|v| >= v_min, the lowest measured speed of each joint and direction); below it the
    compensation holds the level identified at v_min and fades to zero at rest over |v| < v_band,
    so it never exceeds what the data showed (an extrapolated Stribeck excess compensated 12x the
    drive's friction, issue 15) and does not chatter at rest. ``gain`` (0.9) compensates a fraction
    of the model, as usual practice: between the measured speeds the exponential Stribeck term of
    Eq. 6 cannot follow a drive whose excess decays faster (paper B's Gaussian form) and
    overshoots it by up to 3.3 % (tests/unit/control/test_friction_compensation.py), so the full
    model would feed energy in there. ``enabled`` = 0 switches it off without changing the diagram."""

    def __init__(self, name: str, n: int, pos: Any, neg: Any, v_min: Any = 0.0, **params: Any) -> None:
        self.n = n
        v_min = np.broadcast_to(np.asarray(v_min, float), (n,)).tolist()
        self.parameters = (
            Parameter("pos", np.asarray(pos, float).tolist(), "N.m, s/rad, N.m.s/rad, N.m", "a, b, c, d for v > 0"),
            Parameter("neg", np.asarray(neg, float).tolist(), "N.m, s/rad, N.m.s/rad, N.m", "a, b, c, d for v < 0"),
            Parameter("v_min", v_min, "rad/s", "lowest identified speed per joint: the model is held below it",
                      lower=0.0),
            Parameter("v_band", 2e-3, "rad/s", "fade-in band around zero speed", positive=True),
            Parameter("gain", 0.9, "1", "fraction of the identified model compensated", lower=0.0, upper=1.0),
            Parameter("enabled", 1.0, "1", "1: on, 0: off", lower=0.0, upper=1.0),
        )
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_input("dtheta", AngularVelocity(self.n), description="motor-side speeds (link side)")
        self.add_output("tau_fc", Torque(self.n))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        out = []
        for i in range(self.n):
            v = u["dtheta"][i]
            a, b, c, d = (p["pos"][i, k] for k in range(4))
            an, bn, cn, dn = (p["neg"][i, k] for k in range(4))
            vp = ca.fmax(v, p["v_min"][i])  # inside the identified range, or held at its lower end
            vn = ca.fmin(v, -p["v_min"][i])
            pos, neg = stribeck_curve(vp, a, b, c, d), stribeck_curve(vn, an, bn, cn, dn)
            fade = ca.fmin(ca.fabs(v) / p["v_band"], 1)
            out.append(p["enabled"] * p["gain"] * fade * ca.if_else(v >= 0, pos, neg))
        return {"tau_fc": ca.vertcat(*out)}
