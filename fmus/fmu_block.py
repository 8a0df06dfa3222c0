"""FMUBlock: any FMI 2.0 / 3.0 co-simulation FMU as a black-box block of a diagram.

Ports come from the modelDescription (Real/Float64 inputs and outputs, with their units; an FMU
that declares no unit gives ports that connect to anything, with a warning), feedthrough from the
declared output dependencies, parameters from its Real parameters. Each run instantiates the FMU
in a private temporary folder and frees it afterwards, so the block itself holds no run state.
Stepping uses preallocated buffers and the raw FMI calls (one set, one doStep, one get per step).
"""

from __future__ import annotations

import ctypes
import re
import shutil
import unicodedata
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
from fmpy.model_description import read_model_description
from jointsim.components.block import Block, ModelError, Parameter
from jointsim.components.ports import Boolean, Integer, PortSpec, quantity_for_unit
from jointsim.systems.errors import SimulationEnded, SimulationError
from jointsim.systems.exact_integers import EXACT_INTEGER

from .archive import ArchiveError, check_archive, extract_private
from .crash_report import watch as watch_for_crashes
from .cycle import bind as bind_cycle_call
from .isolation import DEFAULT_TIMEOUT, IsolatedRuntime

BITS64 = ("Int64", "UInt64")  # FMI 3 types whose values travel exactly beside the float64 signals
MAX_NAME = 1024  # characters of an FMU variable name that becomes a port (and a column of every result file)
STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
FMI2_TERMINATED = 3  # fmi2StatusKind fmi2Terminated
FMI2_LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind fmi2LastSuccessfulTime


class FMUError(ModelError):
    """An FMU file cannot be used: missing, corrupt, wrong kind or version, no binary."""


