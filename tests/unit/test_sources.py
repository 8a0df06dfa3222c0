"""Every source evaluated alone at chosen times."""

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.components.ports import Torque
from jointsim.components.sources import Chirp, Constant, Ramp, Sine, Step, Table


def value(block, t):
    return np.asarray(block.model.out(t, [], [], block.parameter_vector)).ravel()


def test_constant_step_ramp_sine():
    assert value(Constant("c", 2.5), 3.0) == pytest.approx([2.5])
    assert value(Constant("c", [1.0, 2.0]), 0.0) == pytest.approx([1.0, 2.0])
    s = Step("s", t_step=0.5, before=-1.0, after=3.0, quantity=Torque)
    assert s.outputs_spec["y"].unit == "N.m"
    assert value(s, 0.49) == pytest.approx([-1.0]) and value(s, 0.5) == pytest.approx([3.0])
    r = Ramp("r", slope=2.0, t_start=1.0, offset=0.5)
    assert value(r, 0.5) == pytest.approx([0.5]) and value(r, 2.0) == pytest.approx([2.5])
    w = Sine("w", amplitude=2.0, frequency=0.25, phase=0.0, offset=1.0)
    assert value(w, 1.0) == pytest.approx([3.0])


def test_chirp_frequency_sweeps_linearly():
    c = Chirp("c", amplitude=1.0, f0=1.0, f1=3.0, duration=2.0)
    t = np.linspace(0, 2.0, 20001)
    y = np.array([value(c, ti)[0] for ti in t[::10]])
    # instantaneous phase derivative: f(t) = f0 + (f1 - f0) t / duration; count zero crossings
    crossings = np.sum(np.diff(np.sign(y)) != 0)
    expected_cycles = 1.0 * 2.0 + (3.0 - 1.0) * 2.0 / 2  # integral of f over [0, 2]
    assert abs(crossings - 2 * expected_cycles) <= 1


def test_table_interpolates_and_holds():
    tb = Table("tb", [0.0, 1.0, 3.0], [0.0, 2.0, -2.0])
    assert value(tb, 0.5) == pytest.approx([1.0])
    assert value(tb, 2.0) == pytest.approx([0.0])
    assert value(tb, 5.0) == pytest.approx([-2.0])
    with pytest.raises(ModelError, match="strictly increasing"):
        Table("bad", [0.0, 0.0], [1.0, 2.0])
