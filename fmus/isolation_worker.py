"""The child process of an isolated FMU (fmus.isolation): ``python -m jointsim.fmus.isolation_worker FD``
with FD a socket to the parent. It receives the block's description, builds and instantiates the FMU
in the folder the parent unpacked, then answers calls (step, get, free) until told to free it."""

from __future__ import annotations

import pickle
import signal
import struct
import sys
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from jointsim.systems.errors import SimulationEnded, SimulationError

from .crash_report import disable as no_crash_line
from .fmu_block import FMUBlock
from .isolation import FLOATS, PICKLED, STEP


def reply(conn: Any, status: str, payload: Any) -> None:
    """A pickled answer (start, get, free, errors, the end of the simulation)."""
    conn.send_bytes(PICKLED + pickle.dumps((status, payload)))


def serve(conn: Any, spec: dict[str, Any]) -> None:
    """Build the block, instantiate it in the given folder, answer calls until 'free'. A step is
    one binary frame each way (t, h and the inputs in; the outputs back), ~20 us of round trip
    where pickled tuples took ~100."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    rt = None
    try:
        block = FMUBlock(spec["name"], spec["path"], communication_step=spec["communication_step"],
                         input_defaults=spec["input_defaults"], isolate=False, fmi_type=spec["fmi_type"],
                         **spec["params"])
        rt = block.instantiate(spec["step"], spec["t_end"], spec["values"], spec["inputs"], unzipped=spec["dir"])
        rt.exact_ints = False  # the values cross the pipe as float64: beyond 2^53 is refused, not rounded
        reply(conn, "ok", None)
        while True:
            frame = conn.recv_bytes()
            try:
                if frame[:1] == STEP:
                    t, h = struct.unpack_from("<2d", frame, 1)
                    out = rt.cycle(np.frombuffer(frame, dtype="<f8", offset=17), t, h)
                    conn.send_bytes(FLOATS + np.ascontiguousarray(out, dtype="<f8").tobytes())
                    continue
                call, *_ = pickle.loads(frame[1:])
                if call == "get":
                    reply(conn, "ok", rt.get_outputs())
                elif call == "free":
                    rt.free()
                    rt = None
                    reply(conn, "ok", None)
                    return
            except SimulationEnded as end:
                reply(conn, "ended", str(end))
            except SimulationError as exc:
                reply(conn, "error", str(exc))
    except SimulationError as exc:
        reply(conn, "error", str(exc))
    except Exception as exc:  # a bad block spec: the parent reports it
        reply(conn, "error", f"{type(exc).__name__}: {exc}")
    finally:
        if rt is not None:
            rt.free()


if __name__ == "__main__":
    no_crash_line()  # the parent names the crash and keeps the partial result
    connection = Connection(int(sys.argv[1]))
    serve(connection, connection.recv())
