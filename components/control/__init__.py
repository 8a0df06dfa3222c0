"""Controllers: the FOC current loop (more in the paper issues: impedance schemes, VDC, ...)."""

from .foc import FOCCurrentController

__all__ = ["FOCCurrentController"]
