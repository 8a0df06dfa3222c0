"""Virtual decomposition control (paper B Eq. 7-11; W.-H. Zhu's VDC) for a serial chain, and the
classical Cartesian impedance law it is compared with (Eq. 6), both as CasADi expressions.

Frames per link i: A(i) on joint i's axis, attached to link i (DH frame i-1 turned by q_i about
z), and B(i) at the link end (DH frame i). Twists V = [v; w] and wrenches F = [f; m] are expressed
in the local frame; U is the force/moment transformation F_a = aU_b F_b, and twists go the other
way, V_b = aU_b^T V_a.
- required joint motion (Eq. 7): dq_r = dq_d + lambda (q_d - q), ddq_r = ddq_d + lambda (dq_d - dq)
- twists base to tip (Eq. 8): V_A(i) = U^T V_B(i-1) + z dq_i, V_B(i) = U^T V_A(i), also for V_r;
  dV_r is their exact time derivative (q moves with dq, dq_r with ddq_r)
- rigid-body required wrench (Eq. 10): f_r = M_A dV_r + V x* (M_A V_r) + M_A [-R^T g; 0]
- wrenches tip to base (Eq. 9): F_B(n) = the tip wrench, F_A(i) = f_r(i) + U F_B(i),
  F_B(i-1) = U F_A(i); required torque (Eq. 11): tau_r(i) = z^T F_A(i).
The Coriolis term V x* M V_r is linear in V_r and equals the Newton-Euler bias when V_r = V, so
with dq_r = dq VDC is exactly inverse dynamics; for dq_r != dq it equals the joint-space law
M ddq_r + C_vdc(q, dq) dq_r + g with the C_vdc this wrench induces (``matrix_form``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.physics.manipulator import Link
from jointsim.components.physics.urdf import Chain, axis_rotation

Z = ca.DM([0, 0, 0, 0, 0, 1])  # joint axis in twist coordinates [v; w]


def skew(v: Any) -> Any:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def force_transform(R: Any, r: Any) -> Any:
    """aU_b: wrench in frame b -> frame a (R = aR_b, r = origin of b in a)."""
    return ca.vertcat(ca.horzcat(R, ca.DM.zeros(3, 3)), ca.horzcat(ca.mtimes(skew(r), R), R))


def cross_force(V: Any) -> Any:
    """The spatial force cross product V x* for V = [v; w]."""
    v, w = V[:3], V[3:]
    return ca.vertcat(ca.horzcat(skew(w), ca.DM.zeros(3, 3)), ca.horzcat(skew(v), skew(w)))


@dataclass(frozen=True)
class VDCBody:
    """One rigid body of the chain in its frame A(i), on joint i's axis after the joint's motion:
    ``mount`` is the joint frame before the motion in the previous body's frame (as aU_b; None: the
    base frame itself), ``axis`` the unit joint axis in A(i), ``inertia`` the 6x6 spatial inertia in A(i)."""

    mount: Any
    axis: tuple[float, float, float]
    prismatic: bool
    offset: float
    inertia: Any


def spatial_inertia(mass: float, com: Any, inertia: Any) -> Any:
    """The 6x6 spatial inertia [[m I, -m S(c)], [m S(c), I_c - m S(c)^2]] of a body in a frame where its
    centre of mass is ``com`` and ``inertia`` its inertia about that centre."""
    c = np.asarray(com, float)
    S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return ca.DM(np.block([[mass * np.eye(3), -mass * S], [mass * S, np.asarray(inertia) - mass * S @ S]]))


class VDCChain:
    """The VDC recursion of one serial chain of rigid bodies (``bodies``, base to tip) with the tool
    frame at ``tip`` (aU_b of the tool frame in the last body's frame). ``from_dh`` and ``from_urdf``
    build the chain of either description; ``of(arm)`` picks by the arm."""

    def __init__(self, bodies: list[VDCBody], tip: Any) -> None:
        self.bodies, self.tip = bodies, tip
        self.n = len(bodies)
        self.M_A = [b.inertia for b in bodies]
        # force transform into body i of the wrench at the next body's joint (the tool for the last)
        self.outward = [b.mount for b in bodies[1:]] + [tip]

    @classmethod
    def from_dh(cls, links: list[Link]) -> VDCChain:
        """Standard DH links: A(i) is DH frame i-1 turned by q_i about z, B(i) = DH frame i."""
        bodies, mount = [], None
        for L in links:
            ca_, sa = np.cos(L.alpha), np.sin(L.alpha)
            R_AB = np.array([[1, 0, 0], [0, ca_, -sa], [0, sa, ca_]])  # Tz(d) Tx(a) Rx(alpha)
            p_AB = np.array([L.a, 0.0, L.d])
            c = R_AB @ np.asarray(L.com) + p_AB  # centre of mass in A
            Ic = R_AB @ np.asarray(L.inertia) @ R_AB.T
            bodies.append(VDCBody(mount, (0.0, 0.0, 1.0), False, L.offset, spatial_inertia(L.mass, c, Ic)))
            mount = force_transform(ca.DM(R_AB), ca.DM(p_AB))
        return cls(bodies, mount)

    @classmethod
    def from_urdf(cls, chain: Chain) -> VDCChain:
        """A URDF chain: A(i) is joint i's frame (its body frame after merging fixed joints)."""
        bodies = [VDCBody(force_transform(ca.DM(j.R0), ca.DM(j.p0)), tuple(float(a) for a in j.axis), j.prismatic,
                          0.0, spatial_inertia(j.body.mass, j.body.com, j.body.inertia)) for j in chain.joints]
        Rt, pt = chain.tool
        return cls(bodies, force_transform(ca.DM(Rt), ca.DM(pt)))

    @classmethod
    def of(cls, arm: Any) -> VDCChain:
        """The chain of a DH arm (``links``) or a URDF arm (``chain``)."""
        return cls.from_urdf(arm.chain) if hasattr(arm, "chain") else cls.from_dh(arm.links)

    def _joint_transform(self, i: int, q: Any) -> Any:
        """B(i-1)U_A(i): the joint's own motion (rotation about, or translation along, its axis)."""
        b = self.bodies[i]
        if b.prismatic:
            return force_transform(ca.DM.eye(3), ca.DM(b.axis) * (q[i] + b.offset))
        th = q[i] + b.offset
        if b.axis == (0.0, 0.0, 1.0):  # about z (every DH joint): the rotation written out
            c, s = ca.cos(th), ca.sin(th)
            R = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        else:
            R = axis_rotation(b.axis, th)
        return force_transform(R, ca.DM.zeros(3))

    def _axis_twist(self, i: int) -> Any:
        b = self.bodies[i]
        if b.axis == (0.0, 0.0, 1.0) and not b.prismatic:
            return Z
        return ca.DM(list(b.axis) + [0.0] * 3) if b.prismatic else ca.DM([0.0] * 3 + list(b.axis))

    def _carry(self, i: int, V_prev: Any) -> Any:
        """The previous body's twist (or the base's) in joint i's frame before its motion."""
        mount = self.bodies[i].mount
        return V_prev if mount is None else ca.mtimes(mount.T, V_prev)

    def twists(self, q: Any, dq: Any) -> list[Any]:
        """V_A(i) for i = 1..n (base to tip, Eq. 8)."""
        out, VA = [], ca.DM.zeros(6)
        for i in range(self.n):
            U = self._joint_transform(i, q)
            VA = ca.mtimes(U.T, self._carry(i, VA)) + self._axis_twist(i) * dq[i]
            out.append(VA)
        return out

    def gravity_twists(self, q: Any, g: Any) -> list[Any]:
        """The base's gravity acceleration (as -g, like RNEA) carried into every A(i) frame."""
        out, GA = [], ca.vertcat(-g, ca.DM.zeros(3))
        for i in range(self.n):
            U = self._joint_transform(i, q)
            GA = ca.mtimes(U.T, self._carry(i, GA))
            out.append(GA)
        return out

    def required_torque(self, q: Any, dq: Any, dq_r: Any, ddq_r: Any, F_tip: Any, g: Any) -> Any:
        """tau_r (Eq. 11) for the required motion and a tip wrench F_tip expressed in B(n)
        (any expressions: the recursion is built once on symbols and called)."""
        if not hasattr(self, "_fn"):
            n = self.n
            args = [ca.SX.sym(s, k) for s, k in (("q", n), ("dq", n), ("dq_r", n), ("ddq_r", n), ("F", 6),
                                                  ("g", 3))]
            self._fn = ca.Function("vdc_tau", args, [self._recursion(*args)])
        return self._fn(q, dq, dq_r, ddq_r, F_tip, g)

    def _twists_and_rates(self, q: Any, dq: Any, s: Any, ds: Any) -> tuple[Any, Any]:
        """The stacked twists for joint speeds ``s`` and their exact time derivative, q moving with dq
        and s with ds."""
        V = ca.vertcat(*self.twists(q, s))
        return V, ca.jtimes(V, q, dq) + ca.jtimes(V, s, ds)

    def _joint_wrench(self, i: int, V_i: Any, v: Any, dv: Any, G_i: Any, FB: Any) -> Any:
        """F_A(i) = M_i dv + V_i x* M_i v + M_i G_i + U F_B(i) (Eq. 9-10) for body twist ``v`` and its
        rate ``dv`` (the required ones: VDC; the actual ones: the wrench the link really carries)."""
        M = self.M_A[i]
        f = ca.mtimes(M, dv) + ca.mtimes(cross_force(V_i), ca.mtimes(M, v)) + ca.mtimes(M, G_i)  # Eq. 10
        return f + ca.mtimes(self.outward[i], FB)  # Eq. 9

    def _recursion(self, q: Any, dq: Any, dq_r: Any, ddq_r: Any, F_tip: Any, g: Any) -> Any:
        V = self.twists(q, dq)
        Vr, dVr = self._twists_and_rates(q, dq, dq_r, ddq_r)  # exact time derivative of V_r
        G = self.gravity_twists(q, g)
        FB = F_tip
        tau = [None] * self.n
        for i in reversed(range(self.n)):
            part = slice(6 * i, 6 * i + 6)
            FA = self._joint_wrench(i, V[i], Vr[part], dVr[part], G[i], FB)
            tau[i] = ca.dot(self._axis_twist(i), FA)  # Eq. 11
            FB = ca.mtimes(self._joint_transform(i, q), FA)  # F_B(i-1)
        return ca.vertcat(*tau)

    def link_flows(self, q: Any, dq: Any, dq_r: Any, ddq_r: Any, F_tip_r: Any, ddq: Any, F_tip: Any,
                   g: Any) -> tuple[list[Any], list[Any], Any]:
        """Paper B Eq. 21-22: the virtual power flows W_A(i) = (V_rA - V_A)^T (F_rA - F_A) into link i
        at its joint frame and W_B(i) out of it at its end frame, comparing the required motion and
        wrenches (dq_r, ddq_r, tip F_tip_r) with the actual ones (dq, ddq, the tip wrench F_tip the
        arm exerts, both in B(n)); and sum_i -dV_i^T (V_i x*) M_i dV_i, the rate of the links' kinetic
        error energy that our Coriolis form V x* M V_r leaves (Zhu's skew-symmetric one has none)."""
        V, dV = self._twists_and_rates(q, dq, dq, ddq)
        Vr, dVr = self._twists_and_rates(q, dq, dq_r, ddq_r)
        G = self.gravity_twists(q, g)
        FB, FB_r = F_tip, F_tip_r
        W_A, W_B, coriolis = [None] * self.n, [None] * self.n, 0
        for i in reversed(range(self.n)):
            part = slice(6 * i, 6 * i + 6)
            v, err = V[part], Vr[part] - V[part]
            FA = self._joint_wrench(i, v, v, dV[part], G[i], FB)
            FA_r = self._joint_wrench(i, v, Vr[part], dVr[part], G[i], FB_r)
            W_B[i] = ca.dot(ca.mtimes(self.outward[i].T, err), FB_r - FB)
            W_A[i] = ca.dot(err, FA_r - FA)
            coriolis -= ca.dot(err, ca.mtimes(cross_force(v), ca.mtimes(self.M_A[i], err)))
            U = self._joint_transform(i, q)
            FB, FB_r = ca.mtimes(U, FA), ca.mtimes(U, FA_r)
        return W_A, W_B, coriolis

    def matrix_form(self, q: Any, dq: Any, dq_r: Any, ddq_r: Any, F_tip: Any, g: Any) -> Any:
        """The same law in joint-space matrices: sum_i J_i^T (M_i (J_i ddq_r + dJ_i dq_r)
        + (J_i dq) x* M_i J_i dq_r + M_i G_i) + J_tip^T F_tip, with J_i the body Jacobian of A(i)."""
        n = self.n
        qs, vs = ca.SX.sym("qs", n), ca.SX.sym("vs", n)
        twists = self.twists(qs, vs)
        G = self.gravity_twists(q, g)
        tau = 0
        for i in range(n):
            Ji = ca.substitute(ca.jacobian(twists[i], vs), qs, q)
            dJi = ca.substitute(ca.jtimes(ca.jacobian(twists[i], vs), qs, dq), qs, q)
            M = self.M_A[i]
            term = ca.mtimes(M, ca.mtimes(Ji, ddq_r) + ca.mtimes(dJi, dq_r))
            term += ca.mtimes(cross_force(ca.mtimes(Ji, dq)), ca.mtimes(M, ca.mtimes(Ji, dq_r)))
            tau = tau + ca.mtimes(Ji.T, term + ca.mtimes(M, G[i]))
        # tip wrench in B(n): its body Jacobian is U(A(n)->B(n))^T J_n
        Jn = ca.substitute(ca.jacobian(ca.mtimes(self.tip.T, twists[-1]), vs), qs, q)
        return tau + ca.mtimes(Jn.T, F_tip)
