"""Baseline for the stepwise engine (issue 20): a vendor's PI speed controller and a drivetrain, two
co-simulation FMUs written in C (fmus/reference_fmus.py), closed around a step of the speed
reference, 4 s at 1 ms, Gauss-Seidel. ``plain_loop`` is what an engineer writes with fmpy alone:
instantiate both, then setReal / doStep / getReal per step; ``jointsim_loop`` is the same loop as
a diagram (FMUBlock x2 and a symbolic Step). Both give the same speeds to the last bit (the test
in tests/system/test_fmu_coupling.py)."""

from __future__ import annotations

import time
from pathlib import Path

import fmpy
import fmpy.fmi2
import numpy as np
from fmpy.model_description import read_model_description

T_END, H, T_STEP, W_REF = 4.0, 1e-3, 0.5, 10.0  # s, s, s, rad/s


def plain_loop(pi_path: Path, drive_path: Path, t_end: float = T_END, h: float = H) -> np.ndarray:
    """The drivetrain's speed at every step, by a hand-written fmpy master (extraction included)."""
    slaves = []
    for path, name in ((drive_path, "drive"), (pi_path, "pi")):
        md = read_model_description(str(path))
        fmu = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        slaves.append((fmu, {v.name: v.valueReference for v in md.modelVariables}))
    (drive, dv), (pi, pv) = slaves
    drive.setReal([dv["tau"]], [0.0])
    drive.exitInitializationMode()
    w = drive.getReal([dv["w2"]])[0]
    pi.setReal([pv["w_ref"], pv["w"]], [0.0, w])
    pi.exitInitializationMode()
    y = pi.getReal([pv["y"]])[0]
    speeds = [w]
    for k in range(round(t_end / h)):
        drive.setReal([dv["tau"]], [y])
        drive.doStep(k * h, h)
        w = drive.getReal([dv["w2"]])[0]
        pi.setReal([pv["w_ref"], pv["w"]], [W_REF if (k + 1) * h >= T_STEP else 0.0, w])
        pi.doStep(k * h, h)
        y = pi.getReal([pv["y"]])[0]
        speeds.append(w)
    for fmu, _ in slaves:
        fmu.terminate()
        fmu.freeInstance()
    return np.array(speeds)


def diagram(pi_path: Path, drive_path: Path, t_step: float = T_STEP, w_ref: float = W_REF):  # -> Diagram
    """The loop as a jointsim diagram: the speed reference steps from 0 to ``w_ref`` at ``t_step``."""
    from jointsim.components.ports import AngularVelocity
    from jointsim.components.sources import Step
    from jointsim.fmus import FMUBlock
    from jointsim.systems.diagram import Diagram

    d = Diagram("pi_drivetrain")
    d.add(FMUBlock("pi", pi_path))
    d.add(FMUBlock("drive", drive_path))
    d.add(Step("ref", t_step=t_step, before=0.0, after=w_ref, quantity=AngularVelocity))
    d.connect("ref.y", "pi.w_ref")
    d.connect("drive.w2", "pi.w")
    d.connect("pi.y", "drive.tau")
    return d


def compare(tmp: Path, tries: int = 5) -> dict[str, float]:
    """Best of ``tries`` interleaved runs of each (seconds), and the largest speed difference."""
    from jointsim.fmus.reference_fmus import build_reference_fmu

    pi, drive = build_reference_fmu("pi_limited", tmp), build_reference_fmu("drivetrain", tmp)
    d = diagram(pi, drive)
    ours = d.simulate(t_end=T_END, step=H)["drive.w2"]  # warm: the engine's plan, the C shim
    theirs = plain_loop(pi, drive)
    best = {"jointsim_s": np.inf, "plain_fmpy_s": np.inf}
    for _ in range(tries):
        t0 = time.perf_counter()
        d.simulate(t_end=T_END, step=H)
        best["jointsim_s"] = min(best["jointsim_s"], time.perf_counter() - t0)
        t0 = time.perf_counter()
        plain_loop(pi, drive)
        best["plain_fmpy_s"] = min(best["plain_fmpy_s"], time.perf_counter() - t0)
    best["max_speed_difference"] = float(np.max(np.abs(ours - theirs)))
    return best
