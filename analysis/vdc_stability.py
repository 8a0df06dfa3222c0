"""Paper B's stability argument (Eq. 20-23) checked along a run of the VDC arm: the links and the joints.

The non-negative function of Eq. 20, V = V_L + sum_i V_J(i):
- the links: V_L = sum_i 1/2 (V_rA(i) - V_A(i))^T M_i (V_rA(i) - V_A(i)) + 1/2 dx~^T K dx~, i.e.
  1/2 e^T M(q) e with e = dq_r - dq, plus the impedance's spring (dx~ = x - x_pg, the generated path);
- each joint (Eq. 18-19 around the flexible joint): V_J = 1/2 B s^2 + 1/2 (tau_r - K d)^2 / K
  + 1/2 lam_i K e_int^2, with s = dtheta_r - dtheta the motor's speed error, d = theta - q the spring's
  deflection and e_int the controller's torque integral (its storage; Eq. 19 has no integral).
Eq. 21-23 bound its rate: dV/dt <= -dx~^T D dx~ + P_env, the environment's power on the tool
P_env = tau_env^T (dq - dq_r); the joints' virtual power p_i = e_i (tau_ri - tau_i) (= W_A(i) - W_B(i-1),
Eq. 22) leaves V_L and enters V_J, and the joints dissipate k s^2 + lam_m (tau_r - tau)^2 / K + D dd^2.
Two inputs the paper's argument assumes away are added to the bound, each reported: the drives'
departure from the controllers' model of them, s ((tau_m - F_hat) - (tau_act - F)) (Eq. 17 makes the
friction part vanish with an exact regressor; ours is evaluated at the required speed, a stuck drive's
friction is not Y K, and the actuator lags tau_m), and the required torque's changes, which store
(tau_r - K d) dtau_r / K + B s lam_m dtau_r / K (Eq. 18 differentiated: the joint controller takes
dtheta_d = dq_d, and a step of tau_r has no rate to feed forward). Everything else our controllers do
beyond the paper (the torque sensor's angle, its noise, the torque integral's clamp) must be absorbed
by the joints' dissipation, or the check fails.
Checked on the records over 10 ms windows: the excess (dV - integral of the bound) / window against a
tolerance made of the errors the run's steps can make, each to first order, times SAFETY: the
trapezoid's error at the record step (power monotone between records), the holds of the Cartesian law
(5 kHz) and of the joint controllers (20 kHz) (each sample's jump delta of a required speed stores
1/2 delta^T M delta; a torque or acceleration held for T departs from the continuous law by T/2 x its
rate), a sample's jump that a window's edge cuts off from its feedforward, the torque sensors' noise
in dtheta_r, half a count of the link encoders in the impedance force, and RESOLUTION of V's largest
value.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np
from jointsim.analysis.vdc_joint_storage import NotAPaperJoint, joint_storage
from jointsim.components.control.vdc import VDCChain
from jointsim.systems import codegen
from jointsim.systems.results import release_pages

WINDOW_S = 10e-3  # the excess is judged over windows of this length (50 Cartesian periods)
SAFETY = 2.0  # the tolerance's bounds are first-order estimates: the largest seen in the collision run was 1.5
RESOLUTION = 1e-9  # of V's largest value: below it a window's energy is the integration's and the records' rounding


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


def judge(t: np.ndarray, V: np.ndarray, bound_w: np.ndarray, hold_j: np.ndarray, window: float = WINDOW_S,
          input_j: np.ndarray | None = None, edge_j: np.ndarray | None = None) -> Bound:
    """Windows of ``window`` seconds: excess = (V_end - V_start - integral of ``bound_w`` - ``input_j``)
    / window, tolerance = SAFETY x (trapezoid error bound + ``hold_j``, the hold's and the encoders'
    energy per record interval, + ``edge_j`` at both ends, + RESOLUTION x V's largest value) / window.
    ``input_j``: energy entering per record interval [J]; ``edge_j``: per record, what a window ending
    there may cut off (a sample's jump of a held reference, whose feedforward comes after it) [J]."""
    dt = np.diff(t)
    step = float(np.median(dt))
    w = max(1, int(round(window / step)))
    if len(t) <= w:
        return Bound(False, float("nan"), float("nan"), float("nan"))
    entering = 0.5 * (bound_w[1:] + bound_w[:-1]) * dt + (0.0 if input_j is None else input_j[1:])
    cum = np.concatenate([[0.0], np.cumsum(entering)])
    quad = np.concatenate([[0.0], np.cumsum(0.5 * dt * np.abs(np.diff(bound_w)) + hold_j[1:])])
    span = t[w:] - t[:-w]
    excess = (V[w:] - V[:-w] - (cum[w:] - cum[:-w])) / span
    edges = 0.0 if edge_j is None else edge_j[w:] + edge_j[:-w]
    floor = RESOLUTION * float(np.max(np.abs(V)))  # a run at rest: every other term is zero there
    tolerance = SAFETY * (quad[w:] - quad[:-w] + edges + floor) / span
    holds = bool(np.all(excess <= tolerance))
    k = int(np.argmax(excess if holds else excess - tolerance))  # the largest excess, or the worst break
    return Bound(holds, float(excess[k]), float(tolerance[k]), float(t[k]))


def _link_terms(arm: Any) -> ca.Function:
    """Per record: V_L, the joints' virtual power, the impedance's dissipation (stiffness ``K``, damping
    ``D``), VDC's velocity feedback's (``k_v``), the environment's power, W_A and W_B per link (Eq. 21),
    the Coriolis residual, the energy 1/2 jump^T M jump a change ``jump`` of dq_r stores, the first-order
    part of a jump of dq_r and of x_pg (``jump_x``) |e^T M jump| + |dx~^T K jump_x|, |e^T M jump_dd| for
    a change ``jump_dd`` of ddq_r, and the most power the link encoders' ``resolution`` [rad] (half a
    count on each joint) can shift in the impedance force, as one CasADi function (the gains and the
    resolution its last inputs)."""
    n, m = arm.n, arm.task_size
    Kd, Dd, k_v, resolution = ca.SX.sym("K", m, m), ca.SX.sym("D", m, m), ca.SX.sym("k_v", n), ca.SX.sym("res")
    q, dq, dq_r, ddq_r, tau_r, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "dq_r", "ddq_r", "tau_r", "tau"))
    f, x_pg, dx_pg = ca.SX.sym("f", 6), ca.SX.sym("x_pg", m), ca.SX.sym("dx_pg", m)
    jump = ca.SX.sym("jump", n)  # the change of dq_r since the previous record
    jump_dd = ca.SX.sym("jump_dd", n)  # and of ddq_r
    jump_x = ca.SX.sym("jump_x", m)  # and of x_pg
    M, J6 = ca.substitute(arm.M_expr, arm.q, q), ca.substitute(arm.J_expr, arm.q, q)
    xt = arm.task_expr(q)
    Jt = ca.jacobian(xt, q)
    e, err, derr = dq_r - dq, xt - x_pg, ca.mtimes(Jt, dq) - dx_pg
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
    outs = [V, ca.dot(e, tau_r - tau), -ca.mtimes([derr.T, Dd, derr]), -ca.dot(e, k_v * e),
            ca.dot(tau_env, dq - dq_r),
            ca.vertcat(*W_A), ca.vertcat(*W_B), coriolis, 0.5 * ca.mtimes([jump.T, M, jump]),
            ca.fabs(ca.mtimes([e.T, M, jump_dd])),
            ca.fabs(ca.mtimes([e.T, M, jump])) + ca.fabs(ca.mtimes([err.T, Kd, jump_x])),
            ca.dot(ca.fabs(derr), ca.mtimes(ca.fabs(Kd), ca.mtimes(ca.fabs(Jt), ca.DM.ones(n, 1)))) * resolution / 2]
    return ca.Function("vdc_link_terms", [q, dq, dq_r, ddq_r, tau_r, tau, f, x_pg, dx_pg, jump, jump_dd, jump_x,
                                          Kd, Dd, k_v, resolution], outs)


