"""A model-exchange FMU integrated by jointsim over each communication step, with its state, time and
step events; FMI 2.0 and 3.0 calls (MODEL_EXCHANGE by version)."""

from __future__ import annotations

import ctypes
from typing import Any

import fmpy
import fmpy.fmi2
import fmpy.fmi3
import numpy as np
from jointsim.systems.errors import SimulationEnded, SimulationError
from jointsim.systems.integrators import INTEGRATORS

from .fmu_runtime import FMI2Runtime, FMI3Runtime, FMURuntime
from .fmu_variables import size_of, typed_groups


class _Derivatives:
    """A model-exchange FMU over one interval of length ``h`` as the Stepper systems.integrators steps:
    its derivatives, numerically (inputs held, as the diagram holds a black box's inputs)."""

    kinematic_pairs: list[tuple[int, int]] = []

    def __init__(self, fmu: ModelExchange, h: float) -> None:
        self.fmu, self.h = fmu, h

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None) -> Any:
        return self.fmu.derivatives(t, xc)

    def xc_of(self, X: Any) -> Any:
        return X


class ModelExchange(FMURuntime):
    """A model-exchange FMU integrated by jointsim: classical RK4 over each communication step (inputs
    held, as the diagram holds black-box inputs), with the three kinds of events of FMI 2.0 section
    3.1 / FMI 3.0 section 3.1: state events (an event indicator changes sign; located by bisection to
    1e-12 of the step), time events (the next event time the event iteration announces; the step ends
    there) and step events (CompletedIntegratorStep asks for event mode). Each event runs the event
    iteration until no discrete state needs an update; terminateSimulation ends the run cleanly
    (SimulationEnded). The subclasses name the version's calls."""

    EVENT_TOLERANCE = 1e-12  # relative to the step: the width of the bracket a state event is located in

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        """(more updates needed, terminate, next event time defined, next event time)."""
        raise NotImplementedError

    def get_derivatives(self) -> None:
        raise NotImplementedError

    def bind(self, functions: dict[str, Any]) -> None:
        self.bind_io(functions)  # the version's set/get (FMI2Runtime, FMI3Runtime); no doStep: jointsim integrates

    def after_initialization(self) -> None:
        md = self.block.md
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        self.z = np.zeros(self.nz)
        self.x_ptr = self.x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.dx_ptr = self.dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.z_ptr = self.z.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.next_time_event: float | None = None
        self.events = {"state": 0, "time": 0, "step": 0, "input": 0}
        # inputs of discrete variability may be set in event mode only (FMI 2.0 / 3.0 section 3.2)
        ins = self.block._in
        self.discrete_in = np.concatenate([np.full(size_of(v), v.variability == "discrete") for v in ins]) \
            if ins else np.zeros(0, bool)
        self.continuous_groups = typed_groups([v for v in ins if v.variability != "discrete"], self.fmi3)
        self.held_inputs: np.ndarray | None = None
        self.event_iteration()

    def event_iteration(self) -> None:
        """fmi2NewDiscreteStates until no new discrete states are needed, then continuous-time mode."""
        while True:
            needed, terminate, has_next, next_time = self.update_discrete_states()
            if terminate:
                raise SimulationEnded(f"{self.where} ended the simulation in an event")
            if not needed:
                break
        self.next_time_event = float(next_time) if has_next else None
        self.fmu.enterContinuousTimeMode()

    def event(self, kind: str) -> None:
        self.events[kind] += 1
        self.fmu.enterEventMode()
        self.event_iteration()

    def set_inputs(self, u: np.ndarray) -> None:
        """Inputs at a communication point: discrete ones that change are set in an event (enter event
        mode, set, event iteration), the continuous ones in continuous-time mode."""
        u = np.asarray(u, float)
        if not self.discrete_in.any():
            super().set_inputs(u)
            return
        held = self.held_inputs
        self.held_inputs = u.copy()
        if held is None or np.any(u[self.discrete_in] != held[self.discrete_in]):
            self.events["input"] += 1
            self.fmu.enterEventMode()
            self.set_typed(self.in_groups, u, "set inputs")
            self.event_iteration()
        elif self.continuous_groups:
            self.set_typed(self.continuous_groups, u[~self.discrete_in], "set inputs")

    def states(self) -> np.ndarray:
        self.fmu.getContinuousStates(self.x_ptr, self.nx)
        return self.x.copy()

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self.put(t, x)
        self.get_derivatives()
        return self.dx.copy()

    def put(self, t: float, x: np.ndarray) -> None:
        self.fmu.setTime(t)
        self.x[:] = x
        self.fmu.setContinuousStates(self.x_ptr, self.nx)

    def indicators(self) -> np.ndarray:
        if self.nz:
            self.fmu.getEventIndicators(self.z_ptr, self.nz)
        return self.z.copy()

    def rk4(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        """The states after h from x at t by the project's RK4 (systems.integrators), as a diagram steps."""
        return INTEGRATORS["rk4"].step(_Derivatives(self, h), t, x, x, None, {})

    @staticmethod
    def crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
        """An indicator changed sign (leaving zero, as after the event that put it there, is none)."""
        return bool(np.any((z0 * z1 < 0) | ((z0 != 0) & (z1 == 0))))

    def do_step(self, t: float, h: float) -> None:
        """Integrate from diagram time t over h, stopping at every event on the way."""
        try:
            self._integrate(self.t0 + t, self.t0 + t + h)
        except SimulationEnded:
            raise
        except SimulationError:
            raise
        except Exception as exc:  # fmpy raises on an Error status of any call
            self._check(int(getattr(exc, "status", 3)), "model exchange step")
            raise SimulationError(f"{self.where}: model exchange step from t = {t:.9g} s failed: {exc}") from None

    def _integrate(self, time: float, end: float) -> None:
        eps = 1e-13 * max(1.0, abs(end))
        while time < end - eps:
            stop = end
            timed = self.next_time_event is not None and time < self.next_time_event < end - eps
            if timed:
                stop = self.next_time_event  # type: ignore[assignment]
            x0, z0 = self.states(), self.indicators()
            dt = stop - time
            x1 = self.rk4(time, x0, dt)
            self.put(stop, x1)
            if self.nz and self.crossed(z0, self.indicators()):
                lo, hi = 0.0, 1.0
                while (hi - lo) > self.EVENT_TOLERANCE:
                    mid = (lo + hi) / 2
                    self.put(time + mid * dt, self.rk4(time, x0, mid * dt))
                    lo, hi = (lo, mid) if self.crossed(z0, self.indicators()) else (mid, hi)
                self.put(time + hi * dt, self.rk4(time, x0, hi * dt))  # just past the crossing
                time += hi * dt
                try:
                    self.event("state")
                except SimulationEnded:
                    self._ended(time, "in a state event")
                continue
            enter, terminate = self.fmu.completedIntegratorStep()
            time = stop
            if terminate:
                self._ended(time, "at the end of an integrator step")
            try:
                if enter:
                    self.event("step")
                elif self.next_time_event is not None and abs(time - self.next_time_event) <= eps:
                    self.event("time")
            except SimulationEnded:
                self._ended(time, "in an event")

    def _ended(self, time: float, how: str) -> None:
        """The FMU asked to end at FMU ``time``: the run ends there, with the outputs it reached (the
        interval up to it is kept)."""
        at = time - self.t0
        raise SimulationEnded(f"{self.where} ended the simulation {how} at t = {at:.9g} s", self.get_outputs(), at)


class FMI2ModelExchange(ModelExchange, FMI2Runtime):
    """FMI 2.0 model exchange: fmi2NewDiscreteStates, fmi2GetDerivatives."""

    slave_class = fmpy.fmi2.FMU2Model

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        needed, terminate, _, _, has_next, next_time = self.fmu.newDiscreteStates()
        return needed, terminate, has_next, next_time

    def get_derivatives(self) -> None:
        self.fmu.getDerivatives(self.dx_ptr, self.nx)


class FMI3ModelExchange(ModelExchange, FMI3Runtime):
    """FMI 3.0 model exchange: fmi3UpdateDiscreteStates, fmi3GetContinuousStateDerivatives."""

    slave_class = fmpy.fmi3.FMU3Model

    def update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        needed, terminate, _, _, has_next, next_time = self.fmu.updateDiscreteStates()
        return needed, terminate, has_next, next_time

    def get_derivatives(self) -> None:
        self.fmu.getContinuousStateDerivatives(self.dx_ptr, self.nx)


MODEL_EXCHANGE: dict[str, type[FMURuntime]] = {"2.0": FMI2ModelExchange, "3.0": FMI3ModelExchange}
