"""Parameter sweeps on dask.distributed (the field's standard for Python task farms): every
combination of ``--grid`` values, or N Monte-Carlo samples of ``--vary`` distributions, each run
on a worker. Embedded default: a local cluster with one single-threaded worker process per core;
``scheduler="tcp://HOST:PORT"`` uses an existing cluster. A failed run is a row with its error;
the same seed gives the same table; the table (sweep.csv, and sweep.parquet when pyarrow is
installed) is written atomically after the last run, so an interrupted sweep leaves none."""

from __future__ import annotations

import functools
import importlib
import itertools
import math
import os
import re
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components.block import ModelError
from jointsim.systems.batch import LANES
from jointsim.systems.errors import DivergenceError
from jointsim.systems.experiment import Experiment
from jointsim.systems.layout import RunLayout
from jointsim.systems.overrides import parse_params, parse_set
from jointsim.systems.results import atomic_write, save_png
from jointsim.systems.run_config import RunConfig

from .step_response import METRICS as STEP_METRICS
from .step_response import step_response

DISTRIBUTIONS = {"uniform": 2, "normal": 2, "loguniform": 2}


System = Callable[[], Experiment]  # what a sweep runs (see SweepSpec.system)


@dataclass
class SweepSpec:
    # what the sweep runs: a callable giving the Experiment, picklable for the workers (a module-level
    # function or a functools.partial of one, as the CLI passes partial(experiments.registry.load, NAME));
    # the sweep does not look systems up by name (the experiments sit above this floor)
    system: System
    grid: dict[str, list[Any]] = field(default_factory=dict)
    vary: dict[str, tuple[str, tuple[float, ...]]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    # every run's settings over the experiment's own run (systems.run_config): t_end, step, output_step
    # where given, the method, native (generated C, compiled once per worker, cached by content hash)
    run: RunConfig = field(default_factory=RunConfig)
    tracking: dict[str, str] = field(default_factory=dict)  # signal -> reference, besides the experiment's
    batched: bool | None = None  # four runs per native call (simulate_many); None: when it pays (see sweep)

    def simulate_options(self) -> dict[str, Any]:
        """The keyword arguments every run passes to ``Diagram.simulate``."""
        r = self.run
        given = {"t_end": r.t_end, "step": r.step, "output_step": r.output_step}
        return {"method": r.method, "native": bool(r.native), **{k: v for k, v in given.items() if v is not None}}


def parse_grid(text: str) -> tuple[str, list[Any]]:
    """'block.param=v1,v2,...' (optional [unit] after the last value applies to all)."""
    path, eq, rest = text.partition("=")
    unit = ""
    if rest.endswith("]") and "[" in rest:
        rest, unit = rest[: rest.rfind("[")], rest[rest.rfind("["):]
    values = [v.strip() for v in rest.split(",") if v.strip()]
    if not eq or not values:
        raise ModelError(f"--grid '{text}': expected block.param=v1,v2,...")
    return path, [parse_set(f"{path}={v}{unit}")[1:] for v in values]


def parse_vary(text: str) -> tuple[str, tuple[str, tuple[float, ...]]]:
    """'block.param=uniform(a,b)' | normal(mean,std) | loguniform(a,b)."""
    m = re.match(r"^([\w/]+\.\w+)=(\w+)\(([^)]*)\)$", text.strip())
    if not m or m.group(2) not in DISTRIBUTIONS:
        raise ModelError(f"--vary '{text}': expected block.param=uniform(a,b), normal(mean,std) or loguniform(a,b)")
    try:
        args = tuple(float(a) for a in m.group(3).split(","))
    except ValueError:
        raise ModelError(f"--vary '{text}': the distribution's arguments must be numbers") from None
    if len(args) != DISTRIBUTIONS[m.group(2)]:
        raise ModelError(f"--vary '{text}': {m.group(2)} takes {DISTRIBUTIONS[m.group(2)]} arguments")
    return m.group(1), (m.group(2), args)


def points(spec: SweepSpec) -> list[dict[str, Any]]:
    """The runs' parameter sets: the grid's product, or seeded Monte-Carlo samples (per-run
    streams from one SeedSequence, so a row does not depend on how many runs there are)."""
    if spec.samples:
        seqs = np.random.SeedSequence(spec.seed).spawn(spec.samples)
        out = []
        for s in seqs:
            rng = np.random.default_rng(s)
            row: dict[str, Any] = {}
            for path, (dist, (a, b)) in sorted(spec.vary.items()):
                row[path] = (float(rng.uniform(a, b)) if dist == "uniform" else float(rng.normal(a, b))
                             if dist == "normal" else float(math.exp(rng.uniform(math.log(a), math.log(b)))), None)
            for path, values in spec.grid.items():  # a grid with samples: every sample at every value
                row[path] = values[0]
            out.append(row)
        return out
    keys = list(spec.grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(spec.grid[k] for k in keys))] or [{}]


