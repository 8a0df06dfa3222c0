"""The jointsim command as a user runs it."""

import json
import subprocess
import sys

import pytest

from jointsim import bench
from jointsim.cli import main


def test_list_names_the_example_system(capsys):
    assert main(["list"]) == 0
    assert "rotor_pd" in capsys.readouterr().out


def test_run_writes_results_figure_and_summary(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "rotor_pd", "--set", "plant.phi0=10[deg]", "--t-end", "1", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".jointsim-output", "diagram.svg", "metrics.json", "result.csv", "result.npz", "run.json",
                     "signals.png"]  # the marker: a folder jointsim may replace
    step = json.loads((out / "metrics.json").read_text())["step_response"]["plant.phi"]  # rotor_pd tracks ref.y
    assert step["reference"] == "ref.y" and step["plant.phi.rms_error"] > 0
    assert step["plant.phi.settled"] == 0 and step["plant.phi.settling_time_s"] is None  # 1 s: still ringing
    assert step["note"].startswith("not settled")
    assert (out / "signals.png").read_bytes()[:4] == b"\x89PNG"
    first = (out / "result.csv").read_text().splitlines()[1].split(",")
    assert float(first[1]) == pytest.approx(0.17453292519943295)  # 10 deg in rad
    assert json.loads((out / "run.json").read_text())["info"]["engine"] == "compiled"


