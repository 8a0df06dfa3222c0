"""The master algorithm: one schedule, two engines.

Semantics of one base step h, at t_k = k h (both engines execute exactly this):
1. Output phase, in schedule order: continuous blocks' outputs from their state (and inputs where
   they feed through); discrete blocks with a sample hit compute outputs from state and inputs,
   others hold (zero-order hold); FMUs with a hit get their inputs set and outputs read.
2. The energy ledger adds the interval [t_{k-1}, t_k] of every physical connection.
3. Discrete blocks with a hit update their state (from the inputs of the output phase).
4. All symbolic continuous blocks are integrated together over [t_k, t_k + h] (RK4 default, each
   stage re-evaluating their outputs; switching conditions declared as modes (Block.mode) are
   decided at t_k and kept through the stages) with discrete and FMU outputs held; FMUs do their step,
   Jacobi (all from t_k inputs) or Gauss-Seidel (in schedule order, each FMU seeing the new
   outputs of FMUs stepped before it).

The compiled engine fuses a hyperperiod (the common multiple of all sample periods) into one
CasADi function and runs many of them natively; the stepwise engine loops over base steps in
Python and calls each block (the only way to run black-box FMUs).
"""

from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import casadi as ca
import numpy as np
from jointsim.components.block import Layout, ModelError

from .integrators import INTEGRATORS
from .results import Result
from .schedule import Plan
from .structure import is_multiple

if TYPE_CHECKING:
    from .diagram import Diagram

METHODS = tuple(INTEGRATORS)  # rk4, euler, symplectic, implicit (systems/integrators.py)
MAX_RECORDS = 200_000


class SimulationError(RuntimeError):
    """A run could not continue; ``result`` holds the partial data recorded up to the stop."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result


class DivergenceError(SimulationError):
    """A signal or state became NaN/inf or left its declared physical bound."""


class Entry(NamedTuple):
    """A key of the run's state vector X: its kind and whose it is (a block path, a connection
    label, nothing for the step counter). Typed, so nothing parses names back."""

    kind: str  # "step" | "continuous" | "discrete" | "held" (a discrete block's held outputs) | "ledger"
    owner: str = ""


STEP = Entry("step")


@dataclass
class RunLayout:
    """Where everything of a run lives: the signal vector, the state vector X, parameters P.

    X = [k, continuous states, discrete states, held discrete outputs, ledger]; the ledger holds
    per physical connection [E_motion, E_force, tau_prev, w_prev, phi_prev]. A run's history
    keeps the entries ``recorded`` of X: k, the recorded block states and the two energies per
    connection (held outputs are signals already; the rest is bookkeeping of one step).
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
        self.ledger: list[tuple[slice, int, bool]] = []
        for pc in plan.physical:
            n = plan.blocks[pc.motion].flanges[pc.motion_flange].size
            coupled = pc.motion in self.cont and pc.force in self.cont
            self.ledger.append((self.X.add(Entry("ledger", pc.label), 2 + 3 * n), n, coupled))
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
        self.recorded = np.array(self._recorded_entries(), dtype=int)
        self.column = {int(x): c for c, x in enumerate(self.recorded)}  # X index -> history column

    def _recorded_entries(self) -> list[int]:
        entries = [0]
        for path, sl in {**self.xc, **self.xd}.items():
            blk = self.plan.blocks[path]
            for sname, ssl in blk.model.x_layout.slices.items():
                if blk.states[sname].recorded:
                    entries += range(sl.start + ssl.start, sl.start + ssl.stop)
        for lsl, _n, _coupled in self.ledger:
            entries += [lsl.start, lsl.start + 1]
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

    def global_slice(self, src: str, local: slice) -> slice:
        base = self.block_sig[src].start
        return slice(base + local.start, base + local.stop)

    def x0(self) -> np.ndarray:
        x = np.zeros(self.X.size)
        for p, sl in {**self.xc, **self.xd}.items():
            x[sl] = self.plan.blocks[p].state_start()
        return x

    def p0(self) -> np.ndarray:
        pv = np.zeros(self.P.size)
        for path, sl in self.p.items():
            pv[sl] = self.plan.blocks[path].parameter_vector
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
                return "step counter" if key == STEP else f"energy ledger of {key.owner}"
        return f"X[{index}]"

    def signal_name(self, index: int) -> str:
        for name, sl in self.sig.slices.items():
            if sl.start <= index < sl.stop:
                return name
        return f"signal[{index}]"


