"""Every validation error of a diagram, provoked and its message checked."""

import pytest
from jointsim.components import rotational, translational
from jointsim.components.basic import DiscretePI, FirstOrderLag, Gain, PDController, Rotor
from jointsim.components.block import ModelError
from jointsim.components.ports import Angle
from jointsim.components.sources import Step
from jointsim.systems import Diagram


def rotor_loop() -> Diagram:
    d = Diagram("loop")
    d.add(Rotor("plant"))
    d.add(PDController("pd"))
    d.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    return d


def wired_rotor_loop() -> Diagram:
    d = rotor_loop()
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.connect("ref.y", "pd.ref")
    return d


def test_unit_mismatch_names_both_ends_and_units():
    d = rotor_loop()
    with pytest.raises(ModelError) as err:
        d.connect("plant.phi", "pd.w")
    msg = str(err.value)
    assert "pd.w [rad/s] <- plant.phi [rad]" in msg and "unit mismatch" in msg


def test_direction_errors():
    d = rotor_loop()
    with pytest.raises(ModelError, match="both are outputs"):
        d.connect("plant.phi", "ref.y")
    with pytest.raises(ModelError, match="both are inputs"):
        d.connect("plant.tau", "pd.phi")


def test_input_driven_twice():
    d = rotor_loop()
    d.connect("plant.phi", "pd.phi")
    with pytest.raises(ModelError, match="input pd.phi is driven twice: by plant.phi and by ref.y"):
        d.connect("ref.y", "pd.phi")


def test_unconnected_input_is_reported_with_its_unit():
    d = rotor_loop()
    d.connect("plant.phi", "pd.phi")
    d.connect("pd.tau", "plant.tau")
    with pytest.raises(ModelError, match=r"unconnected input\(s\): pd.w \[rad/s\]"):
        d.plan(step=1e-3)


def test_unknown_names_get_suggestions():
    d = rotor_loop()
    with pytest.raises(ModelError, match="no block 'plnt' \\(did you mean 'plant'\\?\\)"):
        d.connect("plnt.phi", "pd.phi")
    with pytest.raises(ModelError, match="no port 'ph' \\(did you mean 'phi'\\?\\)"):
        d.connect("plant.ph", "pd.phi")
    with pytest.raises(ModelError, match="no parameter 'kpp' \\(did you mean 'kp'\\?\\)"):
        d.set("pd.kpp", 1.0)


def test_size_mismatch():
    from jointsim.components.sources import Constant

    d = Diagram("sizes")
    d.add(Constant("c", [1.0, 2.0]))
    d.add(Gain("g"))
    with pytest.raises(ModelError, match="size mismatch: g.u .* <- c.y"):
        d.connect("c.y", "g.u")


def test_algebraic_loop_is_reported_port_by_port():
    d = Diagram("alg")
    d.add(Gain("a", k=0.5))
    d.add(Gain("b", k=0.5))
    d.connect("a.y", "b.u")
    d.connect("b.y", "a.u")
    with pytest.raises(ModelError) as err:
        d.plan(step=1e-3)
    msg = str(err.value)
    assert msg.startswith("algebraic loop:")
    assert "a.y -> b.u => b.y" in msg and "b.y -> a.u => a.y" in msg


def test_no_false_loop_through_a_state():
    d = wired_rotor_loop()
    assert d.plan(step=1e-3).order.index("plant") < d.plan(step=1e-3).order.index("pd")


def test_sample_periods_must_be_multiples_of_the_base_step():
    d = Diagram("rates")
    d.add(Rotor("plant"))
    d.add(DiscretePI("pi", sample_period=2.5e-4, in_quantity=Angle, out_quantity=None))
    d.connect("plant.phi", "pi.meas")
    with pytest.warns(UserWarning, match="declares no unit"):
        d.connect("pi.y", "plant.tau")
    with pytest.raises(ModelError, match="pi: sample period 0.00025 s is not an integer multiple of the base step"):
        d.plan(step=1e-4)  # 2.5 steps
    with pytest.raises(ModelError, match="step 0.001 s is larger than the fastest sample period \\(pi: 0.00025 s\\)"):
        d.plan(step=1e-3)
    assert d.plan().step == pytest.approx(2.5e-4)  # default: the fastest period


def test_t_end_must_be_positive():
    d = wired_rotor_loop()
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ModelError, match="t_end must be a positive number of seconds"):
            d.simulate(bad, step=1e-3)
    with pytest.raises(ModelError, match="step must be a positive number"):
        d.simulate(1.0, step=0.0)


def test_flanges_join_any_flange_of_their_kind_and_nothing_else():
    """One way to connect physical things: flanges into network nodes (two inertias directly too);
    a flange to a signal port or to a flange of the other domain is refused, naming both ends."""
    d = Diagram("mech")
    d.add(rotational.Inertia("j1"))
    d.add(rotational.Inertia("j2"))
    d.add(rotational.AngleSensor("s"))
    d.add(translational.Mass("m"))
    d.connect("j1.flange_b", "j2.flange_a")  # two inertias: one rigid body, no causality to choose
    with pytest.raises(ModelError, match="a flange connects only to a flange"):
        d.connect("j1.flange_a", "s.phi")
    with pytest.raises(ModelError, match=r"cannot connect j1.flange_a \(rotational\) to m.flange_a \(translational\)"):
        d.connect("j1.flange_a", "m.flange_a")
    d.connect("s.flange", "j1.flange_a")
    assert d.acausal == [(("j1", "flange_b"), ("j2", "flange_a")), (("s", "flange"), ("j1", "flange_a"))]


def test_subsystem_exports_and_connection_table():
    inner = Diagram("axis")
    inner.add(Rotor("plant"))
    inner.add(PDController("pd"))
    inner.connect("plant.phi", "pd.phi")
    inner.connect("plant.w", "pd.w")
    inner.connect("pd.tau", "plant.tau")
    inner.export("ref", "pd.ref")
    inner.export("angle", "plant.phi")
    top = Diagram("top")
    top.add(inner)
    top.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    top.add(FirstOrderLag("filt", quantity=Angle))
    top.connect("ref.y", "axis.ref")
    top.connect("axis.angle", "filt.u")
    with pytest.raises(ModelError, match="exports no port 'angel' \\(did you mean 'angle'\\?\\)"):
        top.connect("axis.angel", "filt.u")
    table = top.connection_table()
    assert "axis/pd.ref" in table and "ref.y" in table
    r = top.simulate(4.0, step=1e-3)
    assert r["axis.angle"][-1] == pytest.approx(r["axis/plant.phi"][-1])
    assert r["axis.angle"][-1] == pytest.approx(2.0 / 3.0, rel=1e-3)  # kp / (kp + k)
    top.set("axis/pd.kp", 4.0)
    assert top.simulate(4.0, step=1e-3)["axis.angle"][-1] == pytest.approx(0.8, rel=1e-3)


def test_unknown_engine_method_and_coupling():
    d = wired_rotor_loop()
    with pytest.raises(ModelError, match="unknown engine 'fast'"):
        d.simulate(1.0, step=1e-3, engine="fast")
    with pytest.raises(ModelError, match="unknown integration method 'rk45'"):
        d.simulate(1.0, step=1e-3, method="rk45")
    with pytest.raises(ModelError, match="unknown coupling"):
        d.simulate(1.0, step=1e-3, coupling="newton")
    with pytest.raises(ModelError, match="whole number of base periods"):
        d.simulate(1.00005, step=1e-3)