class FMUBlock(Block):
    """A co-simulation FMU as a block. ``communication_step`` [s] defaults to the base step;
    ``"default"`` takes the FMU's DefaultExperiment stepSize (multi-rate diagrams). The FMU's own
    clock starts at its DefaultExperiment startTime: diagram time t is FMU time startTime + t."""

    is_symbolic = False

    def __init__(self, name: str, path: str | Path, communication_step: float | str | None = None,
                 input_defaults: bool | dict[str, Any] = False, isolate: bool = False,
                 fmu_timeout: float = DEFAULT_TIMEOUT, fmi_type: str | None = None, **params: Any) -> None:
        """``input_defaults``: True: inputs left unconnected take their start values (running an FMU
        alone); a dict (FMU variable name -> value): only those inputs have a default. ``isolate``:
        run the FMU's code in a child process (fmus.isolation), where a crash or a call that takes
        longer than ``fmu_timeout`` [s] becomes a SimulationError instead of ending jointsim.
        ``fmi_type``: "CoSimulation" or "ModelExchange" (fmpy's names) for an FMU that offers both;
        default co-simulation where it has it."""
        self.path = Path(path)
        self.input_defaults = input_defaults
        if not fmu_timeout > 0:
            raise FMUError(f"FMU block {name}: fmu_timeout must be > 0 s, got {fmu_timeout!r}")
        self.isolate, self.fmu_timeout = isolate, float(fmu_timeout)
        try:
            members = {m.filename for m in check_archive(self.path, "FMU")}
            version = _declared_version(self.path)
            if version not in RUNTIMES:
                raise FMUError(f"FMU {self.path}: FMI version {version} is not supported (expected 2.0 or 3.0)")
            md = read_model_description(str(self.path), validate=False)
        except ArchiveError as exc:
            raise FMUError(str(exc)) from None
        except FMUError:
            raise
        except Exception as exc:  # fmpy raises plain exceptions for bad XML
            raise FMUError(f"FMU {self.path}: cannot read modelDescription.xml: {exc}") from None
        self.md = md
        self.version = md.fmiVersion
        if self.version not in RUNTIMES:
            raise FMUError(f"FMU {self.path}: FMI version {self.version} is not supported "
                           "(expected 2.0 or 3.0)")
        if getattr(md, "scheduledExecution", None) is not None and md.coSimulation is None and \
                md.modelExchange is None:
            raise FMUError(f"FMU {self.path}: FMI 3 Scheduled Execution is not supported (jointsim activates no "
                           "model partitions or clocks); export it for co-simulation or model exchange")
        clocks = [v.name for v in md.modelVariables if v.type == "Clock"]
        if clocks:
            raise FMUError(f"FMU {self.path}: clocked FMUs are not supported (jointsim does not run FMI 3 event "
                           f"mode or activate clocks: {', '.join(clocks)})")
        if md.coSimulation is None and md.modelExchange is None:
            raise FMUError(f"FMU {self.path}: neither a co-simulation nor a model-exchange interface")
        chosen = _interface(md, fmi_type, self.path)
        self.fmi_type = "CoSimulation" if chosen is md.coSimulation else "ModelExchange"
        self.interface = "co-simulation" if self.fmi_type == "CoSimulation" else "model exchange"
        ident = chosen.modelIdentifier
        self.model_identifier = ident
        plat = RUNTIMES[self.version].platform
        binary = f"binaries/{plat}/{ident}{fmpy.sharedLibraryExtension}"
        if binary not in members:
            have = sorted({m.split("/")[1] for m in members if m.startswith("binaries/") and m.count("/") >= 2})
            raise FMUError(f"FMU {self.path}: no binary for this platform ({binary}); "
                           f"it has: {', '.join(have) or 'no binaries'}")
        self._vars = {v.name: v for v in md.modelVariables}
        usable = [v for v in md.modelVariables if kind_of(v) is not None]
        long = next((v.name for v in usable if len(v.name) > MAX_NAME), None)
        if long is not None:  # a result file (.npz, a zip) names its members in at most 64 KiB
            raise FMUError(f"FMU {self.path}: variable name of {len(long):,} characters ('{long[:40]}...'); "
                           f"jointsim takes names of up to {MAX_NAME} characters")
        try:
            self.parameters = tuple(
                Parameter(v.name, _parameter_default(v), _unit(v) or "1", v.description or "",
                          lower=_bound(v, "min"), upper=_bound(v, "max"))  # the FMU's own min/max, checked as ours
                for v in usable if v.causality == "parameter")
            for v in usable:
                if v.causality == "input" and v.start is not None:
                    _starts(v)
        except FMUError as exc:
            raise FMUError(f"FMU {self.path}: {exc}") from None
        self._in = [v for v in usable if v.causality == "input"]
        self._out = [v for v in usable if v.causality == "output"]
        skipped = [f"{v.name} ({v.type})" for v in md.modelVariables
                   if v.causality in ("input", "output", "parameter") and kind_of(v) is None]
        if skipped:
            warnings.warn(f"FMU {self.path}: variables of a type a diagram signal cannot carry are left out: "
                          f"{', '.join(skipped)}", stacklevel=2)
        experiment = md.defaultExperiment
        self.start_time = float(experiment.startTime) if experiment and experiment.startTime else 0.0
        # what the FMU's DefaultExperiment says of a run: its length and step (None where it is silent)
        self.default_t_end = float(experiment.stopTime) - self.start_time if experiment and experiment.stopTime \
            else None
        self.default_step = float(experiment.stepSize) if experiment and experiment.stepSize else None
        if communication_step == "default":
            if not (experiment and experiment.stepSize):
                raise FMUError(f"FMU {self.path}: communication_step='default' but its DefaultExperiment "
                               "declares no stepSize")
            communication_step = float(experiment.stepSize)
        elif isinstance(communication_step, str):
            raise FMUError(f"FMU block {name}: communication_step must be a number of seconds or 'default', "
                           f"got '{communication_step}'")
        super().__init__(name, sample_period=communication_step, **params)

    @property
    def port_aliases(self) -> dict[str, str]:
        """The FMU's own variable names -> our port names, where they differ (Diagram.connect and
        results take the own names too)."""
        return {own: port for own, port in self._ports.items() if own != port}

    def declare(self) -> None:
        self._ports = port_names([v.name for v in self._in + self._out])
        given = self.input_defaults if isinstance(self.input_defaults, dict) else {}
        for v in self._in:
            default = None
            if v.name in given:
                default = tuple(np.broadcast_to(np.asarray(given[v.name], float), (size_of(v),)))
            elif self.input_defaults is True and v.start is not None:
                default = tuple(_starts(v))
            self._add_port(PortSpec(self._ports[v.name], "in", _quantity(v), size_of(v), default))
        for v in self._out:
            self._add_port(PortSpec(self._ports[v.name], "out", _quantity(v), size_of(v)))

    def feedthrough(self) -> set[tuple[str, str]]:
        """From the modelDescription's output dependencies (undeclared: every input)."""
        inputs = {self._ports[v.name] for v in self._in}
        pairs = set()
        for unknown in self.md.outputs:
            out = self._ports.get(unknown.variable.name)
            if out not in self.outputs_spec:
                continue
            deps = unknown.dependencies
            names = inputs if deps is None else {self._ports.get(d.name) for d in deps} & inputs
            pairs.update((u, out) for u in names)
        return pairs

    def instantiate(self, step: float, t_end: float, values: dict[str, Any] | None = None,
                    inputs: np.ndarray | None = None, unzipped: str | Path | None = None,
                    exact_inputs: dict[int, int] | None = None) -> Any:
        """A live instance for one run; ``values``: this run's parameter values (default the block's),
        ``inputs``: the inputs at the start, set in initialisation mode (so the FMU initialises with them),
        ``unzipped``: a folder the FMU is already extracted into (the isolation's child);
        ``exact_inputs``: input element -> the exact 64-bit integer a source FMU gave it."""
        if self.isolate:
            return IsolatedRuntime(self, step, t_end, values, inputs, self.fmu_timeout)
        runtime = (MODEL_EXCHANGE if self.interface == "model exchange" else RUNTIMES)[self.version]
        return runtime(self, step, t_end, values, inputs, unzipped, exact_inputs)

    def exact_outputs(self) -> list[tuple[str, int, int]]:
        """(port, offset in the block's output vector, elements) of each 64-bit integer output."""
        return [(self._ports[v.name], at, n) for v, at, n in bits64(self._out)]

    def exact_input_elements(self) -> set[int]:
        """The elements of the block's input vector that are 64-bit integers (they take an exact value
        from a 64-bit output)."""
        return {at + e for _, at, n in bits64(self._in) for e in range(n)}


def _declared_version(path: Path) -> str:
    """fmiVersion of modelDescription.xml, read before fmpy parses the rest."""
    import zipfile
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(path) as zf:
        if "modelDescription.xml" not in zf.namelist():
            raise FMUError(f"FMU {path}: no modelDescription.xml")
        try:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        except ET.ParseError as exc:
            raise FMUError(f"FMU {path}: modelDescription.xml is not valid XML: {exc}") from None
    return root.get("fmiVersion", "unknown")


