"""Any serial arm from its URDF (issue 35), checked against pinocchio, an independent rigid-body
library, on real robots' URDFs (example-robot-data: UR5, UR10, xArm7, Unitree Z1, SO-100) and on
an arm of our own with a prismatic joint, tilted axes and merged fixed links."""

from __future__ import annotations

import json
import site
from pathlib import Path

import numpy as np
import pinocchio as pin  # the independent reference (a test dependency, pyproject [test])
import pytest
from jointsim.components.block import ModelError
from jointsim.components.physics.manipulator import Manipulator
from jointsim.components.physics.urdf import URDFArm, parse

OWN = Path(__file__).resolve().parents[1] / "data" / "urdf" / "slider_arm.urdf"


def robots() -> Path:
    for root in site.getsitepackages():
        p = Path(root) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if p.exists():
            return p
    raise AssertionError("example-robot-data is a test dependency (pyproject [test]) and is not installed")


ROBOTS = [("ur_description/urdf/ur5_robot.urdf", "tool0"), ("ur_description/urdf/ur10_robot.urdf", "tool0"),
          ("xarm_description/urdf/xarm7.urdf", None), ("z1_description/urdf/z1.urdf", None),
          ("so_arm_description/urdf/so100.urdf", None)]


def pinocchio_q(model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration: a continuous joint is (cos, sin)."""
    out = []
    for i, jq in enumerate(q):
        joint = model.joints[i + 1]
        out += [np.cos(jq), np.sin(jq)] if joint.nq == 2 else [jq]
    return np.array(out)


def worst_errors(path: Path, tool: str | None, samples: int = 6) -> dict[str, float]:
    chain = parse(path, tool)
    arm = URDFArm(chain)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    assert [j.name for j in chain.joints] == [model.names[i] for i in range(1, model.njoints)]
    frame = model.getFrameId(chain.tool_frame)
    rng = np.random.default_rng(7)
    worst: dict[str, float] = {}
    for _ in range(samples):
        q, dq, ddq = (rng.uniform(-2.0, 2.0, arm.n) for _ in range(3))
        qp = pinocchio_q(model, q)
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        pin.framesForwardKinematics(model, data, qp)
        pairs = {"M": (arm.mass_matrix(q), M), "g": (arm.gravity(q), pin.computeGeneralizedGravity(model, data, qp)),
                 "tau": (arm.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, qp, dq, ddq)),
                 "T": (arm.forward_kinematics(q), data.oMf[frame].homogeneous),
                 "J": (arm.jacobian(q), pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED))}
        for key, (ours, theirs) in pairs.items():
            worst[key] = max(worst.get(key, 0.0), float(np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs))))
    return worst


@pytest.mark.parametrize("rel, tool", ROBOTS, ids=[r.split("/")[-1] for r, _ in ROBOTS])
def test_real_robots_agree_with_pinocchio(rel: str, tool: str | None):
    worst = worst_errors(robots() / rel, tool)
    assert max(worst.values()) < 1e-9, worst


def test_own_arm_with_a_prismatic_joint_agrees_with_pinocchio():
    chain = parse(OWN)
    assert [j.kind for j in chain.joints] == ["revolute", "prismatic", "continuous"]
    assert chain.tool_frame == "tool"  # the chain's last link: through the fixed flange
    assert chain.joints[0].body.mass == pytest.approx(3.4)  # the column with its fixed plate
    worst = worst_errors(OWN, None)
    assert max(worst.values()) < 1e-9, worst


def test_limits_and_drive_friction_are_read_and_bound_the_start():
    limits = URDFArm(parse(OWN)).limits
    assert limits["lower"].tolist() == [-2.5, -0.2, -np.inf] and limits["effort"][1] == 300.0
    assert limits["damping"].tolist() == [0.7, 0.0, 0.0] and limits["friction"][0] == 1.5
    with pytest.raises(ModelError, match=r"q0 .*beyond the URDF's joint limits: lift = 0.5 outside \[-0.2, 0.4\]"):
        Manipulator.from_urdf(OWN, q0=[0.0, 0.5, 0.0])


def test_a_branching_chain_names_the_joint():
    panda = robots() / "panda_description/urdf/panda.urdf"
    with pytest.raises(ModelError, match=r"branches at link panda_hand \(joints panda_finger_joint1, panda_fin"):
        parse(panda)
    with pytest.raises(ModelError, match=r"joint panda_finger_joint1 (branches off|moves below)"):
        parse(panda, tool_frame="panda_link8")
    with pytest.raises(ModelError, match=r"joint panda_finger_joint2 branches off the chain to panda_leftfinger"):
        parse(panda, tool_frame="panda_leftfinger")


def test_bad_urdf_files_name_what_is_wrong(tmp_path):
    with pytest.raises(ModelError, match=r"cannot read it"):
        parse(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text(OWN.read_text().replace('type="continuous"', 'type="floating"'))
    with pytest.raises(ModelError, match=r"joint wrist is 'floating'"):
        parse(bad)
    with pytest.raises(ModelError, match=r"no link 'nowhere' for tool_frame"):
        parse(OWN, tool_frame="nowhere")
    for bad_inertia in ('ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="-0.02"',
                        'ixx="0.5" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"'):  # < 0; > the sum
        wrong = tmp_path / "inertia.urdf"
        wrong.write_text(OWN.read_text().replace('ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" '
                                                 'izz="0.02"', bad_inertia))
        with pytest.raises(ModelError, match=r"link column: inertia is not a physical one"):
            parse(wrong)
    massless = tmp_path / "massless.urdf"
    massless.write_text(OWN.read_text().replace('<mass value="1.5"/>', '<mass value="0.0"/>'))
    with pytest.raises(ModelError, match=r"the body moved by joint \w+ has no mass"):
        parse(massless)
    zero = tmp_path / "zero.urdf"
    zero.write_text(OWN.read_text().replace('<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'))
    with pytest.raises(ModelError, match=r"joint \w+ has a zero axis"):
        parse(zero)


def test_an_axis_element_without_xyz_is_urdfs_default_x_axis(tmp_path):
    bare = tmp_path / "bare.urdf"
    bare.write_text(OWN.read_text().replace('<axis xyz="1 0 0"/>', '<axis/>'))
    assert [j.axis.tolist() for j in parse(bare).joints] == [j.axis.tolist() for j in parse(OWN).joints]


def test_the_arm_block_of_a_urdf_conserves_energy_in_free_fall():
    arm = Manipulator.from_urdf(robots() / "ur_description/urdf/ur5_robot.urdf", tool_frame="tool0",
                                q0=[0.1, -1.0, 0.8, -0.5, 0.4, 0.2])
    from jointsim.systems.diagram import Diagram
    d = Diagram("ur5_falls")
    d.add(arm)
    r = d.simulate(t_end=0.5, step=2e-4)
    q, dq = np.asarray(r["arm.q"]), np.asarray(r["arm.dq"])
    energy = np.array([arm.energy(q[k], dq[k]) for k in range(0, len(q), 50)])
    assert np.ptp(q[:, 1]) > 0.1  # it fell
    assert np.ptp(energy) < 1e-6 * np.max(np.abs(energy))
    assert r.unit("arm.tool_pos") == "m" and np.asarray(r["arm.tool_pos"]).shape[1] == 3


def test_jointsim_run_a_urdf_holds_against_gravity_and_steps_each_joint(tmp_path):
    """``jointsim run arm.urdf``: the first-look experiment on an arm it was not tuned for (ours,
    with a prismatic joint): each joint reaches its step, the others are held."""
    import json

    from jointsim.cli import main
    out = tmp_path / "out"
    assert main(["run", str(OWN), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["joints"] == 3
    for i in (1, 2, 3):
        assert m[f"joint{i}_error_at_step_end"] < 5e-3  # rad, or m for the prismatic lift (a 0.02 m step)
        assert m[f"joint{i}_worst_error_while_others_step"] < 0.05
    assert (out / "signals.png").stat().st_size > 1000


def test_a_urdf_arm_loop_is_analysed():
    from jointsim.analysis.margins import loop_margins
    from jointsim.experiments.urdf_arm import build_for
    d = build_for(f"{robots() / 'ur_description/urdf/ur5_robot.urdf'}:tool0")
    m = loop_margins(d, at="arm.j2.tau")  # the shoulder, holding the arm's weight
    assert m.stable and m.phase_margin_deg > 30.0
    assert 1.0 < m.crossover_hz < 20.0  # the gains place each joint at 3 Hz with damping 0.8


def test_the_papers_drive_trains_on_a_urdf_arm_hold_it_against_gravity():
    """Issue 35 item 2: per joint the papers' drive train (motor, harmonic drive, compliance, torque
    sensor) for any n, parameters from a drive set with the URDF's limits filling its gaps; a
    joint-space PD with gravity compensation holds the UR5 through its springs."""
    from jointsim.components.basic import Demux
    from jointsim.components.control import GravityCompensatedPD
    from jointsim.components.ports import Angle, Torque
    from jointsim.components.sources import Constant
    from jointsim.systems.arm import drive_data, flexible_arm

    arm = Manipulator.from_urdf(robots() / "ur_description/urdf/ur5_robot.urdf", tool_frame="tool0")
    data = drive_data("generic_drives", arm)
    assert data["motor"]["current_limit_A"] == pytest.approx([15.0] * 3 + [2.8] * 3)  # effort / (ratio k_t)
    with pytest.raises(ModelError, match=r"\[joint\] motor_side_inertia_kgm2 lists 4 values; the arm has 6 joints"):
        drive_data("sooss_4dof", arm)
    q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    d = flexible_arm(arm=arm, q0=q0, motor="lag")
    d.add(GravityCompensatedPD.tuned("pd", arm.arm, q0, bandwidth_hz=2.0))
    d.add(Constant("ref", list(q0), quantity=Angle(6)))
    d.add(Demux("cmd", 6, quantity=Torque))
    for a, b in (("arm.q", "pd.q"), ("arm.dq", "pd.dq"), ("ref.y", "pd.q_ref"), ("pd.tau", "cmd.u")):
        d.connect(a, b)
    for i in range(6):
        d.connect(f"cmd.y{i + 1}", f"joint{i + 1}.tau_m")
    r = d.simulate(t_end=0.5, step=50e-6)
    assert np.max(np.abs(np.asarray(r["arm.q"]) - q0)) < 1e-3  # the springs were preloaded with g(q0)
    shoulder = np.ravel(r["joint2.tau"])
    assert abs(shoulder[-1] - arm.arm.gravity(q0)[1]) < 0.01 * abs(arm.arm.gravity(q0)[1])


@pytest.mark.parametrize("scheme", ["FBJSIC", "StiffnessControl"])
def test_paper_a_cartesian_impedance_on_a_6_dof_urdf_arm(scheme: str):
    """Issue 35 item 2: the Cartesian schemes on any arm, with a 6-D task (tool position and roll,
    pitch, yaw): FB-JS-IC (paper A Fig. 2) and stiffness control (Eq. 3-5) with gravity compensation
    move the UR5's tool 10 mm in x and hold the other five coordinates, with defaults sized to its
    task and joints. (The force-based schemes read joint torque sensors, which rigid joints lack.)"""
    from jointsim.components.basic import Demux
    from jointsim.components.control import impedance
    from jointsim.components.control.impedance import GravityCompensation, TaskPosition, TaskVelocity
    from jointsim.components.ports import Torque
    from jointsim.components.sources import VectorRamp
    from jointsim.systems.diagram import Diagram

    q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]
    arm = Manipulator.from_urdf(robots() / "ur_description/urdf/ur5_robot.urdf", tool_frame="tool0", q0=q0)
    x0 = arm.arm.task(np.array(q0))
    x1 = x0 + np.array([0.01, 0, 0, 0, 0, 0])
    ctrl = getattr(impedance, scheme)("ctrl", arm.arm, sample_period=1e-3,
                                      **({"q0": q0} if scheme == "StiffnessControl" else {}))
    assert ctrl.inputs["x_ref"].size == 6 and np.asarray(ctrl.values["K"]).shape == (6, 6)
    d = Diagram("ur5_impedance")
    for b in (arm, ctrl, GravityCompensation("grav", arm.arm), Demux("tau", 6, quantity=Torque),
              VectorRamp("ref", list(x0), list(x1), t_start=0.2, duration=0.3, quantity=TaskPosition(6),
                         rate_quantity=TaskVelocity(6))):
        d.add(b)
    for a, b in (("arm.q", "ctrl.q"), ("arm.dq", "ctrl.dq"), ("arm.q", "grav.q"), ("grav.tau_g", "ctrl.tau_g"),
                 ("ref.y", "ctrl.x_ref"), ("ref.dy", "ctrl.dx_ref"), ("ctrl.tau", "tau.u")):
        d.connect(a, b)
    for i in range(6):
        d.connect(f"tau.y{i + 1}", f"arm.j{i + 1}.tau")
    r = d.simulate(t_end=2.0, step=2e-4)
    x_end = arm.arm.task(np.asarray(r["arm.q"])[-1])
    assert abs(x_end[0] - x1[0]) < 1e-3  # the 10 mm move, to within 1 mm (stiffness 5000 N/m)
    assert np.max(np.abs(x_end[1:3] - x1[1:3])) < 2e-3 and np.max(np.abs(x_end[3:] - x1[3:])) < 0.02


UR5 = ("ur_description/urdf/ur5_robot.urdf", "tool0")
UR5_Q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]


def flexible_ur5(**kw):
    arm = Manipulator.from_urdf(robots() / UR5[0], tool_frame=UR5[1], name="arm", q0=UR5_Q0)
    return arm, arm.arm.task(np.array(UR5_Q0))


def test_the_vdc_chain_of_a_urdf_arm_is_its_inverse_dynamics_and_maps_task_forces_to_wrenches():
    """VDC (paper B Eq. 8-11) on a URDF chain (joint frames with tilted axes, a prismatic joint):
    with the required motion equal to the motion it is the inverse dynamics; a task force becomes a
    tool wrench (task_moment_expr) that does the same work: J^T [f; m] = J_task^T F."""
    import casadi as ca
    from jointsim.components.control.vdc import VDCChain

    for path, tool in ((OWN, None), (robots() / UR5[0], UR5[1])):
        arm = URDFArm(parse(path, tool))
        chain = VDCChain.of(arm)
        n = arm.n
        q, dq, ddq, F = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("ddq", n), ca.SX.sym("F", 6)
        g = ca.DM(arm.gravity_vector)
        T = ca.substitute(arm.T_expr, arm.q, q)
        R = T[:3, :3]
        w = arm.task_wrench_expr(q, F)
        tip = ca.vertcat(ca.mtimes(R.T, w[:3]), ca.mtimes(R.T, w[3:]))
        vdc = ca.Function("vdc", [q, dq, ddq, F], [chain.required_torque(q, dq, dq, ddq, tip, g)])
        rng = np.random.default_rng(3)
        for _ in range(5):
            qv, dqv, ddqv = (rng.uniform(-1.0, 1.0, n) for _ in range(3))
            Fv = rng.uniform(-20, 20, 6)
            expected = arm.inverse_dynamics(qv, dqv, ddqv) + arm.task_jacobian(qv).T @ Fv
            assert np.max(np.abs(np.array(vdc(qv, dqv, ddqv, Fv)).ravel() - expected)) < 1e-9 * max(
                1.0, np.max(np.abs(expected)))


def paper_b_on_ur5(points, environment=(), t_end=1.5):
    from jointsim.components.control.cartesian_b import TaskAcceleration
    from jointsim.components.control.impedance import TaskPosition, TaskVelocity
    from jointsim.components.physics.friction import PaperBFriction
    from jointsim.components.sources_task import Waypoints
    from jointsim.experiments.paper_b import build_arm_b

    arm, _ = flexible_ur5()
    ref = Waypoints("ref", [0.0, 0.2, 0.7], points, TaskPosition(6), TaskVelocity(6), TaskAcceleration(6))
    friction = PaperBFriction(a0=2.0, a1=1.0, a2=4.0, H=0.0, v_s=0.0065, g1=0.0, ratio=100.0)  # our choice
    d = build_arm_b("ur5_paper_b", UR5_Q0, ref, environment, params="generic_drives", arm=arm, friction=friction)
    return arm, d.simulate(t_end=t_end, step=50e-6)


def test_paper_b_control_moves_a_6_dof_urdf_arm_on_its_flexible_drives():
    """Issue 35 item 2: paper B's whole controller (VDC Eq. 7-11 in the 6-D pose task, the adaptive
    flexible-joint controllers of Eq. 12-19 on generic drives with friction, the path generator)
    moves the UR5's tool 10 mm in x and holds the other five coordinates."""
    arm, x0 = flexible_ur5()
    x1 = x0 + np.array([0.01, 0, 0, 0, 0, 0])
    _, r = paper_b_on_ur5([x0, x0, x1])
    err = arm.arm.task(np.asarray(r["arm.q"])[-1]) - x1
    assert np.max(np.abs(err[:3])) < 2e-5 and np.max(np.abs(err[3:])) < 1e-4  # measured 5.4 um, 22 urad
    assert not np.any(np.asarray(r["pg.collision"]))


