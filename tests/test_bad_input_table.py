"""Issue 10's table: every bad input through the CLI (exit code, one-line message, no output files
left behind) and through the Python API (the same message as an exception)."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.experiments import joint_step, rotor_pd
from jointsim.fmus import FMUBlock
from jointsim.fmus.reference_fmus import build_reference_fmu
from jointsim.fmus.ssp import from_ssp, to_ssp
from jointsim.systems import Diagram, SimulationError

from jointsim.cli import main


@dataclass
class Case:
    name: str
    cli: Callable[[Path], list[str]] | None  # argument list, given the files folder
    api: Callable[[Path], object] | None  # raises
    message: str  # regular expression
    code: int = 2


def _ssp(files: Path, edit: Callable[[str], str], name: str) -> Path:
    src = files / "rotor_pd.ssp"
    out = files / name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return out


def _conn(start: str, start_c: str, end: str, end_c: str) -> str:
    return (f'<ssd:Connection startElement="{start}" startConnector="{start_c}" endElement="{end}" '
            f'endConnector="{end_c}"/>')


def _loop_ssp(files: Path) -> Path:
    """Unit-less reference FMUs wired so that the PD's output feeds its own reference input."""
    out = files / "loop.ssp"
    comps = {"plant": ("rotor_fmi2_nounits.fmu", ["tau"], ["phi", "w"]), "pd": ("pd_fmi2_nounits.fmu",
                                                                             ["ref", "phi", "w"], ["tau"])}
    elements = "".join(
        f'<ssd:Component name="{n}" source="resources/{src}"><ssd:Connectors>'
        + "".join(f'<ssd:Connector name="{c}" kind="input"><ssc:Real/></ssd:Connector>' for c in ins)
        + "".join(f'<ssd:Connector name="{c}" kind="output"><ssc:Real/></ssd:Connector>' for c in outs)
        + "</ssd:Connectors></ssd:Component>" for n, (src, ins, outs) in comps.items())
    conns = (_conn("plant", "phi", "pd", "phi") + _conn("plant", "w", "pd", "w") + _conn("pd", "tau", "plant", "tau")
             + _conn("pd", "tau", "pd", "ref"))
    ssd = ('<?xml version="1.0"?><ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/'
           'SystemStructureCommon" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" '
           f'name="loop"><ssd:System name="loop"><ssd:Elements>{elements}</ssd:Elements><ssd:Connections>{conns}'
           '</ssd:Connections></ssd:System></ssd:SystemStructureDescription>')
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for src, _, _ in comps.values():
            zf.write(files / src, f"resources/{src}")
    return out


def _fmu_variant(files: Path, name: str, edit: Callable[[str], str]) -> Path:
    src = files / "rotor_fmi2.fmu"
    out = files / name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return out


RUN = ["run", "rotor_pd"]
FMU_RUN = ["--t-end", "1", "--step", "1e-3"]


def rotor_with(**changes: object) -> None:
    d = rotor_pd.build()
    for k, v in changes.items():
        d.set(k.replace("__", "."), v)


