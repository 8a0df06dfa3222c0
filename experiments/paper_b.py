"""The controlled arm of paper B: flexible joints with the joint controllers of Eq. 12-19 (20 kHz,
adaptive friction compensation), the Cartesian impedance controller (VDC, classical or
curtailed classical, 5 kHz) and the force-feedback path generator with collision detection
(Eq. 24-29) between the reference and the controller."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from jointsim.analysis.energy import audited, energy_balance, markdown_table, virtual_power_flows
from jointsim.analysis.paper_table import PaperRow
from jointsim.analysis.vdc_stability import virtual_power_stability
from jointsim.components.basic import Demux
from jointsim.components.block import Block, ModelError, suggest
from jointsim.components.control.cartesian_b import LAWS, CartesianImpedanceB, TaskKinematics
from jointsim.components.control.flexible_joint import AdaptiveJointController
from jointsim.components.control.path_generator import PathGenerator
from jointsim.components.physics.friction import FrictionModel, PaperBFriction
from jointsim.components.physics.friction import from_params as friction_from_params
from jointsim.components.physics.manipulator import Manipulator
from jointsim.components.ports import Angle, AngularAcceleration, AngularVelocity, Torque
from jointsim.systems.arm import at_joint, drives_of, flexible_arm
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Option

FRICTION_MODES = {"adaptive": 2.0, "fixed": 1.0, "none": 0.0}
# the joint controllers' torque integral (not in Eq. 19; components.control.flexible_joint): without it
# stiction holds each drive off its required torque, and a static contact force off F_cd by several N
TORQUE_INTEGRAL = 5000.0  # 1/s2
JOINT_LAM_M = 60.0  # 1/s, the joint controllers' motor-side lambda
# VDC's velocity feedback k_v (dq_r - dq) in tau_r (components.control.cartesian_b), per joint a share of
# B lam_m: the damping the joint controllers' ddtheta_r carried as lam_m (dq_r - dq) while it was not
# dtheta_r's rate (which broke paper B's V, Eq. 20, by 0.04 W in the collision's push); as k_v it is the
# links' own dissipation -e^T k_v e in V. Chosen on the collision run (`jointsim run collision --all`):
# with none (Eq. 10 as printed, lambda = 0) the free-space motion rings (position overshoot 4 %, its error
# does not settle); more of it holds the arm against the table's push-back (force overshoot / response
# time 18 % / 0.19 s at 0.5 B lam_m, 24 % / 0.13 s at 0.75, 28 % / 0.30 s at 1, 56 % / 1.4 s at 2).
# Tab. 4's rows agree 10, 11, 10 of 11 at 0.5, 0.75, 1: the rows that fail there (the moment error not
# settled, the response time 0.304 s against 0.3) are ones the sensor noise decides
LINK_DAMPING_SHARE = 0.75
# the joint controllers' terms beyond Eq. 19 as printed (and its friction compensation), each as the run
# parameters that switch it off in all four joints: `analyse` tests a non-passive port again without each
JOINT_TERMS = {label: {f"jc{i}.{param}": value for i in range(1, 5)} for label, param, value in (
    ("the friction compensation (Eq. 14-17)", "mode", 0.0),
    ("the regressor at the required speed", "Y_required", 0.0),
    ("the torque integral (lam_i)", "lam_i", 0.0),
    ("the motor angle from the torque sensor", "theta_from_tau", 0.0))}
LAW_OPTION = Option("--law", "law", "VDC-based, classical or curtailed classical impedance (paper B Eq. 6-11)",
                    tuple(LAWS))


def build_arm_b(name: str, q0: Sequence[float], reference: Block, environment: Sequence[Block] = (),
                law: str = "vdc", friction_mode: str = "adaptive", collision_detection: bool = True,
                params: str | None = None, motor: str = "lag", energy: bool = False,
                arm: Manipulator | None = None, friction: FrictionModel | None = None) -> Diagram:
    """``reference`` has outputs y, dy, ddy (the task coordinates and rates: x, y, z, Ry for paper B's
    arm, the tool pose for a URDF arm); ``energy`` audits the arm. ``arm``: an arm of one's own
    (``Manipulator.from_urdf``) with the drives of ``params`` (systems.arm.drives_of); ``friction``
    replaces every joint's friction (and is the joint controllers' nominal model where it has paper
    B's form)."""
    if law not in LAWS:
        raise ModelError(f"unknown impedance law '{law}'{suggest(law, list(LAWS))}")
    if friction_mode not in FRICTION_MODES:
        hint = suggest(friction_mode, list(FRICTION_MODES))
        raise ModelError(f"unknown friction compensation '{friction_mode}'{hint}")
    data = drives_of(params, arm)
    d = flexible_arm(params, motor, name=name, q0=q0, environment=environment, energy=energy, arm=arm,
                     friction=friction)
    arm = d._leaf_block("arm").arm
    d.add(reference)
    d.add(TaskKinematics("task", arm))
    d.connect("enc_q.phi_meas", "task.q")
    d.connect("arm.dq", "task.dq")
    d.add(PathGenerator("pg", size=arm.task_size, enabled=1.0 if collision_detection else 0.0))
    for src, dst in ((f"{reference.name}.y", "x_d"), (f"{reference.name}.dy", "dx_d"),
                     (f"{reference.name}.ddy", "ddx_d"), ("task.x", "x"), ("task.dx", "dx")):
        d.connect(src, f"pg.{dst}")
    motor_inertia = [at_joint(data["joint"], "motor_side_inertia_kgm2", i) for i in range(arm.n)]
    k_v = tuple(LINK_DAMPING_SHARE * b * JOINT_LAM_M for b in motor_inertia) if law == "vdc" else (0.0,) * arm.n
    d.add(CartesianImpedanceB("cart", arm, law=law, q0=tuple(q0), k_v=k_v))
    for src, dst in (("enc_q.phi_meas", "q"), ("arm.dq", "dq"), ("pg.x_pg", "x_d"), ("pg.dx_pg", "dx_d"),
                     ("pg.ddx_pg", "ddx_d")):
        d.connect(src, f"cart.{dst}")
    for sig, q in (("tau_r", Torque), ("dq_r", AngularVelocity), ("ddq_r", AngularAcceleration),
                   ("q_meas", Angle), ("dq_meas", AngularVelocity)):
        d.add(Demux(f"{sig}_j", arm.n, q))
    for sig in ("tau_r", "dq_r", "ddq_r"):
        d.connect(f"cart.{sig}", f"{sig}_j.u")
    d.connect("enc_q.phi_meas", "q_meas_j.u")
    d.connect("arm.dq", "dq_meas_j.u")
    for i in range(arm.n):
        nominal = nominal_friction(data, i, friction)
        vals = [float(p.default) for p in nominal.parameters[:4]]
        jc = AdaptiveJointController(
            f"jc{i + 1}", nominal, external_tau_r=True, mode=FRICTION_MODES[friction_mode], lam_i=TORQUE_INTEGRAL,
            q_d_measured=1.0,
            B=motor_inertia[i], lam_m=JOINT_LAM_M,
            K=at_joint(data["joint"], "stiffness_Nm_per_rad", i), K_nominal=tuple(vals))
        d.add(jc)
        j = f"joint{i + 1}"
        # the joint level realises tau_r around the measured link angle with the required rates
        for src, dst in ((f"q_meas_j.y{i + 1}", "q"), (f"dq_meas_j.y{i + 1}", "dq"), (f"{j}.theta_meas", "theta"),
                         (f"{j}.dtheta", "dtheta"), (f"{j}.tau_meas", "tau"), (f"q_meas_j.y{i + 1}", "q_d"),
                         (f"dq_r_j.y{i + 1}", "dq_d"), (f"ddq_r_j.y{i + 1}", "ddq_d"),
                         (f"tau_r_j.y{i + 1}", "tau_r")):
            d.connect(src, f"jc{i + 1}.{dst}")
        d.connect(f"jc{i + 1}.tau_m", f"{j}.tau_m")
    return d


