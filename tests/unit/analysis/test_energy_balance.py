"""analysis.energy: the balance of audited blocks closes where the physics is passive and
integrated together, and shows the energy a coarse co-simulation coupling creates."""

import numpy as np
import pytest
from jointsim.analysis.energy import energy_balance
from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.basic import PDController
from jointsim.components.block import ModelError
from jointsim.components.physics import FrictionModel
from jointsim.components.ports import Torque
from jointsim.components.sources import Sine
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram

DATA = param_sets.load("sooss_4dof")


def rig(friction=True, drive=0.0, theta0=0.0):
    d = Diagram("rig")
    d.add(flexible_joint("joint", DATA, 2, "lag", friction=None if friction else FrictionModel(), theta0=theta0,
                         energy=True))
    d.add(rotational.Inertia("link", J=0.5, energy=True))
    d.connect("joint.link", "link.flange_a")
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
        assert b.created_j == 0.0 and b.boundary_j == 0.0  # one network: no coupling at all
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


def sprung_rotor(sample_period, energy=True):
    """A rotor (network element) on a causal spring (a PD law, tau = -phi) joined through an adaptor;
    ``sample_period`` samples the spring (a co-simulation split), None integrates it with the rotor."""
    d = Diagram("pair")
    d.add(rotational.Inertia("rotor", J=0.01, w_start=1.0, energy=energy))
    d.add(rotational.TorqueToAngleAdaptor("coupling", energy=energy))
    d.add(PDController("spring", kp=1.0, kd=0.0, sample_period=sample_period))
    d.connect("rotor.flange_b", "coupling.flange")
    d.connect("coupling.phi", "spring.phi")
    d.connect("coupling.w", "spring.w")
    d.connect("spring.tau", "coupling.tau")
    return d, d.simulate(2.0, step=1e-4)


def pair_energy(r):
    """The rotor's kinetic energy and the spring's potential energy [J] at every record."""
    return 0.5 * 0.01 * r["rotor.w"].ravel() ** 2 + 0.5 * r["coupling.phi"].ravel() ** 2


def test_a_sampled_coupling_creates_energy_and_the_balance_shows_it():
    """A conservative rotor on a spring: integrated together it keeps its energy to RK4's error; the
    spring sampled at 1 ms or 0.5 ms (a co-simulation split) makes the pair gain energy, less at the
    shorter step; only the rotor and its adaptor audited, the balance closes on what came through
    the coupling (the boundary)."""
    d, r = sprung_rotor(None)
    E = pair_energy(r)
    assert abs(E[-1] - E[0]) < 1e-10 * E[0]
    assert abs(energy_balance(r, d).residual_j) < 1e-12
    gains = []
    for ts in (1e-3, 5e-4):
        d, r = sprung_rotor(ts)
        b = energy_balance(r, d)
        E = pair_energy(r)
        gains.append((E[-1] - E[0]) / E[0])
        assert b.created_j == 0.0 and abs(b.boundary_j) > 0  # the spring's side is not audited
        assert abs(b.residual_j) < 1e-9 * b.scale_j
    assert gains[0] > 1e-3 and 1.5 < gains[0] / gains[1] < 2.5  # first order in the sample period


def test_a_diagram_without_audited_blocks_is_an_error():
    d = Diagram("none")
    d.add(rotational.Inertia("rotor", J=0.01))
    with pytest.raises(ModelError, match="energy=True"):
        energy_balance(d.simulate(0.01, step=1e-3), d)
