"""Linearisation, loop margins, passivity, friction identification and reports."""

from .linearize import Linearization, linearize
from .margins import loop_margins, passivity

__all__ = ["Linearization", "linearize", "loop_margins", "passivity"]
