"""Rotational mechanics with flanges: an inertia (motion-causal) and a spring-damper to ground
(force-causal). Sign convention: a flange's ``tau`` is the cut torque acting on the motion-side
component, so ``tau * w`` is the power delivered into it."""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.ports import Angle, AngularVelocity, Torque


class SecondOrder(Block):
    """The one second-order plant of the library, inertia * dv/dt = load - (stiffness * x + damping * v)
    with states x (position) and v (velocity): Inertia here, basic.Rotor and basic.MassSpringDamper.
    A subclass names its parameters and states and says what its load is."""

    inertia, damping, stiffness = "J", "d_ground", "k_ground"  # parameter names
    position, velocity = "phi", "w"  # state names

    def load(self, u: SymDict) -> Any:
        """The sum of the driving forces or torques on the body."""
        raise NotImplementedError

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        restoring = p[self.stiffness] * x[self.position] + p[self.damping] * x[self.velocity]
        return {self.position: x[self.velocity], self.velocity: (self.load(u) - restoring) / p[self.inertia]}

    def stored_energy(self, x: SymDict, p: SymDict) -> Any:
        """Kinetic plus spring energy [J]."""
        return 0.5 * p[self.inertia] * x[self.velocity] ** 2 + 0.5 * p[self.stiffness] * x[self.position] ** 2


class Inertia(SecondOrder):
    """J dw/dt = flange.tau + tau_drive - k_ground phi - d_ground w; sends (phi, w) through
    ``flange`` (k_ground, d_ground: an optional spring-damper holding it to ground)."""

    parameters = (
        Parameter("J", 0.01, "kg.m2", "moment of inertia", positive=True),
        Parameter("k_ground", 0.0, "N.m/rad", "stiffness to ground", lower=0.0),
        Parameter("d_ground", 0.0, "N.m.s/rad", "damping to ground", lower=0.0),
        Parameter("phi0", 0.0, "rad", "initial angle"),
        Parameter("w0", 0.0, "rad/s", "initial speed"),
    )
    energy_flows = (("drive", "external"), ("ground_damping", "dissipated"))

    def declare(self) -> None:
        self.add_flange("flange", "rotational", "motion")
        self.add_input("tau_drive", Torque, default=0.0, description="external driving torque")
        self.add_state("phi", Angle, start="phi0", bound=1e7)
        self.add_state("w", AngularVelocity, start="w0", bound=1e6)

    def load(self, u: SymDict) -> Any:
        return u["flange.tau"] + u["tau_drive"]

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({"flange.phi": x["phi"], "flange.w": x["w"]}, stored=self.stored_energy(x, p))

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited(super().derivatives(t, x, u, p), drive=u["tau_drive"] * x["w"],
                            ground_damping=p["d_ground"] * x["w"] ** 2)


class SpringDamperToGround(Block):
    """tau = -(k phi + d w) on the connected component (a shaft fixed at its far end)."""

    parameters = (
        Parameter("k", 1.0, "N.m/rad", "torsional stiffness", lower=0.0),
        Parameter("d", 0.0, "N.m.s/rad", "torsional damping", lower=0.0),
    )

    stores_energy = True

    def __init__(self, name: str, **params: object) -> None:
        # a sampled spring (a co-simulation split) has no continuous state to integrate its damping in
        self.energy_flows = () if params.get("sample_period") else (("damping", "dissipated"),)
        super().__init__(name, **params)  # type: ignore[arg-type]

    def declare(self) -> None:
        self.add_flange("flange", "rotational", "force")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({"flange.tau": -(p["k"] * u["flange.phi"] + p["d"] * u["flange.w"])},
                            stored=0.5 * p["k"] * u["flange.phi"] ** 2)

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return self.audited({}, damping=p["d"] * u["flange.w"] ** 2)
