"""Acausal physical elements (Modelica Standard Library 4.0 Mechanics, ../shared/msl/README.md):
flanges joined at nodes, where potentials are equal and flows sum to zero. An element says what it
contributes to the network (rigid relations between its flanges, inertia, loads, friction, a
driven motion); systems.network derives causality and assembles one block per network.

Conventions as MSL: a flange's flow (``tau`` / ``f``) is the cut torque/force acting on the element
at that flange; ``loads`` return the opposite, the effort the element exerts on the node. Rotational
and translational elements are the same classes over a ``Domain`` (names, units).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from .block import Block, ModelError, Parameter
from .ports import (
    Acceleration,
    Angle,
    AngularAcceleration,
    AngularVelocity,
    Dimensionless,
    Energy,
    Force,
    Position,
    Quantity,
    Torque,
    Velocity,
)

Values = dict[str, Any]  # one element's parameters, inputs or states by name (numbers or CasADi symbols)
GROUND = "support"  # the pin an element without ``use_support`` has fixed at 0 (its housing)


@dataclass(frozen=True)
class Domain:
    """Names and units of one physical domain (MSL Rotational or Translational)."""

    kind: str
    pos: str
    vel: str
    flow: str
    inertia: str
    pos_q: Quantity
    vel_q: Quantity
    acc_q: Quantity
    flow_q: Quantity
    inertia_unit: str
    stiffness_unit: str
    damping_unit: str

    @property
    def rel_pos(self) -> str:
        return f"{self.pos}_rel"

    @property
    def rel_vel(self) -> str:
        return f"{self.vel}_rel"


ROTATIONAL = Domain("rotational", "phi", "w", "tau", "J", Angle, AngularVelocity, AngularAcceleration, Torque,
                    "kg.m2", "N.m/rad", "N.m.s/rad")
TRANSLATIONAL = Domain("translational", "s", "v", "f", "m", Position, Velocity, Acceleration, Force,
                       "kg", "N/m", "N.s/m")


class Kinematics(NamedTuple):
    """A flange's motion in the network: position, velocity, acceleration (expressions)."""

    pos: Any
    vel: Any
    acc: Any


