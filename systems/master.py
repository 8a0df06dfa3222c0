"""The master algorithm: one schedule, two engines.

Semantics of one base step h, at t_k = k h (both engines execute exactly this):
1. Output phase, in schedule order: continuous blocks' outputs from their state (and inputs where
   they feed through); discrete blocks with a sample hit compute outputs from state and inputs,
   others hold (zero-order hold); FMUs with a hit get their inputs set and outputs read.
2. Discrete blocks with a hit update their state (from the inputs of the output phase).
3. All symbolic continuous blocks are integrated together over [t_k, t_k + h] (RK4 default, each
   stage re-evaluating their outputs; switching conditions declared as modes (Block.mode) are
   decided at t_k and kept through the stages) with discrete and FMU outputs held; FMUs do their step,
   Jacobi (all from t_k inputs) or Gauss-Seidel (in schedule order, each FMU seeing the new
   outputs of FMUs stepped before it).

The compiled engine fuses a hyperperiod (the common multiple of all sample periods) into one
CasADi function and runs many of them natively; the stepwise engine loops over base steps in
Python and calls each block (the only way to run black-box FMUs).
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from pathlib import Path
from typing import Any

import casadi as ca
import jointsim.systems.codegen as codegen
import numpy as np

from .buffered import BufferedCall
from .layout import Entry, Params, RunLayout, assemble
from .progress import Progress, describe_bad, first_bad
from .recording import Histories, StreamedHistories
from .schedule import Plan
from .stepper import Stepper, maybe_expand, rows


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
        self.lay, self.plan, self.st = lay, lay.plan, Stepper(lay, method, opened, selectable)
        self.st.small_signal = small_signal
        self.W, self.S = self.st.W, self.st.S
        self.Z = ca.MX.sym("Z", 1 if small_signal else 0)  # 1: modes as linearised (friction sliding)
        if small_signal:
            self.st.sliding = self.Z[0]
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
        carried = None  # what multirate groups carry between the base steps of their period
        for j in range(plan.hyperperiod):
            t = (k0 + j) * h
            Xj = ca.vertcat(k0 + j, rows(X, 1))
            sig, outs, hit_inputs = self.output_phase(j, X, P)
            if j in self.sub:
                sigs.append(sig)
                xs.append(Xj[list(lay.recorded)])
            pieces = {name: X[sl] for name, sl in lay.X.slices.items()}
            for p, u in hit_inputs.items():
                blk = plan.blocks[p]
                pieces[Entry("discrete", p)] = blk.model.dyn(t, X[lay.xd[p]], u, P[lay.p[p]])
                pieces[Entry("held", p)] = outs[p]
            held = {p: outs[p] for p in plan.order if p not in lay.cont}
            xc1, carried = self.st.integrate(t, X, P, held, j, carried)
            off = 0
            for p in lay.cont:
                n = lay.xc[p].stop - lay.xc[p].start
                pieces[Entry("continuous", p)] = xc1[off: off + n]
                off += n
            X = assemble(lay, pieces)
        return ca.vertcat(k0 + plan.hyperperiod, rows(X, 1)), sigs, xs


def hyperperiod_map(lay: RunLayout, opened: dict[tuple[str, str], int] | None = None, small_signal: bool = False,
                    selectable: bool = False, method: str = "rk4") -> tuple[ca.Function, HyperperiodModel]:
    """(X, P, W[, S][, Z]) -> (X after one hyperperiod, the signals at its start), with the connections
    ``opened`` driven by W (see HyperperiodModel), and the model behind it (its W, S and Z symbols;
    Z, with ``small_signal``: 1 takes the modes blocks fix for linearisation, 0 those found)."""
    model = HyperperiodModel(lay, method, None, opened, small_signal, selectable)
    X, P = ca.MX.sym("X", lay.X.size), ca.MX.sym("P", lay.P.size)
    Xn, sigs, _ = model.step(X, P)
    args = [X, P, model.W] + ([model.S] if selectable else []) + ([model.Z] if small_signal else [])
    return maybe_expand(ca.Function("hyper_w", args, [Xn, sigs[0]]), method), model


class CompiledEngine:
    """Fuses one hyperperiod of the diagram into a CasADi function; runs many natively.

    ``rec`` is the recording interval in base steps: a multiple of the hyperperiod, or a divisor
    of it (then one hyperperiod yields several records)."""

    def __init__(self, lay: RunLayout, method: str, rec: int, native: bool = False,
                 inline_parameters: bool = False, params: Params | None = None) -> None:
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
        values = ca.MX(ca.DM(lay.p0(params))) if inline_parameters else P
        Xn, sigs, xs = self.model.step(X, values)
        self.hyper = maybe_expand(ca.Function("hyper", [X, P], [Xn]), method)
        self.hyper_rec = maybe_expand(ca.Function(
            "hyper_rec", [X, P], [Xn, ca.horzcat(*sigs), ca.horzcat(*xs)]), method)
        self.record = maybe_expand(ca.Function("record", [X, P], [self.model.output_phase(0, X, values)[0]]),
                                    method)
        self._chunks: dict[int, ca.Function] = {}
        self._callers: dict[int, BufferedCall] = {}

    def bound_to(self, lay: RunLayout) -> CompiledEngine:
        """This engine for another plan with the same equations: the compiled functions (and their
        generated C) are shared, the layout with its start values, parameters and bounds is ``lay``'s."""
        twin = copy.copy(self)
        twin.lay, twin.plan = lay, lay.plan
        return twin

    @property
    def records_per_unit(self) -> int:
        return len(self.sub)

    @property
    def units_per_chunk(self) -> int:
        """Units per native call: about 20 000 base steps, at most 1 000 units."""
        return max(1, min(20_000 // (self.rec * self.records_per_unit), 1000))

    def close_record(self, X: np.ndarray, P: np.ndarray, x_row: np.ndarray, s_row: np.ndarray) -> None:
        """The run's last record, at its final state ``X``: the signals into ``s_row``, the recorded
        states into ``x_row``."""
        s_row[:] = np.asarray(self.record(X, P)).ravel()
        x_row[:] = X[self.lay.recorded]

    def final_state(self, X: np.ndarray, P: np.ndarray) -> np.ndarray:
        """A copy of ``X``, the complete state a run ending there reports."""
        return X.copy()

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
                fn, self.codegen = codegen.native(fn)  # looked up at the call: tests count the builds
            self._chunks[units] = fn
        return self._chunks[units]


MAX_CACHED_ENGINES = 8
_ENGINES: OrderedDict[tuple[Any, ...], CompiledEngine] = OrderedDict()  # content key -> engine, least recent first


def engine_key(plan: Plan, method: str, rec: int, native: bool, values: tuple[float, ...] | None) -> tuple[Any, ...]:
    """What a compiled engine depends on, by content: each block's equations (SymbolicModel.fingerprint)
    and rate, the schedule, the wiring, the step, method and recording, and inlined parameter values."""
    blocks = tuple((p, b.model.fingerprint, plan.rates[p]) for p, b in plan.blocks.items())
    return (blocks, tuple(plan.order), tuple(sorted(plan.source.items())), plan.step, method, rec, native, values)


def cached_engine(lay: RunLayout, method: str, rec: int, native: bool, inline_parameters: bool = False,
                  params: Params | None = None) -> CompiledEngine:
    """The compiled engine of this diagram's equations, built once per content: parameter values
    and start states are inputs, so a new run with other values, or another diagram built with the
    same equations (a sweep's, a rebuilt experiment's), reuses it; with inlined parameters the values
    are part of the engine, so new values build a new one. The engine runs ``lay`` (this run's plan)."""
    plan = lay.plan
    values = tuple(lay.p0(params)) if inline_parameters else None
    key = engine_key(plan, method, rec, native, values)
    eng = _ENGINES.get(key)
    if eng is None:
        if len(_ENGINES) >= MAX_CACHED_ENGINES:
            _ENGINES.popitem(last=False)
        eng = _ENGINES[key] = CompiledEngine(lay, method, rec, native, inline_parameters, params)
    _ENGINES.move_to_end(key)
    return eng if eng.lay is lay else eng.bound_to(lay)


def run_compiled(eng: CompiledEngine, n_rec: int, progress: bool, info: dict | None = None,
                 params: Params | None = None, stream_to: str | Path | None = None,
                 snapshots: dict[int, np.ndarray] | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None]:
    """(history of the recorded entries of X, signal history, complete X at the last record,
    why the run stopped early or None). A run that stops keeps its records up to the start of
    the last good unit (the chunks know the complete state only there; one hyperperiod at most
    is dropped when a unit holds several records). With ``stream_to`` (a folder) the histories
    are written there chunk by chunk and returned as memory maps (systems.recording).
    ``snapshots``: units completed -> filled with a copy of the complete X there (the chunks
    return it after every unit)."""
    lay, rec = eng.lay, eng.rec
    eng.codegen = {"cached": True, "compile_s": 0.0} if eng.native else {}  # until chunk() builds C
    X, P, bounds = lay.x0(params), lay.p0(params), lay.bounds()[lay.recorded]
    rpu = eng.records_per_unit
    n_units = n_rec // rpu
    batch = eng.units_per_chunk
    hist = Histories(n_rec + 1, lay.recorded.size, lay.sig.size) if stream_to is None else \
        StreamedHistories(stream_to, n_rec + 1, lay.recorded.size, lay.sig.size, max(batch * rpu, 1))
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
        hist.commit(r0, max(row + 1, r0))  # the good records of this block
        X_kept, S_kept = hist.head(row + 1)
        return X_kept, S_kept, None if state is None else state.copy(), why

    while done < n_units:
        # two chunk sizes per engine whatever the run length (each size is a mapaccum and, native,
        # a C build): full batches, then single units for the rest
        units = batch if n_units - done >= batch else 1
        r0, r1 = done * rpu, (done + units) * rpu
        # the chunk writes its records straight into the histories (one record is one column of
        # its outputs, one row here): no copy of ~40 000 x 300 values on the flagship
        x_rows, s_rows = hist.block(r0, r1)
        Xs, _, _ = eng.call_chunk(units, X, P, into={1: s_rows, 2: x_rows})
        bad = first_bad(x_rows, s_rows, bounds)
        if bad is not None:
            row = r0 + bad[0]
            return stop(row, X, Xs, r0, describe_bad(lay, bad[1], row * rec * lay.plan.step))
        hist.commit(r0, r1)
        for completed in [u for u in snapshots or () if done < u <= done + units]:
            snapshots[completed] = eng.final_state(Xs[:, completed - done - 1], P)  # type: ignore[index]
        last_start = (r0 + (units - 1) * rpu, (X if units == 1 else Xs[:, -2]).copy())  # the last unit's start
        X = Xs[:, -1].copy()
        done += units
        bar.update(done)
    bar.close()
    if info is not None:
        info.update(eng.codegen)
    x_last, s_last = hist.block(n_rec, n_rec + 1)
    eng.close_record(X, P, x_last[0], s_last[0])
    bad = first_bad(x_last, s_last, bounds)
    if bad is not None:
        return stop(n_rec, X, None, n_rec, describe_bad(lay, bad[1], n_rec * rec * lay.plan.step))
    hist.commit(n_rec, n_rec + 1)
    X_hist, sig_hist = hist.head(n_rec + 1)
    return X_hist, sig_hist, X, None
