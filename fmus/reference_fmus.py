"""Reference co-simulation FMUs written in plain C (``c/reference_*``), independent of our
exporter, built with gcc against fmpy's FMI headers: a rotor plant (no feedthrough) and a PD
controller (direct feedthrough), FMI 2.0 or 3.0, with or without declared units, with fault
injection parameters. Tests and benchmarks build them into a temporary folder; no binary is
ever committed."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy

SRC = Path(__file__).with_name("c")


@dataclass(frozen=True)
class Var:
    name: str
    causality: str  # input | output | parameter | local
    unit: str
    start: float | tuple[float, ...]
    type: str = "Float64"  # Float64 | Int32 | Boolean (FMI 2: Real | Integer | Boolean) | Int64 | UInt64 (FMI 3)
    shape: tuple[int, ...] = ()  # FMI 3 arrays: the <Dimension>s

    @property
    def size(self) -> int:
        n = 1
        for d in self.shape:
            n *= d
        return n

    def start_text(self) -> str:
        values = self.start if isinstance(self.start, tuple) else (self.start,) * self.size
        if self.type == "Boolean":
            return " ".join("true" if v else "false" for v in values)
        if self.type in ("Int32", "Int64", "UInt64"):
            return " ".join(str(int(v)) for v in values)
        return " ".join(repr(float(v)) for v in values)


BITS64 = ("Int64", "UInt64")  # kept as exact bits in the model's double slots (reference_models.h)
FAULTS = (Var("fail_at_step", "parameter", "", -1.0), Var("fatal_at_step", "parameter", "", -1.0),
          Var("nan_after", "parameter", "s", -1.0), Var("terminate_at", "parameter", "s", -1.0),
          Var("crash_at_step", "parameter", "", -1.0), Var("hang_at_step", "parameter", "", -1.0),
          Var("end_after", "parameter", "s", -1.0))

MODELS: dict[str, tuple[str, tuple[Var, ...], bool]] = {
    # name: (C macro, variables in value-reference order, outputs feed through from inputs)
    "rotor": ("MODEL_ROTOR", (
        Var("tau", "input", "N.m", 0.0), Var("phi", "output", "rad", 0.0),
        Var("w", "output", "rad/s", 0.0), Var("J", "parameter", "kg.m2", 0.01),
        Var("c", "parameter", "N.m.s/rad", 0.02), Var("k", "parameter", "N.m/rad", 1.0),
        Var("phi0", "parameter", "rad", 0.0)) + FAULTS, False),
    "pd": ("MODEL_PD", (
        Var("ref", "input", "rad", 0.0), Var("phi", "input", "rad", 0.0),
        Var("w", "input", "rad/s", 0.0), Var("tau", "output", "N.m", 0.0),
        Var("kp", "parameter", "N.m/rad", 2.0), Var("kd", "parameter", "N.m.s/rad", 0.1)) + FAULTS, True),
    # a speed PI with output limits whose relation changes only inside doStep, and the drivetrain it
    # drives: the two-FMU loop of coupling tests (issue 17)
    "pi_limited": ("MODEL_PI_LIMITED", (
        Var("w_ref", "input", "rad/s", 0.0), Var("w", "input", "rad/s", 0.0), Var("y", "output", "N.m", 0.0),
        Var("kp", "parameter", "N.m.s/rad", 9.0), Var("ki", "parameter", "N.m/rad", 40.0),
        Var("y_max", "parameter", "N.m", 12.0), Var("xi", "local", "rad", 0.0),
        Var("limited", "local", "", 0.0)) + FAULTS, True),
    "drivetrain": ("MODEL_DRIVETRAIN", (
        Var("tau", "input", "N.m", 0.0), Var("w2", "output", "rad/s", 0.0), Var("J1", "parameter", "kg.m2", 0.05),
        Var("J2", "parameter", "kg.m2", 0.5), Var("k", "parameter", "N.m/rad", 200.0),
        Var("d", "parameter", "N.m.s/rad", 1.0), Var("b2", "parameter", "N.m.s/rad", 0.2),
        Var("phi1", "local", "rad", 0.0), Var("w1", "local", "rad/s", 0.0), Var("phi2", "local", "rad", 0.0)) + FAULTS,
        False),
    # integer and boolean ports: a saturating counter (count += increment while enabled, up to limit)
    "counter": ("MODEL_COUNTER", (
        Var("enable", "input", "", 0.0, "Boolean"), Var("increment", "input", "", 1.0, "Int32"),
        Var("count", "output", "", 0.0, "Int32"), Var("saturated", "output", "", 0.0, "Boolean"),
        Var("limit", "parameter", "", 10.0, "Int32")) + FAULTS, False),
    # FMI 3 64-bit integers beyond 2^53 (a float64 holds every integer only up to 2^53): a nanosecond
    # count from ns0 = 2^63 + 5, one per step, and a relay y = u + 1; both exact in their 64 bits
    "clock64": ("MODEL_CLOCK64", (
        Var("ns", "output", "", 2**63 + 5, "UInt64"), Var("ns0", "parameter", "", 2**63 + 5, "UInt64")) + FAULTS,
        False),
    "relay64": ("MODEL_RELAY64", (Var("u", "input", "", 0, "UInt64"), Var("y", "output", "", 1, "UInt64")) + FAULTS,
                True),
    # FMI 3 arrays: dx/dt = A x + B u, y = C x with matrix parameters (2 states, 2 inputs, 2 outputs)
    "statespace": ("MODEL_STATESPACE", (
        Var("u", "input", "", (0.0, 0.0), shape=(2,)), Var("y", "output", "", (0.0, 0.0), shape=(2,)),
        Var("A", "parameter", "", (0.0, 1.0, -4.0, -0.4), shape=(2, 2)),
        Var("B", "parameter", "", (0.0, 0.0, 1.0, 0.5), shape=(2, 2)),
        Var("C", "parameter", "", (1.0, 0.0, 0.0, 1.0), shape=(2, 2)),
        Var("x0", "parameter", "", (0.1, 0.0), shape=(2,)), Var("x", "local", "", (0.0, 0.0), shape=(2,)))
        + FAULTS, False),
}


def build_reference_fmu(model: str, out_dir: str | Path, fmi_version: int = 2, units: bool = True,
                        binary: bool = True, guid_in_xml: str | None = None,
                        name: str | None = None, start_time: float = 0.0) -> Path:
    """Compile and package one reference FMU; returns the .fmu path.

    ``guid_in_xml`` writes another GUID into modelDescription.xml than the binary checks
    (to provoke a GUID mismatch); ``binary=False`` leaves the platform binary out; ``start_time``
    is the DefaultExperiment startTime [s]."""
    macro, variables, feedthrough = MODELS[model]
    if fmi_version == 2 and any(v.type in BITS64 for v in variables):
        raise ValueError(f"reference FMU {model}: 64-bit integer variables are FMI 3 only")
    ident = name or f"{model}_fmi{fmi_version}{'' if units else '_nounits'}"
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"jointsim/{ident}")) + "}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "model_vars.h").write_text(_header(variables, guid))
        xml = (_xml2 if fmi_version == 2 else _xml3)(ident, guid_in_xml or guid, variables,
                                                     feedthrough, units)
        xml = xml.replace('startTime="0" stopTime="2"', f'startTime="{start_time!r}" stopTime="{start_time + 2.0!r}"')
        files = {"modelDescription.xml": xml}
        zpath = out_dir / f"{ident}.fmu"
        with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
            for arc, text in files.items():
                zf.writestr(arc, text)
            for src in ("reference_models.h", f"reference_fmi{fmi_version}.c", _stubs(fmi_version)):
                zf.write(SRC / src, f"sources/{src}")
            zf.writestr("sources/model_vars.h", (work / "model_vars.h").read_text())
            if binary:
                so = work / f"{ident}.so"
                _compile(work, so, macro, fmi_version)
                plat = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
                zf.write(so, f"binaries/{plat}/{ident}.so")
    return zpath


def _stubs(fmi_version: int) -> str:
    """The unsupported-function stubs shared with exported co-simulation FMUs."""
    return "fmi2_cs_unsupported.c" if fmi_version == 2 else "fmi3_unsupported.c"


def _compile(work: Path, so: Path, macro: str, fmi_version: int) -> None:
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise RuntimeError("building reference FMUs needs gcc on PATH")
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [gcc, "-shared", "-fPIC", "-O2", f"-D{macro}", "-DJS_TYPED_IO", f"-I{work}", f"-I{SRC}", f"-I{headers}",
           str(SRC / f"reference_fmi{fmi_version}.c"), str(SRC / _stubs(fmi_version)),
           "-o", str(so), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"gcc failed building {so.name}:\n{proc.stderr}")


def _header(variables: tuple[Var, ...], guid: str) -> str:
    """model_vars.h: V_<name> is the offset of a variable in the model's double array r[] (arrays take
    ``size`` slots), VR_OFFSET/VR_SIZE map a value reference to its slots."""
    offsets, off = [], 0
    for v in variables:
        offsets.append(off)
        off += v.size
    lines = ["/* generated by fmus/reference_fmus.py */", f"#define NV {off}", f"#define NVR {len(variables)}",
             f'#define MODEL_GUID "{guid}"']
    lines += [f"#define V_{v.name} {o}" for v, o in zip(variables, offsets)]
    lines.append("static const int VR_OFFSET[] = {" + ", ".join(map(str, offsets)) + "};")
    lines.append("static const int VR_SIZE[] = {" + ", ".join(str(v.size) for v in variables) + "};")
    starts = [float(x) if v.type not in BITS64 else 0.0
              for v in variables for x in (v.start if isinstance(v.start, tuple) else (v.start,) * v.size)]
    lines.append("#define DEFAULTS {" + ", ".join(map(repr, starts)) + "}")
    bits = [f"{{ long long b = {int(v.start)}LL; put_bits(&s->r[V_{v.name}], (unsigned long long)b); }}"
            if v.type == "Int64" else f"put_bits(&s->r[V_{v.name}], {int(v.start)}ULL);"
            for v in variables if v.type in BITS64]
    if bits:
        lines.append("#define BIT_STARTS " + " ".join(bits))
    return "\n".join(lines) + "\n"


def _unit_defs(variables: tuple[Var, ...], units: bool) -> str:
    if not units:
        return ""
    names = sorted({v.unit for v in variables if v.unit})
    return "  <UnitDefinitions>\n" + "".join(f'    <Unit name="{u}"/>\n' for u in names) + "  </UnitDefinitions>\n"


def _xml2(ident: str, guid: str, variables: tuple[Var, ...], feedthrough: bool, units: bool) -> str:
    mv = []
    for i, v in enumerate(variables):
        unit = f' unit="{v.unit}"' if units and v.unit else ""
        var = "tunable" if v.causality == "parameter" else "continuous"
        init, start = "", f' start="{v.start!r}"'
        if v.causality == "local":
            init, start = ' initial="calculated"', ""
        if v.causality == "output":
            init = ' initial="calculated"' if feedthrough else ' initial="exact"'
            start = "" if feedthrough else start
        tag = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}[v.type]
        if v.type != "Float64":
            var = "discrete" if var == "continuous" else var
            unit = ""
            start = f' start="{v.start_text()}"' if start else ""
        mv.append(f'    <ScalarVariable name="{v.name}" valueReference="{i}" causality="{v.causality}" '
                  f'variability="{var}"{init}><{tag}{unit}{start}/></ScalarVariable>')
    inputs = [i + 1 for i, v in enumerate(variables) if v.causality == "input"]
    outs = []
    for i, v in enumerate(variables):
        if v.causality == "output":
            dep = " ".join(map(str, inputs)) if feedthrough else ""
            outs.append(f'      <Unknown index="{i + 1}" dependencies="{dep}"/>')
    initial = (f"    <InitialUnknowns>\n{chr(10).join(outs)}\n    </InitialUnknowns>\n"
               if feedthrough else "")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{ident}" guid="{guid}" generationTool="jointsim reference C"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
{_unit_defs(variables, units)}  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.001"/>
  <ModelVariables>
{chr(10).join(mv)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{chr(10).join(outs)}
    </Outputs>
{initial}  </ModelStructure>
</fmiModelDescription>
"""


