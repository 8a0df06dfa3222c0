"""Acausal networks: the elements of components.acausal that share nodes become one block, whose
causality is derived here, symbolically, so every engine, the linearisation and FMU export see an
ordinary block.

Every node has a position. Rigid relations (an inertia's two flanges, an ideal gear, a fixed point,
a motion source) are eliminated one by one, each removing one coordinate (the index reduction
Modelica tools do: inertias joined rigidly become one degree of freedom); the coordinates left are
the states, positions ``q`` and velocities ``qd``. Their accelerations solve

    M(p) qdd + G' flow = Q(q, qd, u, p),   G_k qdd = target_k for every stuck cut k,

where a cut is a friction element (stuck or sliding, decided per step as Block.mode does) or a
torque/force sensor (always stuck): while stuck its flow is whatever keeps it stuck.

A network is two blocks: the states and every variable of positions and velocities alone (no
feedthrough), and a readout of what needs the accelerations (inertia ``a``, friction and sensor
flows, modes), so that a controller reading a speed and driving a torque is no algebraic loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.acausal import (
    GROUND,
    CompliantBase,
    Element,
    InertiaBase,
    Kinematics,
)
from jointsim.components.block import Block, ModelError, Parameter, SymDict, suggest
from jointsim.components.ports import PortSpec

from .structure import Connection, Flat

Pin = tuple[str, str]  # (element name inside the network, flange)
PerElement = dict[str, dict[str, Any]]  # element name -> its parameters, inputs or states by name
Relation = tuple[str, dict[int, Any], Kinematics]  # (owner, coefficient per node, right-hand side)
ZERO = Kinematics(0.0, 0.0, 0.0)


# ----- structure --------------------------------------------------------------------------

@dataclass
class Topology:
    """Which flanges share a node; node 0 is the ground (every implicit support)."""

    members: dict[str, Element]
    node_of: dict[Pin, int] = field(default_factory=dict)
    n_nodes: int = 1

    def node(self, rel: str, pin: str) -> int:
        if (rel, pin) in self.node_of:
            return self.node_of[(rel, pin)]
        if pin == GROUND:  # no support flange declared: the fixed housing
            return 0
        raise ModelError(f"element {rel} has no flange '{pin}'")

    def pins_at(self, node: int) -> list[str]:
        names = [f"{rel}.{pin}" for (rel, pin), n in self.node_of.items() if n == node]
        return names or ["the fixed support"]


def topology(members: dict[str, Element], joined: list[tuple[Pin, Pin]]) -> Topology:
    """Nodes from the connections: union-find over the flanges."""
    parent: dict[Pin, Pin] = {}

    def root(k: Pin) -> Pin:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for rel, el in members.items():
        for pin in el.pins:
            parent[(rel, pin)] = (rel, pin)
    for a, b in joined:
        parent[root(a)] = root(b)
    top = Topology(members)
    ids: dict[Pin, int] = {}
    for k in parent:
        r = root(k)
        if r not in ids:
            ids[r] = top.n_nodes
            top.n_nodes += 1
        top.node_of[k] = ids[r]
    return top


@dataclass
class Reduction:
    """The nodes' positions in the coordinates left after eliminating every rigid relation:
    position of node n = sum_j rows[n][j] q_j + offset[n] (with velocity and acceleration)."""

    rows: list[dict[int, Any]]
    offset: list[Kinematics]
    pivots: list[int]  # the coordinate each relation removed, in order
    free: list[int]  # the coordinates left, in order: the states

    def numeric_row(self, node: int) -> np.ndarray:
        """A numeric pass's node position as a dense vector over the free coordinates."""
        g = np.zeros(len(self.free))
        index = {j: i for i, j in enumerate(self.free)}
        for j, c in self.rows[node].items():
            g[index[j]] = float(c)
        return g