class Element(Block):
    """Base of the acausal elements. Subclasses declare flanges (``add_pin``) and readable
    variables (``add_variable``) and override what they contribute; ``p``, ``u`` and ``x`` are
    the element's own parameters, inputs and states, as in every block's equations."""

    domain: Domain = ROTATIONAL
    cut: tuple[str, str] | None = None  # (positive, negative) flange of a friction or sensing cut
    cut_rigid = False  # the cut never slips (a torque sensor): its flow is always solved
    drives_by_signal = False  # a causal model's motion (a motion adaptor): the network returns the flow on it

    def __init__(self, name: str, **params: Any) -> None:
        self.variables: dict[str, Quantity] = {}
        super().__init__(name, **params)
        if self.energy_audit:  # readable as element.energy_stored and element.work_<flow> (analysis.energy)
            self.variables["energy_stored"] = Energy
            self.variables.update({f"work_{flow}": Energy for flow, _kind in self.energy_flows})

    # ----- declaration -------------------------------------------------------------------
    def add_pin(self, name: str) -> None:
        """An acausal flange of this element's domain."""
        self.add_flange(name, self.domain.kind)

    def add_variable(self, name: str, quantity: Quantity) -> None:
        """A variable a run records as ``element.name`` (also an output a block can read)."""
        self.variables[name] = quantity
        self.add_output(name, quantity)

    @property
    def pins(self) -> list[str]:
        return list(self.flanges)

    # ----- what the network compiler asks ------------------------------------------------
    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        """Rigid relations between flange positions: (coefficient per flange, constant) meaning
        sum(coefficient * position) = constant; ``support`` is the fixed housing if not declared."""
        return []

    def masses(self, p: dict[str, Any]) -> list[tuple[str, Any]]:
        """(flange, inertia) pairs: inertia that moves with that flange."""
        return []

    def loads(self, k: dict[str, Kinematics], x: Values, u: Values, p: Values, ctx: Values) -> Values:
        """The effort this element exerts on the node at each flange (minus its flange's flow);
        ``ctx`` as for ``sliding_flow``."""
        return {}

    def driver(self, x: dict[str, Any], u: dict[str, Any], p: dict[str, Any]) -> tuple[str, Kinematics] | None:
        """(flange, its motion) for a motion source; None for every other element."""
        return None

    def state_derivatives(self, x: Values, u: Values, p: Values, k: dict[str, Kinematics], ctx: Values) -> Values:
        """Derivatives of the element's own states (a source's reference filter, a bristle
        deflection) at its flanges' motion ``k``."""
        return {}

    def energy(self, k: dict[str, Kinematics], x: Values, u: Values, p: Values, flow: Any) -> tuple[Any, Values]:
        """(energy stored [J], power of each of ``energy_flows`` [W]) for the energy audit
        (``energy=True``, analysis.energy); ``flow``: its cut's solved flow."""
        return 0.0, {}

    load_element: str | None = None  # a friction cut's load: the element whose flow ``ctx["tau"]`` is

    def engaged(self, u: dict[str, Any], p: dict[str, Any]) -> Any:
        """Friction cut: whether a normal force acts (mode 2, free, when not)."""
        return True

    def sliding(self, speed: Any, u: dict[str, Any], p: dict[str, Any]) -> Any:
        """Friction cut: the sliding flow's magnitude at relative speed |speed| >= 0."""
        return 0.0

    def breakaway(self, u: dict[str, Any], p: dict[str, Any]) -> Any:
        """Friction cut: the largest flow the stuck cut holds."""
        return 0.0

    def sliding_flow(self, w: Any, direction: Any, u: Values, p: Values, ctx: Values) -> Any:
        """Friction cut: the signed flow while sliding at relative speed ``w`` in ``direction``
        (+1 / -1; 0: none). ``ctx``: the cut's relative position ``phi`` and, with
        ``load_element``, that element's flow ``tau``. Default: a law symmetric in the speed."""
        return direction * self.sliding(ca.fabs(w), u, p)

    def breakaway_levels(self, u: Values, p: Values, ctx: Values) -> tuple[Any, Any]:
        """Friction cut: the largest flows (>= 0) the stuck cut holds against motion in + and in -."""
        b = self.breakaway(u, p)
        return b, b

    def values_of(self, k: dict[str, Kinematics], x: dict[str, Any], u: dict[str, Any], p: dict[str, Any],
                  flow: Any, mode: Any) -> dict[str, Any]:
        """The element's readable variables; ``flow`` and ``mode`` of its cut (None without one)."""
        return {}

    def network_problem(self) -> str | None:
        """A reason this element cannot take part in a network (checked when it is built)."""
        return None


def _relative(k: dict[str, Kinematics], a: str, b: str) -> Kinematics:
    """The motion of flange ``b`` relative to flange ``a``."""
    return Kinematics(k[b].pos - k[a].pos, k[b].vel - k[a].vel, k[b].acc - k[a].acc)


def table_parameter(name: str, table: Any, unit: str, description: str) -> tuple[Parameter, np.ndarray]:
    """A (speed, value) table as a parameter of the given rows (MSL's mu_pos / tau_pos): speeds
    >= 0 and increasing, values >= 0, at least one row."""
    arr = np.atleast_2d(np.asarray(table, dtype=float))
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ModelError(f"parameter {name}: expected rows of (speed, value), got {table!r}")

    def check(a: np.ndarray) -> str | None:
        if np.any(a[:, 0] < 0) or np.any(np.diff(a[:, 0]) <= 0):
            return "speeds must be >= 0 and increasing"
        if np.any(a[:, 1] < 0):
            return "values must be >= 0"
        return None

    return Parameter(name, arr.tolist(), unit, description, check=check), arr


def interpolate(table: Any, rows: int, speed: Any) -> Any:
    """Piecewise-linear interpolation of a (rows x 2) table at ``speed``, constant beyond its ends."""
    value = table[0, 1]
    for i in range(1, rows):
        w0, w1, v0, v1 = table[i - 1, 0], table[i, 0], table[i - 1, 1], table[i, 1]
        ramp = (ca.fmin(ca.fmax(speed, w0), w1) - w0) / (w1 - w0)
        value = value + ramp * (v1 - v0)
    return value


# ----- the elements, over a domain ----------------------------------------------------------


class FixedBase(Element):
    """A flange fixed at ``phi0`` (``s0``)."""

    def __init__(self, name: str, **params: Any) -> None:
        d = self.domain
        self.parameters = (Parameter(f"{d.pos}0", 0.0, d.pos_q.unit, "fixed position"),)
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_pin("flange")

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange": 1.0}, p[f"{self.domain.pos}0"])]


