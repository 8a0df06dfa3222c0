"""The 4-DOF flexible-joint arm (paper B Tab. 2) released from a raised pose with its motors
off: it swings down under gravity through compliant joints, damped by harmonic-drive friction
and spring damping."""

from __future__ import annotations

from typing import Any

from jointsim.components.ports import Torque
from jointsim.components.sources import Constant
from jointsim.systems.arm import flexible_arm
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

DEFAULTS = {"t_end": 2.0, "step": 50e-6, "output_step": 1e-3}
MAIN_SIGNALS = ["arm.q", "arm.tool_pos", "joint2.tau", "joint2/friction.w"]
Q0 = (0.0, -0.6, 0.9, 0.3)


def build(params: str = "sooss_4dof", motor: str = "lag", **overrides: Any) -> Diagram:
    """Arm + joints with zero torque commands; ``motor``: lag (fast) or bldc (FOC at 20 kHz)."""
    d = flexible_arm(params, motor=motor, name="arm_free_swing", q0=Q0)
    for i in range(4):
        d.add(Constant(f"off{i + 1}", 0.0, quantity=Torque))
        d.connect(f"off{i + 1}.y", f"joint{i + 1}.tau_m")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    return d


EXPERIMENT = Experiment("arm_free_swing", build, __doc__ or "", tuple(MAIN_SIGNALS))
