"""64-bit integers that black boxes (FMI 3 Int64 / UInt64 variables) exchange, carried exactly beside
the float64 signal vector of the stepwise engine: a float64 holds every integer only up to 2^53, so
2^63 + 5 would arrive as 2^63. After each box's get its 64-bit outputs' exact values are kept per
signal slot; a 64-bit input fed from such a slot is set to the exact value (where the float64 signal
still is what it rounds); each record keeps them, and the result holds those signals as integer
arrays. A value beyond 2^53 that feeds anything else (a symbolic block, a Real input) is an error
naming both ends, not a rounded number."""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import SimulationError

EXACT_INTEGER = 2**53  # the largest integer every smaller one of which a float64 holds exactly


NONE: dict[int, int] = {}  # a box without exact inputs (never written)


class ExactIntegers:
    """The exact values of a run's 64-bit integer outputs (see the module docstring)."""

    def __init__(self, lay: Any, n_records: int) -> None:
        plan = lay.plan
        self.values: dict[int, int] = {}  # signal slot -> exact value after its box's last get
        self.labels: dict[int, str] = {}  # slot -> "block.port" (with [i] in an array)
        self.outputs: dict[str, list[tuple[int, int]]] = {}  # box -> (output element, slot)
        self.signals: dict[str, list[int]] = {}  # "block.port" -> its slots
        for path in lay.black:
            for port, offset, n in getattr(plan.blocks[path], "exact_outputs", lambda: [])():
                name = f"{path}.{port}"
                start = lay.sig.slices[name].start
                slots = list(range(start, start + n))
                self.signals[name] = slots
                self.outputs.setdefault(path, []).extend((offset + e, s) for e, s in enumerate(slots))
                self.labels.update({s: name + (f"[{e}]" if n > 1 else "") for e, s in enumerate(slots)})
        self.feeds: dict[str, list[tuple[int, int]]] = {}  # box -> (input element, slot) of its exact inputs
        self.lossy: dict[int, str] = {}  # slot -> an input that takes it as float64
        for dst in lay.plan.order if self.labels else ():
            if dst not in lay.inputs:
                continue
            idx, _, pos = lay.gather_plan(dst)  # signal slots and the input elements they fill
            exact_in = getattr(plan.blocks[dst], "exact_input_elements", lambda: set())() if dst in lay.black \
                else set()
            for j, slot in zip(pos, idx):
                if slot not in self.labels:
                    continue
                if j in exact_in:
                    self.feeds.setdefault(dst, []).append((int(j), int(slot)))
                else:
                    self.lossy.setdefault(int(slot), f"{dst} (input element {j})")
        self.active = bool(self.labels)
        self.slots = sorted(self.labels)
        self.history = np.zeros((n_records + 1, len(self.slots)), dtype=object) if self.active else None

    def inputs_of(self, path: str) -> dict[int, int]:
        """Input element -> exact value for box ``path``'s 64-bit inputs (from the current values)."""
        feeds = self.feeds.get(path)
        return {j: self.values[s] for j, s in feeds if s in self.values} if feeds else NONE

    def took(self, path: str, runtime: Any) -> None:
        """Keep the exact values box ``path`` read in its last get; refuse one beyond 2^53 that a
        float64 input takes."""
        outputs = self.outputs.get(path)
        if not outputs:
            return
        got = getattr(runtime, "last_exact", {})
        for e, slot in outputs:
            if e not in got:
                continue
            v = self.values[slot] = int(got[e])
            if abs(v) > EXACT_INTEGER and slot in self.lossy:
                raise SimulationError(f"{self.labels[slot]} = {v} is beyond 2^53 and feeds {self.lossy[slot]}, which "
                                      "takes it as a float64 (it would be rounded): connect it to a 64-bit integer "
                                      "input only")

    def record(self, rec: int, sig: np.ndarray) -> None:
        """Row ``rec`` of the records: each slot's exact value (before its box's first get: the signal's)."""
        if self.history is not None:
            self.history[rec] = [self.values.get(s, int(round(sig[s]))) for s in self.slots]

    def histories(self, n: int) -> dict[str, np.ndarray]:
        """Signal name -> its first ``n`` records as exact integers (uint64 where none is negative)."""
        if self.history is None:
            return {}
        column = {s: i for i, s in enumerate(self.slots)}
        out = {}
        for name, slots in self.signals.items():
            values = self.history[:n, [column[s] for s in slots]]
            negative = any(v < 0 for v in values.ravel())
            out[name] = np.array(values.tolist(), dtype=np.int64 if negative else np.uint64).reshape(n, len(slots))
        return out
