"""Pluggable joint friction models (link-side torque that opposes motion), as CasADi expressions.

Each model gives its parameters (merged into the harmonic drive's), its kinetic friction
``kinetic(v, p, ctx)`` for v != 0, and its breakaway level ``breakaway(sign, p, ctx)`` used by the
stick logic of static models (Karnopp): while |v| < v_eps and the applied torque stays below
breakaway, the joint sticks. LuGre instead carries a bristle state and sticks by itself.
``ctx`` holds the load torque ``tau`` [N.m] and the link-side angle ``theta`` [rad].
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components import fastmath
from jointsim.components.block import Block, ModelError, Parameter

Ctx = dict[str, Any]


def karnopp(block: Block, v: Any, applied: Any, up: Any, down: Any, inertia: Any, v_eps: Any, t_stick: Any,
            kinetic: Any, linearise_sliding: bool = True, h: Any = 0.0) -> Any:
    """Karnopp stick-slip (Karnopp 1985), the one helper for every static friction in the library:
    inside the stick band |v| < v_eps, friction cancels the applied force up to its breakaway
    levels (``up`` for motion in +, ``down`` in -, both >= 0) and damps v to zero within t_stick;
    outside it, or beyond breakaway, it is ``kinetic`` / the breakaway level. Stick or slip is a
    mode of ``block`` (Block.mode): decided at each step's start and kept through the stages. A speed
    that sliding friction would take through zero within the step ``h`` counts as in the band (the
    acausal networks' rule): a band narrower than one step's speed change would otherwise be jumped,
    friction would flip sign inside the step, and the joint would chatter at the step rate. With
    ``linearise_sliding`` (a drive) a linearisation takes it as sliding (the kinetic law's local slope;
    a Coulomb level adds none): a drive stuck at rest would otherwise be a rigid lock and its loop
    would show no gain at all; without it (an object held in the environment) as found."""
    stops = v * (v + h * (applied - kinetic) / inertia) <= 0  # sliding would reach v = 0 within the step
    slow = block.mode("stick_band", ca.logic_or(ca.fabs(v) < v_eps, stops),
                      small_signal=False if linearise_sliding else None)
    holds = block.mode("holds", ca.logic_and(applied <= up, applied >= -down))
    stick = applied + inertia * v / t_stick
    breaking = ca.if_else(applied > 0, up, -down)
    return ca.if_else(slow, ca.if_else(holds, stick, breaking), kinetic)


class FrictionModel:
    """Base: no friction. ``states`` are extra continuous states (LuGre's bristle deflection)."""

    name = "none"
    parameters: tuple[Parameter, ...] = ()
    states: tuple[str, ...] = ()
    sticks = True  # static model: the harmonic drive applies the Karnopp stick logic
    ripple_periods = 0.0  # position ripple periods per wave-generator turn (0: none)
    ratio = 0.0  # the gear ratio the ripple turns with

    def default_values(self) -> dict[str, Any]:
        """The law's parameter values as built, by name."""
        return {prm.name: prm.default for prm in self.parameters}

    def ripple_wave(self, theta: Any) -> Any:
        """sin(n N theta): the harmonic drive's position ripple (paper B Eq. 16's H(theta) per unit H)."""
        return fastmath.sin(self.ripple_periods * self.ratio * theta)  # polynomial: evaluated per stage

    def kinetic(self, v: Any, p: dict[str, Any], ctx: Ctx) -> Any:
        return 0 * v

    def breakaway(self, sign: int, p: dict[str, Any], ctx: Ctx) -> Any:
        """Largest static friction for motion starting in direction ``sign`` (+1 / -1), >= 0."""
        return sign * self.kinetic(sign * 1e-9, p, ctx)

    def state_derivatives(self, v: Any, x: dict[str, Any], p: dict[str, Any]) -> dict[str, Any]:
        return {}

    def level_shift(self, values: dict[str, Any], delta: float) -> dict[str, Any]:
        """Run-time values with the kinetic level raised by ``delta`` [N.m]: none without friction."""
        return {}

    def torque_with_state(self, v: Any, x: dict[str, Any], p: dict[str, Any], ctx: Ctx) -> Any:
        raise NotImplementedError


def viscous_curve(v: Any, c: Any, d: Any) -> Any:
    """Paper A model 1, kinetic + viscous: T(v) = c v + d."""
    return c * v + d


def cubic_curve(v: Any, k0: Any, k1: Any, k2: Any, k3: Any) -> Any:
    """Paper A model 2, Tuttle's cubic: T(v) = k0 + k1 v + k2 v^2 + k3 v^3."""
    return k0 + k1 * v + k2 * v**2 + k3 * v**3


def stribeck_curve(v: Any, a: Any, b: Any, c: Any, d: Any) -> Any:
    """Paper A Eq. 6, T(v) = a exp(-b v) + c v + d: the one definition that the plant model, the
    identification's fits and the friction compensation evaluate (on numbers and numpy arrays, or
    on CasADi expressions)."""
    symbolic = any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in (v, b))  # a number v with a symbolic b too
    exp = ca.exp if symbolic else np.exp
    return a * exp(-b * v) + c * v + d


def gaussian_stribeck(v: Any, vs: Any) -> Any:
    """exp(-(v / vs)^2): the Gaussian Stribeck decay of LuGre's g(v) and paper B's regressor (Eq. 14-16),
    defined once."""
    return ca.exp(-((v / vs) ** 2))


def _directional(v: Any, pos: Any, neg: Any) -> Any:
    return ca.if_else(v >= 0, pos, neg)


class CurveFriction(FrictionModel):
    """A kinetic law T = curve(v, *coefficients) with one coefficient set per direction: the form of
    paper A's fitted models. ``curve`` is the single definition: the plant evaluates it on CasADi
    expressions, analysis.friction_id fits it on numpy arrays (a subclass registered in MODELS is
    fitted by ``jointsim identify`` with no other change)."""

    coefficients: tuple[str, ...] = ()
    units = ""
    linear = False  # linear in its coefficients: fitted by exact least squares

    @staticmethod
    def curve(v: Any, *k: Any) -> Any:
        raise NotImplementedError

    def __init__(self, pos: tuple[float, ...], neg: tuple[float, ...]) -> None:
        n = len(self.coefficients)
        for label, coef in (("positive", pos), ("negative", neg)):
            if len(coef) != n:
                raise ModelError(f"{self.name} friction ({label} direction) needs {n} coefficients "
                                 f"{', '.join(self.coefficients)}; got {len(coef)}")
        names = ", ".join(self.coefficients)
        self.parameters = (Parameter("fr_pos", tuple(pos), self.units, f"{names} for v > 0"),
                           Parameter("fr_neg", tuple(neg), self.units, f"{names} for v < 0"))

    level = ""  # the coefficient that is the curve's constant kinetic level (level_shift)

    def with_ripple(self, H: float, ratio: float, periods: float = 2.0) -> CurveFriction:
        """Add the harmonic drive's position ripple H sin(n N theta) in the direction of motion (paper B
        Eq. 16's H(theta); n periods per wave-generator turn, N the gear ratio); H = 0 adds nothing."""
        if H > 0:
            self.ratio, self.ripple_periods = float(ratio), float(periods)
            self.parameters += (Parameter("fr_H", float(H), "N.m", "position ripple amplitude", lower=0.0),)
        return self

    def coefficient_values(self, p: dict[str, Any], sign: int) -> list[Any]:
        """The coefficients for motion in direction ``sign`` (+1 / -1), in ``coefficients`` order."""
        k = p["fr_pos"] if sign > 0 else p["fr_neg"]
        return [k[i] for i in range(len(self.coefficients))]

    def kinetic(self, v: Any, p: dict[str, Any], ctx: Ctx) -> Any:
        curve = _directional(v, self.curve(v, *self.coefficient_values(p, +1)),
                             self.curve(v, *self.coefficient_values(p, -1)))
        if not self.ripple_periods:
            return curve
        return curve + ca.sign(v) * p["fr_H"] * self.ripple_wave(ctx["theta"])

    def level_shift(self, values: dict[str, Any], delta: float) -> dict[str, Any]:
        """Run-time values with the kinetic level raised by ``delta`` [N.m] in both directions (a
        trial-to-trial variation): ``values`` are the law's current ones by parameter name."""
        i = self.coefficients.index(self.level)
        pos, neg = list(values["fr_pos"]), list(values["fr_neg"])
        pos[i], neg[i] = pos[i] + delta, neg[i] - delta
        return {"fr_pos": tuple(pos), "fr_neg": tuple(neg)}


class ViscousCoulomb(CurveFriction):
    """Paper A model 1 (kinetic + viscous, 2 parameters per direction): T = c v + d."""

    name = "viscous"
    coefficients = ("c", "d")
    linear = True
    curve = staticmethod(viscous_curve)

    def __init__(self, c_pos: float = 10.0, d_pos: float = 5.0, c_neg: float = 10.0, d_neg: float = -5.0) -> None:
        self.parameters = (
            Parameter("fr_c_pos", c_pos, "N.m.s/rad", "viscous coefficient, v > 0", lower=0.0),
            Parameter("fr_d_pos", d_pos, "N.m", "kinetic level, v > 0", lower=0.0),
            Parameter("fr_c_neg", c_neg, "N.m.s/rad", "viscous coefficient, v < 0", lower=0.0),
            Parameter("fr_d_neg", d_neg, "N.m", "kinetic level, v < 0", upper=0.0),
        )

    def coefficient_values(self, p: dict[str, Any], sign: int) -> list[Any]:
        side = "pos" if sign > 0 else "neg"  # named, bounded parameters: a negative slope is refused
        return [p[f"fr_c_{side}"], p[f"fr_d_{side}"]]

    def level_shift(self, values: dict[str, Any], delta: float) -> dict[str, Any]:
        return {"fr_d_pos": values["fr_d_pos"] + delta, "fr_d_neg": values["fr_d_neg"] - delta}


class Cubic(CurveFriction):
    """Paper A model 2 (Tuttle's cubic, 4 parameters per direction): T = k0 + k1 v + k2 v^2 + k3 v^3."""

    name = "cubic"
    coefficients = ("k0", "k1", "k2", "k3")
    units = "N.m, N.m.s/rad, ..."
    level = "k0"
    linear = True
    curve = staticmethod(cubic_curve)

    def __init__(self, pos: tuple[float, float, float, float] = (5.0, 10.0, 0.0, 0.0),
                 neg: tuple[float, float, float, float] = (-5.0, 10.0, 0.0, 0.0)) -> None:
        super().__init__(pos, neg)


class Stribeck(CurveFriction):
    """Paper A Eq. 6 (4 parameters per direction, Tab. 2 layout): T(v) = a exp(-b v) + c v + d."""

    name = "stribeck"
    coefficients = ("a", "b", "c", "d")
    units = "N.m, s/rad, N.m.s/rad, N.m"
    level = "d"
    curve = staticmethod(stribeck_curve)

    def __init__(self, pos: tuple[float, float, float, float] = (4.0, 50.0, 10.0, 5.0),
                 neg: tuple[float, float, float, float] = (-4.0, -50.0, 10.0, -5.0)) -> None:
        super().__init__(pos, neg)


class LuGre(FrictionModel):
    """LuGre (Canudas de Wit et al. 1995): dz/dt = v - sigma0 |v| z / g(v),
    F = sigma0 z + sigma1 dz/dt + sigma2 v, g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)."""

    name = "lugre"
    states = ("z",)
    sticks = False

    def __init__(self, Fc: float = 5.0, Fs: float = 7.0, vs: float = 0.01, sigma0: float = 1e5,
                 sigma1: float = 300.0, sigma2: float = 10.0) -> None:
        self.parameters = (
            Parameter("fr_Fc", Fc, "N.m", "Coulomb level", positive=True),
            Parameter("fr_Fs", Fs, "N.m", "static level (>= Fc)", positive=True),
            Parameter("fr_vs", vs, "rad/s", "Stribeck velocity", positive=True),
            Parameter("fr_sigma0", sigma0, "N.m/rad", "bristle stiffness", positive=True),
            Parameter("fr_sigma1", sigma1, "N.m.s/rad", "bristle damping", lower=0.0),
            Parameter("fr_sigma2", sigma2, "N.m.s/rad", "viscous coefficient", lower=0.0),
        )

    def level_shift(self, values: dict[str, Any], delta: float) -> dict[str, Any]:
        return {"fr_Fc": values["fr_Fc"] + delta, "fr_Fs": values["fr_Fs"] + delta}

    def _g(self, v: Any, p: dict[str, Any]) -> Any:
        return p["fr_Fc"] + (p["fr_Fs"] - p["fr_Fc"]) * gaussian_stribeck(v, p["fr_vs"])

    def state_derivatives(self, v: Any, x: dict[str, Any], p: dict[str, Any]) -> dict[str, Any]:
        return {"z": v - p["fr_sigma0"] * ca.fabs(v) * x["z"] / self._g(v, p)}

    def torque_with_state(self, v: Any, x: dict[str, Any], p: dict[str, Any], ctx: Ctx) -> Any:
        dz = self.state_derivatives(v, x, p)["z"]
        return p["fr_sigma0"] * x["z"] + p["fr_sigma1"] * dz + p["fr_sigma2"] * v

    def kinetic(self, v: Any, p: dict[str, Any], ctx: Ctx) -> Any:
        """Steady-state curve (dz/dt = 0): g(v) sgn(v) + sigma2 v."""
        return self._g(v, p) * ca.sign(v) + p["fr_sigma2"] * v


class PaperBFriction(FrictionModel):
    """Paper B Eq. 14-16 (reconstructed): F = Y(v, tau, theta) K_F with
    Y = [sgn v, g(tau) exp(-(v/v_s)^2) sgn v, v, sin(n_r N theta)], K_F = [a0, a1, a2, H],
    g(tau) = 1 + g1 |tau| (our choice of the garbled load factor: g(0) = 1, rising with |tau|).
    Static friction at zero load is a0 + a1; the ripple is n_r periods per wave-generator turn."""

    name = "paper_b"

    def __init__(self, a0: float = 6.0, a1: float = 3.0, a2: float = 12.0, H: float = 0.6, v_s: float = 0.0065,
                 g1: float = 0.002, ratio: float = 160.0, ripple_periods: float = 2.0) -> None:
        self.ratio, self.ripple_periods = ratio, ripple_periods
        self.parameters = (
            Parameter("fr_a0", a0, "N.m", "Coulomb level (paper B alpha_0)", lower=0.0),
            Parameter("fr_a1", a1, "N.m", "Stribeck excess at zero load (alpha_1)", lower=0.0),
            Parameter("fr_a2", a2, "N.m.s/rad", "viscous coefficient (alpha_2)", lower=0.0),
            Parameter("fr_H", H, "N.m", "position ripple amplitude H(theta)", lower=0.0),
            Parameter("fr_vs", v_s, "rad/s", "Stribeck velocity (paper B Tab. 2)", positive=True),
            Parameter("fr_g1", g1, "1/(N.m)", "load factor slope g1", lower=0.0),
        )

    def regressor(self, v: Any, p: dict[str, Any], ctx: Ctx) -> Any:
        """Y(v, tau, theta) as a 1 x 4 row (the adaptive compensator uses the same Y)."""
        sgn = ca.sign(v)
        load = 1 + p["fr_g1"] * ca.fabs(ctx["tau"])
        ripple = self.ripple_wave(ctx["theta"])
        return ca.horzcat(sgn, load * gaussian_stribeck(v, p["fr_vs"]) * sgn, v, ripple)

    def coefficients(self, p: dict[str, Any]) -> Any:
        return ca.vertcat(p["fr_a0"], p["fr_a1"], p["fr_a2"], p["fr_H"])

    def kinetic(self, v: Any, p: dict[str, Any], ctx: Ctx) -> Any:
        return ca.mtimes(self.regressor(v, p, ctx), self.coefficients(p))

    def level_shift(self, values: dict[str, Any], delta: float) -> dict[str, Any]:
        return {"fr_a0": values["fr_a0"] + delta}

    def breakaway(self, sign: int, p: dict[str, Any], ctx: Ctx) -> Any:
        load = 1 + p["fr_g1"] * ca.fabs(ctx["tau"])
        ripple = p["fr_H"] * self.ripple_wave(ctx["theta"])
        return ca.fmax(p["fr_a0"] + p["fr_a1"] * load + sign * ripple, 0)


MODELS = {m.name: m for m in (FrictionModel, ViscousCoulomb, Cubic, Stribeck, LuGre, PaperBFriction)}


def from_params(section: dict[str, Any], joint: int, ratio: float) -> FrictionModel:
    """The friction of joint ``joint`` (0-based) from a parameter set's [friction] section."""
    model = section.get("model", "none")

    def pick(key: str, default: float) -> float:
        v = section.get(key, default)
        return float(np.atleast_1d(v)[joint] if np.ndim(v) else v)

    if model == "paper_b":
        return PaperBFriction(a0=pick("coulomb_Nm", 6.0), a1=pick("static_Nm", 9.0) - pick("coulomb_Nm", 6.0),
                              a2=pick("viscous_Nms_per_rad", 12.0), H=pick("ripple_Nm", 0.0),
                              v_s=pick("stribeck_velocity_rad_per_s", 0.0065), g1=pick("load_factor", 0.0),
                              ratio=ratio, ripple_periods=pick("ripple_periods_per_rev", 2.0))
    if model == "lugre":
        return LuGre(Fc=pick("coulomb_Nm", 5.0), Fs=pick("static_Nm", 7.0),
                     vs=pick("stribeck_velocity_rad_per_s", 0.01), sigma0=pick("sigma0_Nm_per_rad", 1e5),
                     sigma1=pick("sigma1_Nms_per_rad", 300.0), sigma2=pick("viscous_Nms_per_rad", 10.0))
    if model == "stribeck":  # paper A Eq. 6, one [a, b, c, d] per joint and direction
        try:
            pos, neg = section["stribeck_pos"][joint], section["stribeck_neg"][joint]
        except (KeyError, IndexError):
            raise ModelError(f"[friction] model 'stribeck' needs stribeck_pos and stribeck_neg with an "
                             f"[a, b, c, d] for joint {joint + 1}") from None
        unit = float(section.get("stribeck_torque_unit_Nm", 1.0))  # a table printed in other torque units
        pos, neg = ([k * unit if i != 1 else k for i, k in enumerate(row)] for row in (pos, neg))  # b: s/rad
        return Stribeck(tuple(pos), tuple(neg)).with_ripple(pick("ripple_Nm", 0.0), ratio,
                                                           pick("ripple_periods_per_rev", 2.0))
    if model == "viscous":
        c, d = pick("viscous_Nms_per_rad", 10.0), pick("coulomb_Nm", 5.0)
        return ViscousCoulomb(c, d, c, -d)
    if model == "none":
        return FrictionModel()
    raise ModelError(f"[friction] model '{model}' is not one of {', '.join(MODELS)}")
