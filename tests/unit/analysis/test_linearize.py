"""Linearisation against finite differences, margins against python-control, passivity tests."""

import control
import numpy as np
import pytest
from jointsim.analysis.linearize import Linearization, linearize
from jointsim.analysis.margins import loop_margins, passivity_of
from jointsim.components.basic import FirstOrderLag, PDController, Rotor
from jointsim.components.block import ModelError
from jointsim.components.physics import Manipulator
from jointsim.components.ports import Angle, Torque
from jointsim.components.sources import Step
from jointsim.experiments import rotor_pd
from jointsim.systems import Diagram
from jointsim.systems.layout import RunLayout
from jointsim.systems.master import CompiledEngine

J, C, K, KP, KD, T_LAG = 0.01, 0.02, 1.0, 2.0, 0.1, 0.02


def servo(lag: bool = True) -> Diagram:
    d = Diagram("servo")
    d.add(Rotor("plant", J=J, c=C, k=K))
    d.add(PDController("pd", kp=KP, kd=KD))
    d.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("ref.y", "pd.ref")
    if lag:  # two actuator lags: relative degree 4, so the phase crosses -180 deg
        d.add(FirstOrderLag("act", quantity=Torque, T=T_LAG))
        d.add(FirstOrderLag("act2", quantity=Torque, T=T_LAG))
        d.connect("pd.tau", "act.u")
        d.connect("act.y", "act2.u")
        d.connect("act2.y", "plant.tau")
    else:
        d.connect("pd.tau", "plant.tau")
    return d


def test_continuous_linearisation_of_the_arm_matches_finite_differences():
    arm = Manipulator.from_params("sooss_4dof", q0=[0.2, -0.5, 0.8, 0.3], dq0=[0.1, -0.2, 0.3, 0.1])
    d = Diagram("arm")
    d.add(arm)
    lay = RunLayout(d.plan(step=1e-3))
    X = lay.x0()
    lin = linearize(d, kind="continuous", step=1e-3, x_op=X)
    f = arm.model.dyn
    x0, p = X[1:9], arm.parameter_vector
    u = np.zeros(len(arm.model.u_layout.slices) and arm.model.u_layout.size)
    eps = 1e-6
    A_fd = np.column_stack([(np.asarray(f(0, x0 + eps * e, u, p)) - np.asarray(f(0, x0 - eps * e, u, p))).ravel()
                            / (2 * eps) for e in np.eye(8)])
    assert np.max(np.abs(lin.A - A_fd)) <= 1e-6 * np.max(np.abs(A_fd))
    assert lin.states[0] == "arm.q[0]"


def test_discrete_lifted_model_matches_finite_differences_of_the_simulation():
    d = rotor_pd.build()
    plan = d.plan()
    lay = RunLayout(plan)
    eng = CompiledEngine(lay, "rk4", plan.hyperperiod)
    X = lay.x0()
    X[1:3] = [0.3, -0.2]
    lin = linearize(d, x_op=X)
    P = lay.p0()
    idx = [1, 2]  # plant.phi, plant.w (the PD is stateless; its held output follows)
    eps = 1e-6
    for j, i in enumerate(idx):
        e = np.zeros_like(X)
        e[i] = eps
        col = (np.asarray(eng.hyper(X + e, P)).ravel() - np.asarray(eng.hyper(X - e, P)).ravel()) / (2 * eps)
        assert lin.A[:2, j] == pytest.approx(col[idx], rel=1e-6, abs=1e-9)


def test_continuous_margins_equal_python_control_on_the_hand_assembled_loop():
    s = control.tf("s")
    L = (KP + KD * s) / (J * s**2 + C * s + K) / (T_LAG * s + 1) ** 2
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    assert np.isfinite(gm) and np.isfinite(pm)
    m = loop_margins(servo(), "plant.tau", kind="continuous", step=1e-3)
    assert m.gain_margin == pytest.approx(gm, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert m.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-6)
    assert m.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-6)
    assert m.delay_margin_s == pytest.approx(np.radians(pm) / wgc, rel=1e-6)
    closed = control.feedback(L, 1)
    assert sorted(np.round(m.closed_loop_poles, 6), key=lambda z: (z.real, z.imag)) == pytest.approx(
        sorted(np.round(closed.poles(), 6), key=lambda z: (z.real, z.imag)), rel=1e-5)


def test_discrete_multirate_poles_match_a_simulated_impulse_response():
    from scipy.optimize import curve_fit

    d = rotor_pd.build()
    d.set("ref.after", 0.0)
    d.set("plant.phi0", 0.1)
    lin = linearize(d, steady=False, x_op=None)
    poles = np.linalg.eigvals(lin.closed_loop_A())
    z = max(poles, key=lambda p: abs(p) if abs(p.imag) > 1e-9 else 0)  # the oscillating pair
    s = np.log(z) / lin.dt
    r = d.simulate(t_end=1.0, output_step=1e-3)
    t, y = r.time, r["plant.phi"]

    def model(t, a, sigma, w, phi, c):
        return a * np.exp(sigma * t) * np.cos(w * t + phi) + c

    p, _ = curve_fit(model, t, y, p0=[0.1, s.real, abs(s.imag), 0.0, 0.0])
    assert p[1] == pytest.approx(s.real, rel=0.01)
    assert abs(p[2]) == pytest.approx(abs(s.imag), rel=0.01)


