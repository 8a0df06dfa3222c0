"""Simulation results: time series with units, and atomic CSV/NPZ/MAT writers."""

from __future__ import annotations

import contextlib
import csv
import io
import mmap
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components.block import suggest

from .outputs import permitted


@dataclass
class Result:
    """Recorded signals of a run: ``r.time`` and ``r["block.port"]`` as numpy arrays."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    aliases: dict[str, str] = field(default_factory=dict)  # exported name -> leaf name
    partial: bool = False  # the run stopped early (divergence); data up to the stop
    info: dict[str, object] = field(default_factory=dict)
    final_state: np.ndarray | None = None  # the engine's complete state at the last record (analysis)
    snapshots: dict[float, np.ndarray] = field(default_factory=dict)  # time [s] -> complete state there

    def __repr__(self) -> str:
        """A summary, not the arrays: records, time span, signals with units, whether partial."""
        span = f"t = {self.time[0]:g}..{self.time[-1]:g} s" if len(self.time) else "no records"
        names = [f"{n} [{self.units.get(n) or '-'}]" for n in list(self.signals)[:8]]
        more = f", ... ({len(self.signals)} in all)" if len(self.signals) > 8 else ""
        return (f"Result({len(self.time)} records, {span}, signals: {', '.join(names)}{more}"
                + (", PARTIAL" if self.partial else "") + ")")

    def _repr_html_(self, most: int = 40) -> str:
        """Jupyter: the records and time span, then a table of the signals with their units and their
        last, smallest and largest values (the first ``most`` signals)."""
        import html

        span = f"t = {self.time[0]:g} .. {self.time[-1]:g} s" if len(self.time) else "no records"
        rows = []
        for name in list(self.signals)[:most]:
            values = np.asarray(self.signals[name], float)
            if values.size:
                last, lo, hi = (np.array2string(v, precision=4, max_line_width=60) for v in
                                (values[-1], values.min(axis=0), values.max(axis=0)))
            else:
                last = lo = hi = "-"
            rows.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(self.units.get(name) or '1')}</td>"
                        f"<td>{html.escape(last)}</td><td>{html.escape(lo)}</td><td>{html.escape(hi)}</td></tr>")
        more = f"<p>... {len(self.signals) - most} more signals</p>" if len(self.signals) > most else ""
        partial = " <b>PARTIAL: the run stopped early</b>" if self.partial else ""
        return (f"<p>Result: {len(self.time)} records, {span}{partial}</p><table><tr><th>signal</th><th>unit</th>"
                "<th>last</th><th>min</th><th>max</th></tr>" + "".join(rows) + "</table>" + more)

    def _key(self, name: str) -> str:
        if name in self.signals:
            return name
        if name in self.aliases:
            return self.aliases[name]
        raise KeyError(f"result has no signal '{name}'{suggest(name, list(self.signals))}")

    def __getitem__(self, name: str) -> np.ndarray:
        arr = self.signals[self._key(name)]
        return arr[:, 0] if arr.shape[1] == 1 else arr

    def __contains__(self, name: str) -> bool:
        return name in self.signals or name in self.aliases

    def unit(self, name: str) -> str:
        return self.units[self._key(name)]

    def columns(self) -> Iterator[tuple[str, str, np.ndarray]]:
        """(column name, unit, values) per scalar column, vectors as name[i]."""
        for name, arr in self.signals.items():
            unit = self.units.get(name, "")
            if arr.shape[1] == 1:
                yield name, unit, arr[:, 0]
            else:
                for i in range(arr.shape[1]):
                    yield f"{name}[{i}]", unit, arr[:, i]

    # ----- writers (atomic: temp file in the target folder, then rename) -----------------
    def write_csv(self, path: str | Path) -> Path:
        cols = list(self.columns())
        fields = io.StringIO()  # quoted where a name or unit holds a comma or a quote (RFC 4180)
        csv.writer(fields, lineterminator="").writerow(["time[s]"] + [f"{n}[{u}]" if u else n for n, u, _ in cols])
        header = fields.getvalue()
        buf = io.StringIO()
        if self.partial:
            buf.write("# PARTIAL RESULT: the run stopped early; see info\n")
        if any(np.issubdtype(c.dtype, np.integer) for _, _, c in cols):  # exact 64-bit integers: as written digits
            texts = [np.char.mod("%.12g", self.time)] + [c.astype(str) if np.issubdtype(c.dtype, np.integer)
                                                         else np.char.mod("%.17g", c) for _, _, c in cols]
            buf.write(header + "\n" + "".join(",".join(row) + "\n" for row in zip(*texts)))
        else:
            data = np.column_stack([self.time] + [c for _, _, c in cols])
            np.savetxt(buf, data, delimiter=",", header=header, comments="",
                       fmt=["%.12g"] + ["%.17g"] * (data.shape[1] - 1))
        with atomic_write(path, "w") as f:
            f.write(buf.getvalue())
        return Path(path)

    def write_npz(self, path: str | Path) -> Path:
        """One array per signal (as numpy.savez lays them out: np.load(path)[name]), plus time,
        partial, units and aliases. Written one array at a time; records mapped from a streamed run
        are read once and their pages released again, so writing does not grow the memory either."""
        arrays = {"time": self.time, "partial": np.array(self.partial)}
        for name, arr in self.signals.items():
            arrays[name] = arr
        arrays["units"] = np.array([f"{k}={v}" for k, v in self.units.items()])
        # the names Result and the figures use (joint.tau) -> the leaf signal stored (joint/spring.tau)
        arrays["aliases"] = np.array([f"{k}={v}" for k, v in self.aliases.items()] or [""])
        with atomic_write(path, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, arr in arrays.items():
                member = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))  # the same bytes every run
                with zf.open(member, "w", force_zip64=True) as m:
                    np.lib.format.write_array(m, np.ascontiguousarray(arr), allow_pickle=False)  # C order always
                release_pages(arr)
        return Path(path)

    def write_mat(self, path: str | Path) -> Path:
        import scipy.io

        def mat_name(n: str) -> str:
            return "".join(ch if ch.isalnum() else "_" for ch in n)[:63]

        data = {"time": self.time, "partial": int(self.partial)}
        for name, arr in self.signals.items():
            data[mat_name(name)] = arr
        with atomic_write(path, "wb") as f:
            scipy.io.savemat(f, data)
        return Path(path)

    def write(self, path: str | Path) -> Path:
        """Write by suffix: .csv, .npz or .mat."""
        suffix = Path(path).suffix.lower()
        writers = {".csv": self.write_csv, ".npz": self.write_npz, ".mat": self.write_mat}
        if suffix not in writers:
            raise ValueError(f"result file {path}: unknown format '{suffix}'; use .csv, .npz or .mat")
        return writers[suffix](path)

    def block_values(self, diagram: Any, path: str) -> dict[str, np.ndarray]:
        """The parameter values block ``path`` ran with: the diagram's, with this run's ``params``
        (simulate(params=...)) put in; metrics read these, never the diagram's alone."""
        prefix = f"{path}."
        over = {k[len(prefix):]: v for k, v in self.info.get("params", {}).items()
                if k.startswith(prefix) and "." not in k[len(prefix):]}
        return diagram._leaf_block(path).values_with(over)



