"""analysis.energy: the balance of audited blocks closes where the physics is passive and
integrated together, and shows the energy a coarse co-simulation coupling creates."""

import numpy as np
import pytest
from jointsim.analysis.energy import energy_balance
from jointsim.components import params as param_sets
from jointsim.components.block import ModelError
from jointsim.components.physics import FrictionModel, Inertia, SpringDamperToGround
from jointsim.components.ports import Torque
from jointsim.components.sources import Sine
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram

DATA = param_sets.load("sooss_4dof")


def rig(friction=True, drive=0.0, theta0=0.0):
    d = Diagram("rig")
    d.add(flexible_joint("joint", DATA, 2, "lag", friction=None if friction else FrictionModel(), theta0=theta0,
                         energy=True))
    d.add(Inertia("link", J=0.5, energy=True))
    d.connect("joint.link", "link.flange")
    d.add(Sine("cmd", amplitude=drive, frequency=2.0, quantity=Torque))
    d.connect("cmd.y", "joint.tau_m")
    return d


def test_a_passive_frictionless_joint_creates_no_energy_only_rk4_error_that_shrinks_as_h4():
    residuals = []
    for h in (5e-5, 2.5e-5):
        d = rig(friction=False, theta0=1e-3)  # released from a 1 mrad spring deflection, spring damping only
        r = d.simulate(t_end=0.5, step=h, output_step=1e-3)
        b = energy_balance(r, d)
        assert b.stored_start_j == pytest.approx(0.5 * 58128.0 * 1e-6, rel=1e-9)
        assert b.by_kind["dissipated"] > 0.5 * b.stored_start_j  # the spring damper took most of it
        assert b.created_j == 0.0 and b.boundary_j == 0.0  # integrated together: no coupling creates any
        residuals.append(abs(b.residual_j) / b.scale_j)
    assert residuals[0] < 1e-7 and 10 < residuals[0] / residuals[1] < 25  # RK4's own error (h^4), not energy


def test_a_driven_joint_with_stick_slip_friction_closes_and_friction_only_dissipates():
    d = rig(friction=True, drive=8.0)
    r = d.simulate(t_end=1.0, step=5e-5, output_step=1e-3)
    b = energy_balance(r, d)
    assert b.by_kind["actuator"] > 1.0 and b.terms["joint/friction.friction"] > 0.9 * b.by_kind["actuator"]
    # friction gives back at most round-off: sliding it opposes the motion; stuck, the drive's speed is
    # brought to exactly zero within the step
    assert np.min(np.diff(r["joint/friction.work_friction"])) > -1e-7
    assert abs(b.residual_j) < 1e-4 * b.scale_j  # the stick/slip switches inside steps: RK4's error there


def test_explicit_euler_creates_energy_and_the_balance_shows_it():
    d = rig(friction=False, theta0=1e-3)
    r = d.simulate(t_end=0.5, step=5e-5, output_step=1e-3, method="euler")
    assert energy_balance(r, d).residual_j > 1e-3 * energy_balance(r, d).scale_j


def pair(sample_period):
    d = Diagram("pair")
    d.add(Inertia("rotor", J=0.01, w0=1.0, energy=True))
    d.add(SpringDamperToGround("spring", k=1.0, sample_period=sample_period, energy=True))
    d.connect("rotor.flange", "spring.flange")
    return d, d.simulate(2.0, step=1e-4)


def test_a_sampled_coupling_creates_energy_and_the_balance_shows_it():
    """A conservative rotor on a spring: integrated together it keeps its energy to RK4's error; the
    spring sampled at 1 ms or 0.5 ms (a co-simulation split) makes the pair gain energy, less at the
    shorter step; only the rotor audited, the balance closes on what came through the flange."""
    d, r = pair(0.0)
    b = energy_balance(r, d)
    assert abs(b.stored_end_j - b.stored_start_j) < 1e-10 * b.stored_start_j and abs(b.residual_j) < 1e-12
    gains = []
    for ts in (1e-3, 5e-4):
        d, r = pair(ts)
        b = energy_balance(r, d)
        (entry,) = r.ledger
        assert not entry.coupled
        gains.append((b.stored_end_j - b.stored_start_j) / b.stored_start_j)
        assert b.residual_j == pytest.approx(b.stored_end_j - b.stored_start_j - b.created_j)
    assert gains[0] > 1e-3 and 1.5 < gains[0] / gains[1] < 2.5  # first order in the sample period
    d = Diagram("half")
    d.add(Inertia("rotor", J=0.01, w0=1.0, energy=True))
    d.add(SpringDamperToGround("spring", k=1.0, sample_period=1e-3))
    d.connect("rotor.flange", "spring.flange")
    b = energy_balance(r := d.simulate(2.0, step=1e-4), d)
    assert abs(b.boundary_j) > 0 and abs(b.residual_j) < 1e-9 * b.scale_j and r.ledger[0].motion == "rotor"


def test_a_diagram_without_audited_blocks_is_an_error():
    d = Diagram("none")
    d.add(Inertia("rotor", J=0.01))
    with pytest.raises(ModelError, match="energy=True"):
        energy_balance(d.simulate(0.01, step=1e-3), d)
