"""Joint-space PD with gravity compensation for any serial arm (manipulator.SerialArm: a DH table or
a URDF): tau = kp (q_ref - q) - kd dq + g(q), g from the arm's own recursive Newton-Euler model
(Takegaki and Arimoto 1981: the regulation of a rigid arm is globally stable for kp, kd > 0)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.physics.serial_arm import SerialArm


class GravityCompensatedPD(Block):
    """tau = kp (q_ref - q) - kd dq + g(q) for an ``arm`` of n joints (vector ports of size n)."""

    sample_period = 1e-3

    def __init__(self, name: str, arm: SerialArm, kp: Any = None, kd: Any = None, **params: Any) -> None:
        self.arm, n = arm, arm.n
        self.parameters = (
            Parameter("kp", tuple(np.broadcast_to(100.0 if kp is None else kp, n).astype(float)), "N.m/rad",
                      "position gain per joint", lower=0.0),
            Parameter("kd", tuple(np.broadcast_to(10.0 if kd is None else kd, n).astype(float)), "N.m.s/rad",
                      "velocity gain per joint", lower=0.0),
            Parameter("gravity", tuple(map(float, arm.gravity_vector)), "m/s2", "gravity the compensation assumes"),
        )
        super().__init__(name, **params)

    @classmethod
    def tuned(cls, name: str, arm: SerialArm, q0: Any, bandwidth_hz: float = 3.0, damping: float = 0.8,
              **params: Any) -> GravityCompensatedPD:
        """Gains that place each joint, alone with its own inertia M_ii(q0), at ``bandwidth_hz`` with
        ``damping``: a first look that needs no tuning on an arm one has not seen."""
        m = np.diag(arm.mass_matrix(np.asarray(q0, float)))
        w = 2 * np.pi * bandwidth_hz
        return cls(name, arm, kp=m * w * w, kd=2 * damping * w * m, **params)

    def declare(self) -> None:
        position, speed = self.arm.joint_quantity("position"), self.arm.joint_quantity("speed")
        self.add_input("q", position, description="joint positions")
        self.add_input("dq", speed, description="joint speeds")
        self.add_input("q_ref", position, description="joint position reference")
        self.add_output("tau", self.arm.joint_quantity("effort"), description="joint torques (forces)")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        gravity = self.arm.gravity_expr(u["q"], p["gravity"])  # the arm's own RNEA at rest [N.m]
        return {"tau": p["kp"] * (u["q_ref"] - u["q"]) - p["kd"] * u["dq"] + gravity}