def test_positive_real_is_passive_and_non_minimum_phase_is_not():
    pr = control.ss(control.tf([1, 2], [1, 1]))  # (s + 2) / (s + 1): positive real
    nmp = control.ss(control.tf([-1, 1], [1, 1]))  # (1 - s) / (1 + s)
    for sys, passive in ((pr, True), (nmp, False)):
        lin = Linearization(sys.A, sys.B, sys.C, sys.D, 0.0, ["x"], ["u"], ["y"])
        res = passivity_of(lin)
        assert res.passive_frequency_test is passive and res.passive_lmi is passive
    res = passivity_of(Linearization(nmp.A, nmp.B, nmp.C, nmp.D, 0.0, ["x"], ["u"], ["y"]))
    assert res.min_eig == pytest.approx(-1.0, abs=1e-3) and res.worst_hz > 10


def test_analysis_point_errors():
    with pytest.raises(ModelError, match="no port 'tauu'"):
        loop_margins(servo(), "plant.tauu", kind="continuous", step=1e-3)
    d = servo(lag=False)
    d.add(FirstOrderLag("filt", quantity=Angle))
    d.connect("plant.phi", "filt.u")  # plant.phi now drives two inputs
    with pytest.raises(ModelError, match="drives .*name the input to open instead"):
        loop_margins(d, "plant.phi", kind="continuous", step=1e-3)
    with pytest.raises(ModelError, match="kind 'laplace'"):
        linearize(d, kind="laplace", step=1e-3)


def test_loops_linearised_together_equal_each_loop_opened_alone():
    from jointsim.analysis.margins import loop_margins_each
    from jointsim.experiments import joint_torque

    d = joint_torque.build()
    ats = [spec["at"] for spec in joint_torque.LOOPS.values()]  # torque loop and the q-current loop
    together = loop_margins_each(d, ats)
    for at, m in zip(ats, together):
        alone = loop_margins(d, at)
        for name in "ABCD":
            assert np.allclose(getattr(m.loop, name), getattr(alone.loop, name), rtol=1e-12, atol=1e-12), (at, name)
        assert m.loop.inputs == alone.loop.inputs and m.loop.outputs == alone.loop.outputs
        assert m.phase_margin_deg == pytest.approx(alone.phase_margin_deg, rel=1e-9)
    # the two loops really are different models (each opened alone, the other closed)
    assert not np.allclose(together[0].loop.B, together[1].loop.B)


def test_delay_margin_with_several_crossovers_matches_delayed_closed_loops():
    from jointsim.analysis.margins import crossovers, margins_of

    # a collocated joint-like loop (anti-resonance at 40, resonance at 60 rad/s): |L| crosses 1 three
    # times, the middle crossover with a negative phase margin, and the closed loop is stable
    s = control.tf("s")
    Lc = 5 / s / (0.005 * s + 1) * (s**2 + 4 * s + 1600) / 1600 * 3600 / (s**2 + 2.4 * s + 3600)
    dt = 1e-3
    Ld = control.ss(control.c2d(Lc, dt, "zoh"))
    L = Linearization(np.asarray(Ld.A), np.asarray(Ld.B), np.asarray(Ld.C), np.asarray(Ld.D), dt,
                      [f"x{i}" for i in range(Ld.nstates)], ["w"], ["y"])
    gains, _, _ = crossovers(L)
    m = margins_of("loop", L)
    # the middle crossover's phase leads (+39 deg unwrapped): 141 deg from -180, no negative margin
    assert len(gains) == 3 and m.stable and gains[1].phase_deg > 0 and gains[1].margin_deg > 90
    assert m.phase_margin_deg == min(c.margin_deg for c in gains)
    samples = m.delay_margin_s / dt
    assert samples > 1

    def stable_with_delay(d: int) -> bool:
        delayed = control.ss(control.tf([1], [1] + [0] * d, dt)) * Ld
        return bool(np.all(np.abs(control.feedback(delayed, 1).poles()) < 1))

    assert stable_with_delay(int(np.floor(samples)))
    assert not stable_with_delay(int(np.ceil(samples)) + 1)


def test_an_operating_point_is_a_named_value():
    """linearize(op=OperatingPoint) equals the keyword form; OperatingPoint.of_run takes a run's end."""
    from jointsim.analysis import OperatingPoint

    d = rotor_pd.build()
    r = d.simulate(t_end=0.5)
    op = OperatingPoint.of_run(r)
    assert op.t == pytest.approx(0.5) and not op.steady and np.array_equal(op.x, r.final_state)
    by_value = linearize(d, ["plant.tau"], ["plant.phi"], op=op)
    by_keywords = linearize(d, ["plant.tau"], ["plant.phi"], t_op=0.5, x_op=r.final_state, steady=False)
    for name in "ABCD":
        assert np.array_equal(getattr(by_value, name), getattr(by_keywords, name))
    assert by_value.operating_point == by_keywords.operating_point
