"""Faults a user meets on a real machine (issue 18): each case reproduced, with what the run reports
and what is left on disk."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import casadi as ca
import pytest
from jointsim.systems import codegen


def small_function() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("fault_probe", [x], [ca.sin(x) * 2.0 + x])


def test_native_build_never_renames_across_filesystems(tmp_path, monkeypatch):
    """[Errno 18] Invalid cross-device link: the library was built in /tmp (a tmpfs) and renamed into
    the cache on another filesystem. Now it is built inside the cache folder."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("JOINTSIM_CACHE", str(cache))
    real_replace = os.replace

    def replace(src, dst):  # a rename out of the cache folder is what crosses filesystems
        if cache not in Path(src).parents:
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        return real_replace(src, dst)

    monkeypatch.setattr(codegen.os, "replace", replace)
    fn, info = codegen.native(small_function())
    assert not info["cached"] and float(fn(0.5)) == pytest.approx(2 * 0.479425538604203 + 0.5)
    assert not [p for p in cache.iterdir() if p.name.startswith(".build-")]  # no build folder left


@pytest.mark.parametrize("compiler, message", [
    ("false", r"native code: .*false failed building fault_probe"),
    (None, r"native code needs a C compiler"),
])
def test_a_missing_or_failing_compiler_is_one_line_with_the_way_out(tmp_path, monkeypatch, compiler, message):
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "compiler", lambda: "/bin/false" if compiler else None)
    with pytest.raises(codegen.NativeBuildError, match=message) as err:
        codegen.native(small_function())
    assert "\n" not in str(err.value) and "run without --native" in str(err.value)


def _bomb(path: Path, members: int, size: int) -> Path:
    """A zip whose central directory claims ``members`` members of ``size`` bytes of zeros (the data
    are 1 MiB each, so the file is written in no time; the headers are what a checker must read)."""
    import struct
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for i in range(members):
            zf.writestr(f"resources/zeros{i}.bin", bytes(1024**2))
    data = bytearray(path.read_bytes())
    at = data.find(b"PK\x01\x02")
    while at >= 0:  # central directory entries: uncompressed size at offset 24
        struct.pack_into("<I", data, at + 24, size)
        at = data.find(b"PK\x01\x02", at + 4)
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("members, size", [(1, 2 * 1024**3), (4, 500 * 1024**2)])
def test_zip_bombs_are_refused_from_their_headers_before_any_decompression(tmp_path, members, size):
    """One 2 GiB member took 4.5-7 s to refuse (the CRC check ran first); 4 x 500 MiB were accepted
    and extracted on every run."""
    import time

    from jointsim.fmus.archive import ArchiveError, check_archive

    bomb = _bomb(tmp_path / "bomb.fmu", members, size)
    started = time.perf_counter()
    with pytest.raises(ArchiveError, match="zip bomb|over the .* byte limit"):
        check_archive(bomb)
    assert time.perf_counter() - started < 0.5


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


RUN = ["run", "rotor_pd", "--t-end", "0.2"]


def test_the_output_folder_is_replaced_whole_and_a_failed_write_keeps_the_old_set(tmp_path, monkeypatch, capsys):
    from jointsim import cli

    out = tmp_path / "out"
    assert cli.main(RUN + ["--out", str(out)]) == 0
    (out / "result.partial.npz").write_bytes(b"stale")  # from an older, failed run
    old = _files(out)
    assert cli.main(RUN + ["--set", "pd.kp=3", "--out", str(out)]) == 0
    new = _files(out)
    assert "result.partial.npz" not in new and new["result.csv"] != old["result.csv"]
    before = _files(out)

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    from jointsim.analysis import run_files

    monkeypatch.setattr(run_files, "plot_result", full_disk)  # the figure is written after the csv and npz
    assert cli.main(RUN + ["--set", "pd.kp=4", "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert _files(out) == before  # the complete previous set, not a new csv beside an old npz
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]  # no staging folder left


def test_two_runs_on_one_folder_do_not_mix(tmp_path, capsys):
    import fcntl
    import os

    from jointsim import cli

    out = tmp_path / "out"
    fd = os.open(tmp_path / ".out.lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another run is writing
    try:
        assert cli.main(RUN + ["--out", str(out)]) == 2
        assert "another jointsim run is writing this folder" in capsys.readouterr().err
        assert not out.exists()
    finally:
        os.close(fd)


def test_results_follow_the_umask_and_a_file_as_out_is_refused_before_the_run(tmp_path, capsys):
    import os
    import stat

    from jointsim import cli

    old = os.umask(0o022)
    try:
        assert cli.main(RUN + ["--out", str(tmp_path / "out")]) == 0
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "out").iterdir()}
    assert set(modes.values()) == {0o644}, modes  # colleagues can read them (was 0600)
    target = tmp_path / "a_file"
    target.write_text("keep")
    assert cli.main(["run", "rotor_pd", "--out", str(target)]) == 2
    assert "is a file; give a folder" in capsys.readouterr().err and target.read_text() == "keep"


def test_a_sweep_whose_every_run_fails_exits_2(tmp_path, capsys):
    from jointsim import cli

    code = cli.main(["sweep", "rotor_pd", "--grid", "pd.kp=20000,30000", "--t-end", "0.5", "--workers", "1",
                     "--out", str(tmp_path / "sweep")])
    err = capsys.readouterr().err
    assert code == 2 and "every run of the sweep failed; the first: " in err and "diverged" in err
    names = sorted(p.name for p in (tmp_path / "sweep").iterdir())  # the table of errors, swapped in whole
    assert "sweep.csv" in names and not [p for p in tmp_path.iterdir() if p.name.startswith(".sweep.new-")]


