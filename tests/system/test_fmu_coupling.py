"""Coupling of FMUs as the literature defines it (issue 17), against a plain master written here with
fmpy: set every input once, doStep, get. The loop is a speed PI with output limits (its limiter
relation changes only inside doStep) driving a drivetrain, both FMUs written in C
(fmus/c/reference_models.h)."""

import fmpy
import fmpy.fmi2
import numpy as np
import pytest
from fmpy.model_description import read_model_description
from jointsim.benchmarks.two_fmu_loop import diagram
from jointsim.fmus.reference_fmus import build_reference_fmu

T_END, T_STEP, W_REF = 1.0, 0.1, 10.0  # s, s, rad/s: the speed reference steps at 0.1 s


def reference(t: float) -> float:
    return W_REF if t >= T_STEP else 0.0


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("coupling")
    return build_reference_fmu("pi_limited", d), build_reference_fmu("drivetrain", d)


class Slave:
    """One FMU under the plain master: instantiate, set, doStep, get by variable name."""

    def __init__(self, path, name):
        md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def start(self, **inputs):
        self.set(**inputs)
        self.fmu.exitInitializationMode()

    def set(self, **values):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def get(self, name):
        return self.fmu.getReal([self.vr[name]])[0]


def plain_master(pi_path, drive_path, h, coupling):
    """Speeds w2 at every step. Gauss-Seidel steps the drivetrain (no feedthrough) first and gives
    the PI its new speed and the reference of the step's end; Jacobi gives both the values at t_k."""
    drive, pi = Slave(drive_path, "drive"), Slave(pi_path, "pi")
    drive.start(tau=0.0)
    w = drive.get("w2")
    pi.start(w_ref=reference(0.0), w=w)
    y = pi.get("y")
    speeds, torques = [w], [y]
    for k in range(round(T_END / h)):
        t = k * h
        if coupling == "jacobi":
            drive.set(tau=y)
            pi.set(w_ref=reference(t), w=w)
            drive.fmu.doStep(t, h)
            pi.fmu.doStep(t, h)
            w, y = drive.get("w2"), pi.get("y")
        else:
            drive.set(tau=y)
            drive.fmu.doStep(t, h)
            w = drive.get("w2")
            pi.set(w_ref=reference((k + 1) * h), w=w)
            pi.fmu.doStep(t, h)
            y = pi.get("y")
        speeds.append(w)
        torques.append(y)
    for s in (drive, pi):
        s.fmu.terminate()
        s.fmu.freeInstance()
    return np.array(speeds), np.array(torques)


def jointsim_loop(pi_path, drive_path, h, coupling):
    return diagram(pi_path, drive_path, T_STEP, W_REF).simulate(t_end=T_END, step=h, coupling=coupling)


@pytest.fixture(scope="module")
def exact(loop_fmus):
    """The coupled loop at a step 100x finer: what every master converges to."""
    speeds, _ = plain_master(*loop_fmus, 1e-5, "gauss-seidel")
    return speeds[::100]


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_coupling_error_is_the_plain_masters(loop_fmus, exact, coupling):
    h = 1e-3
    ours = jointsim_loop(*loop_fmus, h, coupling)
    speeds, torques = plain_master(*loop_fmus, h, coupling)
    inherent = np.max(np.abs(speeds - exact))
    error = np.max(np.abs(ours["drive.w2"] - exact))
    assert error <= (2.0 if coupling == "gauss-seidel" else 1.0) * inherent + 1e-12, (error, inherent)
    assert np.max(np.abs(ours["drive.w2"] - speeds)) < 1e-12  # the same algorithm, step for step
    # never a set -> get before doStep: the limiter's stale relation would give kp * 10 = 90 N.m
    assert np.max(np.abs(ours["pi.y"])) <= 12.0 + 1e-12
    assert np.max(np.abs(torques)) <= 12.0 + 1e-12


def test_gauss_seidel_beats_jacobi_on_the_loop(loop_fmus, exact):
    gs = np.max(np.abs(jointsim_loop(*loop_fmus, 1e-3, "gauss-seidel")["drive.w2"] - exact))
    jacobi = np.max(np.abs(jointsim_loop(*loop_fmus, 1e-3, "jacobi")["drive.w2"] - exact))
    assert gs < jacobi
