"""The environment of the tool: a contact plane (penalty spring-damper that never pulls), the
baffle of paper B 6.3, a movable object on an incline (paper B 6.4) and an external force pulse.
Each outputs the wrench [N, N.m] the environment applies to the tool, in the base frame."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.ports import Force, Position, Velocity, Wrench

from .friction import karnopp


class ContactPlane(Block):
    """Half-space {x : (x - point) . normal >= 0} is free; penetration d > 0 gives the normal
    force max(0, k d + c dd/dt) along ``normal``. Default: a stiff aluminium-like surface."""

    parameters = (
        Parameter("point", (0.0, 0.0, 0.0), "m", "a point of the surface"),
        Parameter("normal", (0.0, 0.0, 1.0), "1", "unit normal pointing into free space",
                  check=lambda v: None if abs(np.linalg.norm(v) - 1) < 1e-9 else "must be a unit vector"),
        Parameter("k", 1.0e6, "N/m", "contact stiffness", positive=True),
        Parameter("c", 500.0, "N.s/m", "contact damping", lower=0.0),
    )

    def declare(self) -> None:
        self.add_input("pos", Position(3))
        self.add_input("vel", Velocity(3))
        self.add_output("wrench", Wrench)
        self.add_output("force_n", Force, description="normal contact force")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        n = p["normal"]
        depth = ca.dot(p["point"] - u["pos"], n)
        rate = -ca.dot(u["vel"], n)
        fn = ca.if_else(depth > 0, ca.fmax(0, p["k"] * depth + p["c"] * rate), 0)
        return {"wrench": ca.vertcat(fn * n, 0, 0, 0), "force_n": fn}


def Baffle(name: str = "baffle", z: float = -0.357, **params: Any) -> ContactPlane:
    """Paper B 6.3: a stiff plate at z = -357 mm limiting the tool's downward motion."""
    return ContactPlane(name, point=(0.0, 0.0, z), normal=(0.0, 0.0, 1.0), **params)


class InclinedObject(Block):
    """A box of mass m on an incline of angle ``beta`` in the x-z plane (paper B 6.4), pushed by
    the tool through its face: the face sits at distance s along d = (cos beta, 0, sin beta) from
    ``origin``; penetration of the tool into the face gives a contact force along d. Coulomb
    friction mu m g cos(beta) with stiction (friction.karnopp) on the incline."""

    parameters = (
        Parameter("mass", 2.0, "kg", "object mass", positive=True),
        Parameter("beta", 0.1, "rad", "incline angle (unknown to the controller)"),
        Parameter("mu", 0.3, "1", "Coulomb friction coefficient", lower=0.0),
        Parameter("origin", (0.5, 0.0, -0.3), "m", "reference point of the incline"),
        Parameter("s0", 0.0, "m", "initial face position along the incline"),
        Parameter("k", 2.0e5, "N/m", "contact stiffness", positive=True),
        Parameter("c", 200.0, "N.s/m", "contact damping", lower=0.0),
        Parameter("g", 9.81, "m/s2", "gravity", lower=0.0),
        Parameter("v_eps", 1e-4, "m/s", "stick band", positive=True),
        Parameter("t_stick", 1e-3, "s", "time to damp the speed to zero while stuck", positive=True),
        Parameter("h", 0.0, "s", "the run's integration step, for the stick test (set by the run)", lower=0.0,
                  from_run="step"),
    )

    def declare(self) -> None:
        self.add_input("pos", Position(3))
        self.add_input("vel", Velocity(3))
        self.add_output("wrench", Wrench)
        self.add_output("position", Position, description="face position along the incline")
        self.add_state("s", Position, start="s0", bound=1e3)
        self.add_state("v", Velocity, bound=1e3)

    def _contact(self, x: SymDict, u: SymDict, p: SymDict) -> tuple[Any, Any]:
        d = ca.vertcat(ca.cos(p["beta"]), 0, ca.sin(p["beta"]))
        depth = ca.dot(u["pos"] - p["origin"], d) - x["s"]
        rate = ca.dot(u["vel"], d) - x["v"]
        return ca.if_else(depth > 0, ca.fmax(0, p["k"] * depth + p["c"] * rate), 0), d

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        fc, d = self._contact(x, u, p)
        return {"wrench": ca.vertcat(-fc * d, 0, 0, 0), "position": x["s"]}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        fc, _ = self._contact(x, u, p)
        m, g = p["mass"], p["g"]
        applied = fc - m * g * ca.sin(p["beta"])
        coulomb = p["mu"] * m * g * ca.cos(p["beta"])
        # held by static friction, the box stays held under small forces: linearised as found (a stuck
        # box is part of the rigid environment the tool port is judged against), unlike the drives
        friction = karnopp(self, x["v"], applied, coulomb, coulomb, m, p["v_eps"], p["t_stick"],
                           ca.sign(x["v"]) * coulomb, linearise_sliding=False, h=p["h"])
        return {"s": x["v"], "v": (applied - friction) / m}


class ForcePulse(Block):
    """An external wrench ``wrench`` applied during [t_start, t_start + duration) (paper B 6.4:
    an instant external z force at 31 s)."""

    parameters = (
        Parameter("wrench", (0.0, 0.0, -10.0, 0.0, 0.0, 0.0), "N|N.m", "applied wrench"),
        Parameter("t_start", 31.0, "s", "start time", lower=0.0),
        Parameter("duration", 1e9, "s", "how long it lasts", positive=True),
    )

    def declare(self) -> None:
        self.add_output("wrench", Wrench)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        on = ca.logic_and(t >= p["t_start"], t < p["t_start"] + p["duration"])
        return {"wrench": ca.if_else(on, p["wrench"], ca.DM.zeros(6))}


