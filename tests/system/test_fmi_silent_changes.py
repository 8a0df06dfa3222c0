"""FMI and SSP: nothing changes a result silently (issue 29). Each case on FMUs the tests build."""

from __future__ import annotations

import warnings

import fmpy
import numpy as np
import pytest
from jointsim.fmus import FMUBlock
from jointsim.fmus.reference_fmus import build_reference_fmu
from jointsim.systems import Diagram

from jointsim.cli import main


@pytest.fixture(scope="module")
def ending(tmp_path_factory):
    out = tmp_path_factory.mktemp("ending")
    return {v: build_reference_fmu("rotor", out, fmi_version=v) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_step_an_fmu_completes_before_ending_the_run_is_recorded(ending, version, coupling):
    """Like Reference Stair: the step 0.5 -> 0.501 s completes, then the FMU asks to end (FMI 3
    terminateSimulation with OK, FMI 2 Discard + fmi2Terminated + lastSuccessfulTime 0.501 s). The last
    record is that step's end with its outputs, as fmpy has it (it was the sample before)."""
    params = {"end_after": 0.5005, "phi0": 0.3}
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[version], input_defaults=True, **params))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3, coupling=coupling)
    ref = fmpy.simulate_fmu(str(ending[version]), stop_time=1.0, output_interval=1e-3, start_values=params,
                            output=["phi"])
    assert r.time[-1] == pytest.approx(0.501) and ref["time"][-1] == pytest.approx(0.501)
    assert len(r.time) == len(ref["time"]) == 502  # 0 .. 0.501 s: the completed step's sample is there
    # fmpy's communication steps are differences of its times (round-off in the last bit of h)
    assert np.allclose(np.ravel(r["fmu.phi"]), ref["phi"], rtol=0, atol=1e-12) and float(r["fmu.phi"][-1]) != 0.3
    assert "after completing the step to t = 0.501 s" in r.info["ended_early"]


def test_an_end_between_two_records_is_recorded_at_its_time(ending):
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[2], input_defaults=True, end_after=0.5005, phi0=0.3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3, output_step=1e-2)
    assert list(np.round(r.time[-3:], 9)) == [0.49, 0.5, 0.501]


def test_an_fmu_refused_step_still_ends_before_it(ending):
    """terminate_at: a step beyond that time is refused (not taken): the run ends at its start."""
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[2], input_defaults=True, terminate_at=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3)
    assert r.time[-1] == pytest.approx(0.5) and "in the step from t = 0.5 s" in r.info["ended_early"]


def test_the_cli_takes_the_run_from_the_fmus_default_experiment(ending, tmp_path, capsys):
    assert main(["run", str(ending[2]), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "t_end 2 s, step 0.001 s from the FMU's DefaultExperiment" in err
    data = np.load(tmp_path / "o" / "result.npz")
    assert data["time"][-1] == pytest.approx(2.0) and data["time"][1] == pytest.approx(1e-3)
    assert main(["run", str(ending[2]), "--t-end", "0.5", "--out", str(tmp_path / "p")]) == 0
    assert "step 0.001 s from the FMU's DefaultExperiment" in capsys.readouterr().err
    assert np.load(tmp_path / "p" / "result.npz")["time"][-1] == pytest.approx(0.5)
