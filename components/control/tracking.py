"""Joint trajectory tracking used by the friction identification rig (paper A Section 2): a
sampled high-gain PD on the motor-side angle following a constant-velocity ramp (smoothly
accelerated over t_ramp), with the speed estimated by differencing the encoder and low-pass
filtering it. No feedforward: at constant speed the mean command is the friction."""

from __future__ import annotations

import casadi as ca
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.discrete import filtered_difference
from jointsim.components.ports import Angle, Torque


class RampTrackingPD(Block):
    """theta_ref = theta0 + v (t^2 / 2 t_r for t < t_r, else t - t_r / 2); tau = kp e + kd de/dt."""

    parameters = (
        Parameter("v_ref", 0.1, "rad/s", "constant tracking speed (link side)"),
        Parameter("t_ramp", 0.5, "s", "time to reach v_ref", positive=True),
        Parameter("theta0", 0.0, "rad", "start angle"),
        Parameter("kp", 4000.0, "N.m/rad", "position gain", lower=0.0),
        Parameter("kd", 200.0, "N.m.s/rad", "speed gain", lower=0.0),
        Parameter("cutoff", 100.0, "Hz", "speed estimate low-pass", positive=True),
    )
    sample_period = 1e-3

    def declare(self) -> None:
        self.add_input("theta", Angle, description="measured angle (encoder, link side)")
        self.add_output("tau", Torque, description="torque command (link side)")
        self.add_output("theta_ref", Angle)
        self.add_state("prev", Angle, start="theta0")
        self.add_state("speed", None)

    def _ref(self, t: ca.SX, p: SymDict) -> tuple[ca.SX, ca.SX]:
        tr, v = p["t_ramp"], p["v_ref"]
        pos = ca.if_else(t < tr, v * t**2 / (2 * tr), v * (t - tr / 2))
        return p["theta0"] + pos, v * ca.fmin(t / tr, 1)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        ref, vref = self._ref(t, p)
        tau = p["kp"] * (ref - u["theta"]) + p["kd"] * (vref - x["speed"])
        return {"tau": tau, "theta_ref": ref}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        prev, speed = filtered_difference(x["prev"], u["theta"], x["speed"], p["cutoff"], self.sample_period)
        return {"prev": prev, "speed": speed}
