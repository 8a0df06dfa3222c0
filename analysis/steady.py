"""Steady values that check themselves: a value is reported as steady only after the signal has
stayed inside a band around its final level for long enough and shows no trend there. A run that
never settles reports ``settled: false``, its drift rate and why, and no steady value."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Steady:
    """The settled level of one signal over a window, and the evidence for it."""

    value: float  # mean over [since, end] when settled; NaN otherwise
    settled: bool
    since_s: float  # from this time on the signal stays inside the band (NaN: never)
    band: float  # half-width of the band around the final level [signal unit]
    ripple: float  # peak-to-peak over the final ``min_window`` (what is sustained) [signal unit]
    drift_per_s: float  # slope of a straight line fitted over the judged part [signal unit / s]
    last: float  # mean of the final ``min_window`` (the level judged against), whatever its state
    reason: str  # why it is not settled ('' when it is)

    def __bool__(self) -> bool:
        return self.settled

    def as_json(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {"value": num(self.value), "settled": self.settled, "since_s": num(self.since_s),
                "band": num(self.band), "ripple": num(self.ripple), "drift_per_s": num(self.drift_per_s),
                "last": num(self.last), "reason": self.reason}


def steady_state(t: np.ndarray, y: np.ndarray, start: float, end: float | None = None, rel_band: float = 0.05,
                 abs_band: float = 0.0, min_window: float = 0.5) -> Steady:
    """Judge whether ``y`` settles within [start, end].

    The level is the mean of the last ``min_window`` seconds; the band is
    max(rel_band |level|, abs_band). The signal is settled when it stays inside the band from some
    time ``since`` on, at least ``min_window`` before ``end``, and the straight line fitted over
    [since, end] moves by less than half the band over that span (no trend)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    end = float(t[-1]) if end is None else float(end)
    inside = (t >= start) & (t <= end)
    nan = math.nan
    if inside.sum() < 3:
        return Steady(nan, False, nan, nan, nan, nan, nan, f"no samples in [{start:g}, {end:g}] s")
    tw, yw = t[inside], y[inside]
    if not np.all(np.isfinite(yw)):
        bad = float(tw[np.flatnonzero(~np.isfinite(yw))[0]])
        return Steady(nan, False, nan, nan, nan, nan, nan, f"not finite from t = {bad:.4g} s")
    if tw[-1] - tw[0] < min_window:
        return Steady(nan, False, nan, nan, float(np.ptp(yw)), nan, float(yw[-1]),
                      f"window {tw[-1] - tw[0]:.3g} s is shorter than the {min_window:g} s needed")
    tail = tw >= tw[-1] - min_window
    level = float(np.mean(yw[tail]))
    band = max(rel_band * abs(level), abs_band)
    outside = np.flatnonzero(np.abs(yw - level) > band)
    first = outside[-1] + 1 if outside.size else 0
    since = float(tw[first]) if first < len(tw) else nan
    judged = slice(first, None) if math.isfinite(since) and tw[-1] - since >= min_window else tail
    drift = _slope(tw[judged], yw[judged])
    span = float(tw[judged][-1] - tw[judged][0])
    ripple = float(np.ptp(yw[tail]))
    if not math.isfinite(since) or tw[-1] - since < min_window:
        when = float(tw[outside[-1]])
        return Steady(nan, False, nan, band, ripple, drift, level,
                      f"outside +-{band:.3g} of {level:.4g} until t = {when:.4g} s (needs {min_window:g} s inside "
                      f"before {end:g} s); drift {drift:+.3g}/s")
    if abs(drift) * span > 0.5 * band:
        later = _flat_from(tw, yw, first, min_window, 0.25 * band / span)
        if later is None:
            return Steady(nan, False, since, band, ripple, drift, level,
                          f"drifting {drift:+.3g}/s ({abs(drift) * span:.3g} over {span:.3g} s, band +-{band:.3g})")
        # an approach inside the band, then flat: settled from there on
        since, judged, drift = float(tw[later]), slice(later, None), _slope(tw[later:], yw[later:])
    return Steady(float(np.mean(yw[judged])), True, since, band, ripple, drift, level, "")


def _flat_from(t: np.ndarray, y: np.ndarray, first: int, min_window: float, rate: float) -> int | None:
    """The earliest index after ``first`` from which the fitted slope of every tail is below ``rate``
    (the rate that would leave a quarter of the band over the whole in-band span, so a slow creep
    stays a creep however short its tail), at least ``min_window`` before the end; None if none is."""
    n = len(t)
    # suffix sums of 1, t, y, t^2, t y give every tail's least-squares slope at once
    sums = [np.cumsum(a[::-1])[::-1] for a in (np.ones(n), t, y, t * t, t * y)]
    k, st, sy, stt, sty = (s[first:] for s in sums)
    var = stt - st * st / k
    slope = np.where(var > 0, (sty - st * sy / k) / np.where(var > 0, var, 1.0), 0.0)
    long_enough = t[-1] - t[first:] >= min_window
    steep = np.flatnonzero(long_enough & (np.abs(slope) > rate))
    start = steep[-1] + 1 if steep.size else 0  # every later tail flat too: a ringing signal's lucky phase is not
    return int(first + start) if start < len(long_enough) and long_enough[start] else None


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    if len(t) < 2 or np.ptp(t) == 0:
        return 0.0
    tc = t - t.mean()
    return float(tc @ (y - y.mean()) / (tc @ tc))
