"""Field-oriented current control at 20 kHz (paper B Tab. 4): PI on i_d and i_q with decoupling
feedforward, voltage limited to the inverter's linear range (a circle of radius V_dc/sqrt(3)),
and back-calculation anti-windup. Tuned by pole-zero cancellation, kp = L w_c, ki = R w_c, so that
the closed loop is first order with bandwidth w_c (rise time 2.2 / w_c)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.ports import AngularVelocity, Current, Torque, Voltage


class FOCCurrentController(Block):
    """Torque command (shaft side) -> i_q reference = tau_ref / k_t, i_d reference 0 -> v_d, v_q."""

    parameters = (
        Parameter("R", 2.415, "Ohm", "motor phase resistance", positive=True),
        Parameter("L", 1.15e-3, "H", "motor phase inductance", positive=True),
        Parameter("kt", 0.0509, "N.m/A", "torque constant", positive=True),
        Parameter("pole_pairs", 8.0, "1", "pole pairs", positive=True),
        Parameter("bandwidth", 1000.0, "Hz", "closed-loop current bandwidth", positive=True),
        Parameter("v_dc", 24.0, "V", "DC-link voltage", positive=True),
        Parameter("i_max", 10.0, "A", "current reference limit", positive=True),
        Parameter("k_aw", 0.5, "1", "anti-windup back-calculation gain (per sample)", lower=0.0, upper=1.0),
    )
    sample_period = 50e-6

    def declare(self) -> None:
        self.add_input("tau_ref", Torque, description="shaft torque command")
        self.add_input("i_d", Current)
        self.add_input("i_q", Current)
        self.add_input("w_m", AngularVelocity, default=0.0, description="rotor speed, for decoupling")
        self.add_output("v_d", Voltage)
        self.add_output("v_q", Voltage)
        self.add_output("i_q_ref", Current)
        self.add_state("int_d", Voltage)
        self.add_state("int_q", Voltage)

    def _law(self, x: SymDict, u: SymDict, p: SymDict) -> dict[str, Any]:
        wc = 2 * np.pi * p["bandwidth"]
        kp = p["L"] * wc
        iq_ref = ca.fmin(ca.fmax(u["tau_ref"] / p["kt"], -p["i_max"]), p["i_max"])
        e_d, e_q = -u["i_d"], iq_ref - u["i_q"]
        we = p["pole_pairs"] * u["w_m"]
        psi = p["kt"] / (1.5 * p["pole_pairs"])
        vd = kp * e_d + x["int_d"] - we * p["L"] * u["i_q"]
        vq = kp * e_q + x["int_q"] + we * (p["L"] * u["i_d"] + psi)
        vmax = p["v_dc"] / np.sqrt(3)
        scale = ca.fmin(1, vmax / ca.sqrt(ca.fmax(vd**2 + vq**2, 1e-24)))  # smooth at v = 0
        return {"vd": vd, "vq": vq, "vd_s": scale * vd, "vq_s": scale * vq, "e_d": e_d, "e_q": e_q,
                "ki": p["R"] * wc, "iq_ref": iq_ref}

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        return {"v_d": law["vd_s"], "v_q": law["vq_s"], "i_q_ref": law["iq_ref"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        law = self._law(x, u, p)
        ts = self.sample_period
        return {"int_d": x["int_d"] + ts * law["ki"] * law["e_d"] + p["k_aw"] * (law["vd_s"] - law["vd"]),
                "int_q": x["int_q"] + ts * law["ki"] * law["e_q"] + p["k_aw"] * (law["vq_s"] - law["vq"])}