REAL_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def kind_of(v: Any) -> str | None:
    """'real', 'integer' or 'boolean': how a variable travels as a diagram signal (None: String,
    Binary and Clock variables, which no signal carries)."""
    if v.type in REAL_TYPES:
        return "real"
    if v.type in INTEGER_TYPES:
        return "integer"
    return "boolean" if v.type == "Boolean" else None


def size_of(v: Any) -> int:
    """Elements of a variable: the product of its FMI 3 <Dimension>s (1 for a scalar)."""
    return int(np.prod(v.shape)) if getattr(v, "shape", None) else 1


def _starts(v: Any) -> list[float]:
    """A variable's start values as floats: FMI 3 arrays list them separated by spaces; booleans are
    'true'/'false' (or 1/0)."""
    text = str(v.start).strip()
    words = text.split() if text else []
    try:
        out = [1.0 if w.lower() == "true" else 0.0 if w.lower() == "false" else float(w) for w in words]
    except ValueError:
        raise FMUError(f"variable {v.name}: start value {text!r} is not a number") from None
    n = size_of(v)
    if len(out) == 1 and n > 1:
        out = out * n
    if len(out) != n:
        raise FMUError(f"variable {v.name}: {len(out)} start values for {n} elements")
    return out


FMI_TYPES = ("CoSimulation", "ModelExchange")


def _interface(md: Any, fmi_type: str | None, path: Path) -> Any:
    """The interface element of ``md`` that ``fmi_type`` asks for (default: co-simulation if offered)."""
    if fmi_type is None:
        return md.coSimulation or md.modelExchange
    if fmi_type not in FMI_TYPES:
        raise FMUError(f"FMU {path}: fmi_type '{fmi_type}' must be one of {', '.join(FMI_TYPES)}")
    chosen = md.coSimulation if fmi_type == "CoSimulation" else md.modelExchange
    if chosen is None:
        have = "ModelExchange" if md.modelExchange is not None else "CoSimulation"
        raise FMUError(f"FMU {path}: fmi_type {fmi_type} asked, but the FMU offers {have} only")
    return chosen


def _bound(v: Any, which: str) -> float | None:
    """A variable's declared ``min`` or ``max`` as a number (None when it declares none)."""
    value = getattr(v, which, None)
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        raise FMUError(f"variable {v.name}: {which}={value!r} is not a number") from None


def exact_starts(v: Any) -> list[int]:
    """A 64-bit integer variable's start values exactly (float would round those beyond 2^53)."""
    words = str(v.start).split()
    n = size_of(v)
    try:
        ints = [int(w) for w in words]
    except ValueError:
        raise FMUError(f"variable {v.name}: start value {v.start!r} is not a whole number") from None
    return ints * n if len(ints) == 1 and n > 1 else ints


def _parameter_default(v: Any) -> float | tuple[float, ...]:
    if v.start is None:
        return 0.0 if size_of(v) == 1 else (0.0,) * size_of(v)
    values = _starts(v)
    return values[0] if size_of(v) == 1 and not getattr(v, "shape", None) else tuple(values)


def _quantity(v: Any) -> Any:
    kind = kind_of(v)
    if kind == "integer":
        return Integer(size_of(v))
    if kind == "boolean":
        return Boolean(size_of(v))
    return quantity_for_unit(_unit(v), size_of(v))


def port_name(variable: str) -> str:
    """Our port name for an FMU variable name (the one documented rule): each dot-separated part
    keeps its letters and digits, every run of other characters becomes one '_' ('q[2]' -> 'q_2',
    'der(x)' -> 'der_x', 'motor speed' -> 'motor_speed'), a letter without an ASCII form is spelled
    by its Unicode name ('ω' -> 'omega'), leading and trailing '_' go, and a part that would not start
    with a letter gets a 'v' in front ('2x' -> 'v2x'). Two variables that map to one name are told
    apart by ``port_names``."""
    parts = []
    for part in variable.split("."):
        spelled = "".join(ch if ch.isascii() else _ascii(ch) for ch in part)
        cleaned = re.sub(r"[^A-Za-z0-9]+", "_", spelled).strip("_")
        parts.append(cleaned if cleaned[:1].isalpha() else f"v{cleaned}")
    return ".".join(parts)


def _ascii(ch: str) -> str:
    """An ASCII spelling of a character: its decomposition ('é' -> 'e') or its Unicode name's last
    word ('ω' -> 'omega'); '_' for what has neither."""
    base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
    if base:
        return base
    name = unicodedata.name(ch, "")
    return f"_{name.split()[-1].lower()}_" if name else "_"


def port_names(names: list[str]) -> dict[str, str]:
    """FMU variable name -> port name for every name, without collisions: a name that is a port name
    already keeps it; the others take theirs in modelDescription order, _2, _3, ... where taken (so
    'y_1' stays y_1 and 'y[1]' beside it becomes y_1_2: every own name still means one variable)."""
    out: dict[str, str] = {n: n for n in names if port_name(n) == n}
    taken: set[str] = set(out)
    for n in names:
        if n in out:
            continue
        base = port_name(n)
        name, k = base, 1
        while name in taken:
            k += 1
            name = f"{base}_{k}"
        taken.add(name)
        out[n] = name
    return {n: out[n] for n in names}


def _unit(v: Any) -> str | None:
    if getattr(v, "unit", None):
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) or None