# Per worker process: the diagrams built so far, by system. A run passes its parameters to simulate
# and never changes the diagram, so a reused one carries nothing over from the run before, and its
# compiled engine (hundreds of ms to seconds on the arm systems) is built once per worker, not per run.
_DIAGRAMS: dict[str, Any] = {}
_MAX_DIAGRAMS = 4


def name_of(system: System) -> str:
    """The name a sweep's tasks and messages give ``system``: a partial's arguments, else the callable's."""
    if isinstance(system, functools.partial):
        return ":".join(str(a) for a in system.args) or getattr(system.func, "__qualname__", "system")
    return getattr(system, "__qualname__", repr(system))


def _diagram(experiment: Any, system: System) -> Any:
    key = name_of(system)
    if key not in _DIAGRAMS:
        if len(_DIAGRAMS) >= _MAX_DIAGRAMS:
            _DIAGRAMS.pop(next(iter(_DIAGRAMS)))
        _DIAGRAMS[key] = experiment.build()
    return _DIAGRAMS[key]


def error_text(exc: BaseException, prefix: str = "") -> str:
    """A failed run's table cell: one line, at most 500 characters."""
    return f"{prefix}{type(exc).__name__}: {exc}".replace("\n", " ")[:500]


def check_parameters(spec: SweepSpec) -> None:
    """Before any worker starts: every swept name is a parameter of the system and its first value
    passes the parameter's checks (a misspelled --grid pd.kpp=1,2 ran every point into an error)."""
    experiment = spec.system()
    d = _diagram(experiment, spec.system)
    first = points(spec)[:1]
    for pt in first:
        RunLayout(d.plan(d.run.step)).values(_run_params(d, pt))  # unknown names, bad values raise
    for signal, reference in {**experiment.tracking, **spec.tracking}.items():
        for name in (signal, reference):
            d.resolve(name)  # a signal that is not an output of the diagram raises, naming the block


def metric_columns(spec: SweepSpec) -> tuple[list[str], bool]:
    """The table columns a sweep will have besides its parameters (patterns for vector signals),
    and whether that list is complete (an experiment's own metrics are known only after a run)."""
    experiment = spec.system()
    cols = [f"{name}{sfx}" for name in experiment.main_signals for sfx in (".final", ".max_abs")]
    cols += [f"{signal}.{m}" for signal in {**experiment.tracking, **spec.tracking} for m in STEP_METRICS]
    return cols, experiment.metrics is None


def check_metric(spec: SweepSpec, metric: str) -> None:
    """Before the run: a --metric the sweep cannot have is refused with the ones it will have."""
    cols, complete = metric_columns(spec)
    vector = re.sub(r"\[\d+\](?=\.(final|max_abs)$)", "", metric)  # joint.tau[2].final -> joint.tau.final
    if complete and metric not in cols and vector not in cols:
        raise ModelError(f"--metric {metric}: the sweep's columns are {', '.join(cols) or 'none'} (step metrics "
                         "need --track SIGNAL=REFERENCE)")


