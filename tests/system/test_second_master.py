"""Our FMUs and SSPs in a second, independent co-simulation master: libcosim of the Open Simulation
Platform (libcosimpy; it loads FMUs through the FMI Library, and SSPs with its own parser) (issue 17)."""

import warnings

import libcosimpy.CosimExecution as libcosim
import numpy as np
from jointsim.experiments import collision, rotor_pd
from jointsim.fmus.export import export_fmu
from jointsim.fmus.ssp import to_ssp
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

log_output_level(CosimLogLevel.ERROR)


def run_libcosim(execution, component, names, step, t_end, every=1):
    """Step a libcosim execution to ``t_end``; the values of ``names`` of ``component`` every ``every`` steps."""
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}[component]
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(slave_index=index)}
    values = []
    for k in range(int(round(t_end / step))):
        assert execution.step(), f"libcosim step {k} failed"
        if (k + 1) % every == 0:
            values.append(observer.last_real_values(slave_index=index, variable_references=[refs[n] for n in names]))
    return np.array(values), len(execution.slave_infos())


def test_an_exported_fmu_runs_bit_for_bit_in_libcosim(tmp_path):
    fmu = export_fmu(rotor_pd.build(), tmp_path / "rotor_pd.fmu", outputs=["plant.phi"])
    execution = libcosim.CosimExecution.from_step_size(step_size=1_000_000)  # 1 ms in ns
    execution.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu), instance_name="rotor"))
    theirs, _ = run_libcosim(execution, "rotor", ["plant.phi"], 1e-3, 2.0)
    ours = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    assert np.max(np.abs(theirs[:, 0] - ours["plant.phi"][1:])) < 1e-12


def test_the_rotor_ssp_runs_in_libcosim_with_its_step_hints(tmp_path):
    ssp = to_ssp(rotor_pd.build(), tmp_path / "rotor_pd.ssp")
    execution = libcosim.CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=100_000)  # 0.1 ms base
    theirs, n = run_libcosim(execution, "plant", ["plant.phi"], 1e-4, 2.0, every=10)
    ours = rotor_pd.build().simulate(t_end=2.0, output_step=1e-3)
    assert n == 3
    # libcosim's master steps every FMU from the others' last outputs (Jacobi): its coupling delay
    assert np.max(np.abs(theirs[:, 0] - ours["plant.phi"][1:])) < 0.01 * np.ptp(ours["plant.phi"])


def test_the_collision_ssp_runs_in_libcosim(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ssp = to_ssp(collision.build(), tmp_path / "collision.ssp")
        ours = collision.build().simulate(t_end=2.0, output_step=1e-3)
    execution = libcosim.CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=50_000)  # 50 us
    theirs, n = run_libcosim(execution, "arm", ["arm.q[0]"], 50e-6, 2.0, every=20)
    assert n == 47  # every block a component
    q0 = ours["arm.q"][1:, 0]
    assert np.max(np.abs(theirs[:, 0] - q0)) < 0.02 * np.ptp(q0)  # 1.1 % measured: coupling at 50 us
