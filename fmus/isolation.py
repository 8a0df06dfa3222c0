"""FMU binaries behind a process boundary (issue 18): an FMU's code runs in a child process, so an
abort(), a segmentation fault or an _exit() in it becomes a SimulationError naming the FMU, the call
and the time, and a call that never returns is stopped by a per-call watchdog. The parent unpacks
the FMU and removes the folder on every exit path; Ctrl-C stays with the parent (the child ignores
it and is killed). One round trip per communication step: set inputs, doStep and get outputs travel
together."""

from __future__ import annotations

import os
import pickle
import shutil
import signal
import socket
import struct
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.systems.errors import SimulationEnded, SimulationError

from .archive import extract_private

DEFAULT_TIMEOUT = 30.0  # s a single FMU call may take before the watchdog stops it
START_TIMEOUT = 120.0  # s for the child to start (imports) and instantiate the FMU


class IsolatedRuntime:
    """The runtime interface of FMURuntime (set_inputs, do_step, get_outputs, free) over a pipe to
    a child process that holds the real one."""

    def __init__(self, block: Any, step: float, t_end: float, values: dict[str, Any] | None,
                 inputs: np.ndarray | None, timeout: float) -> None:
        self.where = f"FMU {block.name} ({block.path})"
        self.timeout = timeout
        self.dir: Path | None = extract_private(block.path, "FMU")  # ours to remove, whatever the child does
        self.pending = np.zeros(0)
        self.outputs: np.ndarray | None = None
        self.t = 0.0
        spec = {"name": block.name, "path": str(block.path), "communication_step": block.sample_period or None,
                "fmi_type": block.fmi_type,
                "input_defaults": block.input_defaults, "params": dict(block.values), "step": step,
                "t_end": t_end, "values": None if values is None else dict(values),
                "inputs": None if inputs is None else np.asarray(inputs, float), "dir": str(self.dir)}
        # a fresh interpreter (no fork of a process holding CasADi's threads, no re-import of the
        # user's script as multiprocessing's spawn does), talking over an inherited socket
        ours, theirs = socket.socketpair()
        self.conn = Connection(os.dup(ours.fileno()))
        ours.close()
        try:
            self.proc: subprocess.Popen[bytes] | None = subprocess.Popen(
                [sys.executable, "-m", "jointsim.fmus.isolation_worker", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), preexec_fn=_ignore_sigint, stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        try:
            self.conn.send(spec)
            self._call(("start",), "instantiation", START_TIMEOUT, send=False)
        except BaseException:
            self.free()
            raise

    # the runtime interface ----------------------------------------------------------------
    def set_inputs(self, u: np.ndarray) -> None:
        self.pending = np.array(u, float)

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        self.outputs = self._call(("step", self.pending, t, h), "doStep", self.timeout)

    def cycle(self, u: np.ndarray, t: float, h: float) -> np.ndarray:
        """set_inputs, do_step, get_outputs: one round trip to the child."""
        self.set_inputs(u)
        self.do_step(t, h)
        return self.get_outputs()

    def get_outputs(self) -> np.ndarray:
        if self.outputs is None:  # before the first step: the outputs after initialisation
            self.outputs = self._call(("get",), "get outputs", self.timeout)
        return np.array(self.outputs, float)

    def free(self) -> None:
        """Free the FMU in the child (briefly), stop the child, remove the folder: on every path."""
        proc, self.proc = getattr(self, "proc", None), None
        if proc is not None:
            try:
                if proc.poll() is None:
                    self.conn.send_bytes(_frame(("free",)))
                    if self.conn.poll(5.0):
                        self.conn.recv_bytes()
            except (OSError, EOFError, ValueError):
                pass
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)
        if getattr(self, "conn", None) is not None:
            self.conn.close()
        folder, self.dir = self.dir, None
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)

    # the pipe -----------------------------------------------------------------------------
    def _call(self, message: tuple[Any, ...], call: str, timeout: float, send: bool = True) -> Any:
        proc = self.proc
        assert proc is not None
        try:
            if send:
                self.conn.send_bytes(_frame(message))
            ready = self.conn.poll(timeout)
        except (OSError, EOFError):
            ready = True  # the child is gone: recv below says how
        except BaseException:
            proc.kill()  # Ctrl-C while the FMU computes: it does not get to finish
            raise
        if not ready:
            proc.kill()
            proc.wait(5.0)
            raise SimulationError(f"{self.where}: {call} did not return within {timeout:g} s (fmu_timeout); "
                                  f"the FMU process was stopped at t = {self.t:.9g} s")
        try:
            raw = self.conn.recv_bytes()
        except (EOFError, OSError):
            try:
                code = proc.wait(5.0)
            except subprocess.TimeoutExpired:
                code = None
            raise SimulationError(f"{self.where}: the FMU crashed in {call} at t = {self.t:.9g} s "
                                  f"({_exit_text(code)})") from None
        if raw[:1] == FLOATS:  # a step's outputs
            return np.frombuffer(raw, dtype="<f8", offset=1).copy()
        status, payload = pickle.loads(raw[1:])
        if status == "ended":
            raise SimulationEnded(payload)
        if status == "error":
            raise SimulationError(payload)
        return payload


STEP, FLOATS, PICKLED = b"S", b"K", b"P"  # frame kinds: a step call, its outputs as float64, any other message


def _frame(message: tuple[Any, ...]) -> bytes:
    """A call as one frame: a step as binary floats (t, h, inputs), anything else pickled."""
    if message[0] == "step":
        _, u, t, h = message
        return STEP + struct.pack("<2d", t, h) + np.ascontiguousarray(u, dtype="<f8").tobytes()
    return PICKLED + pickle.dumps(message)


def _ignore_sigint() -> None:
    """In the child before it starts: Ctrl-C goes to jointsim, which stops the child itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _exit_text(code: int | None) -> str:
    if code is None:
        return "the process did not exit"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"the process exited with status {code}"
