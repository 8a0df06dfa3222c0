"""Linearisation, loop margins, passivity, friction identification and reports."""

from .linearize import Linearization, OperatingPoint, linearize
from .margins import loop_margins, passivity

__all__ = ["Linearization", "OperatingPoint", "linearize", "loop_margins", "passivity"]
