"""FMUs exported from our diagrams, checked with fmpy (validation, simulation, state) and re-imported."""

import shutil
import subprocess
import zipfile

import fmpy
import fmpy.fmi2
import fmpy.validation
import numpy as np
import pytest
from jointsim.experiments import impact, joint_torque, rotor_pd
from jointsim.fmus import FMUBlock
from jointsim.fmus.export import export_fmu
from jointsim.fmus.ssp import from_ssp
from jointsim.systems import Diagram

from jointsim.cli import main

SIGNALS = ["plant.phi", "plant.w", "pd.tau"]


@pytest.fixture(scope="module")
def rotor_fmu(tmp_path_factory):
    return export_fmu(rotor_pd.build(), tmp_path_factory.mktemp("exp") / "rotor_pd.fmu", outputs=SIGNALS)


def test_exported_fmu_validates_and_reproduces_the_run(rotor_fmu):
    assert fmpy.validation.validate_fmu(str(rotor_fmu)) == []
    r = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    res = fmpy.simulate_fmu(str(rotor_fmu), stop_time=2.0, step_size=1e-3, output_interval=1e-3, output=SIGNALS)
    for name in SIGNALS:
        assert np.max(np.abs(res[name] - r[name])) <= 1e-8
    md = fmpy.read_model_description(str(rotor_fmu))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["plant.phi"] == "rad" and units["pd.tau"] == "N.m" and units["plant.J"] == "kg.m2"
    assert units["ref.before"] is None  # "(of y)" is a placeholder, not a unit to declare
    assert float(md.defaultExperiment.stopTime) == pytest.approx(2.0)
    assert md.coSimulation.canGetAndSetFMUstate


def test_reimported_as_an_fmublock_gives_the_same_result(rotor_fmu):
    d = Diagram("again")
    d.add(FMUBlock("rotor", rotor_fmu))
    again = d.simulate(t_end=2.0, step=1e-3)
    r = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    assert np.max(np.abs(again["rotor.plant.phi"] - r["plant.phi"])) <= 1e-8


def test_fmu_state_save_and_restore_is_exact(rotor_fmu, tmp_path):
    md = fmpy.read_model_description(str(rotor_fmu))
    unzipped = fmpy.extract(str(rotor_fmu), str(tmp_path / "x"))
    vr = [v.valueReference for v in md.modelVariables if v.name == "plant.phi"]
    fmu = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    def run(t0, seconds):
        out = []
        for k in range(int(round(seconds / 1e-3))):
            fmu.doStep(t0 + k * 1e-3, 1e-3)
            out.append(fmu.getReal(vr)[0])
        return np.array(out)

    run(0.0, 1.0)
    state = fmu.getFMUstate()
    first = run(1.0, 1.0)
    fmu.setFMUstate(state)
    second = run(1.0, 1.0)
    fmu.freeFMUstate(state)
    assert np.array_equal(first, second) and np.ptp(first) > 0
    other = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
    other.instantiate()  # a second instance in the same process is independent
    other.setupExperiment(startTime=0.0)
    other.enterInitializationMode()
    other.exitInitializationMode()
    assert other.getReal(vr)[0] == 0.0 and fmu.getReal(vr)[0] != 0.0
    other.terminate()
    other.freeInstance()
    fmu.terminate()
    fmu.freeInstance()


def test_binary_needs_only_libc_and_libm(rotor_fmu, tmp_path):
    with zipfile.ZipFile(rotor_fmu) as zf:
        names = zf.namelist()
        so = next(n for n in names if n.startswith("binaries/") and n.endswith(".so"))
        zf.extract(so, tmp_path)
    assert "sources/model.c" in names and "sources/fmi2_export.c" in names
    if shutil.which("ldd"):
        libs = subprocess.run(["ldd", str(tmp_path / so)], capture_output=True, text=True).stdout
        assert "python" not in libs.lower() and "casadi" not in libs.lower()


