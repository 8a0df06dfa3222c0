"""FMUBlock: any FMI 2.0 / 3.0 co-simulation FMU as a black-box block of a diagram.

Ports come from the modelDescription (Real/Float64 inputs and outputs, with their units; an FMU
that declares no unit gives ports that connect to anything, with a warning), feedthrough from the
declared output dependencies, parameters from its Real parameters. Each run instantiates the FMU
in a private temporary folder and frees it afterwards, so the block itself holds no run state.
Stepping uses preallocated buffers and the raw FMI calls (one set, one doStep, one get per step).
"""

from __future__ import annotations

import ctypes
import shutil
import warnings
from pathlib import Path
from typing import Any

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
from fmpy.model_description import read_model_description
from jointsim.components.block import Block, ModelError, Parameter
from jointsim.components.ports import PortSpec, quantity_for_unit
from jointsim.systems.errors import SimulationError

from .archive import ArchiveError, check_archive, extract_private

STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class FMUError(ModelError):
    """An FMU file cannot be used: missing, corrupt, wrong kind or version, no binary."""


class FMUBlock(Block):
    """A co-simulation FMU as a block. ``communication_step`` [s] defaults to the base step."""

    is_symbolic = False

    def __init__(self, name: str, path: str | Path, communication_step: float | None = None,
                 input_defaults: bool = False, **params: Any) -> None:
        """``input_defaults``: inputs left unconnected take their start values (running an FMU alone)."""
        self.path = Path(path)
        self.input_defaults = input_defaults
        try:
            members = {m.filename for m in check_archive(self.path, "FMU")}
            version = _declared_version(self.path)
            if version not in ("2.0", "3.0"):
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
        if self.version not in ("2.0", "3.0"):
            raise FMUError(f"FMU {self.path}: FMI version {self.version} is not supported "
                           "(expected 2.0 or 3.0)")
        if md.coSimulation is None:
            kinds = "model exchange" if md.modelExchange else "no co-simulation interface"
            raise FMUError(f"FMU {self.path}: not a co-simulation FMU ({kinds})")
        ident = md.coSimulation.modelIdentifier
        plat = fmpy.platform if self.version == "2.0" else fmpy.platform_tuple
        binary = f"binaries/{plat}/{ident}{fmpy.sharedLibraryExtension}"
        if binary not in members:
            have = sorted({m.split("/")[1] for m in members if m.startswith("binaries/") and m.count("/") >= 2})
            raise FMUError(f"FMU {self.path}: no binary for this platform ({binary}); "
                           f"it has: {', '.join(have) or 'no binaries'}")
        real = ("Real", "Float64")
        self._vars = {v.name: v for v in md.modelVariables}
        self.parameters = tuple(
            Parameter(v.name, float(v.start) if v.start is not None else 0.0, _unit(v) or "1",
                      v.description or "")
            for v in md.modelVariables if v.causality == "parameter" and v.type in real)
        self._in = [v for v in md.modelVariables if v.causality == "input" and v.type in real]
        self._out = [v for v in md.modelVariables if v.causality == "output" and v.type in real]
        skipped = [v.name for v in md.modelVariables
                   if v.causality in ("input", "output") and v.type not in real]
        if skipped:
            warnings.warn(f"FMU {self.path}: non-real ports ignored: {', '.join(skipped)}", stacklevel=2)
        super().__init__(name, sample_period=communication_step, **params)

    def declare(self) -> None:
        for v in self._in:
            default = (float(v.start),) if self.input_defaults and v.start is not None else None
            self._add_port(PortSpec(port_name(v.name), "in", quantity_for_unit(_unit(v)), 1, default))
        for v in self._out:
            self._add_port(PortSpec(port_name(v.name), "out", quantity_for_unit(_unit(v)), 1))

    def feedthrough(self) -> set[tuple[str, str]]:
        """From the modelDescription's output dependencies (undeclared: every input)."""
        inputs = {port_name(v.name) for v in self._in}
        pairs = set()
        for unknown in self.md.outputs:
            out = port_name(unknown.variable.name)
            if out not in self.outputs_spec:
                continue
            deps = unknown.dependencies
            names = inputs if deps is None else {port_name(d.name) for d in deps} & inputs
            pairs.update((u, out) for u in names)
        return pairs

    def instantiate(self, step: float, t_end: float) -> FMURuntime:
        return FMURuntime(self, step, t_end)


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


def port_name(variable: str) -> str:
    """Our port name for an FMU variable: array elements 'q[2]' become 'q_2'."""
    return variable.replace("[", "_").replace("]", "")


