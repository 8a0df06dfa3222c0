"""Where a run's records go (issue 20): in memory (``Histories``), or streamed to disk a chunk at a
time (``StreamedHistories``) so that a run's memory does not grow with t_end. A streamed history
is one float64 matrix per kind (recorded states, signals) in a .npy file in Fortran order: a
signal's records are contiguous, so reading one (a metric, a figure) touches only its pages, and
the run's chunks are written to it with one ``pwrite`` per column."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


class Histories:
    """The two record histories in memory: rows are records, columns recorded states / signals."""

    def __init__(self, rows: int, n_x: int, n_sig: int) -> None:
        self.X = np.empty((rows, n_x))
        self.S = np.empty((rows, n_sig))

    def block(self, r0: int, r1: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows r0..r1 to write into (C-contiguous): the engine's chunk writes there directly."""
        return self.X[r0:r1], self.S[r0:r1]

    def commit(self, r0: int, r1: int) -> None:
        """Rows r0..r1 of the last block are final."""

    def head(self, rows: int) -> tuple[np.ndarray, np.ndarray]:
        """The first ``rows`` records of both histories."""
        return self.X[:rows], self.S[:rows]


class ColumnFile:
    """A (rows x cols) float64 .npy matrix in Fortran order, filled by blocks of rows with pwrite.
    It is written as a new file of its own and named ``path`` when closed, so a second run into the
    same folder never writes into the records an earlier run's result still maps."""

    def __init__(self, path: Path, rows: int, cols: int) -> None:
        self.path, self.rows, self.cols = path, rows, cols
        header = {"descr": "<f8", "fortran_order": True, "shape": (rows, cols)}
        self.fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        self.tmp = Path(tmp)
        with os.fdopen(os.dup(self.fd), "wb") as f:
            np.lib.format.write_array_header_1_0(f, header)
            self.offset = f.tell()
            f.truncate(self.offset + 8 * rows * cols)  # sparse until written

    def write(self, r0: int, block: np.ndarray) -> None:
        columns = np.ascontiguousarray(block.T)  # one contiguous run of rows per column
        try:
            for j in range(self.cols):
                os.pwrite(self.fd, memoryview(columns[j]), self.offset + 8 * (j * self.rows + r0))
        except OSError as exc:  # a full disk: say where, and what to do
            self.discard()
            raise OSError(exc.errno, f"writing the run's records to {self.path.parent}: {exc.strerror}; free space "
                                     "there or record less often (--output-step)") from None

    def discard(self) -> None:
        """Close and remove the file (a run that could not finish writing it)."""
        os.close(self.fd)
        self.tmp.unlink(missing_ok=True)

    def close(self) -> np.ndarray:
        """The matrix as a read-only memory map (no record is read until used), now named ``path``;
        the map holds this run's file even when a later run takes the name."""
        with open(self.tmp, "rb") as f:
            records = np.memmap(f, dtype="<f8", mode="r", offset=self.offset, shape=(self.rows, self.cols), order="F")
        os.close(self.fd)
        os.replace(self.tmp, self.path)
        return records


class StreamedHistories(Histories):
    """Both histories on disk in ``folder`` (states.npy, signals.npy), with an in-memory block of
    at most ``block_rows`` records that the engine writes into; ``head`` maps the files."""

    def __init__(self, folder: str | Path, rows: int, n_x: int, n_sig: int, block_rows: int) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.files = (ColumnFile(folder / "states.npy", rows, n_x), ColumnFile(folder / "signals.npy", rows, n_sig))
        self.bx, self.bs = np.empty((block_rows, n_x)), np.empty((block_rows, n_sig))
        self.r0 = 0
        self.maps: tuple[np.ndarray, np.ndarray] | None = None

    def block(self, r0: int, r1: int) -> tuple[np.ndarray, np.ndarray]:
        if r1 - r0 > len(self.bx):
            raise ValueError(f"a block of {r1 - r0} records exceeds the streaming buffer of {len(self.bx)}")
        self.r0 = r0
        return self.bx[:r1 - r0], self.bs[:r1 - r0]

    def commit(self, r0: int, r1: int) -> None:
        a, b = r0 - self.r0, r1 - self.r0
        if b > a:
            self.files[0].write(r0, self.bx[a:b])
            self.files[1].write(r0, self.bs[a:b])

    def head(self, rows: int) -> tuple[np.ndarray, np.ndarray]:
        if self.maps is None:
            self.maps = (self.files[0].close(), self.files[1].close())
        return self.maps[0][:rows], self.maps[1][:rows]
