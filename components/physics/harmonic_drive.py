"""The paper joint's own acausal elements, paper B Eq. 12-13: B ddtheta + tau + F = tau_m,
tau = K (theta - q) + D (dtheta - dq), theta the motor angle over the gear ratio N and B the rotor's
inertia times N^2. The rotor (rotational.Inertia) and the gear (rotational.IdealGear) are MSL's; the
drive's friction law on the gear's link side and the joint's compliance are here (assembled in
systems.arm.flexible_joint)."""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.acausal import CompliantBase, FrictionBase, Kinematics, WithSupport
from jointsim.components.block import ModelError, Parameter

from .friction import FrictionModel


class DriveFriction(FrictionBase, WithSupport):
    """A drive's friction law (components.physics.friction: papers A, B) between the rigidly joined
    flange_a / flange_b and the support, with MSL's exact stuck phase (mode -1 / 0 / 1): while stuck
    the cut is rigid and its torque is solved; it breaks away beyond the law's breakaway levels. The
    law reads the link-side angle ``theta`` (flange_a - support) and the load torque ``tau``, the flow
    of the element named ``load`` (the joint's spring, paper B Eq. 16's g(tau)). A law with states
    (LuGre) sticks through them and is a plain load; no law (FrictionModel()) adds nothing."""

    cut: tuple[str, str] | None = ("flange_a", "support")
    BREAKING_SPEED = 1e-12  # rad/s: the speed a stuck cut's sliding law is read at as it breaks away

    def __init__(self, name: str, friction: FrictionModel | None = None, load: str | None = None,
                 use_support: bool = False, **params: Any) -> None:
        self.friction = friction or FrictionModel()
        self.load_element = load
        if not (self.friction.sticks and self.friction.parameters):
            self.cut = None  # no stuck phase of its own: LuGre's bristles, or no friction at all
        self.parameters = self.friction.parameters
        super().__init__(name, use_support=use_support, **params)

    def declare(self) -> None:
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.declare_support()
        self.declare_friction_variables("phi", "w")
        for s in self.friction.states:
            self.add_state(f"fr_{s}", None)

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange_b": 1.0, "flange_a": -1.0}, 0.0)]

    @staticmethod
    def _law_context(ctx: dict[str, Any], theta: Any) -> dict[str, Any]:
        """What the law reads (components.physics.friction's ctx): the load torque and the link angle."""
        return {"tau": ctx.get("tau", 0.0), "theta": theta}

    def sliding_flow(self, w, direction, u, p, ctx):  # type: ignore[no-untyped-def]
        v = ca.if_else(w * direction > 0, w, direction * self.BREAKING_SPEED)  # breaking away: the law's start
        law = self.friction.kinetic(v, p, self._law_context(ctx, ctx["phi"]))
        return ca.if_else(direction == 0, 0.0, law)

    def breakaway_levels(self, u, p, ctx):  # type: ignore[no-untyped-def]
        law_ctx = self._law_context(ctx, ctx["phi"])
        return self.friction.breakaway(+1, p, law_ctx), self.friction.breakaway(-1, p, law_ctx)

    def _stateful_torque(self, k: dict[str, Kinematics], x: dict[str, Any], p: dict[str, Any],
                         ctx: dict[str, Any]) -> Any:
        """The torque of a law that is not a cut: LuGre's from its bristles, none without a law."""
        if not self.friction.states:
            return 0.0
        v = k["flange_a"].vel - k["support"].vel
        fx = {s: x[f"fr_{s}"] for s in self.friction.states}
        return self.friction.torque_with_state(v, fx, p, self._law_context(ctx, k["flange_a"].pos - k["support"].pos))

    def loads(self, k, x, u, p, ctx):  # type: ignore[no-untyped-def]
        if self.cut is not None:
            return {}
        F = self._stateful_torque(k, x, p, ctx)
        return {"flange_a": -F, "support": F}

    def state_derivatives(self, x, u, p, k, ctx):  # type: ignore[no-untyped-def]
        v = k["flange_a"].vel - k["support"].vel
        fx = {s: x[f"fr_{s}"] for s in self.friction.states}
        return {f"fr_{s}": d for s, d in self.friction.state_derivatives(v, fx, p).items()}

    def values_of(self, k, x, u, p, flow, mode):  # type: ignore[no-untyped-def]
        if self.cut is not None:
            return self.friction_values(k, flow, mode, "phi", "w")
        v = k["flange_a"].vel - k["support"].vel
        F = self._stateful_torque(k, x, p, {})  # a stateful law's torque (LuGre's ignores the load)
        return {"phi": k["flange_a"].pos - k["support"].pos, "w": v, "tau": F,
                "mode": ca.sign(v) if self.friction.states else 2.0}

    def energy(self, k, x, u, p, flow):  # type: ignore[no-untyped-def]
        v = k["flange_a"].vel - k["support"].vel
        return 0.0, {"friction": (flow if self.cut is not None else self._stateful_torque(k, x, p, {})) * v}


