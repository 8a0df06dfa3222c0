"""Physical blocks: mechanics with flanges (more in issue 3: motors, harmonic drive, arm)."""

from .mechanics import Inertia, SpringDamperToGround

__all__ = ["Inertia", "SpringDamperToGround"]