def _tool_wrench(result: Any, diagram: Any) -> np.ndarray:
    """The wrench on the tool as the arm received it: the signal driving ``arm.f_ext`` (one environment
    block's, or their sum), zero when nothing drives it."""
    source = next((c for c in diagram.flatten().connections if (c.dst, c.dst_port) == ("arm", "f_ext")), None)
    return result[f"{source.src}.{source.src_port}"] if source else np.zeros((len(result.time), 6))


CHUNK_RECORDS = 65536  # records per pass over the run: the check's memory stays flat in the run's length


class _Window:
    """Records a0 .. b-1 of a result, read like the result itself (signals, time, block values)."""

    def __init__(self, result: Any, a0: int, b: int) -> None:
        self.result, self.a0, self.b = result, a0, b
        self.time = np.asarray(result.time[a0:b])

    def __getitem__(self, name: str) -> np.ndarray:
        """A copy of the window's records; a streamed run's mapped pages are released again after it."""
        records = self.result[name]
        window = np.array(records[self.a0: self.b], float)
        release_pages(records)
        return window

    def block_values(self, diagram: Any, path: str) -> dict[str, np.ndarray]:
        return self.result.block_values(diagram, path)


def _links_part(win: _Window, diagram: Any, terms: ca.Function, n: int, gains: list[np.ndarray],
                record_step: float) -> dict[str, Any]:
    """The links' terms (``terms``: _link_terms of the arm of ``n`` joints) over one window: per record
    V_L, the bound with the joints' virtual power and without it, the tolerance's energy per record
    interval and at an edge; and the window's integrals."""
    q, dq, dq_r, ddq_r, tau_r = (win[s] for s in ("arm.q", "arm.dq", "cart.dq_r", "cart.ddq_r", "cart.tau_r"))
    tau = np.column_stack([win[f"joint{i + 1}/spring.tau"] for i in range(n)])
    change = lambda a: np.diff(a, axis=0, prepend=a[:1])  # noqa: E731  since the previous record
    x_pg = win["pg.x_pg"]
    args = (q, dq, dq_r, ddq_r, tau_r, tau, _tool_wrench(win, diagram), x_pg, win["pg.dx_pg"], change(dq_r),
            change(ddq_r), change(x_pg))
    V, cut, damping, feedback, env, W_A, W_B, coriolis, stored, held_rate, first_order, quantised = (
        v.T for v in codegen.over_records(terms, [np.asarray(a, float).T for a in args], gains))
    V, cut, damping, feedback, env, coriolis, stored, held_rate, first_order, quantised = (
        np.ravel(a) for a in (V, cut, damping, feedback, env, coriolis, stored, held_rate, first_order, quantised))
    cart_period = diagram._leaf_block("cart").sample_period
    held_torque = np.abs(np.sum((dq_r - dq) * change(tau_r), axis=1))
    # per record interval: the change of dq_r spread over its samples, the held torque and ddq_r, the encoders
    hold = (stored * (cart_period / record_step) + 0.5 * cart_period * (held_torque + held_rate)
            + quantised * record_step)
    integral = lambda p: float(np.trapezoid(p, win.time, axis=0))  # noqa: E731
    return {"V": V, "bound": cut + damping + feedback + env, "dissipated": damping + feedback + env, "hold": hold,
            "edge": first_order * min(1.0, cart_period / record_step),  # a sample's jumps of dq_r and x_pg
            "W_A_j": np.trapezoid(W_A, win.time, axis=0), "W_B_j": np.trapezoid(W_B, win.time, axis=0),
            "W_peak_w": float(np.max(np.abs(np.concatenate([W_A, W_B], axis=1)))),
            "joint_virtual_power_j": integral(cut), "impedance_dissipation_j": integral(damping),
            "velocity_feedback_j": integral(feedback), "environment_j": integral(env),
            "coriolis_residual_j": integral(coriolis)}


