"""``simulate``: the public entry point of a run. It validates the arguments, plans the diagram,
runs the compiled engine (systems.master) or the stepwise one (systems.stepwise) and assembles the
Result with units and subsystem aliases."""

from __future__ import annotations

import shutil
import sys
import time as _time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components.block import ModelError

from .batch import LANES, run_batched
from .errors import DivergenceError, EndedEarlyWarning, SimulationError
from .layout import Params, RunLayout, record_interval
from .master import cached_engine, run_compiled
from .results import Result
from .run_config import RunConfig
from .stepwise import run_stepwise
from .structure import DiagramLike, is_multiple


def simulate(diagram: DiagramLike, t_end: float | None = None, step: float | None = None,
             output_step: float | None = None, engine: str | None = None, method: str | None = None,
             coupling: str | None = None, progress: bool | None = None,
             native: bool | None = None, inline_parameters: bool | None = None, params: Params | None = None,
             stream_to: str | Path | None = None, snapshot_times: Sequence[float] = (),
             config: RunConfig | None = None) -> Result:
    """Run ``diagram`` as ``config`` describes (systems.run_config.RunConfig; default: a plain one),
    each argument given here over it. From t = 0 to ``t_end`` [s] with base step ``step`` [s] (default: the
    fastest sample period), recording every ``output_step`` [s] (default: every hyperperiod,
    at most 200 000 records). ``engine``: auto | compiled | stepwise; ``native``: the compiled
    engine runs generated C (built by gcc once, cached by content hash); ``inline_parameters``:
    the compiled engine bakes the parameter values into its equations (like Simulink Coder's
    inlined parameters: ~14 % faster on the collision flagship, but every new set of values is a
    new build; by default the values are inputs and one build serves them all). ``params``: this run's
    parameter values ("block.param" -> value in the parameter's SI unit), validated like
    ``Diagram.set`` but leaving the diagram unchanged, so one built diagram serves many runs.
    ``stream_to``: a folder the compiled engine writes the records to chunk by chunk (states.npy,
    signals.npy), so memory stays flat however long the run; the result's signals map those files.
    ``snapshot_times``: times [s] at which the compiled engine keeps its complete state, in
    ``result.snapshots`` (operating points for linearisation from one run instead of one run each)."""
    inline_parameters_given = bool(inline_parameters)
    run = (config or RunConfig()).updated(t_end=t_end, step=step, output_step=output_step, engine=engine,
                                          method=method, coupling=coupling, native=native,
                                          inline_parameters=inline_parameters, params=params)
    opts = run.simulate_options()
    t_end, step, output_step, engine, method = (opts[k] for k in ("t_end", "step", "output_step", "engine", "method"))
    coupling, native, inline_parameters, params = (opts[k] for k in ("coupling", "native", "inline_parameters",
                                                                    "params"))
    _check_t_end(t_end)
    plan = diagram.plan(step)
    engine = chosen_engine(engine, plan.symbolic)
    if inline_parameters and engine != "compiled":
        if inline_parameters_given:  # asked for here; a run's default (an experiment's) applies where it can
            raise ModelError("inline_parameters needs the compiled engine (it bakes the values into generated "
                             "equations)")
        inline_parameters = False
    if stream_to is not None and engine != "compiled":
        raise ModelError("stream_to needs the compiled engine (the stepwise engine keeps its records in memory)")
    if snapshot_times and engine != "compiled":
        raise ModelError("snapshot_times needs the compiled engine (the stepwise engine keeps no complete states)")
    if engine == "compiled" and not plan.symbolic:
        black = [p for p, b in plan.blocks.items() if not b.is_symbolic]
        raise ModelError(f"engine 'compiled' needs symbolic blocks only; black boxes: {', '.join(black)}")
    h = plan.step
    n_steps, rec = _step_counts(plan, t_end, output_step)
    n_rec = n_steps // rec
    lay = RunLayout(plan)
    if stream_to is None:
        preflight_memory(lay, n_rec, rec * h)
    else:
        preflight_disk(lay, n_rec, rec * h, Path(stream_to))
    if progress is None:
        progress = sys.stderr.isatty() and n_steps > 200_000
    started = _time.perf_counter()
    codegen: dict[str, Any] = {}
    ended: dict[str, str] = {}  # a black box that ended the run itself (ended_early) or failed (fault)
    snapshots: dict[float, int] = {}  # time -> units completed there
    kept: dict[int, Any] = {}  # units completed -> the complete state, filled by the run
    if engine == "compiled":
        eng = cached_engine(lay, method, rec, native, inline_parameters, params)
        snapshots = _snapshot_units(snapshot_times, t_end, rec * eng.records_per_unit * h)
        kept = dict.fromkeys(snapshots.values())
        X_hist, sig_hist, X_final, stopped = run_compiled(eng, n_rec, progress, codegen, params, stream_to, kept)
    else:
        X_hist, sig_hist, X_final, stopped = run_stepwise(lay, method, coupling, rec, n_rec, progress, params=params,
                                                          info=ended)
    result = _make_result(diagram, lay, X_hist, sig_hist, rec * h, X_final)
    result.signals.update(ended.pop("exact", {}))  # 64-bit integers of FMUs, exactly (systems.exact_integers)
    if "final_time_s" in ended and len(result.time):  # a block ended the run between two records
        result.time[-1] = ended.pop("final_time_s")
    result.snapshots = {t: kept[u] for t, u in snapshots.items() if kept[u] is not None}  # a stopped run: up to it
    result.info.update(params=dict(params or {}), engine=engine, method=method, step=h, coupling=coupling,
                       inline_parameters=inline_parameters,
                       wall_time_s=_time.perf_counter() - started, native=bool(codegen), **codegen, **ended)
    if "ended_early" in ended:
        warnings.warn(f"{diagram.name}: {ended['ended_early']}; the result ends there", EndedEarlyWarning,
                      stacklevel=2)
    if stopped is not None:
        result.partial = True
        result.info["stopped"] = stopped
        if "fault" in ended:  # a black box failed: not a divergence of the model
            raise SimulationError(stopped, result)
        raise DivergenceError(stopped, result)
    return result