def release_pages(arr: np.ndarray) -> None:
    """Drop the pages a memory-mapped array (or a view of one) has read from its process's memory;
    they are read again from the file if used (a streamed run's records after writing them out)."""
    base: Any = arr
    while base is not None and getattr(base, "_mmap", None) is None:
        base = getattr(base, "base", None)
    mm = getattr(base, "_mmap", None)
    if mm is not None and hasattr(mm, "madvise"):
        mm.madvise(mmap.MADV_DONTNEED)


def over(mask: np.ndarray, values: np.ndarray, how: Callable[[np.ndarray], Any] = np.mean) -> float:
    """``how`` of ``values[mask]`` (a metric over a time window), NaN when the run ends before the
    window: a run shortened with --t-end still gets its metrics, with the missing ones as NaN."""
    return float(how(values[mask])) if np.any(mask) else float("nan")


def json_safe(obj: Any) -> Any:
    """``obj`` with numpy values as Python ones and NaN / infinity as None, so the file is strict
    JSON that any tool parses (a metric a shortened run cannot compute is null, not NaN)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """``obj`` as strict JSON (see ``json_safe``), written atomically."""
    import json

    with atomic_write(path) as f:
        json.dump(json_safe(obj), f, indent=2, allow_nan=False)
    return Path(path)


def write_experiment(out: str | Path, rows: Any, report: str, text: str) -> None:
    """An experiment's ``--all`` outputs: ``metrics.json`` (strict JSON) and its Markdown report,
    both written atomically into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "metrics.json", rows)
    with atomic_write(out / report) as f:
        f.write(text)


def save_png(fig: object, path: str | Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return Path(path)


def save_panels(fig: object, axes: Iterable[object], path: str | Path) -> Path:
    """Grid and legend on every panel, tight layout, then :func:`save_png` (the systems' figure style)."""
    for a in axes:
        a.grid(True, alpha=0.3)  # type: ignore[attr-defined]
        a.legend(fontsize=7)  # type: ignore[attr-defined]
    fig.tight_layout()  # type: ignore[attr-defined]
    return save_png(fig, path)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[io.IOBase]:
    """Write to a temporary file beside ``path`` and rename it into place on success only (with the
    permissions the umask gives a new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, permitted(0o666))  # mkstemp makes 0600; the user's umask decides
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
