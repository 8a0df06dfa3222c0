"""One value per FMI version (fmus.fmi_versions), shared by import and export: its names are the ones
the standard's binaries export and its modelDescription carries."""

import ctypes
import zipfile

import fmpy
import pytest
from fmpy.model_description import read_model_description
from jointsim.fmus.fmi_versions import FMI2, FMI3, VERSIONS


def test_each_version_names_its_calls_types_and_token():
    assert FMI2.step_calls == ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal") and FMI2.token == "guid"
    assert FMI3.step_calls == ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64") and FMI3.token == "instantiationToken"
    assert VERSIONS["3.0"] is VERSIONS[3] is FMI3
    assert FMI2.status_name(5) == "Pending" and FMI3.status_name(5) == "5"  # FMI 3 has no Pending


@pytest.mark.parametrize("version", [FMI2, FMI3])
def test_a_reference_fmu_of_each_version_exports_the_calls_and_carries_the_token(fmu_dir, tmp_path, version):
    path = fmu_dir / f"rotor_fmi{version.number}.fmu"
    md = read_model_description(str(path))
    assert md.fmiVersion == version.name and getattr(md, version.token)
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path)
    platform = fmpy.platform if version.number == 2 else fmpy.platform_tuple
    lib = ctypes.CDLL(str(next((tmp_path / "binaries" / platform).glob("*.so"))))
    for call in version.step_calls:
        assert hasattr(lib, call), call
