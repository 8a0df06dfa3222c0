"""Rigid-body dynamics of a serial arm, whatever describes it (a DH table: manipulator.RigidArm; a
URDF: urdf.URDFArm): from its recursive Newton-Euler inverse dynamics, built symbolically in CasADi,
the mass matrix (the exact Jacobian of RNEA in ddq), gravity, Coriolis (Christoffel symbols of M, so
that dM/dt - 2C is skew-symmetric), forward kinematics, the geometric Jacobian and dJ/dt."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.ports import (
    Acceleration,
    Angle,
    AngularAcceleration,
    AngularVelocity,
    Force,
    Position,
    Quantity,
    Torque,
    Velocity,
)

# joint vector kind -> (revolute quantity, prismatic quantity)
JOINT_QUANTITIES = {"position": (Angle, Position), "speed": (AngularVelocity, Velocity),
                    "acceleration": (AngularAcceleration, Acceleration), "effort": (Torque, Force)}


def solve_spd(A: Any, b: Any) -> Any:
    """x with A x = b for a symmetric positive definite A (the mass matrix), unrolled LDL^T: no
    square roots or pivoting, n divisions; ~80 operations for n = 4 where ca.solve's symbolic QR
    takes ~200 with 4 square roots (each integration stage pays it)."""
    n = A.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    d: list[Any] = [None] * n
    inv_d: list[Any] = [None] * n

    def dot(terms: Any) -> Any:
        return sum(terms, ca.SX(0))

    for j in range(n):
        d[j] = A[j, j] - dot(L[j][k] ** 2 * d[k] for k in range(j))
        inv_d[j] = 1 / d[j]
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - dot(L[i][k] * L[j][k] * d[k] for k in range(j))) * inv_d[j]
    y: list[Any] = []
    for i in range(n):  # L y = b
        y.append(b[i] - dot(L[i][k] * y[k] for k in range(i)))
    x: list[Any] = [None] * n
    for i in reversed(range(n)):  # D L^T x = y
        x[i] = y[i] * inv_d[i] - dot(L[k][i] * x[k] for k in range(i + 1, n))
    return ca.vertcat(*x)


class SerialArm:
    """Symbolic and numeric dynamics of a serial arm (numpy in, numpy out for the public API). A
    subclass gives the recursive Newton-Euler inverse dynamics (``rnea``), the frames (``fk_expr``),
    each joint's axis and point in the base frame (``joint_axes``) and each body's mass and centre
    (``centres``); the mass matrix, gravity, Coriolis, Jacobians and energy follow here."""

    n = 0

    def __init__(self, gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)) -> None:
        n = self.n
        self.gravity_vector = np.asarray(gravity, float)
        q, dq, ddq = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("ddq", n)
        g = ca.SX.sym("g", 3)
        self.q, self.dq = q, dq
        tau = self.rnea(q, dq, ddq, g)
        self._rnea = ca.Function("rnea", [q, dq, ddq, g], [tau])
        M = ca.jacobian(self.rnea(q, ca.SX.zeros(n), ddq, ca.SX.zeros(3)), ddq)
        M = ca.substitute(M, ddq, ca.SX.zeros(n))
        self.M_expr = 0.5 * (M + M.T)
        self._M = ca.Function("M", [q], [self.M_expr])
        self.g_expr = self.rnea(q, ca.SX.zeros(n), ca.SX.zeros(n), g)
        self._g = ca.Function("gravity", [q, g], [self.g_expr])
        C = ca.SX.zeros(n, n)
        dM = [ca.jacobian(self.M_expr[:, j], q) for j in range(n)]  # dM[j][i, k] = dM_ij/dq_k
        for i in range(n):
            for j in range(n):
                for k in range(n):
                    gamma = 0.5 * (dM[j][i, k] + dM[k][i, j] - dM[k][j, i])  # Christoffel
                    C[i, j] += gamma * dq[k]
        self._C = ca.Function("C", [q, dq], [C])
        T, frames = self.fk_expr(q)
        self.T_expr, self.frames = T, frames
        self._T = ca.Function("fk", [q], [T])
        J = self.jacobian_expr(q)
        self.J_expr = J
        self._J = ca.Function("J", [q], [J])
        dJ = ca.reshape(ca.jtimes(ca.reshape(J, 6 * n, 1), q, dq), 6, n)
        self._dJ = ca.Function("dJ", [q, dq], [dJ])
        self._energy = ca.Function("energy", [q, dq, g], [self.energy_expr(q, dq, g)])
        xt = self.task_expr(q)
        self.task_size = int(xt.size1())  # 4 for paper B's arm ([x, y, z, pitch]), 6 for a URDF arm (pose)
        self._task = ca.Function("task", [q], [xt])
        self._task_J = ca.Function("task_J", [q], [ca.jacobian(xt, q)])

    # ----- what a subclass gives -----------------------------------------------------------
    def rnea(self, q: Any, dq: Any, ddq: Any, g: Any) -> Any:
        """Joint torques (forces at prismatic joints) for motion (q, dq, ddq) under gravity g."""
        raise NotImplementedError

    def fk_expr(self, q: Any) -> tuple[Any, list[Any]]:
        """(tool pose 4x4, the frames joint_axes and centres read) in the base frame."""
        raise NotImplementedError

    def joint_axes(self, frames: list[Any]) -> list[tuple[Any, Any, bool]]:
        """Per joint (unit axis, a point on it, prismatic?) in the base frame."""
        raise NotImplementedError

    def centres(self, frames: list[Any]) -> list[tuple[float, Any]]:
        """Per body (mass, centre of mass in the base frame)."""
        raise NotImplementedError

    def task_expr(self, q: Any) -> Any:
        """Task coordinates (the tool's pose as the controllers use it)."""
        raise NotImplementedError

    def task_wrench_expr(self, q: Any, F: Any) -> Any:
        """The tool wrench [f; m] (base frame, N and N.m) that does the work of the task forces ``F``
        on the task coordinates: J^T [f; m] = J_task^T F."""
        raise NotImplementedError

    @property
    def prismatic(self) -> list[bool]:
        """Per joint: whether it slides (a prismatic joint: metres and newtons, not radians and N.m)."""
        return [False] * self.n

    def joint_quantity(self, kind: str) -> Quantity:
        """The quantity of the arm's joint vectors, ``kind`` position | speed | acceleration | effort:
        Angle(n) and the like for an arm of revolute joints; with a prismatic joint each element
        carries its own unit ("rad, m, rad"), so a prismatic joint's metres are not labelled radians."""
        revolute, prismatic = JOINT_QUANTITIES[kind]
        slides = self.prismatic
        if not any(slides):
            return revolute(self.n)
        units = ", ".join(prismatic.unit if s else revolute.unit for s in slides)
        return Quantity(f"Joint{kind.capitalize()}", units, self.n)

    # ----- symbolic ----------------------------------------------------------------------
    def jacobian_expr(self, q: Any) -> Any:
        """Geometric Jacobian (6 x n: linear rows first) of the tool frame origin."""
        T, frames = self.fk_expr(q)
        pe = T[:3, 3]
        cols = []
        for z, point, prismatic in self.joint_axes(frames):
            cols.append(ca.vertcat(z, ca.SX.zeros(3)) if prismatic else ca.vertcat(ca.cross(z, pe - point), z))
        return ca.horzcat(*cols)

    def energy_expr(self, q: Any, dq: Any, g: Any) -> Any:
        """Kinetic + gravitational potential energy [J]."""
        _, frames = self.fk_expr(q)
        M = ca.substitute(self.M_expr, self.q, q)
        pot = 0
        for mass, centre in self.centres(frames):
            pot -= mass * ca.dot(g, centre)
        return 0.5 * ca.mtimes([dq.T, M, dq]) + pot

    def forward_dynamics_expr(self, q: Any, dq: Any, tau: Any, f_ext: Any, g: Any) -> Any:
        """ddq from M ddq = tau + J^T F_ext - (C dq + g) (RNEA with ddq = 0 gives C dq + g)."""
        M = ca.substitute(self.M_expr, self.q, q)
        J = ca.substitute(self.J_expr, self.q, q)
        bias = self.rnea(q, dq, ca.SX.zeros(self.n), g)
        return solve_spd(M, tau + ca.mtimes(J.T, f_ext) - bias)

    # ----- numeric API -------------------------------------------------------------------
    def mass_matrix(self, q: Any) -> np.ndarray:
        return np.array(self._M(q))

    def coriolis(self, q: Any, dq: Any) -> np.ndarray:
        return np.array(self._C(q, dq))

    def gravity_expr(self, q: Any, g: Any) -> Any:
        """g(q) for symbolic q and gravity vector g, for controllers built in CasADi."""
        return self._g(q, g)

    def coriolis_expr(self, q: Any, dq: Any) -> Any:
        """C(q, dq) for symbolic q, dq (Christoffel symbols of M), for controllers built in CasADi."""
        return self._C(q, dq)

    def gravity(self, q: Any) -> np.ndarray:
        return np.array(self._g(q, self.gravity_vector)).ravel()

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        return np.array(self._rnea(q, dq, ddq, self.gravity_vector)).ravel()

    def forward_kinematics(self, q: Any) -> np.ndarray:
        return np.array(self._T(q))

    def jacobian(self, q: Any) -> np.ndarray:
        return np.array(self._J(q))

    def jacobian_dot(self, q: Any, dq: Any) -> np.ndarray:
        return np.array(self._dJ(q, dq))

    def energy(self, q: Any, dq: Any) -> float:
        return float(self._energy(q, dq, self.gravity_vector))

    def task(self, q: Any) -> np.ndarray:
        """The task coordinates of the tool (``task_expr``)."""
        return np.array(self._task(q)).ravel()

    def task_jacobian(self, q: Any) -> np.ndarray:
        return np.array(self._task_J(q))

    def inverse_task(self, x: Any, q_guess: Any, iterations: int = 50) -> np.ndarray:
        """Joint angles reaching task coordinates x (Newton from q_guess)."""
        q = np.asarray(q_guess, float).copy()
        for _ in range(iterations):
            err = np.asarray(x, float) - self.task(q)
            if np.linalg.norm(err) < 1e-12:
                break
            J = self.task_jacobian(q)
            q += np.linalg.solve(J, err) if J.shape[0] == J.shape[1] else np.linalg.lstsq(J, err, rcond=None)[0]
        return q