def _run_params(d: Any, params: dict[str, Any]) -> dict[str, Any]:
    """A sweep point's (value, unit) pairs as validated run parameters of ``d`` (never changed)."""
    sets = [f"{path}={value!r}" + (f"[{unit}]" if unit else "") for path, (value, unit) in params.items()]
    return parse_params(d, sets)


def measure(experiment: Experiment, d: Any, r: Any, tracking: dict[str, str] | None = None) -> dict[str, Any]:
    """A run's table row: the experiment's numeric metrics, final and largest values of its main
    signals, and the step-response figures of every tracked signal."""
    row: dict[str, Any] = {}
    if experiment.metrics is not None:
        m = experiment.metrics(r, d)
        row.update({k: v for k, v in m.items() if isinstance(v, (int, float, bool)) and not isinstance(v, bool)})
        row.update({k: int(v) for k, v in m.items() if isinstance(v, bool)})
    for name in experiment.main_signals:
        v = np.atleast_2d(r[name].T).T if name in r else None
        if v is not None:
            for i in range(v.shape[1]):
                sfx = f"[{i}]" if v.shape[1] > 1 else ""
                row[f"{name}{sfx}.final"] = float(v[-1, i])
                row[f"{name}{sfx}.max_abs"] = float(np.max(np.abs(v[:, i])))
    for signal, reference in {**experiment.tracking, **(tracking or {})}.items():
        row.update(step_response(r.time, r[signal], r[reference]).columns(signal))
    row["error"] = ""
    return row


def run_one(system: System, params: dict[str, Any], options: dict[str, Any],
            tracking: dict[str, str] | None = None) -> dict[str, Any]:
    """One run on a worker: build (or reuse), override, simulate with ``options``, measure (the
    step-response metrics of every tracked signal too); never raises."""
    started = time.perf_counter()
    try:
        experiment = system()
        d = _diagram(experiment, system)
        run_params = _run_params(d, params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = d.simulate(params=run_params, **options)
        row = measure(experiment, d, r, tracking)
    except Exception as exc:  # a failed run is a row with its error, not a lost sweep
        row = {"error": error_text(exc)}
    row["wall_s"] = time.perf_counter() - started
    return row


def run_batch(system: System, batch: list[dict[str, Any]], options: dict[str, Any],
              tracking: dict[str, str] | None = None, batched: bool = False) -> list[dict[str, Any]]:
    """Several runs in one task on one worker (see ``batches``): one after the other, or with
    ``batched`` four at a time in one native call (Diagram.simulate_many: the same results bit for
    bit; a worker builds that kernel once). A run that fails alone is a row with its error."""
    if not batched or len(batch) < 2:
        return [run_one(system, params, options, tracking) for params in batch]
    started = time.perf_counter()
    experiment = system()
    d = _diagram(experiment, system)
    rows: list[dict[str, Any] | None] = [None] * len(batch)
    valid: list[tuple[int, dict[str, Any]]] = []
    for i, params in enumerate(batch):
        try:
            valid.append((i, _run_params(d, params)))
        except Exception as exc:
            rows[i] = {"error": error_text(exc), "wall_s": 0.0}
    batch_options = {k: v for k, v in options.items() if k != "native"}
    for g in range(0, len(valid), LANES):  # one native call's results at a time (a task's 64 collision
        group = valid[g: g + LANES]         # runs of 40 s, ~100 MB each, held together took 6.5 GB)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                results = d.simulate_many([p for _, p in group], **batch_options)
        except Exception:  # the kernel could not be built or run: the rest one at a time, as unbatched
            return [row or run_one(system, params, options, tracking) for row, params in zip(rows, batch)]
        wall = (time.perf_counter() - started) / len(group)
        for (i, _), r in zip(group, results):
            try:
                if r.partial:  # what the single run raises, as its row says
                    raise DivergenceError(str(r.info.get("stopped")), r)
                rows[i] = {**measure(experiment, d, r, tracking), "wall_s": wall}
            except Exception as exc:
                rows[i] = {"error": error_text(exc), "wall_s": wall}
        del results  # before the next call fills its own
        started = time.perf_counter()
    return [row or {"error": "lost", "wall_s": 0.0} for row in rows]


BATCHED_FROM = 32  # runs per worker from which batched runs pay for their kernel's build (~50 s, collision)


def batches(n_runs: int, n_workers: int, per_worker: int = 8, multiple: int = 1) -> list[range]:
    """Consecutive run indices in tasks of about ``n_runs / (n_workers * per_worker)`` runs:
    dask's cost per task (~5 ms of scheduler and worker time here, on the same two cores as the
    runs) is paid per batch, while every worker still gets several tasks to balance the load.
    The last tasks shrink (each at most 1 / (2 n_workers) of the runs left, guided
    self-scheduling), so the workers finish within about one run of each other instead of one
    task (64 joint_step runs on 2 workers: 0.03-0.22 s apart with equal tasks). Sizes are a
    ``multiple`` of the lanes when runs are batched."""
    workers = max(1, n_workers)

    def up(k: int) -> int:
        return math.ceil(k / multiple) * multiple

    size = up(math.ceil(n_runs / (workers * per_worker)))
    groups, start = [], 0
    while start < n_runs:
        take = min(size, up(math.ceil((n_runs - start) / (2 * workers))))
        groups.append(range(start, min(start + take, n_runs)))
        start += take
    return groups


# A local cluster has no dashboard, so what its processes sample for one only takes time from the
# runs: with every core running a task, the workers' statistical profiler (a stack sample every
# 10 ms), the system and memory monitors (every 0.5 s and 0.1 s in each of 5 processes) and the
# event loops' 20 ms ticks made each run 6-12 % slower (64 joint_step runs: sum of the runs' walls
# 7.2-7.7 s on 2 workers against 6.7 s on one; 6.7-7.2 s with these settings). Memory limits still apply.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
}