def _xml3(ident: str, guid: str, variables: tuple[Var, ...], feedthrough: bool, units: bool) -> str:
    mv = [f'    <Float64 name="time" valueReference="{len(variables)}" causality="independent" '
          'variability="continuous"/>']
    for i, v in enumerate(variables):
        unit = f' unit="{v.unit}"' if units and v.unit else ""
        var = "tunable" if v.causality == "parameter" else "continuous"
        start = "" if (v.causality == "output" and feedthrough) or v.causality == "local" \
            else f' start="{v.start_text()}"'
        init = ' initial="calculated"' if v.causality == "local" else ""
        if v.type != "Float64":
            var = "discrete" if var == "continuous" else var
            unit = ""
        if v.causality == "output":
            init = ' initial="calculated"' if feedthrough else ' initial="exact"'
        dims = "".join(f'<Dimension start="{d}"/>' for d in v.shape)
        mv.append(f'    <{v.type} name="{v.name}" valueReference="{i}" causality="{v.causality}" '
                  f'variability="{var}"{init}{unit}{start}' + (f">{dims}</{v.type}>" if dims else "/>"))
    inputs = [i for i, v in enumerate(variables) if v.causality == "input"]
    outs = []
    for i, v in enumerate(variables):
        if v.causality == "output":
            dep = " ".join(map(str, inputs)) if feedthrough else ""
            outs.append(f'    <Output valueReference="{i}" dependencies="{dep}"/>')
    inits = [o.replace("<Output", "<InitialUnknown") for o in outs if feedthrough]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{ident}" instantiationToken="{guid}"
  generationTool="jointsim reference C">
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" providesIntermediateUpdate="false" hasEventMode="false"/>
{_unit_defs(variables, units)}  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.001"/>
  <ModelVariables>
{chr(10).join(mv)}
  </ModelVariables>
  <ModelStructure>
{chr(10).join(outs + inits)}
  </ModelStructure>
