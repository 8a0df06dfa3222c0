"""Friction laws in the drive's friction element (a rotor on an ideal gear, DriveFriction on its link
side, all acausal elements): the exact stuck phase, steady-state (Stribeck) curves measured at
constant velocity, dissipation; the joint spring's curves."""

import numpy as np
import pytest
from jointsim.components import rotational
from jointsim.components.basic import DiscretePI
from jointsim.components.block import ModelError
from jointsim.components.physics import Cubic, LuGre, PaperBFriction, Stribeck, ViscousCoulomb
from jointsim.components.physics.harmonic_drive import DriveFriction, JointSpring, elastic_torque
from jointsim.components.ports import AngularVelocity, Torque
from jointsim.components.sources import Constant
from jointsim.systems import Diagram

RATIO, B = 160.0, 1.857

MODELS = {
    "viscous": lambda: ViscousCoulomb(12.0, 6.0, 11.0, -5.5),
    "cubic": lambda: Cubic((6.0, 14.0, -8.0, 4.0), (-5.5, 13.0, 7.0, 3.0)),
    "stribeck": lambda: Stribeck((3.0, 40.0, 12.0, 6.0), (-3.5, -35.0, 11.0, -5.0)),
    "lugre": lambda: LuGre(Fc=6.0, Fs=9.0, vs=0.02, sigma0=1e5, sigma1=300.0, sigma2=12.0),
    "paper_b": lambda: PaperBFriction(a0=6.0, a1=3.0, a2=12.0, H=0.0, v_s=0.02, g1=0.002),
}


def expected(name, v):
    """The same curves written independently in numpy (steady state, free output flange)."""
    if name == "viscous":
        return 12.0 * v + 6.0 if v > 0 else 11.0 * v - 5.5
    if name == "cubic":
        k = (6.0, 14.0, -8.0, 4.0) if v > 0 else (-5.5, 13.0, 7.0, 3.0)
        return k[0] + k[1] * v + k[2] * v**2 + k[3] * v**3
    if name == "stribeck":
        a, b, c, d = (3.0, 40.0, 12.0, 6.0) if v > 0 else (-3.5, -35.0, 11.0, -5.0)
        return a * np.exp(-b * v) + c * v + d
    if name == "lugre":
        return (6.0 + 3.0 * np.exp(-((v / 0.02) ** 2))) * np.sign(v) + 12.0 * v
    return (6.0 + 3.0 * np.exp(-((v / 0.02) ** 2))) * np.sign(v) + 12.0 * v  # paper_b, no load/ripple


def add_drive(d, friction, energy=False):
    """A motor torque (input ``t.tau``) on a rotor of inertia B / N^2, the gear N and the drive's
    friction on its link side (``friction.phi``, ``friction.w``), the output flange free."""
    d.add(rotational.Torque("t", energy=energy))
    d.add(rotational.Inertia("rotor", J=B / RATIO**2, energy=energy))
    d.add(rotational.IdealGear("hd", ratio=RATIO))
    d.add(DriveFriction("friction", friction=friction, energy=energy))
    d.connect("t.flange", "rotor.flange_a")
    d.connect("rotor.flange_b", "hd.flange_a")
    d.connect("hd.flange_b", "friction.flange_a")
    return d


def velocity_loop(friction, v_ref):
    """The drive under a high-gain PI velocity loop (1 kHz) with its output flange free."""
    d = Diagram("vel_loop")
    add_drive(d, friction)
    d.add(Constant("ref", v_ref, quantity=AngularVelocity))
    d.add(DiscretePI("pi", sample_period=1e-3, in_quantity=AngularVelocity, out_quantity=Torque,
                     kp=0.6, ki=6.0))
    d.connect("ref.y", "pi.ref")
    d.connect("friction.w", "pi.meas")
    d.connect("pi.y", "t.tau")
    return d


