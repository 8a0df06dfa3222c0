"""Parameter sweeps on dask.distributed: grids, seeded Monte-Carlo samples, failed runs, and an
existing cluster started on 127.0.0.1."""

import csv
import functools
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from jointsim.analysis import sweep as sw
from jointsim.components.block import ModelError
from jointsim.experiments import registry
from jointsim.systems.run_config import RunConfig

from jointsim.cli import main

ROTOR_PD = functools.partial(registry.load, "rotor_pd")  # what a sweep runs, picklable for its workers


def read(path):
    """sweep.csv's rows by plain column names (its header carries units: pd.kp[N.m/rad])."""
    with open(path) as f:
        return [{(k.rpartition("[")[0] if k.endswith("]") else k): v for k, v in row.items()}
                for row in csv.DictReader(f)]


def test_grid_sweep_table_and_figure(tmp_path, capsys):
    out = tmp_path / "grid"
    assert main(["sweep", "rotor_pd", "--grid", "pd.kp=1,2,4", "--grid", "plant.J=0.01,0.02", "--t-end", "1",
                 "--workers", "2", "--out", str(out)]) == 0
    header = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert {"run", "pd.kp[N.m/rad]", "plant.J[kg.m2]", "plant.phi.final[rad]", "pd.tau.max_abs[N.m]",
            "wall_s[s]", "error"} <= set(header)  # every column says its unit, as result.csv does
    rows = read(out / "sweep.csv")
    assert len(rows) == 6 and {r["pd.kp"] for r in rows} == {"1", "2", "4"}
    finals = {(r["pd.kp"], r["plant.J"]): float(r["plant.phi.final"]) for r in rows}
    assert finals[("4", "0.01")] > finals[("1", "0.01")]  # stiffer PD, closer to the reference
    assert all(r["error"] == "" for r in rows)
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_monte_carlo_is_reproducible_and_failures_are_rows(tmp_path):
    spec = sw.SweepSpec(ROTOR_PD, vary=dict([sw.parse_vary("plant.J=uniform(0.005,0.05)")]), samples=6, seed=7,
                        run=RunConfig(t_end=0.5))
    timings: dict[str, float] = {}
    a = sw.sweep(spec, tmp_path / "a", workers=2, timings=timings)
    b = sw.sweep(spec, tmp_path / "b", workers=1)
    assert timings["connect_s"] > 0 and timings["runs_s"] >= sum(r["wall_s"] for r in a) / 2  # two workers
    assert [r["plant.J"] for r in a] == [r["plant.J"] for r in b]
    assert [r["plant.phi.final"] for r in a] == [r["plant.phi.final"] for r in b]
    assert (tmp_path / "a" / "sweep.csv").read_text().splitlines()[1].split(",")[:2] == \
        (tmp_path / "b" / "sweep.csv").read_text().splitlines()[1].split(",")[:2]
    bad = sw.sweep(sw.SweepSpec(ROTOR_PD, grid=dict([sw.parse_grid("plant.J=0.01,-1")]), run=RunConfig(t_end=0.5)),
                   tmp_path / "bad", workers=1)
    assert bad[0]["error"] == "" and "must be > 0" in bad[1]["error"]


def test_sweep_input_errors(tmp_path, capsys):
    assert main(["sweep", "rotor_pd", "--out", str(tmp_path / "x")]) == 2
    assert main(["sweep", "rotor_pd", "--samples", "3", "--vary", "plant.J=gamma(1,2)",
                 "--out", str(tmp_path / "x")]) == 2
    assert "uniform(a,b)" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _stop(*procs: subprocess.Popen) -> None:
    """End a test's dask processes: a graceful exit can take long on a loaded machine (CI waited 30 s
    for one and failed), so one still running after 15 s is killed."""
    for proc in procs:
        proc.terminate()
    for proc in procs:
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_existing_cluster_gives_the_same_table(tmp_path):
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=sw.die_with_parent)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, preexec_fn=sw.die_with_parent)  # no orphans, pytest killed
    try:
        time.sleep(3.0)
        grid = ["--grid", "pd.kp=1,3", "--t-end", "0.5"]
        assert main(["sweep", "rotor_pd", *grid, "--scheduler", f"tcp://127.0.0.1:{port}",
                     "--out", str(tmp_path / "remote")]) == 0
        assert main(["sweep", "rotor_pd", *grid, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
        strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in read(tmp_path / "remote" / "sweep.csv")]
        local = [{k: v for k, v in r.items() if k != "wall_s"} for r in read(tmp_path / "local" / "sweep.csv")]
        assert strip == local
    finally:
        _stop(worker, sched)


def test_a_cluster_whose_workers_lack_jointsim_is_refused_by_name(tmp_path):
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=sw.die_with_parent)
    # a worker in whose process jointsim cannot be imported (as on a machine without it installed)
    without = ("import sys; sys.modules['jointsim'] = None; from distributed.cli.dask_worker import main; "
               f"sys.argv = ['dask-worker', 'tcp://127.0.0.1:{port}', '--nthreads', '1', '--no-dashboard', "
               "'--no-nanny']; main()")
    worker = subprocess.Popen([sys.executable, "-c", without], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              preexec_fn=sw.die_with_parent)
    try:
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=30) as probe:  # the worker has joined
            probe.wait_for_workers(1, timeout=60)
        spec = sw.SweepSpec(ROTOR_PD, grid=dict([sw.parse_grid("pd.kp=1")]), run=RunConfig(t_end=0.5))
        with pytest.raises(ModelError, match="cannot import jointsim.analysis.sweep.*install jointsim"):
            sw.sweep(spec, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}", progress=False)
        assert not (tmp_path / "out").exists()  # nothing half-written
    finally:
        _stop(worker, sched)


