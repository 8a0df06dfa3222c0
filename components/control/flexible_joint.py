"""Flexible-joint control with adaptive friction compensation (paper B Eq. 12-19), one joint.

Link side (VDC for one rigid link of inertia J_l): dq_r = dq_d + lambda (q_d - q),
ddq_r = ddq_d + lambda (dq_d - dq), required joint torque tau_r = J_l ddq_r + k_l (dq_r - dq).
Motor side: theta_d = q_d + tau_r / K (Eq. 18), dtheta_r = dq_d + lambda_m (theta_d - theta)
(dtheta_d taken as dq_d: the spring's own rate dtau_r/K is neglected), ddtheta_r its rate, ddq_d +
lambda_m (rate of q_d - dtheta) (the rate of q_d is dq_d for a reference, dq where q_d is the
measured link angle: ``q_d_measured``), and the control torque (Eq. 19)
tau_m = B ddtheta_r + F_hat + tau_r + k (dtheta_r - dtheta).
Friction estimate F_hat = Y(dtheta_r, tau) K_hat with paper B's regressor (Eq. 14-16, the same Y as
components.physics.PaperBFriction); adaptation (Eq. 17) K_hat' = Gamma Y^T (dtheta_r - dtheta),
projected onto [K_min, K_max] (clamped after each update). ``mode``: 2 adaptive, 1 fixed
(K_hat stays at K_nominal), 0 no compensation.

Eq. 19 as printed is the default. Choices where the paper is silent, each switchable; the arm
experiments (experiments.paper_b) switch on all of them, which together hold a static contact force
within 1 N (paper B Tab. 4) against harmonic-drive stiction:
- the regressor is evaluated at the required speed dtheta_r (as VDC evaluates every required term
  at required velocities): a drive at rest with a torque error is compensated in the direction it
  must move, up to its breakaway level, instead of sgn(0) = 0;
- the motor angle in the motor-side error is q + tau/K from the joint torque sensor, not the motor
  encoder (one encoder count is ~0.7 N.m of spring torque at K = 72 kN.m/rad);
- an integral of that error (lam_i; 0 by default: Eq. 19 has none) removes the torque error left
  where stiction catches the drive (clamped: its torque k lam_i e_int stays within tau_i_max); its
  rate lam_i (theta_d - theta) (0 while clamped) is part of ddtheta_r, so that ddtheta_r stays
  dtheta_r's rate (paper B's V, Eq. 20, holds only then: analysis.vdc_stability);
- adaptation runs only while the drive slides (|dtheta| > v_adapt): at rest Y^T s would only
  wind the friction levels up.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.physics.friction import PaperBFriction
from jointsim.components.ports import Angle, AngularAcceleration, AngularVelocity, Torque


class AdaptiveJointController(Block):
    """Paper B's flexible-joint controller for one joint (Eq. 12-19): VDC of the link, motor-side
    tracking of theta_d = q_d + tau_r / K, adaptive friction compensation (see the module docstring).

    ``external_tau_r``: the required joint torque and the joint references come from a
    Cartesian-level controller (input ``tau_r``) instead of the one-link model."""

    sample_period = 50e-6  # paper B Tab. 4: joint controllers at 20 kHz

    def __init__(self, name: str, friction: PaperBFriction, external_tau_r: bool = False, **params: Any) -> None:
        self.friction = friction
        self.external_tau_r = external_tau_r
        self.parameters = (
            Parameter("J_link", 2.0, "kg.m2", "link inertia about the joint", positive=True),
            Parameter("B", 1.857, "kg.m2", "motor-side inertia, link units (paper B Tab. 2)", positive=True),
            Parameter("K", 72154.0, "N.m/rad", "joint stiffness", positive=True),
            Parameter("lam", 20.0, "1/s", "link-side lambda (Eq. 7)", positive=True),
            Parameter("k_link", 40.0, "N.m.s/rad", "link-side velocity gain", lower=0.0),
            Parameter("lam_m", 60.0, "1/s", "motor-side lambda", positive=True),
            Parameter("lam_i", 0.0, "1/s2", "integral of the motor-angle error (torque error / K); not in Eq. 19",
                      lower=0.0),
            Parameter("tau_i_max", 20.0, "N.m", "anti-windup: the integral's torque k lam_i e_int is clamped to this",
                      positive=True),
            Parameter("k", 150.0, "N.m.s/rad", "motor velocity gain (Eq. 19)", lower=0.0),
            Parameter("K_nominal", (6.0, 3.0, 12.0, 0.0), "N.m, N.m, N.m.s/rad, N.m", "a0, a1, a2, H"),
            Parameter("K_min", (0.0, 0.0, 0.0, -2.0), "N.m, N.m, N.m.s/rad, N.m", "lower bounds"),
            Parameter("K_max", (30.0, 30.0, 60.0, 2.0), "N.m, N.m, N.m.s/rad, N.m", "upper bounds"),
            Parameter("gamma", (200.0, 200.0, 500.0, 50.0), "1", "adaptation gains Gamma (diagonal)", lower=0.0),
            Parameter("mode", 2.0, "1", "2 adaptive, 1 fixed parameters, 0 no compensation", lower=0.0, upper=2.0),
            Parameter("theta_from_tau", 1.0, "1", "1: motor angle as q + tau/K (torque sensor), 0: motor encoder",
                      lower=0.0, upper=1.0),
            Parameter("v_adapt", 0.01, "rad/s", "adapt only while the drive slides faster than this", lower=0.0),
            Parameter("Y_required", 1.0, "1", "1: regressor at the required speed dtheta_r, 0: at the measured",
                      lower=0.0, upper=1.0),
            Parameter("q_d_measured", 0.0, "1", "1: q_d is the measured link angle (theta_d moves with dq, not dq_d)",
                      lower=0.0, upper=1.0),
        ) + friction.parameters
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_input("q", Angle, description="link angle")
        self.add_input("dq", AngularVelocity, description="link speed")
        self.add_input("theta", Angle, description="motor-side angle (link units)")
        self.add_input("dtheta", AngularVelocity, description="motor-side speed")
        self.add_input("tau", Torque, description="measured joint torque")
        self.add_input("q_d", Angle)
        self.add_input("dq_d", AngularVelocity)
        self.add_input("ddq_d", AngularAcceleration)
        if self.external_tau_r:
            self.add_input("tau_r", Torque, description="required joint torque (Cartesian level)")
        self.add_output("tau_m", Torque, description="motor torque command (link side)")
        self.add_output("F_hat", Torque, description="friction estimate")
        self.add_state("K_hat", None, size=4, start="K_nominal", bound=1e6)
        self.add_state("e_int", None)  # integral of theta_d - theta [rad s]

    def _law(self, x: SymDict, u: SymDict, p: SymDict) -> dict[str, Any]:
        dq_r = u["dq_d"] + p["lam"] * (u["q_d"] - u["q"])
        ddq_r = u["ddq_d"] + p["lam"] * (u["dq_d"] - u["dq"])
        tau_r = u["tau_r"] if self.external_tau_r else p["J_link"] * ddq_r + p["k_link"] * (dq_r - u["dq"])
        theta_d = u["q_d"] + tau_r / p["K"]  # Eq. 18
        theta = p["theta_from_tau"] * (u["q"] + u["tau"] / p["K"]) + (1 - p["theta_from_tau"]) * u["theta"]
        dth_r = u["dq_d"] + p["lam_m"] * (theta_d - theta) + p["lam_i"] * x["e_int"]
        q_d_rate = p["q_d_measured"] * u["dq"] + (1 - p["q_d_measured"]) * u["dq_d"]
        e_max = self._integral_limit(p)
        clamped = ca.logic_or(ca.logic_and(x["e_int"] >= e_max, theta_d > theta),
                              ca.logic_and(x["e_int"] <= -e_max, theta_d < theta))
        integral_rate = ca.if_else(clamped, 0.0, p["lam_i"] * (theta_d - theta))
        ddth_r = u["ddq_d"] + p["lam_m"] * (q_d_rate - u["dtheta"]) + integral_rate  # dth_r's rate
        v_Y = p["Y_required"] * dth_r + (1 - p["Y_required"]) * u["dtheta"]
        Y = self.friction.regressor(v_Y, p, {"tau": u["tau"], "theta": u["theta"]})
        use = ca.fmin(p["mode"], 1)  # 0: no compensation
        F_hat = use * ca.mtimes(Y, x["K_hat"])
        tau_m = p["B"] * ddth_r + F_hat + tau_r + p["k"] * (dth_r - u["dtheta"])  # Eq. 19
        return {"tau_m": tau_m, "F_hat": F_hat, "Y": Y, "s": dth_r - u["dtheta"], "e": theta_d - theta,
                "ddth_r": ddth_r}

    @staticmethod
    def _integral_limit(p: SymDict) -> Any:
        """The anti-windup clamp of e_int [rad s]: its torque k lam_i e_int stays within tau_i_max."""
        return p["tau_i_max"] / ca.fmax(p["k"] * p["lam_i"], 1e-12)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        return {"tau_m": law["tau_m"], "F_hat": law["F_hat"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        sliding = ca.fabs(u["dtheta"]) > p["v_adapt"]  # friction is identifiable only while sliding
        adapt = ca.fmax(p["mode"] - 1, 0) * sliding  # only in mode 2
        step = adapt * self.sample_period * p["gamma"] * law["Y"].T * law["s"]
        e_max = self._integral_limit(p)
        e_int = ca.fmin(ca.fmax(x["e_int"] + self.sample_period * law["e"], -e_max), e_max)
        return {"K_hat": ca.fmin(ca.fmax(x["K_hat"] + step, p["K_min"]), p["K_max"]), "e_int": e_int}  # projection