@pytest.mark.parametrize("name", list(MODELS))
def test_steady_state_friction_curve_at_constant_velocity(name):
    for v in (0.03, 0.2, -0.1, -0.5):
        r = velocity_loop(MODELS[name](), v).simulate(3.0, step=1e-4, output_step=1e-3)
        steady = r.time > 2.0
        assert np.max(np.abs(r["friction.w"][steady] - v)) < 1e-3 * max(1, abs(v))
        measured = RATIO * np.mean(r["pi.y"][steady])
        assert measured == pytest.approx(expected(name, v), rel=5e-3, abs=5e-3), (name, v)


@pytest.mark.parametrize("name", list(MODELS))
def test_stiction_holds_below_breakaway_and_slips_above(name):
    model = MODELS[name]()
    breakaway = 9.0 if name in ("lugre", "paper_b") else abs(expected(name, 1e-9))
    for fraction, moves in ((0.8, False), (1.2, True)):
        d = Diagram("static")
        add_drive(d, MODELS[name]())
        d.add(Constant("u", fraction * breakaway / RATIO, quantity=Torque))
        d.connect("u.y", "t.tau")
        r = d.simulate(1.0, step=1e-4, output_step=1e-2)
        travel = np.max(np.abs(r["friction.phi"]))
        if moves:
            assert travel > 1e-3, name
        elif name == "lugre":
            # pre-sliding only: bristle-scale travel (Fs / sigma0 = 9e-5 rad) that stops; no creep
            assert travel < 10 * breakaway / 1e5
            late = r.time >= 0.5
            assert np.ptp(r["friction.phi"][late]) < 1e-9
        else:
            assert travel < 1e-12, name
    _ = model


@pytest.mark.parametrize("name", [n for n in MODELS if n != "lugre"])
def test_kinetic_friction_dissipates(name):
    import casadi as ca

    model = MODELS[name]()
    p = {prm.name: ca.DM(prm.default) for prm in model.parameters}
    for v in np.linspace(-2, 2, 81):
        if v == 0:
            continue
        F = float(model.kinetic(ca.DM(v), p, {"tau": ca.DM(30.0), "theta": ca.DM(0.3)}))
        assert F * v > 0


def test_lugre_dissipates_over_a_cycle():
    d = Diagram("lugre_cycle")
    add_drive(d, MODELS["lugre"]())
    from jointsim.components.sources import Sine

    d.add(Sine("u", amplitude=20.0 / RATIO, frequency=1.0, quantity=Torque))
    d.connect("u.y", "t.tau")
    r = d.simulate(3.0, step=1e-4, output_step=1e-4)
    work_in = np.sum(RATIO * r["u.y"][:-1] * np.diff(r["friction.phi"]))
    kinetic = 0.5 * B * r["friction.w"] ** 2
    assert work_in > kinetic[-1] - kinetic[0]  # the rest went into friction: it only dissipates


def test_paper_b_regressor_reproduces_the_friction():
    import casadi as ca

    fr = PaperBFriction(a0=6.0, a1=3.0, a2=12.0, H=0.6, v_s=0.0065, g1=0.002)
    p = {prm.name: ca.DM(prm.default) for prm in fr.parameters}
    ctx = {"tau": ca.DM(40.0), "theta": ca.DM(0.01)}
    Y = np.array(fr.regressor(ca.DM(0.3), p, ctx)).ravel()
    K = np.array([6.0, 3.0, 12.0, 0.6])
    assert Y @ K == pytest.approx(float(fr.kinetic(ca.DM(0.3), p, ctx)))
    assert Y[1] == pytest.approx((1 + 0.002 * 40) * np.exp(-((0.3 / 0.0065) ** 2)))


def test_friction_coefficient_count_is_checked():
    with pytest.raises(ModelError, match="needs 4 coefficients a, b, c, d; got 3"):
        Stribeck((1.0, 2.0, 3.0), (1.0, 2.0, 3.0, 4.0))


