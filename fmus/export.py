"""Export a symbolic diagram (a closed-loop run with its RunConfig) as a standalone FMI 2.0
co-simulation FMU: CasADi generates C for one hyperperiod of the master algorithm and for the
exported outputs, our wrapper (c/fmi2_export.c) implements the FMI API, gcc builds a
binary that needs only libc and libm, and the FMU carries its C sources to be rebuilt elsewhere.

Inputs of the FMU are the diagram's unconnected inputs that have defaults (references, external
forces) unless others are named; they are held over each hyperperiod. Parameters are every
scalar of every block parameter, tunable. The FMU state is the master's state vector.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.sax import saxutils

import casadi as ca
import fmpy
import numpy as np
from jointsim.components.block import ModelError
from jointsim.systems.codegen import c_source
from jointsim.systems.layout import Params, RunLayout
from jointsim.systems.master import hyperperiod_map
from jointsim.systems.rate_groups import expandable
from jointsim.systems.results import atomic_write
from jointsim.systems.run_config import RunConfig
from jointsim.systems.stepper import Stepper

from .fmi_versions import FMI2, FMI3, VERSIONS
from .ssp_common import base_unit

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram

SRC = Path(__file__).with_name("c")  # the one folder of FMI C sources (ours and the reference FMUs')
HEADERS = (SRC / "js_runtime.h", SRC / "cs_core.h", SRC / "fmi2_common.h")  # included by the wrappers: in sources/ too


@dataclass
class Variable:
    name: str
    causality: str  # output | input | parameter | state | derivative (model exchange)
    unit: str
    start: float  # a derivative's: the value reference + 1 of its state (FMI 2.0 'derivative' index)
    min: float = -math.inf  # a parameter's bounds (Parameter lower/upper; positive: min 0, enforced > 0)
    max: float = math.inf
    positive: bool = False


def c_identifier(name: str) -> str:
    """The FMU's modelIdentifier for a model name: a C identifier (and file name), ASCII letters,
    digits and '_', starting with a letter."""
    ident = "".join(ch if ch.isascii() and ch.isalnum() else "_" for ch in name)
    return ident if ident[:1].isalpha() else f"m{ident}"


def escape(text: str) -> str:
    """``text`` for a double-quoted XML attribute: &, <, > and both quotes as entities."""
    return saxutils.escape(text, {'"': "&quot;", "'": "&apos;"})


def _signals(lay: RunLayout) -> list[str]:
    """Every signal of a run but a network's internal wiring (the default outputs)."""
    internal = {f"{p}.{n}" for p, b in lay.plan.blocks.items() for n, s in b.outputs_spec.items() if s.internal}
    return [n for n in lay.sig.slices if n not in internal]


def _free_inputs(diagram: Diagram) -> list[str]:
    flat = diagram.flatten()
    driven = flat.driven()
    return [f"{p}.{n}" for p, b in flat.blocks.items() for n, s in b.inputs.items()
            if (p, n) not in driven and s.default is not None]


def signal_outputs(diagram: Diagram, names: Sequence[str]) -> list[str] | None:
    """Those of ``names`` that are ports' signals of ``diagram`` (an experiment's main signal may be a
    recorded state, which no FMU output carries); None when none is: every block output then."""
    def is_signal(name: str) -> bool:
        try:
            path, port = diagram.resolve(name).split(".", 1)
            return port in diagram.flatten().blocks[path].outputs_spec
        except (ModelError, KeyError, ValueError):
            return False

    return [n for n in names if is_signal(n)] or None