CASES = [
    # ----- diagram -----
    Case("unit mismatch", lambda f: ["run", str(_ssp(f, lambda s: s.replace(
        _conn("plant", "plant.w", "pd", "pd.w"), _conn("plant", "plant.phi", "pd", "pd.w")), "unit.ssp"))] + FMU_RUN,
        lambda f: rotor_pd.build().connect("plant.phi", "pd.w"),
        r"unit mismatch: (pd\.)?pd\.w \[rad/s\] <- (plant\.)?plant\.phi \[rad\]"),
    Case("unconnected input", lambda f: ["run", str(_ssp(f, lambda s: s.replace(
        _conn("plant", "plant.w", "pd", "pd.w"), ""), "unconnected.ssp"))] + FMU_RUN,
        lambda f: _unconnected(), r"unconnected input\(s\): .*pd\.(pd\.)?w \[rad/s\]"),
    Case("input driven twice", lambda f: ["run", str(_ssp(f, lambda s: s.replace(
        _conn("plant", "plant.w", "pd", "pd.w"), _conn("plant", "plant.w", "pd", "pd.w") * 2), "twice.ssp"))] + FMU_RUN,
        lambda f: rotor_pd.build().connect("plant.w", "pd.w"), r"input pd\.(pd\.)?w is driven twice"),
    Case("algebraic loop", lambda f: ["run", str(_loop_ssp(f))] + FMU_RUN,
        lambda f: _algebraic_loop(), r"algebraic loop: .*pd\.(tau|y) -> pd\.(ref|u) => pd\.(tau|y)"),
    Case("unknown port with a suggestion", lambda f: ["run", str(_ssp(f, lambda s: s.replace(
        'startConnector="plant.w"', 'startConnector="plant.ww"'), "port.ssp"))] + FMU_RUN,
        lambda f: rotor_pd.build().connect("plant.ww", "pd.w"), r"no port '.*ww' \(did you mean"),
    Case("shape mismatch", None, lambda f: _shape_mismatch(), r"size mismatch: g\.u .* <- c\.y"),
    Case("unknown block", lambda f: RUN + ["--set", "plnt.J=1"],
         lambda f: rotor_pd.build().set("plnt.J", 1.0), r"no block 'plnt' \(did you mean 'plant'\?\)"),
    Case("unknown parameter", lambda f: RUN + ["--set", "plant.Jj=1"], lambda f: rotor_pd.build().set("plant.Jj", 1),
         r"no parameter 'Jj' \(did you mean 'J'\?\)"),
    Case("incompatible sample period", lambda f: RUN + ["--step", "3e-4"],
         lambda f: rotor_pd.build().simulate(t_end=1.2, step=3e-4),
         r"pd: sample period 0\.001 s is not an integer multiple"),
    Case("step larger than the fastest period", lambda f: RUN + ["--step", "0.01"],
         lambda f: rotor_pd.build().simulate(step=0.01), r"larger than the fastest sample period \(pd: 0\.001 s\)"),
    Case("t_end not positive", lambda f: RUN + ["--t-end", "-1"], lambda f: rotor_pd.build().simulate(t_end=-1.0),
         r"t_end must be a positive number of seconds"),
    # ----- parameters -----
    # ----- issue 18: sizes and numbers that crashed or hung -----
    Case("negative step", lambda f: RUN + ["--step", "-1e-3"],  # was argparse's "expected one argument"
         lambda f: rotor_pd.build().simulate(t_end=1.0, step=-1e-3),
         r"step must be a positive number of seconds, got -0\.001"),
    Case("t_end beyond what a run can count", lambda f: RUN + ["--t-end", "1e300"],  # was a CasADi traceback
         lambda f: rotor_pd.build().simulate(t_end=1e300), r"1e\+304 base steps, more than the .* a run can count"),
    Case("records beyond memory", lambda f: RUN + ["--t-end", "1e6", "--output-step", "1e-4"],  # was MemoryError
         lambda f: rotor_pd.build().simulate(t_end=1e6, output_step=1e-4),
         r"records need .* GiB, more than (half of the .* GiB available|the .* GiB free on the disk of .*); record "
         r"less often, e\.g\. --output-step"),  # the API keeps records in memory, the CLI streams them to disk
    Case("sweep with no workers", lambda f: ["sweep", "rotor_pd", "--grid", "pd.kp=1,2", "--workers", "-1"], None,
         r"--workers must be >= 1, got -1"),  # hung forever
    Case("sweep over a misspelled parameter", lambda f: ["sweep", "rotor_pd", "--grid", "pd.kpp=1,2"], None,
         r"no parameter 'kpp' \(did you mean 'kp'\?\)"),  # ran every point into an error, exit 0
    Case("zero inertia", lambda f: ["run", "joint_step", "--set", "link.J=0"],
         lambda f: joint_step.build().set("link.J", 0.0), r"link\.J \[kg\.m2\]: must be > 0"),
    Case("negative stiffness", lambda f: ["run", "joint_step", "--set", "joint/spring.K=-5"],
         lambda f: joint_step.build().set("joint/spring.K", -5.0), r"spring\.K \[N\.m/rad\]: must be > 0"),
    Case("zero gear ratio", lambda f: ["run", "joint_step", "--set", "joint/hd.ratio=0"],
         lambda f: joint_step.build().set("joint/hd.ratio", 0.0), r"hd\.ratio \[1\]: must not be 0"),
    Case("negative mass (parameter file)", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "mass"))],
         lambda f: _manipulator(_toml(f, "mass")), r"mass_kg must be > 0"),
    Case("stiffness given twice (parameter file)",
         lambda f: ["identify", "--simulate", "--params", str(_toml(f, "alias"))],
         lambda f: _manipulator(_toml(f, "alias")),
         r"\[joint\] gives stiffness_Nm_per_rad twice, as stiffness_Nm_per_rad and stiffness_kNm_per_rad"),
    Case("a boolean mass (parameter file)", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "boolmass"))],
         lambda f: _manipulator(_toml(f, "boolmass")), r"\[arm\] mass_kg must be a number .*got True"),
    Case("a 2-element gravity (parameter file)",
         lambda f: ["identify", "--simulate", "--params", str(_toml(f, "gravity2"))],
         lambda f: _manipulator(_toml(f, "gravity2")), r"gravity_m_per_s2 must have 3 components .*got 2"),
    Case("a negative sample period (parameter file)",
         lambda f: ["identify", "--simulate", "--params", str(_toml(f, "period"))],
         lambda f: _manipulator(_toml(f, "period")), r"\[current_loop\] sample_period_us must be > 0"),
    Case("a zero gear ratio (parameter file)", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "ratio"))],
         lambda f: _manipulator(_toml(f, "ratio")), r"\[joint\] gear_ratio must be > 0"),  # was ZeroDivisionError
    Case("a mass that is a word (parameter file)",
         lambda f: ["identify", "--simulate", "--params", str(_toml(f, "heavy"))],
         lambda f: _manipulator(_toml(f, "heavy")), r"heavy.toml: \[arm\] mass_kg must be a number .*'heavy'"),
    Case("a NaN mass (parameter file)", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "nanmass"))],
         lambda f: _manipulator(_toml(f, "nanmass")), r"\[arm\] mass_kg must be finite, got nan"),
    Case("non-symmetric impedance",
         lambda f: ["run", "impact", "--set", "ctrl.K=[[5000,1,0,0],[0,5000,0,0],[0,0,500,0],[0,0,0,50]]"],
         lambda f: _impact_set("ctrl.K", [[5000, 1, 0, 0], [0, 5000, 0, 0], [0, 0, 500, 0], [0, 0, 0, 50]]),
         r"ctrl\.K .*must be symmetric"),
    Case("impedance not positive definite",
         lambda f: ["run", "impact", "--set", "ctrl.K=[[5000,0,0,0],[0,5000,0,0],[0,0,-500,0],[0,0,0,50]]"],
         lambda f: _impact_set("ctrl.K", np.diag([5000.0, 5000, -500, 50]).tolist()), r"must be positive definite"),
    Case("friction set with the wrong number of coefficients",
         lambda f: ["run", "impact", "--set", "fcomp.pos=[[1,2,3],[1,2,3],[1,2,3],[1,2,3]]"],
         lambda f: _stribeck3(), r"(expected shape \(4, 4\)|needs 4 coefficients a, b, c, d; got 3)"),
    Case("--set value that does not parse", lambda f: RUN + ["--set", "plant.J=heavy"], None,
         r"value 'heavy' is not a number"),
    Case("--set value with the wrong unit", lambda f: RUN + ["--set", "plant.J=1[N]"], None,
         r"unit \[N\] does not convert to the parameter's unit \[kg\.m2\]"),
    Case("parameter file with an unknown key", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "key"))],
         lambda f: _manipulator(_toml(f, "key")), r"unknown key 'mas_kg' in \[arm\] \(did you mean 'mass_kg'\?\)"),
    Case("corrupt parameter file", lambda f: ["identify", "--simulate", "--params", str(_toml(f, "broken"))],
         lambda f: _manipulator(_toml(f, "broken")), r"not valid TOML"),
    # ----- files -----
    Case("missing FMU", lambda f: ["run", str(f / "nothing.fmu")] + FMU_RUN,
         lambda f: FMUBlock("x", f / "nothing.fmu"), r"FMU file not found: .*nothing\.fmu"),
    Case("corrupt FMU", lambda f: ["run", str(_truncated(f, "rotor_fmi2.fmu"))] + FMU_RUN,
         lambda f: FMUBlock("x", _truncated(f, "rotor_fmi2.fmu")), r"not a readable zip archive"),
    Case("missing SSP", lambda f: ["run", str(f / "nothing.ssp")] + FMU_RUN,
         lambda f: from_ssp(f / "nothing.ssp"), r"SSP file not found"),
    Case("corrupt SSP", lambda f: ["run", str(_truncated(f, "rotor_pd.ssp"))] + FMU_RUN,
         lambda f: from_ssp(_truncated(f, "rotor_pd.ssp")), r"not a readable zip archive"),
    Case("missing CSV", lambda f: ["identify", str(f / "nothing.csv")], lambda f: _read_csv(f / "nothing.csv"),
         r"measurement file not found: .*nothing\.csv"),
    Case("missing parameter set", lambda f: ["identify", "--simulate", "--params", "sooss_4dfo"],
         lambda f: _manipulator(Path("sooss_4dfo")),
         r"parameter set 'sooss_4dfo' not found \(did you mean 'sooss_4dof'\?\)"),
    Case("corrupt CSV", lambda f: ["identify", str(_csv(f))], lambda f: _read_csv(_csv(f)),
         r"line 2: velocity 'fast' is not a number"),
    Case("FMU for another FMI version", lambda f: ["run", str(_fmu_variant(f, "v1.fmu", lambda s: s.replace(
        'fmiVersion="2.0"', 'fmiVersion="1.0"')))] + FMU_RUN,
        lambda f: FMUBlock("x", f / "v1.fmu"), r"FMI version 1\.0 is not supported"),
    # (a model-exchange FMU is run since issue 17; an interface jointsim has no master for is refused)
    Case("FMU of another kind", lambda f: ["run", str(_fmu_variant(f, "other.fmu", lambda s: s.replace(
        "<CoSimulation", "<ScheduledExecution")))] + FMU_RUN,
        lambda f: FMUBlock("x", f / "other.fmu"), r"neither a co-simulation nor a model-exchange interface"),
    Case("FMU start value that is not a number", lambda f: ["run", str(_fmu_variant(
        f, "start.fmu", lambda s: s.replace('start="0.01"', 'start="heavy"', 1)))] + FMU_RUN,
        lambda f: FMUBlock("x", f / "start.fmu"),
        r"start.fmu: variable J: start value 'heavy' is not a number"),  # named neither file nor variable
    Case("GUID mismatch", lambda f: ["run", str(f / "badguid.fmu")] + FMU_RUN,
         lambda f: _run_fmu(f / "badguid.fmu"), r"instantiation failed.*GUID", code=1),
]
PARTIAL_CASES = [  # the run stops and the partial result is saved as such and marked
    Case("doStep returns Error",
         lambda f: ["run", str(f / "rotor_fmi2.fmu"), "--set", "fmu.fail_at_step=100"] + FMU_RUN,
         lambda f: _run_fmu(f / "rotor_fmi2.fmu", fail_at_step=100.0), r"FMU fmu .*doStep returned Error.*t = 0\.1 s",
         code=1),
    Case("doStep returns Fatal",
         lambda f: ["run", str(f / "rotor_fmi2.fmu"), "--set", "fmu.fatal_at_step=5"] + FMU_RUN,
         lambda f: _run_fmu(f / "rotor_fmi2.fmu", fatal_at_step=5.0), r"doStep returned Fatal", code=1),
    # issue 18: an FMU whose code aborts or never returns, run behind a process boundary
    Case("FMU crashes (abort in doStep, isolated)",
         lambda f: ["run", str(f / "rotor_fmi2.fmu"), "--set", "fmu.crash_at_step=100", "--isolate"] + FMU_RUN,
         lambda f: _run_fmu(f / "rotor_fmi2.fmu", crash_at_step=100.0, isolate=True),
         r"FMU fmu .*crashed in doStep at t = 0\.1 s \(killed by SIGABRT\)", code=1),
    Case("FMU hangs (doStep never returns, isolated)",
         lambda f: ["run", str(f / "rotor_fmi2.fmu"), "--set", "fmu.hang_at_step=100", "--isolate",
                    "--fmu-timeout", "1"] + FMU_RUN,
         lambda f: _run_fmu(f / "rotor_fmi2.fmu", hang_at_step=100.0, isolate=True, fmu_timeout=1.0),
         r"doStep did not return within 1 s .*stopped at t = 0\.1 s", code=1),
    Case("FMU outputs NaN", lambda f: ["run", str(f / "rotor_fmi2.fmu"), "--set", "fmu.nan_after=0.5"] + FMU_RUN,
         lambda f: _run_fmu(f / "rotor_fmi2.fmu", nan_after=0.5),
         r"diverged at t = 0\.5.* fmu\.phi .*last good step ended at t = 0\.499", code=1),
    Case("divergence", lambda f: RUN + ["--set", "pd.kp=20000"], lambda f: _diverge(),
         r"diverged at t = .*plant\.(phi|w)", code=1),
]