</fmiModelDescription>
"""


BALL_VARIABLES = (  # (name, causality, variability, initial, start, unit, derivative of)
    ("h", "output", "continuous", "exact", "1.0", "m", None),
    ("der(h)", "local", "continuous", "calculated", None, "m/s", 1),
    ("v", "output", "continuous", "exact", "0.0", "m/s", None),
    ("der(v)", "local", "continuous", "calculated", None, "m/s2", 3),
    ("g", "parameter", "fixed", "exact", "9.81", "m/s2", None),
    ("e", "parameter", "tunable", "exact", "0.7", "", None),
    ("h0", "parameter", "fixed", "exact", "1.0", "m", None),
    ("t_kick", "parameter", "fixed", "exact", "0.55", "s", None),
    ("kick", "parameter", "fixed", "exact", "2.0", "m/s", None),
    ("t_step_event", "parameter", "fixed", "exact", "0.35", "s", None),
    ("bounces", "output", "discrete", "exact", "0.0", "", None),
    ("step_events", "output", "discrete", "exact", "0.0", "", None),
)
# the discrete-input variant's extra variables (value references 12, 13: VR_A_PUSH, VR_T_END of reference_ball.h)
BALL_PUSH = (("a_push", "input", "discrete", None, "0.0", "m/s2", None),
             ("t_end", "parameter", "fixed", "exact", "-1.0", "s", None))


def build_reference_me_fmu(out_dir: str | Path, fmi_version: int = 2, discrete_input: bool = False) -> Path:
    """The model-exchange bouncing ball of ``c/reference_ball.h`` (state, time and step events) as an
    FMI 2.0 or 3.0 model-exchange FMU; ``discrete_input``: with the discrete input a_push, which it
    accepts in initialisation and event mode only (as the standard says), and the parameter t_end,
    a time event that ends the simulation."""
    ident = f"bouncing_ball_me{fmi_version}" + ("_push" if discrete_input else "")
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"jointsim/{ident}")) + "}"
    variables = BALL_VARIABLES + (BALL_PUSH if discrete_input else ())
    units = sorted({v[5] for v in variables if v[5]})
    xml = (_ball_xml2 if fmi_version == 2 else _ball_xml3)(ident, guid, units, variables)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise RuntimeError("building reference FMUs needs gcc on PATH")
    headers = Path(fmpy.__file__).parent / "c-code"
    wrapper = SRC / f"reference_fmi{fmi_version}_me.c"
    stubs = SRC / ("fmi2_me_unsupported.c" if fmi_version == 2 else "fmi3_unsupported.c")
    zpath = out_dir / f"{ident}.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        so = Path(tmp) / f"{ident}.so"
        defines = ["-DJS_NO_FMU_STATE"] if fmi_version == 2 else ["-DJS_FMI3_ME"]  # which stubs to leave out
        cmd = [gcc, "-shared", "-fPIC", "-O2", f'-DMODEL_GUID="{guid}"', *defines,
               f"-I{headers}", f"-I{SRC}", str(wrapper), str(stubs), "-o", str(so), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"gcc failed building {so.name}:\n{proc.stderr}")
        plat = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
        with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            for f in (wrapper, SRC / "reference_ball.h"):
                zf.write(f, f"sources/{f.name}")
            zf.write(so, f"binaries/{plat}/{ident}.so")
    return zpath


def _ball_units(units: list[str]) -> str:
    """The unit definitions and default experiment the FMI 2 and FMI 3 ball descriptions share."""
    rows = "\n".join(f'    <Unit name="{u}"/>' for u in units)
    return f'  <UnitDefinitions>\n{rows}\n  </UnitDefinitions>\n  <DefaultExperiment startTime="0" stopTime="3"/>'


def _ball_xml2(ident: str, guid: str, units: list[str], variables: tuple[tuple[Any, ...], ...]) -> str:
    rows = []
    for vr, (name, caus, var, init, start, unit, der) in enumerate(variables):
        attrs = (f' unit="{unit}"' if unit else "") + (f' start="{start}"' if start is not None else "") + \
            (f' derivative="{der}"' if der else "")
        initial = f' initial="{init}"' if init else ""
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{caus}" variability="{var}"'
                    f'{initial}><Real{attrs}/></ScalarVariable>')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{ident}" guid="{guid}" generationTool="jointsim reference C"
  numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="{ident}" completedIntegratorStepNotNeeded="false"/>
{_ball_units(units)}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def _ball_xml3(ident: str, guid: str, units: list[str], variables: tuple[tuple[Any, ...], ...]) -> str:
    rows = [f'    <Float64 name="time" valueReference="{len(BALL_VARIABLES) + len(BALL_PUSH)}" causality="independent" '
            'variability="continuous"/>']
    for vr, (name, caus, var, init, start, unit, der) in enumerate(variables):
        attrs = (f' unit="{unit}"' if unit else "") + (f' start="{start}"' if start is not None else "") + \
            (f' derivative="{der - 1}"' if der else "")
        initial = f' initial="{init}"' if init else ""
        rows.append(f'    <Float64 name="{name}" valueReference="{vr}" causality="{caus}" variability="{var}"'
                    f'{initial}{attrs}/>')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{ident}" instantiationToken="{guid}"
  generationTool="jointsim reference C">
  <ModelExchange modelIdentifier="{ident}" needsCompletedIntegratorStep="true"/>
{_ball_units(units)}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="0"/>
    <Output valueReference="2"/>
    <Output valueReference="10"/>
    <Output valueReference="11"/>
    <ContinuousStateDerivative valueReference="1"/>
    <ContinuousStateDerivative valueReference="3"/>
    <InitialUnknown valueReference="1"/>
    <InitialUnknown valueReference="3"/>
    <EventIndicator valueReference="0"/>
  </ModelStructure>
</fmiModelDescription>
"""
