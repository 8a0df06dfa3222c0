"""Ports, parameters, states and feedthrough of single blocks."""

import numpy as np
import pytest

from components.basic import DiscretePI, FirstOrderLag, PDController, Rotor
from components.block import Block, ModelError, Parameter, symmetric_positive_definite
from components.physics import Inertia, SpringDamperToGround
from components.ports import Angle, FlangeSpec, Torque, Wrench


def test_quantities_carry_si_units_and_sizes():
    assert Torque.unit == "N.m" and Angle.unit == "rad"
    assert Torque(4).size == 4 and Torque(4).unit == "N.m"
    assert Wrench.size == 6


def test_flange_expands_into_causal_signal_ports():
    motion = {s.name: s.direction for s in FlangeSpec("f", "rotational", "motion").signal_ports()}
    force = {s.name: s.direction for s in FlangeSpec("f", "rotational", "force").signal_ports()}
    assert motion == {"f.phi": "out", "f.w": "out", "f.tau": "in"}
    assert force == {"f.phi": "in", "f.w": "in", "f.tau": "out"}
    trans = [s.name for s in FlangeSpec("g", "translational", "motion").signal_ports()]
    assert trans == ["g.s", "g.v", "g.f"]


def test_feedthrough_comes_from_the_jacobian_sparsity():
    assert PDController("pd").feedthrough() == {("ref", "tau"), ("phi", "tau"), ("w", "tau")}
    assert Rotor("r").feedthrough() == set()
    assert SpringDamperToGround("s", d=0.1).feedthrough() == {("flange.phi", "flange.tau"),
                                                              ("flange.w", "flange.tau")}
    assert SpringDamperToGround("s", d=0.0).feedthrough() == {("flange.phi", "flange.tau"),
                                                              ("flange.w", "flange.tau")}
    assert Inertia("j").feedthrough() == set()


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
    with pytest.raises(ModelError, match="must be an identifier"):
        Rotor("my.rotor")
    with pytest.raises(ModelError, match="sample_period must be >= 0"):
        PDController("pd", sample_period=-1.0)
    with pytest.raises(ModelError, match="offset must be in"):
        PDController("pd", sample_period=1e-3, sample_offset=2e-3)