def _shape_mismatch() -> None:
    from jointsim.components.basic import Gain
    from jointsim.components.sources import Constant

    d = Diagram("sizes")
    d.add(Constant("c", [1.0, 2.0]))
    d.add(Gain("g"))
    d.connect("c.y", "g.u")


def _unconnected() -> None:
    from jointsim.components.basic import PDController, Rotor

    d = Diagram("u")
    d.add(Rotor("plant"))
    d.add(PDController("pd"))
    d.connect("plant.phi", "pd.phi")
    d.connect("pd.tau", "plant.tau")
    d.plan(step=1e-3)


def _algebraic_loop() -> None:
    from jointsim.components.basic import Gain

    d = Diagram("alg")
    d.add(Gain("pd"))
    d.connect("pd.y", "pd.u")
    d.plan(step=1e-3)


def _toml(files: Path, kind: str) -> Path:
    path = files / f"{kind}.toml"
    text = (files / "base.toml").read_text()
    edits = {  # issue 18: values that silently changed the physics or crashed
        "alias": ("stiffness_kNm_per_rad =", "stiffness_Nm_per_rad = [1.0, 1.0, 1.0, 1.0]\nstiffness_kNm_per_rad ="),
        "boolmass": ("mass_kg = [4.229,", "mass_kg = [true,"),
        "gravity2": ("gravity_m_per_s2 = [0.0, 0.0, -9.81]", "gravity_m_per_s2 = [0.0, -9.81]"),
        "period": ("sample_period_us = 50.0", "sample_period_us = -50.0"),
        "ratio": ("gear_ratio = 160.0", "gear_ratio = 0.0"),
        "heavy": ("mass_kg = [4.229,", 'mass_kg = ["heavy",'),
        "nanmass": ("mass_kg = [4.229,", "mass_kg = [nan,"),
    }
    if kind in edits:
        old, new = edits[kind]
        assert old in text, kind
        text = text.replace(old, new)
    elif kind == "mass":
        text = text.replace("mass_kg = [4.229,", "mass_kg = [-4.229,")
    elif kind == "key":
        text = text.replace("mass_kg =", "mas_kg =")
    else:
        text = text + "\n[arm\n"
    path.write_text(text)
    return path


