"""One flexible joint of the arm (BLDC + FOC at 20 kHz, harmonic drive with friction, torsional
spring, torque sensor) driving a link inertia, under a step of motor torque command."""

from __future__ import annotations

from typing import Any

from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.ports import Torque
from jointsim.components.sources import Step
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

DEFAULTS = {"t_end": 0.3, "step": 50e-6, "output_step": 50e-6}
MAIN_SIGNALS = ["cmd.y", "joint/motor.i_q", "joint.tau", "joint.tau_meas", "link.w"]


def build(params: str = "sooss_4dof", joint: int = 1, motor: str = "bldc", **overrides: Any) -> Diagram:
    """Joint ``joint`` (0-based; default the elbow-sized joint 2) with a 2 kg m^2 link, 30 N.m step."""
    data = param_sets.load(params)
    d = Diagram("joint_step")
    d.add(flexible_joint("joint", data, joint, motor))
    d.add(rotational.Inertia("link", J=2.0))
    d.add(Step("cmd", t_step=0.01, before=0.0, after=30.0, quantity=Torque))
    d.connect("cmd.y", "joint.tau_m")
    d.connect("joint.link", "link.flange_a")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    return d


EXPERIMENT = Experiment("joint_step", build, __doc__ or "", tuple(MAIN_SIGNALS))