def test_three_segment_spring_curve():
    import casadi as ca

    s = JointSpring("s", curve="three_segment", K1=3e4, K2=5e4, K3=6e4, T1=10.0, T2=40.0, D=0.0)
    p = {k: ca.DM(v) for k, v in s.values.items()}

    def tau(delta):
        return float(elastic_torque(s.curve, ca.DM(delta), p))

    d1 = 10.0 / 3e4
    d2 = d1 + 30.0 / 5e4
    assert tau(d1) == pytest.approx(10.0) and tau(d2) == pytest.approx(40.0)
    assert (tau(d2 + 1e-4) - tau(d2)) / 1e-4 == pytest.approx(6e4)
    assert (tau(d1 / 2) - tau(0)) / (d1 / 2) == pytest.approx(3e4)
    assert tau(-d2) == pytest.approx(-40.0)
    with pytest.raises(ModelError, match="T2 must be larger than T1"):
        JointSpring("s", curve="three_segment", T1=50.0, T2=40.0)


def _kinetic(law, v, theta=0.0, values=None):
    import casadi as ca
    p = {prm.name: ca.DM(np.asarray(prm.default, float)) for prm in law.parameters}
    p |= {k: ca.DM(np.asarray(x, float)) for k, x in (values or {}).items()}
    return float(law.kinetic(ca.DM(v), p, {"tau": ca.DM(0.0), "theta": ca.DM(theta)}))


def test_curve_laws_take_the_drives_position_ripple_in_the_direction_of_motion():
    law = Stribeck((3.0, 40.0, 12.0, 6.0), (-3.5, -35.0, 11.0, -5.0)).with_ripple(0.5, RATIO, 2.0)
    quarter = np.pi / 2 / (2.0 * RATIO)  # sin(n N theta) = 1
    assert _kinetic(law, 0.1, quarter) == pytest.approx(expected("stribeck", 0.1) + 0.5)
    assert _kinetic(law, -0.1, quarter) == pytest.approx(expected("stribeck", -0.1) - 0.5)
    assert "fr_H" not in {p.name for p in Stribeck().with_ripple(0.0, RATIO).parameters}  # H = 0 adds nothing


@pytest.mark.parametrize("name", ["viscous", "cubic", "stribeck", "lugre", "paper_b"])
def test_a_level_shift_raises_the_kinetic_friction_in_both_directions(name):
    law = MODELS[name]()
    values = {prm.name: prm.default for prm in law.parameters}
    shifted = law.level_shift(values, 0.25)
    for v in (0.3, -0.3):
        assert _kinetic(law, v, values=shifted) - _kinetic(law, v) == pytest.approx(0.25 * np.sign(v), abs=1e-9)


def test_paper_a_drives_are_tab_2_as_printed_in_the_units_the_set_states():
    from jointsim.components import params
    from jointsim.components.physics.friction import from_params
    data = params.load("paper_a_drives")
    law = from_params(data["friction"], 0, data["joint"]["gear_ratio"])
    values = {prm.name: prm.default for prm in law.parameters}
    assert values["fr_pos"] == pytest.approx((-41.97 * 0.02, 1.88, 941.3 * 0.02, 62.72 * 0.02))  # paper A Tab. 2
    assert values["fr_neg"] == pytest.approx((10.87 * 0.02, -5.65, 961.7 * 0.02, -31.78 * 0.02))
    assert values["fr_H"] == pytest.approx(0.063)
    # Tab. 2's shape: friction rises from a + d at rest and the curve is concave (a < 0 for v > 0)
    speeds = np.linspace(0.01, 0.5, 50)
    T = np.array([_kinetic(law, v) for v in speeds])  # at theta = 0: no ripple
    assert np.all(np.diff(T) > 0) and np.all(np.diff(T, 2) < 1e-12)


