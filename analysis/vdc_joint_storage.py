"""One flexible joint's part of paper B's V (Eq. 20) along a run, from its records: the motor's speed
error, the spring's torque error and the torque integral as stored energy, the dissipation Eq. 19
adds, and the two inputs the paper's argument assumes away (see analysis.vdc_stability).

The joint controller's law (components.control.flexible_joint) is evaluated again on the recorded
inputs and states: the records are at sample instants, where the controller ran on exactly these
values; the drive's friction torque is recorded (its network decided the stick mode from exactly
these states)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components import rotational
from jointsim.components.control.flexible_joint import AdaptiveJointController
from jointsim.components.physics.harmonic_drive import DriveFriction, JointSpring
from jointsim.components.physics.sensors import TorqueSensor
from jointsim.systems import codegen


@dataclass(frozen=True)
class JointStorage:
    """Per record (arrays over the run): V_J [J], the joint's dissipation k s^2 + lam_m (tau_r -
    tau)^2 / K + D dd^2 [W], the friction compensation's error power s (F - F_hat) [W]; per record
    interval [J]: the energy s ((tau_m - F_hat) - (tau_act - F)) the drive puts in beyond the
    controller's model of it (its friction not F_hat, its actuator's torque not tau_m), the energy the
    required torque's changes store, (tau_r - K d) dtau_r / K in the spring and B s lam_m dtau_r / K in
    the motor's speed error (theta_d and dtheta_r move with tau_r), and the first-order energy of the
    20 kHz hold and of the torque sensor's noise in dtheta_r (tolerance); per record, a sample's
    first-order jump B s delta of dtheta_r (a window's edge may cut it, tolerance)."""

    V: np.ndarray
    dissipation_w: np.ndarray
    friction_error_w: np.ndarray
    drive_error_j: np.ndarray
    torque_steps_j: np.ndarray
    hold_j: np.ndarray
    edge_j: np.ndarray


class NotAPaperJoint(Exception):
    """The joint is not paper B's (an AdaptiveJointController with a Cartesian tau_r around a
    harmonic drive and a linear spring): its V_J is not defined here."""


def _evaluate(name: str, build: Any, arrays: dict[str, np.ndarray], constants: dict[str, Any]) -> dict[str, np.ndarray]:
    """``build(symbols, constant symbols) -> {name: expression}`` evaluated on every record of ``arrays``
    (name -> records x size), ``constants`` (a block's parameter values) the same for all, as generated
    C where a compiler is found: one function per block structure, whatever the values."""
    syms = {k: ca.SX.sym(k, a.shape[1]) for k, a in arrays.items()}
    consts = {k: ca.SX.sym(f"p_{k}", int(np.size(v))) for k, v in constants.items()}
    out = build(syms, consts)
    fn = ca.Function(name, [*syms.values(), *consts.values()], list(out.values()))
    res = codegen.over_records(fn, [a.T for a in arrays.values()],
                               [np.ravel(np.asarray(v, float)) for v in constants.values()])
    return {k: np.ravel(v) for k, v in zip(out, res)}


def _records(result: Any, name: str) -> np.ndarray:
    return np.asarray(result[name], float).reshape(len(result.time), -1)


def _inputs(result: Any, connections: list[Any], block: Any, path: str) -> dict[str, np.ndarray]:
    """The signals ``block`` (at ``path``) received, per input port: its source's records, or the
    port's default where unconnected."""
    n = len(result.time)
    out = {}
    for port, spec in block.inputs.items():
        src = next((c for c in connections if (c.dst, c.dst_port) == (path, port)), None)
        out[port] = _records(result, f"{src.src}.{src.src_port}") if src else np.tile(spec.default, (n, 1))
    return out


def _sensor_noise(flat: Any, controller: str, result: Any, diagram: Any) -> float:
    """The variance [N.m^2] of one sample's change of the measured torque ``controller`` reads, from its
    torque sensor's noise through the sensor's low-pass (0 for another source): each sample's noise
    moves dtheta_r by lam_m / K times it, which stores 1/2 B of its square in the motor's speed error."""
    src = next((c for c in flat.connections if (c.dst, c.dst_port) == (controller, "tau")), None)
    if src is None or not isinstance(flat.blocks.get(src.src), TorqueSensor):
        return 0.0
    values = result.block_values(diagram, src.src)
    sensor = flat.blocks[src.src]
    alpha = 1 - np.exp(-2 * np.pi * float(values["cutoff"]) * sensor.sample_period)
    return 2 * alpha**2 * float(values["noise"]) ** 2 / (2 - alpha)  # of y[k+1] = y[k] + alpha (noise - y[k])


Records = dict[str, np.ndarray]


def _controller_law(result: Any, flat: Any, jc: AdaptiveJointController, path: str,
                    values: dict[str, Any]) -> tuple[Records, Records, Records]:
    """The joint controller's inputs and states as recorded, and its law (tau_m, F_hat, s as it measures
    it) evaluated again on them."""
    u = _inputs(result, flat.connections, jc, path)
    x = {name: _records(result, f"{path}.{name}") for name in jc.states}

    def law(s: dict[str, Any], p: dict[str, Any]) -> dict[str, Any]:
        out = jc._law({k: s[k] for k in x}, {k: s[f"u_{k}"] for k in u}, p)
        return {k: out[k] for k in ("tau_m", "F_hat", "s")}

    return u, x, _evaluate("vdc_joint_law", law, {**x, **{f"u_{k}": v for k, v in u.items()}}, values)


def joint_storage(result: Any, diagram: Any, joint: int) -> JointStorage:
    """Joint ``joint`` (0-based) of paper B's arm (controller ``jc{joint+1}``, drive elements rotor,
    friction and spring in ``joint{joint+1}``). The drive's friction torque is its record: at a record
    the network decided its stick mode from exactly that state, as the step starting there did."""
    flat = diagram.flatten()
    paths = {"jc": f"jc{joint + 1}", "rotor": f"joint{joint + 1}/rotor", "hd": f"joint{joint + 1}/hd",
             "friction": f"joint{joint + 1}/friction", "spring": f"joint{joint + 1}/spring"}
    blocks = {k: flat.blocks.get(p) for k, p in paths.items()}
    if not (isinstance(blocks["jc"], AdaptiveJointController) and blocks["jc"].external_tau_r
            and isinstance(blocks["rotor"], rotational.Inertia) and isinstance(blocks["hd"], rotational.IdealGear)
            and isinstance(blocks["friction"], DriveFriction) and isinstance(blocks["spring"], JointSpring)
            and blocks["spring"].curve == "linear"):
        raise NotAPaperJoint(f"joint {joint + 1}: no Cartesian-driven AdaptiveJointController around a rotor, a "
                             "gear with its friction and a linear spring")
    jc = blocks["jc"]
    pc, ps = result.block_values(diagram, paths["jc"]), result.block_values(diagram, paths["spring"])
    ratio = float(np.ravel(result.block_values(diagram, paths["hd"])["ratio"])[0])
    u, xc, law = _controller_law(result, flat, jc, paths["jc"], pc)
    tau_s = _records(result, f"{paths['spring']}.tau")
    F = np.ravel(_records(result, f"{paths['friction']}.tau"))
    theta, dtheta = (np.ravel(_records(result, f"{paths['friction']}.{v}")) for v in ("phi", "w"))
    q, dq = result["arm.q"][:, joint], result["arm.dq"][:, joint]
    tau_r, tau_s = np.ravel(u["tau_r"]), np.ravel(tau_s)
    s = law["s"] + np.ravel(u["dtheta"]) - dtheta  # dtheta_r - dtheta, the drive's own speed
    K_s, D = (float(np.ravel(v)[0]) for v in (ps["K"], ps["D"]))
    B = float(np.ravel(result.block_values(diagram, paths["rotor"])["J"])[0]) * ratio**2  # link-side units
    K_c, k, lam_m, lam_i = (float(pc[name]) for name in ("K", "k", "lam_m", "lam_i"))
    spring_error = tau_r - K_s * (theta - q)  # tau_r - K d, d the deflection
    e_int = np.ravel(xc["e_int"])
    V = 0.5 * B * s**2 + 0.5 * spring_error**2 / K_s + 0.5 * lam_i * K_c * e_int**2
    dissipation = k * s**2 + lam_m * (tau_r - tau_s) ** 2 / K_c + D * (dtheta - dq) ** 2
    change = lambda a: np.diff(a, prepend=a[:1])  # noqa: E731  since the previous record
    mean = lambda a: 0.5 * (a + np.concatenate([a[:1], a[:-1]]))  # noqa: E731  over the record interval
    # a change of tau_r moves theta_d (Eq. 18) and with it dtheta_r by lam_m dtau_r / K: exact for a step
    steps = (mean(spring_error) / K_s + B * lam_m * mean(s) / K_c) * change(tau_r)
    period, interval = jc.sample_period, float(np.median(np.diff(result.time)))
    dth_r = s + dtheta
    hold = (0.5 * B * change(dth_r) ** 2 * (period / interval) + 0.5 * period * np.abs(s * change(law["tau_m"]))
            + _sensor_noise(flat, paths["jc"], result, diagram) * float(pc["theta_from_tau"] * lam_m / K_c) ** 2
            * 0.5 * B * interval / period)
    # the drive's departure from the controller's model of it (B ddtheta = tau_m - F_hat - tau): what it
    # delivers net of friction, tau_act - F, is B ddtheta + tau, integrated from the drive's speed
    # (exact over the interval) rather than from the actuator's and the friction's fast ripple
    modelled = mean(s * (law["tau_m"] - law["F_hat"] - tau_s)) * change(result.time)
    drive_error = modelled - B * mean(s) * change(dtheta)
    edge = B * np.abs(s * change(dth_r)) * min(1.0, period / interval)  # one sample's jump of dtheta_r
    return JointStorage(V, dissipation, s * (F - law["F_hat"]), drive_error, steps, hold, edge)