def eliminate(top: Topology, relations: list[Relation], pivots: list[int] | None = None) -> Reduction:
    """Eliminate ``relations`` (owner, coefficient per node, right-hand side meaning sum coef *
    motion = rhs) one by one. Without ``pivots`` (numeric values) each removes its largest
    coefficient's coordinate and a relation with none left is a structural error; with them (the
    symbolic pass) the same choice is repeated."""
    rows: list[dict[int, Any]] = [{n: 1.0} for n in range(top.n_nodes)]
    offset: list[Kinematics] = [ZERO] * top.n_nodes
    rows[0], offset[0] = {}, ZERO  # the ground does not move
    touched: list[set[str]] = [set() for _ in range(top.n_nodes)]
    chosen: list[int] = []
    for i, (owner, coefs, rhs) in enumerate(relations):
        alpha: dict[int, Any] = {}
        known = Kinematics(0.0, 0.0, 0.0)
        for n, a in coefs.items():
            for j, t in rows[n].items():
                alpha[j] = alpha.get(j, 0.0) + a * t
            known = Kinematics(*(k + a * o for k, o in zip(known, offset[n])))
        if pivots is None:
            size = {j: abs(float(v)) for j, v in alpha.items()}
            scale = max([abs(float(a)) for a in coefs.values()] + [1.0])
            if not size or max(size.values()) <= 1e-12 * scale:
                nodes = sorted(coefs)
                fixed_by = sorted(set().union(*(touched[n] for n in nodes)) - {owner})
                pins = ", ".join(p for n in nodes for p in top.pins_at(n))
                by = f" already determined by {', '.join(fixed_by)}" if fixed_by else " fixed"
                raise ModelError(f"structurally singular network: {owner} constrains {pins}, whose motion is{by} "
                                 "(a constraint too many: two sources on one node, a gear or clutch between "
                                 "fixed points)")
            piv = max(size, key=lambda j: (size[j], -j))
        else:
            piv = pivots[i]
        chosen.append(piv)
        a_piv = alpha.pop(piv)
        rest = Kinematics(*((r - k) / a_piv for r, k in zip(rhs, known)))
        for n in range(top.n_nodes):
            t = rows[n].pop(piv, None)
            if t is None:
                continue
            for j, a in alpha.items():
                rows[n][j] = rows[n].get(j, 0.0) - t * a / a_piv
            offset[n] = Kinematics(*(o + t * r for o, r in zip(offset[n], rest)))
            touched[n].add(owner)
    free = sorted({j for r in rows for j in r})
    return Reduction(rows, offset, chosen, free)


# ----- equations --------------------------------------------------------------------------

