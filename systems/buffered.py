"""BufferedCall: a CasADi function called through numpy buffers it owns (converting CasADi's DM
results element by element costs as much as a native chunk itself)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


class BufferedCall:
    """Calls a CasADi function with dense inputs and outputs through numpy buffers it owns."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self.dense = all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out()))
        if not self.dense:
            return
        self.buf, self.run = fn.buffer()
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))
        self.shapes = [fn.size_out(i) for i in range(fn.n_out())]
        self.given: list[np.ndarray | None] = [None] * fn.n_in()  # last value of each tiled input

    def __call__(self, *args: np.ndarray, into: dict[int, np.ndarray] | None = None) -> list[np.ndarray]:
        """The outputs, each reshaped to its CasADi shape; output i goes to ``into[i]`` (a C-contiguous
        float array of its size: the transpose of its column-major shape) where given."""
        if not self.dense:
            res = [np.asarray(v) for v in self.fn(*args)]
            for i, target in (into or {}).items():
                target[...] = res[i].T.reshape(target.shape)
            return res
        for i, (buf, a) in enumerate(zip(self.ins, args)):
            flat = np.ravel(a, order="F")
            if flat.size == buf.size:
                buf[:] = flat
            elif self.given[i] is None or not np.array_equal(flat, self.given[i]):
                # a mapped input given once (the parameters of every unit of a mapaccum) is repeated;
                # the parameters rarely change between chunks, so only a new value is tiled again
                buf[:] = np.tile(flat, buf.size // max(flat.size, 1))
                self.given[i] = flat.copy()
        outs = list(self.outs)
        for i, target in (into or {}).items():
            if target.dtype != np.float64 or not target.flags.c_contiguous or target.size != outs[i].size:
                raise ValueError(f"output {i} of {self.fn.name()} needs a C-contiguous float64 array of "
                                 f"{outs[i].size} values")
            self.buf.set_res(i, memoryview(target))
            outs[i] = target.reshape(-1)
        self.run()
        for i in into or {}:
            self.buf.set_res(i, memoryview(self.outs[i]))  # back to the own buffer for calls without it
        return [o.reshape(shape, order="F") for o, shape in zip(outs, self.shapes)]


class FastCall(BufferedCall):
    """The lean call of a single-output function (the stepwise engine's blocks): the buffers of
    BufferedCall without its tiling and reshaping, ~2 us per call where ``fn(*arrays)`` takes ~60 us,
    bit for bit the same result. The returned array is overwritten by the next call."""

    def __init__(self, fn: ca.Function) -> None:
        super().__init__(fn)
        self.lean = self.dense and fn.n_out() == 1 and all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in()))

    def __call__(self, *args: Any) -> np.ndarray:  # type: ignore[override]
        if not self.lean:
            return np.asarray(self.fn(*args), float).ravel(order="F")
        for buf, a in zip(self.ins, args):
            buf[:] = np.ravel(a)
        self.run()
        return self.outs[0]