def test_paper_b_collision_detection_holds_a_6_dof_urdf_arm_on_a_table():
    """Paper B Eq. 24-29 on the UR5: the reference runs 20 mm down, through a table 5 mm below the
    tool; the path generator detects the contact on z (only) and holds the force at F_cd = 10 N,
    where the plain impedance would press with K dz = 1300 N/m x 15 mm = 19.5 N."""
    from jointsim.components.physics import ContactPlane

    _, x0 = flexible_ur5()
    table = ContactPlane("table", point=tuple(x0[:3] - [0.0, 0.0, 0.005]), k=2e5, c=200.0)
    _, r = paper_b_on_ur5([x0, x0, x0 - np.array([0, 0, 0.02, 0, 0, 0])], [table], t_end=3.0)
    flags = np.asarray(r["pg.collision"])[-1]
    assert flags[2] == 1 and not np.any(np.delete(flags, 2))
    late = r.time >= 2.5
    force = np.asarray(r["table.wrench"])[late, 2]
    assert abs(np.mean(force) - 10.0) < 1.0, np.mean(force)  # measured 9.5 N (slow ringing, see issue 35 note)
    tool_z = np.asarray(r["arm.tool_pos"])[late, 2]
    assert np.all(np.abs(tool_z - (x0[2] - 0.005)) < 2e-4)  # on the table, 10 N / 2e5 N/m = 0.05 mm into it


