"""Piecewise smooth task-space trajectories: a list of waypoints reached by quintic (minimum-jerk)
segments, with analytic rates and accelerations (continuous position, velocity, acceleration)."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .block import ModelError, Parameter, SymDict
from .ports import Quantity
from .sources import Trajectory


class Waypoints(Trajectory):
    """y(t) through ``points`` (one row per waypoint) at ``times``; holds after the last."""

    def __init__(self, name: str, times: Sequence[float], points: Sequence[Sequence[float]],
                 quantity: Quantity | None = None, rate: Quantity | None = None,
                 accel: Quantity | None = None) -> None:
        tt, pp = np.asarray(times, float), np.asarray(points, float)
        if tt.ndim != 1 or pp.ndim != 2 or len(tt) != len(pp) or len(tt) < 2 or np.any(np.diff(tt) <= 0):
            raise ModelError(f"block {name}: Waypoints needs increasing times and one point row per time")
        self.times, self.n = tt, pp.shape[1]
        self.q, self.qd, self.qdd = quantity, rate, accel
        self.parameters = (Parameter("points", pp.tolist(), "(of y)", "waypoints, one row per time"),)
        super().__init__(name)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        # the segment's start, step, start time and duration are selected first and the quintic blend
        # evaluated once (not once per segment and then selected: a sixth of the operations)
        P, times = p["points"], self.times
        start, delta = P[0, :].T, (P[1, :] - P[0, :]).T
        t0, T = ca.SX(times[0]), ca.SX(times[1] - times[0])
        for i in range(1, len(times) - 1):
            after = t >= times[i]
            start = ca.if_else(after, P[i, :].T, start)
            delta = ca.if_else(after, (P[i + 1, :] - P[i, :]).T, delta)
            t0 = ca.if_else(after, times[i], t0)
            T = ca.if_else(after, times[i + 1] - times[i], T)
        s = ca.fmin(ca.fmax((t - t0) / T, 0), 1)
        moving = ca.logic_and(t >= times[0], t < times[-1])
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        dblend = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddblend = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return {"y": start + blend * delta, "dy": ca.if_else(moving, dblend * delta, 0 * delta),
                "ddy": ca.if_else(moving, ddblend * delta, 0 * delta)}


class VectorSine(Trajectory):
    """y = center + amplitude * direction * sin(2 pi f t), with rates (continuous)."""

    def __init__(self, name: str, center: Sequence[float], direction: Sequence[float], amplitude: float,
                 frequency: float, quantity: Quantity | None = None, rate: Quantity | None = None,
                 accel: Quantity | None = None) -> None:
        self.n = len(center)
        self.q, self.qd, self.qdd = quantity, rate, accel
        self.parameters = (
            Parameter("center", tuple(map(float, center)), "(of y)"),
            Parameter("direction", tuple(map(float, direction)), "1"),
            Parameter("amplitude", float(amplitude), "(of y)", lower=0.0),
            Parameter("frequency", float(frequency), "Hz", positive=True),
        )
        super().__init__(name)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        w = 2 * np.pi * p["frequency"]
        a = p["amplitude"] * p["direction"]
        return {"y": p["center"] + a * ca.sin(w * t), "dy": a * w * ca.cos(w * t), "ddy": -a * w**2 * ca.sin(w * t)}
