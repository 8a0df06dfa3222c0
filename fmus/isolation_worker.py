"""The child process of an isolated FMU (fmus.isolation): ``python -m jointsim.fmus.isolation_worker FD``
with FD a socket to the parent. It receives the block's description, builds and instantiates the FMU
in the folder the parent unpacked, then answers calls (step, get, free) until told to free it."""

from __future__ import annotations

import signal
import sys
from multiprocessing.connection import Connection
from typing import Any

from jointsim.systems.errors import SimulationEnded, SimulationError

from .fmu_block import FMUBlock


def serve(conn: Any, spec: dict[str, Any]) -> None:
    """Build the block, instantiate it in the given folder, answer calls until 'free'."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    rt = None
    try:
        block = FMUBlock(spec["name"], spec["path"], communication_step=spec["communication_step"],
                         input_defaults=spec["input_defaults"], isolate=False, **spec["params"])
        rt = block.instantiate(spec["step"], spec["t_end"], spec["values"], spec["inputs"], unzipped=spec["dir"])
        conn.send(("ok", None))
        while True:
            call, *args = conn.recv()
            try:
                if call == "step":
                    u, t, h = args
                    conn.send(("ok", rt.cycle(u, t, h)))
                elif call == "get":
                    conn.send(("ok", rt.get_outputs()))
                elif call == "free":
                    rt.free()
                    rt = None
                    conn.send(("ok", None))
                    return
            except SimulationEnded as end:
                conn.send(("ended", str(end)))
            except SimulationError as exc:
                conn.send(("error", str(exc)))
    except SimulationError as exc:
        conn.send(("error", str(exc)))
    except Exception as exc:  # a bad block spec: the parent reports it
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        if rt is not None:
            rt.free()




if __name__ == "__main__":
    connection = Connection(int(sys.argv[1]))
    serve(connection, connection.recv())
