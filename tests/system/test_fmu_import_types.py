"""FMUs with FMI 3 arrays and with integer and boolean variables import as typed ports (issue 17);
the FMUs are written in C here (fmus/c/reference_models.h) and checked against the exact answer."""

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.components.ports import Boolean, Dimensionless, Integer
from jointsim.components.sources import Constant
from jointsim.fmus import FMUBlock
from jointsim.fmus.reference_fmus import build_reference_fmu
from jointsim.systems import Diagram, SimulationError
from scipy.linalg import expm


@pytest.fixture(scope="module")
def typed_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("typed")
    build_reference_fmu("statespace", d, fmi_version=3)
    for version in (2, 3):
        build_reference_fmu("counter", d, fmi_version=version)
    return d


def test_fmi3_arrays_become_vector_ports_and_matrix_parameters(typed_dir):
    A = (0.0, 1.0, -9.0, -0.6)  # set through the block: a 2 x 2 parameter, row major
    ss = FMUBlock("ss", typed_dir / "statespace_fmi3.fmu", A=A)
    assert ss.inputs["u"].size == 2 and ss.outputs_spec["y"].size == 2
    assert dict((p.name, p.default) for p in ss.parameters)["B"] == (0.0, 0.0, 1.0, 0.5)
    d = Diagram("ss")
    d.add(ss)
    d.add(Constant("u", (1.0, 0.0)))
    d.connect("u.y", "ss.u")
    r = d.simulate(t_end=1.0, step=1e-3)
    Am, Bm = np.reshape(A, (2, 2)), np.reshape((0.0, 0.0, 1.0, 0.5), (2, 2))
    x0, u = np.array([0.1, 0.0]), np.array([1.0, 0.0])
    exact = [expm(Am * t) @ x0 + np.linalg.solve(Am, (expm(Am * t) - np.eye(2)) @ Bm @ u) for t in r.time]
    assert np.max(np.abs(r["ss.y"] - np.array(exact))) < 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_integer_and_boolean_variables_are_typed_ports(typed_dir, version):
    counter = FMUBlock("c", typed_dir / f"counter_fmi{version}.fmu", limit=7)
    assert counter.inputs["enable"].quantity.name == Boolean.name
    assert counter.inputs["increment"].quantity.name == Integer.name
    assert counter.outputs_spec["count"].quantity.name == Integer.name
    d = Diagram("count")
    d.add(counter)
    d.add(Constant("en", 1.0, quantity=Boolean))
    d.add(Constant("inc", 2.0, quantity=Integer))
    d.connect("en.y", "c.enable")
    d.connect("inc.y", "c.increment")
    r = d.simulate(t_end=0.006, step=1e-3)
    assert r["c.count"].ravel().tolist() == [0, 2, 4, 6, 7, 7, 7]  # saturates at the set limit
    assert r["c.saturated"].ravel().tolist() == [0, 0, 0, 0, 1, 1, 1]


def test_a_fraction_into_an_integer_input_and_a_boolean_into_a_real_port_are_refused(typed_dir):
    d = Diagram("bad")
    d.add(FMUBlock("c", typed_dir / "counter_fmi2.fmu"))
    d.add(Constant("en", 1.0, quantity=Boolean))
    d.add(Constant("inc", 2.5, quantity=Integer))
    d.connect("en.y", "c.enable")
    d.connect("inc.y", "c.increment")
    with pytest.raises(SimulationError, match="increment take whole numbers, got \\[2.5\\]"):
        d.simulate(t_end=0.01, step=1e-3)
    d = Diagram("typed")
    d.add(FMUBlock("c", typed_dir / "counter_fmi3.fmu"))
    d.add(Constant("x", 1.0, quantity=Dimensionless))
    with pytest.raises(ModelError, match="enable"):
        d.connect("x.y", "c.enable")