def reversing_drive(step):
    """The drive with Coulomb friction (6 N.m) and a free output under a 1 Hz torque of 8 N.m: it comes to
    rest twice a period. One step of sliding friction changes its speed by 6 / B h = 3.2e-4 rad/s at 0.1 ms."""
    from jointsim.components.sources import Sine

    d = Diagram("reversing")
    add_drive(d, ViscousCoulomb(0.0, 6.0, 0.0, -6.0), energy=True)
    d.add(Sine("u", amplitude=8.0 / RATIO, frequency=1.0, quantity=Torque))
    d.connect("u.y", "t.tau")
    return d.simulate(2.0, step=step, output_step=step)


def test_a_drive_coming_to_rest_sticks_instead_of_chattering_at_the_step_rate():
    """A speed that sliding friction would take through zero within the step sticks (the run's step
    reaches the network as its parameter h), and stuck, the drive's speed is exactly zero: it rests
    instead of flipping friction's sign inside steps (a Karnopp band alone chattered through zero at
    ~1.2 kHz in the collision run), and the energy closes."""
    r = reversing_drive(1e-4)
    v = r["friction.w"]
    flips = int(np.sum(np.sign(v[1:]) * np.sign(v[:-1]) < 0))
    assert flips <= 8, flips  # two rests per period, two periods: no chatter
    assert np.mean(np.abs(v) < 1e-8) > 0.2  # at rest about 0.28 of the time (from each stop until 8 sin > 6 N.m)
    W = {"actuator": r["t.work_actuator"][-1], "friction": r["friction.work_friction"][-1]}
    stored = r["rotor.energy_stored"]
    assert abs(stored[-1] - stored[0] - W["actuator"] + W["friction"]) < 1e-9 * W["actuator"]  # was 2e-6


def test_a_drive_friction_whose_load_is_not_a_spring_of_its_network_is_refused_by_name():
    """The law's load torque is the flow of a compliant element beside it: a name that is not one is
    one line naming the element and its network's members."""
    d = add_drive(Diagram("loaded"), PaperBFriction())
    d._leaf_block("friction").load_element = "rotor"  # an inertia: its torque needs the accelerations
    d.add(Constant("u", 0.0, quantity=Torque))
    d.connect("u.y", "t.tau")
    with pytest.raises(ModelError, match=r"element friction: its load 'rotor' is not a spring or damper of its "
                                         r"network \(t, rotor, hd, friction\)"):
        d.simulate(0.01, step=1e-4)


def test_the_spring_torque_raises_the_breakaway_of_a_load_dependent_law():
    """Paper B Eq. 16's g(tau) = 1 + g1 |tau|: a drive holding a 100 N.m spring preload with 10 N.m
    more on it stays stuck under g1 = 0.02 (breakaway 6 + 3 (1 + 2) = 15 N.m) and breaks away with
    g1 = 0 (9 N.m)."""
    travel = {}
    for g1 in (0.02, 0.0):
        d = add_drive(Diagram("preloaded"), PaperBFriction(a0=6.0, a1=3.0, a2=0.0, H=0.0, v_s=0.02, g1=g1))
        d._leaf_block("friction").load_element = "spring"
        d.add(JointSpring("spring", K=1e4, D=0.0))
        d.add(rotational.Fixed("link"))
        d.connect("friction.flange_b", "spring.flange_b")
        d.connect("spring.flange_a", "link.flange")
        d.set("rotor.phi_start", RATIO * 0.01)  # 1e4 N.m/rad x 0.01 rad = 100 N.m in the spring
        d.add(Constant("u", 110.0 / RATIO, quantity=Torque))  # holds the preload and pushes 10 N.m more
        d.connect("u.y", "t.tau")
        r = d.simulate(0.2, step=1e-4)
        travel[g1] = float(np.max(np.abs(r["friction.phi"] - 0.01)))
    assert travel[0.02] < 1e-12 and travel[0.0] > 1e-5
