"""The stepwise engine: a Python loop over base steps that calls every block, black boxes
(FMUs) included. It executes the same base-step semantics as the compiled engine (see
``systems.master``), so on a symbolic diagram both agree to round-off.

Black boxes are coupled as co-simulation masters are (Gomes et al. 2018, "Co-simulation: a
survey"): each communication step sets every input once, takes the step, then reads the outputs,
which hold from the step's end (never set -> get before doStep, which an FMU whose relations change
at events only answers with stale relations). Jacobi sets every box from the outputs at t_k;
Gauss-Seidel steps the boxes in the schedule's order (from their declared feedthrough), each seeing
the outputs at t_k+1 of the boxes stepped before it; a box slower than the base step takes its step
once the faster parts have reached the step's end. A box that ends the simulation itself
(``SimulationEnded``) ends the run cleanly at t_k with its records kept."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import ModelError

from .buffered import FastCall
from .errors import SimulationEnded, SimulationError
from .exact_integers import ExactIntegers
from .layout import Params, RunLayout
from .progress import Guard, Progress, all_finite, describe_bad, first_bad
from .stepper import Stepper

Inject = dict[tuple[str, str], Any]  # (block, input) -> f(step index) -> value (analysis)


def _gather(lay: RunLayout, path: str, sig: np.ndarray, inject: Inject | None = None, k: int = 0) -> np.ndarray:
    """A block's inputs at step ``k`` from the signal vector (one fancy indexing; defaults in place)."""
    if not inject:
        idx, template, pos = lay.gather_plan(path)
        if len(pos) == len(template):
            return sig[idx]
        out = template.copy()
        out[pos] = sig[idx]
        return out
    parts = [ref if kind == "const" else sig[lay.global_slice(ref, sl)]
             for kind, ref, sl in lay.inputs[path]]
    for i, port in enumerate(lay.plan.blocks[path].inputs):  # analysis: inputs replaced by functions of the step
        if (path, port) in inject:
            parts[i] = np.atleast_1d(np.asarray(inject[(path, port)](k), float))
    return np.concatenate(parts) if parts else np.zeros(0)


def _stop_message(lay: RunLayout, bad: Any, t: float, h: float) -> str:
    return describe_bad(lay, bad[1], t) + f" (last good step ended at t = {max(t - h, 0):.9g} s)"


