"""What the user reads when an FMU's code fails inside this process, where no Python code can run:
a fatal signal (segfault, abort) prints one line naming the FMU whose binary crashed and suggesting
``--isolate`` (fmus/c/js_crash.c, built once and cached like the FMU step shim; without a compiler
Python's faulthandler prints its traceback instead), and a SIGTERM that a hung FMU call keeps from
being handled ends the process after a grace period with one line (``sigterm_watchdog``)."""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import functools
import os
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from jointsim.systems.codegen import NativeBuildError, compiler, shared_library

SOURCE = Path(__file__).with_name("c") / "js_crash.c"
GRACE_S = 5.0  # how long SIGTERM may wait for the run to unwind before the process is ended
_loaded: list[str] = []  # "block (file.fmu)" of every FMU instantiated in this process
_enabled = [True]  # off in an isolation child: its parent reports the crash, with the partial result


def disable() -> None:
    """No crash line from this process (an isolation child: its parent reports the crash)."""
    _enabled[0] = False


@functools.cache
def _library() -> ctypes.CDLL | None:
    if compiler() is None:
        return None
    try:
        path, _ = shared_library(SOURCE.read_text(), "crash_report", ("-O1",), what="the FMU crash report")
    except NativeBuildError:
        return None
    lib = ctypes.CDLL(str(path))
    lib.js_crash_register.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
    lib.js_crash_register.restype = ctypes.c_int
    return lib


def watch(binary: str, name: str) -> None:
    """Name FMU ``name`` in the line printed if its ``binary`` (the loaded .so) kills the process."""
    if not _enabled[0]:
        return
    if name not in _loaded:
        _loaded.append(name)
    lib = _library()
    if lib is not None:
        lib.js_crash_register(os.fsencode(binary), name.encode(errors="replace"))
    elif not faulthandler.is_enabled():
        faulthandler.enable()  # no compiler: at least Python's traceback of where it died


@contextlib.contextmanager
def sigterm_watchdog(grace_s: float = GRACE_S) -> Iterator[None]:
    """While the block runs: a SIGTERM or SIGINT whose Python handler cannot run within ``grace_s``
    (the main thread is stuck in C: a hung FMU call) ends the process with exit code 128 + signal and
    one line naming the FMUs loaded. Acts on signals that have a Python handler (the CLI's)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    done = threading.Event()

    def wait() -> None:
        while not done.is_set():
            try:
                got = os.read(read_fd, 64)
            except OSError:
                return
            if not got or done.is_set():
                return
            stop = next((s for s in (signal.SIGTERM, signal.SIGINT) if s in got), None)
            if stop is not None and not done.wait(grace_s):
                fmus = ", ".join(_loaded) or "none"
                sys.stderr.write(f"jointsim: stopped: still inside native code {grace_s:g} s after "
                                 f"{signal.Signals(stop).name} "
                                 f"(FMUs in this process: {fmus}); a hung FMU call cannot be interrupted in "
                                 "process: --isolate runs FMUs in child processes with --fmu-timeout\n")
                sys.stderr.flush()
                os._exit(128 + stop)

    watcher = threading.Thread(target=wait, name="jointsim-sigterm-watchdog", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        signal.set_wakeup_fd(previous)
        os.close(write_fd)  # the watcher's read returns b"" and it ends
        watcher.join(1.0)
        os.close(read_fd)
