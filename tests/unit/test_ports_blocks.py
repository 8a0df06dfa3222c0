"""Ports, parameters, states and feedthrough of single blocks."""

import casadi as ca
import numpy as np
import pytest
from jointsim.components import rotational
from jointsim.components.basic import DiscretePI, FirstOrderLag, PDController, Rotor
from jointsim.components.block import Block, ModelError, Parameter, symmetric_positive_definite
from jointsim.components.physics import Manipulator
from jointsim.components.ports import Angle, Torque, Wrench


def test_quantities_carry_si_units_and_sizes():
    assert Torque.unit == "N.m" and Angle.unit == "rad"
    assert Torque(4).size == 4 and Torque(4).unit == "N.m"
    assert Wrench.size == 6


def test_an_element_has_flanges_and_no_signal_ports_for_them_and_the_arm_has_joint_signals():
    """A flange is a network connector: its variables are the network's, not ports of the element;
    the rigid arm gives each joint's angle and speed and takes its torque as signals."""
    inertia = rotational.Inertia("j")
    assert set(inertia.flanges) == {"flange_a", "flange_b"} and not inertia.inputs
    arm = Manipulator.from_params("sooss_4dof")
    assert arm.joint_signals[0] == ("j1.phi", "j1.w", "j1.tau")
    assert arm.outputs_spec["j1.phi"].direction == "out" and arm.inputs["j1.tau"].default == (0.0,)


def test_feedthrough_comes_from_the_jacobian_sparsity():
    assert PDController("pd").feedthrough() == {("ref", "tau"), ("phi", "tau"), ("w", "tau")}
    assert Rotor("r").feedthrough() == set()
    arm = Manipulator.from_params("sooss_4dof")
    assert not any(out in ("j1.phi", "j1.w") for _inp, out in arm.feedthrough())  # its motion is state


def test_block_equations_evaluate_numerically():
    r = Rotor("r", J=2.0, c=0.5, k=3.0)
    m = r.model
    dx = np.asarray(m.dyn(0.0, [0.1, 0.2], [1.0], r.parameter_vector)).ravel()
    assert dx == pytest.approx([0.2, (1.0 - 0.5 * 0.2 - 3.0 * 0.1) / 2.0])
    y = np.asarray(m.out(0.0, [0.1, 0.2], [1.0], r.parameter_vector)).ravel()
    assert y == pytest.approx([0.1, 0.2])


def test_discrete_block_update_and_output():
    pi = DiscretePI("pi", sample_period=1e-3, kp=2.0, ki=10.0)
    m = pi.model
    assert pi.is_discrete
    assert float(m.out(0, [0.5], [1.0, 0.25], pi.parameter_vector)) == pytest.approx(2 * 0.75 + 10 * 0.5)
    assert float(m.dyn(0, [0.5], [1.0, 0.25], pi.parameter_vector)) == pytest.approx(0.5 + 1e-3 * 0.75)


@pytest.mark.parametrize("kwargs, message", [
    (dict(J=0.0), "parameter r.J [kg.m2]: must be > 0"),
    (dict(J=-1.0), "must be > 0"),
    (dict(c=-0.1), "parameter r.c [N.m.s/rad]: must be >= 0"),
    (dict(J=[1, 2]), "expected shape scalar"),
    (dict(J="heavy"), "expected a number"),
    (dict(J=float("nan")), "must be finite"),
    (dict(Jx=1.0), "has no parameter 'Jx' (did you mean 'J'?)"),
])
def test_bad_parameters_are_refused_with_their_name(kwargs, message):
    with pytest.raises(ModelError) as err:
        Rotor("r", **kwargs)
    assert message in str(err.value)


def test_set_parameter_validates_and_moves_the_start_state():
    r = Rotor("r")
    r.set_parameter("phi0", 0.3)
    assert r.state_start() == pytest.approx([0.3, 0.0])
    with pytest.raises(ModelError, match="must be > 0"):
        r.set_parameter("J", 0)


