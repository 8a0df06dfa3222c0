"""Progress of long runs on stderr, and the checks that stop a diverging one (both engines)."""

from __future__ import annotations

import math
import sys
import time as _time

import numpy as np

from .layout import RunLayout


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


def all_finite(v: np.ndarray) -> bool:
    """Whether every entry of ``v`` is finite, in well under a microsecond on small vectors: their sum as
    Python floats is finite unless one is NaN or infinite; only when it is not (or overflows, a false
    alarm) are the entries checked one by one."""
    return math.isfinite(sum(v.tolist())) or bool(np.all(np.isfinite(v)))


class Guard:
    """The per-record check of the stepwise engine: ``ok(x, s)`` in well under a microsecond on small
    vectors where ``first_bad`` takes ~8 (numpy's per-call overhead): ``all_finite`` on both, and
    the bounds only where there are some."""

    def __init__(self, bounds: np.ndarray) -> None:
        self.bounds = bounds
        self.bounded = np.flatnonzero(np.isfinite(bounds))
        self.limits = bounds[self.bounded]

    def ok(self, x: np.ndarray, s: np.ndarray) -> bool:
        within = not self.bounded.size or bool((np.abs(x[self.bounded]) <= self.limits).all())
        if all_finite(x) and all_finite(s) and within:
            return True
        return first_bad(x[None, :], s[None, :], self.bounds) is None


def describe_bad(lay: RunLayout, what: tuple[str, int], t: float) -> str:
    kind, idx = what
    if kind == "signal":
        name = lay.signal_name(idx)
        return f"diverged at t = {t:.9g} s: signal {name} is not finite"
    return f"diverged at t = {t:.9g} s: {lay.state_name(int(lay.recorded[idx]))} is not finite or beyond its bound"


class Progress:
    """A minimal progress bar on stderr for long runs; without it, a run that will take more than
    LONG_RUN_S says so once (a long run does not go silent for minutes)."""

    LONG_RUN_S = 60.0

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.t0, self.last = total, enabled, _time.perf_counter(), -1
        self.told = False
        self.first: tuple[float, int] | None = None  # (time, done) at the first update: what came before
        # it (a C compile, the first chunk's set-up) says nothing about the rate of the rest

    def update(self, done: int) -> None:
        if not self.enabled:
            self._notice(done)
            return
        pct = int(100 * done / max(self.total, 1))
        if pct != self.last:
            self.last = pct
            el = _time.perf_counter() - self.t0
            eta = el / max(done, 1) * (self.total - done)
            bar = "#" * (pct // 4)
            sys.stderr.write(f"\r[{bar:<25}] {pct:3d}%  {el:6.1f}s elapsed, {eta:6.1f}s left")
            sys.stderr.flush()

    def _notice(self, done: int) -> None:
        if self.told or done <= 0:
            return
        now = _time.perf_counter()
        if self.first is None:
            self.first = (now, done)
            return
        t1, d1 = self.first
        # an estimate from two seconds of steady running over at least 1 % of the run: two records a
        # compile apart (a native run's first chunk, then its build) say nothing about the rate
        if now - t1 < 2.0 or done - d1 < max(1, self.total // 100):
            return
        self.told = True
        el = now - self.t0
        eta = (now - t1) / (done - d1) * (self.total - done)
        if eta > self.LONG_RUN_S:
            sys.stderr.write(f"jointsim: this run will take about {eta / 60:.1f} min more "
                             f"({done} of {self.total} records after {el:.0f} s; --progress shows a bar)\n")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