def _snapshot_units(times: Sequence[float], t_end: float, unit: float) -> dict[float, int]:
    """time -> engine units completed there, for times inside the run on the engine's unit grid."""
    out = {}
    for t in times:
        units = is_multiple(t, unit, rel=1e-9) if 0 < t <= t_end * (1 + 1e-12) else None
        if units is None:
            raise ModelError(f"snapshot time {t:g} s must lie in (0, {t_end:g}] s on the engine's grid of "
                             f"{unit:g} s (one record interval or hyperperiod)")
        out[float(t)] = units
    return out


def _check_t_end(t_end: Any) -> None:
    if not (isinstance(t_end, (int, float)) and np.isfinite(t_end) and t_end > 0):
        raise ModelError(f"t_end must be a positive number of seconds, got {t_end!r}")


def _step_counts(plan: Any, t_end: float, output_step: float | None) -> tuple[int, int]:
    """(base steps to t_end, base steps per record), refused where t_end is no whole number of
    hyperperiods or beyond what a run can count."""
    h, m = plan.step, plan.hyperperiod
    n_steps = is_multiple(t_end, h * m, rel=1e-9)
    if n_steps is None:
        raise ModelError(f"t_end {t_end:g} s must be a whole number of base periods "
                         f"({m} x {h:g} s = {h * m:g} s)")
    n_steps *= m
    if n_steps > MAX_STEPS:
        raise ModelError(f"t_end {t_end:g} s at a step of {h:g} s is {n_steps:.3g} base steps, more than the "
                         f"{MAX_STEPS:.3g} a run can count; shorten t_end or lengthen the step")
    return n_steps, record_interval(output_step, h, m, n_steps)


def simulate_many(diagram: DiagramLike, params: Sequence[Params | None], t_end: float | None = None,
                  step: float | None = None, output_step: float | None = None, method: str | None = None,
                  config: RunConfig | None = None) -> list[Result]:
    """One run per parameter set in generated C, four at a time in one native loop (systems.batch:
    the instances side by side in each vector register): each Result is bit for bit what
    ``simulate(params=p, native=True)`` gives, a diverged run partial with its reason in
    ``info["stopped"]`` (not raised: the other runs are results too). ~1.9x the throughput per core
    of single runs on the collision flagship (benchmarks/batched_kernel.py). The run's other settings
    come from ``config`` (its params are the base each set adds to)."""
    run = (config or RunConfig()).updated(t_end=t_end, step=step, output_step=output_step, method=method)
    t_end, step, output_step, method = run.t_end, run.step, run.output_step, run.method
    params = [{**run.params, **(p or {})} or None for p in params]
    _check_t_end(t_end)
    if method == "implicit":
        raise ModelError("simulate_many: the implicit method runs in CasADi's VM; batched runs need another")
    plan = diagram.plan(step)
    if not plan.symbolic:
        raise ModelError("simulate_many needs symbolic blocks only (the compiled engine)")
    n_steps, rec = _step_counts(plan, t_end, output_step)
    n_rec = n_steps // rec
    lay = RunLayout(plan)
    for p in params:
        lay.values(p)  # every set validated before anything runs
    preflight_memory(lay, n_rec * len(params), rec * plan.step)
    started = _time.perf_counter()
    runs = run_batched(cached_engine(lay, method, rec, True), n_rec, list(params))
    wall = (_time.perf_counter() - started) / max(len(params), 1)
    results = []
    for p, (X_hist, sig_hist, X_final, stopped) in zip(params, runs):
        r = _make_result(diagram, lay, X_hist, sig_hist, rec * plan.step, X_final)
        r.info.update(params=dict(p or {}), engine="compiled", method=method, step=plan.step,
                      coupling="gauss-seidel", inline_parameters=False, wall_time_s=wall, native=True,
                      batched=LANES)
        if stopped is not None:
            r.partial = True
            r.info["stopped"] = stopped
        results.append(r)
    return results


