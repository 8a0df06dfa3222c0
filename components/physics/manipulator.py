"""Rigid-body dynamics of a serial arm from its standard-DH table, built symbolically in CasADi.

Inverse dynamics is the recursive Newton-Euler algorithm (Luh, Walker, Paul), O(n); from it:
M(q) (exact Jacobian of RNEA in ddq), g(q), C(q, dq) from the Christoffel symbols of M (so that
dM/dt - 2C is skew-symmetric), forward kinematics, the geometric Jacobian and dJ/dt. The block
integrates M ddq = tau + J^T F_ext - C dq - g with the joint torques arriving as signals, one per
joint (``jN.tau``, default 0: a free joint); a drive's network joins them through an adaptor.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components import params as param_sets
from jointsim.components.block import Block, ModelError, Parameter, SymDict
from jointsim.components.ports import FLANGE_SIGNALS, Position, Velocity, Wrench

from .serial_arm import SerialArm, solve_spd  # noqa: F401  (solve_spd: part of this module's API)


@dataclass(frozen=True)
class Link:
    """One link: standard-DH a, alpha, d, offset [m, rad], mass [kg], centre of mass in the
    link's DH frame [m] and inertia about the centre of mass in that frame [kg m^2]."""

    a: float
    alpha: float
    d: float
    offset: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


def links_from_params(arm: dict[str, Any], where: str) -> list[Link]:
    """Links of a parameter set's [arm] section (see components/params/*.toml)."""
    try:
        a, alpha, d, off, mass = (np.asarray(arm[k], float) for k in
                                  ("a_m", "alpha_rad", "d_m", "offset_rad", "mass_kg"))
    except KeyError as exc:
        raise ModelError(f"{where}: [arm] lacks {exc.args[0]}") from None
    n = len(a)
    if not all(len(v) == n for v in (alpha, d, off, mass)):
        raise ModelError(f"{where}: [arm] lists must all have {n} entries (one per link)")
    if np.any(mass <= 0):
        raise ModelError(f"{where}: [arm] mass_kg must be > 0, got {mass.tolist()}")
    if "com_m" in arm and "inertia_kgm2" in arm:
        com = np.asarray(arm["com_m"], float)
        inertia = np.asarray(arm["inertia_kgm2"], float)
    elif arm.get("inertia_model") == "uniform_cylinders":
        com, inertia = _uniform_cylinders(a, mass, np.asarray(arm["link_radius_m"], float),
                                          float(arm.get("link1_length_m", 0.1)))
    else:
        raise ModelError(f"{where}: [arm] needs com_m and inertia_kgm2, or inertia_model = "
                         "\"uniform_cylinders\" with link_radius_m")
    for i in range(n):
        ev = np.linalg.eigvalsh(inertia[i])
        if not np.allclose(inertia[i], inertia[i].T) or ev.min() <= 0:
            raise ModelError(f"{where}: inertia of link {i + 1} must be symmetric positive definite")
    return [Link(float(a[i]), float(alpha[i]), float(d[i]), float(off[i]), float(mass[i]),
                 tuple(com[i]), tuple(map(tuple, inertia[i]))) for i in range(n)]


