"""Exported FMUs that any master loads (issue 17): a GUID per content, unique variable names, honest
capability flags, <SourceFiles>, only FMI symbols visible, the FMI call sequence enforced and the
parameter bounds of the blocks enforced at set."""

import shutil
import subprocess
import zipfile
from xml.etree import ElementTree

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from jointsim.components.physics import ForcePulse
from jointsim.experiments import rotor_pd
from jointsim.fmus.export import export_fmu
from jointsim.systems import Diagram


def guid_of(path):
    md = fmpy.read_model_description(str(path))
    return md.guid or md.instantiationToken


def test_guid_changes_with_parameters_and_names_and_not_otherwise(tmp_path):
    base = export_fmu(rotor_pd.build(), tmp_path / "a.fmu")
    same = export_fmu(rotor_pd.build(), tmp_path / "b.fmu")
    stiffer = export_fmu(rotor_pd.build(**{"pd.kp": 5.0}), tmp_path / "c.fmu")
    renamed = export_fmu(rotor_pd.build(), tmp_path / "d.fmu", model_name="other")
    fewer = export_fmu(rotor_pd.build(), tmp_path / "e.fmu", outputs=["plant.phi"])
    assert guid_of(base) == guid_of(same)  # deterministic
    assert len({guid_of(p) for p in (base, stiffer, renamed, fewer)}) == 4


def test_a_parameter_named_like_a_port_gets_a_unique_variable_name(tmp_path):
    d = Diagram("pulse")
    d.add(ForcePulse("pulse", t_start=0.1, duration=0.1))
    path = export_fmu(d, tmp_path / "pulse.fmu", step=1e-3)
    names = [v.name for v in fmpy.read_model_description(str(path)).modelVariables]
    assert len(names) == len(set(names))
    assert "pulse.wrench[2]" in names and "pulse.wrench_parameter[2]" in names
    assert fmpy.validation.validate_fmu(str(path)) == []


def test_capability_flags_source_files_and_visible_symbols(tmp_path):
    path = export_fmu(rotor_pd.build(), tmp_path / "r.fmu")
    md = fmpy.read_model_description(str(path))
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False  # whole hyperperiods only
    with zipfile.ZipFile(path) as zf:
        root = ElementTree.fromstring(zf.read("modelDescription.xml"))
        files = {f.get("name") for f in root.iterfind("CoSimulation/SourceFiles/File")}
        assert files == {"model.c", "fmi2_export.c", "fmi2_cs_unsupported.c"}
        assert {f"sources/{f}" for f in files} <= set(zf.namelist())
        so = next(n for n in zf.namelist() if n.endswith(".so"))
        zf.extract(so, tmp_path)
    if shutil.which("nm"):
        out = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / so)], capture_output=True, text=True)
        symbols = [line.split()[-1] for line in out.stdout.splitlines()]
        assert symbols and all(s.startswith("fmi2") for s in symbols), [s for s in symbols if not s.startswith("fmi")]


def slave(path, tmp_path, version=2):
    md = fmpy.read_model_description(str(path))
    cls = fmpy.fmi2.FMU2Slave if version == 2 else fmpy.fmi3.FMU3Slave
    kw = {"guid": md.guid} if version == 2 else {"guid": md.instantiationToken}
    fmu = cls(**kw, unzipDirectory=fmpy.extract(str(path), str(tmp_path / f"x{version}")),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.parametrize("version", [2, 3])
def test_the_call_sequence_is_enforced(tmp_path, version):
    path = export_fmu(rotor_pd.build(), tmp_path / f"r{version}.fmu", fmi_version=version)
    fmu, _ = slave(path, tmp_path, version)
    with pytest.raises(FMICallException):  # doStep before initialisation
        fmu.doStep(0.0, 1e-3)
    fmu.freeInstance()
    fmu, _ = slave(path, tmp_path / "again", version)
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-3)
    with pytest.raises(FMICallException):  # the FMU is at t = 1 ms, not 5 ms
        fmu.doStep(5e-3, 1e-3)
    fmu.freeInstance()


def test_parameter_bounds_are_in_the_xml_and_enforced_at_set(tmp_path):
    path = export_fmu(rotor_pd.build(), tmp_path / "r.fmu")
    md = fmpy.read_model_description(str(path))
    J = next(v for v in md.modelVariables if v.name == "plant.J")
    assert float(J.min) == 0.0  # Parameter(positive=True): min 0 in the XML, > 0 enforced
    fmu, vr = slave(path, tmp_path)
    with pytest.raises(FMICallException):
        fmu.setReal([vr["plant.J"]], [-0.01])  # ran until phi = -2e19 before
    fmu.freeInstance()
    fmu, vr = slave(path, tmp_path / "ok")
    fmu.setReal([vr["plant.J"]], [0.02])  # inside the bounds: accepted
    fmu.freeInstance()


def test_a_start_parameter_set_before_initialisation_moves_the_start_state(tmp_path):
    path = export_fmu(rotor_pd.build(), tmp_path / "r.fmu", outputs=["plant.phi"])
    fmu, vr = slave(path, tmp_path)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["plant.phi0"]], [0.3])
    fmu.exitInitializationMode()
    phi = [fmu.getReal([vr["plant.phi"]])[0]]
    for k in range(100):
        fmu.doStep(k * 1e-3, 1e-3)
        phi.append(fmu.getReal([vr["plant.phi"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    ours = rotor_pd.build().simulate(t_end=0.1, output_step=1e-3, params={"plant.phi0": 0.3})
    assert phi[0] == 0.3
    assert np.max(np.abs(np.array(phi) - ours["plant.phi"])) < 1e-12