# Gains for the UR5 on generic drives, each chosen as the paper arm's were (a round value whose
# closed loop the linearisation declares stable), starting from the paper arm's defaults; the
# translational damping 300 N.s/m destabilises the drives' 35 Hz mode (test below)
UR5_GAINS = {
    "FBCSIC": {"ki_f": 0.1},
    "FBJSIC": {},
    "PBCSIC": {"Kd": np.diag([30.0] * 3 + [2.0] * 3).tolist()},
    "PBJSIC": {"M": np.diag([5.0] * 3 + [2.0] * 3).tolist(), "Kq": [2e3] * 3 + [3e2] * 3, "Dq": [40.0] * 3 + [5.0] * 3},
    "StiffnessControl": {},
}


def paper_a_on_ur5(scheme: str, gains: dict):
    from jointsim.components.control import impedance
    from jointsim.components.control.impedance import TaskPosition, TaskVelocity
    from jointsim.components.sources import VectorRamp
    from jointsim.experiments.impact import control_with_scheme
    from jointsim.systems.arm import drives_of, flexible_arm

    arm, x0 = flexible_ur5()
    d = flexible_arm(params="generic_drives", motor="lag", q0=UR5_Q0, arm=arm)
    cls = getattr(impedance, scheme)
    names = {p.name for p in cls.parameters}
    kw = {"q0": UR5_Q0} if "q0" in names else {}
    if "K_joint" in names:
        kw["K_joint"] = [drives_of("generic_drives", arm)["joint"]["stiffness_Nm_per_rad"]] * 6
    d.add(VectorRamp("ref", list(x0), list(x0 + [0.01, 0, 0, 0, 0, 0]), t_start=0.2, duration=0.3,
                     quantity=TaskPosition(6), rate_quantity=TaskVelocity(6)))
    control_with_scheme(d, arm.arm, cls("ctrl", arm.arm, **kw, **gains), torque_loops=scheme == "FBJSIC")
    return arm, x0, d


