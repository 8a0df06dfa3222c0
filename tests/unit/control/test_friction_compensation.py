"""FrictionCompensation never exceeds what was identified: the effective friction (drive friction
minus compensation) stays dissipative over the whole speed range (issue 15)."""

import casadi as ca
import numpy as np
import pytest
from jointsim.components import params as param_sets
from jointsim.components.control.impedance import FrictionCompensation
from jointsim.components.physics.friction import from_params
from jointsim.experiments import impact

SPEEDS = np.concatenate([np.logspace(-6, 0, 600)])


def compensation(block):
    v = ca.SX.sym("v", block.n)
    p = {prm.name: ca.DM(block.values[prm.name]) for prm in block.parameters}
    f = ca.Function("fc", [v], [block.outputs(0, {}, {"dtheta": v}, p)["tau_fc"]])
    return lambda speeds: np.array(f(np.tile(speeds, (block.n, 1)))).T  # (len(speeds), n)


def drive_friction(joint, speeds):
    """The plant's kinetic friction averaged over position (the ripple H sin(.) has zero mean: it
    is a position-dependent torque, not dissipation), at zero load (the smallest friction)."""
    data = param_sets.load("sooss_4dof")
    model = from_params(data["friction"], joint, float(data["joint"]["gear_ratio"]))
    p = {prm.name: ca.DM(prm.default) for prm in model.parameters}
    ctx = {"tau": ca.DM(0.0), "theta": ca.DM(0.0)}
    return np.array([float(model.kinetic(ca.DM(v), p, ctx)) for v in speeds])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_effective_friction_stays_dissipative_at_every_speed(sign):
    pos, neg, v_min = impact.ideal_identification("sooss_4dof")
    comp = compensation(FrictionCompensation("fc", 4, pos, neg, v_min))(sign * SPEEDS)
    for j in range(4):
        effective = sign * (drive_friction(j, sign * SPEEDS) - comp[:, j])
        assert effective.min() >= 0.0, (j, SPEEDS[np.argmin(effective)], effective.min())
        assert np.all(sign * comp[:, j] >= 0)  # never pushes against the motion's friction sign


def test_below_the_identified_range_the_level_is_held_and_faded_to_zero():
    pos, neg, v_min = impact.ideal_identification("sooss_4dof")
    block = FrictionCompensation("fc", 4, pos, neg, v_min)
    f = compensation(block)
    at_min = f(np.array([v_min[0]]))[0, 0]
    below = f(np.array([0.5 * v_min[0], 0.25 * v_min[0]]))[:, 0]
    assert below == pytest.approx([at_min, at_min])  # held (the band is 2 mrad/s, below v_min / 4)
    assert f(np.array([1e-4]))[0, 0] == pytest.approx(at_min * 1e-4 / 2e-3)  # faded in the band
    assert f(np.array([0.0]))[0, 0] == 0.0
    # the case: 42.5 N.m for 3.6 N.m of friction at 2 mrad/s on joint 3
    assert f(np.array([2e-3]))[0, 2] < drive_friction(2, [2e-3])[0]


def test_an_extrapolated_fit_would_not_be_dissipative():
    """The check has teeth: the coefficients of a free fit (a + d = 116 N.m, issue 15) used
    without the held range feed energy in between 2 and 8.7 mrad/s."""
    free = [[110.34, 619.64, 12.0, 6.0]] * 4
    block = FrictionCompensation("fc", 4, free, [[-x for x in r[:2]] + [r[2], -r[3]] for r in free], 0.0)
    comp = compensation(block)(SPEEDS)
    assert np.min(drive_friction(0, SPEEDS) - comp[:, 0]) < -10.0
