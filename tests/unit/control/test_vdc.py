"""VDC (paper B Eq. 7-11) against inverse dynamics and its own matrix form; operation counts."""

import casadi as ca
import numpy as np
import pytest
from jointsim.analysis import opcount
from jointsim.components.control.vdc import VDCChain
from jointsim.components.physics import Manipulator

from jointsim.cli import main


@pytest.fixture(scope="module")
def functions():
    arm = Manipulator.from_params("sooss_4dof")
    chain = VDCChain.from_dh(arm.links)
    q, dq, dqr, ddqr = (ca.SX.sym(s, 4) for s in ("q", "dq", "dqr", "ddqr"))
    F, g = ca.SX.sym("F", 6), ca.SX.sym("g", 3)
    vdc = ca.Function("vdc", [q, dq, dqr, ddqr, F, g], [chain.required_torque(q, dq, dqr, ddqr, F, g)])
    mat = ca.Function("mat", [q, dq, dqr, ddqr, F, g], [chain.matrix_form(q, dq, dqr, ddqr, F, g)])
    return arm, vdc, mat


def states(seed=4, n=10):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield tuple(rng.uniform(-2, 2, 4) for _ in range(4)) + (rng.uniform(-20, 20, 6),)


G = np.array([0.0, 0.0, -9.81])


def test_vdc_is_inverse_dynamics_for_the_same_motion(functions):
    arm, vdc, _ = functions
    for q, dq, _, ddq, _ in states():
        tau = np.array(vdc(q, dq, dq, ddq, np.zeros(6), G)).ravel()
        assert np.max(np.abs(tau - arm.inverse_dynamics(q, dq, ddq))) < 1e-9


def test_vdc_tip_wrench_maps_through_the_jacobian(functions):
    arm, vdc, _ = functions
    for q, dq, _, ddq, F in states(seed=5):
        R = arm.forward_kinematics(q)[:3, :3]
        F_tool = np.concatenate([R.T @ F[:3], R.T @ F[3:]])  # base-frame wrench at the tool, in B(n)
        tau = np.array(vdc(q, dq, dq, ddq, F_tool, G)).ravel()
        expected = arm.inverse_dynamics(q, dq, ddq) + arm.jacobian(q).T @ F
        assert np.max(np.abs(tau - expected)) < 1e-9


def test_vdc_recursion_equals_its_matrix_form_for_any_required_motion(functions):
    _, vdc, mat = functions
    for q, dq, dqr, ddqr, F in states(seed=6):
        a = np.array(vdc(q, dq, dqr, ddqr, F, G)).ravel()
        b = np.array(mat(q, dq, dqr, ddqr, F, G)).ravel()
        assert np.max(np.abs(a - b)) < 1e-9


def test_vdc_grows_as_a_lower_power_of_n_than_the_lagrangian_controller(capsys):
    t = opcount.table((2, 3, 4, 5, 6))
    e = t["exponents"]
    assert e["vdc"]["ours_total"] < 2.2 < 3.0 < e["lagrangian"]["ours_total"]
    assert t["ours"][6]["vdc"]["total"] < t["ours"][6]["lagrangian"]["total"] / 10
    assert main(["bench", "opcount"]) == 0
    assert "growth exponents" in capsys.readouterr().out
