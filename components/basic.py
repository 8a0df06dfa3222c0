"""General-purpose blocks: gains, sums, integrators, linear plants and simple controllers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca

from .block import Block, ModelError, Parameter, SymDict
from .physics.mechanics import SecondOrder
from .ports import Angle, AngularVelocity, Dimensionless, Force, Position, Quantity, Torque, Velocity


class Gain(Block):
    """y = k u (same quantity in and out unless ``out_quantity`` is given)."""

    parameters = (Parameter("k", 1.0, "(of y)/(of u)", "gain"),)

    def __init__(self, name: str, k: float = 1.0, quantity: Quantity | None = Dimensionless,
                 out_quantity: Quantity | None = None) -> None:
        self.q_in, self.q_out = quantity, out_quantity or quantity
        super().__init__(name, k=k)

    def declare(self) -> None:
        self.add_input("u", self.q_in)
        self.add_output("y", self.q_out)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": p["k"] * u["u"]}


class Affine(Block):
    """y = factor u + offset, from one quantity to another (SSP's LinearTransformation and the
    conversion between compatible units on a connection)."""

    parameters = (Parameter("factor", 1.0, "(of y)/(of u)", "factor"), Parameter("offset", 0.0, "(of y)", "offset"))

    def __init__(self, name: str, factor: float = 1.0, offset: float = 0.0, quantity: Quantity | None = Dimensionless,
                 out_quantity: Quantity | None = None) -> None:
        self.q_in, self.q_out = quantity, out_quantity or quantity
        super().__init__(name, factor=factor, offset=offset)

    def declare(self) -> None:
        self.add_input("u", self.q_in)
        self.add_output("y", self.q_out)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": p["factor"] * u["u"] + p["offset"]}


class ValueMap(Block):
    """y = the target of the entry whose source equals u, else u itself (SSP's Boolean and Integer
    mapping transformations; booleans as 0 / 1)."""

    def __init__(self, name: str, entries: list[tuple[float, float]], quantity: Quantity | None = Dimensionless,
                 out_quantity: Quantity | None = None) -> None:
        self.entries = [(float(a), float(b)) for a, b in entries]
        self.q_in, self.q_out = quantity, out_quantity or quantity
        super().__init__(name)

    def declare(self) -> None:
        self.add_input("u", self.q_in)
        self.add_output("y", self.q_out)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        y = u["u"]
        for source, target in reversed(self.entries):
            y = ca.if_else(u["u"] == source, target, y)
        return {"y": y}


class Sum(Block):
    """y = u1 - u2 (``signs`` chooses + or - per input), e.g. a tracking error."""

    def __init__(self, name: str, signs: str = "+-", quantity: Quantity | None = Dimensionless) -> None:
        self.signs, self.quantity = signs, quantity
        super().__init__(name)

    def declare(self) -> None:
        for i in range(len(self.signs)):
            self.add_input(f"u{i + 1}", self.quantity)
        self.add_output("y", self.quantity)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        y = 0
        for i, s in enumerate(self.signs):
            y = y + (u[f"u{i + 1}"] if s == "+" else -u[f"u{i + 1}"])
        return {"y": y}


class Product(Block):
    """y = u1 u2, a signal scaled by a dimensionless one (a window, a gain schedule); y has u1's quantity."""

    def __init__(self, name: str, quantity: Quantity | None = Dimensionless) -> None:
        self.quantity = quantity
        super().__init__(name)

    def declare(self) -> None:
        self.add_input("u1", self.quantity)
        self.add_input("u2", Dimensionless)
        self.add_output("y", self.quantity)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": u["u1"] * u["u2"]}


class Integrator(Block):
    """dx/dt = u, y = x."""

    parameters = (Parameter("x0", 0.0, "(of y)", "initial value"),)

    def __init__(self, name: str, quantity: Quantity | None = Dimensionless, x0: float = 0.0) -> None:
        self.quantity = quantity
        super().__init__(name, x0=x0)

    def declare(self) -> None:
        self.add_input("u", None)
        self.add_output("y", self.quantity)
        self.add_state("x", self.quantity, start="x0")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": x["x"]}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"x": u["u"]}


class MassSpringDamper(SecondOrder):
    """m ddx + c dx + k x = f; outputs position x [m] and velocity v [m/s]."""

    inertia, damping, stiffness, position, velocity = "m", "c", "k", "x", "v"

    parameters = (
        Parameter("m", 1.0, "kg", "mass", positive=True),
        Parameter("c", 0.5, "N.s/m", "viscous damping", lower=0.0),
        Parameter("k", 10.0, "N/m", "stiffness", lower=0.0),
        Parameter("x0", 0.0, "m", "initial position"),
        Parameter("v0", 0.0, "m/s", "initial velocity"),
    )

    def declare(self) -> None:
        self.add_input("f", Force, default=0.0)
        self.add_output("x", Position)
        self.add_output("v", Velocity)
        self.add_state("x", Position, start="x0")
        self.add_state("v", Velocity, start="v0")

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"x": x["x"], "v": x["v"]}

    def load(self, u: SymDict) -> Any:
        return u["f"]