class InertiaBase(Element):
    """A rigid body between two flanges: J dw/dt = flange_a.tau + flange_b.tau (MSL Inertia / Mass)."""

    stores_energy = True

    def __init__(self, name: str, **params: Any) -> None:
        d = self.domain
        self.parameters = (
            Parameter(d.inertia, 1.0, d.inertia_unit, "inertia", positive=True),
            Parameter(f"{d.pos}_start", 0.0, d.pos_q.unit, "position at t = 0"),
            Parameter(f"{d.vel}_start", 0.0, d.vel_q.unit, "velocity at t = 0"),
        ) + self.extra_parameters()
        super().__init__(name, **params)

    def extra_parameters(self) -> tuple[Parameter, ...]:
        return ()

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.add_variable(d.pos, d.pos_q)
        self.add_variable(d.vel, d.vel_q)
        self.add_variable("a", d.acc_q)

    def length(self, p: dict[str, Any]) -> Any:
        return 0.0

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange_b": 1.0, "flange_a": -1.0}, self.length(p))]

    def masses(self, p: dict[str, Any]) -> list[tuple[str, Any]]:
        return [("flange_a", p[self.domain.inertia])]

    def start_position(self, p: dict[str, Any]) -> Any:
        """flange_a's position at t = 0."""
        return p[f"{self.domain.pos}_start"] - self.length(p) / 2

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        a = k["flange_a"]
        return {self.domain.pos: a.pos + self.length(p) / 2, self.domain.vel: a.vel, "a": a.acc}

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        return 0.5 * p[self.domain.inertia] * k["flange_a"].vel ** 2, {}