def test_matrix_parameter_check():
    assert symmetric_positive_definite(np.eye(3)) is None
    assert "symmetric" in symmetric_positive_definite(np.array([[1.0, 2.0], [0.0, 1.0]]))
    assert "positive definite" in symmetric_positive_definite(-np.eye(2))

    class Impedance(Block):
        parameters = (Parameter("K", np.eye(2).tolist(), "N/m", check=symmetric_positive_definite),)

    assert Impedance("imp").values["K"].shape == (2, 2)
    with pytest.raises(ModelError, match="imp.K .*positive definite"):
        Impedance("imp", K=[[1.0, 0.0], [0.0, -1.0]])


def test_sampled_block_with_continuous_states_is_refused():
    lag = FirstOrderLag("lag", sample_period=1e-3)
    with pytest.raises(ModelError, match="continuous states but a sample period"):
        _ = lag.model


def test_undeclared_output_is_refused():
    class Bad(Block):
        def declare(self):
            self.add_output("y", Torque)

        def outputs(self, t, x, u, p):
            return {"yy": 1.0}

    with pytest.raises(ModelError, match="returned output 'yy' that is not declared .*did you mean 'y'"):
        _ = Bad("bad").model


def test_bad_block_names_and_sample_periods():
    for bad in ("my.rotor", "plant_", "_plant", "a__b", "plant\n", "1plant", ""):
        with pytest.raises(ModelError, match="must start with a letter and hold letters, digits and single"):
            Rotor(bad)  # each once became a CasADi traceback at the first run, or passed ('$' before '\n')
    assert Rotor("plant_2").name == "plant_2"
    with pytest.raises(ModelError, match="sample_period must be >= 0"):
        PDController("pd", sample_period=-1.0)
    with pytest.raises(ModelError, match="offset must be in"):
        PDController("pd", sample_period=1e-3, sample_offset=2e-3)


class Thermostat(Block):
    """x' = +1 below the set point, -1 at or above it: a switching law declared as a mode."""

    parameters = (Parameter("set_point", 0.5, "1", "switching level"),)

    def declare(self) -> None:
        self.add_output("x", None)
        self.add_state("x", None, start=0.45)

    def outputs(self, t, x, u, p):
        return {"x": x["x"]}

    def derivatives(self, t, x, u, p):
        below = self.mode("below", x["x"] < p["set_point"])
        return {"x": ca.if_else(below, 1.0, -1.0)}


def test_a_mode_is_decided_at_the_step_start_and_kept_through_the_rk4_stages():
    from jointsim.systems import Diagram

    d = Diagram("thermo")
    d.add(Thermostat("th"))
    for engine in ("compiled", "stepwise"):
        r = d.simulate(0.1, step=0.1, engine=engine)
        # from 0.45 below the set point: every stage climbs at +1 (blending the stages that straddle
        # 0.5 would give 0.45 + 0.1 (1 - 2 + 2 - 1) / 6 = 0.45)
        assert r["th.x"][-1] == pytest.approx(0.55, abs=1e-12), engine
    model = Thermostat("probe").model  # evaluated at one point, the mode is the condition there
    assert float(model.dyn(0, 0.6, [], [0.5])) == -1.0 and float(model.dyn(0, 0.4, [], [0.5])) == 1.0
    assert float(model.modes(0, 0.4, [], [0.5])) == 1.0


def test_mode_declarations_are_checked():
    class Twice(Thermostat):
        def derivatives(self, t, x, u, p):
            self.mode("below", x["x"] < 0.5)
            return {"x": self.mode("below", x["x"] < 0.2)}

    class Nested(Thermostat):
        def derivatives(self, t, x, u, p):
            first = self.mode("first", x["x"] < 0.5)
            return {"x": self.mode("second", first * x["x"] < 0.2)}

    with pytest.raises(ModelError, match="mode 'below' declared twice"):
        _ = Twice("t").model
    with pytest.raises(ModelError, match="uses another mode"):
        _ = Nested("n").model