class Equations:
    """The network's equations over one element's symbols each, shared by its two blocks."""

    def __init__(self, top: Topology) -> None:
        self.top = top
        self.members = top.members
        self.load_of = {rel: _sibling(rel, el.load_element) for rel, el in self.members.items()
                        if el.load_element is not None}  # a friction cut's load, named beside it
        for rel, name in self.load_of.items():
            if not isinstance(self.members.get(name), CompliantBase):
                raise ModelError(f"element {rel}: its load '{self.members[rel].load_element}' is not a spring or "
                                 f"damper of its network ({', '.join(self.members)}); name the compliant element "
                                 "whose torque loads it")
        self.cuts = [rel for rel, el in self.members.items() if el.cut is not None]
        self.pivots: list[int] | None = None
        self.free: list[int] = []

    def relations(self, x: PerElement, u: PerElement, p: PerElement) -> list[Relation]:
        """Every rigid relation and driven motion, per element in order."""
        out = []
        for rel, el in self.members.items():
            for coefs, const in el.rigid(p[rel]):
                nodes: dict[int, Any] = {}
                for pin, c in coefs.items():
                    n = self.top.node(rel, pin)
                    nodes[n] = nodes.get(n, 0.0) + c
                out.append((rel, nodes, Kinematics(const, 0.0, 0.0)))
            drive = el.driver(x[rel], u[rel], p[rel])
            if drive is not None:
                out.append((rel, {self.top.node(rel, drive[0]): 1.0}, drive[1]))
        return out

    def reduce(self, x: dict[str, Any], u: dict[str, Any], p: dict[str, Any]) -> Reduction:
        red = eliminate(self.top, self.relations(x, u, p), self.pivots)
        if self.pivots is None:
            self.pivots, self.free = red.pivots, red.free
        return red

    def solve(self, t: Any, q: Any, qd: Any, x: dict[str, Any], u: dict[str, Any], p: dict[str, Any], h: Any,
              mode: Callable[..., Any]) -> tuple[dict[str, dict[str, Kinematics]], Any, dict[str, Any], dict[str, Any],
                                                 PerElement]:
        """(kinematics per element and flange, qdd, flow per cut, mode per cut, context per element)
        at one state; ``h`` the step the stick test looks over; ``mode(name, condition, small_signal)``
        is the block's Block.mode."""
        red = self.reduce(x, u, p)
        index = {j: i for i, j in enumerate(self.free)}
        n = len(self.free)

        def motion(node: int) -> Kinematics:
            """A node's position and velocity; its acceleration is 0 until the accelerations are solved."""
            row, off = red.rows[node], red.offset[node]
            pos = off.pos + sum((c * q[index[j]] for j, c in row.items()), 0.0)
            vel = off.vel + sum((c * qd[index[j]] for j, c in row.items()), 0.0)
            return Kinematics(pos, vel, 0.0)

        def acceleration(node: int, qdd: Any) -> Any:
            return red.offset[node].acc + sum((c * qdd[index[j]] for j, c in red.rows[node].items()), 0.0)

        def gradient(node: int) -> ca.SX:
            g = ca.SX(n, 1)  # structurally sparse: a chain's mass matrix stays diagonal
            for j, c in red.rows[node].items():
                g[index[j]] = c
            return g

        kin = {rel: {pin: motion(self.top.node(rel, pin)) for pin in el.pins + [GROUND]}
               for rel, el in self.members.items()}
        ctx = self.contexts(kin, x, u, p)
        M, Q = ca.SX(n, n), ca.SX(n, 1)
        effort_at: dict[int, Any] = {}  # the elements' efforts on each node (for the flow on a causal block)
        for rel, el in self.members.items():
            for pin, inertia in el.masses(p[rel]):
                node = self.top.node(rel, pin)
                g = gradient(node)
                M += inertia * (g @ g.T)
                Q -= inertia * g * red.offset[node].acc
            for pin, effort in el.loads(kin[rel], x[rel], u[rel], p[rel], ctx[rel]).items():
                node = self.top.node(rel, pin)
                Q += effort * gradient(node)
                effort_at[node] = effort_at.get(node, 0.0) + effort
        G, rel_vel, rel_acc = [], [], []
        for rel in self.cuts:
            pos_pin, neg_pin = self.members[rel].cut  # type: ignore[misc]
            a, b = self.top.node(rel, pos_pin), self.top.node(rel, neg_pin)
            G.append(gradient(a) - gradient(b))
            rel_vel.append(kin[rel][pos_pin].vel - kin[rel][neg_pin].vel)
            rel_acc.append(red.offset[a].acc - red.offset[b].acc)

        def accelerations(stuck: list[Any], target: list[Any], sliding: list[Any]) -> tuple[Any, list[Any]]:
            K = len(self.cuts)
            if K == 0:
                return _solve(M, Q), []
            A, rhs = ca.SX(n + K, n + K), ca.vertcat(Q, ca.SX.zeros(K))
            A[:n, :n] = M
            for k in range(K):
                A[:n, n + k] = G[k]
                A[n + k, :n] = stuck[k] * G[k].T
                A[n + k, n + k] = 1 - stuck[k]
                rhs[n + k] = stuck[k] * (target[k] - rel_acc[k]) + (1 - stuck[k]) * sliding[k]
            z = ca.solve(A, rhs)
            return z[:n], [z[n + k] for k in range(K)]

        flows, modes = self._friction(accelerations, rel_vel, G, rel_acc, u, p, ctx, h, mode)
        qdd, flow = accelerations(*flows)
        for rel, pins in kin.items():  # positions and velocities as before; the accelerations now known
            for pin, k in pins.items():
                pins[pin] = k._replace(acc=acceleration(self.top.node(rel, pin), qdd))
        solved = dict(zip(self.cuts, flow))
        for rel, f in solved.items():  # a cut acts on its two nodes (-flow on the positive one)
            a, b = (self.top.node(rel, pin) for pin in self.members[rel].cut)  # type: ignore[union-attr]
            effort_at[a], effort_at[b] = effort_at.get(a, 0.0) - f, effort_at.get(b, 0.0) + f
        for rel, el in self.members.items():
            if el.drives_by_signal:  # the flow on a causal block moving the node: the efforts there, by virtual work
                driven = u[rel][el.domain.pos]
                solved[rel] = sum((e * ca.jacobian(ca.SX(red.offset[node].pos), driven)
                                   for node, e in effort_at.items()), ca.SX(0.0))
        return kin, qdd, solved, modes, ctx

    def contexts(self, kin: dict[str, dict[str, Kinematics]], x: PerElement, u: PerElement,
                 p: PerElement) -> PerElement:
        """What each element's law may read beside its own flanges: a cut's relative position
        ``phi`` and, where it names a ``load_element``, that element's flow ``tau`` (a compliant
        element's: positions and velocities only, so no loop through the accelerations)."""
        out: PerElement = {}
        for rel, el in self.members.items():
            out[rel] = {}
            if el.cut is not None:
                a, b = el.cut
                out[rel]["phi"] = kin[rel][a].pos - kin[rel][b].pos
            if rel in self.load_of:
                name = self.load_of[rel]
                load = self.members[name]
                out[rel]["tau"] = load.values_of(kin[name], x[name], u[name], p[name], None, 0.0)[load.domain.flow]
        return out

    def _friction(self, accelerations: Callable[..., Any], rel_vel: list[Any], G: list[Any], rel_acc: list[Any],
                  u: dict[str, Any], p: dict[str, Any], ctx: PerElement, h: Any, mode: Callable[..., Any],
                  ) -> tuple[tuple[list[Any], list[Any], list[Any]], dict[str, Any]]:
        """Stuck or sliding per friction cut, decided from the step's start (Block.mode): a cut
        whose relative speed would reach zero within the step under sliding friction is a
        candidate; it sticks if the flow that holds it is within breakaway, else breaks away the
        way that flow pushes. While stuck its relative speed is brought to exactly zero by the
        step's end (the target -w_rel(step start) / h)."""
        els = [self.members[r] for r in self.cuts]
        rigid = [el.cut_rigid for el in els]
        engaged = [ca.SX(1.0) if r else ca.if_else(el.engaged(u[c], p[c]), 1.0, 0.0)
                   for r, el, c in zip(rigid, els, self.cuts)]

        def sliding_flow(k: int, direction: Any) -> Any:
            c = self.cuts[k]
            return 0.0 if rigid[k] else els[k].sliding_flow(rel_vel[k], direction, u[c], p[c], ctx[c]) * engaged[k]

        K = len(els)
        one = [1.0 if r else 0.0 for r in rigid]
        by_sign = [sliding_flow(k, ca.sign(rel_vel[k])) for k in range(K)]  # sliding friction as the speeds are
        qdd0, _ = accelerations(one, [0.0] * K, by_sign)
        stuck, direction, target, modes = [], [], [], {}
        candidates = []
        for k in range(K):
            a_rel = ca.dot(G[k], qdd0) + rel_acc[k]
            candidates.append(ca.logic_and(engaged[k] > 0, rel_vel[k] * (rel_vel[k] + h * a_rel) <= 0))
        _, hold = accelerations([1.0 if r else ca.if_else(cand, 1.0, 0.0) for r, cand in zip(rigid, candidates)],
                                [0.0] * K, by_sign)
        for k, c in enumerate(self.cuts):
            tag = f"c{k}"
            if rigid[k]:
                stuck.append(1.0)
                direction.append(0.0)
                target.append(0.0)
                continue
            up, down = els[k].breakaway_levels(u[c], p[c], ctx[c])
            holds = ca.logic_and(candidates[k], ca.logic_and(hold[k] <= up, hold[k] >= -down))
            s = mode(f"stuck_{tag}", holds, False)  # linearised sliding, as a drive at rest (Block.mode)
            d = mode(f"dir_{tag}", ca.if_else(candidates[k], ca.sign(hold[k]), ca.sign(rel_vel[k])) * engaged[k])
            w0 = mode(f"wrel_{tag}", rel_vel[k])
            stuck.append(s)
            direction.append(d)
            target.append(-w0 / h)
            modes[c] = ca.if_else(engaged[k] > 0, ca.if_else(s > 0, 0.0, d), 2.0)
        sliding = [sliding_flow(k, direction[k]) for k in range(K)]
        return (stuck, target, sliding), modes


