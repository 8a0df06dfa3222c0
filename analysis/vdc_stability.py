"""Paper B's stability argument (Eq. 20-23) checked along a run of the VDC arm, for the links.

The links' part of the non-negative function of Eq. 20:
V_L = sum_i 1/2 (V_rA(i) - V_A(i))^T M_i (V_rA(i) - V_A(i)) + 1/2 dx~^T K dx~, i.e. 1/2 e^T M(q) e with
e = dq_r - dq, plus the impedance's spring (dx~ = x - x_pg, the generated path). Eq. 21-23 bound its
rate: dV_L/dt <= sum_i p_i - dx~^T D dx~ + P_env, with the joints' virtual power
p_i = e_i (tau_ri - tau_i) (= W_A(i) - W_B(i-1), Eq. 22; the joint subsystems take it back) and the
environment's power on the tool P_env = tau_env^T (dq - dq_r). Checked on the records over 10 ms
windows: the excess (dV_L - integral of the bound) / window against a tolerance made of the errors
the run's steps can make, each to first order, times SAFETY: the trapezoid's error at the record step
(power monotone between records), the 5 kHz hold of the Cartesian law (each sample's jump delta of
dq_r stores 1/2 delta^T M delta; a torque held for T_c departs from the continuous law by T_c/2 x its
rate) and half a count of the link encoders in the impedance force.
The joints' part of Eq. 20 (motor kinetic, spring and controller energies) is not checked here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.control.vdc import VDCChain

WINDOW_S = 10e-3  # the excess is judged over windows of this length (50 Cartesian periods)
SAFETY = 2.0  # the tolerance's bounds are first-order estimates: the largest seen in the collision run was 1.5


@dataclass(frozen=True)
class Bound:
    """dV/dt against its bound over the run's windows: the worst window (the largest excess when all
    hold, else the one furthest beyond its tolerance), its excess and tolerance [W] and its start [s]."""

    holds: bool
    worst_excess_w: float
    tolerance_w: float
    at_s: float

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def judge(t: np.ndarray, V: np.ndarray, bound_w: np.ndarray, hold_j: np.ndarray, window: float = WINDOW_S) -> Bound:
    """Windows of ``window`` seconds: excess = (V_end - V_start - integral of ``bound_w``) / window,
    tolerance = SAFETY x (trapezoid error bound + ``hold_j``, the hold's and the encoders' energy per
    record interval) / window."""
    dt = np.diff(t)
    step = float(np.median(dt))
    w = max(1, int(round(window / step)))
    if len(t) <= w:
        return Bound(False, float("nan"), float("nan"), float("nan"))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (bound_w[1:] + bound_w[:-1]) * dt)])
    quad = np.concatenate([[0.0], np.cumsum(0.5 * dt * np.abs(np.diff(bound_w)) + hold_j[1:])])
    span = t[w:] - t[:-w]
    excess = (V[w:] - V[:-w] - (cum[w:] - cum[:-w])) / span
    tolerance = SAFETY * (quad[w:] - quad[:-w]) / span
    holds = bool(np.all(excess <= tolerance))
    k = int(np.argmax(excess if holds else excess - tolerance))  # the largest excess, or the worst break
    return Bound(holds, float(excess[k]), float(tolerance[k]), float(t[k]))


def _link_terms(arm: Any, K: np.ndarray, D: np.ndarray, resolution: float) -> ca.Function:
    """Per record: V_L, the joints' virtual power, the impedance's dissipation, the environment's
    power, W_A and W_B per link (Eq. 21), the Coriolis residual and the energy 1/2 jump^T M jump a
    change ``jump`` of dq_r stores, and the most power the link encoders' ``resolution`` [rad] (half a
    count on each joint) can shift in the impedance force, as one CasADi function."""
    n, m = arm.n, arm.task_size
    q, dq, dq_r, ddq_r, tau_r, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "dq_r", "ddq_r", "tau_r", "tau"))
    f, x_pg, dx_pg = ca.SX.sym("f", 6), ca.SX.sym("x_pg", m), ca.SX.sym("dx_pg", m)
    jump = ca.SX.sym("jump", n)  # the change of dq_r since the previous record
    M, J6 = ca.substitute(arm.M_expr, arm.q, q), ca.substitute(arm.J_expr, arm.q, q)
    xt = arm.task_expr(q)
    Jt = ca.jacobian(xt, q)
    e, err, derr = dq_r - dq, xt - x_pg, ca.mtimes(Jt, dq) - dx_pg
    Kd, Dd = ca.DM(K), ca.DM(D)
    V = 0.5 * ca.mtimes([e.T, M, e]) + 0.5 * ca.mtimes([err.T, Kd, err])
    tau_env = ca.mtimes(J6.T, f)
    F_imp = -ca.mtimes(Dd, derr) - ca.mtimes(Kd, err)  # the robot's tip force (Eq. 1)
    T = ca.substitute(arm.T_expr, arm.q, q)
    R = T[:3, :3]
    w_r = arm.task_wrench_expr(q, F_imp)
    to_tool = ca.vertcat(ca.horzcat(R.T, ca.DM.zeros(3, 3)), ca.horzcat(ca.DM.zeros(3, 3), R.T))
    g = ca.DM(arm.gravity_vector)
    ddq = arm.forward_dynamics_expr(q, dq, tau, f, g)
    W_A, W_B, coriolis = VDCChain.of(arm).link_flows(q, dq, dq_r, ddq_r, ca.mtimes(to_tool, w_r), ddq,
                                                     -ca.mtimes(to_tool, f), g)
    outs = [V, ca.dot(e, tau_r - tau), -ca.mtimes([derr.T, Dd, derr]), ca.dot(tau_env, dq - dq_r),
            ca.vertcat(*W_A), ca.vertcat(*W_B), coriolis, 0.5 * ca.mtimes([jump.T, M, jump]),
            ca.dot(ca.fabs(derr), ca.mtimes(ca.fabs(Kd), ca.mtimes(ca.fabs(Jt), ca.DM.ones(n, 1)))) * resolution / 2]
    return ca.Function("vdc_link_terms", [q, dq, dq_r, ddq_r, tau_r, tau, f, x_pg, dx_pg, jump], outs)


def _tool_wrench(result: Any, diagram: Any) -> np.ndarray:
    """The wrench on the tool as the arm received it: the signal driving ``arm.f_ext`` (one environment
    block's, or their sum), zero when nothing drives it."""
    source = next((c for c in diagram.flatten().connections if (c.dst, c.dst_port) == ("arm", "f_ext")), None)
    return result[f"{source.src}.{source.src_port}"] if source else np.zeros((len(result.time), 6))


def virtual_power_stability(result: Any, diagram: Any) -> dict[str, Any]:
    """Eq. 20-23 for the links along a VDC run: whether dV_L/dt <= sum p_i - dx~^T D dx~ + P_env holds
    within the tolerance, the worst window's excess and tolerance, the W_A / W_B flows per link
    (integrated) and every term of the balance integrated over the run [J]."""
    arm = diagram._leaf_block("arm").arm
    n = arm.n
    pg = result.block_values(diagram, "pg")
    K, D = np.diag(np.ravel(pg["K"])), np.diag(np.ravel(pg["D"]))
    t = result.time
    q, dq, dq_r, ddq_r, tau_r = (result[s] for s in ("arm.q", "arm.dq", "cart.dq_r", "cart.ddq_r", "cart.tau_r"))
    tau = np.column_stack([result[f"joint{i + 1}/spring.tau"] for i in range(n)])
    wrench = _tool_wrench(result, diagram)
    jump = np.diff(dq_r, axis=0, prepend=dq_r[:1])  # since the previous record
    encoder = result.block_values(diagram, "enc_q")
    resolution = 2 * np.pi / float(np.ravel(encoder["counts"])[0]) / float(np.ravel(encoder["ratio"])[0])
    fn = _link_terms(arm, K, D, resolution).map(len(t))
    args = (q, dq, dq_r, ddq_r, tau_r, tau, wrench, result["pg.x_pg"], result["pg.dx_pg"], jump)
    V, cut, damping, env, W_A, W_B, coriolis, stored, quantised = (np.asarray(v).T for v in fn(*[a.T for a in args]))
    V, cut, damping, env, coriolis, stored, quantised = (
        np.ravel(a) for a in (V, cut, damping, env, coriolis, stored, quantised))
    record_step = float(np.median(np.diff(t)))
    cart_period = diagram._leaf_block("cart").sample_period
    held_torque = np.abs(np.sum((dq_r - dq) * np.diff(tau_r, axis=0, prepend=tau_r[:1]), axis=1))
    # per record interval: the change of dq_r spread over its samples, the held torque, the encoders
    hold = stored * (cart_period / record_step) + 0.5 * cart_period * held_torque + quantised * record_step
    verdict = judge(t, V, cut + damping + env, hold)
    integral = lambda p: float(np.trapezoid(p, t))  # noqa: E731
    return {**verdict.as_json(), "scope": "links (Eq. 21-23; the joints' virtual power as their input)",
            "window_s": WINDOW_S, "record_step_s": record_step, "safety": SAFETY, "V_max_j": float(np.max(V)),
            "W_A_j": [integral(W_A[:, i]) for i in range(n)], "W_B_j": [integral(W_B[:, i]) for i in range(n)],
            "W_peak_w": float(np.max(np.abs(np.concatenate([W_A, W_B], axis=1)))),
            "joint_virtual_power_j": integral(cut), "impedance_dissipation_j": integral(damping),
            "environment_j": integral(env), "coriolis_residual_j": integral(coriolis)}