def export_fmu(diagram: Diagram, path: str | Path, outputs: Sequence[str] | None = None,
               inputs: Sequence[str] | None = None, step: float | None = None,
               model_name: str | None = None, fmi_version: int = 2, params: Params | None = None,
               method: str | None = None) -> Path:
    """Build ``path`` (.fmu, FMI ``fmi_version`` 2 or 3 co-simulation), integrating as a run by
    ``method`` does (default: the diagram's run's; a multirate spec too). ``outputs``: signal
    names (default: every block output); ``inputs``: block inputs to expose (default: the
    unconnected ones with defaults); ``step`` (default: the diagram's run's); ``params``: parameter
    values over the blocks' own (the FMU's start values; the diagram is not changed)."""

    path = Path(path)
    if path.suffix != ".fmu":
        raise ModelError(f"export: {path} must end in .fmu")
    if fmi_version not in (FMI2.number, FMI3.number):
        raise ModelError(f"export: FMI version {fmi_version} is not supported (2 or 3)")
    in_names = list(_free_inputs(diagram) if inputs is None else inputs)
    opened = {tuple(diagram.resolve(n).split(".", 1)) for n in in_names}
    plan = diagram.plan(step or diagram.run.step, open_inputs=opened)  # type: ignore[arg-type]
    if not plan.symbolic:
        raise ModelError("export: only diagrams of symbolic blocks can be exported (FMU blocks inside)")
    lay = RunLayout(plan)
    inject: dict[tuple[str, str], int] = {}
    variables: list[Variable] = []
    w0: list[float] = []
    for name in in_names:
        leaf = plan.networks.leaf(diagram.resolve(name))
        pth, port = leaf.split(".", 1)
        spec = plan.blocks[pth].inputs.get(port)
        if spec is None:
            raise ModelError(f"export: '{name}' is not an input")
        inject[(pth, port)] = spec.size
        default = spec.default or (0.0,) * spec.size
        for i in range(spec.size):
            w0.append(float(default[i]))
    out_names = list(outputs) if outputs else _signals(lay)
    out_slices = []
    for name in out_names:
        leaf = plan.networks.leaf(diagram.resolve(name)) if "." in name else name
        if leaf not in lay.sig.slices:
            raise ModelError(f"export: output '{name}' is not a signal of the diagram")
        out_slices.append((name, leaf, lay.sig.slices[leaf]))
    method = method or diagram.run.method
    if not expandable(method):
        raise ModelError(f"export: method '{method}' solves an implicit step by Newton's method, which the "
                         "FMU's generated C does not hold; export with an explicit method (method='rk4')")
    hyper_w, eng = hyperperiod_map(lay, opened=inject, method=method)
    X = ca.MX.sym("X", lay.X.size)
    P = ca.MX.sym("P", lay.P.size)
    Xn, sig0 = hyper_w(X, P, eng.W)
    y = ca.vertcat(*[sig0[sl] for _, _, sl in out_slices]) if out_slices else ca.MX(0, 1)
    f_step = ca.Function("js_step", [X, P, eng.W], [Xn]).expand()
    f_out = ca.Function("js_out", [X, P, eng.W], [y]).expand()

    def unit_of(leaf: str) -> str:
        pth, port = leaf.split(".", 1)
        return plan.blocks[pth].port(port).unit or ""

    y_vars = [Variable(f"{name}[{i}]" if sl.stop - sl.start > 1 else name, "output", unit_of(leaf), 0.0)
              for name, leaf, sl in out_slices for i in range(sl.stop - sl.start)]
    w_vars = []
    for name in in_names:
        leaf = plan.networks.leaf(diagram.resolve(name))
        pth, port = leaf.split(".", 1)
        spec = plan.blocks[pth].inputs[port]
        for i in range(spec.size):
            w_vars.append(Variable(f"{name}[{i}]" if spec.size > 1 else name, "input", spec.unit or "", 0.0))
    for v, s0 in zip(w_vars, w0):
        v.start = s0
    p_vars, p0, x0 = [], lay.p0(params), lay.x0(params)
    for pth, sl in lay.p.items():
        blk = plan.blocks[pth]
        for prm in blk.parameters:
            psl = blk.model.p_layout.slices[prm.name]
            n = psl.stop - psl.start
            lower = 0.0 if prm.positive and prm.lower is None else prm.lower
            for i in range(n):
                label = plan.networks.parameter(pth, prm.name) + (f"[{i}]" if n > 1 else "")
                p_vars.append(Variable(label, "parameter", element_unit(prm.unit, i, n),
                                       float(p0[sl.start + psl.start + i]),
                                       -math.inf if lower is None else float(lower),
                                       math.inf if prm.upper is None else float(prm.upper), prm.positive))
    variables = _unique_names(y_vars + w_vars + p_vars)
    # output dependencies on inputs: the Jacobian's sparsity (direct feedthrough)
    dep = ca.jacobian(y, eng.W).sparsity() if eng.W.numel() and y.numel() else None
    feed = {r: [] for r in range(len(y_vars))}
    if dep is not None:
        rows, cols = dep.get_triplet()
        for r, c in zip(rows, cols):
            feed[r].append(c)
    init = _initial_dependencies(y, X, P, feed, len(y_vars), len(w_vars), _states_from_parameters(lay))
    name = model_name or diagram.name
    ident = c_identifier(name)
    code = c_source("model", f_step, f_out)
    run = diagram.run
    h_hyper = plan.step * plan.hyperperiod
    guid = _guid(code, name, fmi_version, x0, p0, variables, h_hyper)
    info = _model_info(x0, p0, np.asarray(w0), len(y_vars), plan.step, h_hyper, guid, p_vars,
                       _states_from_parameters(lay))
    if fmi_version == 2:
        xml = _model_description(ident, name, guid, variables, feed, len(y_vars), run, h_hyper, init)
        wrapper, stubs, plat = SRC / "fmi2_export.c", SRC / "fmi2_cs_unsupported.c", fmpy.platform
    else:
        xml = _model_description3(ident, name, guid, variables, feed, len(y_vars), run, h_hyper, init)
        wrapper, stubs, plat = SRC / "fmi3_export.c", SRC / "fmi3_unsupported.c", fmpy.platform_tuple
    extra = {"sources/buildDescription.xml": _build_description(ident, ["model.c", wrapper.name, stubs.name])} \
        if fmi_version == 3 else {}
    return _package(path, ident, xml, code, info, wrapper, stubs, plat, extra)


