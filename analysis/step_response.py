"""Step-response metrics of a tracking signal against its reference, for sweeps and reports:
overshoot, settling time, steady error and RMS tracking error. A response that has not settled has
no overshoot, settling time or steady error (NaN, with ``settled = 0`` and the reason), rather
than figures read off its last sample."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .steady import steady_state

METRICS = ("overshoot_pct", "settling_time_s", "steady_error", "rms_error", "settled")


@dataclass(frozen=True)
class StepResponse:
    """How ``y`` follows a step of its reference ``r``, in the convention of MATLAB's stepinfo: against
    the level y settles at (units of y, except where named)."""

    overshoot_pct: float  # peak beyond the settled level, in % of the settled change (NaN: not settled)
    settling_time_s: float  # from the step until y stays within ``band`` of its settled level (NaN: never)
    steady_error: float  # final reference minus the settled level (NaN: not settled)
    rms_error: float  # sqrt of the time mean of (r - y)^2 from the step on (defined for any run)
    settled: bool
    note: str  # why a figure is NaN ('' when all are defined)

    def columns(self, signal: str) -> dict[str, float]:
        """The sweep-table columns, ``SIGNAL.overshoot_pct`` etc.; ``settled`` as 0/1."""
        return {f"{signal}.{k}": (int(v) if isinstance(v, bool) else float(v))
                for k, v in asdict(self).items() if k != "note"}


def step_response(t: np.ndarray, y: np.ndarray, r: np.ndarray, band: float = 0.02,
                  window: float = 0.1) -> StepResponse:
    """Metrics of ``y`` tracking ``r`` (same samples). The step is the first change of ``r`` (time 0
    when r never changes). ``y`` is settled when it stays within ``band`` (a fraction of its change
    since the step) of its final level over at least the last ``window`` fraction of the time after
    the step, with no trend there (analysis.steady); otherwise only the RMS error is given."""
    t, y, r = (np.asarray(a, float).reshape(-1) for a in (t, y, r))
    if not (len(t) == len(y) == len(r)) or len(t) < 3:
        raise ValueError(f"step_response: t, y and r need the same length >= 3 (got {len(t)}, {len(y)}, {len(r)})")
    changed = np.flatnonzero(np.abs(r - r[0]) > 1e-12 * max(1.0, abs(r[0])))
    k0 = int(changed[0]) if changed.size else 0
    ts, ys, rs = t[k0:], y[k0:], r[k0:]
    span = float(ts[-1] - ts[0])
    nan = math.nan
    if span <= 0 or not np.all(np.isfinite(ys)):
        return StepResponse(nan, nan, nan, nan, False, "no finite response after the step")
    rms = math.sqrt(float(np.trapezoid((rs - ys) ** 2, ts)) / span)
    tail = ts >= ts[-1] - window * span
    change = float(np.mean(ys[tail])) - float(ys[0])
    if abs(change) < 1e-12 * max(1.0, float(np.max(np.abs(ys)))):
        return StepResponse(nan, nan, nan, rms, False, "y does not move after the step")
    level = steady_state(ts, ys, float(ts[0]), rel_band=0.0, abs_band=band * abs(change),
                         min_window=window * span)
    if not level.settled:
        return StepResponse(nan, nan, nan, rms, False, f"not settled: {level.reason}")
    final = level.last  # the mean of the final window: the level y has reached
    size = final - float(ys[0])
    overshoot = max(0.0, float(np.max(np.sign(size) * (ys - final)))) / abs(size) * 100.0
    return StepResponse(overshoot, level.since_s - float(ts[0]), float(r[-1]) - final, rms, True, "")
