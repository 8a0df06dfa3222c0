"""Motors: the BLDC in the dq frame, and a torque source with a first-order lag for fast studies.

BLDC (amplitude-invariant Park transform, per-phase R and L):
  L_d di_d/dt = v_d - R i_d + w_e L_q i_q,  L_q di_q/dt = v_q - R i_q - w_e (L_d i_d + psi),
  tau = 1.5 p (psi i_q + (L_d - L_q) i_d i_q) - b w_m,  w_e = p w_m,  k_t = 1.5 p psi.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.ports import Angle, AngularVelocity, Current, Torque, Voltage


class BLDCMotor(Block):
    """Electrical dq model with back-EMF; shaft torque out. Default constants: maxon EC 45 flat
    30 W, 24 V winding (see components/params/sooss_4dof.toml)."""

    parameters = (
        Parameter("R", 2.415, "Ohm", "phase resistance (half the phase-phase value)", positive=True),
        Parameter("Ld", 1.15e-3, "H", "d-axis inductance (per phase)", positive=True),
        Parameter("Lq", 1.15e-3, "H", "q-axis inductance (per phase)", positive=True),
        Parameter("kt", 0.0509, "N.m/A", "torque constant, k_t = 1.5 p psi", positive=True),
        Parameter("pole_pairs", 8.0, "1", "pole pairs", positive=True),
        Parameter("b", 0.0, "N.m.s/rad", "viscous loss on the shaft", lower=0.0),
    )

    def declare(self) -> None:
        self.add_input("v_d", Voltage)
        self.add_input("v_q", Voltage)
        self.add_input("theta_m", Angle, default=0.0, description="rotor angle (mechanical)")
        self.add_input("w_m", AngularVelocity, description="rotor speed (mechanical)")
        self.add_output("i_d", Current)
        self.add_output("i_q", Current)
        self.add_output("i_abc", Current(3), description="phase currents")
        self.add_output("tau", Torque, description="shaft torque")
        self.add_state("i_d", Current, bound=1e4)
        self.add_state("i_q", Current, bound=1e4)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        psi = p["kt"] / (1.5 * p["pole_pairs"])
        th = p["pole_pairs"] * u["theta_m"]
        i_d, i_q = x["i_d"], x["i_q"]
        c, s = ca.cos(th), ca.sin(th)  # one sine and cosine; the b and c phases by the angle-difference identities
        phases = []
        for k in range(3):
            ck, sk = np.cos(k * 2 * np.pi / 3), np.sin(k * 2 * np.pi / 3)
            phases.append(i_d * (c * ck + s * sk) - i_q * (s * ck - c * sk))  # cos, sin of th - 2 pi k / 3
        tau = 1.5 * p["pole_pairs"] * (psi * i_q + (p["Ld"] - p["Lq"]) * i_d * i_q) - p["b"] * u["w_m"]
        return {"i_d": i_d, "i_q": i_q, "i_abc": ca.vertcat(*phases), "tau": tau}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        psi = p["kt"] / (1.5 * p["pole_pairs"])
        we = p["pole_pairs"] * u["w_m"]
        i_d, i_q = x["i_d"], x["i_q"]
        return {"i_d": (u["v_d"] - p["R"] * i_d + we * p["Lq"] * i_q) / p["Ld"],
                "i_q": (u["v_q"] - p["R"] * i_q - we * (p["Ld"] * i_d + psi)) / p["Lq"]}

    def exact_step(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict, h: ca.SX) -> SymDict:
        """The dq currents after h at the held speed and voltages: i(h) = i_eq + e^{A h} (i(0) - i_eq),
        e^{A h} of the 2x2 R-L matrix in closed form (A - s I squares to q I, s = tr A / 2)."""
        (a, b), (c, d), (f_d, f_q) = self._rl_model(u, p)
        det = a * d - b * c  # R^2 / (Ld Lq) + we^2 > 0
        eq_d, eq_q = -(d * f_d - b * f_q) / det, -(a * f_q - c * f_d) / det
        s, half = (a + d) / 2, (a - d) / 2
        q = half ** 2 + b * c
        w = ca.sqrt(ca.fabs(q))
        small = w * h < 1e-4  # near w = 0: the series to rounding (cos, cosh = 1 - q h^2 / 2, ...)
        w_safe = ca.if_else(small, 1.0, w)
        oscillating = q < 0
        cos_wh = ca.if_else(small, 1 - q * h ** 2 / 2, ca.if_else(oscillating, ca.cos(w * h), ca.cosh(w * h)))
        sin_w = ca.if_else(small, h * (1 - q * h ** 2 / 6),
                           ca.if_else(oscillating, ca.sin(w * h), ca.sinh(w * h)) / w_safe)
        decay = ca.exp(s * h)
        e_d, e_q = x["i_d"] - eq_d, x["i_q"] - eq_q
        return {"i_d": eq_d + decay * ((cos_wh + sin_w * half) * e_d + sin_w * b * e_q),
                "i_q": eq_q + decay * (sin_w * c * e_d + (cos_wh - sin_w * half) * e_q)}

    @staticmethod
    def _rl_model(u: SymDict, p: SymDict) -> tuple[tuple[Any, Any], tuple[Any, Any], tuple[Any, Any]]:
        """The dq voltage equations as di/dt = A i + f at the rotor speed: (A's rows, f)."""
        psi = p["kt"] / (1.5 * p["pole_pairs"])
        we = p["pole_pairs"] * u["w_m"]
        return ((-p["R"] / p["Ld"], we * p["Lq"] / p["Ld"]), (-we * p["Ld"] / p["Lq"], -p["R"] / p["Lq"]),
                (u["v_d"] / p["Ld"], (u["v_q"] - we * psi) / p["Lq"]))


class TorqueLagMotor(Block):
    """Shaft torque follows the command through a first-order lag of the current-loop bandwidth:
    the fast stand-in for motor + FOC."""

    parameters = (
        Parameter("bandwidth", 1000.0, "Hz", "closed current-loop bandwidth", positive=True),
        Parameter("tau_max", 1e3, "N.m", "torque limit", positive=True),
    )

    def declare(self) -> None:
        self.add_input("tau_ref", Torque)
        self.add_output("tau", Torque)
        self.add_state("tau", Torque, bound=1e6)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"tau": x["tau"]}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"tau": 2 * np.pi * p["bandwidth"] * (self._command(u, p) - x["tau"])}

    def exact_step(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict, h: ca.SX) -> SymDict:
        """The lag's torque after h at the held command: ref + (tau - ref) e^{-2 pi f h}."""
        ref = self._command(u, p)
        return {"tau": ref + (x["tau"] - ref) * ca.exp(-2 * np.pi * p["bandwidth"] * h)}

    @staticmethod
    def _command(u: SymDict, p: SymDict) -> Any:
        """The torque command within the limit."""
        return ca.fmin(ca.fmax(u["tau_ref"], -p["tau_max"]), p["tau_max"])


def motor_params(section: dict[str, Any], joint: int) -> dict[str, float]:
    """BLDC parameters of joint ``joint`` (0-based) from a parameter set's [motor] section."""
    def pick(key: str) -> float:  # a list: one value per joint; a scalar: every joint's
        v = section[key]
        return float(np.atleast_1d(v)[joint]) if np.ndim(v) else float(v)

    return {"R": pick("resistance_ohm") / 2, "Ld": pick("inductance_H") / 2, "Lq": pick("inductance_H") / 2,
            "kt": pick("torque_constant_Nm_per_A"), "pole_pairs": pick("pole_pairs")}