def _initial_dependencies(y: Any, X: Any, P: Any, feed: dict[int, list[int]], ny: int, nw: int,
                          x_from_p: list[tuple[int, int]]) -> dict[int, list[int]]:
    """Per output, the variables (positions in ModelVariables: inputs, then parameters) it depends on
    in initialisation mode: the inputs it feeds through from, the parameters in its equations and
    those that set a state it reads (a state's start parameter, X_FROM_P)."""
    out = {r: [ny + c for c in feed[r]] for r in range(ny)}
    if not ny or not P.numel():
        return out
    rows, cols = ca.jacobian(y, P).sparsity().get_triplet()
    for r, c in zip(rows, cols):
        out[r].append(ny + nw + c)
    reads = {}
    rows, cols = ca.jacobian(y, X).sparsity().get_triplet()
    for r, c in zip(rows, cols):
        reads.setdefault(c, set()).add(r)
    for x, p in x_from_p:
        for r in reads.get(x, ()):
            out[r].append(ny + nw + p)
    return {r: sorted(set(v)) for r, v in out.items()}


def _package(path: Path, ident: str, xml: str, code: str, info: str, wrapper: Path, stubs: Path, plat: str,
             extra: dict[str, str]) -> Path:
    """Compile the generated model with its wrapper and zip the FMU (binary + sources), atomically."""
    sources = ["model.c", wrapper.name, stubs.name]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "model.c").write_text(code)
        (work / "model_info.h").write_text(info)
        so = work / f"{ident}.so"
        _compile(work, so, wrapper, stubs)
        # atomic, with a temporary name of its own: a failed export leaves no half-written FMU, and two
        # exports to one path never write into one file
        with atomic_write(path, "wb") as raw, zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.write(so, f"binaries/{plat}/{ident}.so")
            for f in ("model.c", "model_info.h"):
                zf.write(work / f, f"sources/{f}")
            for f in (wrapper, stubs, *HEADERS):
                zf.write(f, f"sources/{f.name}")
            for name, text in extra.items():
                zf.writestr(name, text)
            zf.writestr("sources/README.txt", f"Rebuild: cc -shared -fPIC -O2 -I<FMI headers> "
                        f"{' '.join(sources)} -o {ident}.so -lm\n")
    return path


