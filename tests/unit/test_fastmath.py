"""The polynomial sine and cosine used in the hottest model expressions, against numpy's."""

import casadi as ca
import numpy as np
from jointsim.components import fastmath


def _vectorised(expr_of, values):
    x = ca.SX.sym("x")
    return np.asarray(ca.Function("f", [x], [expr_of(x)]).map(values.size)(values)).ravel()


def test_sine_over_the_ripple_angles_of_a_harmonic_drive():
    x = np.concatenate([np.linspace(-2000.0, 2000.0, 200_001), np.pi * np.arange(-50, 51), [0.0, 1e-300]])
    err = np.abs(_vectorised(fastmath.sin, x) - np.sin(x))
    assert np.max(err) < 5e-13  # a ripple of 2 x 160 periods per link turn reaches ~2000 rad
    assert np.max(err[np.abs(x) < 10]) < 5e-14


def test_cosine_of_a_uniform_variate():
    u = np.linspace(0.0, 1.0, 100_001)
    assert np.max(np.abs(_vectorised(fastmath.cos_2pi, u) - np.cos(2 * np.pi * u))) < 1e-13
