"""Never lose the user's data; trust nothing on disk (issue 27). Each case as a user meets it: the
command, what it says, and what is left on disk (the tests make their own folders and FMU variants)."""

from __future__ import annotations

import errno
import io
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import tracemalloc
import zipfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy.model_description import read_model_description
from jointsim.components.block import ModelError
from jointsim.experiments import rotor_pd
from jointsim.systems import codegen, outputs
from jointsim.systems.outputs import MARKER

from jointsim.cli import main

REPO = Path(__file__).resolve().parents[1]
RUN = ["run", "rotor_pd", "--t-end", "0.2"]
FMU_RUN = ["--t-end", "1", "--step", "1e-3"]


def _jointsim(*args: str, **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "jointsim", *args], capture_output=True, text=True, timeout=300,
                          **kwargs)  # type: ignore[call-overload]


def _variant(src: Path, dst: Path, edit) -> Path:
    """``src`` with its modelDescription.xml edited."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


# ---- 1. --out never deletes what jointsim did not write -------------------------------------------
def test_identify_into_the_folder_of_the_measurements_is_refused_and_keeps_them(tmp_path, capsys):
    lab = tmp_path / "lab"
    lab.mkdir()
    meas = lab / "meas.csv"
    meas.write_text("velocity[rad/s],torque[N.m]\n" + "".join(f"{v},{0.3 + 0.1 * v}\n" for v in (0.1, 0.2, 0.4, 0.8)))
    before = meas.read_bytes()
    assert main(["identify", str(meas), "--out", str(lab)]) == 2
    err = capsys.readouterr().err
    assert "holds files jointsim did not write (meas.csv)" in err and err.count("\n") == 1
    assert sorted(p.name for p in lab.iterdir()) == ["meas.csv"] and meas.read_bytes() == before


def test_run_into_the_folder_of_the_model_file_is_refused_and_keeps_it(tmp_path, capsys):
    proj = tmp_path / "proj"
    proj.mkdir()
    model = proj / "model.py"
    shutil.copy(REPO / "examples" / "my_rotor.py", model)
    assert main(["run", str(model), "--t-end", "0.2", "--out", str(proj)]) == 2
    assert "holds files jointsim did not write (model.py)" in capsys.readouterr().err
    assert model.read_bytes() == (REPO / "examples" / "my_rotor.py").read_bytes()
    assert main(["run", str(model), "--t-end", "0.2", "--out", str(proj / "out")]) == 0  # a folder inside is fine
    assert (proj / "out" / MARKER).exists() and model.exists()


def test_an_empty_folder_and_a_folder_jointsim_wrote_are_written(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    assert main(RUN + ["--out", str(out)]) == 0  # empty: taken
    assert main(RUN + ["--set", "pd.kp=3", "--out", str(out)]) == 0  # ours: replaced whole
    assert {"result.npz", "run.json", MARKER} <= {p.name for p in out.iterdir()}


# ---- 2. each streamed run's records are its own ----------------------------------------------------
def test_reusing_a_stream_folder_leaves_earlier_results_as_they_were(tmp_path):
    d = rotor_pd.build()
    r1 = d.simulate(t_end=1.0, stream_to=tmp_path / "rec")
    first = np.array(r1["plant.phi"])
    r2 = d.simulate(t_end=2.0, stream_to=tmp_path / "rec", params={"pd.kp": 5.0})
    r3 = d.simulate(t_end=0.1, stream_to=tmp_path / "rec")
    assert np.array_equal(r1["plant.phi"], first)  # was overwritten by r2 (0.4999 -> 0.8333), then cut by r3
    assert r2["plant.phi"][-1] != first[-1] and len(r3.time) < len(r1.time)
    assert np.array_equal(r2["plant.phi"], d.simulate(t_end=2.0, params={"pd.kp": 5.0})["plant.phi"])


# ---- 3. the native cache is checked before anything in it is loaded ---------------------------------
def _probe() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("cache_probe", [x], [ca.cos(x) * 3.0 + x])


EXPECTED = 3.0 * np.cos(0.5) + 0.5


PROBE = """
import casadi as ca
from jointsim.systems import codegen
x = ca.SX.sym("x")
fn, info = codegen.native(ca.Function("cache_probe", [x], [ca.cos(x) * 3.0 + x]))
print(info["cached"], repr(float(fn(0.5))))
"""


def _probe_run(cache: Path) -> tuple[bool, float, str]:
    """A new process loads the probe from ``cache`` (a library this process mapped must not be
    rewritten under it): (cached, value, stderr)."""
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "JOINTSIM_CACHE": str(cache)})
    assert proc.returncode == 0, proc.stderr  # a truncated entry crashed with SIGBUS (rc 135) before
    cached, value = proc.stdout.split()
    return cached == "True", float(value), proc.stderr


@pytest.mark.parametrize("damage", ["edited", "truncated", "empty", "digest missing"])
def test_a_damaged_cache_entry_is_rebuilt_with_a_notice(tmp_path, damage):
    cache = tmp_path / "cache"
    cached, value, _ = _probe_run(cache)
    assert not cached and value == pytest.approx(EXPECTED)
    so = next(cache.glob("js_cache_probe_*.so"))
    data = so.read_bytes()
    if damage == "edited":  # same size, other bytes: what a swapped-in library looks like
        so.write_bytes(data[:1000] + bytes(b ^ 0xFF for b in data[1000:1100]) + data[1100:])
    elif damage == "truncated":
        so.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        so.write_bytes(b"")
    else:
        so.with_name(so.name + ".sha256").unlink()
    cached, value, err = _probe_run(cache)
    assert not cached and value == pytest.approx(EXPECTED)
    assert "is not used" in err and "rebuilding it" in err and err.count("\n") == 1, err
    assert _probe_run(cache)[0]  # and trusted again


def test_a_cache_folder_others_can_write_is_refused_and_a_new_one_is_private(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    monkeypatch.setenv("JOINTSIM_CACHE", str(shared))
    with pytest.raises(codegen.NativeBuildError, match=r"writable by others \(mode 777\).*JOINTSIM_CACHE"):
        codegen.native(_probe())
    assert not list(shared.iterdir())  # nothing built or loaded there
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path / "mine"))
    old = os.umask(0o002)
    try:
        codegen.native(_probe())
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "mine").stat().st_mode) == 0o700
    for entry in (tmp_path / "mine").iterdir():
        assert stat.S_IMODE(entry.stat().st_mode) & 0o077 == 0, entry


def test_a_planted_library_in_the_cache_is_not_loaded(tmp_path):
    """A library others may write is not trusted even with a matching digest."""
    cache = tmp_path / "cache"
    _probe_run(cache)
    so = next(cache.glob("js_cache_probe_*.so"))
    os.chmod(so, 0o777)
    cached, value, err = _probe_run(cache)
    assert not cached and value == pytest.approx(EXPECTED) and "writable by others" in err
    assert stat.S_IMODE(so.stat().st_mode) & 0o022 == 0


# ---- 4. a failed rerun keeps the last good result -----------------------------------------------
def test_a_failed_rerun_keeps_the_previous_output_and_saves_its_partial_result_beside(fmu_dir, tmp_path, capsys):
    fmu = str(fmu_dir / "rotor_fmi2.fmu")
    good = tmp_path / "good"
    assert main(["run", fmu, *FMU_RUN, "--out", str(good)]) == 0
    before = {p.name: p.read_bytes() for p in good.iterdir()}
    capsys.readouterr()
    assert main(["run", fmu, "--set", "fmu.fail_at_step=100", *FMU_RUN, "--out", str(good)]) == 1
    err = capsys.readouterr().err
    assert f"partial result saved to {good / 'result.partial.npz'}" in err and "previous complete output" in err
    after = {p.name: p.read_bytes() for p in good.iterdir()}
    assert {k: v for k, v in after.items() if k != "result.partial.npz"} == before
    assert bool(np.load(good / "result.partial.npz")["partial"])
    assert main(["run", fmu, *FMU_RUN, "--out", str(good)]) == 0  # the next good run: one complete set again
    assert "result.partial.npz" not in {p.name for p in good.iterdir()}


# ---- 5. a symlink or a mount point as --out ------------------------------------------------------
def test_out_as_a_symlink_writes_into_its_target_and_keeps_the_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    for kp in ("2", "3"):
        assert main(RUN + ["--set", f"pd.kp={kp}", "--out", str(link)]) == 0
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert (real / "result.npz").exists() and (real / MARKER).exists()
    assert '"pd.kp=3"' in (real / "run.json").read_text()  # the second run's set


def test_out_on_a_mount_point_is_written_inside_it(tmp_path, monkeypatch):
    """A mount point cannot be renamed (EBUSY, after the whole run had been computed): its files are
    replaced inside it instead."""
    mount = tmp_path / "mnt"
    mount.mkdir()
    real_replace, real_ismount = os.replace, os.path.ismount

    def replace(src, dst):
        if Path(src) == mount or Path(dst) == mount:
            raise OSError(errno.EBUSY, "Device or resource busy")
        return real_replace(src, dst)

    monkeypatch.setattr(outputs.os, "replace", replace)
    monkeypatch.setattr(outputs.os.path, "ismount", lambda p: Path(p) == mount or real_ismount(p))
    assert main(RUN + ["--out", str(mount)]) == 0
    first = (mount / "result.csv").read_bytes()
    (mount / "stale.txt").write_text("from an earlier jointsim version of this output")
    assert main(RUN + ["--set", "pd.kp=3", "--out", str(mount)]) == 0
    names = {p.name for p in mount.iterdir()}
    assert "stale.txt" not in names and {"result.csv", "result.npz", MARKER} <= names
    assert not [n for n in names if n.startswith(".mnt.new-")] and (mount / "result.csv").read_bytes() != first


# ---- 6. concurrent commands ---------------------------------------------------------------------
def test_two_exports_to_one_path_give_a_valid_fmu(tmp_path):
    from jointsim.fmus.export import export_fmu

    path = tmp_path / "rotor.fmu"
    errors: list[BaseException] = []

    def export() -> None:
        try:
            export_fmu(rotor_pd.build(), path)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=export) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None  # was a Bad-CRC FMU: both wrote one .part file
    assert read_model_description(str(path)).modelName == "rotor_pd"
    assert [p.name for p in tmp_path.iterdir()] == ["rotor.fmu"]


def test_a_second_run_on_a_folder_is_refused_before_it_simulates(tmp_path, monkeypatch, capsys):
    import fcntl

    from jointsim.systems.diagram import Diagram

    ran: list[bool] = []
    monkeypatch.setattr(Diagram, "simulate", lambda *a, **k: ran.append(True))
    out = tmp_path / "out"
    fd = os.open(tmp_path / ".out.lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another run holds the folder
    try:
        assert main(RUN + ["--out", str(out)]) == 2
    finally:
        os.close(fd)
    assert "another jointsim run is writing this folder" in capsys.readouterr().err and not ran


# ---- 7. FMU faults inside this process -----------------------------------------------------------
def test_a_crashing_fmu_in_process_prints_one_line_naming_it(fmu_dir, tmp_path):
    proc = _jointsim("run", str(fmu_dir / "rotor_fmi2.fmu"), "--set", "fmu.crash_at_step=100", *FMU_RUN,
                     "--out", str(tmp_path / "out"))
    assert proc.returncode == -signal.SIGABRT, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "fatal" in ln]
    assert len(lines) == 1 and "SIGABRT in the code of FMU fmu (" in lines[0] and "--isolate" in lines[0], proc.stderr


def test_a_hung_fmu_in_process_ends_on_sigterm_with_a_line(fmu_dir, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "jointsim", "run", str(fmu_dir / "rotor_fmi2.fmu"), "--set",
                             "fmu.hang_at_step=100", *FMU_RUN, "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6)  # started and hung (it ran 10 minutes after SIGTERM before)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM and "after SIGTERM" in err and "--isolate" in err, err
    assert not (tmp_path / "out").exists()


def test_fmu_timeout_without_isolation_is_refused(fmu_dir, tmp_path, capsys):
    assert main(["run", str(fmu_dir / "rotor_fmi2.fmu"), "--fmu-timeout", "3", *FMU_RUN,
                 "--out", str(tmp_path / "o")]) == 2
    assert "--fmu-timeout needs --isolate" in capsys.readouterr().err and not (tmp_path / "o").exists()


# ---- 8. an imported FMU's bounds -----------------------------------------------------------------
def test_an_fmu_parameter_outside_its_declared_min_is_refused(fmu_dir, tmp_path, capsys):
    bounded = _variant(fmu_dir / "rotor_fmi2.fmu", tmp_path / "bounded.fmu",
                       lambda x: x.replace('<Real unit="kg.m2" start="0.01"', '<Real unit="kg.m2" min="0.001" '
                                           'start="0.01"', 1))
    assert 'min="0.001"' in zipfile.ZipFile(bounded).read("modelDescription.xml").decode()
    assert main(["run", str(bounded), "--set", "fmu.J=-1", *FMU_RUN, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "fmu.J" in err and "0.001" in err and not (tmp_path / "o").exists(), err
    assert main(["run", str(bounded), "--set", "fmu.J=0.02", *FMU_RUN, "--out", str(tmp_path / "o")]) == 0


# ---- 9. names and escaping -----------------------------------------------------------------------
def test_csv_headers_are_quoted_where_a_unit_holds_a_comma(tmp_path):
    import csv

    from jointsim.systems.results import Result

    r = Result(time=np.array([0.0, 1.0]), signals={"a.x": np.array([[1.0], [2.0]]), "b.y": np.array([[3.0], [4.0]])},
               units={"a.x": "N,m", "b.y": 'rad "q"'})
    r.write_csv(tmp_path / "r.csv")
    rows = list(csv.reader(io.StringIO((tmp_path / "r.csv").read_text())))
    assert rows[0] == ["time[s]", "a.x[N,m]", 'b.y[rad "q"]'] and rows[2] == ["1", "2", "4"]


def test_a_model_name_with_quotes_gives_valid_xml(tmp_path):
    from jointsim.fmus.export import export_fmu

    path = export_fmu(rotor_pd.build(), tmp_path / "v2.fmu", model_name='rotor "v2" <&>')
    assert read_model_description(str(path)).modelName == 'rotor "v2" <&>'


def test_a_huge_fmu_variable_name_is_refused_before_the_run(fmu_dir, tmp_path, capsys):
    long = "x" * 100_000
    fmu = _variant(fmu_dir / "rotor_fmi2.fmu", tmp_path / "long.fmu", lambda x: x.replace('name="phi"',
                                                                                         f'name="{long}"', 1))
    assert main(["run", str(fmu), *FMU_RUN, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "variable name of 100,000 characters" in err and err.count("\n") == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["inf", "nan", "0"])
def test_a_non_finite_output_step_is_one_line(tmp_path, capsys, value):
    assert main(RUN + ["--output-step", value, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "output_step must be a positive number of seconds" in err and err.count("\n") == 1


# ---- 10. work without bounds ----------------------------------------------------------------------
def test_a_sweep_of_a_million_runs_is_refused_before_any_starts(tmp_path, capsys):
    started = time.perf_counter()
    assert main(["sweep", "rotor_pd", "--samples", "1000000", "--vary", "pd.kp=uniform(1,3)",
                 "--out", str(tmp_path / "o")]) == 2
    assert "1,000,000 runs is more than the 100,000" in capsys.readouterr().err
    assert time.perf_counter() - started < 10 and not (tmp_path / "o").exists()


def test_a_scheduler_that_never_answers_is_an_error_in_bounded_time():
    from jointsim.analysis.sweep import connect

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)  # accepts the connection, never answers the handshake
    try:
        started = time.perf_counter()
        with pytest.raises(ModelError, match=r"cannot connect \(no answer within 2 s\)"):
            connect(f"tcp://127.0.0.1:{server.getsockname()[1]}", timeout=2.0)
        assert time.perf_counter() - started < 10  # hung over 75 s before
    finally:
        server.close()


def test_reading_a_large_measurement_file_stays_small(tmp_path):
    from jointsim.analysis.friction_id import read_csv

    rng = np.random.default_rng(1)
    v = (rng.uniform(0.01, 1.5, 100_000) * rng.choice([-1.0, 1.0], 100_000)).tolist()
    path = tmp_path / "big.csv"
    path.write_text("joint,velocity[rad/s],torque[N.m]\n" + "".join(
        f"{1 + i % 4},{x!r},{float(np.copysign(0.4 + 0.2 * abs(x), x))!r}\n" for i, x in enumerate(v)))
    tracemalloc.start()
    try:
        points = read_csv(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(points) == 100_000 and points[5].velocity == v[5]
    assert peak / len(points) < 300, f"{peak / len(points):.0f} bytes per measurement"  # ~850 before (text, rows)


def test_scratch_folders_of_killed_runs_are_cleaned_by_the_next_run(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".out.records-{dead.pid}-abc123"
    live = tmp_path / ".out.records-1-def456"  # pid 1 runs: a concurrent run's folder stays
    for folder in (stale, live):
        folder.mkdir()
        (folder / "states.npy").write_bytes(b"x" * 1000)
    assert main(RUN + ["--out", str(tmp_path / "out")]) == 0
    assert not stale.exists() and live.exists()
