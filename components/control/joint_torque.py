"""Joint torque control (paper A Fig. 2, FB-JS-IC's inner loop; Albu-Schaeffer's form):
tau_m = k_loop (tau_d + kp (tau_d - tau) - kd dtau/dt), with the torque derivative from a
filtered backward difference of the sensor. ``k_loop`` scales the whole loop gain (for margin
studies); 1 in normal use."""

from __future__ import annotations

import casadi as ca
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.discrete import filtered_difference
from jointsim.components.ports import Torque


class JointTorquePD(Block):
    parameters = (
        Parameter("kp", 3.0, "1", "proportional gain on the torque error", lower=0.0),
        Parameter("kd", 0.002, "s", "derivative gain on the measured torque", lower=0.0),
        Parameter("k_loop", 1.0, "1", "loop gain scale", lower=0.0),
        Parameter("cutoff", 1000.0, "Hz", "derivative filter cut-off", positive=True),
    )
    sample_period = 50e-6

    def declare(self) -> None:
        self.add_input("tau_d", Torque, description="desired joint torque")
        self.add_input("tau", Torque, description="measured joint torque")
        self.add_output("tau_m", Torque, description="motor torque command (link side)")
        self.add_state("prev", Torque)
        self.add_state("dtau", None)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = u["tau_d"] + p["kp"] * (u["tau_d"] - u["tau"]) - p["kd"] * x["dtau"]
        return {"tau_m": p["k_loop"] * law}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        prev, dtau = filtered_difference(x["prev"], u["tau"], x["dtau"], p["cutoff"], self.sample_period)
        return {"prev": prev, "dtau": dtau}
