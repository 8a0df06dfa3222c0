"""Integration methods for the continuous states over one base step, one class each, registered by
name: adding a method is one class here. Each ``step`` sees the step's ``Stepper`` (the right-hand
side of every symbolic continuous block together, with discrete and FMU outputs held)."""

from __future__ import annotations

from typing import Any, Protocol

import casadi as ca


class Stepper(Protocol):
    """What a method's step reads of systems.stepper.Stepper (named here, not imported: the stepper
    imports this module)."""

    h: float
    kinematic_pairs: list[tuple[int, int]]

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None) -> Any: ...

    def xc_of(self, X: Any) -> Any: ...


class Integrator:
    """x_c(t + h) from x_c(t); ``expand``: the step may be expanded to CasADi SX (faster), which an
    iterative solver inside it forbids; ``kinematic_pairs``: the method needs the (angle, speed)
    pairs of the states."""

    name = ""
    expand = True
    kinematic_pairs = False

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        raise NotImplementedError


INTEGRATORS: dict[str, Integrator] = {}


def register(cls: type[Integrator]) -> type[Integrator]:
    INTEGRATORS[cls.name] = cls()
    return cls


@register
class RK4(Integrator):
    """Classical Runge-Kutta; the modes found at the step's start hold through the stages."""

    name = "rk4"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        h = s.h
        start: dict[str, Any] = {}
        k1 = s.continuous_rhs(t, xc, X, P, held, modes=start)
        k2 = s.continuous_rhs(t + h / 2, xc + h / 2 * k1, X, P, held, start)
        k3 = s.continuous_rhs(t + h / 2, xc + h / 2 * k2, X, P, held, start)
        k4 = s.continuous_rhs(t + h, xc + h * k3, X, P, held, start)
        return xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@register
class RK3(Integrator):
    """Kutta's third-order method: three evaluations per step (RK4's accuracy is rarely needed on a
    step set by a 20 kHz controller); the modes found at the step's start hold through the stages."""

    name = "rk3"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        h = s.h
        start: dict[str, Any] = {}
        k1 = s.continuous_rhs(t, xc, X, P, held, modes=start)
        k2 = s.continuous_rhs(t + h / 2, xc + h / 2 * k1, X, P, held, start)
        k3 = s.continuous_rhs(t + h, xc - h * k1 + 2 * h * k2, X, P, held, start)
        return xc + h / 6 * (k1 + 4 * k2 + k3)


@register
class Euler(Integrator):
    """Explicit Euler."""

    name = "euler"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        return xc + s.h * s.continuous_rhs(t, xc, X, P, held)


@register
class Heun(Integrator):
    """Heun's method (explicit trapezoid, second order): two evaluations per step, the modes of the
    step's start held through both."""

    name = "heun"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        start: dict[str, Any] = {}
        k1 = s.continuous_rhs(t, xc, X, P, held, modes=start)
        k2 = s.continuous_rhs(t + s.h, xc + s.h * k1, X, P, held, start)
        return xc + s.h / 2 * (k1 + k2)


@register
class SemiImplicitEuler(Integrator):
    """Semi-implicit (symplectic) Euler: one evaluation per step, positions moved with the new
    velocities (the pairs x' = v found in the equations)."""

    name = "symplectic"
    kinematic_pairs = True

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        x1 = xc + s.h * s.continuous_rhs(t, xc, X, P, held)
        if not s.kinematic_pairs:
            return x1
        parts = [x1[i] for i in range(xc.numel())]
        for i, j in s.kinematic_pairs:
            parts[i] = xc[i] + s.h * x1[j]
        return ca.vertcat(*parts)


@register
class BackwardEuler(Integrator):
    """Backward Euler with Newton's method (stiff contact): solve z = xc + h f(t + h, z)."""

    name = "implicit"
    expand = False

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        names = list(held)
        ts, Xs, Ps = ca.MX.sym("t"), ca.MX.sym("X", X.numel()), ca.MX.sym("P", P.numel())
        hs = {p: ca.MX.sym(f"held_{i}", held[p].numel()) for i, p in enumerate(names)}
        z = ca.MX.sym("z", xc.numel())
        res = z - s.xc_of(Xs) - s.h * s.continuous_rhs(ts + s.h, z, Xs, Ps, hs)
        args = ca.vertcat(ts, Xs, Ps, *[hs[p] for p in names])
        residual = ca.Function("be_residual", [z, args], [res])
        solver = ca.rootfinder("be_newton", "newton", residual, {"abstol": 1e-12, "max_iter": 50})
        return solver(xc, ca.vertcat(t, X, P, *[held[p] for p in names]))
