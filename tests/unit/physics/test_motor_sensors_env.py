"""BLDC + FOC current loop, the lag motor, sensors and the environment, each alone."""

import numpy as np
import pytest
from jointsim.components.control import FOCCurrentController
from jointsim.components.physics import (
    BLDCMotor,
    ContactPlane,
    Encoder,
    ForcePulse,
    InclinedObject,
    TorqueLagMotor,
    TorqueSensor,
)
from jointsim.components.ports import AngularVelocity, Position, Torque, Velocity
from jointsim.components.sources import Constant, Sine, Step
from jointsim.systems import Diagram

BW = 1000.0  # Hz


def foc_loop(ref_block, w_m=0.0, v_dc=24.0):
    d = Diagram("foc")
    d.add(BLDCMotor("motor"))
    d.add(FOCCurrentController("foc", bandwidth=BW, v_dc=v_dc))
    d.add(ref_block)
    d.add(Constant("speed", w_m, quantity=AngularVelocity))
    d.connect("ref.y", "foc.tau_ref")
    d.connect("foc.v_d", "motor.v_d")
    d.connect("foc.v_q", "motor.v_q")
    d.connect("motor.i_d", "foc.i_d")
    d.connect("motor.i_q", "foc.i_q")
    d.connect("speed.y", "motor.w_m")
    d.connect("speed.y", "foc.w_m")
    return d


def test_foc_tracks_a_torque_step_with_the_predicted_rise_time():
    d = foc_loop(Step("ref", t_step=1e-3, before=0.0, after=0.05, quantity=Torque))  # 1 A: no saturation
    r = d.simulate(6e-3, step=5e-6, output_step=5e-6)
    tau, t = r["motor.tau"], r.time
    final = 0.05
    t10 = t[np.argmax(tau >= 0.1 * final)]
    t90 = t[np.argmax(tau >= 0.9 * final)]
    predicted = np.log(9) / (2 * np.pi * BW)  # first-order closed loop of bandwidth BW
    assert (t90 - t10) == pytest.approx(predicted, rel=0.2)
    assert tau[-1] == pytest.approx(final, rel=1e-3)
    assert np.max(tau) < 1.1 * final
    assert np.max(np.abs(r["motor.i_d"])) < 1e-6


def test_voltage_saturation_and_anti_windup_at_speed():
    d = foc_loop(Step("ref", t_step=1e-3, before=0.0, after=0.4, quantity=Torque), w_m=300.0)
    r = d.simulate(0.02, step=1e-5, output_step=1e-5)
    v = np.hypot(r["foc.v_d"], r["foc.v_q"])
    assert np.max(v) <= 24.0 / np.sqrt(3) + 1e-9
    assert np.max(v) > 0.99 * 24.0 / np.sqrt(3)  # it did saturate
    assert np.all(np.isfinite(r["foc.int_q"])) and np.max(np.abs(r["foc.int_q"])) < 50


def test_bldc_with_foc_and_lag_motor_agree_below_the_bandwidth():
    ref = Sine("ref", amplitude=0.15, frequency=20.0, quantity=Torque)
    foc = foc_loop(ref).simulate(0.1, step=1e-5, output_step=1e-4)
    d = Diagram("lag")
    d.add(TorqueLagMotor("motor", bandwidth=BW))
    d.add(Sine("ref", amplitude=0.15, frequency=20.0, quantity=Torque))
    d.connect("ref.y", "motor.tau_ref")
    lag = d.simulate(0.1, step=1e-5, output_step=1e-4)
    late = foc.time > 0.02
    assert np.max(np.abs(foc["motor.tau"][late] - lag["motor.tau"][late])) < 0.03 * 0.15


def test_phase_currents_are_the_inverse_park_transform():
    m = BLDCMotor("m")
    y = np.asarray(m.model.out(0.0, [1.0, 2.0], [0.0, 0.0, 0.1, 0.0], m.parameter_vector)).ravel()
    th = 8 * 0.1
    ia = 1.0 * np.cos(th) - 2.0 * np.sin(th)
    assert y[2] == pytest.approx(ia) and sum(y[2:5]) == pytest.approx(0.0, abs=1e-12)
    assert y[5] == pytest.approx(0.0509 * 2.0)


def run_sensor(seed, noise=0.1):
    d = Diagram("ts")
    d.add(TorqueSensor("ts", noise=noise, cutoff=2000.0, seed=seed))
    d.add(Constant("tau", 5.0, quantity=Torque))
    d.connect("tau.y", "ts.tau")
    return d.simulate(1.0, output_step=50e-6)["ts.tau_meas"]