@dataclass(frozen=True)
class TypedGroup:
    """The variables of one FMI type among a list of ports: one typed set/get call moves them all.
    ``index`` places their elements in the ports' concatenated vector."""

    call: str  # the FMI type in the call's name: Real, Integer, Boolean (FMI 2); Float64, Int32, ... (FMI 3)
    kind: str  # real | integer | boolean
    vrs: tuple[int, ...]
    names: tuple[str, ...]
    index: np.ndarray
    n: int
    element_names: tuple[str, ...] = ()  # per element: the variable's name, name[i] in an array

    def __post_init__(self) -> None:
        if not self.element_names:
            object.__setattr__(self, "element_names", self.names)


def bits64(variables: list[Any]) -> list[tuple[Any, int, int]]:
    """(variable, offset in the concatenated vector of ``variables``, elements) of each 64-bit integer."""
    out, at = [], 0
    for v in variables:
        if v.type in BITS64:
            out.append((v, at, size_of(v)))
        at += size_of(v)
    return out


def _exact_parameters(pvars: list[Any]) -> dict[int, int]:
    """Element -> exact start of the 64-bit integer parameters (the concatenated parameter vector's
    positions): a parameter left at the FMU's own start is set to it exactly, not to its float64."""
    return {at + e: start for v, at, _ in bits64(pvars) if v.start is not None
            for e, start in enumerate(exact_starts(v))}


def typed_groups(variables: list[Any], fmi3: bool) -> list[TypedGroup]:
    """Group variables (in port order, arrays flattened) by the FMI call that sets or gets them."""
    groups: dict[str, list[Any]] = {}
    offset = 0
    for v in variables:
        kind, n = kind_of(v), size_of(v)
        if fmi3:
            call = "Int64" if v.type == "Enumeration" else v.type
        else:
            call = {"real": "Real", "integer": "Integer", "boolean": "Boolean"}[kind or "real"]
        groups.setdefault(call, []).append((v, kind, list(range(offset, offset + n))))
        offset += n
    return [TypedGroup(call, members[0][1], tuple(v.valueReference for v, _, _ in members),
                       tuple(v.name for v, _, _ in members),
                       np.array([i for _, _, idx in members for i in idx], dtype=int),
                       sum(len(idx) for _, _, idx in members),
                       tuple(v.name + (f"[{e}]" if len(idx) > 1 else "") for v, _, idx in members
                             for e in range(len(idx))))
            for call, members in groups.items()]


