"""Joint torque control of one flexible joint of the arm (BLDC + FOC at 20 kHz, harmonic drive,
torsional spring, torque sensor) holding a link inertia: the inner loop of paper A's FB-JS-IC.
A 20 N.m torque step at 10 ms."""

from __future__ import annotations

from typing import Any

from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.control import JointTorquePD
from jointsim.components.physics import FrictionModel
from jointsim.components.ports import Torque
from jointsim.components.sources import Constant, Step
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

DEFAULTS = {"t_end": 0.1, "step": 50e-6, "output_step": 50e-6}
MAIN_SIGNALS = ["ref.y", "joint.tau", "joint.tau_meas", "ctrl.tau_m"]
LOOPS = {
    "joint torque": {"at": "joint.tau_m", "kind": "joint torque"},
    "current (q axis)": {"at": "joint/motor.v_q", "kind": "current"},
}
PASSIVITY = {"link port": {"input": "load.tau", "output": "link.w"}}


def build(params: str = "sooss_4dof", joint: int = 1, motor: str = "bldc", friction: bool = False,
          **overrides: Any) -> Diagram:
    """``friction=False`` leaves the harmonic drive frictionless (the linear loop the margins
    describe); the link is held by a soft spring to ground so the operating point is unique."""
    data = param_sets.load(params)
    d = Diagram("joint_torque")
    d.add(flexible_joint("joint", data, joint, motor, friction=None if friction else FrictionModel()))
    d.add(rotational.Inertia("link", J=2.0))  # the link, one network with the joint's elements
    d.add(rotational.SpringDamper("ground", c=200.0, d=20.0))  # held softly to its base
    d.add(rotational.Fixed("base"))
    d.add(rotational.Torque("load"))  # a torque on the link: the passivity port's input
    d.add(Constant("no_load", 0.0, quantity=Torque))
    d.connect("base.flange", "ground.flange_a")
    d.connect("ground.flange_b", "link.flange_b")
    d.connect("load.flange", "link.flange_b")
    d.connect("no_load.y", "load.tau")
    d.add(JointTorquePD("ctrl"))
    d.add(Step("ref", t_step=0.01, before=0.0, after=20.0, quantity=Torque))
    d.connect("ref.y", "ctrl.tau_d")
    d.connect("joint.tau_meas", "ctrl.tau")
    d.connect("ctrl.tau_m", "joint.tau_m")
    d.connect("joint.link", "link.flange_a")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    return d


EXPERIMENT = Experiment("joint_torque", build, __doc__ or "", tuple(MAIN_SIGNALS), loops=LOOPS,
                        passivity=PASSIVITY)
