"""A serial arm from its URDF (the robotics ecosystem's description): the chain from a base link to
a tool frame, revolute, continuous and prismatic joints about arbitrary axes, links joined by
fixed joints merged into one body, each body's inertia rotated into its frame; gravity -z.

Dynamics by the recursive Newton-Euler algorithm in body frames placed at the joints (Featherstone,
Rigid Body Dynamics Algorithms, 2008, ch. 5; Luh, Walker, Paul 1980), built in CasADi: the mass
matrix, gravity, Coriolis and Jacobians follow in manipulator.SerialArm. Joint limits and the
``<dynamics damping friction>`` of each joint are kept for the drives (not part of the rigid body).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import ModelError

from .serial_arm import SerialArm

MOVABLE = ("revolute", "continuous", "prismatic")
POSE = ("x", "y", "z", "roll", "pitch", "yaw")  # the tool pose's coordinates, the task's choices


def rpy_matrix(rpy: Any) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass [m] and inertia about it [kg m^2], in one frame."""

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3

    def moved(self, R: np.ndarray, p: np.ndarray) -> Inertial:
        """The same body expressed in a frame where this one sits at (R, p)."""
        return Inertial(self.mass, tuple(R @ np.asarray(self.com) + p),
                        tuple(map(tuple, R @ np.asarray(self.inertia) @ R.T)))

    def plus(self, other: Inertial) -> Inertial:
        """Two bodies rigidly joined, in the same frame (parallel-axis theorem)."""
        m = self.mass + other.mass
        if m <= 0:
            return Inertial()
        c = (self.mass * np.asarray(self.com) + other.mass * np.asarray(other.com)) / m

        def about(b: Inertial) -> np.ndarray:
            d = np.asarray(b.com) - c
            return np.asarray(b.inertia) + b.mass * (d @ d * np.eye(3) - np.outer(d, d))

        return Inertial(m, tuple(c), tuple(map(tuple, about(self) + about(other))))


@dataclass(frozen=True)
class Joint:
    """One movable joint of the chain: its frame in the parent body's (R0, p0), axis (unit, in its
    own frame), type, limits and the drive friction the URDF gives."""

    name: str
    kind: str
    R0: np.ndarray
    p0: np.ndarray
    axis: np.ndarray
    body: Inertial
    lower: float = -np.inf
    upper: float = np.inf
    effort: float = np.inf
    velocity: float = np.inf
    damping: float = 0.0
    friction: float = 0.0

    @property
    def prismatic(self) -> bool:
        return self.kind == "prismatic"


@dataclass
class Chain:
    """The movable joints from the base to the tool, the tool frame in the last body (R, p)."""

    name: str
    joints: list[Joint]
    tool: tuple[np.ndarray, np.ndarray]
    tool_frame: str
    base_link: str
    skipped: list[str] = field(default_factory=list)


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        vals = np.array([float(v) for v in text.split()])
    except ValueError:
        raise ModelError(f"{where}: expected {n} numbers, got {text!r}") from None
    if vals.size != n:
        raise ModelError(f"{where}: expected {n} numbers, got {text!r}")
    return vals


