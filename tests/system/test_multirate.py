"""Multirate integration (issue 33): groups of continuous blocks at their own period and method, the
exact discretisation of a motor's R-L circuit, the same in both engines, linearisation and FMU export.
The diagram is a BLDC motor on a rotor under a 20 kHz current PI and a 5 kHz angle PD, not the
collision flagship the method was chosen on."""

import numpy as np
import pytest
import scipy.linalg
from jointsim.analysis.linearize import linearize
from jointsim.components.basic import DiscretePI, PDController, Rotor
from jointsim.components.block import ModelError
from jointsim.components.physics.motor import BLDCMotor
from jointsim.components.ports import Angle, Torque, Voltage
from jointsim.components.sources import Constant, Step
from jointsim.systems import Diagram
from jointsim.systems.rate_groups import integration_step, parse_method

MULTIRATE = "rotor: rk4@200e-6; motor: rk4; rk4"
EXACT = "rotor: rk4@200e-6; motor: exact; rk4"


def motor_on_rotor(k: float = 0.5) -> Diagram:
    """A BLDC motor turning a sprung rotor; its torque follows a 5 kHz angle PD's through a 20 kHz PI
    on the q voltage (v_d held at 0)."""
    d = Diagram("motor_on_rotor")
    d.add(BLDCMotor("motor"))
    d.add(Rotor("rotor", J=2e-4, c=1e-3, k=k))
    d.add(Step("ref", t_step=0.01, after=0.3, quantity=Angle))
    d.add(PDController("pd", sample_period=200e-6, kp=0.5, kd=0.02))
    d.add(DiscretePI("pi", sample_period=50e-6, in_quantity=Torque, out_quantity=Voltage, kp=100.0, ki=8e4))
    d.add(Constant("vd", value=0.0, quantity=Voltage))
    d.connect("ref.y", "pd.ref")
    d.connect("rotor.phi", "pd.phi")
    d.connect("rotor.w", "pd.w")
    d.connect("pd.tau", "pi.ref")
    d.connect("motor.tau", "pi.meas")
    d.connect("pi.y", "motor.v_q")
    d.connect("vd.y", "motor.v_d")
    d.connect("rotor.phi", "motor.theta_m")
    d.connect("rotor.w", "motor.w_m")
    d.connect("motor.tau", "rotor.tau")
    return d


def test_a_method_spec_reads_back_as_written_and_bad_ones_name_their_part():
    spec = parse_method("arm, joint*/hd box: rk4@200us; joint*/motor: exact; heun")
    assert spec.default == "heun" and [g.patterns for g in spec.groups] == [("arm", "joint*/hd", "box"),
                                                                             ("joint*/motor",)]
    assert spec.groups[0].period == pytest.approx(200e-6) and spec.groups[1].period is None
    assert parse_method(str(spec)) == spec
    # the step a block is integrated over (what a check re-evaluating its stick test needs): its first group's
    assert integration_step(str(spec), "joint2/hd", 50e-6) == pytest.approx(200e-6)
    assert integration_step(str(spec), "joint2/motor", 50e-6) == integration_step("rk4", "arm", 50e-6) == 50e-6
    for bad, named in (("rk5", "unknown integration method 'rk5'"), ("a: rk4@-1", "period '-1'"),
                       ("rk4; heun", "two methods"), (": rk4", "names no blocks")):
        with pytest.raises(ModelError, match=named):
            parse_method(bad)


def test_multirate_tracks_a_fine_rk4_run_and_both_engines_agree():
    d = motor_on_rotor()
    fine = d.simulate(t_end=0.05, step=12.5e-6, output_step=200e-6)
    single = d.simulate(t_end=0.05, step=50e-6, output_step=200e-6)
    swing = np.ptp(fine["rotor.phi"])
    assert swing > 0.1  # the step was followed (0.15 rad settled: the PD against the spring)
    for method in (MULTIRATE, EXACT):
        compiled = d.simulate(t_end=0.05, step=50e-6, output_step=200e-6, method=method)
        stepwise = d.simulate(t_end=0.05, step=50e-6, output_step=200e-6, method=method, engine="stepwise")
        for name in ("rotor.phi", "motor.i_q", "pi.y"):
            assert np.max(np.abs(compiled[name] - stepwise[name])) <= 1e-12 * max(1.0, np.max(np.abs(compiled[name])))
        error = np.max(np.abs(compiled["rotor.phi"] - fine["rotor.phi"]))
        assert error < 2e-3 * swing, method  # within 0.2 % of the swing
        assert error > 0.0  # and not the single-rate run by another name
        assert not np.array_equal(compiled["rotor.phi"], single["rotor.phi"])


