"""The collision flagship's joints as they were before issue 34 made them acausal elements: the
harmonic drive (rotor inertia, gear and Karnopp friction in one block) and the torsional spring,
joined by the signals of the causal bond they had (motion one way, torque the other). Kept only
as the baseline `jointsim bench flagship` times the element-built joints against (issue 34 item 9:
at most 1.1x its time per hyperperiod); not part of the component library.

    python -m jointsim.benchmarks.causal_joint [--rounds 7] [--folds 3000]
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
import warnings
from collections.abc import Iterator
from typing import Any

import casadi as ca
from jointsim.components.block import Block, ModelError, Parameter, SymDict
from jointsim.components.physics.friction import FrictionModel, karnopp
from jointsim.components.physics.friction import from_params as friction_from_params
from jointsim.components.physics.harmonic_drive import (
    check_breakpoints,
    elastic_energy,
    elastic_torque,
    spring_parameters,
)
from jointsim.components.ports import Angle, AngularVelocity, Torque
from jointsim.systems.arm import MOTORS, add_motor_and_sensors, at_joint
from jointsim.systems.diagram import Diagram


class HarmonicDrive(Block):
    """Motor-side inertia in link-side units driven by the motor torque through the gear.

    Input ``tau_motor`` is the motor shaft torque [N.m]; the link-side drive torque is
    ratio * tau_motor. Its ``out.phi``, ``out.w`` signals go to the spring, whose torque comes back
    as ``out.tau``. Static friction models stick (Karnopp): while |dtheta| < v_eps and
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
        self.add_output("out.phi", Angle)  # the causal bond's signals: motion out, the spring's torque in
        self.add_output("out.w", AngularVelocity)
        self.add_input("out.tau", Torque, default=0.0)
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
        self.curve = curve
        self.parameters = spring_parameters(name, curve)
        super().__init__(name, **params)
        check_breakpoints(name, curve, self.values)

    def declare(self) -> None:
        for side in ("a", "b"):  # the causal bond's signals: motion in, torque out
            self.add_input(f"{side}.phi", Angle)
            self.add_input(f"{side}.w", AngularVelocity)
            self.add_output(f"{side}.tau", Torque)
        self.add_output("tau", Torque, description="transmitted joint torque")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        tau = elastic_torque(self.curve, u["a.phi"] - u["b.phi"], p) + p["D"] * (u["a.w"] - u["b.w"])
        return self.audited({"a.tau": -tau, "b.tau": tau, "tau": tau},
                            stored=elastic_energy(self.curve, u["a.phi"] - u["b.phi"], p))

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({}, damping=p["D"] * (u["a.w"] - u["b.w"]) ** 2)


def causal_flexible_joint(name: str, data: dict[str, dict[str, Any]], joint: int, motor: str = "bldc",
                   friction: FrictionModel | None = None, theta0: float = 0.0,
                   sensor_period: float | None = None, energy: bool = False) -> Diagram:
    """The flexible joint as it was assembled before issue 34: HarmonicDrive and TorsionalSpring
    joined by a causal bond (systems.arm.flexible_joint's signature)."""
    if motor not in MOTORS:
        raise ModelError(f"joint {name}: motor model '{motor}' is not one of {', '.join(MOTORS)}")
    jp, fp = data["joint"], data.get("friction", {"model": "none"})
    ratio = at_joint(jp, "gear_ratio", joint)
    d = Diagram(name)
    d.add(HarmonicDrive("hd", friction=friction or friction_from_params(fp, joint, ratio), ratio=ratio,
                        B=at_joint(jp, "motor_side_inertia_kgm2", joint), theta0=theta0, energy=energy))
    d.add(TorsionalSpring("spring", K=at_joint(jp, "stiffness_Nm_per_rad", joint),
                          D=at_joint(jp, "spring_damping_Nms_per_rad", joint, 0.0), energy=energy))
    add_motor_and_sensors(d, data, joint, motor, "hd.motor_angle", "hd.motor_speed", sensor_period)
    d.connect("motor.tau", "hd.tau_motor")
    for signal in ("phi", "w"):
        d.connect(f"hd.out.{signal}", f"spring.a.{signal}")
    d.connect("spring.a.tau", "hd.out.tau")
    d.export("tau_m", "gear.u")
    d.export("link_phi", "spring.b.phi")
    d.export("link_w", "spring.b.w")
    d.export("link_tau", "spring.b.tau")
    d.export("tau", "spring.tau")
    d.export("tau_meas", "tsens.tau_meas")
    d.export("theta_meas", "enc_m.phi_meas")
    d.export("theta", "hd.out.phi")
    d.export("dtheta", "hd.out.w")
    return d


def causal_link_joint(d: Diagram, flange: str, arm: str, joint: int, energy: bool = False) -> None:
    """systems.arm.link_joint for a causal joint: its link signals wired to the arm's joint signals."""
    pos, spd, eff = d._leaf_block(arm).joint_signals[joint]
    joint_name = flange.split(".")[0]
    d.connect(f"{arm}.{pos}", f"{joint_name}.link_phi")
    d.connect(f"{arm}.{spd}", f"{joint_name}.link_w")
    d.connect(f"{joint_name}.link_tau", f"{arm}.{eff}")


@contextlib.contextmanager
def causal_joints() -> Iterator[None]:
    """Within it, systems.arm builds every flexible joint the causal way (the baseline)."""
    from jointsim.systems import arm

    built = arm.flexible_joint, arm.link_joint
    arm.flexible_joint, arm.link_joint = causal_flexible_joint, causal_link_joint  # type: ignore[assignment]
    try:
        yield
    finally:
        arm.flexible_joint, arm.link_joint = built  # type: ignore[assignment]


def hyperperiod_times(rounds: int = 7, folds: int = 3000) -> dict[str, float]:
    """Best microseconds per hyperperiod of the collision flagship under its default method, with its
    joints built from elements and the causal way, timed in turn round after round."""
    from jointsim.experiments import collision
    from jointsim.systems.layout import RunLayout

    from .flagship_elimination import folded_hyperperiod

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        calls = {"elements": folded_hyperperiod(RunLayout(collision.build(t_end=0.01).plan(None)),
                                                collision.METHOD, False, folds)}
        with causal_joints():
            calls["causal"] = folded_hyperperiod(RunLayout(collision.build(t_end=0.01).plan(None)),
                                                 collision.METHOD, False, folds)
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(rounds):
        for name, (call, X, P) in calls.items():
            t0 = time.perf_counter()
            call(X, P)
            best[name] = min(best[name], (time.perf_counter() - t0) / folds * 1e6)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--folds", type=int, default=3000, help="hyperperiods per native call")
    args = ap.parse_args(argv)
    best = hyperperiod_times(args.rounds, args.folds)
    for name, us in best.items():
        print(f"{us:6.2f} us per hyperperiod  joints {name}")
    print(f"{best['elements'] / best['causal']:.3f}x  elements over causal (issue 34 target: at most 1.1x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
