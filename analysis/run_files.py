"""The files a finished run leaves in its output folder (``jointsim run``): result.npz, result.csv
when it is small enough, signals.png, diagram.svg, run.json (what reruns it, versions, info) and
metrics.json (the experiment's figures and step responses)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from jointsim.systems.results import Result, atomic_write, save_png, write_json

from .step_response import step_response

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram
    from jointsim.systems.experiment import Experiment


def versions() -> dict[str, str]:
    """The versions a result depends on (run.json): jointsim, Python and the numeric libraries."""
    import importlib.metadata as md
    import platform

    out = {"python": platform.python_version()}
    for dist in ("jointsim", "numpy", "scipy", "casadi", "fmpy"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "not installed"
    return out


CSV_AUTO_BYTES = 20e6  # a CSV up to this size is written by default (about 1 s of text formatting)


def csv_bytes(result: Result) -> float:
    """About how large result.csv would be: ~22 characters per number."""
    return 22.0 * len(result.time) * (1 + sum(a.shape[1] for a in result.signals.values()))


def write_matrix(run_all: Any, out: str | Path, report: str) -> tuple[int, str]:
    """An experiment's whole matrix (``run_all(folder)``, e.g. ``--all`` or analyse's) written into
    ``out``, replaced whole only once it is complete: (how many runs, the report's text)."""
    from jointsim.systems.outputs import output_folder

    with output_folder(out) as stage:
        rows = run_all(stage)
        text = (stage / report).read_text()
    return len(rows), text


def rerun_record(argv: list[str], sets: list[str], result: Result, t_end_asked: float | None,
                 output_step: float | None, options: dict[str, Any]) -> dict[str, Any]:
    """What run.json keeps to run it again: the command as given, its --set, the run's own settings."""
    return {"command": ["jointsim", *argv], "sets": list(sets),
            "t_end": float(result.time[-1]) if len(result.time) else None, "t_end_asked": t_end_asked,
            "step": result.info.get("step"), "output_step": output_step, "method": result.info.get("method"),
            "engine": result.info.get("engine"), "native": result.info.get("native"), "options": options}


def write_run(out: Path, system: str, result: Result, experiment: Experiment, diagram: Diagram,
               rerun: dict[str, Any], force_csv: bool = False) -> list[Path]:
    """A run's files: result.npz (and result.csv when small or ``force_csv``), signals.png,
    diagram.svg, run.json (what to rerun it, versions and info), metrics.json."""
    written = [result.write_npz(out / "result.npz")]
    size = csv_bytes(result)
    if force_csv or size <= CSV_AUTO_BYTES:
        written.insert(0, result.write_csv(out / "result.csv"))
    else:  # text of every record would cost more time than the run: binary, CSV on request
        print(f"  result.csv not written (about {size / 1e6:.0f} MB of text); result.npz holds every record, "
              "--csv writes the CSV too, --output-step thins the records", file=sys.stderr)
    shown = list(experiment.main_signals) or controlled_signals(diagram)
    written.append(plot_result(result, shown, out / "signals.png", title=system))
    diagram.draw(out / "diagram.svg", collapse=True)  # its picture, each subsystem one box
    written.append(out / "diagram.svg")
    summary = {"system": system, "rerun": rerun, "versions": versions(), "info": result.info}
    with atomic_write(out / "run.json") as f:
        json.dump(summary, f, indent=2, default=str)
    written.append(out / "run.json")
    metrics = experiment.metrics(result, diagram) if experiment.metrics is not None else {}
    for tracked, reference in experiment.tracking.items():  # step-response figures, with why one is NaN
        if tracked in result and reference in result and len(result.time) >= 3:
            sr = step_response(result.time, result[tracked], result[reference])
            metrics.setdefault("step_response", {})[tracked] = {**sr.columns(tracked), "reference": reference,
                                                                "note": sr.note}
    if metrics:
        write_json(out / "metrics.json", metrics)
        written.append(out / "metrics.json")
    return written


def envelope(time: np.ndarray, values: np.ndarray, points: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """A trace decimated for a figure: each of ``points // 2`` buckets keeps its minimum and maximum
    (so a spike survives), in time order; short traces are returned as they are."""
    n = len(time)
    if n <= points:
        return time, values
    per = n // (points // 2)
    m = (n // per) * per
    v = values[:m].reshape(m // per, per, *values.shape[1:])
    lo, hi = v.argmin(axis=1), v.argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    base = np.arange(m // per)[:, None] * per if values.ndim == 2 else np.arange(m // per) * per
    idx = np.stack([first + base, second + base], axis=1)  # per bucket: the earlier extreme first
    if values.ndim == 1:
        order = idx.reshape(-1)
        return time[order], values[order]
    cols = [idx[:, :, j].reshape(-1) for j in range(values.shape[1])]
    return time[cols[0]], np.column_stack([values[c, j] for j, c in enumerate(cols)])


def controlled_signals(diagram: Diagram, most: int = 4) -> list[str]:
    """What a run without named main signals plots: the signals its sampled blocks (controllers)
    measure, then what they command, in wiring order, at most ``most``."""
    flat = diagram.flatten()
    sampled = {p for p, b in flat.blocks.items() if b.is_symbolic and b.is_discrete}
    measured = [f"{c.src}.{c.src_port}" for c in flat.connections if c.dst in sampled and c.src not in sampled]
    commands = [f"{c.src}.{c.src_port}" for c in flat.connections if c.src in sampled and c.dst not in sampled]
    return list(dict.fromkeys(measured + commands))[:most]


def element_labels(unit: str, n: int) -> list[str]:
    """Legend labels of a vector signal's elements: x, y, z for a 3-vector in one unit, the wrench's
    and twist's components for 6-vectors with a force|moment or velocity|rate unit, else [i]."""
    if n == 3 and "|" not in unit:
        return ["x", "y", "z"]
    if n == 6 and unit == "N|N.m":
        return ["fx", "fy", "fz", "mx", "my", "mz"]
    if n == 6 and unit.startswith("m/s|"):
        return ["vx", "vy", "vz", "wx", "wy", "wz"]
    return [f"[{i}]" for i in range(n)]


def plot_result(result: Result, signals: list[str], path: Path, title: str = "") -> Path:
    """A PNG with one axis per signal (units on the labels), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s for s in signals if s in result] or list(result.signals)[:4]
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 1.8 * len(names) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        time, values = envelope(result.time, result[name])
        lines = ax.plot(time, values)
        if values.ndim == 2:
            ax.legend(lines, element_labels(result.unit(name), values.shape[1]), fontsize=7, ncol=values.shape[1],
                      loc="best")
        ax.set_ylabel(f"{name}\n[{result.unit(name) or '1'}]", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        axes[0, 0].set_title(title)
    fig.tight_layout()
    return save_png(fig, path)