@pytest.mark.parametrize("args, message", [
    (["run", "rotor_pdd"], "unknown system 'rotor_pdd' (did you mean 'rotor_pd'?)"),
    (["run", "rotor_pd", "--set", "plant.J=-1"], "parameter plant.J [kg.m2]: must be > 0"),
    (["run", "rotor_pd", "--set", "plant.J=abc"], "value 'abc' is not a number"),
    (["run", "rotor_pd", "--set", "plant.J=1[N]"], "unit [N] does not convert to the parameter's unit [kg.m2]"),
    (["run", "rotor_pd", "--set", "plant.Jx=1"], "has no parameter 'Jx' (did you mean 'J'?)"),
    (["run", "rotor_pd", "--set", "plant"], "expected block.param=value"),
    (["run", "rotor_pd", "--t-end", "0"], "t_end must be a positive number"),
    (["run", "rotor_pd", "--step", "0.01"], "larger than the fastest sample period"),
])
def test_bad_input_exit_code_2_one_line_no_files(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_bench_core_prints_json_figures():
    proc = subprocess.run([sys.executable, "-m", "jointsim", "bench", "core", "--quick", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr  # 1: a speed target missed on this machine (printed, not tested)
    figures = json.loads(proc.stdout)
    for n in (10, 100):
        assert figures[f"chain{n}.compiled_over_stepwise"]["value"] > 1
    assert figures["fmu_step.ours_us"]["value"] > 0
    for name in ("fmu_step.ours_over_raw_ctypes", "two_fmu_loop.jointsim_over_plain"):
        assert isinstance(figures[name]["met"], bool) and figures[name]["target"] > 0
    assert figures["two_fmu_loop.max_speed_difference"]["value"] == 0.0  # the same bits as the plain loop
    missed = [k for k, f in figures.items() if not f.get("met", True)]
    assert (proc.returncode == 1) == bool(missed)


@pytest.mark.slow  # a minute of collision runs: `pytest -m slow` (the gate's logic: tests/unit/test_bench_figures.py)
def test_bench_flagship_reports_every_issue_9_target():
    proc = subprocess.run([sys.executable, "-m", "jointsim", "bench", "flagship", "--quick", "--json"],
                          capture_output=True, text=True, timeout=600)
    figures = json.loads(proc.stdout)
    targets = {k: v for k, v in figures.items() if "target" in v}
    assert "target" not in figures["collision.realtime_factor"]  # withdrawn (issue 33); the figure is still reported
    assert set(targets) >= {"collision.realtime_tab4_deviation",
                            "collision.cold_start_s", "collision.compiled_over_stepwise", "analyse.collision_s",
                            "baseline.compiled_over_solve_ivp", "collision.joints_elements_over_causal"}
    lower_is_better = {"collision.cold_start_s", "analyse.collision_s", "baseline.max_torque_difference_nm",
                       "memory.growth_10x_longer"}
    for name, fig in targets.items():
        if name in ("collision.realtime_tab4_deviation", "collision.joints_elements_over_causal"):
            assert fig["met"] == (fig["value"] <= fig["target"]), name  # at most the target
            continue
        if name == "command.collision_marginal_realtime":  # met only when above it and not doubtful
            assert not fig["met"] or fig["value"] >= fig["target"]
            continue
        better = fig["value"] < fig["target"] if name in lower_is_better else fig["value"] >= fig["target"]
        assert fig["met"] == better, name
    # the real-time configuration's accuracy is measured (contact forces of a 12 s run against RK4 at half
    # the step), and the configuration reported is the fastest that passes, if any does
    gate = figures["collision.realtime_tab4_deviation"]
    assert gate["value"] >= 0 and gate["target"] >= 0.05
    passed = {k for k, f in figures.items() if k.endswith(".accuracy_passed") and f["value"] == 1.0}
    assert len([k for k in figures if k.endswith(".accuracy_passed")]) == len(bench.REALTIME_CANDIDATES)
    shifts = {k: f["value"] for k, f in figures.items() if k.endswith(".gain_margin_shift_db")}
    assert len(shifts) == len(bench.REALTIME_CANDIDATES) and abs(shifts["collision_heun.gain_margin_shift_db"]) < 1.0
    assert gate["met"] == bool(passed)
    assert figures["collision_rk4.realtime_factor"]["value"] > 0
    assert proc.returncode == (0 if all(f["met"] for f in targets.values()) else 1)  # exits 1 while one is missed
    assert figures["baseline.max_torque_difference_nm"]["value"] < 1e-3  # the baseline integrates the same loop


def test_bench_arms_reports_the_urdf_arms_dynamics_beside_the_4_dof():
    """Issue 35 item 5: the forward dynamics per evaluation of the paper's arm (DH and as a URDF) and of
    real robots' URDFs (example-robot-data, a test dependency), and the growth of the model with n."""
    from jointsim import bench

    figures = bench.run_arms(quick=True)
    assert figures["arms.4dof_dh_relative_to_4dof_dh"]["value"] == 1.0
    for label in ("4dof_urdf", "ur5", "xarm7"):
        assert figures[f"arms.{label}_forward_dynamics_us"]["value"] > 0
    assert "6 joints" in figures["arms.ur5_forward_dynamics_us"]["unit"]
    assert 1.5 < figures["arms.instruction_growth_exponent"]["value"] < 3.0


def test_bench_without_a_name_reports_every_group_and_fails_on_any_missed_target(monkeypatch, capsys):
    from jointsim import bench

    def group(prefix: str, met: bool):
        return lambda quick=False: {f"{prefix}.figure": {"value": 1.0, "target": 2.0, "unit": "x", "met": met},
                                    f"{prefix}.info": {"value": 3.0, "unit": "s"}}

    monkeypatch.setattr(bench, "run_core", group("core", True))
    monkeypatch.setattr(bench, "run_flagship", group("flagship", True))
    monkeypatch.setattr(bench, "run_sweep_scaling", group("sweep", False))
    monkeypatch.setattr(bench, "run_acausal", group("acausal", True))
    monkeypatch.setattr(bench, "run_arms", group("arms", True))
    assert main(["bench", "--json"]) == 1  # the sweep group missed its target
    figures = json.loads(capsys.readouterr().out)
    assert {k.split(".")[0] for k in figures} == {"core", "flagship", "sweep", "acausal", "arms"}
    assert main(["bench", "flagship"]) == 0
    out = capsys.readouterr().out
    assert "flagship.figure" in out and "target 2, met: True" in out and "sweep" not in out  # 4 digits, not repr


def test_systems_with_long_runs_default_to_generated_c(tmp_path, monkeypatch):
    from jointsim.experiments import registry
    from jointsim.systems import codegen

    if codegen.compiler() is None:
        pytest.skip("needs a C compiler")
    import dataclasses
    import importlib

    module = importlib.import_module(registry.SYSTEMS["rotor_pd"])

    def native_of(*flags: str) -> bool:
        out = tmp_path / "_".join(flags or ("default",))
        assert main(["run", "rotor_pd", "--t-end", "0.1", "--out", str(out), *flags]) == 0
        return json.loads((out / "run.json").read_text())["info"]["native"]

    assert not native_of() and native_of("--native")
    # as collision and z_sine_baffle declare
    monkeypatch.setattr(module, "EXPERIMENT", dataclasses.replace(module.EXPERIMENT, native=True))
    assert native_of() and not native_of("--no-native")
    assert registry.load("collision").uses_native() is True


def test_a_large_run_writes_binary_results_and_csv_on_request(tmp_path, monkeypatch, capsys):
    """Issue 20: text for every record cost more than the run; above CSV_AUTO_BYTES only result.npz."""
    import numpy as np
    from jointsim.analysis import run_files

    monkeypatch.setattr(run_files, "CSV_AUTO_BYTES", 1000.0)
    assert main(["run", "rotor_pd", "--t-end", "1", "--out", str(tmp_path / "big")]) == 0
    assert not (tmp_path / "big" / "result.csv").exists()
    assert "result.csv not written (about 0 MB of text)" in capsys.readouterr().err
    assert len(np.load(tmp_path / "big" / "result.npz")["time"]) == 1001  # every record at the default 1 ms output step
    assert main(["run", "rotor_pd", "--t-end", "1", "--csv", "--out", str(tmp_path / "asked")]) == 0
    assert len((tmp_path / "asked" / "result.csv").read_text().splitlines()) == 1002