def test_the_shipped_sources_rebuild_the_same_fmu(rotor_fmu, tmp_path):
    """sources/ alone (plus the FMI headers) must compile into a binary that runs exactly like ours."""
    with zipfile.ZipFile(rotor_fmu) as zf:
        names = zf.namelist()
        zf.extractall(tmp_path / "unz")
    so = next(n for n in names if n.startswith("binaries/") and n.endswith(".so"))
    c_files = sorted(str(p) for p in (tmp_path / "unz" / "sources").glob("*.c"))
    headers = f"-I{fmpy.__path__[0]}/c-code"
    proc = subprocess.run(["gcc", "-shared", "-fPIC", "-O1", headers, *c_files, "-o", str(tmp_path / "unz" / so),
                           "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for n in names:
            zf.write(tmp_path / "unz" / n, n)
    a, b = (fmpy.simulate_fmu(str(f), stop_time=0.2, output=SIGNALS) for f in (rotor_fmu, rebuilt))
    assert all(np.array_equal(a[s], b[s]) for s in SIGNALS)


def test_inputs_stay_inputs_and_act(tmp_path):
    """An element's input opened as the FMU's (the torque on the link, inside the joint's network)."""
    path = export_fmu(joint_torque.build(), tmp_path / "jt.fmu", outputs=["link.phi"], inputs=["load.tau"])
    md = fmpy.read_model_description(str(path))
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["load.tau"]
    free = fmpy.simulate_fmu(str(path), stop_time=0.1, step_size=50e-6, output=["link.phi"])
    pushed = fmpy.simulate_fmu(str(path), stop_time=0.1, step_size=50e-6, output=["link.phi"],
                               start_values={"load.tau": 10.0})
    assert abs(pushed["link.phi"][-1] - free["link.phi"][-1]) > 1e-3


def test_exported_impact_run_reproduces_jointsim(tmp_path, capsys):
    out = tmp_path / "impact.fmu"
    assert main(["export", "impact", "--scheme", "fb-js-ic", "--out", str(out)]) == 0
    r = impact.build("fb-js-ic", True).simulate()
    res = fmpy.simulate_fmu(str(out), stop_time=float(r.time[-1]), step_size=1e-3, output_interval=1e-3,
                            output=["arm.tool_pos[2]", "surface.force_n"])
    assert np.max(np.abs(res["arm.tool_pos[2]"] - r["arm.tool_pos"][:, 2])) <= 1e-8
    assert np.max(np.abs(res["surface.force_n"] - r["surface.force_n"])) <= 1e-8
    assert fmpy.validation.validate_fmu(str(out)) == []


def test_crafted_archives_are_refused_and_nothing_escapes(rotor_fmu, tmp_path):
    from jointsim.fmus import FMUError

    evil = tmp_path / "evil.fmu"
    with zipfile.ZipFile(rotor_fmu) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr("../escaped.txt", "should never be written")
    with pytest.raises(FMUError, match="unsafe member path '../escaped.txt'"):
        FMUBlock("x", evil)
    absolute = tmp_path / "abs.fmu"
    with zipfile.ZipFile(rotor_fmu) as src, zipfile.ZipFile(absolute, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr("/tmp/escaped_abs.txt", "never")
    with pytest.raises(FMUError, match="unsafe member path"):
        FMUBlock("x", absolute)
    nobin = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(rotor_fmu) as src, zipfile.ZipFile(nobin, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(FMUError, match="no binary for this platform"):
        FMUBlock("x", nobin)
    truncated = tmp_path / "cut.fmu"
    truncated.write_bytes(rotor_fmu.read_bytes()[:-200])
    with pytest.raises(FMUError, match="not a readable zip archive"):
        FMUBlock("x", truncated)
    assert not (tmp_path.parent / "escaped.txt").exists() and not (tmp_path / "escaped.txt").exists()


def test_fmi3_export_validates_reproduces_and_carries_a_build_description(tmp_path):
    path = export_fmu(rotor_pd.build(), tmp_path / "rotor3.fmu", outputs=SIGNALS, fmi_version=3)
    assert fmpy.validation.validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    with zipfile.ZipFile(path) as zf:
        assert "sources/buildDescription.xml" in zf.namelist()
        assert any(n.startswith(f"binaries/{fmpy.platform_tuple}/") for n in zf.namelist())
    r = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    res = fmpy.simulate_fmu(str(path), stop_time=2.0, step_size=1e-3, output_interval=1e-3, output=SIGNALS)
    assert np.max(np.abs(res["plant.phi"] - r["plant.phi"])) <= 1e-8
    d = Diagram("again3")
    d.add(FMUBlock("rotor", path))
    assert np.max(np.abs(d.simulate(t_end=2.0, step=1e-3)["rotor.plant.phi"] - r["plant.phi"])) <= 1e-8


def test_ssp_round_trip_and_fmpy_ssp_simulation(tmp_path, capsys):
    from fmpy.ssp.simulation import simulate_ssp

    ssp = tmp_path / "rotor_pd.ssp"
    assert main(["export", "rotor_pd", "--ssp", str(ssp)]) == 0
    with zipfile.ZipFile(ssp) as zf:
        names = zf.namelist()
    assert "SystemStructure.ssd" in names
    assert {"resources/plant.fmu", "resources/pd.fmu", "resources/ref.fmu"} <= set(names)
    symbolic = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    back = from_ssp(ssp)
    assert set(back.items) == {"plant", "pd", "ref"}
    ours = back.simulate(t_end=2.0, step=back.scenario["step"], output_step=1e-3)  # each component at its rate
    assert np.max(np.abs(ours["plant.plant.phi"] - symbolic["plant.phi"])) <= 1e-10  # same master semantics
    res = simulate_ssp(str(ssp), stop_time=2.0, step_size=1e-3)
    swing = np.ptp(symbolic["plant.phi"])
    # fmpy's SSP master adds one step of delay in the loop (Jacobi on previous outputs): 1 % of the swing
    assert np.max(np.abs(res["plant.plant.phi"] - symbolic["plant.phi"])) < 0.01 * swing


def test_bad_ssp_files_are_refused(tmp_path):
    from jointsim.components.block import ModelError

    with pytest.raises(ModelError, match="SSP file not found"):
        from_ssp(tmp_path / "missing.ssp")
    cut = tmp_path / "cut.ssp"
    cut.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ModelError, match="not a readable zip archive"):
        from_ssp(cut)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("README", "no structure")
    with pytest.raises(ModelError, match="no SystemStructure.ssd"):
        from_ssp(empty)


def test_exported_collision_run_reproduces_jointsim(tmp_path):
    from jointsim.experiments import collision

    d = collision.build(t_end=1.0)
    path = export_fmu(d, tmp_path / "collision.fmu", outputs=["arm.tool_pos", "table.force_n"])
    assert fmpy.validation.validate_fmu(str(path)) == []
    r = d.simulate(t_end=1.0)
    res = fmpy.simulate_fmu(str(path), stop_time=1.0, step_size=1e-3, output_interval=1e-3,
                            output=["arm.tool_pos[1]", "arm.tool_pos[2]"])
    for i in (1, 2):
        assert np.max(np.abs(res[f"arm.tool_pos[{i}]"] - r["arm.tool_pos"][:, i])) <= 1e-8


def test_model_exchange_export_of_continuous_blocks(tmp_path):
    from jointsim.components.basic import MassSpringDamper
    from jointsim.components.block import ModelError
    from jointsim.components.physics import Manipulator
    from jointsim.fmus.export import export_model_exchange

    d = Diagram("msd")
    d.add(MassSpringDamper("msd", m=2.0, c=0.8, k=50.0, x0=0.1))
    path = export_model_exchange(d, tmp_path / "msd.fmu", outputs=["msd.x"])
    assert fmpy.validation.validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    assert md.modelExchange is not None and len(md.derivatives) == 2
    res = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=3.0, output_interval=1e-3,
                            relative_tolerance=1e-10, output=["msd.x"])
    ours = d.simulate(3.0, step=1e-3)
    assert np.max(np.abs(res["msd.x"] - ours["msd.x"])) < 1e-7  # CVode vs our RK4 at 1 ms
    arm = Diagram("arm")
    arm.add(Manipulator.from_params("sooss_4dof", q0=[0.3, 0.8, -0.6, 0.4]))
    path = export_model_exchange(arm, tmp_path / "arm.fmu", outputs=["arm.q"])
    names = [v.name for v in fmpy.read_model_description(str(path)).modelVariables if v.causality == "input"]
    assert names[:4] == ["arm.j1.tau", "arm.j2.tau", "arm.j3.tau", "arm.j4.tau"]
    res = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=1.0, output_interval=1e-3,
                            relative_tolerance=1e-10, output=["arm.q[1]"])
    assert np.max(np.abs(res["arm.q[1]"] - arm.simulate(1.0, step=1e-3)["arm.q"][:, 1])) < 1e-7
    with pytest.raises(ModelError, match="only continuous symbolic blocks, not pd"):
        export_model_exchange(rotor_pd.build(), tmp_path / "no.fmu")
