"""The friction rig experiment (experiments/friction_rig.py): the friction it measures at steady
speed is the drive's own law, in both directions, and an unsettled run reports none."""

import math

import pytest
from jointsim.components.block import ModelError
from jointsim.experiments.registry import SYSTEMS, load


@pytest.mark.parametrize("velocity_deg", [10.0, -4.0])
def test_the_rig_measures_the_drives_friction_law(velocity_deg):
    exp = load("friction_rig")
    d = exp.build(joint=2, velocity_deg=velocity_deg)
    m = exp.metrics(d.simulate(), d)
    assert m["speed_settled"], m["speed_reason"]
    assert math.copysign(1.0, m["friction_nm"]) == math.copysign(1.0, velocity_deg)
    assert abs(m["gap_nm"]) < 0.01 * abs(m["law_friction_nm"])  # sensor noise and ripple average out


def test_an_unsettled_run_reports_no_friction():
    exp = load("friction_rig")
    d = exp.build(velocity_deg=10.0)
    m = exp.metrics(d.simulate(t_end=0.75), d)  # stopped while the speed still rises from the ramp
    assert not m["speed_settled"] and math.isnan(m["friction_nm"]) and m["speed_reason"]


def test_it_is_registered_and_refuses_a_joint_the_arm_lacks():
    assert "friction_rig" in SYSTEMS
    with pytest.raises(ModelError, match="joint 5 is not one of 1..4"):
        load("friction_rig").build(joint=5)
