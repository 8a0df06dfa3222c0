"""A user's own diagram file run from the CLI: ``jointsim run|describe|analyse|export|sweep FILE.py[:NAME]``,
the example in examples/ and the errors a first file hits."""

import csv
import json
import shutil
import textwrap
from pathlib import Path

import pytest

from jointsim.cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my_rotor.py"

PLAIN = '''
from jointsim.components.basic import PDController, Rotor
from jointsim.systems.diagram import Diagram
from jointsim.systems.run_config import RunConfig


def build():
    """Rotor and PD, no reference: a free decay from the spring's rest."""
    d = Diagram("mine")
    d.add(Rotor("plant", J=0.02, c=0.05, k=2.0, phi0=0.3))
    d.add(PDController("pd", sample_period=1e-3, kp=1.0, kd=0.1))
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    d.run = RunConfig(t_end=0.5, step=1e-4)
    return d


def not_a_diagram():
    return 42
'''


@pytest.fixture()
def user_file(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(textwrap.dedent(PLAIN))
    return path


def test_run_a_plain_build_function_with_sets(user_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", f"{user_file}:build", "--set", "pd.kp=3", "--out", str(out)]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["system"] == f"{user_file}:build" and run["rerun"]["sets"] == ["pd.kp=3"]
    assert {p.name for p in out.iterdir()} >= {"result.csv", "result.npz", "signals.png", "diagram.svg"}
    assert "records to t = 0.5 s" in capsys.readouterr().out  # the file's own scenario


def test_analysing_a_file_without_loops_says_how_to_declare_them(user_file, tmp_path, capsys):
    assert main(["analyse", str(user_file), "--out", str(tmp_path / "a")]) == 2
    assert "declares no loops to analyse (in the file: EXPERIMENT = Experiment(" in capsys.readouterr().err


def test_describe_and_export_a_user_file(user_file, tmp_path, capsys):
    assert main(["describe", str(user_file)]) == 0
    assert "--set pd.kp=1" in capsys.readouterr().out
    fmu = tmp_path / "mine.fmu"
    assert main(["export", str(user_file), "--out", str(fmu)]) == 0
    assert fmu.stat().st_size > 1000


def test_the_example_runs_analyses_and_sweeps_with_step_metrics(tmp_path, monkeypatch, capsys):
    example = tmp_path / "my_rotor.py"
    shutil.copy(EXAMPLE, example)
    monkeypatch.chdir(tmp_path)  # a relative path, as in the README
    assert main(["analyse", "my_rotor.py", "--out", "a"]) == 0
    assert "position" in json.loads((tmp_path / "a" / "margins.json").read_text())["loops"]
    assert main(["sweep", "my_rotor.py", "--grid", "pd.kp=2,8", "--track", "plant.phi=ref.y", "--t-end", "3",
                 "--workers", "1", "--metric", "plant.phi.overshoot_pct", "--out", "s"]) == 0
    rows = [{k.rpartition("[")[0] if k.endswith("]") else k: v for k, v in row.items()}  # header units off
            for row in csv.DictReader(open(tmp_path / "s" / "sweep.csv"))]
    header = (tmp_path / "s" / "sweep.csv").read_text().splitlines()[0]
    assert "plant.phi.overshoot_pct[%]" in header and "plant.phi.settled[1]" in header
    over = {r["pd.kp"]: float(r["plant.phi.overshoot_pct"]) for r in rows}
    assert all(r["plant.phi.settled"] == "1" for r in rows) and over["8"] > over["2"] > 0


def test_an_unknown_metric_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", str(EXAMPLE), "--grid", "pd.kp=2,8", "--metric", "plant.phi.overshoot",
                 "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--metric plant.phi.overshoot:" in err and "--track SIGNAL=REFERENCE" in err and not out.exists()
    assert main(["sweep", str(EXAMPLE), "--grid", "pd.kp=2", "--track", "plant.phi=ref.z",
                 "--workers", "1", "--out", str(out)]) == 2
    assert "ref" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("target, message", [
    ("{f}:biuld", "no 'biuld' (did you mean 'build'?)"),
    ("{f}:not_a_diagram", "not_a_diagram() returned a int, not a Diagram"),
    ("{d}/absent.py", "no such diagram file"),
])
def test_user_file_errors_say_what_to_do(user_file, tmp_path, capsys, target, message):
    target = target.format(f=user_file, d=tmp_path)
    assert main(["run", target, "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
