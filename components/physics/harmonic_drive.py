"""Harmonic drive (motor-side inertia with gear ratio and friction) and the joint's torsional
spring, paper B Eq. 12-13: B ddtheta + tau + F = tau_m, tau = K (theta - q) + D (dtheta - dq),
with theta the motor angle divided by the gear ratio and B the motor inertia times ratio^2."""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.block import Block, ModelError, Parameter, SymDict
from jointsim.components.ports import Angle, AngularVelocity, Torque

from .friction import FrictionModel, karnopp


class HarmonicDrive(Block):
    """Motor-side inertia in link-side units driven by the motor torque through the gear.

    Input ``tau_motor`` is the motor shaft torque [N.m]; the link-side drive torque is
    ratio * tau_motor. Flange ``out`` (motion-causal) sends theta, dtheta to the spring and
    receives its cut torque. Static friction models stick (Karnopp): while |dtheta| < v_eps and
    the applied torque is below breakaway, friction cancels it and damps dtheta to zero within
    t_stick; LuGre sticks through its bristle state."""

    energy_flows = (("actuator", "actuator"), ("friction", "dissipated"))

    def __init__(self, name: str, friction: FrictionModel | None = None, **params: Any) -> None:
        self.friction = friction or FrictionModel()
        self.parameters = (
            Parameter("ratio", 160.0, "1", "gear ratio (papers A, B: 1:160)", positive=True),
            Parameter("B", 1.857, "kg.m2", "motor-side inertia in link-side units (paper B Tab. 2)",
                      positive=True),
            Parameter("v_eps", 1e-5, "rad/s", "stick band of static friction models", positive=True),
            Parameter("t_stick", 1e-3, "s", "time to damp the speed to zero while stuck", positive=True),
            Parameter("h", 0.0, "s", "the run's integration step, for the stick test (set by the run)", lower=0.0,
                      from_run="step"),
            Parameter("theta0", 0.0, "rad", "initial angle (link side)"),
        ) + self.friction.parameters
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_input("tau_motor", Torque, default=0.0, description="motor shaft torque")
        self.add_flange("out", "rotational", "motion")
        self.add_output("motor_angle", Angle)
        self.add_output("motor_speed", AngularVelocity)
        self.add_state("theta", Angle, start="theta0", bound=1e6)
        self.add_state("dtheta", AngularVelocity, bound=1e4)
        for s in self.friction.states:
            self.add_state(f"fr_{s}", None)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({"out.phi": x["theta"], "out.w": x["dtheta"],
                             "motor_angle": p["ratio"] * x["theta"], "motor_speed": p["ratio"] * x["dtheta"]},
                            stored=0.5 * p["B"] * x["dtheta"] ** 2)

    def friction_torque(self, x: SymDict, u: SymDict, p: SymDict) -> tuple[Any, dict[str, Any]]:
        """(friction torque opposing motion, friction state derivatives)."""
        v = x["dtheta"]
        applied = p["ratio"] * u["tau_motor"] + u["out.tau"]
        ctx = {"tau": -u["out.tau"], "theta": x["theta"]}
        fr = self.friction
        if fr.states:
            fx = {s: x[f"fr_{s}"] for s in fr.states}
            return fr.torque_with_state(v, fx, p, ctx), {f"fr_{k}": d for k, d in
                                                         fr.state_derivatives(v, fx, p).items()}
        if not fr.parameters:
            return 0 * v, {}
        return karnopp(self, v, applied, fr.breakaway(+1, p, ctx), fr.breakaway(-1, p, ctx), p["B"], p["v_eps"],
                       p["t_stick"], fr.kinetic(v, p, ctx), h=p["h"]), {}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        F, dfr = self.friction_torque(x, u, p)
        applied = p["ratio"] * u["tau_motor"] + u["out.tau"]
        return self.audited({"theta": x["dtheta"], "dtheta": (applied - F) / p["B"], **dfr},
                            actuator=p["ratio"] * u["tau_motor"] * x["dtheta"], friction=F * x["dtheta"])