class FMURuntime:
    """One live instance of an FMUBlock for one run. The FMI version's calls live in its subclass
    (FMI2Runtime, FMI3Runtime): this class holds what both versions share, the lifecycle and the
    status checks, so no method asks which version it runs."""

    slave_class: Any = None  # the fmpy slave class of the version
    flags_end = True  # whether an OK doStep may still carry a request to end the simulation
    platform = ""  # its binaries/ folder name for this machine
    raw_set: Callable[[], int]
    raw_get: Callable[[], int]
    cycle_call: Callable[[float, float], int] | None = None  # set + doStep + get in one C call (fmus.cycle)
    cycle_args: Any = None  # its CycleArgs: the statuses and FMI 3's flags of the last cycle

    exact_ints = True  # 64-bit integers travel exactly beside the float64 signals (see get_typed)

    def __init__(self, block: FMUBlock, step: float, t_end: float, values: dict[str, Any] | None = None,
                 inputs: np.ndarray | None = None, unzipped: str | Path | None = None,
                 exact_inputs: dict[int, int] | None = None) -> None:
        values = block.values if values is None else values
        self.exact_in: dict[int, int] = dict(exact_inputs or {})  # input element -> exact 64-bit value (master)
        self.last_exact: dict[int, int] = {}  # output element -> exact 64-bit value of the last get
        self.block, self.fatal, self.fmu, self.initialized = block, False, None, False
        self.errored = False  # after Error only freeInstance (or reset) is legal, not terminate
        self.t0 = block.start_time  # the FMU's clock at diagram time 0
        self.where = f"FMU {block.name} ({block.path})"
        md = block.md
        self.dir = Path(unzipped) if unzipped else extract_private(block.path, "FMU")
        try:
            self.fmu = self.slave_class(guid=self.token(md), unzipDirectory=str(self.dir),
                                        modelIdentifier=block.model_identifier, instanceName=block.name)
            watch_for_crashes(self.fmu.dll._name, f"{block.name} ({block.path})")
            try:
                self.fmu.instantiate()
            except Exception as exc:
                raise SimulationError(f"{self.where}: instantiation failed ({exc}); a GUID/"
                                      "instantiationToken mismatch between modelDescription.xml "
                                      "and the binary is the usual cause") from None
            self.enter_initialization(t_end)
            pvars = [block._vars[p.name] for p in block.parameters]
            if pvars:
                pvals = np.concatenate([np.ravel(np.asarray(values[p.name], float)) for p in block.parameters])
                self.set_typed(typed_groups(pvars, self.fmi3), pvals, "set parameters", _exact_parameters(pvars))
            if inputs is not None and len(block._in):
                self.set_typed(typed_groups(block._in, self.fmi3), np.asarray(inputs, float), "set inputs",
                               self.exact_in)
            self.fmu.exitInitializationMode()
            self.initialized = True
            self.after_initialization()
        except SimulationError:
            self.free()
            raise
        except Exception as exc:
            self.free()
            raise SimulationError(f"{self.where}: initialisation failed: {exc}") from None
        self._prepare_buffers()

    # the version's calls -------------------------------------------------------------------
    def token(self, md: Any) -> str:
        """The GUID (FMI 2) or instantiation token (FMI 3) the binary checks."""
        raise NotImplementedError

    def enter_initialization(self, t_end: float) -> None:
        raise NotImplementedError

    def after_initialization(self) -> None:
        """What the interface needs after ExitInitializationMode (model exchange: the event iteration)."""

    fmi3 = False

    def set_typed(self, groups: list[TypedGroup], values: np.ndarray, call: str,
                  exact: dict[int, int] | None = None) -> None:
        """Set each group's elements of ``values`` with its typed FMI call; integers must be whole
        numbers, booleans are value != 0. ``exact``: element -> its exact 64-bit integer (from a source
        FMU's 64-bit output, or the FMU's own start), taken where it is what the float64 value rounds;
        a 64-bit integer beyond 2^53 that came only as a float64 is an error, not a rounded value."""
        for g in groups:
            vals = values[g.index]
            if g.kind == "integer":
                if not np.all(np.abs(vals - np.round(vals)) <= 1e-9 * np.maximum(1.0, np.abs(vals))):
                    raise SimulationError(f"{self.where}: {call}: {', '.join(g.names)} take whole numbers, got "
                                          f"{vals.tolist()}")
                out: list[Any] = [int(round(x)) for x in vals]
                if g.call in BITS64:
                    out = [self._exact64(g, k, j, x, exact or {}, call) for k, (j, x) in enumerate(zip(g.index, vals))]
            elif g.kind == "boolean":
                out = [bool(x != 0) for x in vals]
            else:
                out = [float(x) for x in vals]
            self._typed_call(f"set{g.call}", call, list(g.vrs), out)

    def _exact64(self, g: TypedGroup, k: int, j: int, x: float, exact: dict[int, int], call: str) -> int:
        """Element ``j`` (the ``k``-th of group ``g``) of a 64-bit integer set: its exact value where one
        came with it, else the float64 value, refused beyond 2^53."""
        if j in exact and float(exact[j]) == x:
            return exact[j]
        if abs(x) > EXACT_INTEGER:
            raise SimulationError(f"{self.where}: {call}: {g.call} {g.element_names[k]} = {x:.17g} is beyond 2^53 "
                                  "and came as a float64 (a Real signal or a parameter value), which cannot give "
                                  "it exactly: connect it from a 64-bit integer output, or keep the FMU's start")
        return int(round(x))

    def get_typed(self, groups: list[TypedGroup], n: int, call: str) -> np.ndarray:
        """Each group's values by its typed call, as the diagram's float64 signals; 64-bit integers
        also exactly in ``last_exact`` (element -> value), which the stepwise engine carries to the
        64-bit inputs they feed and into the records. Where they cannot travel so (``exact_ints``
        False: an isolated FMU's values cross a float64 pipe), beyond 2^53 is an error naming it."""
        out = np.empty(n)
        self.last_exact = {}
        for g in groups:
            args = (list(g.vrs), g.n) if self.fmi3 else (list(g.vrs),)
            raw = self._typed_call(f"get{g.call}", call, *args)
            if g.call in BITS64:
                ints = [int(v) for v in raw]
                big = [(name, v) for name, v in zip(g.element_names, ints) if abs(v) > EXACT_INTEGER]
                if big and not self.exact_ints:
                    raise SimulationError(f"{self.where}: {g.call} {big[0][0]} = {big[0][1]} is beyond 2^53: a "
                                          "diagram signal (float64) cannot carry it exactly here (an isolated FMU's "
                                          "values cross a float64 pipe; run it in process)")
                self.last_exact.update(zip(g.index.tolist(), ints))
            out[g.index] = np.asarray(raw, float)
        return out

    def _typed_call(self, method: str, call: str, *args: Any) -> Any:
        try:
            return getattr(self.fmu, method)(*args)
        except SimulationError:
            raise
        except Exception as exc:  # fmpy's FMICallException carries the status
            self._check(int(getattr(exc, "status", 3)), call)
            raise SimulationError(f"{self.where}: {call} failed: {exc}") from None

    def bind(self, functions: dict[str, Any]) -> None:
        """Bind the raw set and get calls to this instance's buffers (``raw_set()`` / ``raw_get()``
        return the FMI status) and keep doStep for ``raw_step``: one C call per step each."""
        raise NotImplementedError

    def raw_step(self, t: float, h: float) -> int:
        raise NotImplementedError

    # shared --------------------------------------------------------------------------------
    def _prepare_buffers(self) -> None:
        b = self.block
        n_in, n_out = len(b._in), len(b._out)
        self.in_vr = (ctypes.c_uint32 * max(n_in, 1))(*[v.valueReference for v in b._in])
        self.out_vr = (ctypes.c_uint32 * max(n_out, 1))(*[v.valueReference for v in b._out])
        self.in_buf = np.zeros(max(n_in, 1))
        self.out_buf = np.zeros(max(n_out, 1))
        self.in_ptr = self.in_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.out_ptr = self.out_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.n_in, self.n_out = n_in, n_out
        self.in_view, self.out_view = self.in_buf[:n_in], self.out_buf[:n_out]
        self.in_groups, self.out_groups = typed_groups(b._in, self.fmi3), typed_groups(b._out, self.fmi3)
        self.n_in_values = sum(g.n for g in self.in_groups)
        self.n_out_values = sum(g.n for g in self.out_groups)
        # every port a scalar of the real type the raw calls move: one C call per step each
        self.raw = all(g.call in ("Real", "Float64") for g in self.in_groups + self.out_groups) and \
            self.n_in_values == n_in and self.n_out_values == n_out
        self.bind(self.fmu._functions)

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            if status == 4:
                self.fatal = True
            elif status == 3:
                self.errored = True
            raise SimulationError(f"{self.where}: {call} returned {STATUS.get(status, status)}")

    def ended_itself(self, status: int) -> bool:
        """Whether the FMU asked to end the simulation in the step that returned ``status``."""
        raise NotImplementedError

    def last_successful_time(self) -> float | None:
        """FMU time up to which the last doStep computed (None where the FMU does not say)."""
        raise NotImplementedError

    def set_inputs(self, u: np.ndarray) -> None:
        if not self.n_in:
            return
        if not self.raw:
            self.set_typed(self.in_groups, np.asarray(u, float), "set inputs", self.exact_in)
            return
        self.in_view[:] = u
        status = self.raw_set()
        if status:  # 0 is OK: the common case costs no further call
            self._check(status, "set inputs")

    def get_outputs(self) -> np.ndarray:
        if not self.n_out:
            return np.zeros(0)
        if not self.raw:
            return self.get_typed(self.out_groups, self.n_out_values, "get outputs")
        status = self.raw_get()
        if status:
            self._check(status, "get outputs")
        return self.out_view.copy()

    def do_step(self, t: float, h: float) -> None:
        """One communication step from diagram time ``t`` (FMU time t0 + t)."""
        status = self.raw_step(self.t0 + t, h)
        if status == 0 and not self.flags_end:  # the common case: OK, and no terminate flag to read
            return
        self._after_step(status, t, h)

    def cycle(self, u: np.ndarray, t: float, h: float) -> np.ndarray:
        """set_inputs(u), do_step(t, h), get_outputs() in one C call where the shim is built
        (fmus.cycle; ~half the cost), the same calls, checks and errors either way."""
        call = self.cycle_call
        if call is None:
            self.set_inputs(u)
            self.do_step(t, h)
            return self.get_outputs()
        self.in_view[:] = u
        stopped = call(self.t0 + t, h)
        if stopped == 3:  # every call returned OK (or a warning from set/get)
            return self.out_view.copy()
        status = self.cycle_args.status
        if stopped == 0:
            self._check(status[0], "set inputs")
        elif stopped == 1:  # doStep returned non-OK or asked to end: the checks of do_step, then the get
            self._after_step(status[1], t, h)
            return self.get_outputs()
        self._check(status[2], "get outputs")
        return self.out_view.copy()  # not reached: _check raises for a status > Warning

    def bind_cycle(self, version: int, functions: dict[str, Any]) -> None:
        """``cycle_call`` through the shim when every port is a real scalar (the raw path) and it is built."""
        bound = bind_cycle_call(version, functions, self.fmu.component, self.in_vr, self.n_in, self.in_ptr,
                           self.out_vr, self.n_out, self.out_ptr) if self.raw else None
        if bound is not None:
            self.cycle_call, self.cycle_args = bound

    def _after_step(self, status: int, t: float, h: float) -> None:
        """What a doStep's status other than plain OK means: the end of the simulation (after the step
        completed, with its outputs, or before it), Discard, an error."""
        if status <= 2 and self.ended_itself(status):
            last = self.last_successful_time()
            if last is not None and last - self.t0 >= t + h - 1e-9 * max(1.0, abs(t + h)):
                raise SimulationEnded(f"{self.where} ended the simulation after completing the step to t = "
                                      f"{t + h:.9g} s", self.get_outputs(), t + h)
            raise SimulationEnded(f"{self.where} ended the simulation in the step from t = {t:.9g} s")
        if status == 2:
            raise SimulationError(f"{self.where}: doStep returned Discard (it could not complete the step "
                                  f"of {h:.9g} s and did not ask to end the simulation)")
        self._check(status, "doStep")

    def free(self) -> None:
        """Terminate and free the instance (not after Fatal), unload, remove the folder."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            try:
                if not self.fatal and getattr(fmu, "component", None) is not None:
                    if self.initialized and not self.errored:
                        fmu.terminate()
                    fmu.freeInstance()
            except Exception:  # the instance is gone either way
                pass
            try:
                fmu.freeLibrary()
            except Exception:
                pass
        if getattr(self, "dir", None) is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None


class FMI2Runtime(FMURuntime):
    """The FMI 2.0 calls: fmi2SetReal / fmi2GetReal / fmi2DoStep."""

    slave_class = fmpy.fmi2.FMU2Slave
    platform = fmpy.platform  # binaries/<platform>/
    flags_end = False  # an FMI 2 FMU that ends the simulation returns Discard

    def token(self, md: Any) -> str:
        return md.guid

    def enter_initialization(self, t_end: float) -> None:
        self.fmu.setupExperiment(startTime=self.t0, stopTime=self.t0 + t_end)
        self.fmu.enterInitializationMode()

    def bind_io(self, functions: dict[str, Any]) -> None:
        """The raw set and get calls, bound to this instance's buffers (both interfaces have them)."""
        c = self.fmu.component
        self.raw_set = partial(functions["fmi2SetReal"], c, self.in_vr, self.n_in, self.in_ptr)
        self.raw_get = partial(functions["fmi2GetReal"], c, self.out_vr, self.n_out, self.out_ptr)

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)
        self._step = functions["fmi2DoStep"]
        self._boolean_status = functions["fmi2GetBooleanStatus"]
        self._real_status = functions.get("fmi2GetRealStatus")
        self.bind_cycle(2, functions)

    def raw_step(self, t: float, h: float) -> int:
        return self._step(self.fmu.component, t, h, 1)

    def ended_itself(self, status: int) -> bool:
        if status != 2:  # FMI 2.0 section 4.2.3: Discard, then fmi2Terminated tells why
            return False
        flag = ctypes.c_int(0)
        st = self._boolean_status(self.fmu.component, FMI2_TERMINATED, ctypes.byref(flag))
        return st == 0 and bool(flag.value)

    def last_successful_time(self) -> float | None:
        """FMI 2.0 fmi2GetRealStatus(fmi2LastSuccessfulTime), asked after a Discard."""
        if self._real_status is None:
            return None
        value = ctypes.c_double(0.0)
        st = self._real_status(self.fmu.component, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(value))
        return value.value if st == 0 else None