def local_cluster(n_workers: int) -> Any:
    """A dask LocalCluster of ``n_workers`` single-threaded worker processes that import jointsim
    while they start (not in their first task) and run with ``QUIET_CLUSTER``'s settings."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(QUIET_CLUSTER):  # the nannies hand this configuration to their workers
        return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                            dashboard_address=None, preload=[__name__])


def die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent ends (prctl PR_SET_PDEATHSIG); elsewhere nothing.
    For a scheduler or workers started as separate commands (``preexec_fn``): a local cluster's
    nannies and workers end with their scheduler by themselves, separate ones do not."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    if os.getppid() == 1:  # the parent was gone before the call
        os._exit(1)


MAX_RUNS = 100_000  # runs in one sweep: more is refused before any starts (split it by --seed or by grid)
CONNECT_TIMEOUT_S = 30.0  # for an existing scheduler to answer the handshake


def run_count(spec: SweepSpec) -> int:
    """How many runs ``spec`` makes, computed without generating them."""
    return spec.samples or math.prod(len(v) for v in spec.grid.values())


def check_size(spec: SweepSpec) -> None:
    """Refuse a sweep of more than MAX_RUNS runs before any work (its table alone would not fit)."""
    n = run_count(spec)
    if n > MAX_RUNS:
        raise ModelError(f"a sweep of {n:,} runs is more than the {MAX_RUNS:,} one sweep may make; split it "
                         "(several --seed values, or a coarser --grid) and join the tables")


def connect(scheduler: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A client of the scheduler at ``scheduler``, or a ModelError after ``timeout`` s: dask's own
    timeout does not bound a peer that accepts the connection and never answers."""
    from distributed import Client

    box: dict[str, Any] = {}

    def attempt() -> None:
        try:
            box["client"] = Client(scheduler, timeout=timeout)
        except Exception as exc:  # refused, unreachable, not a dask scheduler
            box["error"] = exc

    worker = threading.Thread(target=attempt, name="jointsim-scheduler-connect", daemon=True)
    worker.start()
    worker.join(timeout + 1.0)
    if "client" in box:
        return box["client"]
    why = f"{type(box['error']).__name__}: {box['error']}" if "error" in box else f"no answer within {timeout:g} s"
    raise ModelError(f"--scheduler {scheduler}: cannot connect ({why}); is a dask scheduler running there?")


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min" if seconds < 7200 else \
        f"{seconds / 3600:.1f} h"


