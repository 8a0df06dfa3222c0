"""Joint torque control of one flexible joint of the arm (BLDC + FOC at 20 kHz, harmonic drive,
torsional spring, torque sensor) holding a link inertia: the inner loop of paper A's FB-JS-IC.
A 20 N.m torque step at 10 ms."""

from __future__ import annotations

from typing import Any

from jointsim.components import params as param_sets
from jointsim.components.control import JointTorquePD
from jointsim.components.physics import FrictionModel, Inertia
from jointsim.components.ports import Torque
from jointsim.components.sources import Step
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
PASSIVITY = {"link port": {"input": "link.tau_drive", "output": "link.flange.w"}}


def build(params: str = "sooss_4dof", joint: int = 1, motor: str = "bldc", friction: bool = False,
          **overrides: Any) -> Diagram:
    """``friction=False`` leaves the harmonic drive frictionless (the linear loop the margins
    describe); the link is held by a soft spring to ground so the operating point is unique."""
    data = param_sets.load(params)
    d = Diagram("joint_torque")
    d.add(flexible_joint("joint", data, joint, motor, friction=None if friction else FrictionModel()))
    d.add(Inertia("link", J=2.0, k_ground=200.0, d_ground=20.0))
    d.add(JointTorquePD("ctrl"))
    d.add(Step("ref", t_step=0.01, before=0.0, after=20.0, quantity=Torque))
    d.connect("ref.y", "ctrl.tau_d")
    d.connect("joint.tau_meas", "ctrl.tau")
    d.connect("ctrl.tau_m", "joint.tau_m")
    d.connect("joint.link", "link.flange")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    return d


EXPERIMENT = Experiment("joint_torque", build, __doc__ or "", tuple(MAIN_SIGNALS), loops=LOOPS,
                        passivity=PASSIVITY)