class FMI3Runtime(FMURuntime):
    """The FMI 3.0 calls: fmi3SetFloat64 / fmi3GetFloat64 / fmi3DoStep with its output flags."""

    slave_class = fmpy.fmi3.FMU3Slave
    platform = fmpy.platform_tuple
    flags_end = True  # FMI 3 says so in doStep's terminateSimulation flag, also with status OK

    def token(self, md: Any) -> str:
        return md.instantiationToken

    def enter_initialization(self, t_end: float) -> None:
        self.fmu.enterInitializationMode(startTime=self.t0, stopTime=self.t0 + t_end)

    fmi3 = True

    def bind_io(self, functions: dict[str, Any]) -> None:
        """The raw set and get calls, bound to this instance's buffers (both interfaces have them)."""
        c = self.fmu.component
        self.raw_set = partial(functions["fmi3SetFloat64"], c, self.in_vr, self.n_in, self.in_ptr, self.n_in)
        self.raw_get = partial(functions["fmi3GetFloat64"], c, self.out_vr, self.n_out, self.out_ptr, self.n_out)

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)
        self._step = functions["fmi3DoStep"]
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()
        self.bind_cycle(3, functions)

    def raw_step(self, t: float, h: float) -> int:
        e, term, early = self._flags
        term.value = False
        return self._step(self.fmu.component, t, h, True, ctypes.byref(e), ctypes.byref(term),
                          ctypes.byref(early), ctypes.byref(self._last))

    def ended_itself(self, status: int) -> bool:
        """FMI 3.0 fmi3DoStep's terminateSimulation, of the last raw_step or cycle (each clears its flag)."""
        return bool(self._flags[1].value or (self.cycle_args is not None and self.cycle_args.terminate))

    def last_successful_time(self) -> float | None:
        """FMI 3.0 fmi3DoStep's lastSuccessfulTime, of the call that asked to end."""
        if self.cycle_args is not None and self.cycle_args.terminate:
            return float(self.cycle_args.last)
        return float(self._last.value)