def sweep(spec: SweepSpec, out: str | Path, scheduler: str | None = None, workers: int | None = None,
          progress: bool | None = None, metric: str | None = None,
          timings: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """Run the sweep and write DIR/sweep.csv (+ .parquet with pyarrow) and DIR/sweep.png.
    ``timings`` (if given) receives 'connect_s' (cluster start or connection), 'runs_s' (first
    submission to last result) and 'batched' (1.0 when four runs went per native call)."""
    from distributed import Client, as_completed

    spec.system()  # fail early on an unknown system
    check_size(spec)
    pts = points(spec)
    if progress is None:
        progress = sys.stderr.isatty()
    cluster = None
    started = time.perf_counter()
    # the workers import jointsim while they start (~0.3 s each), not in their first task: the run
    # phase then times the runs (and each worker's first build of the diagram), not the imports;
    # an existing cluster's workers at connection (its settings are its own)
    if scheduler:
        client = connect(scheduler)
        try:
            client.run(importlib.import_module, __name__)
        except Exception as exc:
            client.close()
            raise ModelError(f"--scheduler {scheduler}: its workers cannot import {__name__} ({exc}); install "
                             "jointsim where they run") from exc
    else:
        cluster = local_cluster(workers or os.cpu_count() or 1)
        client = Client(cluster)
    connected = time.perf_counter()
    try:
        n_workers = sum(client.nthreads().values()) or 1
        batched = spec.batched if spec.batched is not None else \
            bool(spec.run.native) and spec.run.method != "implicit" and len(pts) >= BATCHED_FROM * n_workers
        groups = batches(len(pts), n_workers, multiple=LANES if batched else 1)
        options = spec.simulate_options()
        stamp = time.time_ns()
        futures = [client.submit(run_batch, spec.system, [pts[i] for i in g], options, spec.tracking, batched,
                                 key=f"runs-{name_of(spec.system)}-{spec.seed}-{g.start}-{stamp}") for g in groups]
        group_of = {f.key: g for f, g in zip(futures, groups)}
        rows: list[dict[str, Any] | None] = [None] * len(pts)
        done = 0
        lost: list[int] = []
        for fut in as_completed(futures):
            group = group_of[fut.key]
            try:
                for i, row in zip(group, fut.result()):
                    rows[i] = row
            except Exception:  # its worker died (a crash in some run): the batch's runs are retried alone
                lost.extend(group)
            done += len(group)
            if done == len(group) and len(pts) > 4 * len(group):  # the first result: what the whole will take
                per_run = (time.perf_counter() - connected) / len(group)
                sys.stderr.write(f"{len(pts)} runs: about {_duration(per_run * len(pts) / n_workers)} on {n_workers} "
                                 f"worker(s), from the first {len(group)} run(s)\n")
            if progress:
                bar = "#" * int(25 * done / len(pts))
                sys.stderr.write(f"\r[{bar:<25}] {done}/{len(pts)} runs")
                sys.stderr.flush()
        for i in lost:  # one at a time, so a run that kills its worker takes no other run with it
            try:
                rows[i] = client.submit(run_batch, spec.system, [pts[i]], options, spec.tracking,
                                        key=f"retry-{name_of(spec.system)}-{spec.seed}-{i}-{stamp}").result()[0]
            except Exception as exc:
                rows[i] = {"error": error_text(exc, "worker lost: ")}
        if progress:
            sys.stderr.write("\n")
        if timings is not None:
            timings.update(connect_s=connected - started, runs_s=time.perf_counter() - connected,
                           batched=float(batched))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    table = []
    for i, (p, r) in enumerate(zip(pts, rows)):
        table.append({"run": i, **{k: v[0] for k, v in p.items()}, **(r or {"error": "lost"})})
    params = list(pts[0]) if pts else []
    columns = sorted({k for row in table for k in row})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a build's unit warnings were shown by the runs
        units = column_units(_diagram(spec.system(), spec.system), columns, params)
    write_table(table, Path(out), params, metric, units)
    return table


# a metric's unit from the suffix its name carries (our metrics are named so: push_force_n, touch_s)
SUFFIX_UNITS = (("_m_per_s", "m/s"), ("_nms", "N.m.s"), ("_nm", "N.m"), ("_pct", "%"), ("_mb", "MB"),
                ("_hz", "Hz"), ("_deg", "deg"), ("_rad", "rad"), ("_j", "J"), ("_w", "W"), ("_n", "N"),
                ("_s", "s"), ("_m", "m"))
STEP_UNITS = {"overshoot_pct": "%", "settling_time_s": "s", "settled": "1"}  # the rest in the signal's unit


def column_units(d: Any, columns: list[str], params: list[str]) -> dict[str, str]:
    """The unit of each sweep-table column (SI, "1" for a plain number, "" for run / error): a swept
    parameter's declared unit, a signal's final / largest value or step figure in that signal's unit,
    an experiment's metric by its name's suffix."""
    flat = d.flatten()

    def signal_unit(name: str) -> str:
        try:
            path, port = d.resolve(name).split(".", 1)
        except Exception:
            path, _, port = name.partition(".")
        blk = flat.blocks.get(path)
        if blk is None:
            return "1"
        spec = blk.inputs.get(port) or blk.outputs_spec.get(port)
        q = spec.quantity if spec is not None else (blk.states[port].quantity if port in blk.states else None)
        return q.unit if q is not None else "1"

    units: dict[str, str] = {"run": "", "error": "", "wall_s": "s"}
    for name in params:
        blk_path, _, pname = name.rpartition(".")
        prm = next((p for p in getattr(flat.blocks.get(blk_path), "parameters", ()) if p.name == pname), None)
        units[name] = prm.unit if prm is not None else "1"
    for col in columns:
        if col in units:
            continue
        base, _, last = col.rpartition(".")
        if last in ("final", "max_abs"):
            units[col] = signal_unit(re.sub(r"\[\d+\]$", "", base))
        elif last in STEP_UNITS or last in ("steady_error", "rms_error"):
            units[col] = STEP_UNITS.get(last) or signal_unit(base)
        else:
            units[col] = next((u for sfx, u in SUFFIX_UNITS if col.lower().endswith(sfx)), "1")
    return units


def write_table(table: list[dict[str, Any]], out: Path, param_cols: list[str], metric: str | None,
                units: dict[str, str] | None = None) -> None:
    """sweep.csv with each column's unit in its header (``pd.kp[N.m/rad]``, as result.csv has
    them), sweep.parquet with plain names (pyarrow), and the figure."""
    import csv
    import io

    cols = ["run"] + param_cols + sorted({k for row in table for k in row} - {"run", "error", "wall_s", *param_cols}) \
        + ["wall_s", "error"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    headed = {c: f"{c}[{(units or {}).get(c)}]" if (units or {}).get(c) else c for c in cols}
    w.writerow(headed)
    for row in table:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "sweep.csv") as f:
        f.write(buf.getvalue())
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq

        data = pa.table({c: [row.get(c) for row in table] for c in cols})
        with atomic_write(out / "sweep.parquet", "wb") as f:
            pq.write_table(data, f)
    except ImportError:
        pass
    if param_cols:
        _plot(table, param_cols, metric, out / "sweep.png")


def _plot(table: list[dict[str, Any]], params: list[str], metric: str | None, path: Path) -> None:
    """The metric against the swept parameter (one); a heat map over a full 2-D grid (each cell
    annotated); lines per combination over a grid of more; Monte-Carlo samples of several parameters
    as one scatter per parameter (which one drives the metric shows at a glance); failed runs marked
    with a red x (or a grey cell)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in table if not r.get("error")]
    failed = [r for r in table if r.get("error")]
    numeric = [k for k in (ok or [{}])[0] if k not in ("run", "error", "wall_s", *params)
               and all(isinstance(r.get(k), (int, float)) for r in ok)]
    y = metric if metric in numeric else (numeric[0] if numeric else None)
    if y is None:
        return
    if len(params) >= 2 and not _is_grid(table, params):
        _samples(table, params, y, path)
        return
    fig, ax = plt.subplots(figsize=(6.4, 4.4))  # one parameter, or a full grid of several
    heat = len(params) == 2
    if heat:
        _heat_map(fig, ax, table, params, y)
    elif len(params) > 2:
        _lines(ax, ok, params, y)
    else:
        x = params[0]
        rows = sorted(ok, key=lambda r: r[x])
        ax.plot([r[x] for r in rows], [r[y] for r in rows], "o-")
        if failed:
            ax.plot([r[x] for r in failed], [0] * len(failed), "rx", label="failed")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    if failed and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    ax.set_title(f"{y} over {len(table)} runs" + (f" ({len(failed)} failed)" if failed else ""), fontsize=9)
    if not heat:
        ax.grid(True, alpha=0.3)
    save_png(fig, path)


def _samples(table: list[dict[str, Any]], params: list[str], y: str, path: Path, most: int = 4) -> None:
    """Monte-Carlo samples: the metric against each varied parameter (the first ``most``), with the
    correlation coefficient in each title; failed runs as red x at the bottom."""
    import matplotlib.pyplot as plt

    ok = [r for r in table if not r.get("error") and np.isfinite(r[y])]
    failed = [r for r in table if r.get("error")]
    unsettled = len(table) - len(ok) - len(failed)  # runs whose metric is NaN (not settled): said, not dropped
    shown = params[:most]
    fig, axes = plt.subplots(1, len(shown), figsize=(3.4 * len(shown), 3.4), sharey=True, squeeze=False)
    values = np.array([r[y] for r in ok], float)
    for ax, name in zip(axes[0], shown):
        xs = np.array([r[name] for r in ok], float)
        ax.plot(xs, values, ".", ms=3, alpha=0.6)
        rho = float(np.corrcoef(xs, values)[0, 1]) if len(ok) > 2 and np.ptp(xs) > 0 and np.ptp(values) > 0 \
            else float("nan")
        ax.set_title(f"{name} (r = {rho:+.2f})", fontsize=8)
        ax.set_xlabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
        if failed:
            bottom = float(values.min()) if len(values) else 0.0
            ax.plot([r[name] for r in failed], [bottom] * len(failed), "rx", label="failed")
    axes[0, 0].set_ylabel(y)
    fig.suptitle(f"{y} over {len(table)} runs" + (f" ({len(failed)} failed)" if failed else "")
                 + (f"; {unsettled} without a value (not settled), not drawn" if unsettled else "")
                 + (f"; {len(params) - most} more parameters not shown" if len(params) > most else ""), fontsize=9)
    fig.tight_layout()
    save_png(fig, path)


def _levels(table: list[dict[str, Any]], name: str) -> list[Any]:
    return sorted({r[name] for r in table})


def _is_grid(table: list[dict[str, Any]], params: list[str]) -> bool:
    """Whether the runs are every combination of their parameters' values, each once (a --grid)."""
    return len(table) == math.prod(len(_levels(table, p)) for p in params) == \
        len({tuple(r[p] for p in params) for r in table})


def _heat_map(fig: Any, ax: Any, table: list[dict[str, Any]], params: list[str], y: str) -> None:
    """A 2-D grid as cells coloured by the metric, the value written in each (grey: 'failed' for a run
    that failed, 'n/a' for a metric that is NaN, e.g. a response that has not settled)."""
    a, b = params
    xs, ys = _levels(table, a), _levels(table, b)
    grid = np.full((len(ys), len(xs)), np.nan)
    failed = np.zeros(grid.shape, bool)
    for r in table:
        i, j = ys.index(r[b]), xs.index(r[a])
        failed[i, j] = bool(r.get("error"))
        grid[i, j] = np.nan if failed[i, j] else r[y]
    ax.set_facecolor("#dddddd")
    image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(image, ax=ax, label=y)
    for i in range(len(ys)):
        for j in range(len(xs)):
            text = "failed" if failed[i, j] else "n/a" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.3g}"
            ax.text(j, i, text, ha="center", va="center", fontsize=7,
                    color="k" if not np.isfinite(grid[i, j]) else "w")
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
    ax.set_xlabel(a)
    ax.set_ylabel(b)