class JointSpring(CompliantBase):
    """The joint's compliance (paper B Eq. 13) between flange_a (link side) and flange_b (drive side):
    tau = K(phi_rel) + D w_rel with phi_rel = flange_b.phi - flange_a.phi (theta - q). ``curve``:
    "linear" (K) or "three_segment", the harmonic drive's piecewise-linear stiffness (K1 up to T1, K2
    up to T2, K3 beyond; odd-symmetric)."""

    def __init__(self, name: str, curve: str = "linear", **params: Any) -> None:
        self.curve = curve
        self.parameters = spring_parameters(name, curve)
        super().__init__(name, **params)
        check_breakpoints(name, curve, self.values)

    def law(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        return elastic_torque(self.curve, rel.pos, p) + p["D"] * rel.vel

    def stored(self, rel: Kinematics, p: dict[str, Any]) -> Any:
        return elastic_energy(self.curve, rel.pos, p)


def spring_parameters(name: str, curve: str) -> tuple[Parameter, ...]:
    """The joint spring's parameters for ``curve`` ("linear": K; "three_segment": K1..K3, T1, T2), and D;
    another curve is an error naming block ``name``."""
    if curve not in ("linear", "three_segment"):
        raise ModelError(f"block {name}: spring curve '{curve}' must be linear or three_segment")
    damping = (Parameter("D", 20.0, "N.m.s/rad", "damping", lower=0.0),)
    if curve == "linear":
        return (Parameter("K", 72154.0, "N.m/rad", "stiffness (paper B Tab. 2, read as kN.m/rad)",
                          positive=True),) + damping
    return (
        Parameter("K1", 3.1e4, "N.m/rad", "stiffness below T1", positive=True),
        Parameter("K2", 5.0e4, "N.m/rad", "stiffness between T1 and T2", positive=True),
        Parameter("K3", 5.7e4, "N.m/rad", "stiffness above T2", positive=True),
        Parameter("T1", 14.0, "N.m", "first breakpoint torque", positive=True),
        Parameter("T2", 48.0, "N.m", "second breakpoint torque", positive=True),
    ) + damping


def check_breakpoints(name: str, curve: str, values: dict[str, Any]) -> None:
    """The three-segment curve's breakpoints must rise (T2 > T1)."""
    if curve == "three_segment" and values["T2"] <= values["T1"]:
        raise ModelError(f"block {name}: T2 must be larger than T1")


def _breakpoints(p: dict[str, Any]) -> tuple[Any, Any]:
    """The three-segment curve's deflections at T1 and T2."""
    d1 = p["T1"] / p["K1"]
    return d1, d1 + (p["T2"] - p["T1"]) / p["K2"]


def elastic_torque(curve: str, delta: Any, p: dict[str, Any]) -> Any:
    """The spring's elastic torque at deflection ``delta`` (linear, or three segments odd-symmetric)."""
    if curve == "linear":
        return p["K"] * delta
    d1, d2 = _breakpoints(p)
    mag = ca.fabs(delta)
    t = ca.if_else(mag <= d1, p["K1"] * mag,
                   ca.if_else(mag <= d2, p["T1"] + p["K2"] * (mag - d1), p["T2"] + p["K3"] * (mag - d2)))
    return ca.sign(delta) * t


def elastic_energy(curve: str, delta: Any, p: dict[str, Any]) -> Any:
    """Energy stored at deflection ``delta``: the integral of ``elastic_torque``."""
    if curve == "linear":
        return 0.5 * p["K"] * delta**2
    d1, d2 = _breakpoints(p)
    mag = ca.fabs(delta)
    e1, e2 = 0.5 * p["K1"] * d1**2, 0.5 * (p["T1"] + p["T2"]) * (d2 - d1)
    return ca.if_else(mag <= d1, 0.5 * p["K1"] * mag**2,
                      ca.if_else(mag <= d2, e1 + (p["T1"] + 0.5 * p["K2"] * (mag - d1)) * (mag - d1),
                                 e1 + e2 + (p["T2"] + 0.5 * p["K3"] * (mag - d2)) * (mag - d2)))
