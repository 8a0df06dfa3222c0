"""Assemblies of the physics library: the flexible joint as a reusable subsystem, and the full
4-DOF arm (4 joints + rigid-body links), both built from a parameter set.

Joint (paper B Eq. 12-13): torque command tau_m [N.m, link side] -> 1/N -> FOC current loop ->
BLDC motor -> rotor inertia -> ideal gear N (harmonic drive, with its friction) -> spring (K, D) ->
flange ``link``, the mechanics as acausal elements (components.rotational).
Exports: input ``tau_m``; flange ``link``; outputs ``tau`` (true spring torque), ``tau_meas``
(torque sensor), ``theta_meas`` (motor encoder, link side), ``theta``, ``dtheta``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components import params as param_sets
from jointsim.components import rotational, translational
from jointsim.components.basic import Gain, Sum
from jointsim.components.block import Block, ModelError
from jointsim.components.control import FOCCurrentController
from jointsim.components.physics import (
    BLDCMotor,
    Encoder,
    Manipulator,
    TorqueLagMotor,
    TorqueSensor,
)
from jointsim.components.physics.friction import FrictionModel
from jointsim.components.physics.friction import from_params as friction_from_params
from jointsim.components.physics.harmonic_drive import DriveFriction, JointSpring
from jointsim.components.physics.motor import motor_params
from jointsim.components.ports import Torque, Wrench

from .diagram import Diagram

MOTORS = ("bldc", "lag")


def at_joint(section: dict[str, Any], key: str, joint: int, default: float | None = None) -> float:
    """``section[key]`` for joint ``joint`` (0-based): a scalar serves every joint, a list one each."""
    if key not in section:
        if default is None:
            raise KeyError(key)
        return default
    v = section[key]
    return float(np.atleast_1d(v)[joint]) if np.ndim(v) else float(v)


def flexible_joint(name: str, data: dict[str, dict[str, Any]], joint: int, motor: str = "bldc",
                   friction: FrictionModel | None = None, theta0: float = 0.0,
                   sensor_period: float | None = None, energy: bool = False) -> Diagram:
    """Joint ``joint`` (0-based) of parameter set ``data`` as a subsystem; ``sensor_period``
    overrides the torque sensor's sampling (default: the current loop's); ``energy`` audits the
    drive's elements (analysis.energy). The mechanics are acausal elements (paper B Eq. 12-13): the
    motor's torque on the rotor inertia B / N^2, the gear N, the drive's friction on its link side
    (exact stuck phase, load: the spring's torque) and the compliance to flange ``link``."""
    if motor not in MOTORS:
        raise ModelError(f"joint {name}: motor model '{motor}' is not one of {', '.join(MOTORS)}")
    jp, fp = data["joint"], data.get("friction", {"model": "none"})
    ratio = at_joint(jp, "gear_ratio", joint)
    stiffness = at_joint(jp, "stiffness_Nm_per_rad", joint)
    d = Diagram(name)
    d.add(rotational.Torque("drive", energy=energy))  # the motor's shaft torque on its rotor
    d.add(rotational.Inertia("rotor", J=at_joint(jp, "motor_side_inertia_kgm2", joint) / ratio**2,
                             phi_start=ratio * theta0, energy=energy))  # B is the rotor's inertia times N^2
    d.add(rotational.IdealGear("hd", ratio=ratio))
    d.add(DriveFriction("friction", friction=friction or friction_from_params(fp, joint, ratio), load="spring",
                        energy=energy))
    d.add(JointSpring("spring", K=stiffness, D=at_joint(jp, "spring_damping_Nms_per_rad", joint, 0.0),
                      energy=energy))
    d.connect("drive.flange", "rotor.flange_a")
    d.connect("rotor.flange_b", "hd.flange_a")
    d.connect("hd.flange_b", "friction.flange_a")
    d.connect("friction.flange_b", "spring.flange_b")
    add_motor_and_sensors(d, data, joint, motor, "rotor.phi", "rotor.w", sensor_period)
    d.connect("motor.tau", "drive.tau")
    d.export("tau_m", "gear.u")
    d.export("link", "spring.flange_a")
    d.export("tau", "spring.tau")
    d.export("tau_meas", "tsens.tau_meas")
    d.export("theta_meas", "enc_m.phi_meas")
    d.export("theta", "friction.phi")
    d.export("dtheta", "friction.w")
    return d


def add_motor_and_sensors(d: Diagram, data: dict[str, dict[str, Any]], joint: int, motor: str, angle: str,
                          speed: str, sensor_period: float | None = None) -> None:
    """Into joint diagram ``d``: the command's gear scaling ``gear`` (link-side torque -> shaft), the
    motor (``bldc``: BLDC + FOC at the current loop's period, reading the rotor's ``angle`` and
    ``speed`` signals; ``lag``: a torque lag), the torque sensor ``tsens`` (reading ``spring.tau``) and
    the motor encoder ``enc_m``; the shaft torque is ``motor.tau``."""
    jp, cl, sp = data["joint"], data.get("current_loop", {}), data.get("sensors", {})
    ratio = at_joint(jp, "gear_ratio", joint)
    d.add(Gain("gear", k=1.0 / ratio, quantity=Torque))
    d.add(TorqueSensor("tsens", noise=at_joint(sp, "torque_noise_Nm", joint, 0.0),
                       cutoff=at_joint(sp, "torque_filter_Hz", joint, 2000.0),
                       seed=float(int(at_joint(sp, "seed", joint, 1.0)) * 97 + joint + 1),
                       sample_period=sensor_period or at_joint(cl, "sample_period_s", joint, 50e-6)))
    d.add(Encoder("enc_m", counts=at_joint(sp, "motor_encoder_counts", joint, 4096.0), ratio=ratio))
    bandwidth = at_joint(cl, "bandwidth_Hz", joint, 1000.0)
    if motor == "bldc":
        mp = motor_params(data["motor"], joint)
        d.add(BLDCMotor("motor", **mp))
        d.add(FOCCurrentController("foc", R=mp["R"], L=mp["Lq"], kt=mp["kt"], pole_pairs=mp["pole_pairs"],
                                   bandwidth=bandwidth, v_dc=at_joint(data["motor"], "voltage_V", joint),
                                   i_max=at_joint(data["motor"], "current_limit_A", joint),
                                   sample_period=at_joint(cl, "sample_period_s", joint, 50e-6)))
        d.connect("gear.y", "foc.tau_ref")
        d.connect("foc.v_d", "motor.v_d")
        d.connect("foc.v_q", "motor.v_q")
        d.connect("motor.i_d", "foc.i_d")
        d.connect("motor.i_q", "foc.i_q")
        d.connect(speed, "foc.w_m")
        d.connect(speed, "motor.w_m")
        d.connect(angle, "motor.theta_m")
    else:
        d.add(TorqueLagMotor("motor", bandwidth=bandwidth))
        d.connect("gear.y", "motor.tau_ref")
    d.connect("spring.tau", "tsens.tau")
    d.connect(angle, "enc_m.phi")


def drive_data(drives: str | Path, arm: Manipulator) -> dict[str, dict[str, Any]]:
    """The drive parameters of every joint of ``arm``: the set ``drives`` (per-joint lists must have
    one value per joint; scalars serve all), with what a URDF gives where the set is silent: the
    current limit from <limit effort> (effort / (ratio k_t)), viscous and Coulomb friction from
    <dynamics damping friction>."""
    data = param_sets.load(drives)
    n, where = arm.arm.n, f"drive set {data['meta'].get('file', drives)}"
    for section in ("joint", "motor", "current_loop", "friction", "sensors"):
        for key, value in data.get(section, {}).items():
            if isinstance(value, list) and len(value) != n and key not in ("stribeck_pos", "stribeck_neg"):
                raise ModelError(f"{where}: [{section}] {key} lists {len(value)} values; the arm has {n} joints "
                                 "(one per joint, or one scalar for all)")
    limits = getattr(arm.arm, "limits", None)
    if limits is None:
        return data
    motor = data.setdefault("motor", {})
    ratio = np.broadcast_to(np.asarray(data["joint"]["gear_ratio"], float), n)
    if "current_limit_A" not in motor and np.all(np.isfinite(limits["effort"])):
        kt = np.broadcast_to(np.asarray(motor["torque_constant_Nm_per_A"], float), n)
        motor["current_limit_A"] = (limits["effort"] / (ratio * kt)).tolist()
    if "friction" not in data and np.any(limits["damping"] + limits["friction"] > 0):
        data["friction"] = {"model": "viscous", "viscous_Nms_per_rad": limits["damping"].tolist(),
                            "coulomb_Nm": limits["friction"].tolist()}
    return data


def drives_of(params: str | None, arm: Manipulator | None = None) -> dict[str, dict[str, Any]]:
    """The drive parameters of a flexible arm: the set ``params`` (default sooss_4dof) for paper B's
    arm, drive_data of ``params`` (default generic_drives) for an arm of one's own."""
    if arm is None:
        return param_sets.load(params or "sooss_4dof")
    return drive_data(params or "generic_drives", arm)


def link_joint(d: Diagram, flange: str, arm: str, joint: int, energy: bool = False) -> None:
    """Join network ``flange`` (a drive's link side) to joint ``joint`` (0-based) of the rigid arm
    block ``arm`` through an adaptor ``link{joint+1}`` (the arm gives angle and speed, takes torque)."""
    block = d._leaf_block(arm)
    pos, spd, eff = block.joint_signals[joint]
    prismatic = not pos.endswith(".phi")
    name = f"link{joint + 1}"
    adaptor = translational.PositionToForceAdaptor if prismatic else rotational.AngleToTorqueAdaptor
    d.add(adaptor(name, energy=energy))
    p, v, f = ("s", "v", "f") if prismatic else ("phi", "w", "tau")
    d.connect(f"{arm}.{pos}", f"{name}.{p}")
    d.connect(f"{arm}.{spd}", f"{name}.{v}")
    d.connect(f"{name}.{f}", f"{arm}.{eff}")
    d.connect(flange, f"{name}.flange")


def flexible_arm(params: str | None = None, motor: str = "bldc", name: str = "arm_system",
                 q0: Any = None, preload: bool = True, environment: Sequence[Block] = (),
                 friction: FrictionModel | None = None, energy: bool = False, arm: Manipulator | None = None
                 ) -> Diagram:
    """The full arm: ``arm`` (links) + ``joint1..n`` + link encoders ``enc_q`` + ``environment``
    blocks (each reads the tool's ``pos``/``vel`` and gives a ``wrench``; their sum drives the
    arm's f_ext). With ``preload`` each motor-side angle starts at theta0 = q0 + g(q0)/K, so the
    springs already hold gravity. Joint commands ``jointI.tau_m`` are left for a controller.
    ``friction`` replaces every joint's friction model (e.g. FrictionModel() for none); ``energy``
    audits the links, drives and springs (analysis.energy.energy_balance). ``arm``: an arm of one's
    own (``Manipulator.from_urdf``), its drives from the set ``params`` (drive_data; default for such
    an arm: generic_drives; for paper B's arm: sooss_4dof)."""
    data = drives_of(params, arm)
    if arm is None:
        arm = Manipulator.from_params(params or "sooss_4dof", name="arm", q0=q0, energy=energy)
    else:
        if q0 is not None:
            arm.set_parameter("q0", q0)
        q0 = arm.values["q0"]
    n = arm.arm.n
    q0v = np.zeros(n) if q0 is None else np.asarray(q0, float)
    K = np.atleast_1d(data["joint"]["stiffness_Nm_per_rad"]).astype(float)
    theta0 = q0v + (arm.arm.gravity(q0v) / K if preload else 0.0)
    d = Diagram(name)
    d.add(arm)
    for i in range(n):
        d.add(flexible_joint(f"joint{i + 1}", data, i, motor, friction=friction, theta0=float(theta0[i]),
                             energy=energy))
        link_joint(d, f"joint{i + 1}.link", "arm", i, energy)
    d.add(Encoder("enc_q", size=n, counts=float(data.get("sensors", {}).get("link_encoder_counts", 2**19))))
    d.connect("arm.q", "enc_q.phi")
    for env in environment:
        d.add(env)
        for out, inp in (("tool_pos", "pos"), ("tool_vel", "vel")):
            if inp in env.inputs:  # a force source reads nothing
                d.connect(f"arm.{out}", f"{env.name}.{inp}")
    if len(environment) == 1:
        d.connect(f"{environment[0].name}.wrench", "arm.f_ext")
    elif environment:
        d.add(Sum("env_sum", signs="+" * len(environment), quantity=Wrench))
        for i, env in enumerate(environment):
            d.connect(f"{env.name}.wrench", f"env_sum.u{i + 1}")
        d.connect("env_sum.y", "arm.f_ext")
    return d


def mechanical_energy(result: Any, diagram: Diagram, prefix: str = "") -> np.ndarray:
    """Total mechanical energy [J] of a flexible arm run: links (kinetic + gravity), motor-side
    inertias and (linear) springs, at every record."""
    arm = diagram._leaf_block(f"{prefix}arm")
    q, dq = result[f"{prefix}arm.q"], result[f"{prefix}arm.dq"]
    E = np.array([arm.arm.energy(q[k], dq[k]) for k in range(len(result.time))])
    for i in range(arm.arm.n):
        joint = f"{prefix}joint{i + 1}"
        rotor, sp = diagram._leaf_block(f"{joint}/rotor"), diagram._leaf_block(f"{joint}/spring")
        E = E + 0.5 * float(rotor.values["J"]) * result[f"{joint}/rotor.w"] ** 2 + 0.5 * float(sp.values["K"]) * (
            result[f"{joint}/spring.phi_rel"]) ** 2
    return E