def _manipulator(path: Path) -> None:
    from jointsim.components.physics import Manipulator

    Manipulator.from_params(path)


def _impact_set(name: str, value: object) -> None:
    from jointsim.experiments import impact

    impact.build().set(name, value)


def _stribeck3() -> None:
    from jointsim.components.physics import Stribeck

    Stribeck((1.0, 2.0, 3.0), (1.0, 2.0, 3.0, 4.0))


def _truncated(files: Path, name: str) -> Path:
    out = files / f"cut_{name}"
    out.write_bytes((files / name).read_bytes()[:-300])
    return out


def _csv(files: Path) -> Path:
    path = files / "bad.csv"
    path.write_text("velocity,torque\nfast,1\n")
    return path


def _read_csv(path: Path) -> None:
    from jointsim.analysis.friction_id import read_csv

    read_csv(path)


def _run_fmu(path: Path, **params: Any) -> None:
    d = Diagram("fmu_run")
    d.add(FMUBlock("fmu", path, input_defaults=True, **params))
    d.simulate(t_end=1.0, step=1e-3)


def _diverge() -> None:
    d = rotor_pd.build()
    d.set("pd.kp", 20000.0)
    d.simulate()


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from jointsim.components import params as param_sets

    f = tmp_path_factory.mktemp("bad_inputs")
    build_reference_fmu("rotor", f, fmi_version=2)
    build_reference_fmu("rotor", f, fmi_version=2, units=False)
    build_reference_fmu("pd", f, fmi_version=2, units=False)
    build_reference_fmu("rotor", f, fmi_version=2, guid_in_xml="{00000000-0000-0000-0000-000000000000}",
                        name="badguid")
    to_ssp(rotor_pd.build(), f / "rotor_pd.ssp")
    (f / "base.toml").write_text(param_sets.resolve("sooss_4dof").read_text())
    return f


