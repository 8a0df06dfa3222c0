"""The library's one second-order plant with signal ports (basic.Rotor, basic.MassSpringDamper); a
body joined to others physically is an acausal element (components.rotational.Inertia)."""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.block import Block, SymDict


class SecondOrder(Block):
    """The one second-order plant of the library, inertia * dv/dt = load - (stiffness * x + damping * v)
    with states x (position) and v (velocity): basic.Rotor and basic.MassSpringDamper.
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