def _unit(v: Any) -> str | None:
    if getattr(v, "unit", None):
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) or None


class FMURuntime:
    """One live instance of an FMUBlock for one run."""

    def __init__(self, block: FMUBlock, step: float, t_end: float) -> None:
        self.block, self.fatal, self.fmu, self.initialized = block, False, None, False
        self.where = f"FMU {block.name} ({block.path})"
        md = block.md
        self.dir = extract_private(block.path, "FMU")
        try:
            cls = fmpy.fmi2.FMU2Slave if block.version == "2.0" else fmpy.fmi3.FMU3Slave
            token = md.guid if block.version == "2.0" else md.instantiationToken
            self.fmu = cls(guid=token, unzipDirectory=str(self.dir),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=block.name)
            try:
                self.fmu.instantiate()
            except Exception as exc:
                raise SimulationError(f"{self.where}: instantiation failed ({exc}); a GUID/"
                                      "instantiationToken mismatch between modelDescription.xml "
                                      "and the binary is the usual cause") from None
            if block.version == "2.0":
                self.fmu.setupExperiment(startTime=0.0, stopTime=t_end)
                self.fmu.enterInitializationMode()
            else:
                self.fmu.enterInitializationMode(startTime=0.0, stopTime=t_end)
            pvrs = [block._vars[p.name].valueReference for p in block.parameters]
            if pvrs:
                vals = [float(block.values[p.name]) for p in block.parameters]
                if block.version == "2.0":
                    self.fmu.setReal(pvrs, vals)
                else:
                    self.fmu.setFloat64(pvrs, vals)
            self.fmu.exitInitializationMode()
            self.initialized = True
        except SimulationError:
            self.free()
            raise
        except Exception as exc:
            self.free()
            raise SimulationError(f"{self.where}: initialisation failed: {exc}") from None
        self._prepare_buffers()

    def _prepare_buffers(self) -> None:
        b, f = self.block, self.fmu
        n_in, n_out = len(b._in), len(b._out)
        self.in_vr = (ctypes.c_uint32 * max(n_in, 1))(*[v.valueReference for v in b._in])
        self.out_vr = (ctypes.c_uint32 * max(n_out, 1))(*[v.valueReference for v in b._out])
        self.in_buf = np.zeros(max(n_in, 1))
        self.out_buf = np.zeros(max(n_out, 1))
        self.in_ptr = self.in_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.out_ptr = self.out_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.n_in, self.n_out = n_in, n_out
        fn = f._functions
        if b.version == "2.0":
            self._set, self._get, self._step = fn["fmi2SetReal"], fn["fmi2GetReal"], fn["fmi2DoStep"]
        else:
            self._set, self._get, self._step = fn["fmi3SetFloat64"], fn["fmi3GetFloat64"], fn["fmi3DoStep"]
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._last = ctypes.c_double()

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            if status == 4:
                self.fatal = True
            raise SimulationError(f"{self.where}: {call} returned {STATUS.get(status, status)}")

    def set_inputs(self, u: np.ndarray) -> None:
        if self.n_in:
            self.in_buf[: self.n_in] = u
            if self.block.version == "2.0":
                st = self._set(self.fmu.component, self.in_vr, self.n_in, self.in_ptr)
            else:
                st = self._set(self.fmu.component, self.in_vr, self.n_in, self.in_ptr, self.n_in)
            self._check(st, "set inputs")

    def get_outputs(self) -> np.ndarray:
        if not self.n_out:
            return np.zeros(0)
        if self.block.version == "2.0":
            st = self._get(self.fmu.component, self.out_vr, self.n_out, self.out_ptr)
        else:
            st = self._get(self.fmu.component, self.out_vr, self.n_out, self.out_ptr, self.n_out)
        self._check(st, "get outputs")
        return self.out_buf[: self.n_out].copy()

    def do_step(self, t: float, h: float) -> None:
        if self.block.version == "2.0":
            st = self._step(self.fmu.component, t, h, 1)
        else:
            e, term, early = self._flags
            st = self._step(self.fmu.component, t, h, True, ctypes.byref(e), ctypes.byref(term),
                            ctypes.byref(early), ctypes.byref(self._last))
        self._check(st, "doStep")

    def free(self) -> None:
        """Terminate and free the instance (not after Fatal), unload, remove the folder."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            try:
                if not self.fatal and getattr(fmu, "component", None) is not None:
                    if self.initialized:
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
