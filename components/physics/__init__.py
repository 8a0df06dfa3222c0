"""Physical blocks: motors, the drive's friction and the joint spring, the
arm's rigid-body dynamics, the environment and sensors."""

from .environment import Baffle, ContactPlane, ForcePulse, InclinedObject
from .friction import Cubic, FrictionModel, LuGre, PaperBFriction, Stribeck, ViscousCoulomb
from .harmonic_drive import DriveFriction, JointSpring
from .manipulator import Link, Manipulator, RigidArm
from .motor import BLDCMotor, TorqueLagMotor
from .sensors import Encoder, TorqueSensor

__all__ = [
    "BLDCMotor", "Baffle", "ContactPlane", "Cubic", "DriveFriction", "Encoder", "ForcePulse", "FrictionModel",
    "InclinedObject", "JointSpring", "Link", "LuGre", "Manipulator", "PaperBFriction", "RigidArm",
    "Stribeck", "TorqueLagMotor", "TorqueSensor", "ViscousCoulomb",
]