def slowest_pole(d) -> float:
    from jointsim.analysis.linearize import linearize
    return float(np.max(np.linalg.eigvals(linearize(d, kind="continuous", step=50e-6).A).real))


@pytest.mark.parametrize("scheme", list(UR5_GAINS))
def test_paper_a_schemes_on_a_6_dof_urdf_arm_with_flexible_drives(scheme: str):
    """Issue 35 item 2: paper A's five schemes (Fig. 1-4, Eq. 3-5) on the UR5 through its drives'
    springs and torque sensors; with gains the linearisation declares stable, each moves the tool
    10 mm in x and holds the other coordinates."""
    D = {"D": np.diag([100.0] * 3 + [5.0] * 3).tolist()}
    arm, x0, d = paper_a_on_ur5(scheme, {**D, **UR5_GAINS[scheme]})
    assert slowest_pole(d) < 0
    r = d.simulate(t_end=1.5, step=50e-6)
    err = arm.arm.task(np.asarray(r["arm.q"])[-1]) - (x0 + [0.01, 0, 0, 0, 0, 0])
    assert np.max(np.abs(err[:3])) < 1e-3 and np.max(np.abs(err[3:])) < 5e-3, err


def test_the_paper_arms_gains_are_unstable_on_the_ur5_and_the_analysis_says_so_before_the_run():
    """The paper arm's damping (300 N.s/m) through the UR5's springs: the linearisation finds the
    drives' mode near 35 Hz unstable, and the run diverges as it predicts."""
    from jointsim.analysis.linearize import linearize
    from jointsim.systems.errors import SimulationError

    _, _, d = paper_a_on_ur5("StiffnessControl", {})
    poles = np.linalg.eigvals(linearize(d, kind="continuous", step=50e-6).A)
    unstable = poles[poles.real > 0]
    hz = np.abs(unstable.imag) / (2 * np.pi)
    assert unstable.size and np.all((hz > 25) & (hz < 45)), hz
    with pytest.raises(SimulationError, match="diverged"):
        d.simulate(t_end=1.5, step=50e-6)


