"""Controllers: the FOC current loop and joint tracking (more in the paper issues)."""

from .foc import FOCCurrentController
from .tracking import RampTrackingPD

__all__ = ["FOCCurrentController", "RampTrackingPD"]