def _joints_part(win: _Window, diagram: Any, n: int) -> dict[str, Any]:
    """Every joint's terms over one window (analysis.vdc_joint_storage): per record V_J summed, the
    inputs and the tolerance's energies; per joint the window's integrals and sums."""
    joints = [joint_storage(win, diagram, i) for i in range(n)]
    t = win.time
    return {"V": sum(j.V for j in joints), "input": sum(j.torque_steps_j + j.drive_error_j for j in joints),
            "hold": sum(j.hold_j for j in joints), "edge": sum(j.edge_j for j in joints),
            "steps": sum(j.torque_steps_j for j in joints),
            "dissipation_j": np.array([np.trapezoid(j.dissipation_w, t) for j in joints]),
            "friction_error_j": np.array([np.trapezoid(j.friction_error_w, t) for j in joints]),
            "drive_error_j": np.array([np.sum(j.drive_error_j) for j in joints]),
            "torque_steps_j": np.array([np.sum(j.torque_steps_j) for j in joints]),
            "V_max_j": np.array([np.max(j.V) for j in joints])}


def _passes(result: Any, part: Any) -> dict[str, Any]:
    """``part(window)`` over the run in windows of CHUNK_RECORDS (each led in by the record before it,
    for the changes since the previous record): per-record arrays joined without the lead-ins, the
    integrals (the windows' intervals are disjoint) and sums added, maxima taken."""
    n, pieces = len(result.time), []
    for a in range(0, n, CHUNK_RECORDS):
        a0 = max(a - 1, 0)
        pieces.append((a - a0, part(_Window(result, a0, min(a + CHUNK_RECORDS, n)))))
    joined: dict[str, Any] = {}
    for key in pieces[0][1]:
        values = [piece[key] for _, piece in pieces]
        if key.endswith("_max_j") or key.endswith("_peak_w"):
            joined[key] = np.max(values, axis=0)
        elif key.endswith("_j"):
            joined[key] = np.sum(values, axis=0)
        else:  # per record
            joined[key] = np.concatenate([piece[key][lead:] for lead, piece in pieces])
    return joined