def test_the_papers_4_dof_arm_written_as_a_urdf_gives_the_dh_results():
    """Issue 35 item 4: paper B's arm (standard DH, components/params/sooss_4dof.toml) written as a
    URDF (shipped beside it, components/params/sooss_4dof.urdf, and regenerated here) gives the DH
    arm's M, g, inverse dynamics and tool pose, and pinocchio reads the same file to the same g."""
    from jointsim.components import params
    from jointsim.components.physics.urdf import dh_as_urdf

    dh = Manipulator.from_params("sooss_4dof").arm
    shipped = Path(params.__file__).parent / "sooss_4dof.urdf"
    assert shipped.read_text() == dh_as_urdf(dh.links, "sooss_4dof")
    arm = URDFArm(parse(shipped))
    model = pin.buildModelFromUrdf(str(shipped))
    data = model.createData()
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, dq, ddq = (rng.uniform(-2.0, 2.0, 4) for _ in range(3))
        for ours, theirs in ((arm.mass_matrix(q), dh.mass_matrix(q)), (arm.gravity(q), dh.gravity(q)),
                             (arm.inverse_dynamics(q, dq, ddq), dh.inverse_dynamics(q, dq, ddq)),
                             (arm.forward_kinematics(q), dh.forward_kinematics(q)),
                             (pin.computeGeneralizedGravity(model, data, pinocchio_q(model, q)), dh.gravity(q))):
            assert np.max(np.abs(ours - theirs)) < 1e-12 * max(1.0, np.max(np.abs(theirs)))


