"""A tiny example system: a rotor plant (inertia, spring, damper) under a PD position controller
sampled at 1 kHz, following a step reference. Base step 0.1 ms: the plant is integrated at 10 kHz,
the controller holds its torque between samples (zero-order hold)."""

from __future__ import annotations

from typing import Any

from jointsim.components.basic import PDController, Rotor
from jointsim.components.ports import Angle
from jointsim.components.sources import Step
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

DEFAULTS = {"t_end": 2.0, "step": 1e-4}
MAIN_SIGNALS = ["ref.y", "plant.phi", "pd.tau"]
LOOPS = {"position": {"at": "plant.tau", "kind": "joint position"}}


def build(**overrides: Any) -> Diagram:
    """Rotor + sampled PD + step reference; ``overrides`` are 'block.param' -> value."""
    d = Diagram("rotor_pd")
    d.add(Rotor("plant", J=0.01, c=0.02, k=1.0))
    d.add(PDController("pd", sample_period=1e-3, kp=2.0, kd=0.1))
    d.add(Step("ref", t_step=0.1, before=0.0, after=1.0, quantity=Angle))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.connect("ref.y", "pd.ref")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    return d


EXPERIMENT = Experiment("rotor_pd", build, __doc__ or "", tuple(MAIN_SIGNALS), loops=LOOPS,
                        tracking={"plant.phi": "ref.y"})