def _cli(args: list[str], out: Path, capsys: pytest.CaptureFixture) -> tuple[int, str]:
    code = main(args + ["--out", str(out)])
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize("case", [c for c in CASES if c.cli], ids=lambda c: c.name)
def test_cli_reports_one_line_and_leaves_nothing(case, files, tmp_path, capsys):
    out = tmp_path / "out"
    code, err = _cli(case.cli(files), out, capsys)
    assert code == case.code, err
    assert len(err.splitlines()) == 1 and re.search(case.message, err), err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case", [c for c in CASES + PARTIAL_CASES if c.api], ids=lambda c: c.name)
def test_api_raises_the_same_message(case, files):
    with pytest.raises((ModelError, SimulationError, ValueError)) as err:
        case.api(files)
    assert re.search(case.message, str(err.value)), str(err.value)


@pytest.mark.parametrize("case", PARTIAL_CASES, ids=[c.name for c in PARTIAL_CASES])
def test_stopped_runs_save_a_marked_partial_result(case, files, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(case.cli(files) + ["--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and re.search(case.message, err), err
    assert sorted(p.name for p in out.iterdir()) == [".jointsim-output", "result.partial.npz"]
    data = np.load(out / "result.partial.npz")
    assert bool(data["partial"]) and len(data["time"]) > 1


def test_same_command_twice_gives_bit_identical_files(tmp_path):
    for run in ("a", "b"):
        assert main(["run", "joint_step", "--t-end", "0.05", "--out", str(tmp_path / run)]) == 0
    for name in ("result.csv", "result.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_ctrl_c_leaves_no_half_written_files(tmp_path):
    out = tmp_path / "out"
    # the signal goes in once the run is under way (its progress bar has started), not after a fixed
    # delay: on a loaded machine 4 s could still be start-up, and with the C cached 40 s can be over
    # the child starts with SIGINT at its default: a test session that ignores SIGINT (some library in
    # it does, and children inherit an ignored signal) must not make the CLI look deaf to Ctrl-C
    proc = subprocess.Popen([sys.executable, "-m", "jointsim", "run", "collision", "--t-end", "400", "--output-step",
                             "1e-2", "--progress", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen, deadline = b"", time.monotonic() + 180
    while b"%" not in seen and time.monotonic() < deadline and proc.poll() is None:
        if select.select([proc.stderr], [], [], 1.0)[0]:
            seen += os.read(proc.stderr.fileno(), 4096)
    assert b"%" in seen, seen[-2000:]
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    err = (seen + rest).decode(errors="replace")
    assert proc.returncode == 130 and "interrupted" in err, err[-2000:]
    assert not out.exists() or not any(out.iterdir())


def test_the_table_covers_the_issue():
    assert len(CASES) + len(PARTIAL_CASES) == 36 + 15  # issue 10's cases and the 15 rows of issue 18
