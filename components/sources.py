"""Signal sources: each has one output ``y`` (with an optional quantity/unit) and no inputs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from .block import Block, ModelError, Parameter, SymDict
from .ports import Dimensionless, Quantity


class Source(Block):
    """Base of the sources: output ``y`` of the given quantity and size."""

    def __init__(self, name: str, quantity: Quantity | None = Dimensionless, size: int = 1,
                 **params: Any) -> None:
        self.quantity, self.size = quantity, size
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_output("y", self.quantity, self.size)


class Constant(Source):
    """y = value."""

    parameters = (Parameter("value", 0.0, "(of y)", "the constant output"),)

    def __init__(self, name: str, value: float | Sequence[float] = 0.0,
                 quantity: Quantity | None = Dimensionless) -> None:
        arr = np.atleast_1d(np.asarray(value, float))
        self.parameters = (Parameter("value", tuple(arr) if arr.size > 1 else float(arr[0]),
                                     "(of y)", "the constant output"),)
        super().__init__(name, quantity, arr.size, value=value)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": p["value"]}


class Step(Source):
    """y = before for t < t_step, after from t_step on."""

    parameters = (
        Parameter("t_step", 0.0, "s", "time of the step", lower=0.0),
        Parameter("before", 0.0, "(of y)"),
        Parameter("after", 1.0, "(of y)"),
    )

    def __init__(self, name: str, t_step: float = 0.0, before: float = 0.0, after: float = 1.0,
                 quantity: Quantity | None = Dimensionless) -> None:
        super().__init__(name, quantity, t_step=t_step, before=before, after=after)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": ca.if_else(t >= p["t_step"], p["after"], p["before"])}


class Ramp(Source):
    """y = offset + slope * max(t - t_start, 0)."""

    parameters = (
        Parameter("slope", 1.0, "(of y)/s"),
        Parameter("t_start", 0.0, "s", lower=0.0),
        Parameter("offset", 0.0, "(of y)"),
    )

    def __init__(self, name: str, slope: float = 1.0, t_start: float = 0.0, offset: float = 0.0,
                 quantity: Quantity | None = Dimensionless) -> None:
        super().__init__(name, quantity, slope=slope, t_start=t_start, offset=offset)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": p["offset"] + p["slope"] * ca.fmax(t - p["t_start"], 0)}


class Sine(Source):
    """y = offset + amplitude sin(2 pi f t + phase)."""

    parameters = (
        Parameter("amplitude", 1.0, "(of y)"),
        Parameter("frequency", 1.0, "Hz", lower=0.0),
        Parameter("phase", 0.0, "rad"),
        Parameter("offset", 0.0, "(of y)"),
    )

    def __init__(self, name: str, amplitude: float = 1.0, frequency: float = 1.0,
                 phase: float = 0.0, offset: float = 0.0,
                 quantity: Quantity | None = Dimensionless) -> None:
        super().__init__(name, quantity, amplitude=amplitude, frequency=frequency, phase=phase,
                         offset=offset)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"y": p["offset"] + p["amplitude"] * ca.sin(2 * np.pi * p["frequency"] * t + p["phase"])}


class Chirp(Source):
    """Variable-frequency sine (paper B 6.2): frequency sweeps linearly from f0 to f1 over
    [0, duration], y = offset + amplitude sin(2 pi (f0 t + (f1 - f0) t^2 / (2 duration)))."""

    parameters = (
        Parameter("amplitude", 1.0, "(of y)"),
        Parameter("f0", 0.1, "Hz", lower=0.0),
        Parameter("f1", 1.0, "Hz", lower=0.0),
        Parameter("duration", 10.0, "s", positive=True),
        Parameter("offset", 0.0, "(of y)"),
    )

    def __init__(self, name: str, amplitude: float = 1.0, f0: float = 0.1, f1: float = 1.0,
                 duration: float = 10.0, offset: float = 0.0,
                 quantity: Quantity | None = Dimensionless) -> None:
        super().__init__(name, quantity, amplitude=amplitude, f0=f0, f1=f1, duration=duration,
                         offset=offset)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        tc = ca.fmin(t, p["duration"])
        phase = 2 * np.pi * (p["f0"] * tc + (p["f1"] - p["f0"]) * tc**2 / (2 * p["duration"]))
        # beyond the sweep: continue at f1 with a continuous phase
        phase = phase + 2 * np.pi * p["f1"] * ca.fmax(t - p["duration"], 0)
        return {"y": p["offset"] + p["amplitude"] * ca.sin(phase)}


class Table(Source):
    """y interpolated linearly in a table (times strictly increasing); held beyond its ends."""

    def __init__(self, name: str, times: Sequence[float], values: Sequence[float],
                 quantity: Quantity | None = Dimensionless) -> None:
        tt = np.asarray(times, float)
        vv = np.asarray(values, float)
        if tt.ndim != 1 or tt.size < 2 or vv.shape != tt.shape:
            raise ModelError(f"block {name}: Table needs 1-D times and values of equal length >= 2, "
                             f"got {tt.shape} and {vv.shape}")
        if np.any(np.diff(tt) <= 0) or not np.all(np.isfinite(tt)) or not np.all(np.isfinite(vv)):
            raise ModelError(f"block {name}: Table times must be finite and strictly increasing")
        self.parameters = (Parameter("values", tuple(vv), "(of y)", "table values"),)
        self.times = tt
        super().__init__(name, quantity, values=tuple(vv))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        tt, v = self.times, p["values"]
        y = v[0]
        for i in range(len(tt) - 1):  # piecewise-linear, exact at the knots
            seg = v[i] + (v[i + 1] - v[i]) * (t - tt[i]) / (tt[i + 1] - tt[i])
            y = ca.if_else(t >= tt[i], seg, y)
        return {"y": ca.if_else(t >= tt[-1], v[-1], y)}


class VectorRamp(Block):
    """A vector reference moving at constant speed from ``start`` to ``end`` over
    [t_start, t_start + duration], holding before and after; outputs y and its rate dy."""

    def __init__(self, name: str, start: Sequence[float], end: Sequence[float], t_start: float = 0.0,
                 duration: float = 1.0, quantity: Quantity | None = None,
                 rate_quantity: Quantity | None = None) -> None:
        n = len(start)
        if len(end) != n:
            raise ModelError(f"block {name}: start and end must have the same size")
        self.n, self.quantity, self.rate_quantity = n, quantity, rate_quantity
        self.parameters = (
            Parameter("start", tuple(map(float, start)), "(of y)", "value before t_start"),
            Parameter("end", tuple(map(float, end)), "(of y)", "value after the ramp"),
            Parameter("t_start", float(t_start), "s", "start of the motion", lower=0.0),
            Parameter("duration", float(duration), "s", "duration of the motion", positive=True),
        )
        super().__init__(name)

    def declare(self) -> None:
        self.add_output("y", self.quantity, size=self.n)
        self.add_output("dy", self.rate_quantity, size=self.n)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        s = ca.fmin(ca.fmax((t - p["t_start"]) / p["duration"], 0), 1)
        moving = ca.logic_and(t >= p["t_start"], t < p["t_start"] + p["duration"])
        rate = (p["end"] - p["start"]) / p["duration"]
        return {"y": p["start"] + s * (p["end"] - p["start"]), "dy": ca.if_else(moving, rate, 0 * rate)}


class Trajectory(Block):
    """A reference with its analytic rates: outputs y, dy, ddy in the quantities given (``n``
    elements each, or scalars)."""

    n: int | None = None
    q: Quantity | None = None
    qd: Quantity | None = None
    qdd: Quantity | None = None

    def declare(self) -> None:
        self.add_output("y", self.q, size=self.n)
        self.add_output("dy", self.qd, size=self.n)
        self.add_output("ddy", self.qdd, size=self.n)


class ChirpTrajectory(Trajectory):
    """A variable-frequency sine trajectory with its analytic rates (paper B 6.2):
    y = A sin(phi(t)), phi = 2 pi (f0 t + (f1 - f0) t^2 / (2 T)) for t <= T, outputs y, dy, ddy."""

    parameters = (
        Parameter("amplitude", 0.5, "(of y)"),
        Parameter("f0", 0.1, "Hz", lower=0.0),
        Parameter("f1", 1.0, "Hz", lower=0.0),
        Parameter("duration", 20.0, "s", positive=True),
    )

    def __init__(self, name: str, quantity: Quantity | None = None, rate: Quantity | None = None,
                 accel: Quantity | None = None, **params: Any) -> None:
        self.q, self.qd, self.qdd = quantity, rate, accel
        super().__init__(name, **params)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        T, f0, f1, A = p["duration"], p["f0"], p["f1"], p["amplitude"]
        tc = ca.fmin(t, T)
        phi = 2 * np.pi * (f0 * tc + (f1 - f0) * tc**2 / (2 * T)) + 2 * np.pi * f1 * ca.fmax(t - T, 0)
        w = 2 * np.pi * ca.if_else(t < T, f0 + (f1 - f0) * t / T, f1)
        dw = ca.if_else(t < T, 2 * np.pi * (f1 - f0) / T, 0)
        return {"y": A * ca.sin(phi), "dy": A * w * ca.cos(phi), "ddy": A * (dw * ca.cos(phi) - w**2 * ca.sin(phi))}