def test_the_motors_exact_step_is_the_matrix_exponential():
    """Block.exact_step of the BLDC against scipy's expm of its linear dq model at the held speed, with
    Ld = Lq and Ld != Lq, at rest (the q > 0 branch) and turning."""
    for Lq in (1.15e-3, 1.6e-3):
        motor = BLDCMotor("m", Lq=Lq)
        model, p, h = motor.model, motor.parameter_vector, 50e-6
        for w in (0.0, 2.0, 400.0):
            u, x = np.array([2.0, 5.0, 0.3, w]), np.array([0.4, -1.2])
            f0 = np.ravel(model.dyn(0.0, np.zeros(2), u, p))
            A = np.column_stack([np.ravel(model.dyn(0.0, e, u, p)) - f0 for e in np.eye(2)])
            M = scipy.linalg.expm(np.block([[A, f0[:, None]], [np.zeros((1, 3))]]) * h)
            assert np.allclose(np.ravel(model.exact(0.0, x, u, p, h)), M[:2, :2] @ x + M[:2, 2], rtol=0, atol=1e-14)


def test_a_group_that_does_not_fit_the_schedule_is_refused_by_name():
    d = motor_on_rotor()
    with pytest.raises(ModelError, match=r"group .rotor: rk4@0.0003. .*divides the hyperperiod"):
        d.simulate(t_end=0.01, method="rotor: rk4@300e-6; rk4")
    with pytest.raises(ModelError, match="pattern 'rotr' matches no continuous block"):
        d.simulate(t_end=0.01, method="rotr: rk4@200e-6; rk4")
    with pytest.raises(ModelError, match="block rotor .*Rotor.* has no exact discretisation"):
        d.simulate(t_end=0.01, method="exact")


def test_linearisation_uses_the_runs_multirate_method():
    """The discrete model of one hyperperiod by the multirate method: its poles near RK4's (the loop's
    dynamics are slow against 200 us), but not the same map."""
    d = motor_on_rotor()
    kw = {"inputs": ["pd.ref"], "outputs": ["rotor.phi"], "step": 50e-6}
    poles = {m: np.sort_complex(np.linalg.eigvals(linearize(d, method=m, **kw).A)) for m in ("rk4", MULTIRATE)}
    slow = np.abs(poles["rk4"]) > 0.5
    assert np.max(np.abs(poles[MULTIRATE][slow] - poles["rk4"][slow])) < 1e-3
    assert not np.allclose(poles[MULTIRATE], poles["rk4"], rtol=0, atol=1e-12)


def test_a_multirate_run_is_linearised_by_its_base_step_method_unless_asked():
    """Analysis of a diagram whose run is multirate takes RK4 at the base step (the long steps shift the
    loops' high-frequency response; the collision's gain margins by 6.5 dB), and says so."""
    from jointsim.systems.run_config import RunConfig

    d = motor_on_rotor()
    kw = {"inputs": ["pd.ref"], "outputs": ["rotor.phi"], "step": 50e-6}
    rk4 = linearize(d, method="rk4", **kw)
    d.run = RunConfig(method=MULTIRATE)
    inherited = linearize(d, **kw)
    assert inherited.operating_point["method"] == "rk4" and np.array_equal(inherited.A, rk4.A)
    assert linearize(d, method=MULTIRATE, **kw).operating_point["method"] == MULTIRATE


def test_an_exported_fmu_integrates_as_the_run_does(tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from jointsim.fmus.export import export_fmu

    d = motor_on_rotor()
    path = export_fmu(d, tmp_path / "mr.fmu", outputs=["rotor.phi", "motor.i_q"], step=50e-6, method=EXACT)
    res = fmpy.simulate_fmu(str(path), stop_time=0.02, step_size=200e-6, output_interval=200e-6)
    r = d.simulate(t_end=0.02, step=50e-6, output_step=200e-6, method=EXACT)
    single = d.simulate(t_end=0.02, step=50e-6, output_step=200e-6)
    n = len(res["rotor.phi"])
    assert np.max(np.abs(res["rotor.phi"] - np.ravel(r["rotor.phi"])[:n])) < 1e-12
    assert np.max(np.abs(res["rotor.phi"] - np.ravel(single["rotor.phi"])[:n])) > 1e-9


def test_an_acausal_network_with_friction_tests_sticking_over_its_groups_period():
    """A network's stick test reads its step from the run (from_run="step"): in a 2 ms group at a 1 ms
    base step it matches single-rate RK4 at 2 ms on the 2 ms grid; with the base step built in its stuck
    target (-w_rel / h) would be twice as large and the clutch would not hold the same way (MSL's
    friction example, stuck and sliding phases both)."""
    from jointsim.examples.msl import friction

    def run(step, method):
        d = friction.build()
        d.add(DiscretePI("pi", sample_period=2e-3))  # a 2 ms controller beside it: the hyperperiod
        d.add(Constant("c", value=0.0))
        d.connect("c.y", "pi.meas")
        return d.simulate(t_end=1.0, step=step, method=method)

    fine = run(1e-3, "*: rk4@2e-3; rk4")
    whole = run(2e-3, "rk4")
    modes = whole["clutch.mode"]
    assert {0.0, 1.0} <= set(np.unique(modes)) or {0.0, -1.0} <= set(np.unique(modes))  # stuck and sliding
    for name in ("inertia1.w", "inertia2.w", "clutch.w_rel"):
        at = np.searchsorted(fine.time, whole.time)
        assert np.max(np.abs(fine[name][at] - whole[name])) < 1e-9 * (1 + np.max(np.abs(whole[name]))), name
