"""Why a run stopped: the errors both engines raise, carrying the partial result."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .results import Result


class SimulationError(RuntimeError):
    """A run could not continue; ``result`` holds the partial data recorded up to the stop."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result


class DivergenceError(SimulationError):
    """A signal or state became NaN/inf or left its declared physical bound."""


class SimulationEnded(Exception):
    """A black box ended the simulation itself (an FMU's fmi2Terminated / terminateSimulation): not a
    failure; the engine ends the run there and keeps what it recorded. ``outputs``: the block's
    outputs after a step it completed before asking to end (FMI 3 terminateSimulation with OK, FMI 2
    Discard with lastSuccessfulTime at the step's end), up to diagram time ``until`` [s]; None when
    the step was not taken."""

    def __init__(self, message: str, outputs: Any = None, until: float | None = None) -> None:
        super().__init__(message)
        self.outputs, self.until = outputs, until


class EndedEarlyWarning(UserWarning):
    """A run ended before t_end because a block ended it (``Result.info["ended_early"]`` says why)."""
