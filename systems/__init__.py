"""Diagrams and how they run."""

from .diagram import Diagram
from .errors import DivergenceError, EndedEarlyWarning, SimulationEnded, SimulationError
from .results import Result

__all__ = ["Diagram", "DivergenceError", "EndedEarlyWarning", "Result", "SimulationEnded", "SimulationError"]