class CompliantBase(Element):
    """A massless element between two flanges whose flow is a law of their relative motion; its
    energy: what its spring part stores (``stored``), what its damper part dissipates."""

    energy_flows = (("damping", "dissipated"),)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.add_variable(d.rel_pos, d.pos_q)
        self.add_variable(d.rel_vel, d.vel_q)
        self.add_variable(d.flow, d.flow_q)

    def law(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        raise NotImplementedError

    def loads(self, k, x, u, p, ctx):  # type: ignore[no-untyped-def]
        flow = self.law(_relative(k, "flange_a", "flange_b"), p)  # flange_b.tau = flow, flange_a.tau = -flow
        return {"flange_a": flow, "flange_b": -flow}

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        d, rel = self.domain, _relative(k, "flange_a", "flange_b")
        return {d.rel_pos: rel.pos, d.rel_vel: rel.vel, d.flow: self.law(rel, p)}

    def stored(self, rel: Kinematics, p: Values) -> Any:
        """Energy its spring part stores at the relative motion ``rel``."""
        return 0.0

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        rel = _relative(k, "flange_a", "flange_b")
        stored = self.stored(rel, p)
        return stored, {"damping": (self.law(rel, p) - self.law(rel._replace(vel=0.0), p)) * rel.vel}


def _stiffness(d: Domain) -> Parameter:
    return Parameter("c", 1.0, d.stiffness_unit, "spring constant", lower=0.0)


def _rest_length(d: Domain) -> Parameter:
    return Parameter(f"{d.rel_pos}0", 0.0, d.pos_q.unit, "unstretched spring length")


def _damping(d: Domain) -> Parameter:
    return Parameter("d", 0.0, d.damping_unit, "damping constant", lower=0.0)


class SpringBase(CompliantBase):
    """Linear spring: tau = c (phi_rel - phi_rel0)."""

    def __init__(self, name: str, **params: Any) -> None:
        self.parameters = (_stiffness(self.domain), _rest_length(self.domain))
        super().__init__(name, **params)

    def law(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        return p["c"] * (rel.pos - p[f"{self.domain.rel_pos}0"])

    def stored(self, rel: Kinematics, p: Values) -> Any:
        return 0.5 * p["c"] * (rel.pos - p[f"{self.domain.rel_pos}0"]) ** 2


class DamperBase(CompliantBase):
    """Linear damper: tau = d w_rel."""

    def __init__(self, name: str, **params: Any) -> None:
        self.parameters = (_damping(self.domain),)
        super().__init__(name, **params)

    def law(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        return p["d"] * rel.vel


class SpringDamperBase(CompliantBase):
    """Spring and damper in parallel: tau = c (phi_rel - phi_rel0) + d w_rel."""

    def __init__(self, name: str, **params: Any) -> None:
        d = self.domain
        self.parameters = (_stiffness(d), _damping(d), _rest_length(d))
        super().__init__(name, **params)

    def law(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        return p["c"] * (rel.pos - p[f"{self.domain.rel_pos}0"]) + p["d"] * rel.vel

    def stored(self, rel: Kinematics, p: Values) -> Any:
        return 0.5 * p["c"] * (rel.pos - p[f"{self.domain.rel_pos}0"]) ** 2


class WithSupport(Element):
    """An element with MSL's ``use_support``: a ``support`` flange (its housing), else fixed."""

    def __init__(self, name: str, use_support: bool = False, **params: Any) -> None:
        self.use_support = bool(use_support)
        super().__init__(name, **params)

    def declare_support(self) -> None:
        if self.use_support:
            self.add_pin("support")


class EffortSourceBase(WithSupport):
    """An effort from a signal between ``flange`` and the support (MSL Torque / Force):
    flange.tau = -tau, support.tau = tau."""

    energy_flows = (("actuator", "actuator"),)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange")
        self.declare_support()
        self.add_input(d.flow, d.flow_q, description=f"{d.flow_q.name.lower()} driving the flange")

    def loads(self, k, x, u, p, ctx):  # type: ignore[no-untyped-def]
        return {"flange": u[self.domain.flow], "support": -u[self.domain.flow]}

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        return 0.0, {"actuator": u[self.domain.flow] * (k["flange"].vel - k[GROUND].vel)}


class MotionSourceBase(Element):
    """A flange moved as a signal says, through MSL's reference filter (``exact=False``; the
    exact form needs the signal's derivatives, which a signal port does not carry)."""

    reference = ""  # the input's name

    def __init__(self, name: str, exact: bool = False, **params: Any) -> None:
        if exact:
            raise ModelError(f"block {name}: exact=True needs the derivatives of the reference signal, which a "
                             "signal port does not carry; use the filtered form (exact=False, f_crit)")
        d = self.domain
        self.parameters = (Parameter("f_crit", 50.0, "Hz", "cut-off frequency of the reference filter",
                                     positive=True),
                           Parameter(f"{d.pos}_start", 0.0, d.pos_q.unit, "the flange's position at t = 0"),
                           Parameter(f"{d.vel}_start", 0.0, d.vel_q.unit, "the flange's velocity at t = 0"))
        super().__init__(name, **params)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange")
        self.add_input(self.reference, self.reference_quantity())
        self.add_state(d.pos, d.pos_q, start=f"{d.pos}_start")
        self.add_state(d.vel, d.vel_q, start=f"{d.vel}_start")

    def reference_quantity(self) -> Quantity:
        raise NotImplementedError

    def acceleration(self, x: dict[str, Any], u: dict[str, Any], p: dict[str, Any]) -> Any:
        raise NotImplementedError

    def driver(self, x, u, p):  # type: ignore[no-untyped-def]
        d = self.domain
        return "flange", Kinematics(x[d.pos], x[d.vel], self.acceleration(x, u, p))

    def state_derivatives(self, x, u, p, k, ctx):  # type: ignore[no-untyped-def]
        d = self.domain
        return {d.pos: x[d.vel], d.vel: self.acceleration(x, u, p)}


class SpeedSourceBase(MotionSourceBase):
    """The flange's speed follows ``w_ref`` through a first-order filter (MSL Sources.Speed)."""

    def reference_quantity(self) -> Quantity:
        return self.domain.vel_q

    def acceleration(self, x, u, p):  # type: ignore[no-untyped-def]
        return (u[self.reference] - x[self.domain.vel]) * 2 * np.pi * p["f_crit"]


class PositionSourceBase(MotionSourceBase):
    """The flange's position follows ``phi_ref`` through MSL's second-order Bessel filter
    (Sources.Position: af = 1.3617, bf = 0.6180)."""

    def reference_quantity(self) -> Quantity:
        return self.domain.pos_q

    def acceleration(self, x, u, p):  # type: ignore[no-untyped-def]
        d, w_crit = self.domain, 2 * np.pi * p["f_crit"]
        return ((u[self.reference] - x[d.pos]) * w_crit - 1.3617 * x[d.vel]) * (w_crit / 0.6180)


class FrictionBase(Element):
    """Coulomb friction with an exact stuck phase (MSL PartialFriction): mode -1 / 0 / 1 / 2
    (backward, stuck, forward, free). While stuck the cut is rigid and its flow is solved."""

    energy_flows = (("friction", "dissipated"),)

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        a, b = self.cut or ("", "")  # the flow acts -flow on the positive flange: flow * w_rel is heat
        return 0.0, {"friction": flow * (k[a].vel - k[b].vel)}

    def declare_friction_variables(self, pos: str, vel: str) -> None:
        d = self.domain
        self.add_variable(pos, d.pos_q)
        self.add_variable(vel, d.vel_q)
        self.add_variable(d.flow, d.flow_q)
        self.add_variable("mode", Dimensionless)

    def friction_values(self, k: dict[str, Kinematics], flow: Any, mode: Any, pos: str, vel: str) -> dict[str, Any]:
        a, b = self.cut or ("", "")
        rel = _relative(k, b, a)
        return {pos: rel.pos, vel: rel.vel, self.domain.flow: flow, "mode": mode}


class NormalForceFriction(FrictionBase):
    """Friction pressed by ``fn = fn_max * f_normalized`` (MSL Clutch / Brake): sliding flow
    cgeo * mu(|w_rel|) * fn, breakaway peak * mu(0) * cgeo * fn."""

    def __init__(self, name: str, mu_pos: Any = ((0.0, 0.5),), **params: Any) -> None:
        table, arr = table_parameter("mu_pos", mu_pos, "1", "friction coefficient over relative speed")
        self.table_rows = arr.shape[0]
        self.parameters = (
            Parameter("fn_max", 1.0, "N", "largest normal force", lower=0.0),
            table,
            Parameter("peak", 1.0, "1", "breakaway friction over sliding friction at zero speed", lower=1.0),
            Parameter("cgeo", 1.0, "m" if self.domain is ROTATIONAL else "1",
                      "geometry constant of the friction surfaces", positive=True),
        )
        super().__init__(name, mu_pos=arr, **params)

    def declare_normal_force(self) -> None:
        self.add_input("f_normalized", Dimensionless, description="normal force over fn_max (0..1)")

    def normal_force(self, u: dict[str, Any], p: dict[str, Any]) -> Any:
        return p["fn_max"] * u["f_normalized"]

    def engaged(self, u, p):  # type: ignore[no-untyped-def]
        return self.normal_force(u, p) > 0

    def sliding(self, speed, u, p):  # type: ignore[no-untyped-def]
        return p["cgeo"] * interpolate(p["mu_pos"], self.table_rows, speed) * ca.fmax(self.normal_force(u, p), 0)

    def breakaway(self, u, p):  # type: ignore[no-untyped-def]
        return p["peak"] * p["cgeo"] * p["mu_pos"][0, 1] * ca.fmax(self.normal_force(u, p), 0)


class ClutchBase(NormalForceFriction):
    """Friction between two flanges (MSL Clutch); w_rel = flange_b.w - flange_a.w."""

    cut = ("flange_b", "flange_a")

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.declare_normal_force()
        self.declare_friction_variables(d.rel_pos, d.rel_vel)

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return self.friction_values(k, flow, mode, self.domain.rel_pos, self.domain.rel_vel)


class BrakeBase(NormalForceFriction, WithSupport):
    """Friction between rigidly joined flanges and the support (MSL Brake); w = flange_a.w - support.w."""

    cut = ("flange_a", "support")

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.declare_support()
        self.declare_normal_force()
        self.declare_friction_variables(d.pos, d.vel)

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange_b": 1.0, "flange_a": -1.0}, 0.0)]

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return self.friction_values(k, flow, mode, self.domain.pos, self.domain.vel)


class SupportFrictionBase(FrictionBase, WithSupport):
    """Friction of a bearing from a table of sliding flow over speed (MSL BearingFriction /
    SupportFriction); breakaway peak * table(0); never free."""

    cut = ("flange_a", "support")

    def __init__(self, name: str, table: Any = ((0.0, 1.0),), use_support: bool = False, **params: Any) -> None:
        key = f"{self.domain.flow}_pos"
        param, arr = table_parameter(key, table, self.domain.flow_q.unit, "sliding friction over speed")
        self.table_key, self.table_rows = key, arr.shape[0]
        self.parameters = (param, Parameter("peak", 1.0, "1", "breakaway over sliding friction at zero speed",
                                            lower=1.0))
        super().__init__(name, use_support=use_support, **{key: arr}, **params)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.declare_support()
        self.declare_friction_variables(d.pos, d.vel)

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange_b": 1.0, "flange_a": -1.0}, 0.0)]

    def sliding(self, speed, u, p):  # type: ignore[no-untyped-def]
        return interpolate(p[self.table_key], self.table_rows, speed)

    def breakaway(self, u, p):  # type: ignore[no-untyped-def]
        return p["peak"] * p[self.table_key][0, 1]

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return self.friction_values(k, flow, mode, self.domain.pos, self.domain.vel)


# ----- sensors ------------------------------------------------------------------------------


class AbsoluteSensorBase(Element):
    """Reads one quantity of a flange: ``what`` is "pos" or "vel"."""

    what = "pos"

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange")
        self.add_variable(getattr(d, self.what), d.pos_q if self.what == "pos" else d.vel_q)

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return {getattr(self.domain, self.what): getattr(k["flange"], self.what)}


class RelativeSensorBase(Element):
    """Reads the relative position or speed of flange_b to flange_a; no load on either."""

    what = "pos"

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.add_variable(d.rel_pos if self.what == "pos" else d.rel_vel, d.pos_q if self.what == "pos" else d.vel_q)

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        rel = _relative(k, "flange_a", "flange_b")
        d = self.domain
        return {d.rel_pos: rel.pos} if self.what == "pos" else {d.rel_vel: rel.vel}


class FlowSensorBase(Element):
    """Reads the flow through a rigid cut between flange_a and flange_b (MSL TorqueSensor /
    ForceSensor): tau = flange_a.tau."""

    cut = ("flange_b", "flange_a")
    cut_rigid = True

    def declare(self) -> None:
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.add_variable(self.domain.flow, self.domain.flow_q)

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return {self.domain.flow: -flow}  # the cut's flow is flange_b.tau; MSL reads flange_a.tau


# ----- where a causal model meets a network: adaptors (MSL's General...Adaptor) ---------------


class MotionAdaptorBase(Element):
    """A causal model's motion on a network flange (MSL GeneralAngleToTorqueAdaptor without the
    acceleration input): the signals ``phi``, ``w`` move ``flange``; the output ``tau`` is the torque
    the network's elements exert on it, the one that drives the causal model (a rigid arm's joint
    that takes torque and gives its angle and speed). No network inertia may move rigidly with it,
    since no acceleration comes in; a spring or damper between is fine. Audited (``energy=True``), it
    books the power the causal side puts into the network as ``coupling``: with the causal side's own
    ``coupling`` term, their sum is the energy the coupling created (analysis.energy)."""

    drives_by_signal = True
    energy_flows = (("coupling", "coupling"),)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange")
        self.add_input(d.pos, d.pos_q, description="the causal model's position, moving the flange")
        self.add_input(d.vel, d.vel_q, description="the causal model's velocity")
        self.add_variable(d.flow, d.flow_q)

    def driver(self, x, u, p):  # type: ignore[no-untyped-def]
        return "flange", Kinematics(u[self.domain.pos], u[self.domain.vel], 0.0)

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return {self.domain.flow: flow}

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        return 0.0, {"coupling": -flow * k["flange"].vel}


class EffortAdaptorBase(Element):
    """A causal model's effort on a network flange (MSL GeneralTorqueToAngleAdaptor): the signal
    ``tau`` acts on ``flange`` (a spring or a controller computed elsewhere); the outputs ``phi``, ``w``
    are the flange's motion. Audited, it books the power it puts into the network as ``coupling``."""

    energy_flows = (("coupling", "coupling"),)

    def declare(self) -> None:
        d = self.domain
        self.add_pin("flange")
        self.add_input(d.flow, d.flow_q, description="the causal model's effort on the flange")
        self.add_variable(d.pos, d.pos_q)
        self.add_variable(d.vel, d.vel_q)

    def loads(self, k, x, u, p, ctx):  # type: ignore[no-untyped-def]
        return {"flange": u[self.domain.flow]}

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        return {self.domain.pos: k["flange"].pos, self.domain.vel: k["flange"].vel}

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        return 0.0, {"coupling": u[self.domain.flow] * k["flange"].vel}
