"""One live co-simulation instance of an FMUBlock for one run: the lifecycle and status checks both FMI
versions share (FMURuntime), and each version's calls (FMI2Runtime, FMI3Runtime; RUNTIMES by version)."""

from __future__ import annotations

import ctypes
import shutil
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
from jointsim.systems.errors import SimulationEnded, SimulationError
from jointsim.systems.exact_integers import EXACT_INTEGER

from .archive import extract_private
from .crash_report import watch as watch_for_crashes
from .cycle import bind as bind_cycle_call
from .fmi_versions import FMI2, FMI3, FMIVersion
from .fmu_variables import BITS64, TypedGroup, _exact_parameters, typed_groups

FMI2_TERMINATED = 3  # fmi2StatusKind fmi2Terminated
FMI2_LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind fmi2LastSuccessfulTime

class FMURuntime:
    """One live instance of an FMUBlock for one run. The FMI version's calls live in its subclass
    (FMI2Runtime, FMI3Runtime): this class holds what both versions share, the lifecycle and the
    status checks, so no method asks which version it runs."""

    fmi: FMIVersion = FMI2  # what the version's subclass knows of its standard (fmus.fmi_versions)
    slave_class: Any = None  # the fmpy slave class of the version
    flags_end = True  # whether an OK doStep may still carry a request to end the simulation
    platform = ""  # its binaries/ folder name for this machine
    raw_set: Callable[[], int]
    raw_get: Callable[[], int]
    cycle_call: Callable[[float, float], int] | None = None  # set + doStep + get in one C call (fmus.cycle)
    cycle_args: Any = None  # its CycleArgs: the statuses and FMI 3's flags of the last cycle

    exact_ints = True  # 64-bit integers travel exactly beside the float64 signals (see get_typed)

    def __init__(self, block: Any, step: float, t_end: float, values: dict[str, Any] | None = None,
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

    @property
    def fmi3(self) -> bool:
        """FMI 3.0: typed calls carry their value counts, more types (fmus.fmi_versions)."""
        return self.fmi.number == 3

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
        self.raw = all(g.call == self.fmi.real for g in self.in_groups + self.out_groups) and \
            self.n_in_values == n_in and self.n_out_values == n_out
        self.bind(self.fmu._functions)

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            if status == 4:
                self.fatal = True
            elif status == 3:
                self.errored = True
            raise SimulationError(f"{self.where}: {call} returned {self.fmi.status_name(status)}")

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

    fmi = FMI2
    slave_class = fmpy.fmi2.FMU2Slave
    platform = fmpy.platform  # binaries/<platform>/
    flags_end = False  # an FMI 2 FMU that ends the simulation returns Discard

    def token(self, md: Any) -> str:
        return getattr(md, self.fmi.token)

    def enter_initialization(self, t_end: float) -> None:
        self.fmu.setupExperiment(startTime=self.t0, stopTime=self.t0 + t_end)
        self.fmu.enterInitializationMode()

    def bind_io(self, functions: dict[str, Any]) -> None:
        """The raw set and get calls, bound to this instance's buffers (both interfaces have them)."""
        c = self.fmu.component
        self.raw_set = partial(functions[self.fmi.set_real], c, self.in_vr, self.n_in, self.in_ptr)
        self.raw_get = partial(functions[self.fmi.get_real], c, self.out_vr, self.n_out, self.out_ptr)

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)
        self._step = functions[self.fmi.do_step]
        self._boolean_status = functions["fmi2GetBooleanStatus"]
        self._real_status = functions.get("fmi2GetRealStatus")
        self.bind_cycle(self.fmi.number, functions)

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

    fmi = FMI3
    slave_class = fmpy.fmi3.FMU3Slave
    platform = fmpy.platform_tuple
    flags_end = True  # FMI 3 says so in doStep's terminateSimulation flag, also with status OK

    def token(self, md: Any) -> str:
        return getattr(md, self.fmi.token)

    def enter_initialization(self, t_end: float) -> None:
        self.fmu.enterInitializationMode(startTime=self.t0, stopTime=self.t0 + t_end)


    def bind_io(self, functions: dict[str, Any]) -> None:
        """The raw set and get calls, bound to this instance's buffers (both interfaces have them)."""
        c = self.fmu.component
        self.raw_set = partial(functions[self.fmi.set_real], c, self.in_vr, self.n_in, self.in_ptr, self.n_in)
        self.raw_get = partial(functions[self.fmi.get_real], c, self.out_vr, self.n_out, self.out_ptr, self.n_out)

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)
        self._step = functions[self.fmi.do_step]
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()
        self.bind_cycle(self.fmi.number, functions)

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