def _sibling(rel: str, name: str) -> str:
    """The element ``name`` in the same subsystem as element ``rel`` (how an element names another)."""
    return f"{rel.rpartition('/')[0]}/{name}" if "/" in rel else name


def _solve(M: ca.SX, Q: ca.SX) -> ca.SX:
    """M \\ Q, by division where M is diagonal (chains of inertias and compliances)."""
    n = M.shape[0]
    if M.sparsity().is_diag() or n == 1:
        return Q / ca.diag(M)
    return ca.solve(M, Q)


# ----- the two blocks ---------------------------------------------------------------------

class _Symbols:
    """Per element dicts of its parameters, inputs and own states, cut out of a block's vectors."""

    @staticmethod
    def params(net: NetworkBlock, p: SymDict) -> dict[str, dict[str, Any]]:
        return {rel: {prm.name: p[f"{rel}.{prm.name}"] for prm in el.parameters} for rel, el in net.members.items()}

    @staticmethod
    def inputs(net: NetworkBlock, u: SymDict) -> dict[str, dict[str, Any]]:
        return {rel: {name: u[f"{rel}.{name}"] for name in el.inputs} for rel, el in net.members.items()}

    @staticmethod
    def states(net: NetworkBlock, xs: Any) -> tuple[Any, Any, dict[str, dict[str, Any]]]:
        n = net.dof
        q, qd, at = xs[:n], xs[n:2 * n], 2 * n
        own: dict[str, dict[str, Any]] = {}
        for rel, el in net.members.items():
            own[rel] = {}
            for sname, spec in el.states.items():
                own[rel][sname] = xs[at:at + spec.size]
                at += spec.size
        return q, qd, own


STICK_STEP = Parameter("h", 0.0, "s", "the step a friction cut's stick test looks over (set by the run: its "
                       "integration step, a multirate group's period)", lower=0.0, from_run="step")