RUNTIMES: dict[str, type[FMURuntime]] = {"2.0": FMI2Runtime, "3.0": FMI3Runtime}  # one object per FMI version


class ModelExchange(FMURuntime):
    """A model-exchange FMU integrated by jointsim: classical RK4 over each communication step (inputs
    held, as the diagram holds black-box inputs), with the three kinds of events of FMI 2.0 section
    3.1 / FMI 3.0 section 3.1: state events (an event indicator changes sign; located by bisection to
    1e-12 of the step), time events (the next event time the event iteration announces; the step ends
    there) and step events (CompletedIntegratorStep asks for event mode). Each event runs the event
    iteration until no discrete state needs an update; terminateSimulation ends the run cleanly
    (SimulationEnded). The subclasses name the version's calls."""

    EVENT_TOLERANCE = 1e-12  # relative to the step: the width of the bracket a state event is located in

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        """(more updates needed, terminate, next event time defined, next event time)."""
        raise NotImplementedError

    def get_derivatives(self) -> None:
        raise NotImplementedError

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)  # the version's set/get (FMI2Runtime, FMI3Runtime); no doStep: jointsim integrates

    def after_initialization(self) -> None:
        md = self.block.md
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        self.z = np.zeros(self.nz)
        self.x_ptr = self.x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.dx_ptr = self.dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.z_ptr = self.z.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.next_time_event: float | None = None
        self.events = {"state": 0, "time": 0, "step": 0, "input": 0}
        # inputs of discrete variability may be set in event mode only (FMI 2.0 / 3.0 section 3.2)
        ins = self.block._in
        self.discrete_in = np.concatenate([np.full(size_of(v), v.variability == "discrete") for v in ins]) \
            if ins else np.zeros(0, bool)
        self.continuous_groups = typed_groups([v for v in ins if v.variability != "discrete"], self.fmi3)
        self.held_inputs: np.ndarray | None = None
        self.event_iteration()

    def event_iteration(self) -> None:
        """fmi2NewDiscreteStates until no new discrete states are needed, then continuous-time mode."""
        while True:
            needed, terminate, has_next, next_time = self.update_discrete_states()
            if terminate:
                raise SimulationEnded(f"{self.where} ended the simulation in an event")
            if not needed:
                break
        self.next_time_event = float(next_time) if has_next else None
        self.fmu.enterContinuousTimeMode()

    def event(self, kind: str) -> None:
        self.events[kind] += 1
        self.fmu.enterEventMode()
        self.event_iteration()

    def set_inputs(self, u: np.ndarray) -> None:
        """Inputs at a communication point: discrete ones that change are set in an event (enter event
        mode, set, event iteration), the continuous ones in continuous-time mode."""
        u = np.asarray(u, float)
        if not self.discrete_in.any():
            super().set_inputs(u)
            return
        held = self.held_inputs
        self.held_inputs = u.copy()
        if held is None or np.any(u[self.discrete_in] != held[self.discrete_in]):
            self.events["input"] += 1
            self.fmu.enterEventMode()
            self.set_typed(self.in_groups, u, "set inputs")
            self.event_iteration()
        elif self.continuous_groups:
            self.set_typed(self.continuous_groups, u[~self.discrete_in], "set inputs")

    def states(self) -> np.ndarray:
        self.fmu.getContinuousStates(self.x_ptr, self.nx)
        return self.x.copy()

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self.put(t, x)
        self.get_derivatives()
        return self.dx.copy()

    def put(self, t: float, x: np.ndarray) -> None:
        self.fmu.setTime(t)
        self.x[:] = x
        self.fmu.setContinuousStates(self.x_ptr, self.nx)

    def indicators(self) -> np.ndarray:
        if self.nz:
            self.fmu.getEventIndicators(self.z_ptr, self.nz)
        return self.z.copy()

    def rk4(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        k1 = self.derivatives(t, x)
        k2 = self.derivatives(t + h / 2, x + h / 2 * k1)
        k3 = self.derivatives(t + h / 2, x + h / 2 * k2)
        k4 = self.derivatives(t + h, x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    @staticmethod
    def crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
        """An indicator changed sign (leaving zero, as after the event that put it there, is none)."""
        return bool(np.any((z0 * z1 < 0) | ((z0 != 0) & (z1 == 0))))

    def do_step(self, t: float, h: float) -> None:
        """Integrate from diagram time t over h, stopping at every event on the way."""
        try:
            self._integrate(self.t0 + t, self.t0 + t + h)
        except SimulationEnded:
            raise
        except SimulationError:
            raise
        except Exception as exc:  # fmpy raises on an Error status of any call
            self._check(int(getattr(exc, "status", 3)), "model exchange step")
            raise SimulationError(f"{self.where}: model exchange step from t = {t:.9g} s failed: {exc}") from None

    def _integrate(self, time: float, end: float) -> None:
        eps = 1e-13 * max(1.0, abs(end))
        while time < end - eps:
            stop = end
            timed = self.next_time_event is not None and time < self.next_time_event < end - eps
            if timed:
                stop = self.next_time_event  # type: ignore[assignment]
            x0, z0 = self.states(), self.indicators()
            dt = stop - time
            x1 = self.rk4(time, x0, dt)
            self.put(stop, x1)
            if self.nz and self.crossed(z0, self.indicators()):
                lo, hi = 0.0, 1.0
                while (hi - lo) > self.EVENT_TOLERANCE:
                    mid = (lo + hi) / 2
                    self.put(time + mid * dt, self.rk4(time, x0, mid * dt))
                    lo, hi = (lo, mid) if self.crossed(z0, self.indicators()) else (mid, hi)
                self.put(time + hi * dt, self.rk4(time, x0, hi * dt))  # just past the crossing
                time += hi * dt
                try:
                    self.event("state")
                except SimulationEnded:
                    self._ended(time, "in a state event")
                continue
            enter, terminate = self.fmu.completedIntegratorStep()
            time = stop
            if terminate:
                self._ended(time, "at the end of an integrator step")
            try:
                if enter:
                    self.event("step")
                elif self.next_time_event is not None and abs(time - self.next_time_event) <= eps:
                    self.event("time")
            except SimulationEnded:
                self._ended(time, "in an event")

    def _ended(self, time: float, how: str) -> None:
        """The FMU asked to end at FMU ``time``: the run ends there, with the outputs it reached (the
        interval up to it is kept)."""
        at = time - self.t0
        raise SimulationEnded(f"{self.where} ended the simulation {how} at t = {at:.9g} s", self.get_outputs(), at)


class FMI2ModelExchange(ModelExchange, FMI2Runtime):
    """FMI 2.0 model exchange: fmi2NewDiscreteStates, fmi2GetDerivatives."""

    slave_class = fmpy.fmi2.FMU2Model

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        needed, terminate, _, _, has_next, next_time = self.fmu.newDiscreteStates()
        return needed, terminate, has_next, next_time

    def get_derivatives(self) -> None:
        self.fmu.getDerivatives(self.dx_ptr, self.nx)


class FMI3ModelExchange(ModelExchange, FMI3Runtime):
    """FMI 3.0 model exchange: fmi3UpdateDiscreteStates, fmi3GetContinuousStateDerivatives."""

    slave_class = fmpy.fmi3.FMU3Model

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        needed, terminate, _, _, has_next, next_time = self.fmu.updateDiscreteStates()
        return needed, terminate, has_next, next_time

    def get_derivatives(self) -> None:
        self.fmu.getContinuousStateDerivatives(self.dx_ptr, self.nx)


MODEL_EXCHANGE: dict[str, type[FMURuntime]] = {"2.0": FMI2ModelExchange, "3.0": FMI3ModelExchange}