def virtual_power_stability(result: Any, diagram: Any) -> dict[str, Any]:
    """Eq. 20-23 along a VDC run: whether dV/dt <= -dx~^T D dx~ + P_env (+ the two inputs of the module
    docstring) holds within the tolerance for the whole V, and for the links' part alone (with the
    joints' virtual power as its input); the worst window's excess and tolerance, the W_A / W_B flows
    per link and every term of the balance integrated over the run [J]. Read in windows of
    CHUNK_RECORDS records: a streamed run's records are not all held in memory at once."""
    arm = diagram._leaf_block("arm").arm
    n = arm.n
    pg = result.block_values(diagram, "pg")
    encoder = result.block_values(diagram, "enc_q")
    resolution = 2 * np.pi / float(np.ravel(encoder["counts"])[0]) / float(np.ravel(encoder["ratio"])[0])
    k_v = np.ravel(result.block_values(diagram, "cart")["k_v"]) if diagram._leaf_block("cart").law == "vdc" else 0.0
    gains = [np.diag(np.ravel(pg["K"])), np.diag(np.ravel(pg["D"])), np.broadcast_to(k_v, (n,)).astype(float),
             np.asarray(resolution, float)]
    t = np.asarray(result.time)
    record_step = float(np.median(np.diff(t)))
    terms = _link_terms(arm)  # built once, evaluated window by window
    L = _passes(result, lambda win: _links_part(win, diagram, terms, n, gains, record_step))
    links = judge(t, L["V"], L["bound"], L["hold"], edge_j=L["edge"])
    out = {"window_s": WINDOW_S, "record_step_s": record_step, "safety": SAFETY,
           "links": {**links.as_json(), "V_max_j": float(np.max(L["V"]))},
           **{k: [float(w) for w in L[k]] for k in ("W_A_j", "W_B_j")}, "W_peak_w": float(L["W_peak_w"]),
           **{k: float(L[k]) for k in ("joint_virtual_power_j", "impedance_dissipation_j", "velocity_feedback_j",
                                       "environment_j", "coriolis_residual_j")}}
    try:
        J = _passes(result, lambda win: _joints_part(win, diagram, n))
    except NotAPaperJoint as why:
        return {**links.as_json(), **out, "scope": f"links only (Eq. 21-23): {why}", "joints": None}
    V_all, hold, edge = L["V"] + J["V"], L["hold"] + J["hold"], L["edge"] + J["edge"]
    whole = judge(t, V_all, L["dissipated"], hold, input_j=J["input"], edge_j=edge)
    as_printed = judge(t, V_all, L["dissipated"], hold, edge_j=edge)  # Eq. 23 with no inputs
    out["joints"] = {**{k: [float(v) for v in J[k]] for k in ("dissipation_j", "friction_error_j", "drive_error_j",
                                                              "torque_steps_j", "V_max_j")},
                     "torque_steps_peak_w": float(np.max(J["steps"]) / record_step), "as_printed": as_printed.as_json()}
    scope = ("V of the links and the joints (Eq. 20-23), with the drives' departure from the controllers' model "
             "and the required torque's changes as inputs")
    return {**whole.as_json(), **out, "scope": scope, "V_max_j": float(np.max(V_all))}