class Rotor(SecondOrder):
    """Rotor plant: J ddphi + c dphi + k phi = tau; outputs phi [rad], w [rad/s]."""

    inertia, damping, stiffness = "J", "c", "k"

    parameters = (
        Parameter("J", 0.01, "kg.m2", "inertia", positive=True),
        Parameter("c", 0.02, "N.m.s/rad", "viscous damping", lower=0.0),
        Parameter("k", 1.0, "N.m/rad", "spring stiffness", lower=0.0),
        Parameter("phi0", 0.0, "rad", "initial angle"),
    )

    def declare(self) -> None:
        self.add_input("tau", Torque)
        self.add_output("phi", Angle)
        self.add_output("w", AngularVelocity)
        self.add_state("phi", Angle, start="phi0", bound=1e6)
        self.add_state("w", AngularVelocity, bound=1e6)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"phi": x["phi"], "w": x["w"]}

    def load(self, u: SymDict) -> Any:
        return u["tau"]


class PDController(Block):
    """tau = kp (ref - phi) - kd w (direct feedthrough from every input)."""

    parameters = (
        Parameter("kp", 2.0, "N.m/rad", "proportional gain", lower=0.0),
        Parameter("kd", 0.1, "N.m.s/rad", "derivative gain", lower=0.0),
    )

    def declare(self) -> None:
        self.add_input("ref", Angle, default=0.0)
        self.add_input("phi", Angle)
        self.add_input("w", AngularVelocity)
        self.add_output("tau", Torque)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"tau": p["kp"] * (u["ref"] - u["phi"]) - p["kd"] * u["w"]}


class DiscretePI(Block):
    """Sampled PI controller (forward Euler integral): y_k = kp e_k + ki I_k, I_{k+1} = I_k + Ts e_k,
    with e = ref - meas. Runs at its own ``sample_period``."""

    parameters = (
        Parameter("kp", 1.0, "(of y)/(of e)", "proportional gain"),
        Parameter("ki", 1.0, "(of y)/((of e).s)", "integral gain"),
    )

    def __init__(self, name: str, sample_period: float, in_quantity: Quantity | None = Dimensionless,
                 out_quantity: Quantity | None = Dimensionless, **params: Any) -> None:
        self.q_in, self.q_out = in_quantity, out_quantity
        super().__init__(name, sample_period=sample_period, **params)

    def declare(self) -> None:
        self.add_input("ref", self.q_in, default=0.0)
        self.add_input("meas", self.q_in)
        self.add_output("y", self.q_out)
        self.add_state("integral", None)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        e = u["ref"] - u["meas"]
        return {"y": p["kp"] * e + p["ki"] * x["integral"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"integral": x["integral"] + self.sample_period * (u["ref"] - u["meas"])}


class FirstOrderLag(Block):
    """T dy/dt = u - y (a low-pass filter; chained in the core benchmark)."""

    parameters = (Parameter("T", 0.01, "s", "time constant", positive=True),)

    def __init__(self, name: str, quantity: Quantity | None = Dimensionless, **params: Any) -> None:
        self.quantity = quantity
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_input("u", self.quantity)
        self.add_output("y", self.quantity)
        self.add_state("y", self.quantity)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": x["y"]}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": (u["u"] - x["y"]) / p["T"]}


def _elements(n: int, quantity: Quantity | None, parts: Sequence[Quantity] | None,
              vector: Quantity | None) -> tuple[list[Quantity | None], Quantity | None]:
    """The scalar quantity of each element and the vector's: one ``quantity`` for all, or ``parts``
    (one each, e.g. a revolute and a prismatic joint) with the ``vector`` quantity that carries them."""
    if parts is None:
        return [quantity(1) if quantity else None] * n, quantity(n) if quantity else None
    if len(parts) != n or vector is None:
        raise ModelError(f"Mux/Demux of {n}: parts needs {n} quantities and the vector quantity")
    return [q(1) for q in parts], vector


class Mux(Block):
    """n scalar inputs u1..un -> one vector y (size n); ``parts`` and ``vector``: each input its own
    quantity (e.g. an angle and a position), carried by the ``vector`` quantity."""

    def __init__(self, name: str, n: int, quantity: Quantity | None = Dimensionless,
                 parts: Sequence[Quantity] | None = None, vector: Quantity | None = None) -> None:
        self.n = n
        self.element_quantities, self.vector_quantity = _elements(n, quantity, parts, vector)
        super().__init__(name)

    def declare(self) -> None:
        for i in range(self.n):
            self.add_input(f"u{i + 1}", self.element_quantities[i], size=1)
        self.add_output("y", self.vector_quantity, size=self.n)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": ca.vertcat(*[u[f"u{i + 1}"] for i in range(self.n)])}


class Demux(Block):
    """One vector u (size n) -> n scalar outputs y1..yn (``parts`` and ``vector`` as for Mux)."""

    def __init__(self, name: str, n: int, quantity: Quantity | None = Dimensionless,
                 parts: Sequence[Quantity] | None = None, vector: Quantity | None = None) -> None:
        self.n = n
        self.element_quantities, self.vector_quantity = _elements(n, quantity, parts, vector)
        super().__init__(name)

    def declare(self) -> None:
        self.add_input("u", self.vector_quantity, size=self.n)
        for i in range(self.n):
            self.add_output(f"y{i + 1}", self.element_quantities[i], size=1)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {f"y{i + 1}": u["u"][i] for i in range(self.n)}