def nominal_friction(data: dict[str, Any], joint: int, plant: FrictionModel | None = None) -> PaperBFriction:
    """Joint ``joint``'s friction model in the joint controller (paper B Eq. 14-16): the plant's own
    (``plant``, or the drive set's [friction]) where it has paper B's form; otherwise paper B's form
    with the drive set's Coulomb and viscous levels (a0, a2; a1 = H = 0: no Stribeck rise, no ripple
    known), which the adaptation (Eq. 17) then corrects."""
    ratio = at_joint(data["joint"], "gear_ratio", joint)
    model = plant or friction_from_params(data.get("friction", {"model": "none"}), joint, ratio)
    if isinstance(model, PaperBFriction):
        return model
    section = data.get("friction", {})
    return PaperBFriction(a0=at_joint(section, "coulomb_Nm", joint, 0.0), a1=0.0,
                          a2=at_joint(section, "viscous_Nms_per_rad", joint, 0.0), H=0.0, g1=0.0, ratio=ratio)


def paper_b_energy(result: Any, diagram: Diagram) -> dict[str, Any]:
    """The energy balance of an audited run and paper B's virtual power flows at the joint cuts."""

    out: dict[str, Any] = {"virtual_power": virtual_power_flows(result)}
    vdc = diagram._leaf_block("cart").law == "vdc"
    out["virtual_power_stability"] = virtual_power_stability(result, diagram) if vdc else {
        "holds": None, "scope": "not a VDC run: Eq. 20-23 are VDC's argument"}
    if audited(diagram):
        out["energy_balance"] = energy_balance(result, diagram).as_json()
    return out