def _origin(el: ET.Element | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    if el is None:
        return np.eye(3), np.zeros(3)
    return rpy_matrix(_floats(el.get("rpy"), 3, 0.0, f"{where} origin rpy")), _floats(el.get("xyz"), 3, 0.0,
                                                                                     f"{where} origin xyz")


def _inertial(link: ET.Element, where: str) -> Inertial:
    """A link's inertial, in the link frame (its <origin> applied)."""
    el = link.find("inertial")
    if el is None:
        return Inertial()
    mass_el, inertia_el = el.find("mass"), el.find("inertia")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    if mass < 0:
        raise ModelError(f"{where}: mass must be >= 0, got {mass}")
    I = np.zeros((3, 3))
    if inertia_el is not None:
        g = {k: float(inertia_el.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        I = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
    moments = np.linalg.eigvalsh(I)
    slack = 1e-9 * max(float(np.max(np.abs(moments))), 1e-12)
    if moments[0] < -slack or moments[2] > moments[0] + moments[1] + slack:  # a point mass (all 0) is physical
        raise ModelError(f"{where}: inertia is not a physical one (principal moments "
                         f"{', '.join(f'{v:.3g}' for v in moments)} kg.m2: each must be >= 0 and at most the sum "
                         "of the other two)")
    R, p = _origin(el.find("origin"), f"{where} inertial")
    return Inertial(mass, (0.0, 0.0, 0.0), tuple(map(tuple, I))).moved(R, p)


def parse(path: str | Path, tool_frame: str | None = None, base_link: str | None = None) -> Chain:
    """The serial chain of a URDF file from ``base_link`` (default: the root) to ``tool_frame``
    (default: the chain's last link). A movable joint off that chain is an error naming it."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"URDF {path}: cannot read it ({exc})") from None
    links = {el.get("name"): el for el in root.findall("link")}
    joints = {el.get("name"): el for el in root.findall("joint")}
    parent_of: dict[str, str] = {}  # child link -> joint
    children: dict[str, list[str]] = {name: [] for name in links}
    for jname, el in joints.items():
        p, c = el.find("parent"), el.find("child")
        if p is None or c is None or p.get("link") not in links or c.get("link") not in links:
            raise ModelError(f"URDF {path}: joint {jname} needs a parent and a child link of the file")
        kind = el.get("type", "")
        if kind not in MOVABLE + ("fixed",):
            raise ModelError(f"URDF {path}: joint {jname} is {kind!r}; a serial chain holds revolute, continuous, "
                             "prismatic and fixed joints")
        parent_of[c.get("link")] = jname  # type: ignore[index]
        children[p.get("link")].append(jname)  # type: ignore[index]
    roots = [name for name in links if name not in parent_of]
    if base_link is None:
        if len(roots) != 1:
            raise ModelError(f"URDF {path}: {len(roots)} root links ({', '.join(roots)}); give base_link")
        base_link = roots[0]
    elif base_link not in links:
        raise ModelError(f"URDF {path}: no link {base_link!r}")

    def child(j: str) -> str:
        return joints[j].find("child").get("link")  # type: ignore[union-attr,return-value]

    def movable_below(link: str) -> list[str]:
        out = []
        for j in children[link]:
            if joints[j].get("type") in MOVABLE:
                out.append(j)
            out += movable_below(child(j))
        return out

    if tool_frame is None:  # follow the one way down that has movable joints, then a unique fixed tail
        tool_frame = base_link
        while True:
            ways = [j for j in children[tool_frame] if joints[j].get("type") in MOVABLE or movable_below(child(j))]
            if len(ways) > 1:
                raise ModelError(f"URDF {path}: the chain branches at link {tool_frame} (joints {', '.join(ways)}); "
                                 "give tool_frame to choose the branch")
            if ways:
                tool_frame = child(ways[0])
                continue
            if len(children[tool_frame]) == 1:
                tool_frame = child(children[tool_frame][0])
                continue
            break
    elif tool_frame not in links:
        raise ModelError(f"URDF {path}: no link {tool_frame!r} for tool_frame")
    way: list[str] = []  # joints from base_link to tool_frame
    link = tool_frame
    while link != base_link:
        if link not in parent_of:
            raise ModelError(f"URDF {path}: tool_frame {tool_frame} is not below base_link {base_link}")
        way.append(parent_of[link])
        link = joints[parent_of[link]].find("parent").get("link")  # type: ignore[union-attr,assignment]
    way.reverse()
    on_way = set(way)
    # bodies: a movable joint's child link with every link fixed to it off the way; before the first
    # movable joint the links are the fixed base
    chain_joints: list[Joint] = []
    R_acc, p_acc = np.eye(3), np.zeros(3)  # the next joint's parent link in the current body's frame
    body = Inertial()
    pending: dict[str, Any] = {}

    def attach(link_name: str, R: np.ndarray, p: np.ndarray) -> Inertial:
        """link_name's inertial and every fixed subtree off the way, in the body frame."""
        total = _inertial(links[link_name], f"URDF {path}: link {link_name}").moved(R, p)
        for j in children[link_name]:
            if j in on_way:  # the chain goes on there
                continue
            if joints[j].get("type") in MOVABLE or movable_below(child(j)):
                moving = j if joints[j].get("type") in MOVABLE else movable_below(child(j))[0]
                raise ModelError(f"URDF {path}: joint {moving} branches off the chain to {tool_frame}; a serial arm "
                                 "cannot hold it (give another tool_frame, or fix that joint in the URDF)")
            Rj, pj = _origin(joints[j].find("origin"), f"URDF {path}: joint {j}")
            total = total.plus(attach(child(j), R @ Rj, R @ pj + p))
        return total

    started = False
    for jname in way + [None]:  # type: ignore[list-item]
        el = joints.get(jname) if jname else None
        parent_link = el.find("parent").get("link") if el is not None else tool_frame  # type: ignore[union-attr]
        if started:
            body = body.plus(attach(parent_link, R_acc, p_acc))  # the parent link belongs to the current body
        else:
            attach(parent_link, R_acc, p_acc)  # the fixed base: no dynamics, but no branch may move
        if el is None:
            break
        Rj, pj = _origin(el.find("origin"), f"URDF {path}: joint {jname}")
        if el.get("type") == "fixed":
            R_acc, p_acc = R_acc @ Rj, R_acc @ pj + p_acc
            continue
        if started:
            chain_joints.append(Joint(**pending, body=body))  # type: ignore[arg-type]
        axis_el = el.find("axis")  # none: URDF's default axis, x
        axis = np.array([1.0, 0.0, 0.0]) if axis_el is None else _floats(axis_el.get("xyz", "1 0 0"), 3, 0.0,
                                                                          f"URDF {path}: joint {jname} axis")
        if np.linalg.norm(axis) == 0:
            raise ModelError(f"URDF {path}: joint {jname} has a zero axis")
        limit, dyn = el.find("limit"), el.find("dynamics")
        pending = {"name": jname, "kind": el.get("type"), "R0": R_acc @ Rj, "p0": R_acc @ pj + p_acc,
                   "axis": axis / np.linalg.norm(axis),
                   **({} if limit is None else _limits(limit, el.get("type", ""))),
                   **({} if dyn is None else {"damping": float(dyn.get("damping", "0")),
                                              "friction": float(dyn.get("friction", "0"))})}
        started, body = True, Inertial()
        R_acc, p_acc = np.eye(3), np.zeros(3)
    if not started:
        raise ModelError(f"URDF {path}: no movable joint between {base_link} and {tool_frame}")
    chain_joints.append(Joint(**pending, body=body))  # type: ignore[arg-type]
    below = movable_below(tool_frame)
    if below:
        raise ModelError(f"URDF {path}: joint {below[0]} moves below tool_frame {tool_frame}; a serial arm cannot "
                         "hold it (choose a tool_frame below it, or fix it in the URDF)")
    for j in chain_joints:
        if j.body.mass <= 0:
            raise ModelError(f"URDF {path}: the body moved by joint {j.name} has no mass")
    return Chain(root.get("name", path.stem), chain_joints, (R_acc, p_acc), tool_frame, base_link)


def _limits(limit: ET.Element, kind: str) -> dict[str, float]:
    out = {"effort": float(limit.get("effort", "inf")), "velocity": float(limit.get("velocity", "inf"))}
    if kind != "continuous" and limit.get("lower") is not None and limit.get("upper") is not None:
        out["lower"], out["upper"] = float(limit.get("lower")), float(limit.get("upper"))  # type: ignore[arg-type]
    return out


def dh_as_urdf(links: list[Any], name: str = "arm") -> str:
    """A URDF of a standard-DH arm (manipulator.Link), for tools that read URDF: per joint a
    continuous joint about z whose origin turns by the DH offset (URDF has no joint offset), then a
    fixed joint Tz(d) Tx(a) Rx(alpha) to the link carrying the DH frame and its inertial; the tool
    frame is the last link (DH frame n)."""

    def num(*values: float) -> str:
        return " ".join(repr(float(v)) for v in values)

    out = ['<?xml version="1.0"?>', f"<!-- written by jointsim (components.physics.urdf.dh_as_urdf) from the "
           f"standard DH links of {name} -->", f'<robot name="{name}">', '  <link name="base"/>']
    parent = "base"
    for i, L in enumerate(links, start=1):
        I = np.asarray(L.inertia, float)
        out += [f'  <joint name="joint{i}" type="continuous">', f'    <parent link="{parent}"/>',
                f'    <child link="turn{i}"/>', f'    <origin xyz="0 0 0" rpy="{num(0, 0, L.offset)}"/>',
                '    <axis xyz="0 0 1"/>', "  </joint>", f'  <link name="turn{i}"/>',
                f'  <joint name="dh{i}" type="fixed">', f'    <parent link="turn{i}"/>', f'    <child link="link{i}"/>',
                f'    <origin xyz="{num(L.a, 0, L.d)}" rpy="{num(L.alpha, 0, 0)}"/>', "  </joint>",
                f'  <link name="link{i}">', "    <inertial>", f'      <origin xyz="{num(*L.com)}" rpy="0 0 0"/>',
                f'      <mass value="{num(L.mass)}"/>',
                f'      <inertia ixx="{num(I[0, 0])}" ixy="{num(I[0, 1])}" ixz="{num(I[0, 2])}" iyy="{num(I[1, 1])}" '
                f'iyz="{num(I[1, 2])}" izz="{num(I[2, 2])}"/>', "    </inertial>", "  </link>"]
        parent = f"link{i}"
    return "\n".join(out + ["</robot>", ""])


def axis_rotation(axis: Any, angle: Any) -> Any:
    """Rotation about the unit ``axis`` by ``angle`` (Rodrigues), symbolic."""
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


class URDFArm(SerialArm):
    """The dynamics of a URDF chain (``parse``): joint i's frame sits at the joint, after its motion."""

    def __init__(self, chain: Chain, gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
                 task: Sequence[str] | None = None) -> None:
        """``task``: the task coordinates the Cartesian controllers use, a selection of POSE (default
        all six; ("x", "y", "z", "pitch") is paper B's 4-DOF task: URDF's pitch is Ry there)."""
        self.chain, self.joints = chain, chain.joints
        self.n = len(chain.joints)
        chosen = tuple(POSE if task is None else task)
        unknown = [c for c in chosen if c not in POSE]
        if unknown or len(set(chosen)) != len(chosen) or not chosen:
            raise ModelError(f"URDF arm {chain.name}: task {list(chosen)} must name distinct coordinates of "
                             f"{', '.join(POSE)}")
        self.task_rows = [POSE.index(c) for c in chosen]
        super().__init__(gravity)

    def _transform(self, i: int, qi: Any) -> tuple[Any, Any]:
        """(R, p) of joint i's frame in its parent body's frame at joint value qi."""
        j = self.joints[i]
        R0, p0 = ca.DM(j.R0), ca.DM(j.p0)
        if j.prismatic:
            return R0, p0 + ca.mtimes(R0, ca.DM(j.axis) * qi)
        return ca.mtimes(R0, axis_rotation(j.axis, qi)), p0

    def rnea(self, q: Any, dq: Any, ddq: Any, g: Any) -> Any:
        n = self.n
        w, dw, a = ca.SX.zeros(3), ca.SX.zeros(3), -g  # the base accelerates at -g: gravity
        Rs, ps, Fs, Ns, cs = [], [], [], [], []
        for i, j in enumerate(self.joints):
            R, p = self._transform(i, q[i])
            Rt, s = R.T, ca.DM(j.axis)
            a = ca.mtimes(Rt, a + ca.cross(dw, p) + ca.cross(w, ca.cross(w, p)))  # the origin, carried
            w_in = ca.mtimes(Rt, w)
            dw = ca.mtimes(Rt, dw)
            if j.prismatic:
                a = a + s * ddq[i] + 2 * ca.cross(w_in, s * dq[i])
                w = w_in
            else:
                w = w_in + s * dq[i]
                dw = dw + s * ddq[i] + ca.cross(w_in, s * dq[i])
            c, I = ca.DM(j.body.com), ca.DM(np.array(j.body.inertia))
            ac = a + ca.cross(dw, c) + ca.cross(w, ca.cross(w, c))
            Fs.append(j.body.mass * ac)
            Ns.append(ca.mtimes(I, dw) + ca.cross(w, ca.mtimes(I, w)))
            Rs.append(R)
            ps.append(p)
            cs.append(c)
        tau = [None] * n
        f, nm = ca.SX.zeros(3), ca.SX.zeros(3)
        for i in reversed(range(n)):
            if i + 1 < n:
                f_next, n_next = ca.mtimes(Rs[i + 1], f), ca.mtimes(Rs[i + 1], nm)
                n_child = n_next + ca.cross(ps[i + 1], f_next)  # about this joint's origin
            else:
                f_next, n_child = ca.SX.zeros(3), ca.SX.zeros(3)
            f = Fs[i] + f_next
            nm = Ns[i] + ca.cross(cs[i], Fs[i]) + n_child
            axis = ca.DM(self.joints[i].axis)
            tau[i] = ca.dot(f if self.joints[i].prismatic else nm, axis)
        return ca.vertcat(*tau)

    def fk_expr(self, q: Any) -> tuple[Any, list[Any]]:
        """(tool pose, [pose of joint frames 1..n]) in the base frame."""
        T = ca.SX.eye(4)
        frames = []
        for i in range(self.n):
            R, p = self._transform(i, q[i])
            T = ca.mtimes(T, ca.vertcat(ca.horzcat(R, p), ca.horzcat(ca.SX.zeros(1, 3), 1)))
            frames.append(T)
        Rt, pt = self.chain.tool
        T = ca.mtimes(T, ca.DM(np.block([[Rt, pt[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])))
        return T, frames

    def joint_axes(self, frames: list[Any]) -> list[tuple[Any, Any, bool]]:
        return [(ca.mtimes(F[:3, :3], ca.DM(j.axis)), F[:3, 3], j.prismatic) for F, j in zip(frames, self.joints)]

    def centres(self, frames: list[Any]) -> list[tuple[float, Any]]:
        return [(j.body.mass, ca.mtimes(F, ca.vertcat(ca.DM(j.body.com), 1))[:3]) for F, j in zip(frames, self.joints)]

    def pose_expr(self, q: Any) -> Any:
        """Tool position [m] and orientation as URDF roll, pitch, yaw [rad]."""
        T = ca.substitute(self.T_expr, self.q, q)
        R = T[:3, :3]
        pitch = ca.atan2(-R[2, 0], ca.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2))
        return ca.vertcat(T[:3, 3], ca.atan2(R[2, 1], R[2, 2]), pitch, ca.atan2(R[1, 0], R[0, 0]))

    def task_expr(self, q: Any) -> Any:
        """The selected coordinates of the tool pose (``task`` at construction)."""
        pose = self.pose_expr(q)
        return ca.vertcat(*[pose[k] for k in self.task_rows])

    def task_wrench_expr(self, q: Any, F: Any) -> Any:
        """[f; m]: the task forces on the position coordinates as a force, on the roll, pitch, yaw
        rates as the moment m = E^-T F_rot (omega = E [droll, dpitch, dyaw] for R = Rz(yaw) Ry(pitch)
        Rx(roll)); singular where the pitch reaches +-90 deg (the roll-pitch-yaw gimbal lock)."""
        full = [ca.SX(0)] * 6
        for i, k in enumerate(self.task_rows):
            full[k] = F[i]
        pose = self.pose_expr(q)
        p, y = pose[4], pose[5]
        cp, sp, cy, sy = ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
        E = ca.vertcat(ca.horzcat(cy * cp, -sy, 0), ca.horzcat(sy * cp, cy, 0), ca.horzcat(-sp, 0, 1))
        moment = ca.solve(E.T, ca.vertcat(*full[3:])) if any(k >= 3 for k in self.task_rows) else ca.SX.zeros(3)
        return ca.vertcat(*full[:3], moment)

    @property
    def prismatic(self) -> list[bool]:
        return [j.prismatic for j in self.joints]

    @property
    def limits(self) -> dict[str, np.ndarray]:
        """Per joint: lower, upper [rad or m], effort [N.m or N], velocity, and the URDF's drive damping
        and friction (the defaults of a joint drive's viscous and Coulomb friction)."""
        return {k: np.array([getattr(j, k) for j in self.joints], float)
                for k in ("lower", "upper", "effort", "velocity", "damping", "friction")}