def _build_description(ident: str, sources: list[str]) -> str:
    files = "".join(f'      <SourceFile name="{f}"/>\n' for f in sources)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{ident}">
    <SourceFileSet language="C99">
{files}    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def _compile(work: Path, so: Path, wrapper: Path, stubs: Path) -> None:
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise ModelError("export: building an FMU needs gcc on PATH")
    headers = Path(fmpy.__file__).parent / "c-code"
    exports = work / "exports.map"  # only the FMI functions are visible; CasADi's js_* stay internal
    exports.write_text("{ global: fmi2*; fmi3*; local: *; };\n")
    cmd = [gcc, "-shared", "-fPIC", "-O1", f"-I{work}", f"-I{headers}", str(work / "model.c"),
           str(wrapper), str(stubs), f"-Wl,--version-script={exports}", "-o", str(so), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ModelError(f"export: gcc failed:\n{proc.stderr[-3000:]}")


def _c_array(values: np.ndarray) -> str:
    def c(v: float) -> str:
        return repr(v) if math.isfinite(v) else ("INFINITY" if v > 0 else "-INFINITY")

    vals = ", ".join(c(float(v)) for v in np.ravel(values)) or "0.0"
    return "{" + vals + "}"


def _model_info(x0: np.ndarray, p0: np.ndarray, w0: np.ndarray, ny: int, h_base: float, h_hyper: float,
                guid: str, p_vars: list[Variable] | None = None, x_from_p: list[tuple[int, int]] | None = None) -> str:
    p_vars, x_from_p = p_vars or [], x_from_p or []
    names = ", ".join('"' + v.name.replace("\\", "\\\\").replace('"', '\\"') + '"' for v in p_vars) or '""'
    pairs = ", ".join(f"{{{x}, {p}}}" for x, p in x_from_p) or "{0, 0}"
    return "\n".join([
        "/* generated by fmus/export.py */",
        f"#define NX {x0.size}", f"#define NP {p0.size}", f"#define NW {w0.size}", f"#define NY {ny}",
        f"#define H_BASE {h_base!r}", f"#define H_HYPER {h_hyper!r}", f'#define MODEL_GUID "{guid}"',
        f"#define X0_VALUES {_c_array(x0)}", f"#define P0_VALUES {_c_array(p0)}",
        f"#define W0_VALUES {_c_array(w0)}",
        f"#define P_MIN_VALUES {_c_array(np.array([v.min for v in p_vars]))}",
        f"#define P_MAX_VALUES {_c_array(np.array([v.max for v in p_vars]))}",
        "#define P_POSITIVE_VALUES {" + (", ".join(str(int(v.positive)) for v in p_vars) or "0") + "}",
        f"#define P_NAME_VALUES {{{names}}}", f"#define N_X_FROM_P {len(x_from_p)}",
        f"#define X_FROM_P_VALUES {{{pairs}}}", ""])


def _guid(code: str, name: str, fmi_version: int, x0: np.ndarray, p0: np.ndarray, variables: list[Variable],
          h_hyper: float) -> str:
    """A GUID per content: the generated code, the start state and parameter values, the variables
    (names, causality, units, bounds), the model name and FMI version: two FMUs that differ in any of
    them never share one (masters cache FMUs by GUID)."""
    h = hashlib.sha256()
    for part in (code, name, str(fmi_version), repr(x0.tolist()), repr(p0.tolist()), repr(h_hyper),
                 repr([(v.name, v.causality, v.unit, v.start, v.min, v.max) for v in variables])):
        h.update(part.encode())
        h.update(b"\0")
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def _unique_names(variables: list[Variable]) -> list[Variable]:
    """FMI 2.0 section 2.2.7: variable names are unique. A parameter named like a port of its block
    (``pulse.wrench`` both output and parameter) is exported as ``pulse.wrench_parameter``."""
    taken = {v.name for v in variables if v.causality != "parameter"}
    for v in variables:
        if v.causality == "parameter" and v.name in taken:
            base, bracket, index = v.name.partition("[")
            v.name = f"{base}_parameter" + (bracket + index if bracket else "")
    names = [v.name for v in variables]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ModelError(f"export: variable names {', '.join(dupes)} occur twice (FMI 2.0 section 2.2.7)")
    return variables


def _states_from_parameters(lay: RunLayout) -> list[tuple[int, int]]:
    """(state index in X, parameter index in P) for every state entry that starts from a parameter
    (``add_state(start="name")``): the FMU copies them when it leaves initialisation mode, so a start
    parameter set before then moves the start, as in the jointsim run."""
    pairs = []
    for path, xsl in {**lay.xc, **lay.xd}.items():
        blk = lay.plan.blocks[path]
        for sname, ssl in blk.model.x_layout.slices.items():
            start = blk.states[sname].start
            if isinstance(start, str):
                psl = blk.model.p_layout.slices[start]
                n, m = ssl.stop - ssl.start, psl.stop - psl.start
                pairs += [(xsl.start + ssl.start + i, lay.p[path].start + psl.start + (i if m == n else 0))
                          for i in range(n)]
    return pairs


def element_unit(unit: str, i: int, n: int) -> str:
    """The unit of element ``i`` of an ``n``-element parameter: its own where the parameter lists one
    per element ('N.m, N.m, N.m.s/rad, N.m'), else the parameter's."""
    parts = [u.strip() for u in unit.split(",")]
    return parts[i] if n > 1 and len(parts) == n else unit


def _fmi_units(units: Iterable[str]) -> list[str]:
    """The units worth declaring: products of SI units (ssp_common.base_unit), not dimensionless "1",
    alternatives "a|b", placeholders "(of y)" or lists "a, b"."""
    return sorted({u for u in units if base_unit(u)})


def _unit_definitions(units: list[str]) -> str:
    """<UnitDefinitions>: each unit once, with its SI base-unit exponents (FMI 2.0 and 3.0 alike)."""
    if not units:
        return ""
    rows = "".join(f'    <Unit name="{escape(u)}"><BaseUnit '
                   + " ".join(f'{b}="{e}"' for b, e in sorted((base_unit(u) or {}).items())) + "/></Unit>\n"
                   for u in units)
    return f"  <UnitDefinitions>\n{rows}  </UnitDefinitions>\n"


def _cs_default_experiment(run: RunConfig, h_hyper: float) -> str:
    """The run's stop time, and its output step rounded to whole hyperperiods (co-simulation)."""
    n = max(1, round((run.output_step or h_hyper) / h_hyper))
    stop = float(run.t_end or 1.0)
    return f'  <DefaultExperiment startTime="0" stopTime="{stop!r}" stepSize="{n * h_hyper!r}"/>'


# causality -> (its attributes, whether the variable carries a start value): FMI 2.0 and 3.0 alike
_CAUSALITY = {"output": ('causality="output" variability="continuous" initial="calculated"', False),
              "input": ('causality="input" variability="continuous"', True),
              "parameter": ('causality="parameter" variability="tunable"', True),
              "state": ('causality="local" variability="continuous" initial="exact"', True),
              "derivative": ('causality="local" variability="continuous" initial="calculated"', False)}


def _variable_rows(variables: list[Variable], units: list[str], fmi_version: int) -> list[str]:
    """The <ModelVariables> rows, value reference = position: ScalarVariable/Real in FMI 2.0, Float64 in 3.0."""
    rows = []
    for vr, v in enumerate(variables):
        attrs, has_start = _CAUSALITY[v.causality]
        unit = f' unit="{escape(v.unit)}"' if v.unit in units else ""
        start = f' start="{v.start!r}"' if has_start else ""
        if v.causality == "derivative":
            start = f' derivative="{int(v.start)}"'
        if v.causality == "parameter":
            start += (f' min="{v.min!r}"' if math.isfinite(v.min) else "") + \
                (f' max="{v.max!r}"' if math.isfinite(v.max) else "")
        head = f'name="{escape(v.name)}" valueReference="{vr}" {attrs}'
        real = VERSIONS[fmi_version].real
        rows.append(f"    <ScalarVariable {head}><{real}{unit}{start}/></ScalarVariable>" if fmi_version == 2
                    else f"    <{real} {head}{unit}{start}/>")
    return rows


CS2_SOURCES = ("model.c", "fmi2_export.c", "fmi2_cs_unsupported.c")  # what a source build compiles (FMI 2)


def _source_files() -> str:
    """FMI 2.0 <SourceFiles>: the C files that build the binary (headers sit beside them)."""
    return "\n".join(f'      <File name="{f}"/>' for f in CS2_SOURCES)


def _model_description(ident: str, name: str, guid: str, variables: list[Variable], feed: dict[int, list[int]],
                       ny: int, run: RunConfig, h_hyper: float, init: dict[int, list[int]]) -> str:
    units = _fmi_units(v.unit for v in variables)
    rows = _variable_rows(variables, units, 2)
    first_input = ny + 1
    outs = "\n".join(f'      <Unknown index="{i + 1}" dependencies="'
                     + " ".join(str(first_input + c) for c in sorted(feed[i])) + '"/>' for i in range(ny))
    inits = "\n".join(f'      <Unknown index="{i + 1}" dependencies="' + " ".join(str(1 + v) for v in init[i]) + '"/>'
                      for i in range(ny))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{FMI2.name}" modelName="{escape(name)}" {FMI2.token}="{guid}" generationTool="jointsim"
  numberOfEventIndicators="0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="false"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" canBeInstantiatedOnlyOncePerProcess="false">
    <SourceFiles>
{_source_files()}
    </SourceFiles>
  </CoSimulation>
{_unit_definitions(units)}{_cs_default_experiment(run, h_hyper)}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outs}
    </Outputs>
    <InitialUnknowns>
{inits}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def _model_description3(ident: str, name: str, guid: str, variables: list[Variable], feed: dict[int, list[int]],
                        ny: int, run: RunConfig, h_hyper: float, init: dict[int, list[int]]) -> str:
    units = _fmi_units(v.unit for v in variables)
    rows = [f'    <{FMI3.real} name="time" valueReference="{len(variables)}" causality="independent" '
            'variability="continuous"/>', *_variable_rows(variables, units, 3)]
    deps = {i: " ".join(str(ny + c) for c in sorted(feed[i])) for i in range(ny)}
    outs = "\n".join(f'    <Output valueReference="{i}" dependencies="{deps[i]}"/>' for i in range(ny))
    inits = "\n".join(f'    <InitialUnknown valueReference="{i}" dependencies="{" ".join(map(str, init[i]))}"/>'
                      for i in range(ny))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{FMI3.name}" modelName="{escape(name)}" {FMI3.token}="{guid}"
  generationTool="jointsim" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="false"
    fixedInternalStepSize="{h_hyper!r}" canGetAndSetFMUState="true" canSerializeFMUState="true"
    canBeInstantiatedOnlyOncePerProcess="false" providesIntermediateUpdate="false" hasEventMode="false"/>
{_unit_definitions(units)}{_cs_default_experiment(run, h_hyper)}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
{outs}
{inits}
  </ModelStructure>