class NetworkBlock(Block):
    """The states of one acausal network and its variables of positions and velocities alone;
    its parameters are the elements' own, named ``element.parameter``."""

    def __init__(self, name: str, top: Topology, paths: dict[str, str]) -> None:
        self.members, self.paths = top.members, paths
        self.parameters = tuple(replace(prm, name=f"{rel}.{prm.name}", default=el.values[prm.name].tolist())
                                for rel, el in self.members.items() for prm in el.parameters) + (STICK_STEP,)
        self.eq = Equations(top)
        numeric = {rel: _numbers(el.values) for rel, el in self.members.items()}
        red = self._numeric_reduction(numeric, None)  # decides the coordinates (errors here are structural)
        self.dof = len(self.eq.free)
        self._check_inertia(red, numeric)
        self.readout_vars: dict[str, list[str]] = {}
        self.state_vars: dict[str, list[str]] = {}
        super().__init__(name)
        self._check_adaptors()
        self._partition()

    def values_with(self, overrides: dict[str, Any]) -> dict[str, np.ndarray]:
        """As Block.values_with, an error naming the element as the user does ('joint1/hd.ratio')."""
        specs = {prm.name: prm for prm in self.parameters}
        values = dict(self.values)
        for name, value in overrides.items():
            rel, _, own = name.rpartition(".")
            if name not in specs:
                el = self.members.get(rel)
                known = [prm.name for prm in el.parameters] if el is not None else list(specs)
                raise ModelError(f"block {self.paths.get(rel, self.name)} ({type(el or self).__name__}) has no "
                                 f"parameter '{own or name}'{suggest(own or name, known)}")
            spec = specs[name]
            values[name] = (replace(spec, name=own).validate(self.paths[rel], value) if rel in self.paths
                            else spec.validate(self.name, value))
        return values

    def mode_label(self, name: str) -> str:
        """A mode of this block as 'element (mode)': its friction cuts' modes are named by cut (c0, c1, ...)."""
        kind, _, tag = name.rpartition("_")
        if tag.startswith("c") and tag[1:].isdigit() and int(tag[1:]) < len(self.eq.cuts):
            return f"{self.paths[self.eq.cuts[int(tag[1:])]]} ({kind})"
        return f"{self.name} ({name})"

    def _numeric_reduction(self, numeric: PerElement, values: dict[str, np.ndarray] | None) -> Reduction:
        """The rigid relations eliminated with numbers: the elements' own values (``values`` None:
        the first pass, which fixes the pivots) or this block's run values, the sources' states at
        their start, the inputs 0."""
        starts = {rel: dict(zip(el.states, np.ravel(el.state_start(
            None if values is None else self._element_values(rel, values))).tolist()))
            for rel, el in self.members.items()}
        zeros = {rel: {i: 0.0 for i in el.inputs} for rel, el in self.members.items()}
        if values is None:
            return self.eq.reduce(starts, zeros, numeric)
        return eliminate(self.eq.top, self.eq.relations(starts, zeros, numeric))

    def _check_inertia(self, red: Reduction, values: PerElement) -> None:
        """Every coordinate left must carry inertia, else its acceleration is undetermined."""
        M = np.zeros((self.dof, self.dof))
        for rel, el in self.members.items():
            for pin, inertia in el.masses(values[rel]):
                g = red.numeric_row(self.eq.top.node(rel, pin))
                M += float(inertia) * np.outer(g, g)
        for i, j in enumerate(red.free):
            if M[i, i] <= 0:
                nodes = [n for n in range(self.eq.top.n_nodes) if j in red.rows[n]]
                pins = ", ".join(p for n in nodes for p in self.eq.top.pins_at(n))
                raise ModelError(f"acausal network: {pins} move(s) with no inertia attached, so its acceleration is "
                                 "undetermined; attach an Inertia (Mass) there, or fix or drive it")
        if self.dof and np.min(np.linalg.eigvalsh(M)) <= 1e-12 * np.max(np.diag(M)):
            raise ModelError("acausal network: its inertias do not determine every motion (singular mass matrix)")

    def declare(self) -> None:
        n = self.dof
        for rel, el in self.members.items():
            for name, spec in el.inputs.items():
                _put(self, PortSpec(f"{rel}.{name}", "in", spec.quantity, spec.size, spec.default,
                                        spec.description))
        if n:
            self.add_state("q", None, size=n, bound=1e7)
            self.add_state("qd", None, size=n, bound=1e7)
        for i, el in enumerate(self.members.values()):
            for sname, spec in el.states.items():
                self.add_state(f"e{i}_{sname}", spec.quantity, spec.size, bound=spec.bound)
        size = self.X_size
        _put(self, PortSpec("state", "out", None, size, internal=True))
        _put(self, PortSpec("params", "out", None, self.P_size, internal=True))

    @property
    def X_size(self) -> int:
        return 2 * self.dof + sum(s.size for el in self.members.values() for s in el.states.values())

    @property
    def P_size(self) -> int:
        return sum(int(np.prod(prm.shape)) if prm.shape else 1 for prm in self.parameters)

    def _symbols(self) -> tuple[Any, SymDict, SymDict]:
        """Free symbols for the states, inputs and parameters, to ask the equations about structure."""
        xs = ca.SX.sym("x", self.X_size)
        u = {k: ca.SX.sym(k.replace("/", "_").replace(".", "_"), s.size) for k, s in self.inputs.items()}
        p = {prm.name: ca.SX.sym("p", *(prm.shape if len(prm.shape) == 2 else (int(np.prod(prm.shape)) or 1,)))
             for prm in self.parameters}
        return xs, u, p

    def _check_adaptors(self) -> None:
        """A causal block that moves a node gives no acceleration: no network inertia may move with it."""
        xs, u, p = self._symbols()
        _q, _qd, own = _Symbols.states(self, xs)
        ue, pe = _Symbols.inputs(self, u), _Symbols.params(self, p)
        red = self.eq.reduce(own, ue, pe)
        for rel, el in self.members.items():
            if not el.drives_by_signal:
                continue
            driven = ue[rel][el.domain.pos]
            for other, body in self.members.items():
                for pin, _inertia in body.masses(pe[other]):
                    if ca.depends_on(ca.SX(red.offset[self.eq.top.node(other, pin)].pos), driven):
                        raise ModelError(f"acausal network: the adaptor {self.paths[rel]} moves {other} rigidly, but "
                                         f"a causal model gives no acceleration to move {other}'s inertia with; join "
                                         "them through a Spring or Damper, or build that side from network elements")

    def _partition(self) -> None:
        """Which variables need the inputs (the readout's) and which do not (this block's); the
        variables as one function, which both blocks' outputs call (the network solved once)."""
        xs, u, p = self._symbols()
        values = self.variables(0.0, xs, u, p, direct_modes)
        names = [(rel, var) for rel, vars_ in values.items() for var in vars_]
        self._values_fn = (ca.Function("network_values", [xs, *u.values(), *p.values()],
                                       [ca.SX(values[rel][var]) for rel, var in names]), names)
        inputs = ca.vertcat(*u.values()) if u else ca.SX(0, 1)
        for rel, vars_ in values.items():
            for var, expr in vars_.items():
                needs_inputs = inputs.numel() > 0 and ca.depends_on(ca.SX(expr), inputs)
                (self.readout_vars if needs_inputs else self.state_vars).setdefault(rel, []).append(var)
        for rel, names in self.state_vars.items():
            for var in names:
                _put(self, PortSpec(f"{rel}.{var}", "out", self.members[rel].variables[var]))

    def direct_variables(self, xs: Any, u: SymDict, p: SymDict) -> dict[str, dict[str, Any]]:
        """``variables`` with the modes evaluated where used (direct_modes), by the function built once."""
        fn, names = self._values_fn
        out = fn(xs, *[u[k] for k in self.inputs], *[p[prm.name] for prm in self.parameters])
        values: dict[str, dict[str, Any]] = {}
        for (rel, var), expr in zip(names, out if isinstance(out, (list, tuple)) else [out]):
            values.setdefault(rel, {})[var] = expr
        return values

    def variables(self, t: Any, xs: Any, u: SymDict, p: SymDict, mode: Callable[..., Any]) -> dict[str, dict[str, Any]]:
        q, qd, own = _Symbols.states(self, xs)
        pe, ue = _Symbols.params(self, p), _Symbols.inputs(self, u)
        kin, _qdd, flow, modes, _ctx = self.eq.solve(t, q, qd, own, ue, pe, p["h"], mode)
        values = {}
        for rel, el in self.members.items():
            values[rel] = el.values_of(kin[rel], own[rel], ue[rel], pe[rel], flow.get(rel), modes.get(rel, 0.0))
            if el.energy_audit:
                values[rel]["energy_stored"] = el.energy(kin[rel], own[rel], ue[rel], pe[rel], flow.get(rel))[0]
                values[rel].update({f"work_{f}": own[rel][f"work_{f}"] for f, _kind in el.energy_flows})
        return values

    def state_vector(self, x: SymDict) -> Any:
        parts = ([x["q"], x["qd"]] if self.dof else []) + [x[f"e{i}_{s}"] for i, el in enumerate(self.members.values())
                                                         for s in el.states]
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xs = self.state_vector(x)
        values = self.direct_variables(xs, u, p)
        out: SymDict = {"state": xs, "params": ca.vertcat(*[ca.reshape(p[prm.name], -1, 1) for prm in self.parameters])
                        if self.parameters else ca.SX(0, 1)}
        for rel, names in self.state_vars.items():
            out.update({f"{rel}.{var}": values[rel][var] for var in names})
        return out

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        xs = self.state_vector(x)
        q, qd, own = _Symbols.states(self, xs)
        pe, ue = _Symbols.params(self, p), _Symbols.inputs(self, u)
        kin, qdd, flow, _modes, ctx = self.eq.solve(t, q, qd, own, ue, pe, p["h"], self.mode)
        out: SymDict = {"q": qd, "qd": qdd} if self.dof else {}
        for i, (rel, el) in enumerate(self.members.items()):
            for sname, value in el.state_derivatives(own[rel], ue[rel], pe[rel], kin[rel], ctx[rel]).items():
                out[f"e{i}_{sname}"] = value
            if el.energy_audit:
                powers = el.energy(kin[rel], own[rel], ue[rel], pe[rel], flow.get(rel))[1]
                out.update({f"e{i}_work_{f}": powers.get(f, 0.0) for f, _kind in el.energy_flows})
        return out

    def state_start(self, values: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """q and qd at t = 0 from the inertias' start values, which the rigid relations must allow."""
        vals = self.values if values is None else values
        numeric = {rel: _numbers(self._element_values(rel, vals)) for rel in self.members}
        red = self._numeric_reduction(numeric, vals)
        rows, pos, vel, who = [], [], [], []
        for rel, el in self.members.items():
            if isinstance(el, InertiaBase):
                node = self.eq.top.node(rel, "flange_a")
                d = el.domain
                rows.append(red.numeric_row(node))
                pos.append(float(el.start_position(numeric[rel])) - float(red.offset[node].pos))
                vel.append(float(numeric[rel][f"{d.vel}_start"]) - float(red.offset[node].vel))
                who.append(rel)
        q0 = qd0 = np.zeros(self.dof)
        if rows:
            A = np.array(rows).reshape(len(rows), self.dof)
            for target, what in ((np.array(pos), "positions"), (np.array(vel), "velocities")):
                sol = np.linalg.lstsq(A, target, rcond=None)[0] if self.dof else np.zeros(0)
                bad = np.abs(A @ sol - target) > 1e-9 * (1 + np.abs(target))
                if np.any(bad):
                    names = ", ".join(who[i] for i in np.flatnonzero(bad))
                    raise ModelError(f"acausal network: the start {what} of {names} disagree with the rigid relations "
                                     f"that tie them to the others ({', '.join(who)}); give start values that the "
                                     "gears, fixed points and sources allow")
                if what == "positions":
                    q0 = sol
                else:
                    qd0 = sol
        own = [np.ravel(el.state_start(self._element_values(rel, vals))) for rel, el in self.members.items()
               if el.states]
        return np.concatenate([q0, qd0] + own).astype(float)

    def _element_values(self, rel: str, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One element's parameter values out of this block's (``element.parameter`` names)."""
        el = self.members[rel]
        return {prm.name: values[f"{rel}.{prm.name}"] for prm in el.parameters}


def _numbers(values: dict[str, Any]) -> dict[str, Any]:
    """Parameter values as the numeric pass of the equations takes them: floats, arrays for tables."""
    return {k: (float(v) if np.ndim(v) == 0 else np.asarray(v, float)) for k, v in values.items()}


def _put(block: Block, spec: PortSpec) -> None:
    """Declare a port named ``element.variable``, where the element may sit in a subsystem
    (``sub/element.w``): the element's own names were checked when it was made."""
    (block.inputs if spec.direction == "in" else block.outputs_spec)[spec.name] = spec


def direct_modes(name: str, condition: Any, small_signal: bool | None = None) -> Any:
    """Modes evaluated where they are used (outputs, at a step's start: the modes the step keeps)."""
    return condition


class NetworkReadout(Block):
    """The network's variables that need its accelerations or solved flows (no states)."""

    def __init__(self, name: str, hub: NetworkBlock) -> None:
        self.hub = hub
        super().__init__(name)

    def declare(self) -> None:
        hub = self.hub
        for spec in hub.inputs.values():
            _put(self, spec)
        _put(self, PortSpec("state", "in", None, hub.X_size, internal=True))
        _put(self, PortSpec("params", "in", None, hub.P_size, internal=True))
        for rel, names in hub.readout_vars.items():
            for var in names:
                _put(self, PortSpec(f"{rel}.{var}", "out", hub.members[rel].variables[var]))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        hub, at, pd = self.hub, 0, {}
        for prm in hub.parameters:
            size = int(np.prod(prm.shape)) if prm.shape else 1
            flat = u["params"][at:at + size]
            pd[prm.name] = ca.reshape(flat, *prm.shape) if len(prm.shape) == 2 else flat
            at += size
        values = hub.direct_variables(u["state"], u, pd)
        return {f"{rel}.{var}": values[rel][var] for rel, names in hub.readout_vars.items() for var in names}


# ----- absorbing the elements of a flattened diagram --------------------------------------

@dataclass
class Absorbed:
    """Where the elements went: element path -> (network block path, name inside), and the
    aliases a result offers (``damper.w_rel`` for the network's signal)."""

    members: dict[str, tuple[str, str]] = field(default_factory=dict)
    aliases: dict[str, str] = field(default_factory=dict)
    inputs: dict[tuple[str, str], list[tuple[str, str]]] = field(default_factory=dict)
    # a readout's copy of an element input -> the network block's (an injected value feeds both)
    shared: dict[tuple[str, str], tuple[str, str]] = field(default_factory=dict)
    prefixes: dict[str, str] = field(default_factory=dict)  # network block path -> its subsystem prefix

    def parameter(self, path: str, name: str) -> str:
        """'block.parameter' as a user names it: an element's ('joint1/spring.K'), not its network's;
        the network's own (its stick test's step ``h``) by the network ('joint1/network.h')."""
        if path in self.prefixes and "." in name:
            return f"{self.prefixes[path]}{name}"
        return f"{path}.{name}"

    def redirect_input(self, path: str, port: str) -> list[tuple[str, str]]:
        """The network ports an element's input became (itself for any other block)."""
        return self.inputs.get((path, port), [(path, port)])

    def leaf(self, name: str) -> str:
        """A flattened diagram's 'block.port' as the plan names it: an element's output is its
        network's signal, an element's input its network block's input."""
        if name in self.aliases:
            return self.aliases[name]
        path, _, port = name.partition(".")
        return ".".join(self.redirect_input(path, port)[0])


def absorb(flat: Flat) -> tuple[Flat, Absorbed]:
    """``flat`` with its acausal elements replaced by one network block (and its readout) per
    connected network; connections to elements' ports go to the network's."""
    done = Absorbed()
    elements = {p: b for p, b in flat.blocks.items() if isinstance(b, Element)}
    if not elements:
        return flat, done
    for path, el in elements.items():
        problem = el.network_problem()
        if problem:
            raise ModelError(f"element {path}: {problem}")
    groups = _networks(elements, flat.acausal)
    new = Flat(connections=[], acausal=[])
    placed: set[int] = set()
    where: dict[str, tuple[str, str, NetworkBlock, NetworkReadout | None]] = {}
    taken = set(flat.blocks)
    for paths in groups:
        prefix = _common_prefix(paths)
        rel = {p: p[len(prefix):] for p in paths}
        members = {rel[p]: elements[p] for p in paths}
        joined = [((rel[a[0]], a[1]), (rel[b[0]], b[1])) for a, b in flat.acausal if a[0] in rel]
        name = _fresh("network", {t.rsplit("/", 1)[-1] for t in taken if t.startswith(prefix)})
        hub = NetworkBlock(name, topology(members, joined), {rel[p]: p for p in paths})
        readout = NetworkReadout(f"{name}_out", hub) if hub.readout_vars else None
        taken |= {prefix + name, prefix + f"{name}_out"}
        for p in paths:
            where[p] = (prefix, rel[p], hub, readout)
    for path, blk in flat.blocks.items():
        if path not in elements:
            new.blocks[path] = blk
            continue
        prefix, _rel, hub, readout = where[path]
        gi = id(hub)
        if gi not in placed:  # the network takes its first element's place in the order
            placed.add(gi)
            new.blocks[prefix + hub.name] = hub
            if readout is not None:
                new.blocks[prefix + readout.name] = readout
                new.connections += [Connection(prefix + hub.name, "state", prefix + readout.name, "state"),
                                    Connection(prefix + hub.name, "params", prefix + readout.name, "params")]
    for path, (prefix, rel, hub, readout) in where.items():
        hub_path = prefix + hub.name
        done.members[path] = (hub_path, rel)
        done.prefixes[hub_path] = prefix
        for var in hub.state_vars.get(rel, []):
            done.aliases[f"{path}.{var}"] = f"{hub_path}.{rel}.{var}"
        for var in hub.readout_vars.get(rel, []):
            done.aliases[f"{path}.{var}"] = f"{prefix}{readout.name}.{rel}.{var}"  # type: ignore[union-attr]
        for port in elements[path].inputs:
            targets = [(hub_path, f"{rel}.{port}")] + ([(prefix + readout.name, f"{rel}.{port}")] if readout else [])
            done.inputs[(path, port)] = targets
            if readout:
                done.shared[(prefix + readout.name, f"{rel}.{port}")] = targets[0]
    for c in flat.connections:
        src, sport = c.src, c.src_port
        if src in elements:
            src, sport = done.aliases[f"{src}.{sport}"].split(".", 1)
        for dst, dport in done.redirect_input(c.dst, c.dst_port):
            new.connections.append(Connection(src, sport, dst, dport, c.unchecked_unit))
    return new, done


def _networks(elements: dict[str, Element], joined: list[tuple[tuple[str, str], tuple[str, str]]]) -> list[list[str]]:
    """The element paths of each connected network, in the diagram's order."""
    parent = {p: p for p in elements}

    def root(p: str) -> str:
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    for (a, _), (b, _) in joined:
        parent[root(a)] = root(b)
    groups: dict[str, list[str]] = {}
    for p in elements:
        groups.setdefault(root(p), []).append(p)
    return list(groups.values())


def _common_prefix(paths: list[str]) -> str:
    """The subsystem path all elements share ('' or 'sub/')."""
    parts = [p.split("/")[:-1] for p in paths]
    common: list[str] = []
    for level in zip(*parts):
        if len(set(level)) != 1:
            break
        common.append(level[0])
    return "".join(f"{c}/" for c in common)


def _fresh(base: str, taken: set[str]) -> str:
    name, i = base, 2
    while name in taken or f"{name}_out" in taken:
        name, i = f"{base}{i}", i + 1
    return name