def run_stepwise(lay: RunLayout, method: str, coupling: str, rec: int, n_rec: int,
                 progress: bool, inject: Inject | None = None, params: Params | None = None,
                 info: dict[str, Any] | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None]:
    """Run and return (history of the recorded state entries, signal history, the complete state
    at the last record, stop message or None). ``inject`` replaces inputs of FMU or sampled blocks
    by functions of the step index (finite-difference analysis). When a black box ends the run
    itself, the histories end at that time and ``info["ended_early"]`` says who and when; when one
    fails (an error, a crash or a hang of an isolated FMU), they end before it and ``info["fault"]``
    holds the message (without ``info`` the SimulationError is raised)."""
    plan = lay.plan
    for (path, port) in inject or {}:
        if path in lay.cont:
            raise ModelError(f"injecting into {path}.{port}: only inputs of FMU or sampled blocks can be driven")
    h = plan.step
    steps_per_rec = rec
    n_steps = n_rec * rec
    X, P, bounds = lay.x0(params), lay.p0(params), lay.bounds()[lay.recorded]
    xc_sl = (slice(lay.xc[lay.cont[0]].start, lay.xc[lay.cont[-1]].stop) if lay.cont else slice(0, 0))
    # the continuous group's step (none when it has no states, e.g. only sources)
    # (multirate: one per base step of the groups' period, carrying C between them)
    stepper = Stepper(lay, method)
    cont_steps = [FastCall(f) for f in stepper.continuous_step_functions()] if xc_sl.stop > xc_sl.start else []
    n_xc, carried = xc_sl.stop - xc_sl.start, np.zeros(stepper.carried_size)
    sig = np.zeros(lay.sig.size)
    X_hist = np.empty((n_rec + 1, lay.recorded.size))
    sig_hist = np.empty((n_rec + 1, lay.sig.size))
    fns = {p: (FastCall(plan.blocks[p].model.out), FastCall(plan.blocks[p].model.dyn)) for p in lay.cont + lay.disc}
    timed = _time_tables(lay, P, n_steps, h)
    runtimes: dict[str, Any] = {}
    fresh: dict[str, np.ndarray] = {}  # each black box's outputs after its last step
    feeding = set(_feeding_black_boxes(lay)) if coupling == "gauss-seidel" else set()
    gs_phase = [(p, lay.block_sig[p], timed[p][1] if p in timed else None, p in lay.black, plan.rates[p])
                for p in plan.order if p in feeding or p in lay.black]  # what _step_gauss_seidel visits
    bar = Progress(n_rec, progress)
    guard = Guard(bounds)
    rec = 0
    last_full: np.ndarray | None = None
    run_values = lay.values(params)  # an FMU's run parameters are set at its initialisation
    # the output phase, decided once per block: (path, its signals, its time table, symbolic, sampled, rate)
    phase = [(path, lay.block_sig[path], timed[path][0] if path in timed else None, path in lay.xc or path in lay.xd,
              path in lay.xd, plan.rates[path]) for path in plan.order]
    ending: SimulationEnded | None = None  # a box ended the run after completing a step: record its end
    end_step = n_steps
    exact = ExactIntegers(lay, n_rec)  # 64-bit integers of FMUs, exactly (systems.exact_integers)
    try:
        for k in range(n_steps + 1):
            t = k * h
            X[0] = k
            X_start = X.copy()
            hits: list[str] = []
            for path, bs, table, symbolic, sampled, rate in phase:  # 1. output phase
                if table is not None:
                    sig[bs] = table[k]
                elif symbolic:
                    sig[bs] = _symbolic_output(lay, fns, path, X, P, sig, k, t, inject)
                    if sampled and rate.hit(k):
                        hits.append(path)
                elif k == 0:  # started with its inputs at t = 0 set in initialisation mode
                    runtimes[path] = _start(plan.blocks[path], rate.period * h, n_steps * h,
                                            run_values.get(path), _gather(lay, path, sig, inject, k),
                                            exact.inputs_of(path))
                    fresh[path] = runtimes[path].get_outputs()
                    exact.took(path, runtimes[path])
                    sig[bs] = fresh[path]
                elif rate.hit(k):
                    sig[bs] = fresh[path]
            finishing = ending is not None and k >= end_step  # a box ended the run at this step's start
            if k % steps_per_rec == 0 or finishing:
                X_hist[rec], sig_hist[rec] = X_start[lay.recorded], sig
                exact.record(rec, sig)
                if not guard.ok(X_hist[rec], sig):
                    bad = first_bad(X_hist[rec:rec + 1], sig[None, :], bounds)
                    return X_hist[:rec], sig_hist[:rec], last_full, _stop_message(lay, bad, t, h)
                last_full = X_start  # the complete state at the last good record
                rec += 1
                if not rec & 63:  # the bar moves by 1 % at most; its clock need not be read every step
                    bar.update(rec - 1)
            elif not all_finite(sig):
                bad = first_bad(X[None, lay.recorded], sig[None, :], bounds)
                return X_hist[:rec], sig_hist[:rec], last_full, _stop_message(lay, bad, t, h)
            if finishing:  # the completed step's outputs are recorded: done
                if info is not None:
                    info["ended_early"] = str(ending)
                    if k % steps_per_rec or abs(ending.until - t) > 1e-9 * h:
                        info["final_time_s"] = ending.until  # the last record is off the recording grid
                bar.close()
                return X_hist[:rec], sig_hist[:rec], last_full, None
            if k == n_steps:
                break
            for path in hits:  # 2. discrete updates, from the complete inputs at t_k
                u = _gather(lay, path, sig, inject, k)
                X[lay.hold[path]] = sig[lay.block_sig[path]]
                X[lay.xd[path]] = np.asarray(fns[path][1](t, X[lay.xd[path]], u, P[lay.p[path]])).ravel()
            if cont_steps:  # 3. continuous group, then black boxes
                stepped = cont_steps[k % len(cont_steps)](t, X, P, sig, carried)
                X[xc_sl], carried = stepped[:n_xc], stepped[n_xc:].copy()
            if not lay.black:
                continue
            try:
                if coupling == "jacobi":
                    _step_jacobi(lay, runtimes, fresh, sig, k, t, inject, exact)
                else:
                    _step_gauss_seidel(lay, fns, gs_phase, runtimes, fresh, sig, X, P, k, t, inject, exact)
            except SimulationEnded as end:
                if end.outputs is not None:  # completed up to its end: the others complete the step, recorded there
                    ending, end_step = end, max(k + 1, math.ceil(end.until / h - 1e-9))
                    continue
                if info is not None:
                    info["ended_early"] = str(end)
                bar.close()
                return X_hist[:rec], sig_hist[:rec], last_full, None
        bar.close()
        return X_hist, sig_hist, X, None
    except SimulationError as fault:  # a black box failed (error, crash, hang): keep what was recorded
        bar.close()
        if info is None or rec == 0:  # nothing recorded (e.g. instantiation failed): no partial result
            raise
        info["fault"] = str(fault)
        return X_hist[:rec], sig_hist[:rec], last_full, str(fault)
    finally:
        if info is not None and exact.active:
            info["exact"] = exact.histories(rec)
        for rt in runtimes.values():
            rt.free()


