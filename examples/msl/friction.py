"""MSL Rotational.Examples.Friction, from acausal elements alone: a torque (200 sin(100 t) for
t < 0.5 s) drives inertia3, a clutch couples it to inertia2, a spring-damper to a brake that
engages at 0.5 s and holds inertia1 with the train. The clutch slips, sticks and slips again.
Run: ``jointsim run examples/msl/friction.py``."""

from jointsim.components.basic import Product
from jointsim.components.ports import Torque as TorqueQ
from jointsim.components.rotational import Brake, Clutch, Inertia, SpringDamper, Torque
from jointsim.components.sources import Constant, Sine, Step
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig


def build() -> Diagram:
    d = Diagram("friction")
    for block in (Sine("sine", amplitude=200.0, frequency=100.0 / (2 * 3.141592653589793), quantity=TorqueQ),
                  Step("window", t_step=0.5, before=1.0, after=0.0), Product("drive", quantity=TorqueQ),
                  Torque("torque"), Inertia("inertia3", J=1.0, w_start=100.0),
                  Clutch("clutch", fn_max=160.0), Constant("pressed", 1.0),
                  Inertia("inertia2", J=0.05, w_start=90.0), SpringDamper("spring", c=160.0, d=1.0),
                  Brake("brake", fn_max=1600.0), Step("brake_on", t_step=0.5, before=0.0, after=1.0),
                  Inertia("inertia1", J=1.0, w_start=90.0)):
        d.add(block)
    d.connect("sine.y", "drive.u1")
    d.connect("window.y", "drive.u2")
    d.connect("drive.y", "torque.tau")
    d.connect("torque.flange", "inertia3.flange_a")
    d.connect("inertia3.flange_b", "clutch.flange_a")
    d.connect("pressed.y", "clutch.f_normalized")
    d.connect("clutch.flange_b", "inertia2.flange_a")
    d.connect("inertia2.flange_b", "spring.flange_a")
    d.connect("spring.flange_b", "brake.flange_a")
    d.connect("brake_on.y", "brake.f_normalized")
    d.connect("brake.flange_b", "inertia1.flange_a")
    d.run = RunConfig(t_end=3.0, step=1e-4)
    return d


# what `jointsim run examples/msl/friction.py` plots: the three speeds, the clutch slipping and
# sticking, and the brake taking the train
EXPERIMENT = Experiment("msl_friction", build, __doc__ or "", ("inertia3.w", "inertia2.w", "inertia1.w",
                                                              "clutch.w_rel", "clutch.mode", "brake.mode"))