def _uniform_cylinders(a: np.ndarray, mass: np.ndarray, radius: np.ndarray, l1: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Solid cylinders along x_i of length a_i (com at -a_i/2); a link with a = 0 is a cylinder
    of length l1 along its joint axis (y_i after alpha = -90 deg), centred on the origin."""
    n = len(a)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for i in range(n):
        m, r = mass[i], radius[i]
        length = a[i] if a[i] > 0 else l1
        axial, transverse = 0.5 * m * r**2, m * (3 * r**2 + length**2) / 12
        if a[i] > 0:
            com[i] = (-a[i] / 2, 0.0, 0.0)
            inertia[i] = np.diag([axial, transverse, transverse])
        else:
            inertia[i] = np.diag([transverse, axial, transverse])
    return com, inertia


def _dh(theta: Any, link: Link) -> tuple[Any, Any]:
    """(R, p) of frame i in frame i-1 for standard DH."""
    ct, st = ca.cos(theta), ca.sin(theta)
    ca_, sa = np.cos(link.alpha), np.sin(link.alpha)
    R = ca.vertcat(ca.horzcat(ct, -st * ca_, st * sa),
                   ca.horzcat(st, ct * ca_, -ct * sa),
                   ca.horzcat(0, sa, ca_))
    p = ca.vertcat(link.a * ct, link.a * st, link.d)
    return R, p


class RigidArm(SerialArm):
    """A serial arm from its standard-DH table (``Link``): revolute joints about z_{i-1}."""

    def __init__(self, links: list[Link], gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)) -> None:
        self.links = links
        self.n = len(links)
        super().__init__(gravity)

    def rnea(self, q: Any, dq: Any, ddq: Any, g: Any) -> Any:
        """Joint torques for motion (q, dq, ddq) under gravity acceleration g (base frame)."""
        n = self.n
        z = ca.DM([0, 0, 1])
        w, dw, a = ca.SX.zeros(3), ca.SX.zeros(3), -g  # base acceleration -g carries gravity
        Rs, ps, Fs, Ns, coms = [], [], [], [], []
        for i, L in enumerate(self.links):
            R, p = _dh(q[i] + L.offset, L)
            Rt = R.T
            pstar = ca.mtimes(Rt, p)  # origin i from origin i-1, in frame i
            w_new = ca.mtimes(Rt, w + z * dq[i])
            dw = ca.mtimes(Rt, dw + z * ddq[i] + ca.cross(w, z * dq[i]))
            w = w_new
            a = ca.mtimes(Rt, a) + ca.cross(dw, pstar) + ca.cross(w, ca.cross(w, pstar))
            s = ca.DM(L.com)
            ac = a + ca.cross(dw, s) + ca.cross(w, ca.cross(w, s))
            I = ca.DM(np.array(L.inertia))
            Fs.append(L.mass * ac)
            Ns.append(ca.mtimes(I, dw) + ca.cross(w, ca.mtimes(I, w)))
            Rs.append(R)
            ps.append(pstar)
            coms.append(s)
        tau = [None] * n
        f, nm = ca.SX.zeros(3), ca.SX.zeros(3)
        for i in reversed(range(n)):
            if i + 1 < n:
                f_next = ca.mtimes(Rs[i + 1], f)
                n_next = ca.mtimes(Rs[i + 1], nm)
            else:
                f_next, n_next = ca.SX.zeros(3), ca.SX.zeros(3)
            nm = n_next + ca.cross(ps[i], f_next) + ca.cross(ps[i] + coms[i], Fs[i]) + Ns[i]
            f = f_next + Fs[i]
            tau[i] = ca.dot(nm, ca.mtimes(Rs[i].T, z))  # joint axis z_{i-1} in frame i
        return ca.vertcat(*tau)

    def fk_expr(self, q: Any) -> tuple[Any, list[Any]]:
        """(tool pose 4x4, [pose of frames 0..n]) in the base frame."""
        T = ca.SX.eye(4)
        frames = [T]
        for i, L in enumerate(self.links):
            R, p = _dh(q[i] + L.offset, L)
            A = ca.vertcat(ca.horzcat(R, p), ca.horzcat(ca.SX.zeros(1, 3), 1))
            T = ca.mtimes(T, A)
            frames.append(T)
        return T, frames

    def joint_axes(self, frames: list[Any]) -> list[tuple[Any, Any, bool]]:
        return [(frames[i][:3, 2], frames[i][:3, 3], False) for i in range(self.n)]  # z_{i-1} through o_{i-1}

    def centres(self, frames: list[Any]) -> list[tuple[float, Any]]:
        return [(L.mass, ca.mtimes(frames[i + 1], ca.vertcat(ca.DM(L.com), 1))[:3]) for i, L in enumerate(self.links)]

    def task_expr(self, q: Any) -> Any:
        """Task coordinates of the 4-DOF arm (paper B Tab. 3: x, y, z and Ry): tool position [m]
        and the pitch of the last link about the parallel joint axes 2..n [rad]."""
        T = ca.substitute(self.T_expr, self.q, q)
        pitch = sum(q[i] + self.links[i].offset for i in range(1, self.n))
        return ca.vertcat(T[:3, 3], pitch)

    def task_wrench_expr(self, q: Any, F: Any) -> Any:
        """The position forces as a force; the pitch force as a moment about joint 2's axis (parallel
        to joints 3..n)."""
        _, frames = self.fk_expr(self.q)
        return ca.vertcat(F[:3], F[3] * ca.substitute(frames[1][:3, 2], self.q, q))


class Manipulator(Block):
    """The arm as a block: per joint i the signals ``ji.phi``, ``ji.w`` out and ``ji.tau`` in (``ji.s``,
    ``ji.v``, ``ji.f`` for a prismatic joint; a drive's network joins them through an
    AngleToTorqueAdaptor), input ``f_ext`` (tool wrench from the environment, base frame, [N, N.m]);
    outputs tool position/velocity [m, m/s]. Audited, it books its joints' power as ``coupling``.

    ``Manipulator.from_params("sooss_4dof")`` builds it from a parameter set; the numeric API
    (mass_matrix, coriolis, gravity, inverse_dynamics, forward_kinematics, jacobian) is that of
    its ``RigidArm``."""

    energy_flows = (("external", "external"), ("joints", "coupling"))

    def __init__(self, name: str, links: list[Link] | None = None, gravity: tuple[float, float, float] = (0, 0, -9.81),
                 q0: Any = None, dq0: Any = None, energy: bool = False, arm: SerialArm | None = None) -> None:
        if (links is None) == (arm is None):
            raise ModelError(f"block {name}: give the arm as DH links or as a SerialArm (arm=), one of them")
        self.arm = arm if arm is not None else RigidArm(links, gravity)  # type: ignore[arg-type]
        self.links = links or []
        n = self.arm.n
        self.parameters = (
            Parameter("gravity", tuple(float(v) for v in gravity), "m/s2", "gravity acceleration, base frame"),
            Parameter("q0", tuple(np.zeros(n) if q0 is None else np.asarray(q0, float)),
                      self.arm.joint_quantity("position").unit, "initial joint positions (angles)"),
            Parameter("dq0", tuple(np.zeros(n) if dq0 is None else np.asarray(dq0, float)),
                      self.arm.joint_quantity("speed").unit, "initial joint speeds"),
        )
        super().__init__(name, energy=energy)

    @classmethod
    def from_params(cls, name_or_path: str | Path = "sooss_4dof", name: str = "arm", **kw: Any) -> Manipulator:
        data = param_sets.load(name_or_path)
        where = f"parameter set {data['meta'].get('file', name_or_path)}"
        arm = data.get("arm") or {}
        links = links_from_params(arm, where)
        gravity = tuple(arm.get("gravity_m_per_s2", (0.0, 0.0, -9.81)))
        return cls(name, links, gravity, **kw)  # type: ignore[arg-type]

    @classmethod
    def from_urdf(cls, path: str | Path, tool_frame: str | None = None, base_link: str | None = None,
                  name: str = "arm", **kw: Any) -> Manipulator:
        """The serial chain of a URDF file (components.physics.urdf) as the arm block (``task``: the
        pose coordinates its Cartesian controllers use, urdf.URDFArm); joint limits bound ``q0``;
        ``arm.arm.limits`` has them with the URDF's drive damping and friction."""
        from .urdf import URDFArm, parse

        chain = parse(path, tool_frame, base_link)
        gravity = tuple(kw.pop("gravity", (0.0, 0.0, -9.81)))
        arm = URDFArm(chain, gravity, kw.pop("task", None))  # type: ignore[arg-type]
        block = cls(name, gravity=arm.gravity_vector, arm=arm, **kw)
        lower, upper = arm.limits["lower"], arm.limits["upper"]
        names = [j.name for j in chain.joints]

        def within(values: np.ndarray) -> str | None:
            bad = [f"{n} = {v:g} outside [{lo:g}, {hi:g}]" for n, v, lo, hi in zip(names, values, lower, upper)
                   if not lo <= v <= hi]
            return "beyond the URDF's joint limits: " + "; ".join(bad) if bad else None

        q0 = next(p for p in block.parameters if p.name == "q0")
        bounded = replace(q0, description=q0.description + " (within the URDF's limits)", check=within)
        block.parameters = tuple(bounded if p.name == "q0" else p for p in block.parameters)
        block.set_parameter("q0", block.values["q0"])  # the start itself is checked
        return block

    def declare(self) -> None:
        arm = self.arm
        self.joint_signals: list[tuple[str, str, str]] = []  # (position, speed, effort) port per joint
        for i, slides in enumerate(arm.prismatic):  # a prismatic joint's are translational (s, v, f)
            (pos, q_pos), (spd, q_spd), (eff, q_eff) = FLANGE_SIGNALS["translational" if slides else "rotational"]
            names = (f"j{i + 1}.{pos}", f"j{i + 1}.{spd}", f"j{i + 1}.{eff}")
            self.add_output(names[0], q_pos, description=f"joint {i + 1}'s position")
            self.add_output(names[1], q_spd, description=f"joint {i + 1}'s speed")
            self.add_input(names[2], q_eff, default=0.0, description=f"the drive's effort on joint {i + 1}")
            self.joint_signals.append(names)
        self.add_input("f_ext", Wrench, default=0.0, description="wrench on the tool, base frame")
        self.add_output("q", arm.joint_quantity("position"), description="joint positions (link angles)")
        self.add_output("dq", arm.joint_quantity("speed"), description="joint speeds")
        self.add_output("tool_pos", Position(3))
        self.add_output("tool_vel", Velocity(3))
        self.add_state("q", None, size=arm.n, start="q0", bound=1e4)
        self.add_state("dq", None, size=arm.n, start="dq0", bound=1e3)

    def __getattr__(self, name: str) -> Any:
        arm = self.__dict__.get("arm")
        if arm is not None and name in ("mass_matrix", "coriolis", "gravity", "inverse_dynamics",
                                        "forward_kinematics", "jacobian", "jacobian_dot", "energy", "n",
                                        "task", "task_jacobian", "inverse_task"):
            return getattr(arm, name)
        return super().__getattr__(name)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        q, dq = x["q"], x["dq"]
        n = self.arm.n
        T = ca.substitute(self.arm.T_expr, self.arm.q, q)
        J = ca.substitute(self.arm.J_expr, self.arm.q, q)
        names = self.joint_signals
        out = {names[i][0]: q[i] for i in range(n)}
        out.update({names[i][1]: dq[i] for i in range(n)})
        out["q"] = q
        out["dq"] = dq
        out["tool_pos"] = T[:3, 3]
        out["tool_vel"] = ca.mtimes(J[:3, :], dq)
        if not self.energy_audit:
            return out
        return self.audited(out, stored=self.arm.energy_expr(q, dq, p["gravity"]))

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        tau = ca.vertcat(*[u[effort] for _pos, _spd, effort in self.joint_signals])
        ddq = self.arm.forward_dynamics_expr(x["q"], x["dq"], tau, u["f_ext"], p["gravity"])
        if not self.energy_audit:
            return {"q": x["dq"], "dq": ddq}
        J = ca.substitute(self.arm.J_expr, self.arm.q, x["q"])  # the tool wrench's power, as it enters ddq
        return self.audited({"q": x["dq"], "dq": ddq}, external=ca.dot(ca.mtimes(J.T, u["f_ext"]), x["dq"]),
                            joints=ca.dot(tau, x["dq"]))