def test_jointsim_run_the_papers_arm_as_a_urdf_says_nothing_it_need_not(tmp_path):
    """Continuous joints (no limits) start at 0 without a numpy warning on the way."""
    import warnings

    from jointsim.components import params

    from jointsim.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert main(["run", str(Path(params.__file__).parent / "sooss_4dof.urdf"), "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["joints"] == 4


def test_paper_bs_4_dof_task_is_a_task_selection_of_the_urdf_pose():
    """Issue 35 item 2: the URDF of paper B's arm with task ("x", "y", "z", "pitch") has the DH arm's
    task (URDF's pitch is Ry there), and paper B's whole controller on it moves the arm as on the DH
    arm: the same link angles to below one link-encoder count (1.2e-5 rad) over a 10 mm move."""
    from jointsim.components.control.cartesian_b import TaskAcceleration
    from jointsim.components.control.impedance import TaskPosition, TaskVelocity
    from jointsim.components.params import __file__ as params_init
    from jointsim.components.sources_task import Waypoints
    from jointsim.experiments.paper_b import build_arm_b

    shipped = Path(params_init).parent / "sooss_4dof.urdf"
    with pytest.raises(ModelError, match=r"task \['x', 'pitch', 'Ry'\] must name distinct coordinates of x, y, z"):
        Manipulator.from_urdf(shipped, task=("x", "pitch", "Ry"))
    dh = Manipulator.from_params("sooss_4dof").arm
    q0 = [0.0, -0.8, 1.6, -0.8]
    urdf = Manipulator.from_urdf(shipped, name="arm", task=("x", "y", "z", "pitch"))
    for q in (np.array(q0), np.array([0.3, -0.5, 1.0, 0.2])):
        assert np.max(np.abs(urdf.arm.task(q) - dh.task(q))) < 1e-12
        assert np.max(np.abs(urdf.arm.task_jacobian(q) - dh.task_jacobian(q))) < 1e-12
    x0 = dh.task(np.array(q0))
    runs = []
    for arm in (None, urdf):
        ref = Waypoints("ref", [0.0, 0.2, 0.7], [x0, x0, x0 + [0.01, 0, 0, 0]], TaskPosition, TaskVelocity,
                        TaskAcceleration)
        runs.append(np.asarray(build_arm_b("cmp", q0, ref, params="sooss_4dof", arm=arm)
                               .simulate(t_end=1.0, step=50e-6)["arm.q"]))
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-5  # measured 6.6e-7 rad
    assert abs(dh.task(runs[1][-1])[0] - (x0[0] + 0.01)) < 1e-4


def test_a_bad_urdf_on_the_command_line_is_one_line_and_exit_code_2(tmp_path, capsys):
    from jointsim.cli import main

    wrong = tmp_path / "wrong.urdf"
    wrong.write_text(OWN.read_text().replace('ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"',
                                             'ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="-0.02"'))
    out = tmp_path / "out"
    assert main(["run", str(wrong), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "link column: inertia is not a physical one" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_prismatic_joint_has_translational_signals_and_its_own_units():
    """A slider's position is metres and its effort newtons, not radians and N.m: the arm's joint
    vectors carry one unit per element, its flange is translational, and a controller built for the
    arm takes the same units (a revolute-only signal into it is refused, naming both ends)."""
    from jointsim.components.control import GravityCompensatedPD
    from jointsim.components.ports import Angle
    from jointsim.components.sources import Constant
    from jointsim.systems.diagram import Diagram

    arm = Manipulator.from_urdf(OWN, q0=[0.0, 0.1, 0.0])
    assert arm.outputs_spec["q"].unit == "rad, m, rad" and arm.outputs_spec["dq"].unit == "rad/s, m/s, rad/s"
    assert arm.joint_signals[1] == ("j2.s", "j2.v", "j2.f") and "j2.f" in arm.inputs and "j1.tau" in arm.inputs
    assert arm.outputs_spec["j2.s"].unit == "m" and arm.inputs["j2.f"].unit == "N"
    assert next(p for p in arm.parameters if p.name == "q0").unit == "rad, m, rad"
    pd = GravityCompensatedPD("pd", arm.arm)
    assert pd.inputs["q_ref"].unit == "rad, m, rad" and pd.outputs_spec["tau"].unit == "N.m, N, N.m"
    d = Diagram("slider")
    d.add(arm)
    d.add(pd)
    d.add(Constant("ref", [0.0, 0.1, 0.0], quantity=Angle(3)))
    with pytest.raises(ModelError, match=r"unit mismatch: pd.q_ref \[rad, m, rad, size 3\] <- ref.y \[rad, size 3\]"):
        d.connect("ref.y", "pd.q_ref")
