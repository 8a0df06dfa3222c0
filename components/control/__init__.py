"""Controllers: the FOC current loop and joint tracking (more in the paper issues)."""

from .foc import FOCCurrentController
from .joint_space import GravityCompensatedPD
from .joint_torque import JointTorquePD
from .tracking import RampTrackingPD

__all__ = ["FOCCurrentController", "GravityCompensatedPD", "JointTorquePD", "RampTrackingPD"]
