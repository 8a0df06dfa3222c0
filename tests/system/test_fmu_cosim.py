"""Co-simulation of FMUs written in plain C elsewhere (fmus/c/reference_*), built in the test run."""

import shutil
import zipfile

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.components.ports import Angle, Torque
from jointsim.components.sources import Step
from jointsim.fmus import FMUBlock, FMUError
from jointsim.fmus.reference_fmus import build_reference_fmu
from jointsim.systems import Diagram, DivergenceError, SimulationError
from jointsim.systems.diagram import UnitWarning
from jointsim.systems.run_config import RunConfig
from scipy.integrate import solve_ivp

J, C, K, KP, KD = 0.01, 0.02, 1.0, 2.0, 0.1


def loop(fmu_dir, version=2, units=True, **plant_params) -> Diagram:
    tag = f"fmi{version}{'' if units else '_nounits'}"
    d = Diagram("fmu_loop")
    d.add(FMUBlock("plant", fmu_dir / f"rotor_{tag}.fmu", **plant_params))
    d.add(FMUBlock("pd", fmu_dir / f"pd_{tag}.fmu"))
    d.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.connect("ref.y", "pd.ref")
    return d


def continuous_solution(t):
    def f(_, x):
        return [x[1], (KP * (1.0 - x[0]) - KD * x[1] - C * x[1] - K * x[0]) / J]

    return solve_ivp(f, [0, t[-1]], [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-12).y[0]


@pytest.mark.parametrize("version, units", [(2, True), (3, True), (2, False), (3, False)])
def test_fmu_loop_converges_first_order_to_the_continuous_solution(fmu_dir, version, units, quiet_units):
    errors = []
    steps = (4e-3, 2e-3, 1e-3)
    for h in steps:
        r = loop(fmu_dir, version, units).simulate(t_end=2.0, step=h, output_step=4e-3)
        errors.append(np.max(np.abs(r["plant.phi"] - continuous_solution(r.time))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.85) & (orders < 1.2)), (errors, orders)
    assert errors[-1] < 5e-3  # ZOH lag ~ h/2 at a 17 rad/s closed loop


def test_gauss_seidel_and_jacobi_both_converge(fmu_dir):
    a = loop(fmu_dir).simulate(t_end=1.0, step=1e-3, coupling="jacobi")
    b = loop(fmu_dir).simulate(t_end=1.0, step=1e-3, coupling="gauss-seidel")
    exact = continuous_solution(a.time)
    assert np.max(np.abs(a["plant.phi"] - exact)) < 1e-2
    assert np.max(np.abs(b["plant.phi"] - exact)) < 1e-2


def test_fmu_ports_units_feedthrough_and_parameters(fmu_dir):
    plant = FMUBlock("plant", fmu_dir / "rotor_fmi2.fmu")
    pd = FMUBlock("pd", fmu_dir / "pd_fmi3.fmu")
    assert plant.port("phi").unit == "rad" and plant.port("tau").unit == "N.m"
    assert plant.feedthrough() == set()
    assert pd.feedthrough() == {("ref", "tau"), ("phi", "tau"), ("w", "tau")}
    assert {p.name for p in plant.parameters} >= {"J", "c", "k"}
    stiff = loop(fmu_dir, k=4.0).simulate(t_end=3.0, step=1e-3)
    assert stiff["plant.phi"][-1] == pytest.approx(KP / (KP + 4.0), rel=1e-2)
    with pytest.raises(ModelError, match="no parameter 'kk' \\(did you mean 'k'\\?\\)"):
        FMUBlock("plant", fmu_dir / "rotor_fmi2.fmu", kk=1.0)


def test_fmu_unit_mismatch_names_both_ends_and_units(fmu_dir):
    d = Diagram("bad")
    d.add(FMUBlock("plant", fmu_dir / "rotor_fmi2.fmu"))
    d.add(FMUBlock("pd", fmu_dir / "pd_fmi2.fmu"))
    with pytest.raises(ModelError, match=r"unit mismatch: pd.w \[rad/s\] <- plant.phi \[rad\]"):
        d.connect("plant.phi", "pd.w")


def test_fmu_without_units_connects_with_a_warning_and_is_marked(fmu_dir):
    d = Diagram("nounits")
    d.add(FMUBlock("plant", fmu_dir / "rotor_fmi2_nounits.fmu"))
    d.add(FMUBlock("pd", fmu_dir / "pd_fmi2.fmu"))
    with pytest.warns(UnitWarning, match="declares no unit"):
        d.connect("plant.phi", "pd.phi")
    assert "unit unchecked" in d.connection_table()


def test_symbolic_plant_with_fmu_controller_matches_fmu_plant(fmu_dir):
    from jointsim.components.basic import Rotor

    d = Diagram("mixed")
    d.add(Rotor("plant", J=J, c=C, k=K))
    d.add(FMUBlock("pd", fmu_dir / "pd_fmi2.fmu"))
    d.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.connect("ref.y", "pd.ref")
    mixed = d.simulate(t_end=1.0, step=1e-3)
    pure = loop(fmu_dir).simulate(t_end=1.0, step=1e-3)
    assert mixed.info["engine"] == "stepwise"
    assert np.max(np.abs(mixed["plant.phi"] - pure["plant.phi"])) < 1e-6  # RK4 vs 50 RK4 substeps


def _rewrite(src, dst, drop=(), replace=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(d) for d in drop):
                continue
            data = zin.read(item)
            if replace and item.filename == "modelDescription.xml":
                data = replace(data.decode()).encode()
            zout.writestr(item, data)
    return dst


def test_fmu_file_errors_name_the_file(fmu_dir, tmp_path):
    with pytest.raises(FMUError, match="FMU file not found: .*missing.fmu"):
        FMUBlock("x", tmp_path / "missing.fmu")
    trunc = tmp_path / "truncated.fmu"
    trunc.write_bytes((fmu_dir / "rotor_fmi2.fmu").read_bytes()[:300])
    with pytest.raises(FMUError, match="truncated.fmu: not a readable zip archive"):
        FMUBlock("x", trunc)
    nobin = _rewrite(fmu_dir / "rotor_fmi2.fmu", tmp_path / "nobin.fmu", drop=("binaries/",))
    with pytest.raises(FMUError, match="nobin.fmu: no binary for this platform"):
        FMUBlock("x", nobin)
    # (model exchange runs since issue 17; an interface jointsim has no master for is refused)
    other = _rewrite(fmu_dir / "rotor_fmi2.fmu", tmp_path / "other.fmu",
                     replace=lambda x: x.replace("<CoSimulation", "<ScheduledExecution"))
    with pytest.raises(FMUError, match="other.fmu: neither a co-simulation nor a model-exchange interface"):
        FMUBlock("x", other)
    v1 = _rewrite(fmu_dir / "rotor_fmi2.fmu", tmp_path / "v1.fmu",
                  replace=lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    with pytest.raises(FMUError):
        FMUBlock("x", v1)


def test_guid_mismatch_is_reported_at_instantiation(tmp_path):
    path = build_reference_fmu("rotor", tmp_path, guid_in_xml="{00000000-0000-0000-0000-000000000000}")
    d = Diagram("guid")
    d.add(FMUBlock("plant", path))
    d.add(Step("tau", 0.0, 0.0, 1.0, quantity=Torque))
    d.connect("tau.y", "plant.tau")
    with pytest.raises(SimulationError, match="FMU plant .*instantiation failed.*GUID"):
        d.simulate(t_end=0.1, step=1e-3)


def test_fault_injection_error_stops_the_run_and_frees_every_fmu(fmu_dir, monkeypatch):
    import jointsim.fmus.fmu_runtime as fb
    freed = []
    original = fb.FMURuntime.free

    def tracking_free(self):
        freed.append(self.block.name)
        original(self)

    monkeypatch.setattr(fb.FMURuntime, "free", tracking_free)
    d = loop(fmu_dir, fail_at_step=120.0)
    with pytest.raises(SimulationError) as err:
        d.simulate(t_end=1.0, step=1e-3)
    msg = str(err.value)
    assert "FMU plant" in msg and "rotor_fmi2.fmu" in msg and "doStep returned Error" in msg
    assert "t = 0.12 s" in msg
    assert sorted(freed) == ["pd", "plant"]
    d = loop(fmu_dir, fatal_at_step=5.0)
    with pytest.raises(SimulationError, match="doStep returned Fatal"):
        d.simulate(t_end=1.0, step=1e-3)


def test_nan_outputs_stop_the_run_with_block_signal_time_and_partial_result(fmu_dir):
    d = loop(fmu_dir, nan_after=0.25)
    with pytest.raises(DivergenceError) as err:
        d.simulate(t_end=1.0, step=1e-3)
    msg = str(err.value)
    assert "plant.phi" in msg and "t = 0.25" in msg
    partial = err.value.result
    assert partial.partial and partial.time[-1] < 0.25 and np.all(np.isfinite(partial["plant.phi"]))


def test_extraction_leaves_no_temporary_folder(fmu_dir, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    loop(fmu_dir).simulate(t_end=0.01, step=1e-3)
    assert not any(p.name.startswith("jointsim_fmu_") for p in tmp_path.iterdir())
    _ = shutil


@pytest.mark.parametrize("version, units", [(2, True), (3, False)])
def test_fmu_alone_driven_by_a_step_matches_the_exact_response(fmu_dir, version, units, quiet_units):
    tag = f"fmi{version}{'' if units else '_nounits'}"
    d = Diagram("alone")
    d.add(FMUBlock("plant", fmu_dir / f"rotor_{tag}.fmu"))
    d.add(Step("tau", t_step=0.0, before=0.0, after=0.5, quantity=Torque))
    d.connect("tau.y", "plant.tau")
    r = d.simulate(t_end=1.0, step=1e-3)
    wn, zeta = np.sqrt(K / J), C / (2 * np.sqrt(K * J))
    wd = wn * np.sqrt(1 - zeta**2)
    t = r.time
    exact = 0.5 / K * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    assert np.max(np.abs(r["plant.phi"] - exact)) < 1e-9  # constant input: no coupling error


@pytest.mark.parametrize("version", [2, 3])
def test_run_parameters_reach_an_fmu_and_leave_its_block_unchanged(fmu_dir, version):
    """simulate(params=) sets an FMU's parameters at its initialisation, as building the block
    with them does (issue 16: run-time parameters are a context, also for black boxes)."""
    built = loop(fmu_dir, version, k=4.0).simulate(t_end=1.0, step=1e-3)
    d = loop(fmu_dir, version)
    ran = d.simulate(t_end=1.0, step=1e-3, params={"plant.k": 4.0})
    assert np.array_equal(ran["plant.phi"], built["plant.phi"])
    assert d.flatten().blocks["plant"].values["k"] == K  # the block keeps its own value
    with pytest.raises(ModelError, match="no parameter 'kk'"):
        d.simulate(t_end=0.1, step=1e-3, params={"plant.kk": 1.0})


@pytest.mark.parametrize("version", [2, 3])
def test_an_fmu_that_ends_the_simulation_ends_the_run_cleanly_there(fmu_dir, version):
    """FMI 2 fmi2Discard + fmi2Terminated / FMI 3 terminateSimulation: the run ends at that time with
    its result kept and a one-line reason (issue 17), instead of failing or stepping on."""
    from jointsim.systems import EndedEarlyWarning

    full = loop(fmu_dir, version).simulate(t_end=1.0, step=1e-3)
    with pytest.warns(EndedEarlyWarning, match="FMU plant .* ended the simulation"):
        ended = loop(fmu_dir, version, terminate_at=0.5).simulate(t_end=1.0, step=1e-3)
    assert not ended.partial and "t = 0.5 s" in ended.info["ended_early"]
    assert ended.time[-1] == pytest.approx(0.5)
    assert np.array_equal(ended["plant.phi"], full["plant.phi"][: len(ended.time)])


def test_after_a_dostep_error_the_fmu_is_freed_without_terminate(fmu_dir, monkeypatch):
    """FMI 2.0 state machine: after fmi2Error only fmi2FreeInstance (or fmi2Reset) is allowed."""
    import fmpy.fmi2

    terminated = []
    original = fmpy.fmi2.FMU2Slave.terminate
    monkeypatch.setattr(fmpy.fmi2.FMU2Slave, "terminate",
                        lambda self: terminated.append(self.instanceName) or original(self))
    with pytest.raises(SimulationError, match="doStep returned Error"):
        loop(fmu_dir, fail_at_step=120.0).simulate(t_end=1.0, step=1e-3)
    assert terminated == ["pd"]  # the healthy FMU is terminated, the failed one only freed


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmus_start_time_and_default_step_are_honoured(tmp_path, version):
    """DefaultExperiment startTime: diagram time t is FMU time startTime + t (the FMU's NaN fault at
    its own t = 5.25 s shows at diagram time 0.25 s); communication_step='default' steps it at its
    stepSize (1 ms) in a 0.1 ms diagram."""
    path = build_reference_fmu("rotor", tmp_path, fmi_version=version, start_time=5.0, name=f"late{version}")
    d = Diagram("late")
    d.add(FMUBlock("plant", path, communication_step="default", nan_after=5.25))
    d.add(Step("ref", 0.0, 0.0, 0.1, quantity=Torque))
    d.connect("ref.y", "plant.tau")
    assert d.plan(1e-4).rates["plant"].period == 10
    with pytest.raises(DivergenceError, match="t = 0.25"):
        d.simulate(t_end=1.0, step=1e-4)


@pytest.mark.parametrize("version", [2, 3])
def test_the_one_call_step_gives_what_the_three_calls_give(fmu_dir, version, monkeypatch):
    """set + doStep + get in one C call (fmus.cycle) is a shortcut, not another algorithm: the same
    bits, the same end of the run, the same errors as the three ctypes calls it replaces."""
    from jointsim.fmus import cycle
    from jointsim.systems import EndedEarlyWarning

    def runs():
        with pytest.warns(EndedEarlyWarning):
            ended = loop(fmu_dir, version, terminate_at=0.5).simulate(t_end=1.0, step=1e-3)
        with pytest.raises(SimulationError) as failed:
            loop(fmu_dir, version, fail_at_step=120.0).simulate(t_end=1.0, step=1e-3)
        return loop(fmu_dir, version).simulate(t_end=1.0, step=1e-3), ended, str(failed.value)

    rt = FMUBlock("plant", fmu_dir / f"rotor_fmi{version}.fmu").instantiate(1e-3, 1.0)
    try:
        assert rt.cycle_call is not None  # the shim is built on a machine with gcc
    finally:
        rt.free()
    one = runs()
    monkeypatch.setattr(cycle, "library", lambda: None)  # as on a machine without a compiler
    three = runs()
    for a, b in zip(one[:2], three[:2]):
        assert all(np.array_equal(a[n], b[n]) for n in a.signals)
    assert one[2] == three[2] and "doStep returned Error" in one[2]


def test_operating_points_of_an_fmu_loop_come_from_a_stepwise_run_each(fmu_dir):
    from jointsim.analysis.report import _states_at

    d = loop(fmu_dir)  # black boxes: no compiled engine, so no snapshots of one run
    d.run = RunConfig(step=1e-3)
    states = _states_at(d, [0.05, 0.1], native=False)
    for t in (0.05, 0.1):
        assert states[t] is not None and np.array_equal(states[t], d.simulate(t_end=t).final_state), t
