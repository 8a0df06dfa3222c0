"""MSL Rotational.Examples.First, from acausal elements alone: a torque drives inertia1, an ideal
gear (ratio 10) couples it rigidly to inertia2, a spring to inertia3, a damper holds inertia2 to the
housing. Run: ``jointsim run examples/msl/first.py``."""

from jointsim.components.ports import Torque as TorqueQ
from jointsim.components.rotational import Damper, Fixed, IdealGear, Inertia, Spring, Torque
from jointsim.components.sources import Sine
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig


def build() -> Diagram:
    d = Diagram("first")
    for block in (Sine("sine", amplitude=10.0, frequency=5.0, quantity=TorqueQ), Torque("torque"),
                  Inertia("inertia1", J=0.1), IdealGear("idealGear", ratio=10.0), Inertia("inertia2", J=2.0),
                  Spring("spring", c=1e4), Inertia("inertia3", J=2.0), Damper("damper", d=10.0), Fixed("fixed")):
        d.add(block)
    d.connect("sine.y", "torque.tau")
    d.connect("torque.flange", "inertia1.flange_a")
    d.connect("inertia1.flange_b", "idealGear.flange_a")
    d.connect("idealGear.flange_b", "inertia2.flange_a")
    d.connect("inertia2.flange_b", "spring.flange_a")
    d.connect("spring.flange_b", "inertia3.flange_a")
    d.connect("inertia2.flange_b", "damper.flange_a")
    d.connect("damper.flange_b", "fixed.flange")
    d.run = RunConfig(t_end=1.0, step=1e-4)
    return d


# what `jointsim run examples/msl/first.py` plots: the variables MSL's example reads
EXPERIMENT = Experiment("msl_first", build, __doc__ or "", ("damper.phi_rel", "damper.w_rel", "inertia3.phi",
                                                           "inertia3.w"))