MAX_STEPS = 2**40  # base steps a run may take: the step counter is exact far beyond, a year of wall time is not
MEMORY_SHARE = 0.5  # of the machine's available memory that a run's records may take


def available_memory() -> int | None:
    """Bytes of memory available now (Linux /proc/meminfo MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _refuse_records(lay: RunLayout, n_rec: int, dt_rec: float, limit: float, room: str) -> None:
    """Refuse a run whose records need more than ``limit`` bytes, naming ``room`` and an output step that fits."""
    per_record = 8 * (lay.recorded.size + lay.sig.size)
    need = (n_rec + 1) * per_record
    if need <= limit:
        return
    suggest = dt_rec * n_rec / max(int(limit // per_record) - 1, 1)
    raise ModelError(f"the run's {n_rec + 1:.3g} records need {need / 1024**3:.3g} GiB, more than {room}; record "
                     f"less often, e.g. --output-step {suggest:.3g}")


def preflight_disk(lay: RunLayout, n_rec: int, dt_rec: float, folder: Path) -> None:
    """Refuse a streamed run whose records would not fit on the disk of ``folder``."""
    probe = folder if folder.exists() else next((p for p in folder.parents if p.exists()), Path("."))
    free = shutil.disk_usage(probe).free
    _refuse_records(lay, n_rec, dt_rec, free, f"the {free / 1024**3:.3g} GiB free on the disk of {probe}")


def preflight_memory(lay: RunLayout, n_rec: int, dt_rec: float) -> None:
    """Refuse a run whose records would not fit in memory, with the figure and an output step that fits."""
    have = available_memory()
    if have is not None:
        _refuse_records(lay, n_rec, dt_rec, MEMORY_SHARE * have, f"half of the {have / 1024**3:.3g} GiB available")


def _make_result(diagram: DiagramLike, lay: RunLayout, X_hist: np.ndarray, sig_hist: np.ndarray,
                 dt_rec: float, X_final: np.ndarray | None) -> Result:
    """A Result from the histories (``X_hist``: the recorded entries of X); ``X_final`` is the
    complete state at the last record."""
    n = len(sig_hist)
    time = np.arange(n) * dt_rec
    signals, units = {}, {}
    # signals are views into the two histories (no copy per signal: a tenth of a long flagship run)
    by_element = {leaf: own for own, leaf in lay.plan.networks.aliases.items()}  # a network's signals by element
    for leaf, sl in lay.sig.slices.items():
        path, port = leaf.split(".", 1)
        spec = lay.plan.blocks[path].port(port)
        if spec.internal:  # wiring inside a network, not a result
            continue
        name = by_element.get(leaf, leaf)
        signals[name] = sig_hist[:, sl]
        units[name] = spec.unit or ""
    for path in lay.cont + lay.disc:
        blk = lay.plan.blocks[path]
        base = (lay.xc.get(path) or lay.xd[path]).start
        for sname, ssl in blk.model.x_layout.slices.items():
            key = f"{path}.{sname}"
            if key not in signals and blk.states[sname].recorded and len(X_hist):
                col = lay.column[base + ssl.start]  # a state's entries are adjacent in the history too
                signals[key] = X_hist[:n, col: col + ssl.stop - ssl.start]
                q = blk.states[sname].quantity
                units[key] = q.unit if q else ""
    aliases = {**diagram.aliases(), **by_element}
    return Result(time, signals, units, aliases, final_state=X_final)


def chosen_engine(engine: str, symbolic: bool) -> str:
    """The engine a run uses: as asked, or (auto) compiled when every block is symbolic."""
    return ("compiled" if symbolic else "stepwise") if engine == "auto" else engine


def streams_records(diagram: Any, config: RunConfig) -> bool:
    """Whether a run of ``diagram`` by ``config`` goes through the compiled engine, which can write
    its records to disk as it runs (``simulate(stream_to=...)``; the stepwise engine keeps them in memory)."""
    symbolic = all(b.is_symbolic for b in diagram.flatten().blocks.values())
    return chosen_engine(config.simulate_options()["engine"], symbolic) == "compiled"
