"""Diagrams and how they run."""

from .diagram import Diagram
from .errors import DivergenceError, SimulationError
from .results import Result

__all__ = ["Diagram", "DivergenceError", "Result", "SimulationError"]
