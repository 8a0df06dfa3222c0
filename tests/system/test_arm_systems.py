"""The assembled joint and arm: energy bookkeeping, parameter sets, and the CLI systems."""

import numpy as np
import pytest
from jointsim.components import params as param_sets
from jointsim.components.physics import FrictionModel
from jointsim.components.ports import Torque
from jointsim.components.sources import Constant
from jointsim.experiments import arm_free_swing, joint_step
from jointsim.systems.arm import flexible_arm, mechanical_energy

from jointsim.cli import main


def test_flexible_arm_with_friction_and_damping_only_loses_energy():
    d = arm_free_swing.build(motor="lag")
    r = d.simulate(t_end=1.0, step=50e-6, output_step=1e-3)
    E = mechanical_energy(r, d)
    assert E[-1] < E[0] - 1.0  # it dissipated a joule or more while swinging down
    assert np.max(np.diff(E)) < 1e-6 * np.ptp(E)  # never rises (integration error aside)


def test_flexible_arm_without_losses_conserves_energy():
    d = flexible_arm("sooss_4dof", motor="lag", name="lossless", q0=arm_free_swing.Q0, friction=FrictionModel())
    for i in range(4):
        d.add(Constant(f"off{i + 1}", 0.0, quantity=Torque))
        d.connect(f"off{i + 1}.y", f"joint{i + 1}.tau_m")
        d.set(f"joint{i + 1}/spring.D", 0.0)
    r = d.simulate(t_end=0.5, step=50e-6, output_step=1e-3)
    E = mechanical_energy(r, d)
    assert np.max(np.abs(E - E[0])) < 1e-8 * abs(E[0])  # seen: 5e-11 at 50 us, RK4


def test_preloaded_start_holds_gravity():
    d = flexible_arm("sooss_4dof", motor="lag", q0=(0.0, -0.6, 0.9, 0.3), friction=FrictionModel())
    # hold the motor-side inertias with their own static gravity torque through the motor
    arm = d._leaf_block("arm")
    g = arm.arm.gravity(np.array([0.0, -0.6, 0.9, 0.3]))
    for i in range(4):
        d.add(Constant(f"hold{i + 1}", float(g[i]), quantity=Torque))
        d.connect(f"hold{i + 1}.y", f"joint{i + 1}.tau_m")
    r = d.simulate(t_end=0.2, step=50e-6, output_step=1e-3)
    assert np.max(np.abs(r["arm.q"] - np.array([0.0, -0.6, 0.9, 0.3]))) < 1e-3


def test_parameter_sets_default_and_as_printed():
    default = param_sets.load("sooss_4dof")["joint"]
    printed = param_sets.load("sooss_4dof_as_printed")["joint"]
    assert default["stiffness_Nm_per_rad"][0] == pytest.approx(72154.0)
    assert printed["stiffness_Nm_per_rad"][0] == pytest.approx(72.154)
    B = np.array(default["motor_side_inertia_kgm2"])
    f_default = np.sqrt(np.array(default["stiffness_Nm_per_rad"]) / B) / (2 * np.pi)
    f_printed = np.sqrt(np.array(printed["stiffness_Nm_per_rad"]) / B) / (2 * np.pi)
    assert np.all((f_printed > 0.5) & (f_printed < 3.5))  # the ~1 Hz joints the digest warns of
    assert np.all(f_default > 25)


def test_joint_step_current_and_torque_follow_the_command():
    r = joint_step.build().simulate()
    kt, ratio = 0.1018, 160.0
    assert r["joint/motor.i_q"][-1] == pytest.approx(30.0 / ratio / kt, rel=1e-3)
    assert r["link.w"][-1] > 0.5
    assert np.max(r["joint.tau"]) > 10.0


@pytest.mark.parametrize("system", ["joint_step", "arm_free_swing"])
def test_cli_runs_and_plots(system, tmp_path):
    out = tmp_path / system
    assert main(["run", system, "--t-end", "0.2", "--out", str(out)]) == 0
    assert (out / "signals.png").stat().st_size > 10_000


def test_arm_falls_onto_a_contact_plane_and_rests_on_it():
    from jointsim.components.physics import ContactPlane, ForcePulse

    q0 = (0.0, -0.6, 0.9, 0.3)
    probe = flexible_arm("sooss_4dof", motor="lag", q0=q0)._leaf_block("arm")
    z0 = probe.forward_kinematics(np.array(q0))[2, 3]
    plane = ContactPlane("table", point=(0.0, 0.0, z0 - 0.05), k=1e5, c=2e3)
    push = ForcePulse("push", wrench=(0.0, 0.0, -20.0, 0.0, 0.0, 0.0), t_start=0.0)
    d = flexible_arm("sooss_4dof", motor="lag", q0=q0, environment=[plane, push])
    for i in range(4):
        d.add(Constant(f"off{i + 1}", 0.0, quantity=Torque))
        d.connect(f"off{i + 1}.y", f"joint{i + 1}.tau_m")
    r = d.simulate(t_end=1.0, step=50e-6, output_step=1e-3)
    z = r["arm.tool_pos"][:, 2]
    assert np.max(r["table.force_n"]) > 10.0  # it hit the table
    assert np.min(z) > z0 - 0.05 - 0.01  # and did not go through (penalty penetration < 1 cm)
