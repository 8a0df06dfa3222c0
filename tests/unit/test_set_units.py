"""Units the way engineers write them in --set (issue 19): SI prefixes, deg and rpm inside compound
units, and a hint when the brackets are missing."""

import math

import pytest
from jointsim.components.block import ModelError
from jointsim.systems.overrides import parse_set, to_si


@pytest.mark.parametrize("value, unit, expected, si", [
    (2.0, "g.m2", "kg.m2", 2e-3), (50.0, "mN.m/rad", "N.m/rad", 0.05), (1.0, "N.m.s/deg", "N.m.s/rad", 180 / math.pi),
    (60.0, "rpm", "rad/s", 2 * math.pi), (72.154, "kN.m/rad", "N.m/rad", 72154.0), (3.0, "ms", "s", 3e-3),
])
def test_compound_units_with_prefixes_convert(value, unit, expected, si):
    assert to_si(value, unit, expected, "--set x.y") == pytest.approx(si, rel=1e-12)


def test_a_wrong_dimension_and_a_unit_without_brackets_say_what_to_write():
    with pytest.raises(ModelError, match=r"unit \[N\] does not convert to the parameter's unit \[kg.m2\]"):
        to_si(1.0, "N", "kg.m2", "--set plant.J")
    with pytest.raises(ModelError, match=r"a unit goes in brackets: plant.J=0.02\[kg.m2\]"):
        parse_set("plant.J=0.02kg.m2")


def test_a_generic_source_takes_its_value_in_its_ports_unit():
    """Step.after was '(of y)' with no unit accepted; it takes the unit of the port it drives."""
    from jointsim.experiments import rotor_pd
    from jointsim.systems.overrides import parse_params

    d = rotor_pd.build()
    assert parse_params(d, ["ref.after=10[deg]"])["ref.after"] == pytest.approx(math.radians(10))
    with pytest.raises(ModelError, match=r"unit \[N.m\] does not convert to the parameter's unit \[rad\]"):
        parse_params(d, ["ref.after=1[N.m]"])