def test_a_worker_reuses_its_diagram_and_gets_what_a_fresh_build_gets(monkeypatch):
    monkeypatch.setattr(sw, "_DIAGRAMS", {})
    options = sw.SweepSpec(ROTOR_PD, run=RunConfig(t_end=0.5)).simulate_options()
    first = sw.run_one(ROTOR_PD, {"pd.kp": (4.0, None), "plant.J": (0.02, None)}, options)
    reused = sw.run_one(ROTOR_PD, {"pd.kp": (1.0, None), "plant.J": (0.01, None)}, options)
    assert len(sw._DIAGRAMS) == 1  # one build served both runs
    sw._DIAGRAMS.clear()
    fresh = sw.run_one(ROTOR_PD, {"pd.kp": (1.0, None), "plant.J": (0.01, None)}, options)
    drop = {"wall_s"}
    assert {k: v for k, v in reused.items() if k not in drop} == {k: v for k, v in fresh.items() if k not in drop}
    assert first["plant.phi.final"] != reused["plant.phi.final"]  # the second run's values took effect
    assert reused["error"] == ""


def test_native_sweep_runs_in_generated_c(tmp_path, monkeypatch):
    from collections import OrderedDict

    from jointsim.systems import codegen, master

    monkeypatch.setattr(sw, "_DIAGRAMS", {})
    monkeypatch.setattr(master, "_ENGINES", OrderedDict())  # an engine built natively by an earlier test is no build
    built = []
    real_native = codegen.native
    monkeypatch.setattr(codegen, "native", lambda f, *a: built.append(f.name()) or real_native(f, *a))
    params = {"pd.kp": (2.0, None)}
    vm = sw.run_one(ROTOR_PD, params, sw.SweepSpec(ROTOR_PD, run=RunConfig(t_end=0.5)).simulate_options())
    assert built == []
    c = sw.run_one(ROTOR_PD, params, sw.SweepSpec(ROTOR_PD, run=RunConfig(t_end=0.5, native=True)).simulate_options())
    assert vm["error"] == c["error"] == ""
    assert built and abs(vm["plant.phi.final"] - c["plant.phi.final"]) < 1e-12
    assert main(["sweep", "rotor_pd", "--grid", "pd.kp=1,2", "--t-end", "0.5", "--native", "--method", "symplectic",
                 "--workers", "1", "--out", str(tmp_path / "n")]) == 0
    assert all(r["error"] == "" for r in read(tmp_path / "n" / "sweep.csv"))


def test_batches_cover_every_run_once_and_shrink_towards_the_end():
    for n_runs, n_workers, multiple in [(64, 2, 1), (7, 2, 1), (1, 4, 1), (100, 3, 1), (5, 0, 1), (1000, 2, 1),
                                        (64, 2, 4), (1000, 2, 4), (10, 2, 4)]:
        sizes = [len(g) for g in sw.batches(n_runs, n_workers, multiple=multiple)]
        assert [i for g in sw.batches(n_runs, n_workers, multiple=multiple) for i in g] == list(range(n_runs))
        assert sizes == sorted(sizes, reverse=True)  # the big tasks first, the small ones balance the end
        assert all(k % multiple == 0 for k in sizes[:-1])
        assert sizes[-1] <= multiple
    sizes = [len(g) for g in sw.batches(64, 2)]
    assert sizes[:13] == [4] * 13 and sizes[-4:] == [1] * 4 and len(sizes) == 20


def test_a_run_that_kills_its_worker_is_a_row_not_a_lost_sweep(tmp_path, monkeypatch):
    import dask

    real = sw.run_batch

    def crashing(system, batch, options, tracking=None, batched=False):
        if any(p["pd.kp"][0] == 2.0 for p in batch):
            import os

            os._exit(3)  # what a segfault in a run's C does to its worker
        return real(system, batch, options, tracking, batched)

    monkeypatch.setattr(sw, "run_batch", crashing)
    spec = sw.SweepSpec(ROTOR_PD, grid=dict([sw.parse_grid("pd.kp=1,2,4")]), run=RunConfig(t_end=0.2))
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # no retries by dask: quicker
        table = sw.sweep(spec, tmp_path, workers=1)
    assert [r["error"] == "" for r in table] == [True, False, True]  # the runs that died with it were retried
    assert table[1]["error"].startswith("worker lost")
    assert (tmp_path / "sweep.csv").exists()


