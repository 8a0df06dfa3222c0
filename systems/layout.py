"""Where everything of a run lives: the signal vector, the state vector X with typed entries, the
parameter vector P, and the recording arithmetic."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
from jointsim.components.block import Layout, ModelError, suggest

from .schedule import Plan
from .structure import is_multiple

MAX_RECORDS = 200_000
Params = dict[str, Any]  # a run's parameter values: "block.param" -> value (SI), blocks left unchanged


class Entry(NamedTuple):
    """A key of the run's state vector X: its kind and whose it is (a block path, nothing for the
    step counter). Typed, so nothing parses names back."""

    kind: str  # "step" | "continuous" | "discrete" | "held" (a discrete block's held outputs)
    owner: str = ""


STEP = Entry("step")


@dataclass
class RunLayout:
    """Where everything of a run lives: the signal vector, the state vector X, parameters P.

    X = [k, continuous states, discrete states, held discrete outputs]. A run's history keeps the
    entries ``recorded`` of X: k and the recorded block states (held outputs are signals already).
    """

    plan: Plan

    def __post_init__(self) -> None:
        plan = self.plan
        self.sig = Layout()
        for path in plan.order:
            for port, spec in plan.blocks[path].outputs_spec.items():
                self.sig.add(f"{path}.{port}", spec.size)
        self.cont = [p for p in plan.order if self._sym(p) and not plan.blocks[p].is_discrete]
        self.disc = [p for p in plan.order if self._sym(p) and plan.blocks[p].is_discrete]
        self.black = [p for p in plan.order if not self._sym(p)]
        self.X = Layout()
        self.X.add(STEP, 1)
        self.xc = {p: self.X.add(Entry("continuous", p), plan.blocks[p].model.x_layout.size) for p in self.cont}
        self.xd = {p: self.X.add(Entry("discrete", p), plan.blocks[p].model.x_layout.size) for p in self.disc}
        self.hold = {p: self.X.add(Entry("held", p), plan.blocks[p].model.y_layout.size) for p in self.disc}
        self.P = Layout()
        self.p = {p: self.P.add(p, plan.blocks[p].model.p_layout.size)
                  for p in plan.order if self._sym(p)}
        # block path -> (first signal index, size) of its outputs
        self.block_sig = {}
        for path in plan.order:
            names = [f"{path}.{n}" for n in plan.blocks[path].outputs_spec]
            if names:
                first, last = self.sig.slices[names[0]], self.sig.slices[names[-1]]
                self.block_sig[path] = slice(first.start, last.stop)
            else:
                self.block_sig[path] = slice(0, 0)
        self.inputs = {p: self._input_plan(p) for p in plan.order}
        self._gather_plans: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.recorded = np.array(self._recorded_entries(), dtype=int)
        self.column = {int(x): c for c, x in enumerate(self.recorded)}  # X index -> history column

    def _recorded_entries(self) -> list[int]:
        entries = [0]
        for path, sl in {**self.xc, **self.xd}.items():
            blk = self.plan.blocks[path]
            for sname, ssl in blk.model.x_layout.slices.items():
                if blk.states[sname].recorded:
                    entries += range(sl.start + ssl.start, sl.start + ssl.stop)
        return entries

    def _sym(self, path: str) -> bool:
        return self.plan.blocks[path].is_symbolic

    def _input_plan(self, path: str) -> list[tuple[str, Any, Any]]:
        """Per input of a block, in declaration order: ('sig', source block, slice in the source's
        outputs) or ('const', default values, None)."""
        out = []
        for port, spec in self.plan.blocks[path].inputs.items():
            src = self.plan.source.get((path, port))
            if src is None:  # a default, or zeros for an input driven from outside (export)
                out.append(("const", np.asarray(spec.default if spec.default else [0.0] * spec.size, float), None))
            else:
                gsl = self.sig.slices[f"{src[0]}.{src[1]}"]
                base = self.block_sig[src[0]].start
                out.append(("sig", src[0], slice(gsl.start - base, gsl.stop - base)))
        return out

    def gather_plan(self, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A block's input vector as one indexing of the signal vector: (signal indices, the vector
        with the defaults of undriven inputs in place, where the signals go), built once per block."""
        cache = self._gather_plans
        if path not in cache:
            parts, idx, pos = [], [], []
            at = 0
            for kind, ref, sl in self.inputs[path]:
                if kind == "const":
                    parts.append(ref)
                    at += len(ref)
                else:
                    g = self.global_slice(ref, sl)
                    parts.append(np.zeros(g.stop - g.start))
                    idx += range(g.start, g.stop)
                    pos += range(at, at + g.stop - g.start)
                    at += g.stop - g.start
            template = np.concatenate(parts) if parts else np.zeros(0)
            cache[path] = (np.array(idx, dtype=np.intp), template, np.array(pos, dtype=np.intp))
        return cache[path]

    def global_slice(self, src: str, local: slice) -> slice:
        base = self.block_sig[src].start
        return slice(base + local.start, base + local.stop)

    def values(self, params: Params | None) -> dict[str, dict[str, np.ndarray]]:
        """Per block with overrides (symbolic, or a black box such as an FMU): its parameter values with
        ``params`` ("block.param" -> value, nested blocks as "sub/block.param") validated and put in;
        the blocks stay unchanged."""
        grouped: dict[str, dict[str, Any]] = {}
        for path, value in (params or {}).items():
            if "." not in path:
                raise ModelError(f"parameter path '{path}' must look like block.param")
            blk, name = path.rsplit(".", 1)
            if blk in self.plan.networks.members:  # an acausal element: its network holds its parameters
                blk, rel = self.plan.networks.members[blk]
                name = f"{rel}.{name}"
            if blk not in self.plan.blocks:
                raise ModelError(f"run parameters: no block '{blk}'{suggest(blk, list(self.plan.blocks))}")
            grouped.setdefault(blk, {})[name] = value
        return {blk: self.plan.blocks[blk].values_with(over) for blk, over in grouped.items()}

    def x0(self, params: Params | None = None) -> np.ndarray:
        x = np.zeros(self.X.size)
        values = self.values(params)
        for p, sl in {**self.xc, **self.xd}.items():
            x[sl] = self.plan.blocks[p].state_start(values.get(p))
        return x

    def p0(self, params: Params | None = None) -> np.ndarray:
        pv = np.zeros(self.P.size)
        values = self.values(params)
        for path, sl in self.p.items():
            blk = self.plan.blocks[path]
            own = values.get(path, blk.values)
            run = {prm.name: np.asarray(self.plan.step, float) for prm in blk.parameters
                   if prm.from_run == "step" and np.all(np.asarray(own[prm.name]) == np.asarray(prm.default))}
            pv[sl] = blk.parameter_vector_of({**own, **run}) if path in values or run else blk.parameter_vector
        return pv

    def bounds(self) -> np.ndarray:
        b = np.full(self.X.size, np.inf)
        for p, sl in {**self.xc, **self.xd}.items():
            b[sl] = [s.bound for s in self.plan.blocks[p].states.values() for _ in range(s.size)]
        return b

    def state_name(self, index: int) -> str:
        for key, sl in self.X.slices.items():
            if sl.start <= index < sl.stop:
                off = index - sl.start
                if key.kind in ("continuous", "discrete"):
                    blk = self.plan.blocks[key.owner]
                    for sname, ssl in blk.model.x_layout.slices.items():
                        if ssl.start <= off < ssl.stop:
                            return f"{key.owner}.{sname} (state)"
                if key.kind == "held":
                    return f"{key.owner}.held_output[{off}]"
                return "step counter"
        return f"X[{index}]"

    def state_unit(self, index: int) -> str:
        """The SI unit of entry ``index`` of X ('' for bookkeeping entries and states without a quantity)."""
        for key, sl in self.X.slices.items():
            if sl.start <= index < sl.stop and key.kind in ("continuous", "discrete", "held"):
                blk = self.plan.blocks[key.owner]
                held = key.kind == "held"  # a sampled block's held outputs: the unit of their port
                for name, ssl in (blk.model.y_layout if held else blk.model.x_layout).slices.items():
                    if ssl.start <= index - sl.start < ssl.stop:
                        spec = blk.outputs_spec.get(name) if held else blk.states.get(name)
                        return spec.quantity.unit if spec is not None and spec.quantity else ""
        return ""

    def signal_name(self, index: int) -> str:
        for name, sl in self.sig.slices.items():
            if sl.start <= index < sl.stop:
                return name
        return f"signal[{index}]"


