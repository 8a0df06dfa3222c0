"""FMUBlock: any FMI 2.0 / 3.0 co-simulation FMU as a black-box block of a diagram.

Ports come from the modelDescription (Real/Float64 inputs and outputs, with their units; an FMU
that declares no unit gives ports that connect to anything, with a warning), feedthrough from the
declared output dependencies, parameters from its Real parameters. Each run instantiates the FMU
in a private temporary folder and frees it afterwards, so the block itself holds no run state.
Stepping uses preallocated buffers and the raw FMI calls (one set, one doStep, one get per step).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
from fmpy.model_description import read_model_description
from jointsim.components.block import Block, Parameter
from jointsim.components.ports import PortSpec

from .archive import ArchiveError, check_archive
from .fmu_runtime import RUNTIMES
from .fmu_variables import (
    MAX_NAME,
    FMUError,
    _bound,
    _declared_version,
    _interface,
    _parameter_default,
    _quantity,
    _starts,
    _unit,
    bits64,
    kind_of,
    port_name,
    port_names,
    size_of,
)
from .isolation import DEFAULT_TIMEOUT, IsolatedRuntime
from .model_exchange import MODEL_EXCHANGE

__all__ = ["FMUBlock", "FMUError", "port_name"]  # FMUError and port_name: also where they always were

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