def test_metrics_see_the_run_parameters_of_a_reused_diagram():
    """A sweep passes its values to simulate(params=...) and reuses the diagram unchanged: the
    metrics read the values the run used (Result.block_values), here impact's target stiffness."""
    from jointsim.experiments import impact

    d = impact.build("fb-js-ic", True)
    K = np.diag([5000.0, 5000.0, 800.0, 50.0]).tolist()
    r = d.simulate(t_end=0.05, params={"ctrl.K": K})
    assert impact.metrics(r, d)["stiffness_z"] == 800.0
    assert float(np.asarray(d._leaf_block("ctrl").values["K"])[2, 2]) == 500.0  # the diagram unchanged


def test_figures_pick_a_heat_map_for_a_grid_and_lines_for_more(tmp_path):
    """A full 2-D grid is a heat map (NaN cells "n/a", failed ones "failed"), a 3-D grid lines, samples scatters."""
    grid2 = [{"run": i, "a": a, "b": b, "m": float(a * b), "error": "x" if (a, b) == (2, 20) else ""}
             for i, (a, b) in enumerate((a, b) for a in (1, 2, 3) for b in (10, 20))]
    assert sw._is_grid(grid2, ["a", "b"]) and not sw._is_grid(grid2[:-1], ["a", "b"])
    samples = [{"run": i, "a": 0.1 * i, "b": 0.3 * i, "m": 1.0, "error": ""} for i in range(5)]
    assert not sw._is_grid(samples, ["a", "b"])  # Monte-Carlo samples: one scatter per parameter
    grid3 = [{"run": 0, "a": a, "b": b, "c": c, "m": float(a + b + c), "error": ""}
             for a in (1, 2) for b in (1, 2) for c in (5, 6)]
    for name, table, params in (("heat", grid2, ["a", "b"]), ("scatter", samples, ["a", "b"]),
                                ("lines", grid3, ["a", "b", "c"])):
        path = tmp_path / f"{name}.png"
        sw._plot(table, params, "m", path)
        assert path.read_bytes()[:4] == b"\x89PNG"


def test_a_batched_task_runs_four_per_native_call_and_holds_one_calls_results(monkeypatch):
    from jointsim.systems.diagram import Diagram

    calls = []
    real = Diagram.simulate_many
    monkeypatch.setattr(Diagram, "simulate_many", lambda self, params, **kw: calls.append(len(params)) or
                        real(self, params, **kw))
    points = [{"pd.kp": (v, None)} for v in (1.0, 2.0, 4.0, 8.0, 0.5, 3.0)]
    options = sw.SweepSpec(ROTOR_PD, run=RunConfig(t_end=0.5, native=True)).simulate_options()
    rows = sw.run_batch(ROTOR_PD, points, options, batched=True)
    assert calls == [4, 2] and all(r["error"] == "" for r in rows)  # a task's runs never all in memory at once
    alone = [sw.run_one(ROTOR_PD, p, options) for p in points]
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in rows] == \
        [{k: v for k, v in r.items() if k != "wall_s"} for r in alone]


def test_a_batched_sweep_gives_the_single_runs_table(tmp_path):
    """Four runs per native call (Diagram.simulate_many): every cell as the runs one at a time give
    it, a failed point still its own row."""
    grid = dict([sw.parse_grid("pd.kp=1,2,4,8,16,-1")])
    tables = {}
    for batched in (False, True):
        spec = sw.SweepSpec(ROTOR_PD, grid=grid, run=RunConfig(t_end=0.5, native=True), tracking={"plant.phi": "ref.y"},
                            batched=batched)
        tables[batched] = sw.sweep(spec, tmp_path / str(batched), workers=1, progress=False)
    def same(a, b):
        return a == b or (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b))

    for single, batch in zip(tables[False], tables[True]):
        assert set(single) == set(batch)
        assert all(same(single[k], batch[k]) for k in single if k != "wall_s"), (single, batch)
    assert "must be >= 0" in tables[True][-1]["error"] and tables[True][0]["plant.phi.settled"] in (0, 1)


def _worker_settings() -> tuple[bool, float, bool]:
    import dask

    return (dask.config.get("distributed.worker.profile.enabled"),
            dask.utils.parse_timedelta(dask.config.get("distributed.admin.tick.interval")),
            "jointsim.analysis.sweep" in sys.modules)


def test_local_workers_run_without_the_dashboards_samplers_and_with_jointsim_loaded():
    from distributed import Client

    with sw.local_cluster(1) as cluster, Client(cluster) as client:
        (settings,) = client.run(_worker_settings).values()
    assert settings == (False, 0.5, True)


def test_a_process_started_with_die_with_parent_ends_when_its_parent_is_killed(tmp_path):
    """What keeps the scheduler and worker the tests start from outliving a killed test session."""
    import os
    import signal

    script = ("import subprocess, sys, time\n"
              "from jointsim.analysis.sweep import die_with_parent\n"
              "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'], "
              "preexec_fn=die_with_parent)\n"
              "print(child.pid, flush=True)\ntime.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(child, signal.SIGKILL)
        raise AssertionError("the child outlived its killed parent")
