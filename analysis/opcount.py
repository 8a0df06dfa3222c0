"""Computation load of the two controllers (paper B Tab. 1): the VDC recursion and the
Lagrangian closed form tau = M(q) ddq_r + C(q, dq) dq_r + g(q) (M from the links' Jacobians,
C from Christoffel symbols, g from the potential's gradient), counted as CasADi SX instructions
by kind for a generic n-link chain, with fitted growth exponents."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.control.vdc import VDCChain
from jointsim.components.physics.manipulator import Link, RigidArm

PAPER = {  # paper B Tab. 1 (additions, multiplications, functions) as functions of n
    "lagrangian": (lambda n: 98 / 3 * n**4 + 781 / 6 * n**3 + 637 / 3 * n**2 + 107 / 6 * n,
                   lambda n: 128 / 3 * n**4 + 512 / 3 * n**3 + 844 / 3 * n**2 + 76 / 6 * n,
                   lambda n: 2 * n),
    "vdc": (lambda n: 24 * n**2 + 8 * n, lambda n: 32 * n**2 + 370 * n, lambda n: 10 * n),
}
ADD = {ca.OP_ADD, ca.OP_SUB, ca.OP_NEG}
MUL = {ca.OP_MUL, ca.OP_DIV, ca.OP_SQ}
FUN = {ca.OP_SIN, ca.OP_COS, ca.OP_TAN, ca.OP_EXP, ca.OP_LOG, ca.OP_SQRT, ca.OP_POW, ca.OP_ATAN2}


def generic_chain(n: int) -> list[Link]:
    """n links: 0.3 m long, alternating twists of 90 deg, 2 kg uniform cylinders."""
    links = []
    for i in range(n):
        m, r, length = 2.0, 0.04, 0.3
        axial, trans = 0.5 * m * r**2, m * (3 * r**2 + length**2) / 12
        links.append(Link(0.3, math.pi / 2 if i % 2 else 0.0, 0.05, 0.0, m, (-0.15, 0.0, 0.0),
                          ((axial, 0, 0), (0, trans, 0), (0, 0, trans))))
    return links


def lagrangian_torque(links: list[Link], q: Any, dq: Any, dq_r: Any, ddq_r: Any, g: Any) -> Any:
    """M ddq_r + C dq_r + g from the Lagrangian (energy) formulation, symbolically."""
    arm = RigidArm(links, (0.0, 0.0, -9.81))
    n = len(links)
    _, frames = arm.fk_expr(q)
    M = ca.SX.zeros(n, n)
    pot = 0
    for i, L in enumerate(links):
        T = frames[i + 1]
        R, pc = T[:3, :3], ca.mtimes(T, ca.vertcat(ca.DM(L.com), 1))[:3]
        Jv = ca.jacobian(pc, q)
        Jw = ca.SX.zeros(3, n)
        for j in range(i + 1):
            Jw[:, j] = frames[j][:3, 2]
        I = ca.mtimes([R, ca.DM(np.array(L.inertia)), R.T])
        M += L.mass * ca.mtimes(Jv.T, Jv) + ca.mtimes([Jw.T, I, Jw])
        pot -= L.mass * ca.dot(g, pc)
    C = ca.SX.zeros(n, n)
    dM = [ca.jacobian(M[:, j], q) for j in range(n)]
    for i in range(n):
        for j in range(n):
            for k in range(n):
                C[i, j] += 0.5 * (dM[j][i, k] + dM[k][i, j] - dM[k][j, i]) * dq[k]
    return ca.mtimes(M, ddq_r) + ca.mtimes(C, dq_r) + ca.gradient(pot, q)


def count(f: ca.Function) -> dict[str, int]:
    """Instructions of an SX Function by kind."""
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    return {"additions": sum(o in ADD for o in ops), "multiplications": sum(o in MUL for o in ops),
            "functions": sum(o in FUN for o in ops), "total": len(ops)}


def controller_counts(n: int) -> dict[str, dict[str, int]]:
    links = generic_chain(n)
    q, dq, dqr, ddqr = (ca.SX.sym(s, n) for s in ("q", "dq", "dq_r", "ddq_r"))
    g, F = ca.SX.sym("g", 3), ca.SX.sym("F", 6)
    chain = VDCChain.from_dh(links)
    vdc = ca.Function("vdc", [q, dq, dqr, ddqr, F, g], [chain.required_torque(q, dq, dqr, ddqr, F, g)])
    lag = ca.Function("lagrangian", [q, dq, dqr, ddqr, g], [lagrangian_torque(links, q, dq, dqr, ddqr, g)])
    return {"vdc": count(vdc), "lagrangian": count(lag)}


def growth_exponent(ns: list[int], values: list[float]) -> float:
    """Slope of log(value) against log(n) over the largest half of the n."""
    k = max(2, len(ns) // 2)
    x, y = np.log(ns[-k:]), np.log(np.maximum(values[-k:], 1))
    return float(np.polyfit(x, y, 1)[0])


def table(ns: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)) -> dict[str, Any]:
    rows = {n: controller_counts(n) for n in ns}
    out: dict[str, Any] = {"n": list(ns), "ours": rows, "paper": {}, "exponents": {}}
    for method in ("vdc", "lagrangian"):
        out["paper"][method] = {n: {k: PAPER[method][i](n) for i, k in enumerate(
            ("additions", "multiplications", "functions"))} for n in ns}
        out["exponents"][method] = {
            "ours_total": growth_exponent(list(ns), [rows[n][method]["total"] for n in ns]),
            "paper_additions": growth_exponent(list(ns), [PAPER[method][0](n) for n in ns]),
            "paper_multiplications": growth_exponent(list(ns), [PAPER[method][1](n) for n in ns])}
    return out


def markdown(t: dict[str, Any]) -> str:
    lines = ["| n | VDC add | VDC mul | VDC fun | paper VDC add/mul/fun | Lagrangian add | mul | fun | "
             "paper Lagrangian add/mul/fun |", "|---|---|---|---|---|---|---|---|---|"]
    for n in t["n"]:
        v, lg = t["ours"][n]["vdc"], t["ours"][n]["lagrangian"]
        pv, pl = t["paper"]["vdc"][n], t["paper"]["lagrangian"][n]
        lines.append(f"| {n} | {v['additions']} | {v['multiplications']} | {v['functions']} | "
                     f"{pv['additions']:.0f}/{pv['multiplications']:.0f}/{pv['functions']:.0f} | "
                     f"{lg['additions']} | {lg['multiplications']} | {lg['functions']} | "
                     f"{pl['additions']:.0f}/{pl['multiplications']:.0f}/{pl['functions']:.0f} |")
    e = t["exponents"]
    lines += ["", f"growth exponents (largest n): VDC ours {e['vdc']['ours_total']:.2f} (paper additions "
              f"{e['vdc']['paper_additions']:.2f}, multiplications {e['vdc']['paper_multiplications']:.2f}); "
              f"Lagrangian ours {e['lagrangian']['ours_total']:.2f} (paper {e['lagrangian']['paper_additions']:.2f}, "
              f"{e['lagrangian']['paper_multiplications']:.2f})"]
    return "\n".join(lines) + "\n"