def ledger_increment(h: float, coupled: bool, tau0: Any, w0: Any, phi0: Any,
                     tau1: Any, w1: Any, phi1: Any) -> tuple[Any, Any]:
    """(energy received by the motion side, energy delivered by the force side) over one step.

    Integrated coupling: both sides see the same trajectories, trapezoid for both. Held
    coupling: the motion side moved under the held torque tau0, the force side saw the held
    speed w0 while its torque went from tau0 to tau1.
    """
    dot = ca.dot if isinstance(tau0, (ca.SX, ca.MX)) else np.dot
    if coupled:
        e = 0.5 * h * (dot(tau0, w0) + dot(tau1, w1))
        return e, e
    return dot(tau0, phi1 - phi0), 0.5 * h * dot(w0, tau0 + tau1)


class Stepper:
    """Builds the CasADi pieces both engines share: block evaluation and the continuous step."""

    def __init__(self, lay: RunLayout, method: str) -> None:
        if method not in METHODS:
            raise ModelError(f"unknown integration method '{method}'; expected one of {METHODS}")
        self.lay, self.plan, self.h, self.method = lay, lay.plan, lay.plan.step, method
        self.inject: dict[tuple[str, str], Any] = {}  # opened connections: (block, input) -> value
        # analysis of several loops at once: (block, input) -> 0/1 symbol choosing its own source (0)
        # or the injected value (1), so one model holds every single-opened variant
        self.select: dict[tuple[str, str], Any] = {}
        self.small_signal = False  # analysis: use blocks' small-signal outputs (quantisers as identity)
        self.integrator = INTEGRATORS[method]
        self.kinematic_pairs = _kinematic_pairs(lay) if self.integrator.kinematic_pairs else []

    def inputs_of(self, path: str, outs: dict[str, Any]) -> Any:
        """A block's input vector from the outputs computed so far; inputs whose source is not
        evaluated yet are zeros (only valid where the block has no feedthrough from them)."""
        parts = []
        for port, (kind, ref, sl) in zip(self.plan.blocks[path].inputs, self.lay.inputs[path]):
            key = (path, port)
            if key in self.inject and key not in self.select:
                parts.append(self.inject[key])
                continue
            if kind == "const":
                own = ca.MX(ref)
            elif ref in outs:
                own = outs[ref][sl]
            else:
                own = ca.MX.zeros(sl.stop - sl.start)
            if key in self.select:
                own = self.select[key] * self.inject[key] + (1 - self.select[key]) * own
            parts.append(own)
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def eval_symbolic(self, t: Any, X: Any, P: Any, base: dict[str, Any], evaluate: list[str],
                      ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Evaluate blocks ``evaluate`` in schedule order over outputs ``base`` of the others.
        Returns (outputs per block, complete inputs per evaluated block)."""
        lay = self.lay
        outs = dict(base)
        for path in evaluate:
            x = X[lay.xc[path]] if path in lay.xc else X[lay.xd[path]]
            model = self.plan.blocks[path].model
            fn = model.out_small_signal if self.small_signal else model.out
            outs[path] = fn(t, x, self.inputs_of(path, outs), P[lay.p[path]])
        return outs, {path: self.inputs_of(path, outs) for path in evaluate}

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None) -> Any:
        """d(continuous states)/dt with outputs of non-continuous blocks held at ``held``. Blocks
        with modes (Block.mode) use ``frozen[block]`` where given; ``modes`` collects the modes
        evaluated here (an integrator's first stage)."""
        lay = self.lay
        Xs = self._with_xc(X, xc)
        outs, ins = self.eval_symbolic(t, Xs, P, held, lay.cont)
        parts = []
        for p in lay.cont:
            model, args = self.plan.blocks[p].model, (t, Xs[lay.xc[p]], ins[p], P[lay.p[p]])
            if model.modes is None:
                parts.append(model.dyn(*args))
                continue
            m = frozen[p] if frozen is not None else model.modes(*args)
            if modes is not None:
                modes[p] = m
            parts.append(model.dyn_frozen(*args, m))
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def _with_xc(self, X: Any, xc: Any) -> Any:
        if not self.lay.cont:
            return X
        lo = self.lay.xc[self.lay.cont[0]].start
        hi = self.lay.xc[self.lay.cont[-1]].stop
        return ca.vertcat(_rows(X, 0, lo), xc, _rows(X, hi))

    def xc_of(self, X: Any) -> Any:
        if not self.lay.cont:
            return X[0:0]
        return X[self.lay.xc[self.lay.cont[0]].start: self.lay.xc[self.lay.cont[-1]].stop]

    def integrate(self, t: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        """Continuous states after one base step, by the run's integration method."""
        xc = self.xc_of(X)
        if xc.numel() == 0:
            return xc
        return self.integrator.step(self, t, xc, X, P, held)

    def continuous_step_function(self) -> ca.Function:
        """(t, X, P, sig) -> continuous states at t + h, non-continuous outputs taken from sig."""
        lay = self.lay
        t = ca.MX.sym("t")
        X = ca.MX.sym("X", lay.X.size)
        P = ca.MX.sym("P", lay.P.size)
        S = ca.MX.sym("sig", lay.sig.size)
        held = {p: S[lay.block_sig[p]] for p in self.plan.order if p not in lay.cont}
        xc1 = self.integrate(t, X, P, held)
        return _maybe_expand(ca.Function("cont_step", [t, X, P, S], [xc1]), self.method)


def _kinematic_pairs(lay: RunLayout) -> list[tuple[int, int]]:
    """(i, j) in the continuous-state vector where d x_i/dt is exactly the state x_j (an angle and
    its speed, a position and its velocity): the pairs semi-implicit Euler updates in order."""
    pairs, off = [], 0
    for path in lay.cont:
        model = lay.plan.blocks[path].model
        x, dx = model._x_sym, model._dyn_expr
        local = {x[k].name(): k for k in range(x.numel())} if x.numel() else {}
        for i in range(dx.numel()):
            e = dx[i]
            if e.is_symbolic() and e.name() in local and local[e.name()] != i:
                pairs.append((off + i, off + local[e.name()]))
        off += lay.xc[path].stop - lay.xc[path].start
    return pairs


def _rows(X: Any, start: int, stop: int | None = None) -> Any:
    """X[start:stop] as a column; CasADi shapes an empty slice 1x0, which vertcat refuses."""
    stop = X.numel() if stop is None else stop
    return X[start:stop] if stop > start else ca.MX(0, 1)


def _maybe_expand(f: ca.Function, method: str) -> ca.Function:
    return f.expand() if INTEGRATORS[method].expand else f


# =========================================================================================
# compiled engine
# =========================================================================================
class HyperperiodModel:
    """One hyperperiod of the diagram as CasADi expressions: the one model that the compiled
    engine runs, linearisation differentiates and FMU export turns into C (design principle 4).

    ``opened``: (block, input) -> size of connections driven from an extra input W instead, held
    over the hyperperiod (analysis points, FMU inputs); ``selectable``: each opened connection is
    switched by an entry of S (one model holds every single-opened variant); ``small_signal``:
    blocks' small-signal outputs (quantisers as identity); ``rec``: the base steps between records."""

    def __init__(self, lay: RunLayout, method: str = "rk4", rec: int | None = None,
                 opened: dict[tuple[str, str], int] | None = None, small_signal: bool = False,
                 selectable: bool = False) -> None:
        self.lay, self.plan, self.st = lay, lay.plan, Stepper(lay, method)
        self.st.small_signal = small_signal
        opened = opened or {}
        self.W = ca.MX.sym("W", sum(opened.values()))
        self.S = ca.MX.sym("S", len(opened) if selectable else 0)
        off = 0
        for i, (key, n) in enumerate(opened.items()):
            self.st.inject[key] = self.W[off: off + n]
            if selectable:
                self.st.select[key] = self.S[i]
            off += n
        m = self.plan.hyperperiod
        rec = rec or m
        self.sub = list(range(0, m, rec)) if rec < m else [0]  # the recorded sub-steps of one hyperperiod

    def output_phase(self, j: int, X: Any, P: Any) -> tuple[Any, dict[str, Any], dict[str, Any]]:
        """(the signal vector at sub-step j, outputs per block, inputs of the discrete blocks with a hit)."""
        lay, plan = self.lay, self.plan
        k = X[0] + j
        t = k * plan.step
        hits = [p for p in lay.disc if plan.rates[p].hit(j)]
        base = {p: X[lay.hold[p]] for p in lay.disc if p not in hits}
        evaluate = [p for p in plan.order if p in lay.cont or p in hits]
        outs, ins = self.st.eval_symbolic(t, X, P, base, evaluate)
        parts = [outs[p] for p in plan.order if lay.block_sig[p].stop > lay.block_sig[p].start]
        sig = ca.vertcat(*parts) if parts else ca.MX(0, 1)
        return sig, outs, {p: ins[p] for p in hits}

    def step(self, X: Any, P: Any) -> tuple[Any, list[Any], list[Any]]:
        """(X after one hyperperiod, signals at the recorded sub-steps, the recorded entries of X
        at those sub-steps)."""
        lay, plan, h = self.lay, self.plan, self.plan.step
        k0 = X[0]
        sigs, xs = [], []
        for j in range(plan.hyperperiod):
            t = (k0 + j) * h
            Xj = ca.vertcat(k0 + j, _rows(X, 1))
            sig, outs, hit_inputs = self.output_phase(j, X, P)
            if j in self.sub:
                sigs.append(sig)
                xs.append(Xj[list(lay.recorded)])
            X = _ledger_update(lay, X, sig, k0 + j, h)
            pieces = {name: X[sl] for name, sl in lay.X.slices.items()}
            for p, u in hit_inputs.items():
                blk = plan.blocks[p]
                pieces[Entry("discrete", p)] = blk.model.dyn(t, X[lay.xd[p]], u, P[lay.p[p]])
                pieces[Entry("held", p)] = outs[p]
            held = {p: outs[p] for p in plan.order if p not in lay.cont}
            xc1 = self.st.integrate(t, X, P, held)
            off = 0
            for p in lay.cont:
                n = lay.xc[p].stop - lay.xc[p].start
                pieces[Entry("continuous", p)] = xc1[off: off + n]
                off += n
            X = _assemble(lay, pieces)
        return ca.vertcat(k0 + plan.hyperperiod, _rows(X, 1)), sigs, xs


def hyperperiod_map(lay: RunLayout, opened: dict[tuple[str, str], int] | None = None, small_signal: bool = False,
                    selectable: bool = False, method: str = "rk4") -> tuple[ca.Function, HyperperiodModel]:
    """(X, P, W[, S]) -> (X after one hyperperiod, the signals at its start), with the connections
    ``opened`` driven by W (see HyperperiodModel), and the model behind it (its W and S symbols)."""
    model = HyperperiodModel(lay, method, None, opened, small_signal, selectable)
    X, P = ca.MX.sym("X", lay.X.size), ca.MX.sym("P", lay.P.size)
    Xn, sigs, _ = model.step(X, P)
    args = [X, P, model.W] + ([model.S] if selectable else [])
    return _maybe_expand(ca.Function("hyper_w", args, [Xn, sigs[0]]), method), model


class CompiledEngine:
    """Fuses one hyperperiod of the diagram into a CasADi function; runs many natively.

    ``rec`` is the recording interval in base steps: a multiple of the hyperperiod, or a divisor
    of it (then one hyperperiod yields several records)."""

    def __init__(self, lay: RunLayout, method: str, rec: int, native: bool = False,
                 inline_parameters: bool = False) -> None:
        self.lay, self.plan = lay, lay.plan
        self.model = HyperperiodModel(lay, method, rec)
        self.native = native and method != "implicit"  # the Newton solver stays in CasADi's VM
        self.codegen: dict[str, float | bool] = {}
        m = self.plan.hyperperiod
        self.rec = rec
        self.sub = self.model.sub
        self.per = rec // m if rec >= m else 1  # hyperperiods per mapped unit
        X = ca.MX.sym("X", lay.X.size)
        P = ca.MX.sym("P", lay.P.size)
        # inlined: the values are constants in the equations (the functions keep their P input,
        # unused), so CasADi folds them and drops the terms they zero: fewer operations per step
        self.inline_parameters = inline_parameters
        values = ca.MX(ca.DM(lay.p0())) if inline_parameters else P
        Xn, sigs, xs = self.model.step(X, values)
        self.hyper = _maybe_expand(ca.Function("hyper", [X, P], [Xn]), method)
        self.hyper_rec = _maybe_expand(ca.Function(
            "hyper_rec", [X, P], [Xn, ca.horzcat(*sigs), ca.horzcat(*xs)]), method)
        self.record = _maybe_expand(ca.Function("record", [X, P], [self.model.output_phase(0, X, values)[0]]),
                                    method)
        self._chunks: dict[int, ca.Function] = {}
        self._callers: dict[int, BufferedCall] = {}

    @property
    def records_per_unit(self) -> int:
        return len(self.sub)

    def call_chunk(self, units: int, X: np.ndarray, P: np.ndarray,
                   into: dict[int, np.ndarray] | None = None) -> list[np.ndarray]:
        """chunk(units)(X, P) as numpy arrays, through preallocated buffers: converting CasADi's
        DM results element by element costs as much as a native chunk itself. The arrays are
        overwritten by the next call; ``into`` (output index -> array) has outputs written straight
        into the caller's arrays (the run's histories) instead."""
        if units not in self._callers:
            self._callers[units] = BufferedCall(self.chunk(units))
        return self._callers[units](X, P, into=into)

    def chunk(self, units: int) -> ca.Function:
        """(X, P) -> (X after each unit, signals and states at each record) for ``units`` units
        (a unit is one record interval, or one hyperperiod when that holds several records)."""
        if units not in self._chunks:
            if self.per > 1:
                X = ca.MX.sym("X", self.lay.X.size)
                P = ca.MX.sym("P", self.lay.P.size)
                X1, S0, XS0 = self.hyper_rec(X, P)
                rest = self.hyper if self.per == 2 else self.hyper.fold(self.per - 1)
                unit = ca.Function("unit", [X, P], [rest(X1, P), S0, XS0])
            else:
                unit = self.hyper_rec
            fn = unit if units == 1 else unit.mapaccum(units)
            if self.native:
                from .codegen import native

                fn, self.codegen = native(fn)
            self._chunks[units] = fn
        return self._chunks[units]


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


def _assemble(lay: RunLayout, pieces: dict[str, Any]) -> Any:
    """The state vector from its named pieces (empty pieces left out: CasADi may shape them 1x0)."""
    return ca.vertcat(*[pieces[name] for name, sl in lay.X.slices.items() if sl.stop > sl.start])


def _ledger_update(lay: RunLayout, X: Any, sig: Any, k: Any, h: float) -> Any:
    """Add the interval [t_{k-1}, t_k] to every physical connection's ledger (no-op at k=0)."""
    if not lay.ledger:
        return X
    plan = lay.plan
    pieces = {name: X[sl] for name, sl in lay.X.slices.items()}
    valid = k > 0
    for pc, (lsl, n, coupled) in zip(plan.physical, lay.ledger):
        tau1, w1, phi1 = flange_signals(lay, pc, sig)
        L = X[lsl]
        tau0, w0, phi0 = L[2:2 + n], L[2 + n:2 + 2 * n], L[2 + 2 * n:2 + 3 * n]
        em, ef = ledger_increment(h, coupled, tau0, w0, phi0, tau1, w1, phi1)
        pieces[Entry("ledger", pc.label)] = ca.vertcat(L[0] + valid * em, L[1] + valid * ef, tau1, w1, phi1)
    return _assemble(lay, pieces)


def ledger_update_numeric(lay: RunLayout, X: np.ndarray, sig: np.ndarray, k: int, h: float) -> None:
    """The numeric twin of ``_ledger_update`` (stepwise engine, and the final interval)."""
    for pc, (lsl, n, coupled) in zip(lay.plan.physical, lay.ledger):
        tau1, w1, phi1 = (np.asarray(v, float) for v in flange_signals(lay, pc, sig))
        L = X[lsl]
        if k > 0:
            em, ef = ledger_increment(h, coupled, L[2:2 + n], L[2 + n:2 + 2 * n],
                                      L[2 + 2 * n:2 + 3 * n], tau1, w1, phi1)
            L[0] += em
            L[1] += ef
        L[2:2 + n], L[2 + n:2 + 2 * n], L[2 + 2 * n:2 + 3 * n] = tau1, w1, phi1


def flange_signals(lay: RunLayout, pc: Any, sig: Any) -> tuple[Any, Any, Any]:
    fl = lay.plan.blocks[pc.motion].flanges[pc.motion_flange]
    pos, spd, eff = fl.signal_names()
    fforce = lay.plan.blocks[pc.force].flanges[pc.force_flange]
    eff = f"{pc.force}.{fforce.signal_names()[2]}"
    return (sig[lay.sig.slices[eff]], sig[lay.sig.slices[f"{pc.motion}.{spd}"]],
            sig[lay.sig.slices[f"{pc.motion}.{pos}"]])


def record_interval(output_step: float | None, h: float, m: int, n_steps: int) -> int:
    """Recording interval in base steps: a multiple or a divisor of the hyperperiod m that
    divides the run; by default every hyperperiod, coarsened to at most MAX_RECORDS records."""
    if output_step is None:
        n_hyper = n_steps // m
        return m * max(1, -(-n_hyper // MAX_RECORDS))
    rec = is_multiple(output_step, h, rel=1e-9)
    if rec is None or not (rec % m == 0 or m % rec == 0):
        raise ModelError(f"output_step {output_step:g} s must be a whole number of base steps "
                         f"({h:g} s) that divides or is a multiple of the hyperperiod ({m} steps)")
    if n_steps % rec:
        raise ModelError(f"t_end must be a whole multiple of output_step {output_step:g} s")
    return rec


MAX_CACHED_ENGINES = 8


def cached_engine(diagram: Diagram, plan: Plan, method: str, rec: int, native: bool,
                   inline_parameters: bool = False) -> tuple[RunLayout, CompiledEngine]:
    """The compiled engine of this diagram's structure, built once: parameter values and start
    states are inputs, so a new run with other values reuses it (sweeps, repeated trials); with
    inlined parameters the values are part of the engine, so new values build a new one."""
    values = tuple(np.concatenate([plan.blocks[p].parameter_vector for p in plan.order
                                   if plan.blocks[p].is_symbolic] or [np.zeros(0)])) if inline_parameters else None
    key = (tuple((p, id(b), id(b.model)) for p, b in plan.blocks.items()),
           tuple(sorted(plan.source.items())), plan.step, method, rec, native, values)
    cache = diagram.__dict__.setdefault("_engines", {})
    if key not in cache:
        if len(cache) >= MAX_CACHED_ENGINES:
            cache.pop(next(iter(cache)))
        lay = RunLayout(plan)
        cache[key] = (lay, CompiledEngine(lay, method, rec, native, inline_parameters=inline_parameters))
    return cache[key]


def run_compiled(eng: CompiledEngine, n_rec: int, progress: bool, info: dict | None = None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None]:
    """(history of the recorded entries of X, signal history, complete X at the last record,
    why the run stopped early or None). A run that stops keeps its records up to the start of
    the last good unit (the chunks know the complete state only there; one hyperperiod at most
    is dropped when a unit holds several records)."""
    lay, rec = eng.lay, eng.rec
    eng.codegen = {"cached": True, "compile_s": 0.0} if eng.native else {}  # until chunk() builds C
    X, P, bounds = lay.x0(), lay.p0(), lay.bounds()[lay.recorded]
    rpu = eng.records_per_unit
    n_units = n_rec // rpu
    X_hist = np.empty((n_rec + 1, lay.recorded.size))
    sig_hist = np.empty((n_rec + 1, lay.sig.size))
    steps_per_unit = rec * rpu
    batch = max(1, min(20_000 // steps_per_unit, 1000))
    bar = Progress(n_units, progress)
    done = 0
    last_start: tuple[int, np.ndarray] | None = None  # (record, complete X) of the last good unit start

    def stop(first_bad: int, X_in: np.ndarray, Xs: np.ndarray | None, r0: int, why: str) -> tuple[Any, Any, Any, str]:
        good = first_bad - 1
        keep = last_start  # the first record of the chunk is bad: the last good unit of earlier chunks
        if good >= r0:
            unit = (good - r0) // rpu  # the chunk's unit holding the last good record; it started from
            keep = (r0 + unit * rpu, X_in if unit == 0 or Xs is None else Xs[:, unit - 1])  # input or a unit's end
        row, state = keep if keep is not None else (-1, None)
        return X_hist[:row + 1], sig_hist[:row + 1], None if state is None else state.copy(), why

    while done < n_units:
        # two chunk sizes per engine whatever the run length (each size is a mapaccum and, native,
        # a C build): full batches, then single units for the rest
        units = batch if n_units - done >= batch else 1
        r0, r1 = done * rpu, (done + units) * rpu
        # the chunk writes its records straight into the histories (one record is one column of
        # its outputs, one row here): no copy of ~40 000 x 300 values on the flagship
        Xs, _, _ = eng.call_chunk(units, X, P, into={1: sig_hist[r0:r1], 2: X_hist[r0:r1]})
        bad = first_bad(X_hist[r0:r1], sig_hist[r0:r1], bounds)
        if bad is not None:
            row = r0 + bad[0]
            return stop(row, X, Xs, r0, describe_bad(lay, bad[1], row * rec * lay.plan.step))
        last_start = (r0 + (units - 1) * rpu, (X if units == 1 else Xs[:, -2]).copy())  # the last unit's start
        X = Xs[:, -1].copy()
        done += units
        bar.update(done)
    bar.close()
    if info is not None:
        info.update(eng.codegen)
    sig_hist[n_rec] = np.asarray(eng.record(X, P)).ravel()
    ledger_update_numeric(lay, X, sig_hist[n_rec], int(X[0]), lay.plan.step)
    X_hist[n_rec] = X[lay.recorded]
    bad = first_bad(X_hist[n_rec:], sig_hist[n_rec:], bounds)
    if bad is not None:
        return stop(n_rec, X, None, n_rec, describe_bad(lay, bad[1], n_rec * rec * lay.plan.step))
    return X_hist, sig_hist, X, None


def first_bad(Xs: np.ndarray, S: np.ndarray, bounds: np.ndarray) -> tuple[int, tuple[str, int]] | None:
    """(row, ('state'|'signal', column)) of the first non-finite or out-of-bound entry of the
    recorded states ``Xs`` (bounds per column) or the signals ``S``."""
    if np.isfinite(S).all() and (np.abs(Xs) <= bounds).all():  # the usual case, vectorised (NaN fails <=)
        return None
    n = max(len(Xs), len(S))
    for i in range(n):
        if i < len(S) and not np.all(np.isfinite(S[i])):
            return i, ("signal", int(np.flatnonzero(~np.isfinite(S[i]))[0]))
        if i < len(Xs):
            bad = ~np.isfinite(Xs[i]) | (np.abs(Xs[i]) > bounds)
            if bad.any():
                return i, ("state", int(np.flatnonzero(bad)[0]))
    return None


def describe_bad(lay: RunLayout, what: tuple[str, int], t: float) -> str:
    kind, idx = what
    if kind == "signal":
        name = lay.signal_name(idx)
        return f"diverged at t = {t:.9g} s: signal {name} is not finite"
    return f"diverged at t = {t:.9g} s: {lay.state_name(int(lay.recorded[idx]))} is not finite or beyond its bound"


class Progress:
    """A minimal progress bar on stderr for long runs."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.t0, self.last = total, enabled, _time.perf_counter(), -1

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * done / max(self.total, 1))
        if pct != self.last:
            self.last = pct
            el = _time.perf_counter() - self.t0
            eta = el / max(done, 1) * (self.total - done)
            bar = "#" * (pct // 4)
            sys.stderr.write(f"\r[{bar:<25}] {pct:3d}%  {el:6.1f}s elapsed, {eta:6.1f}s left")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")