def test_a_crashing_fmu_beside_a_healthy_one_ends_with_its_partial_result_and_no_folder_left(tmp_path, monkeypatch):
    """abort() in an FMU's doStep killed jointsim with no message, leaving its temp folder."""
    import tempfile

    import numpy as np
    from jointsim.components.ports import Angle
    from jointsim.components.sources import Step
    from jointsim.fmus import FMUBlock
    from jointsim.fmus.reference_fmus import build_reference_fmu
    from jointsim.systems import Diagram, SimulationError

    plant, pd = build_reference_fmu("rotor", tmp_path), build_reference_fmu("pd", tmp_path)
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    d = Diagram("crash")
    d.add(FMUBlock("plant", plant, isolate=True, crash_at_step=100))
    d.add(FMUBlock("pd", pd, isolate=True))
    d.add(Step("ref", 0.0, 0.0, 1.0, quantity=Angle))
    for a, b in (("plant.phi", "pd.phi"), ("plant.w", "pd.w"), ("pd.tau", "plant.tau"), ("ref.y", "pd.ref")):
        d.connect(a, b)
    with pytest.raises(SimulationError, match="FMU plant .*crashed in doStep at t = 0.1 s") as err:
        d.simulate(t_end=1.0, step=1e-3)
    partial = err.value.result
    assert partial.partial and partial.time[-1] == pytest.approx(0.1) and np.all(np.isfinite(partial["plant.phi"]))
    assert list(temp.iterdir()) == []  # both FMUs' folders removed


def test_ctrl_c_stops_a_run_whose_isolated_fmu_hangs_and_leaves_nothing(tmp_path):
    """The FMU never returns from doStep (its own code, in the child); Ctrl-C must still end jointsim at
    once, with the child stopped and its folder removed (before, only SIGKILL worked)."""
    import signal
    import subprocess
    import sys
    import time

    from jointsim.fmus.reference_fmus import build_reference_fmu

    fmu = build_reference_fmu("rotor", tmp_path)
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = {**os.environ, "TMPDIR": str(temp)}
    proc = subprocess.Popen([sys.executable, "-m", "jointsim", "run", str(fmu), "--set", "fmu.hang_at_step=100",
                             "--isolate", "--fmu-timeout", "600", "--t-end", "1", "--step", "1e-3",
                             "--out", str(tmp_path / "out")], stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not any(p.name.startswith("jointsim_fmu_") for p in temp.iterdir()):
        time.sleep(0.2)  # the FMU is unpacked: the child is up
    time.sleep(2.0)  # and stuck in step 100
    assert proc.poll() is None
    started = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and b"interrupted" in err, err[-2000:]
    assert time.monotonic() - started < 10
    assert list(temp.iterdir()) == [] and not (tmp_path / "out").exists()
    time.sleep(0.5)
    workers = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if b"jointsim.fmus.isolation_worker" in cmdline.read_bytes():
                workers.append(cmdline.parent.name)
        except OSError:
            pass
    assert workers == []  # the hung child was killed, not orphaned


def test_a_long_run_without_a_progress_bar_says_how_long_once(capsys, monkeypatch):
    """--t-end 1e9 ran for ten minutes without a word when stderr was not a terminal."""
    from jointsim.systems import progress

    clock = iter([0.0, 30.0, 33.0, 33.5, 34.0])
    monkeypatch.setattr(progress._time, "perf_counter", lambda: next(clock))
    bar = progress.Progress(total=1000, enabled=False)
    bar.update(10)  # 30 s for the first 10 records (a C compile in the first chunk): not the rate
    bar.update(20)  # 3 s for the next 10 of 1000 records: about 5 min to go
    bar.update(30)
    err = capsys.readouterr().err
    assert err.count("this run will take about") == 1 and "4.9 min more" in err  # 3 s / 10 * 980


def test_a_full_disk_while_streaming_records_names_the_folder_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """Issue 20's streamed records meet issue 18's full disk: one line, exit 2, no output, no scratch."""
    import errno

    from jointsim.systems import recording

    from jointsim import cli

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording.os, "pwrite", full)
    out = tmp_path / "out"
    assert cli.main(["run", "rotor_pd", "--t-end", "0.5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "writing the run's records to" in err and "No space left on device" in err and "--output-step" in err
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], [".out.lock"])  # no folder, no stray records


def test_the_long_run_notice_waits_for_one_percent_of_the_run(capsys, monkeypatch):
    """A native run printed 'about 459.5 min more' when its first two records were a C compile
    (110 s) apart: the estimate needs 1 % of the run's records after the first update."""
    from jointsim.systems import progress

    clock = iter([0.0, 1.0, 111.0, 112.0, 116.0])
    monkeypatch.setattr(progress._time, "perf_counter", lambda: next(clock))
    bar = progress.Progress(total=1500, enabled=False)
    bar.update(999)
    bar.update(1001)  # 2 records after the compile: no estimate from that
    bar.update(1400)  # 399 records in 5 s: ~6 s to go, under a minute: nothing said
    assert "will take about" not in capsys.readouterr().err