def assemble(lay: RunLayout, pieces: dict[str, Any]) -> Any:
    """The state vector from its named pieces (empty pieces left out: CasADi may shape them 1x0)."""
    return ca.vertcat(*[pieces[name] for name, sl in lay.X.slices.items() if sl.stop > sl.start])


def record_interval(output_step: float | None, h: float, m: int, n_steps: int) -> int:
    """Recording interval in base steps: a multiple or a divisor of the hyperperiod m that
    divides the run; by default every hyperperiod, coarsened to at most MAX_RECORDS records."""
    if output_step is None:
        n_hyper = n_steps // m
        return m * max(1, -(-n_hyper // MAX_RECORDS))
    if not (isinstance(output_step, (int, float)) and np.isfinite(output_step) and output_step > 0):
        raise ModelError(f"output_step must be a positive number of seconds, got {output_step!r}")
    rec = is_multiple(output_step, h, rel=1e-9)
    if rec is None or not (rec % m == 0 or m % rec == 0):
        raise ModelError(f"output_step {output_step:g} s must be a whole number of base steps "
                         f"({h:g} s) that divides or is a multiple of the hyperperiod ({m} steps)")
    if n_steps % rec:
        raise ModelError(f"t_end must be a whole multiple of output_step {output_step:g} s")
    return rec
