"""Physical blocks: mechanics with flanges, motors, harmonic drive and friction, springs, the
arm's rigid-body dynamics, the environment and sensors."""

from .environment import Baffle, ContactPlane, ForcePulse, InclinedObject
from .friction import Cubic, FrictionModel, LuGre, PaperBFriction, Stribeck, ViscousCoulomb
from .harmonic_drive import HarmonicDrive, TorsionalSpring
from .manipulator import Link, Manipulator, RigidArm
from .mechanics import Inertia, SpringDamperToGround
from .motor import BLDCMotor, TorqueLagMotor
from .sensors import Encoder, TorqueSensor

__all__ = [
    "BLDCMotor", "Baffle", "ContactPlane", "Cubic", "Encoder", "ForcePulse", "FrictionModel", "HarmonicDrive",
    "InclinedObject", "Inertia", "Link", "LuGre", "Manipulator", "PaperBFriction", "RigidArm",
    "SpringDamperToGround", "Stribeck", "TorqueLagMotor", "TorqueSensor", "TorsionalSpring", "ViscousCoulomb",
]
