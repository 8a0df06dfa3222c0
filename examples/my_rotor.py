"""A diagram of your own, run from the command line: a rotor (inertia, spring, damper) under a PD
position controller sampled at 1 kHz, following a 1 rad step.

    jointsim run examples/my_rotor.py --t-end 1
    jointsim run examples/my_rotor.py:build --set pd.kp=5 --out out/kp5
    jointsim describe examples/my_rotor.py
    jointsim analyse examples/my_rotor.py
    jointsim export examples/my_rotor.py --out rotor.fmu
    jointsim sweep examples/my_rotor.py --grid pd.kp=1,2,5 --t-end 1
"""

from jointsim.components.basic import PDController, Rotor
from jointsim.components.ports import Angle
from jointsim.components.sources import Step
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig


def build() -> Diagram:
    """Rotor + sampled PD + step reference."""
    d = Diagram("my_rotor")
    d.add(Rotor("plant", J=0.01, c=0.02, k=1.0))
    d.add(PDController("pd", sample_period=1e-3, kp=2.0, kd=0.1))
    d.add(Step("ref", t_step=0.1, before=0.0, after=1.0, quantity=Angle))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.connect("ref.y", "pd.ref")
    d.run = RunConfig(t_end=2.0, step=1e-4)
    return d


# Optional: what `jointsim run` plots and which loop `jointsim analyse` opens. Without EXPERIMENT the
# commands use build() (found by name, or named as FILE.py:NAME) and plot the first signals.
EXPERIMENT = Experiment("my_rotor", build, __doc__ or "", main_signals=("ref.y", "plant.phi", "pd.tau"),
                        loops={"position": {"at": "plant.tau", "kind": "joint position"}})
