"""The stepwise engine: a Python loop over base steps that calls every block, black boxes
(FMUs) included. It executes the same base-step semantics as the compiled engine (see
``systems.master``), so on a symbolic diagram both agree to round-off."""

from __future__ import annotations

from typing import Any

import numpy as np
from jointsim.components.block import ModelError

from .errors import SimulationError
from .layout import Params, RunLayout
from .ledger import ledger_update_numeric
from .progress import Progress, describe_bad, first_bad
from .stepper import Stepper

Inject = dict[tuple[str, str], Any]  # (block, input) -> f(step index) -> value (analysis)


def _gather(lay: RunLayout, path: str, sig: np.ndarray, inject: Inject | None = None, k: int = 0) -> np.ndarray:
    parts = [ref if kind == "const" else sig[lay.global_slice(ref, sl)]
             for kind, ref, sl in lay.inputs[path]]
    if inject:
        for i, port in enumerate(lay.plan.blocks[path].inputs):
            if (path, port) in inject:
                parts[i] = np.atleast_1d(np.asarray(inject[(path, port)](k), float))
    return np.concatenate(parts) if parts else np.zeros(0)


def _stop_message(lay: RunLayout, bad: Any, t: float, h: float) -> str:
    return describe_bad(lay, bad[1], t) + f" (last good step ended at t = {max(t - h, 0):.9g} s)"


def run_stepwise(lay: RunLayout, method: str, coupling: str, rec: int, n_rec: int,
                 progress: bool, inject: Inject | None = None, params: Params | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None]:
    """Run and return (history of the recorded state entries, signal history, the complete state
    at the last record, stop message or None). ``inject`` replaces
    inputs of FMU or sampled blocks by functions of the step index (finite-difference analysis)."""
    plan = lay.plan
    for (path, port) in inject or {}:
        if path in lay.cont:
            raise ModelError(f"injecting into {path}.{port}: only inputs of FMU or sampled blocks can be driven")
    h = plan.step
    steps_per_rec = rec
    n_steps = n_rec * rec
    cont_step = Stepper(lay, method).continuous_step_function() if lay.cont else None
    X, P, bounds = lay.x0(params), lay.p0(params), lay.bounds()[lay.recorded]
    xc_sl = (slice(lay.xc[lay.cont[0]].start, lay.xc[lay.cont[-1]].stop) if lay.cont else None)
    sig = np.zeros(lay.sig.size)
    X_hist = np.empty((n_rec + 1, lay.recorded.size))
    sig_hist = np.empty((n_rec + 1, lay.sig.size))
    fns = {p: (plan.blocks[p].model.out, plan.blocks[p].model.dyn) for p in lay.cont + lay.disc}
    runtimes: dict[str, Any] = {}
    bar = Progress(n_rec, progress)
    rec = 0
    last_full: np.ndarray | None = None
    try:
        run_values = lay.values(params)  # an FMU's run parameters are set at its initialisation
        for p in lay.black:
            runtimes[p] = plan.blocks[p].instantiate(plan.rates[p].period * h, n_steps * h, run_values.get(p))
        for k in range(n_steps + 1):
            t = k * h
            X[0] = k
            X_start = X.copy()
            hits: list[str] = []
            for path in plan.order:  # 1. output phase
                bs = lay.block_sig[path]
                if path in lay.xc:
                    y = fns[path][0](t, X[lay.xc[path]], _gather(lay, path, sig), P[lay.p[path]])
                    sig[bs] = np.asarray(y).ravel()
                elif path in lay.xd:
                    if plan.rates[path].hit(k):
                        u = _gather(lay, path, sig, inject, k)
                        y = np.asarray(fns[path][0](t, X[lay.xd[path]], u, P[lay.p[path]])).ravel()
                        hits.append(path)
                        sig[bs] = y
                    else:
                        sig[bs] = X[lay.hold[path]]
                elif plan.rates[path].hit(k):
                    rt = runtimes[path]
                    try:
                        rt.set_inputs(_gather(lay, path, sig, inject, k))
                        sig[bs] = rt.get_outputs()
                    except SimulationError as exc:
                        raise SimulationError(f"{exc} at t = {t:.9g} s") from exc
            if k % steps_per_rec == 0:
                X_hist[rec], sig_hist[rec] = X_start[lay.recorded], sig
                bad = first_bad(X_hist[rec:rec + 1], sig[None, :], bounds)
                if bad is not None:
                    return X_hist[:rec], sig_hist[:rec], last_full, _stop_message(lay, bad, t, h)
                last_full = X_start  # the complete state at the last good record
                rec += 1
                bar.update(rec - 1)
            elif not np.all(np.isfinite(sig)):
                bad = first_bad(X[None, lay.recorded], sig[None, :], bounds)
                return X_hist[:rec], sig_hist[:rec], last_full, _stop_message(lay, bad, t, h)
            ledger_update_numeric(lay, X, sig, k, h)  # 2.
            if k == n_steps:
                X_hist[rec - 1, 1:] = X[lay.recorded[1:]]  # the final record carries the complete ledger
                break
            for path in hits:  # 3. discrete updates, from the complete inputs at t_k
                u = _gather(lay, path, sig, inject, k)
                X[lay.hold[path]] = sig[lay.block_sig[path]]
                X[lay.xd[path]] = np.asarray(fns[path][1](t, X[lay.xd[path]], u, P[lay.p[path]])).ravel()
            if cont_step is not None:  # 4. continuous group, then black boxes
                X[xc_sl] = np.asarray(cont_step(t, X, P, sig)).ravel()
            _step_black_boxes(lay, runtimes, sig, k, t, coupling, inject)
        bar.close()
        return X_hist, sig_hist, X, None
    finally:
        for rt in runtimes.values():
            rt.free()


def _step_black_boxes(lay: RunLayout, runtimes: dict[str, Any], sig: np.ndarray, k: int,
                      t: float, coupling: str, inject: Inject | None = None) -> None:
    plan, h = lay.plan, lay.plan.step
    for path in lay.black:
        rate = plan.rates[path]
        if not rate.hit(k):
            continue
        rt = runtimes[path]
        try:
            if coupling == "gauss-seidel":
                rt.set_inputs(_gather(lay, path, sig, inject, k))  # sees outputs of FMUs already stepped
            rt.do_step(t, rate.period * h)
            if coupling == "gauss-seidel":
                sig[lay.block_sig[path]] = rt.get_outputs()
        except SimulationError as exc:
            raise SimulationError(f"{exc} (step from t = {t:.9g} s; last good step ended there)") from exc