def test_torque_sensor_noise_filter_and_seed():
    a, b, c = run_sensor(7), run_sensor(7), run_sensor(8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    steady = a[2000:]
    alpha = 1 - np.exp(-2 * np.pi * 2000.0 * 50e-6)
    assert np.mean(steady) == pytest.approx(5.0, abs=0.01)
    assert np.std(steady) == pytest.approx(0.1 * np.sqrt(alpha / (2 - alpha)), rel=0.1)


def test_encoder_quantises():
    e = Encoder("e", counts=4096.0, ratio=160.0)
    step = 2 * np.pi / 4096
    y = float(e.model.out(0.0, [], [10.3 * step], e.parameter_vector))
    assert y == pytest.approx(10 * step / 160.0)


def test_contact_plane_pushes_but_never_pulls():
    plane = ContactPlane("p", point=(0, 0, -0.1), k=1e5, c=1e3)

    def force(z, vz):
        return np.asarray(plane.model.out(0.0, [], [0, 0, z, 0, 0, vz], plane.parameter_vector)).ravel()

    assert force(-0.09, 0.0)[2] == 0.0
    assert force(-0.101, 0.0)[2] == pytest.approx(100.0)
    assert force(-0.101, -0.1)[2] == pytest.approx(200.0)
    assert force(-0.101, 5.0)[2] == 0.0  # leaving fast: no adhesion


def test_object_on_incline_sticks_then_slides():
    from jointsim.components.physics.environment import InclinedObject as Obj

    m, beta, mu, g = 2.0, 0.1, 0.3, 9.81
    threshold = m * g * (np.sin(beta) + mu * np.cos(beta))
    for push, moves in ((0.8 * threshold, False), (1.3 * threshold, True)):
        k = 2e5
        d = Diagram("incline")
        d.add(Obj("box", mass=m, beta=beta, mu=mu, origin=(0.0, 0.0, 0.0), k=k, c=0.0))
        depth = push / k
        dvec = np.array([np.cos(beta), 0, np.sin(beta)])
        d.add(Constant("pos", list(depth * dvec), quantity=Position(3)))
        d.add(Constant("vel", [0.0, 0.0, 0.0], quantity=Velocity(3)))
        d.connect("pos.y", "box.pos")
        d.connect("vel.y", "box.vel")
        r = d.simulate(0.2, step=1e-4)
        travelled = np.max(np.abs(r["box.s"]))
        assert (travelled > 1e-5) == moves
    _ = InclinedObject


def test_force_pulse_timing():
    fp = ForcePulse("f", wrench=(0, 0, -10, 0, 0, 0), t_start=1.0, duration=0.5)
    val = [float(fp.model.out(t, [], [], fp.parameter_vector)[2]) for t in (0.99, 1.0, 1.49, 1.5)]
    assert val == [0.0, -10.0, -10.0, 0.0]


def test_generator_step_is_fmod_bit_for_bit():
    # the sensor's x mod M (floor form, fast in C) equals fmod exactly for every state the generator
    # can be in (1 .. M - 1): checked on random states, the extremes and a long sequence
    import casadi as ca
    from jointsim.components.physics.sensors import LCG_A, LCG_M, _mod_m

    s = ca.SX.sym("s")
    step = ca.Function("step", [s], [_mod_m(LCG_A * s)])
    states = np.concatenate([np.random.default_rng(3).integers(1, int(LCG_M), 100_000), [1, LCG_M - 1]]).astype(float)
    assert np.array_equal(np.asarray(step(states.reshape(1, -1))).ravel(), np.fmod(LCG_A * states, LCG_M))
    seq = ca.Function("seq", [s], [step(s)]).fold(100_000)
    x = 1.0
    for _ in range(100_000):
        x = float(np.fmod(LCG_A * x, LCG_M))
    assert float(seq(1.0)[0, -1]) == x


def test_noise_generator_is_park_miller_and_box_muller():
    import casadi as ca
    from jointsim.components.fastmath import cos_2pi
    from jointsim.components.physics.sensors import LCG_A, LCG_M, lcg_normal

    s = ca.SX.sym("s")
    z, nxt = lcg_normal(s)
    step = ca.Function("step", [s], [nxt, z])
    state, ints, normals = 12345.0, 12345, []
    for _ in range(2000):  # the float generator is the integer recurrence, exactly
        state, sample = (float(v) for v in step(state))
        ints = int(LCG_A) * (int(LCG_A) * ints % int(LCG_M)) % int(LCG_M)
        assert state == ints
        normals.append(sample)
    assert abs(np.mean(normals)) < 0.1 and np.std(normals) == pytest.approx(1.0, rel=0.1)
    u = np.linspace(0.0, 1.0, 10001)
    c = ca.Function("c", [s], [cos_2pi(s)]).map(u.size)
    assert np.max(np.abs(np.asarray(c(u)).ravel() - np.cos(2 * np.pi * u))) < 1e-13
