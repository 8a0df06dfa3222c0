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

    def exact_step(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any: ...


class Integrator:
    """x_c(t + h) from x_c(t); ``expand``: the step may be expanded to CasADi SX (faster), which an
    iterative solver inside it forbids; ``kinematic_pairs``: the method needs the (angle, speed)
    pairs of the states."""

    name = ""
    expand = True
    kinematic_pairs = False

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        raise NotImplementedError

    def macro(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        """What ``dense`` needs of one step over a multirate group's period (systems.rate_groups):
        here the step's start and end."""
        return ca.vertcat(xc, self.step(s, t, xc, X, P, held))

    def carries(self, n: int) -> int:
        """The size of ``macro``'s data for ``n`` states."""
        return 2 * n

    def dense(self, s: Stepper, data: Any, theta: float) -> Any:
        """The states at the fraction ``theta`` (0 < theta <= 1) of the step ``macro`` took: here
        linear between its ends (the end itself at 1)."""
        n = data.numel() // 2
        x0, x1 = data[:n], data[n:]
        return x1 if theta == 1 else x0 + theta * (x1 - x0)


INTEGRATORS: dict[str, Integrator] = {}


def register(cls: type[Integrator]) -> type[Integrator]:
    INTEGRATORS[cls.name] = cls()
    return cls


@register
class RK4(Integrator):
    """Classical Runge-Kutta; the modes found at the step's start hold through the stages."""

    name = "rk4"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        k1, k2, k3, k4 = self._stages(s, t, xc, X, P, held)
        return xc + s.h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def macro(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        return ca.vertcat(xc, *self._stages(s, t, xc, X, P, held))

    def carries(self, n: int) -> int:
        return 5 * n

    def dense(self, s: Stepper, data: Any, theta: float) -> Any:
        """RK4's continuous extension (third order; Hairer, Norsett & Wanner, Solving ODE I, II.6):
        x0 + h (b1 k1 + b2 (k2 + k3) + b4 k4), the step itself at theta = 1."""
        n = data.numel() // 5
        x0, k1, k2, k3, k4 = (data[i * n:(i + 1) * n] for i in range(5))
        if theta == 1:
            return x0 + s.h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        b1 = theta - 1.5 * theta ** 2 + 2 / 3 * theta ** 3
        b2 = theta ** 2 - 2 / 3 * theta ** 3
        b4 = -0.5 * theta ** 2 + 2 / 3 * theta ** 3
        return x0 + s.h * (b1 * k1 + b2 * (k2 + k3) + b4 * k4)

    @staticmethod
    def _stages(s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> tuple[Any, Any, Any, Any]:
        h = s.h
        start: dict[str, Any] = {}
        k1 = s.continuous_rhs(t, xc, X, P, held, modes=start)
        k2 = s.continuous_rhs(t + h / 2, xc + h / 2 * k1, X, P, held, start)
        k3 = s.continuous_rhs(t + h / 2, xc + h / 2 * k2, X, P, held, start)
        k4 = s.continuous_rhs(t + h, xc + h * k3, X, P, held, start)
        return k1, k2, k3, k4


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
class Exact(Integrator):
    """Each block's own discretisation over the step (Block.exact_step), its inputs held at the
    step's start: exact for linear dynamics under held inputs (a motor's R-L circuit at the speed of
    the step's start, driven by a sampled voltage), the discrete motor models of drive control."""

    name = "exact"

    def step(self, s: Stepper, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        return s.exact_step(t, xc, X, P, held)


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