def _lines(ax: Any, ok: list[dict[str, Any]], params: list[str], y: str, most: int = 12) -> None:
    """The metric against the first parameter, one line per combination of the others (the first
    ``most`` of them)."""
    x, rest = params[0], params[1:]
    combos = sorted({tuple(r[p] for p in rest) for r in ok})
    for combo in combos[:most]:
        rows = sorted((r for r in ok if tuple(r[p] for p in rest) == combo), key=lambda r: r[x])
        ax.plot([r[x] for r in rows], [r[y] for r in rows], "o-", ms=3,
                label=", ".join(f"{p}={v:g}" if isinstance(v, float) else f"{p}={v}" for p, v in zip(rest, combo)))
    ax.legend(fontsize=6, title=None if len(combos) <= most else f"first {most} of {len(combos)}")
    ax.set_xlabel(x)
    ax.set_ylabel(y)


def _pair(text: str, flag: str, form: str) -> tuple[str, str]:
    """``A=B`` of a command-line option, refused with the expected form otherwise."""
    a, eq, b = text.partition("=")
    if not eq or not a.strip() or not b.strip():
        raise ModelError(f"{flag} '{text}': expected {form}")
    return a.strip(), b.strip()


def spec_of_command(system: System, grid: list[str], vary: list[str], samples: int, seed: int,
                    t_end: float | None, method: str, native: bool, track: list[str], batched: bool | None,
                    workers: int | None, metric: str | None) -> SweepSpec:
    """``jointsim sweep``'s options as a checked SweepSpec (--grid, --vary, --track texts): refused in
    one line before any worker starts, as check_size, check_parameters and check_metric say."""
    if not grid and not samples:
        raise ModelError("sweep: give --grid block.param=v1,v2,... and/or --samples N with --vary")
    if samples and not vary:
        raise ModelError("sweep: --samples needs at least one --vary block.param=dist(...)")
    if samples < 0:
        raise ModelError(f"--samples must be >= 0, got {samples}")
    if workers is not None and workers < 1:
        raise ModelError(f"--workers must be >= 1, got {workers}")
    spec = SweepSpec(system, dict(parse_grid(g) for g in grid), dict(parse_vary(v) for v in vary), samples, seed,
                     RunConfig(t_end=t_end, method=method, native=native),
                     dict(_pair(t, "--track", "SIGNAL=REFERENCE") for t in track), batched)
    check_size(spec)
    check_parameters(spec)
    if metric:
        check_metric(spec, metric)
    return spec


def summary(table: list[dict[str, Any]], metric: str | None, seconds: float, timings: dict[str, float],
            written: Path) -> str:
    """The line a finished sweep prints; an error where every run failed or --metric is no column."""
    failed = [r for r in table if r.get("error")]
    if table and len(failed) == len(table):
        raise ModelError(f"every run of the sweep failed; the first: {failed[0]['error']}")
    columns = {k for r in table for k in r}
    if metric and metric not in columns:
        raise ModelError(f"--metric {metric} is not a column of the sweep; it has: "
                         f"{', '.join(sorted(c for c in columns if c not in ('error', 'wall_s')))}")
    how = ", four per native call" if timings.get("batched") else ""
    return f"{len(table)} runs ({len(failed)} failed) in {seconds:.1f} s{how}; wrote {written}"