def energy_sections(rows: list[dict[str, Any]], label: Any) -> str:
    """The energy balance table and paper B's virtual power flows (Eq. 20-23) of the runs."""

    balances = [(label(r), r["energy_balance"]) for r in rows if "energy_balance" in r]
    text = markdown_table(balances) if balances else "## Energy balance per run\n\n(no audited run)\n"
    text += ("\n## Virtual power flows at the joint cuts (paper B Eq. 20-23)\n\n"
             "p_i = (dq_ri - dq_i)(tau_ri - tau_i) between link subsystem i and its joint, integrated over the run "
             "(trapezoid on the records); it enters the two subsystems with opposite signs, so their sum cancels.\n\n"
             "| run | joint 1 [J] | joint 2 [J] | joint 3 [J] | joint 4 [J] | peak power [W] |\n"
             + "|---" * 6 + "|\n")
    for r in rows:
        vp = r.get("virtual_power")
        if vp:
            text += (f"| {label(r)} | " + " | ".join(f"{e:.4g}" for e in vp["joint_virtual_energy_j"])
                     + f" | {max(vp['peak_virtual_power_w']):.3g} |\n")
    checked = [(label(r), r["virtual_power_stability"]) for r in rows
               if r.get("virtual_power_stability", {}).get("holds") is not None]
    if checked:
        text += ("\n## Paper B's V along the runs (Eq. 20-23)\n\n"
                 "V = 1/2 e^T M(q) e + 1/2 dx~^T K dx~ (the links: e = dq_r - dq, dx~ = x - x_pg) + sum over the "
                 "joints of 1/2 B s^2 + 1/2 (tau_r - K d)^2 / K + 1/2 lam_i K e_int^2 (s = dtheta_r - dtheta, d the "
                 "spring's deflection, e_int the torque integral); its rate against -dx~^T D dx~ + P_env over 10 ms "
                 "windows, with the two inputs the paper's argument assumes away (the drives' departure from the "
                 "controllers' model of them: friction not F_hat, actuator torque not tau_m; and the energy the "
                 "required torque's changes store, as the joint controllers take dtheta_d = dq_d), within a tolerance "
                 "from the record step, the 5 kHz and 20 kHz holds, the encoders and the torque sensors' noise "
                 "(analysis.vdc_stability). The joints' dissipation k s^2 + lam_m (tau_r - tau)^2 / K + D dd^2 is "
                 "the margin that absorbs what else our controllers do beyond the paper. 'links alone': V_L against "
                 "the joints' virtual power as its input. W_A, W_B: the virtual power flows into each link at its "
                 "joint frame and out at its end frame, integrated.\n\n"
                 "| run | holds | worst excess [W] | tolerance there [W] | at [s] | links alone | drives' departure "
                 "[J] | torque steps [J] | joints' dissipation [J] | W_A [J] | W_B [J] | impedance dissipation [J] | "
                 "environment [J] |\n" + "|---" * 13 + "|\n")
        for name, v in checked:
            flows = [" / ".join(f"{w:.3g}" for w in v[k]) for k in ("W_A_j", "W_B_j")]
            joints = v.get("joints") or {}
            summed = [f"{sum(joints[k]):.4g}" if k in joints else "not checked"
                      for k in ("drive_error_j", "torque_steps_j", "dissipation_j")]
            text += (f"| {name} | {'yes' if v['holds'] else '**no**'} | {v['worst_excess_w']:.3g} | "
                     f"{v['tolerance_w']:.3g} | {v['at_s']:.4g} | {'holds' if v['links']['holds'] else '**breaks**'} | "
                     f"{' | '.join(summed)} | {flows[0]} | {flows[1]} | "
                     f"{v['impedance_dissipation_j']:.4g} | {v['environment_j']:.4g} |\n")
    return text


def stability_row(m: dict[str, Any]) -> PaperRow:
    """Paper B's stability claim (Eq. 23) against V (the links and the joints) along this run."""
    v = m.get("virtual_power_stability", {})
    figure = "V (Eq. 20-23): dV/dt <= -dx~^T D dx~ + environment power [worst excess, W]"
    if v.get("holds") is None:
        return PaperRow(figure, "holds", "not measured", "within the tolerance", None, v.get("scope", ""))
    ours = f"{v['worst_excess_w']:.3g} (tolerance {v['tolerance_w']:.3g} at {v['at_s']:.4g} s)"
    joints = v.get("joints")
    if joints is None:
        why = f"only the links' part: {v.get('scope', '')}"
    elif v["holds"]:
        why = (f"with two inputs the paper assumes away: the drives' departure from the controllers' model "
               f"({sum(joints['drive_error_j']):.3g} J; the friction compensation's error "
               f"{sum(joints['friction_error_j']):.3g} J of it) and the required torque's changes "
               f"({sum(joints['torque_steps_j']):.3g} J); the joints dissipate {sum(joints['dissipation_j']):.3g} J, "
               "which absorbs the rest of what our controllers do beyond the paper")
    else:
        why = (f"V rises faster than its bound at {v['at_s']:.4g} s: energy the joints' dissipation does not absorb "
               "(a term of ours beyond the paper, or an input not accounted)")
    return PaperRow(figure, "holds (asymptotically stable)", ours, "within the tolerance", bool(v["holds"]), why)