class TorsionalSpring(Block):
    """Joint compliance between flange ``a`` (harmonic drive) and flange ``b`` (link), both
    force-causal: tau = K (phi_a - phi_b) + D (w_a - w_b) (paper B Eq. 13), acting -tau on a and
    +tau on b. ``curve="three_segment"``: the harmonic drive's piecewise-linear stiffness
    (K1 up to T1, K2 up to T2, K3 beyond; odd-symmetric)."""

    energy_flows = (("damping", "dissipated"),)

    def __init__(self, name: str, curve: str = "linear", **params: Any) -> None:
        if curve not in ("linear", "three_segment"):
            raise ModelError(f"block {name}: spring curve '{curve}' must be linear or three_segment")
        self.curve = curve
        base = (Parameter("D", 20.0, "N.m.s/rad", "damping", lower=0.0),)
        if curve == "linear":
            self.parameters = (Parameter("K", 72154.0, "N.m/rad", "stiffness (paper B Tab. 2, read "
                                         "as kN.m/rad)", positive=True),) + base
        else:
            self.parameters = (
                Parameter("K1", 3.1e4, "N.m/rad", "stiffness below T1", positive=True),
                Parameter("K2", 5.0e4, "N.m/rad", "stiffness between T1 and T2", positive=True),
                Parameter("K3", 5.7e4, "N.m/rad", "stiffness above T2", positive=True),
                Parameter("T1", 14.0, "N.m", "first breakpoint torque", positive=True),
                Parameter("T2", 48.0, "N.m", "second breakpoint torque", positive=True),
            ) + base
        super().__init__(name, **params)
        if curve == "three_segment" and self.values["T2"] <= self.values["T1"]:
            raise ModelError(f"block {name}: T2 must be larger than T1")

    def declare(self) -> None:
        self.add_flange("a", "rotational", "force")
        self.add_flange("b", "rotational", "force")
        self.add_output("tau", Torque, description="transmitted joint torque")

    def elastic_torque(self, delta: Any, p: SymDict) -> Any:
        if self.curve == "linear":
            return p["K"] * delta
        d1 = p["T1"] / p["K1"]
        d2 = d1 + (p["T2"] - p["T1"]) / p["K2"]
        mag = ca.fabs(delta)
        t = ca.if_else(mag <= d1, p["K1"] * mag,
                       ca.if_else(mag <= d2, p["T1"] + p["K2"] * (mag - d1), p["T2"] + p["K3"] * (mag - d2)))
        return ca.sign(delta) * t

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        tau = self.elastic_torque(u["a.phi"] - u["b.phi"], p) + p["D"] * (u["a.w"] - u["b.w"])
        return self.audited({"a.tau": -tau, "b.tau": tau, "tau": tau},
                            stored=self.elastic_energy(u["a.phi"] - u["b.phi"], p))

    def elastic_energy(self, delta: Any, p: SymDict) -> Any:
        """Energy stored at deflection ``delta``: the integral of the elastic torque (piecewise for the
        three-segment curve)."""
        if self.curve == "linear":
            return 0.5 * p["K"] * delta**2
        d1 = p["T1"] / p["K1"]
        d2 = d1 + (p["T2"] - p["T1"]) / p["K2"]
        mag = ca.fabs(delta)
        e1, e2 = 0.5 * p["K1"] * d1**2, 0.5 * (p["T1"] + p["T2"]) * (d2 - d1)
        return ca.if_else(mag <= d1, 0.5 * p["K1"] * mag**2,
                          ca.if_else(mag <= d2, e1 + (p["T1"] + 0.5 * p["K2"] * (mag - d1)) * (mag - d1),
                                     e1 + e2 + (p["T2"] + 0.5 * p["K3"] * (mag - d2)) * (mag - d2)))

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({}, damping=p["D"] * (u["a.w"] - u["b.w"]) ** 2)
