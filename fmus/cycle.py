"""set + doStep + get of a co-simulation FMU in one C call (fmus/c/js_cycle.c): through ctypes each
FMI call costs ~0.8 us of argument marshalling, so one call per communication step with a pointer to
a struct filled once, instead of three with four or five arguments each. Built once per machine
with the C compiler (cached by content like the engine's native code); without a compiler the
three calls are made as before."""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

from jointsim.systems.codegen import NativeBuildError, compiler, shared_library

from .fmi_versions import VERSIONS

SOURCE = Path(__file__).with_name("c") / "js_cycle.c"
FLAGS = ("-O2",)  # the shim only forwards pointers: nothing to tune


class CycleArgs(ctypes.Structure):
    """js_cycle of js_cycle.c: the three calls, the instance and its buffers, the statuses and flags."""

    _fields_ = [("set", ctypes.c_void_p), ("step", ctypes.c_void_p), ("get", ctypes.c_void_p),
                ("instance", ctypes.c_void_p), ("in_vr", ctypes.c_void_p), ("n_in", ctypes.c_size_t),
                ("inputs", ctypes.c_void_p), ("out_vr", ctypes.c_void_p), ("n_out", ctypes.c_size_t),
                ("outputs", ctypes.c_void_p), ("status", ctypes.c_int * 3), ("event", ctypes.c_bool),
                ("terminate", ctypes.c_bool), ("early", ctypes.c_bool), ("last", ctypes.c_double)]


@functools.cache
def library() -> ctypes.CDLL | None:
    """The shim, or None when it cannot be built here (no compiler: the three-call path is used)."""
    if compiler() is None:
        return None
    try:
        path, _ = shared_library(SOURCE.read_text(), "fmi_cycle", FLAGS, what="the FMU step shim")
    except NativeBuildError:
        return None
    lib = ctypes.CDLL(str(path))
    for fn in (lib.js_fmi2_cycle, lib.js_fmi3_cycle):
        fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
        fn.restype = ctypes.c_int
    return lib


def address(obj: Any) -> int:
    """The C address of a ctypes function, array or pointer."""
    return ctypes.cast(obj, ctypes.c_void_p).value or 0


def bind(version: int, functions: dict[str, Any], instance: int, in_vr: Any, n_in: int, inputs: Any,
         out_vr: Any, n_out: int, outputs: Any) -> tuple[functools.partial[int], CycleArgs] | None:
    """(``cycle(t, h)`` -> the index of the call the cycle stopped after, 3 when all ran; its
    arguments, which hold the statuses and FMI 3's flags), or None without the shim. The buffers
    must outlive the binding (the runtime owns both)."""
    lib = library()
    if lib is None:
        return None
    set_, step, get = (address(functions[n]) for n in VERSIONS[version].step_calls)
    args = CycleArgs(set_, step, get, instance, address(in_vr), n_in, address(inputs), address(out_vr), n_out,
                     address(outputs))
    fn = lib.js_fmi2_cycle if version == 2 else lib.js_fmi3_cycle
    return functools.partial(fn, ctypes.addressof(args)), args
