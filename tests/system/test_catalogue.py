"""The block catalogue (issue 19): generated from the code, so docs/blocks.md cannot drift, and the
commands a new user reaches for first."""

from pathlib import Path

from jointsim import catalogue
from jointsim.cli import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "blocks.md"


def test_docs_blocks_md_is_the_current_catalogue():
    """Regenerate with: jointsim blocks --markdown > docs/blocks.md"""
    assert DOC.read_text().rstrip("\n") == catalogue.markdown(catalogue.entries()).rstrip("\n")


def test_every_block_is_in_the_catalogue_with_units():
    names = {e.name for e in catalogue.entries()}
    assert {"Rotor", "HarmonicDrive", "TorsionalSpring", "FBCSIC", "AdaptiveJointController", "Manipulator"} <= names
    rotor = catalogue.entry(catalogue.block_classes()["Rotor"])
    assert ("in", "tau", "Torque", "N.m") in rotor.ports
    assert {p.name: p.unit for p in rotor.parameters}["J"] == "kg.m2"


def test_blocks_and_describe_commands(capsys):
    assert main(["blocks", "HarmonicDrive"]) == 0
    out = capsys.readouterr().out
    assert "flange out" in out and "ratio" in out and "(> 0)" in out
    assert main(["blocks", "HarmnicDrive"]) == 2
    assert "did you mean 'HarmonicDrive'" in capsys.readouterr().err
    assert main(["describe", "joint_torque"]) == 0
    out = capsys.readouterr().out
    assert "--set joint/spring.K=" in out and "[N.m/rad]" in out  # the names --set takes


def test_run_json_holds_what_is_needed_to_rerun(tmp_path, capsys):
    import json

    assert main(["run", "rotor_pd", "--t-end", "0.2", "--set", "pd.kp=3", "--method", "heun",
                 "--out", str(tmp_path / "r")]) == 0
    doc = json.loads((tmp_path / "r" / "run.json").read_text())
    assert doc["rerun"]["sets"] == ["pd.kp=3"] and doc["rerun"]["t_end"] == 0.2
    assert doc["rerun"]["method"] == "heun" and doc["rerun"]["step"] == 1e-4
    assert {"jointsim", "numpy", "casadi", "fmpy", "python"} <= set(doc["versions"])
