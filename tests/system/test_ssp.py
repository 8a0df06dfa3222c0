"""SSP files (issue 17): the SSD validates against the SSP 1.0 schema, carries units, communication
steps and parameter values, and our own SSPs re-import and run to the jointsim result."""

import os
import re
import warnings
import zipfile

import fmpy
import numpy as np
import pytest
from jointsim.experiments import joint_torque, rotor_pd
from jointsim.fmus.ssp import NS, base_unit, from_ssp, to_ssp
from lxml import etree

SCHEMA = os.path.join(os.path.dirname(fmpy.__file__), "ssp", "schema", "SystemStructureDescription.xsd")


def ssd_of(path):
    with zipfile.ZipFile(path) as zf:
        return zf.read("SystemStructure.ssd")


@pytest.fixture(scope="module")
def joint_ssp(tmp_path_factory):
    return to_ssp(joint_torque.build(), tmp_path_factory.mktemp("ssp") / "joint_torque.ssp")


def test_the_ssd_validates_and_carries_units_steps_and_parameters(joint_ssp):
    schema = etree.XMLSchema(etree.parse(SCHEMA))
    root = etree.fromstring(ssd_of(joint_ssp))
    assert schema.validate(root), schema.error_log
    units = {u.get("name"): u for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert units["N.m"].find("ssc:BaseUnit", NS).attrib == {"kg": "1", "m": "2", "s": "-2"}
    connector_units = {c.get("name"): c.find("ssc:Real", NS).get("unit") for c in root.iterfind(".//ssd:Connector", NS)}
    assert connector_units["tsens.tau_meas"] == "N.m"
    steps = {c.get("name"): float(c.find(".//osp:StepSizeHint", NS).get("value"))
             for c in root.iterfind(".//ssd:Component", NS)}
    assert steps["joint__tsens"] == pytest.approx(50e-6) and steps["ctrl"] == pytest.approx(50e-6)
    values = {p.get("name"): float(p.find("ssv:Real", NS).get("value"))
              for p in root.iterfind(".//ssv:Parameter", NS)}
    assert next(v for k, v in values.items() if k.endswith("spring.K")) == pytest.approx(72154.0)


def test_base_units_of_our_unit_strings():
    assert base_unit("N.m.s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert base_unit("m/s2") == {"m": 1, "s": -2}
    assert base_unit("N|N.m") is None and base_unit("1") is None and base_unit("furlong") is None


def test_our_ssp_reimports_with_its_input_defaults_and_steps_and_runs_to_the_jointsim_result(joint_ssp):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = from_ssp(joint_ssp)  # failed before: unconnected input(s)
        ours = joint_torque.build().simulate(t_end=0.1)
        again = back.simulate(t_end=0.1, step=back.scenario["step"])
    assert back.scenario["step"] == pytest.approx(50e-6)
    a, b = ours["joint.tau_meas"], again["joint__tsens.tsens.tau_meas"]
    # the stiff joint split across FMUs at 50 us: Gauss-Seidel's coupling error, 1.1 % at most
    assert np.max(np.abs(a - b)) < 0.015 * np.ptp(a)


def test_a_sampled_loop_reimports_bit_for_bit_and_its_parameter_values_bind(tmp_path):
    ssp = to_ssp(rotor_pd.build(), tmp_path / "rotor_pd.ssp")
    symbolic = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    back = from_ssp(ssp).simulate(t_end=2.0, step=1e-4, output_step=1e-3)
    assert np.max(np.abs(back["plant.plant.phi"] - symbolic["plant.phi"])) <= 1e-12
    # a parameter value edited in the SSD (not in the FMU) is the one that runs
    text = ssd_of(ssp).decode()
    text = re.sub(r'(<ssv:Parameter name="pd.kp"><ssv:Real value=")[^"]*', r"\g<1>5.0", text)
    edited = tmp_path / "edited.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(edited, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, text if item.filename == "SystemStructure.ssd" else zin.read(item))
    stiff = from_ssp(edited).simulate(t_end=2.0, step=1e-4, output_step=1e-3)
    expected = rotor_pd.build(**{"pd.kp": 5.0}).simulate(t_end=2.0, output_step=1e-3)
    assert np.max(np.abs(stiff["plant.plant.phi"] - expected["plant.phi"])) <= 1e-12