</fmiModelDescription>
"""


def export_model_exchange(diagram: Diagram, path: str | Path, outputs: Sequence[str] | None = None,
                          inputs: Sequence[str] | None = None, model_name: str | None = None,
                          params: Params | None = None) -> Path:
    """FMI 2.0 model exchange for a purely continuous symbolic diagram: the importer integrates
    the continuous states; our generated C gives the derivatives and the outputs. ``params``: parameter
    values over the blocks' own."""

    path = Path(path)
    in_names = list(_free_inputs(diagram) if inputs is None else inputs)
    opened = list(dict.fromkeys(tuple(diagram.resolve(n).split(".", 1)) for n in in_names))  # ordered
    sampled = [p for p, b in diagram.flatten().blocks.items() if not b.is_symbolic or b.is_discrete]
    if sampled:
        raise ModelError(f"export (model exchange): only continuous symbolic blocks, not {', '.join(sampled)}")
    plan = diagram.plan(1.0, open_inputs=set(opened))  # type: ignore[arg-type]  # any step: no sampling
    opened = [tuple(plan.networks.leaf(f"{p}.{port}").split(".", 1)) for p, port in opened]
    lay = RunLayout(plan)
    sizes = [plan.blocks[p].inputs[port].size for p, port in opened]
    st = Stepper(lay, "rk4", dict(zip(opened, sizes)))  # type: ignore[arg-type]
    W = st.W
    t = ca.MX.sym("t")
    xc = ca.MX.sym("x", sum(sl.stop - sl.start for sl in lay.xc.values()))
    P = ca.MX.sym("P", lay.P.size)
    X = ca.vertcat(ca.MX.zeros(1), xc, ca.MX.zeros(lay.X.size - 1 - xc.numel()))
    der = st.continuous_rhs(t, xc, X, P, {})
    outs, _ = st.eval_symbolic(t, X, P, {}, plan.order)
    sig = ca.vertcat(*[outs[p] for p in plan.order if lay.block_sig[p].stop > lay.block_sig[p].start])
    out_names = list(outputs) if outputs else _signals(lay)
    leaves = [plan.networks.leaf(diagram.resolve(n)) for n in out_names]
    slices = [(n, leaf, lay.sig.slices[leaf]) for n, leaf in zip(out_names, leaves)]
    y = ca.vertcat(*[sig[sl] for _, _, sl in slices])
    f_der = ca.Function("js_der", [t, xc, P, W], [der]).expand()
    f_out = ca.Function("js_out", [t, xc, P, W], [y]).expand()
    code = c_source("model", f_der, f_out)
    x0 = lay.x0(params)[1: 1 + xc.numel()]
    w0 = np.concatenate([np.asarray(plan.blocks[p].inputs[port].default or [0.0] * plan.blocks[p].inputs[port].size,
                                    float) for p, port in opened]) if opened else np.zeros(0)
    guid = "{" + str(uuid.UUID(hashlib.sha256((code + repr(x0.tolist())).encode()).hexdigest()[:32])) + "}"
    name = model_name or diagram.name
    ident = c_identifier(name)
    unit = {n: plan.blocks[leaf.split(".", 1)[0]].port(leaf.split(".", 1)[1]).unit or "" for n, leaf, _ in slices}
    rows: list[Variable] = []
    ny = sum(sl.stop - sl.start for _, _, sl in slices)
    for n, _, sl in slices:
        for i in range(sl.stop - sl.start):
            rows.append(Variable(f"{n}[{i}]" if sl.stop - sl.start > 1 else n, "output", unit[n], 0.0))
    k_in = 0
    for (p, port), n_in in zip(opened, sizes):
        for i in range(n_in):
            rows.append(Variable(f"{p}.{port}" + (f"[{i}]" if n_in > 1 else ""), "input",
                                 plan.blocks[p].inputs[port].unit or "", float(w0[k_in])))
            k_in += 1
    p0 = lay.p0(params)
    for pth, sl in lay.p.items():
        blk = plan.blocks[pth]
        for prm in blk.parameters:
            psl = blk.model.p_layout.slices[prm.name]
            for i in range(psl.stop - psl.start):
                label = plan.networks.parameter(pth, prm.name) + (f"[{i}]" if psl.stop - psl.start > 1 else "")
                rows.append(Variable(label, "parameter", element_unit(prm.unit, i, psl.stop - psl.start),
                                     float(p0[sl.start + psl.start + i])))
    s0 = len(rows)
    state_names = []
    for pth in lay.xc:
        blk = plan.blocks[pth]
        for sname, ssl in blk.model.x_layout.slices.items():
            for i in range(ssl.stop - ssl.start):
                state_names.append(f"{pth}.{sname}" + (f"[{i}]" if ssl.stop - ssl.start > 1 else ""))
    rows += [Variable(f"state({sn})", "state", "", float(x0[i])) for i, sn in enumerate(state_names)]
    rows += [Variable(f"der({sn})", "derivative", "", s0 + i + 1) for i, sn in enumerate(state_names)]
    units = _fmi_units(r.unit for r in rows)
    xml_vars = _variable_rows(rows, units, 2)
    nx = len(state_names)
    outs_xml = "\n".join(f'      <Unknown index="{i + 1}"/>' for i in range(ny))
    ders_xml = "\n".join(f'      <Unknown index="{s0 + nx + i + 1}"/>' for i in range(nx))
    init_xml = "\n".join([f'      <Unknown index="{i + 1}"/>' for i in range(ny)]
                         + [f'      <Unknown index="{s0 + nx + i + 1}"/>' for i in range(nx)])
    stop = float(diagram.run.t_end or 1.0)
    xml = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{FMI2.name}" modelName="{escape(name)}" {FMI2.token}="{guid}" generationTool="jointsim"
  numberOfEventIndicators="0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="{ident}" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    completedIntegratorStepNotNeeded="true"/>
{_unit_definitions(units)}  <DefaultExperiment startTime="0" stopTime="{stop!r}"/>
  <ModelVariables>
{chr(10).join(xml_vars)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outs_xml}
    </Outputs>
    <Derivatives>
{ders_xml}
    </Derivatives>
    <InitialUnknowns>
{init_xml}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
    info = "\n".join(["/* generated by fmus/export.py (model exchange) */", f"#define NX {nx}", f"#define NP {p0.size}",
                      f"#define NW {w0.size}", f"#define NY {ny}", f'#define MODEL_GUID "{guid}"',
                      f"#define X0_VALUES {_c_array(x0)}", f"#define P0_VALUES {_c_array(p0)}",
                      f"#define W0_VALUES {_c_array(w0)}", ""])
    return _package(path, ident, xml, code, info, SRC / "fmi2_me_export.c", SRC / "fmi2_me_unsupported.c",
                    fmpy.platform, {})
