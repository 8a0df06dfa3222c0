"""Parameter sets derived from another with [meta] base: sections replace the base's whole; a cycle is
refused naming the files."""

import pytest
from jointsim.components import params
from jointsim.components.block import ModelError


def test_a_derived_set_replaces_the_sections_it_gives_and_keeps_the_others(tmp_path):
    own = tmp_path / "my_arm.toml"
    own.write_text('[meta]\nname = "my_arm"\nbase = "sooss_4dof"\n\n[friction]\nmodel = "viscous"\n'
                   'coulomb_Nm = 2.0\nviscous_Nms_per_rad = 3.0\n')
    derived, base = params.load(own), params.load("sooss_4dof")
    assert derived["friction"] == {"model": "viscous", "coulomb_Nm": 2.0, "viscous_Nms_per_rad": 3.0}
    assert derived["arm"] == base["arm"] and derived["joint"] == base["joint"]
    assert derived["meta"]["file"] == str(own) and derived["meta"]["name"] == "my_arm"


def test_a_base_cycle_is_refused_naming_the_files(tmp_path):
    (tmp_path / "a.toml").write_text('[meta]\nbase = "b"\n')
    (tmp_path / "b.toml").write_text('[meta]\nbase = "a"\n')
    with pytest.raises(ModelError, match=r"base forms a cycle .*a\.toml -> .*b\.toml -> .*a\.toml"):
        params.load(tmp_path / "a.toml")


def test_an_unknown_base_names_it(tmp_path):
    (tmp_path / "x.toml").write_text('[meta]\nbase = "sooss_4dfo"\n')
    with pytest.raises(ModelError, match="parameter set 'sooss_4dfo' not found.*sooss_4dof"):
        params.load(tmp_path / "x.toml")
