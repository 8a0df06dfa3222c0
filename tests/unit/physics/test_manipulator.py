"""The arm's rigid-body dynamics against an independent library (roboticstoolbox-python)."""

import numpy as np
import pytest
import roboticstoolbox as rtb
from jointsim.components.block import ModelError
from jointsim.components.physics import Manipulator
from jointsim.systems import Diagram


@pytest.fixture(scope="module")
def arm():
    return Manipulator.from_params("sooss_4dof")


@pytest.fixture(scope="module")
def reference(arm):
    links = [rtb.RevoluteDH(a=L.a, alpha=L.alpha, d=L.d, offset=L.offset, m=L.mass, r=list(L.com),
                            I=np.array(L.inertia), Jm=0.0, G=1.0) for L in arm.links]
    return rtb.DHRobot(links, gravity=[0.0, 0.0, -9.81])


def states(n=8, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, 4), rng.uniform(-2, 2, 4), rng.uniform(-5, 5, 4)


def test_dynamics_agree_with_roboticstoolbox(arm, reference):
    for q, dq, ddq in states():
        assert np.max(np.abs(arm.mass_matrix(q) - reference.inertia(q))) < 1e-9
        assert np.max(np.abs(arm.coriolis(q, dq) - reference.coriolis(q, dq))) < 1e-9
        assert np.max(np.abs(arm.gravity(q) - reference.gravload(q))) < 1e-9
        assert np.max(np.abs(arm.inverse_dynamics(q, dq, ddq) - reference.rne(q, dq, ddq))) < 1e-9
        assert np.max(np.abs(arm.forward_kinematics(q) - reference.fkine(q).A)) < 1e-12
        assert np.max(np.abs(arm.jacobian(q) - reference.jacob0(q))) < 1e-12


def test_mass_matrix_spd_and_skew_symmetry(arm):
    for q, dq, _ in states(seed=5):
        M = arm.mass_matrix(q)
        assert np.allclose(M, M.T, atol=1e-14) and np.min(np.linalg.eigvalsh(M)) > 0
        eps = 1e-6
        dM = (arm.mass_matrix(q + eps * dq) - arm.mass_matrix(q - eps * dq)) / (2 * eps)
        S = dM - 2 * arm.coriolis(q, dq)
        assert np.max(np.abs(S + S.T)) < 1e-7


def test_jacobian_derivative(arm):
    for q, dq, _ in states(seed=7):
        eps = 1e-6
        fd = (arm.jacobian(q + eps * dq) - arm.jacobian(q - eps * dq)) / (2 * eps)
        assert np.max(np.abs(arm.jacobian_dot(q, dq) - fd)) < 1e-7


def test_links_expose_dh_and_inertial_data(arm):
    assert len(arm.links) == 4
    assert [L.a for L in arm.links] == pytest.approx([0.0, 0.53, 0.39, 0.225])
    assert arm.links[3].offset == pytest.approx(np.deg2rad(12))
    assert arm.links[1].com == pytest.approx((-0.265, 0.0, 0.0))
    assert np.array(arm.links[2].inertia).shape == (3, 3)


def test_unforced_arm_conserves_energy():
    """RK4 at h = 1 ms, 5 s, no friction or damping: relative energy drift below 1e-6."""
    arm = Manipulator.from_params("sooss_4dof", q0=[0.3, 0.8, -0.6, 0.4])
    d = Diagram("swing")
    d.add(arm)
    r = d.simulate(5.0, step=1e-3, output_step=1e-2)
    E = np.array([arm.energy(q, dq) for q, dq in zip(r["arm.q"], r["arm.dq"])])
    assert np.max(np.abs(r["arm.dq"])) > 5  # it really swings
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-6


def test_in_orbit_there_is_no_gravity_load():
    arm = Manipulator.from_params("sooss_4dof")
    arm.set_parameter("gravity", (0.0, 0.0, 0.0))
    d = Diagram("orbit")
    d.add(arm)
    r = d.simulate(0.5, step=1e-3)
    assert np.max(np.abs(r["arm.q"])) < 1e-12


def test_parameter_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\na_mm = [0, 1]\nmas_kg = [1, 2]\n")
    with pytest.raises(ModelError, match="unknown key 'mas_kg' in \\[arm\\] \\(did you mean 'mass_kg'\\?\\)"):
        Manipulator.from_params(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("[arm\n")
    with pytest.raises(ModelError, match="broken.toml: not valid TOML"):
        Manipulator.from_params(broken)
    with pytest.raises(ModelError, match="parameter set 'sooss_4dfo' not found \\(did you mean 'sooss_4dof'\\?\\)"):
        Manipulator.from_params("sooss_4dfo")
    neg = tmp_path / "neg.toml"
    neg.write_text("[arm]\na_mm = [0, 100]\nalpha_deg = [0, 0]\nd_mm = [0, 0]\noffset_deg = [0, 0]\n"
                   "mass_kg = [1, -2]\ninertia_model = \"uniform_cylinders\"\nlink_radius_m = [0.1, 0.1]\n")
    with pytest.raises(ModelError, match="mass_kg must be > 0"):
        Manipulator.from_params(neg)