def _symbolic_output(lay: RunLayout, fns: dict[str, Any], path: str, X: np.ndarray, P: np.ndarray,
                     sig: np.ndarray, k: int, t: float, inject: Inject | None) -> np.ndarray:
    """A symbolic block's outputs at step ``k`` from the signals ``sig`` (a sampled block between its
    samples: the output it holds)."""
    if path in lay.xc:
        return np.asarray(fns[path][0](t, X[lay.xc[path]], _gather(lay, path, sig), P[lay.p[path]])).ravel()
    if lay.plan.rates[path].hit(k):
        u = _gather(lay, path, sig, inject, k)
        return np.asarray(fns[path][0](t, X[lay.xd[path]], u, P[lay.p[path]])).ravel()
    return X[lay.hold[path]]


TABLE_VALUES = 4_000_000  # at most this many values of time-only outputs are tabulated ahead (32 MB)


def _time_tables(lay: RunLayout, P: np.ndarray, n_steps: int, h: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The outputs of the continuous blocks that depend on time alone (sources: no state, no input)
    at every t_k = k h and at t_k + h, as the loop computes those times, each in one mapped call
    instead of one call per step (~10 us each); the same operations, so the same bits."""
    tables: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if n_steps + 1 > TABLE_VALUES:  # a long run: the per-step calls (the tables would not fit)
        return tables
    t_now = np.arange(n_steps + 1, dtype=float) * h
    for path in lay.cont:
        out = lay.plan.blocks[path].model.out
        sl = lay.xc[path]
        if sl.stop > sl.start or lay.inputs[path] or out.nnz_out(0) * len(t_now) > TABLE_VALUES:
            continue
        mapped = out.map(len(t_now))
        p = P[lay.p[path]]
        now, ahead = (np.asarray(mapped(ca.DM(times).T, ca.DM.zeros(0, 1), ca.DM.zeros(0, 1), p), float).T
                      for times in (t_now, t_now + h))
        tables[path] = (np.ascontiguousarray(now), np.ascontiguousarray(ahead))
    return tables


def _feeding_black_boxes(lay: RunLayout) -> list[str]:
    """The symbolic blocks whose outputs reach a black box's inputs (through other symbolic blocks)."""
    plan = lay.plan
    found: set[str] = set()
    stack = list(lay.black)
    while stack:
        dst = stack.pop()
        for (d, _), (src, _) in plan.source.items():
            if d == dst and src in plan.blocks and src not in lay.black and src not in found:
                found.add(src)
                stack.append(src)
    return [p for p in plan.order if p in found]


def _start(block: Any, step: float, t_end: float, values: dict[str, Any] | None, inputs: np.ndarray,
           exact_inputs: dict[int, int]) -> Any:
    try:
        return block.instantiate(step, t_end, values, inputs, exact_inputs=exact_inputs)
    except SimulationError as exc:
        raise SimulationError(f"{exc} at t = 0 s") from exc


def _step_box(rt: Any, u: np.ndarray, t: float, h: float) -> tuple[np.ndarray, SimulationEnded | None]:
    """One communication step of a black box: set its inputs once, doStep, read its outputs. Returns
    (outputs, None), or (outputs, the end) when the box completed the step and then asked to end the
    run (the others complete the step too); a box that ended without taking the step raises."""
    try:
        return rt.cycle(u, t, h), None
    except SimulationEnded as end:
        at = t if end.outputs is None else end.until
        ended = SimulationEnded(f"{end} (run ended at t = {at:.9g} s)", end.outputs, end.until)
        if end.outputs is None:
            raise ended from None
        return end.outputs, ended
    except SimulationError as exc:
        raise SimulationError(f"{exc} (step from t = {t:.9g} s; last good step ended there)") from exc


def _step_jacobi(lay: RunLayout, runtimes: dict[str, Any], fresh: dict[str, np.ndarray], sig: np.ndarray,
                 k: int, t: float, inject: Inject | None, exact: ExactIntegers) -> None:
    """Every box due at step ``k`` steps from the signals at t_k (outputs of t_k for all)."""
    plan = lay.plan
    due = [p for p in lay.black if plan.rates[p].hit(k)]
    inputs = {p: _gather(lay, p, sig, inject, k) for p in due}
    exact_in = {p: exact.inputs_of(p) for p in due}
    ended: SimulationEnded | None = None
    for path in due:
        runtimes[path].exact_in = exact_in[path]
        fresh[path], end = _step_box(runtimes[path], inputs[path], t, plan.rates[path].period * plan.step)
        exact.took(path, runtimes[path])
        ended = end or ended
    if ended is not None:
        raise ended


def _step_gauss_seidel(lay: RunLayout, fns: dict[str, Any], phase: list[tuple[Any, ...]], runtimes: dict[str, Any],
                       fresh: dict[str, np.ndarray], sig: np.ndarray, X: np.ndarray, P: np.ndarray, k: int,
                       t: float, inject: Inject | None, exact: ExactIntegers) -> None:
    """The boxes whose communication step ends at t_k+1 step now, in schedule order; each sees the
    values at t_k+1 of what ran before it: the symbolic blocks (already advanced) and the boxes already
    stepped. A box slower than the base step is stepped last, when the faster parts have reached its
    step's end (so a sampled box sees at its sample instant what a sampled block would). ``phase``:
    (path, its signals, its table at t_k + h or None, black box, rate) of the blocks that take part."""
    h = lay.plan.step
    seen = sig.copy()
    ended: SimulationEnded | None = None
    for path, bs, table, black, rate in phase:
        if table is not None:
            seen[bs] = table[k]
            continue
        if not black:
            seen[bs] = _symbolic_output(lay, fns, path, X, P, seen, k + 1, t + h, inject)
            continue
        start = k + 1 - rate.period
        if start >= 0 and rate.hit(k + 1):
            runtimes[path].exact_in = exact.inputs_of(path)
            fresh[path], end = _step_box(runtimes[path], _gather(lay, path, seen, inject, k), start * h,
                                         rate.period * h)
            exact.took(path, runtimes[path])
            ended = end or ended
            seen[bs] = fresh[path]
    if ended is not None:
        raise ended
