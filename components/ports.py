"""Physical quantities with SI units, signal ports and Modelica-style physical connectors.

A port is declared by a block (``PortSpec``); ``PortRef`` names a port of a concrete block in a
diagram. A connector (``FlangeSpec``) is a causal bond that expands into three signal ports:
the motion side sends position and speed and receives the effort (torque/force), the force side
does the opposite. ``tau`` is the cut torque acting on the motion-side component at the flange,
so ``tau * w`` is the power flowing from the force side into the motion side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Direction = Literal["in", "out"]


@dataclass(frozen=True)
class Quantity:
    """A physical quantity: its name, SI unit (Modelica spelling, "1" if dimensionless), size."""

    name: str
    unit: str
    size: int = 1

    def __call__(self, size: int) -> Quantity:
        """The same quantity as a vector of ``size`` elements (e.g. ``Torque(4)``)."""
        return Quantity(self.name, self.unit, size)

    def __str__(self) -> str:
        return f"{self.name} [{self.unit}]" + (f" x{self.size}" if self.size != 1 else "")


Torque = Quantity("Torque", "N.m")
AngularVelocity = Quantity("AngularVelocity", "rad/s")
AngularAcceleration = Quantity("AngularAcceleration", "rad/s2")
Angle = Quantity("Angle", "rad")
Current = Quantity("Current", "A")
Voltage = Quantity("Voltage", "V")
Force = Quantity("Force", "N")
Position = Quantity("Position", "m")
Velocity = Quantity("Velocity", "m/s")
Acceleration = Quantity("Acceleration", "m/s2")
Energy = Quantity("Energy", "J")
Power = Quantity("Power", "W")
Time = Quantity("Time", "s")
Dimensionless = Quantity("Dimensionless", "1")
# discrete-valued signals (FMU Integer/Enumeration and Boolean variables), carried as exact floats
Integer = Quantity("Integer", "1")
Boolean = Quantity("Boolean", "1")
# 6-vectors: linear part first, angular part second (units listed in that order).
Wrench = Quantity("Wrench", "N|N.m", 6)
Twist = Quantity("Twist", "m/s|rad/s", 6)
Pose = Quantity("Pose", "m|rad", 6)

QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in (
        Torque, AngularVelocity, AngularAcceleration, Angle, Current, Voltage, Force, Position,
        Velocity, Acceleration, Energy, Power, Time, Dimensionless, Wrench, Twist, Pose, Integer, Boolean,
    )
}


def quantity_for_unit(unit: str | None, size: int = 1) -> Quantity | None:
    """The library quantity with this SI unit (first match), or a generic one; None if no unit."""
    if unit is None or unit == "":
        return None
    for q in QUANTITIES.values():
        if q.unit == unit:
            return q(size)
    return Quantity(f"[{unit}]", unit, size)


@dataclass(frozen=True)
class PortSpec:
    """A signal port declared by a block. ``quantity`` None means 'no declared unit'."""

    name: str
    direction: Direction
    quantity: Quantity | None
    size: int = 1
    default: tuple[float, ...] | None = None  # inputs only: value used when left unconnected
    description: str = ""
    internal: bool = False  # wiring between the parts of one network (systems.network): not a result

    @property
    def unit(self) -> str | None:
        return None if self.quantity is None else self.quantity.unit

    def describe(self) -> str:
        unit = "no unit" if self.unit is None else self.unit
        return f"{unit}" + (f", size {self.size}" if self.size != 1 else "")


FlangeKind = Literal["rotational", "translational"]

# (position, speed, effort) signal names and quantities of each flange kind (a rigid arm's joint signals).
FLANGE_SIGNALS: dict[str, tuple[tuple[str, Quantity], tuple[str, Quantity], tuple[str, Quantity]]] = {
    "rotational": (("phi", Angle), ("w", AngularVelocity), ("tau", Torque)),
    "translational": (("s", Position), ("v", Velocity), ("f", Force)),
}


@dataclass(frozen=True)
class FlangeSpec:
    """A physical connector of an acausal element (components.acausal): joined to others at a node
    of its network, which solves for its variables (systems.network)."""

    name: str
    kind: FlangeKind
    size: int = 1


@dataclass(frozen=True)
class PortRef:
    """A port (or flange) of a named block, as used in ``Diagram.connect``."""

    block: str
    port: str

    def __str__(self) -> str:
        return f"{self.block}.{self.port}"


def units_compatible(a: PortSpec, b: PortSpec) -> bool:
    """True when both ports declare the same quantity and unit, or either declares none."""
    if a.quantity is None or b.quantity is None:
        return True
    return a.quantity.unit == b.quantity.unit and a.quantity.name == b.quantity.name
