"""``jointsim bench core``: steps per second of both engines on a chain of N blocks, their ratio,
and the cost of one FMU step (set + doStep + get) through our buffers versus fmpy's convenience
calls. Ratios are taken in one process on one machine, so they do not depend on its speed."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jointsim.components.basic import FirstOrderLag
from jointsim.components.sources import Sine
from jointsim.systems.batch import LANES
from jointsim.systems.diagram import Diagram


def chain(n: int) -> Diagram:
    """A sine source driving n first-order lags in series (n continuous states)."""
    d = Diagram(f"chain{n}")
    d.add(Sine("src", amplitude=1.0, frequency=2.0))
    prev = "src.y"
    for i in range(n):
        d.add(FirstOrderLag(f"lag{i}", T=0.01 + 0.001 * i))
        d.connect(prev, f"lag{i}.u")
        prev = f"lag{i}.y"
    return d


def _rate(d: Diagram, engine: str, steps: int, h: float, native: bool = False) -> tuple[float, float]:
    """(steps per second of a warm run, seconds of the cold first run's extra set-up).

    The first run builds the block models and, if native, compiles C (cached by content hash);
    the second, identical run is timed whole (it still builds the fused CasADi graph)."""
    def run() -> float:
        t0 = time.perf_counter()
        d.simulate(t_end=steps * h, step=h, engine=engine, output_step=steps * h / 10, native=native)
        return time.perf_counter() - t0

    cold = run() if engine != "stepwise" else 0.0
    warm = run()
    return steps / warm, max(cold - warm, 0.0)


def _step_cost_us(rt: Any, n: int, tries: int = 3) -> float:
    """Microseconds per set + doStep + get of a runtime (in process or isolated) as the stepwise
    engine calls it (``cycle``), best of ``tries`` runs of n steps."""
    u = np.array([0.1])
    best = float("inf")
    for attempt in range(tries):
        t0 = time.perf_counter()
        for k in range(n):
            rt.cycle(u, (attempt * n + k) * 1e-4, 1e-4)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def _raw_ctypes_us(rt: Any, n: int, tries: int = 3) -> float:
    """The floor through ctypes: the three FMI calls bound to their buffers, called bare."""
    raw_set, raw_step, raw_get = rt.raw_set, rt.raw_step, rt.raw_get
    best = float("inf")
    for attempt in range(tries):
        t0 = time.perf_counter()
        for k in range(n):
            raw_set()
            raw_step((attempt * n + k) * 1e-4, 1e-4)
            raw_get()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def fmu_step_cost(quick: bool = False) -> dict[str, float]:
    """Microseconds per set + doStep + get on the reference rotor FMU: ours in-process, fmpy's API,
    and ours with the FMU in a child process (isolate=True: one round trip per step)."""
    import fmpy.fmi2

    from jointsim.fmus import FMUBlock
    from jointsim.fmus.reference_fmus import build_reference_fmu

    n = 2000 if quick else 20000
    with tempfile.TemporaryDirectory() as tmp:
        path = build_reference_fmu("rotor", tmp, fmi_version=2)
        rt = FMUBlock("rotor", path).instantiate(1e-4, 100.0)
        try:
            ours = _step_cost_us(rt, n)
            raw = _raw_ctypes_us(rt, n)
            fmu: fmpy.fmi2.FMU2Slave = rt.fmu  # same instance through fmpy's convenience API
            t0 = time.perf_counter()
            for k in range(n):
                fmu.setReal([0], [0.1])
                fmu.doStep(k * 1e-4 + 6 * n * 1e-4, 1e-4)  # after the 2 x 3 timed loops above
                fmu.getReal([1, 2])
            theirs = (time.perf_counter() - t0) / n * 1e6
        finally:
            rt.free()
        iso = FMUBlock("rotor", path, isolate=True).instantiate(1e-4, 10.0)  # behind a process boundary
        try:
            isolated = _step_cost_us(iso, max(n // 10, 200), tries=1)
        finally:
            iso.free()
    return {"ours_us": ours, "fmpy_us": theirs, "raw_ctypes_us": raw, "isolated_us": isolated}


def run_core(quick: bool = False) -> dict[str, dict[str, Any]]:
    figures: dict[str, dict[str, Any]] = {}
    h = 1e-4
    for n in (10, 100):
        d = chain(n)
        comp, comp_setup = _rate(d, "compiled", 2000 if quick else 50000, h)
        step, _ = _rate(d, "stepwise", 100 if quick else 1000, h)
        figures[f"chain{n}.compiled_steps_per_s"] = {"value": comp, "unit": "steps/s"}
        figures[f"chain{n}.compiled_cold_extra_s"] = {"value": comp_setup, "unit": "s"}
        try:
            nat, nat_cold = _rate(d, "compiled", 2000 if quick else 50000, h, native=True)
        except RuntimeError:
            nat, nat_cold = float("nan"), float("nan")
        figures[f"chain{n}.native_steps_per_s"] = {"value": nat, "unit": "steps/s"}
        figures[f"chain{n}.native_cold_extra_s"] = {"value": nat_cold, "unit": "s (C compile, first run)"}
        figures[f"chain{n}.native_over_stepwise"] = {"value": nat / step, "unit": "x"}
        figures[f"chain{n}.stepwise_steps_per_s"] = {"value": step, "unit": "steps/s"}
        figures[f"chain{n}.compiled_over_stepwise"] = {"value": comp / step, "unit": "x"}
    try:
        cost = fmu_step_cost(quick)
    except RuntimeError as exc:  # no compiler: report, do not fail the other figures
        figures["fmu_step.error"] = {"value": float("nan"), "unit": str(exc)}
    else:
        # the issue's target, 3 us where bare ctypes took 2.2 us, is judged as that ratio: the absolute
        # figure is the FMU's own work (this one's doStep is 50 RK4 substeps) as much as the call layer's
        figures["fmu_step.ours_us"] = {"value": cost["ours_us"],
                                       "unit": "us/step (set + doStep + get; the rotor FMU's own doStep is 50 RK4 "
                                               "substeps; judged against bare ctypes below)"}
        figures["fmu_step.raw_ctypes_us"] = {"value": cost["raw_ctypes_us"],
                                             "unit": "us/step (the three FMI calls through ctypes, bare)"}
        over_raw = cost["ours_us"] / cost["raw_ctypes_us"]
        figures["fmu_step.ours_over_raw_ctypes"] = {
            "value": over_raw, "target": 3.0 / 2.2, "met": over_raw <= 3.0 / 2.2,
            "unit": f"x (ours, {cost['ours_us']:.3g} us, over the bare ctypes calls, {cost['raw_ctypes_us']:.3g} us, "
                    "on the same FMU; the target allows 3 us per 2.2 us)"}
        figures["fmu_step.fmpy_convenience_us"] = {"value": cost["fmpy_us"], "unit": "us/step"}
        figures["fmu_step.speedup"] = {"value": cost["fmpy_us"] / cost["ours_us"], "unit": "x"}
        figures["fmu_step.isolated_us"] = {"value": cost["isolated_us"], "unit": "us/step (child process)"}
        figures["fmu_step.isolation_overhead"] = {"value": cost["isolated_us"] / cost["ours_us"], "unit": "x"}
    figures.update(two_fmu_loop(quick))
    return figures


def two_fmu_loop(quick: bool = False) -> dict[str, dict[str, Any]]:
    """The stepwise engine on a two-FMU loop against a hand-written fmpy loop (benchmarks/two_fmu_loop.py)."""
    from jointsim.benchmarks import two_fmu_loop as loop

    with tempfile.TemporaryDirectory() as tmp:
        try:
            found = loop.compare(Path(tmp), tries=2 if quick else 5)
        except RuntimeError as exc:  # no compiler for the reference FMUs
            return {"two_fmu_loop.error": {"value": float("nan"), "unit": str(exc)}}
    ratio = found["jointsim_s"] / found["plain_fmpy_s"]
    return {"two_fmu_loop.jointsim_s": {"value": found["jointsim_s"], "unit": "s (PI + drivetrain FMUs, 4 s at 1 ms)"},
            "two_fmu_loop.plain_fmpy_s": {"value": found["plain_fmpy_s"], "unit": "s (the same, a plain fmpy loop)"},
            "two_fmu_loop.jointsim_over_plain": {"value": ratio, "target": 1.2, "met": ratio <= 1.2, "unit": "x"},
            "two_fmu_loop.max_speed_difference": {"value": found["max_speed_difference"], "target": 0.0,
                                                  "met": found["max_speed_difference"] == 0.0, "unit": "rad/s"}}


def inertia_chain(n: int) -> Diagram:
    """n inertias joined by n - 1 spring-dampers (acausal elements), the first driven by a sine torque."""
    from jointsim.components import rotational as rot
    from jointsim.components.ports import Torque

    d = Diagram(f"inertias{n}")
    d.add(Sine("src", amplitude=1.0, frequency=2.0, quantity=Torque))
    d.add(rot.Torque("drive"))
    d.connect("src.y", "drive.tau")
    for i in range(n):
        d.add(rot.Inertia(f"j{i}", J=0.01 * (1 + i % 3)))
        if i:
            d.add(rot.SpringDamper(f"s{i}", c=1e3, d=0.1))
            d.connect(f"j{i - 1}.flange_b", f"s{i}.flange_a")
            d.connect(f"s{i}.flange_b", f"j{i}.flange_a")
    d.connect("drive.flange", "j0.flange_a")
    return d


def run_acausal(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Issue 34's speed targets: MSL First from ``build()`` to its result (jaxonomy 3.4.1 takes 17 s
    for it), and a chain of 100 inertias and springs built and compiled (examples/msl/first.py)."""
    import runpy

    figures: dict[str, dict[str, Any]] = {}
    example = Path(__file__).resolve().parents[1] / "examples" / "msl" / "first.py"
    if example.exists():
        build = runpy.run_path(str(example))["build"]
        t0 = time.perf_counter()
        build().simulate()
        first = time.perf_counter() - t0
        figures["acausal.first_build_to_result_s"] = {"value": first, "target": 2.0, "met": first < 2.0,
                                                      "unit": "s (MSL First, 1 s at 0.1 ms, compiled engine)"}
    n = 20 if quick else 100
    t0 = time.perf_counter()
    d = inertia_chain(n)
    d.simulate(t_end=1e-2, step=1e-4)
    chain_s = time.perf_counter() - t0
    figures[f"acausal.chain{n}_build_and_compile_s"] = {"value": chain_s, "target": 10.0, "met": chain_s < 10.0,
                                                        "unit": f"s ({n} inertias + {n - 1} springs: network, "
                                                                "CasADi build, first run)"}
    t0 = time.perf_counter()
    steps = 1000 if quick else 10000
    d.simulate(t_end=steps * 1e-4, step=1e-4)
    figures[f"acausal.chain{n}_steps_per_s"] = {"value": steps / (time.perf_counter() - t0), "unit": "steps/s"}
    return figures


def joint_elements_cost(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Issue 34 item 9: the collision flagship's time per hyperperiod with its joints built from
    acausal elements against the causal joints they replaced (benchmarks.causal_joint), both under
    the default method, timed in turn in this process."""
    from jointsim.benchmarks.causal_joint import hyperperiod_times

    best = hyperperiod_times(rounds=3 if quick else 7, folds=500 if quick else 3000)
    ratio = best["elements"] / best["causal"]
    return {"collision.joints_elements_us_per_hyperperiod": {"value": best["elements"], "unit": "us (default method)"},
            "collision.joints_causal_us_per_hyperperiod": {"value": best["causal"], "unit": "us (the pre-issue-34 "
                                                           "HarmonicDrive + TorsionalSpring joints)"},
            "collision.joints_elements_over_causal": {"value": ratio, "target": 1.1, "met": ratio <= 1.1,
                                                      "unit": "x time per hyperperiod (best of the rounds)"}}


def run_flagship(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Issue 9's targets on paper B's collision run (4 flexible joints, 20 kHz joint control,
    5 kHz Cartesian control): real-time factors in generated C (compilation excluded and reported),
    compiled over stepwise, instructions of the arm's dynamics (recursive vs Lagrangian), the time of
    `jointsim analyse collision`, and the compiled engine against a hand-written solve_ivp loop."""
    figures = _flagship_speed(4.0 if quick else 40.0)
    figures.update(joint_elements_cost(quick))
    figures.update(command_rate(quick))
    figures.update(_arm_instructions())
    figures.update(_analysis_time())
    figures.update(solve_ivp_baseline(quick))
    return figures


# The flagship's real-time configuration: fewer plant evaluations per 50 us step than RK4's four, on
# equations with the parameter values folded in. A candidate is accepted only with the accuracy gate
# below; the bench reports the fastest accepted one (none accepted: the fastest, marked as failing).
# Issue 33's multirate candidates (systems.rate_groups): the mechanics (arm, drives, box) by RK4 at the
# Cartesian period, 200 us, seeing the dq currents extrapolated along their rates; the currents every 50 us
# by RK4, or exactly (the R-L circuit's matrix exponential at the held speed and voltages)
MECHANICS_SLOW = "arm, joint*/hd, box: rk4@200e-6"
REALTIME_CANDIDATES = ({"method": "symplectic", "inline_parameters": True},  # one evaluation per step
                       {"method": "heun", "inline_parameters": True},  # two
                       {"method": f"{MECHANICS_SLOW}; rk4", "inline_parameters": True},
                       {"method": f"{MECHANICS_SLOW}; joint*/motor: exact; rk4", "inline_parameters": True})
# the figures of the collision report that measure the contact, the push and the pulse; the free-space
# position overshoot and error (micrometres, set by sensor noise and encoder counts: a second noise
# seed changes them 3-20x) say nothing about the integration, nor does the force held against the box
# after the push: it is set by where the push's last slip ends (with a box of mu 0.3 it was bistable,
# 7.8 or 7.3 N as that slip ended 54.8 or 55.0 mm along, between RK4, Heun and semi-implicit Euler)
ACCURACY_FIGURES = ("steady_force_n", "peak_force_n", "force_overshoot", "response_time_s", "push_force_n",
                    "box_travel_m", "pulse_z_deviation_m")
# The gate: each figure within ACCURACY_TOLERANCE of a fine RK4 run (half the step), or no farther from
# it than the experiment's own RK4 runs at its step land with three sensor-noise seeds (an own run that
# does not reach a figure widens nothing). Measured on the scenario with the slow final approach: the
# default run's response time from the detection is 42 % from the fine run's, one band exit on the
# step grid; another seed's push force does not settle
ACCURACY_TOLERANCE = 0.05
# the gate's reference runs: RK4 at every state, whatever the experiment's default
RK4 = {"method": "rk4", "inline_parameters": False}
ACCURACY_T_MIN = 12.0  # s: the table contact (4 .. 12 s) is the shortest run that has force figures


def _warm_rate(d: Any, t_sim: float, repeats: int = 5, **options: Any) -> tuple[float, Any]:
    """(simulated seconds per wall second, result) of the fastest of ``repeats`` identical runs after a
    first one (engine and C cached): the least disturbed by other work on the machine. On this VM a
    run's time scatters 41-61x for the same C, in slow spells a few seconds long: 3 runs sometimes
    all fell into one."""
    result = d.simulate(native=True, **options)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = d.simulate(native=True, **options)
        best = min(best, time.perf_counter() - t0)
    return t_sim / best, result


def _relative(value: float, reference: float) -> float:
    """|value - reference| / |reference|; a value not reached (NaN) is infinitely far."""
    return abs(value - reference) / abs(reference) if np.isfinite(value) else float("inf")


def tab4_deviation(fast: dict[str, Any], reference: dict[str, Any]) -> tuple[float, str]:
    """(the largest relative difference of the ACCURACY_FIGURES of two collision runs' metrics, the
    figure it is on), over the figures the reference run reaches. A figure the fast run does not reach
    (NaN: not settled) where the reference has one counts as infinitely far: it was silently skipped,
    because a NaN never wins max() (the real-time run's push force hid that way)."""
    devs = {k: _relative(fast[k], reference[k]) for k in ACCURACY_FIGURES
            if np.isfinite(reference[k]) and reference[k] != 0}
    if not devs:
        return float("nan"), ""
    worst = max(devs, key=lambda k: devs[k])
    return devs[worst], worst


def accuracy_gate(fast: dict[str, Any], own: Sequence[dict[str, Any]], fine: dict[str, Any]) -> dict[str, Any]:
    """The fast run's figures against the fine RK4 run's, each allowed ACCURACY_TOLERANCE or as far as
    the experiment's own RK4 runs at its step land from the fine run (``own``: the default run and
    re-seeded ones, the model's own spread), whichever is larger. Returns the worst figure (by
    distance over its allowance), its distance, allowance, and whether every figure passed."""
    rows = {}
    for k in ACCURACY_FIGURES:
        if np.isfinite(fine[k]) and fine[k] != 0:
            # an own run that does not reach the figure (NaN: not settled) says nothing about its spread:
            # counted as infinitely far it made the allowance infinite and let any fast run pass
            spread = [_relative(run[k], fine[k]) for run in own if np.isfinite(run[k])]
            rows[k] = (_relative(fast[k], fine[k]), max([ACCURACY_TOLERANCE, *spread]))
    if not rows:
        return {"passed": False, "figure": "", "deviation": float("nan"), "allowed": float("nan")}
    worst = max(rows, key=lambda k: rows[k][0] / rows[k][1])
    return {"passed": all(dev <= allowed for dev, allowed in rows.values()), "figure": worst,
            "deviation": rows[worst][0], "allowed": rows[worst][1]}


def _label(options: dict[str, Any]) -> str:
    return (options["method"] + (" + inlined parameters" if options.get("inline_parameters") else "")
            + (" (the default)" if options.get("default") else ""))


def _realtime_candidates(d: Any, t_sim: float, t_acc: float, own: list[dict[str, Any]], fine: dict[str, Any],
                         figures: dict[str, dict[str, Any]]) -> list[tuple[float, dict[str, Any], dict[str, Any]]]:
    """(rate, options, accuracy gate) of each REALTIME_CANDIDATES configuration; each one's figures
    added to ``figures``."""
    from jointsim.experiments import collision

    candidates = []
    for options in REALTIME_CANDIDATES:
        rate, fast = _warm_rate(d, t_sim, **options)
        if t_sim < t_acc:
            fast = d.simulate(native=True, t_end=t_acc, **options)
        gate = accuracy_gate(collision.metrics(fast, d), own, fine)
        name = candidate_name(options["method"])
        figures[f"collision_{name}.realtime_factor"] = {"value": rate, "unit": f"x real time ({_label(options)})"}
        figures[f"collision_{name}.accuracy_passed"] = {
            "value": float(gate["passed"]),
            "unit": f"1 = passes the accuracy gate; worst {gate['figure']}: {gate['deviation']:.3g} from fine RK4, "
                    f"{gate['allowed']:.3g} allowed"}
        figures[f"collision_{name}.gate_margin"] = {
            "value": gate["allowed"] / gate["deviation"] if gate["deviation"] > 0 else float("inf"),
            "unit": "x (allowed / deviation on the worst figure; < 1 fails)"}
        candidates.append((rate, options, gate))
    return candidates


def gain_margin_shifts(d: Any, methods: Sequence[str]) -> dict[str, float]:
    """Joint 1's torque-loop gain margin [dB] linearised by each method, less RK4's, at the collision's
    operating point of `jointsim analyse collision` (1 s, from an RK4 run): the gate checks time-domain
    figures only, and a method can pass it while its loop differs where the gain margin is read
    (~1.2 kHz)."""
    from jointsim.analysis.linearize import OperatingPoint
    from jointsim.analysis.margins import loop_margins

    x = dict(d.simulate(t_end=1.0, native=True, snapshot_times=[1.0], **RK4).snapshots)[1.0]
    op = OperatingPoint(1.0, x, steady=False)
    gm = {m: loop_margins(d, "joint1.tau_m", op=op, method=m).gain_margin_db for m in dict.fromkeys(["rk4", *methods])}
    return {m: gm[m] - gm["rk4"] for m in methods}


def candidate_name(method: str) -> str:
    """A figure's name for a method: the name itself, or 'multirate' / 'multirate_exact' for the specs."""
    if ":" not in method:
        return method
    return "multirate_exact" if "exact" in method else "multirate"


def method_table(candidates: list[tuple[float, dict[str, Any], dict[str, Any]]], rk4_rate: float,
                 gm_shift: dict[str, float] | None = None) -> str:
    """Method x speed x gate margin (and the gain margin's shift from RK4's), the fastest first: what
    issue 33 asks the bench to show."""
    gm_shift = gm_shift or {}
    lines = [f"{'x real time':>12}  {'gate':>6}  {'margin':>7}  {'GM - RK4':>9}  worst figure          method"]
    lines.append(f"{rk4_rate:12.1f}  {'ref':>6}  {'':>7}  {'':>9}  {'':21s} rk4 (the reference's own method)")
    for rate, options, gate in sorted(candidates, key=lambda c: -c[0]):
        margin = gate["allowed"] / gate["deviation"] if gate["deviation"] > 0 else float("inf")
        shift = gm_shift.get(options["method"])
        lines.append(f"{rate:12.1f}  {'passes' if gate['passed'] else 'FAILS':>6}  {margin:7.2f}  "
                     f"{'' if shift is None else f'{shift:+.1f} dB':>9}  {gate['figure']:21s} {_label(options)}")
    return "\n".join(lines)


def _flagship_speed(t_sim: float) -> dict[str, dict[str, Any]]:
    from jointsim.experiments import collision

    figures: dict[str, dict[str, Any]] = {}
    lag = collision.build(t_end=t_sim, motor="lag")  # the current loops as a first-order lag
    figures["collision_lag_motor.realtime_factor"] = {"value": _warm_rate(lag, t_sim, **RK4)[0],
                                                      "unit": "x real time (current loops as a lag, RK4)"}
    d = collision.build(t_end=t_sim, motor="bldc")  # the flagship: BLDC dq models with 20 kHz FOC
    first = REALTIME_CANDIDATES[0]
    t0 = time.perf_counter()
    r = d.simulate(native=True, **first)
    cold = time.perf_counter() - t0
    rk4_rate, rk4_run = _warm_rate(d, t_sim, **RK4)
    figures["collision_rk4.realtime_factor"] = {"value": rk4_rate,
                                                "unit": "x real time (the same run in RK4 at every state)"}
    t_acc = max(t_sim, ACCURACY_T_MIN)  # quick runs: the accuracy needs the table contact
    step = d.run.step
    if t_sim < ACCURACY_T_MIN:
        rk4_run = d.simulate(native=True, t_end=t_acc, **RK4)
    rk4_figures = collision.metrics(rk4_run, d)
    fine = collision.metrics(d.simulate(native=True, t_end=t_acc, step=step / 2, **RK4), d)
    step_error, step_worst = tab4_deviation(rk4_figures, fine)
    figures["collision_rk4.step_error"] = {
        "value": step_error, "unit": f"largest relative difference of the RK4 run's Tab. 4 figures from RK4 at "
                                     f"half the step ({t_acc:g} s runs), on {step_worst or 'none'}"}
    reseeded = [collision.metrics(d.simulate(native=True, t_end=t_acc, params=p, **RK4), d)
                for p in collision.other_seeds(d)]
    seed_error, seed_worst = max((tab4_deviation(r, rk4_figures) for r in reseeded),
                                 key=lambda dev: dev[0] if np.isfinite(dev[0]) else -1.0)
    figures["collision_rk4.seed_spread"] = {
        "value": seed_error, "unit": f"largest relative difference of the RK4 run's Tab. 4 figures under "
                                     f"{len(reseeded)} other sensor-noise seeds, on {seed_worst or 'none'}"}
    candidates = _realtime_candidates(d, t_sim, t_acc, [rk4_figures, *reseeded], fine, figures)
    accepted = [c for c in candidates if c[2]["passed"]]
    rate, options, gate = max(accepted or candidates, key=lambda c: c[0])
    verdict = "" if accepted else "; no candidate passes the accuracy gate"
    own = {"method": d.run.method, "inline_parameters": d.run.inline_parameters}  # `jointsim run collision`'s
    own_rate, own_run = _warm_rate(d, t_sim, **own)
    if t_sim < t_acc:
        own_run = d.simulate(native=True, t_end=t_acc, **own)
    own_gate = accuracy_gate(collision.metrics(own_run, d), [rk4_figures, *reseeded], fine)
    shifts = gain_margin_shifts(d, [c[1]["method"] for c in candidates])
    for c in candidates:
        figures[f"collision_{candidate_name(c[1]['method'])}.gain_margin_shift_db"] = {
            "value": shifts[c[1]["method"]],
            "unit": "dB (joint 1's torque-loop gain margin by this method less RK4's; analysis takes RK4 from a "
                    "multirate run)"}
    print(method_table([*candidates, (own_rate, {**own, "default": True}, own_gate)], rk4_rate, shifts),
          file=sys.stderr, flush=True)
    figures["collision_default.realtime_factor"] = {"value": own_rate, "unit": f"x real time ({_label(own)}: "
                                                                               "`jointsim run collision`'s own run)"}
    figures["collision_default.gate_margin"] = {
        "value": own_gate["allowed"] / own_gate["deviation"] if own_gate["deviation"] > 0 else float("inf"),
        "unit": f"x (allowed / deviation on {own_gate['figure']}; < 1 fails)"}
    fastest = max(accepted, key=lambda c: c[0]) if accepted else None
    figures["collision.default_is_fastest_passing"] = {
        "value": float(fastest is not None and fastest[1]["method"] == d.run.method),
        "unit": f"1 = `jointsim run collision`'s method ({d.run.method}) is the method of the fastest candidate "
                "that passes the gate" + (f" ({_label(fastest[1])})" if fastest else "")}
    figures["collision.realtime_factor"] = {  # its 100x target withdrawn by issue 33 (the controllers' floor ~50x)
        "value": rate,
        "unit": f"x real time (BLDC + FOC joints; {_label(options)}: the fastest configuration that passes the "
                f"accuracy gate{verdict})"}
    figures["collision.realtime_tab4_deviation"] = {
        "value": gate["deviation"], "target": gate["allowed"], "met": bool(gate["passed"]),
        "unit": f"relative difference from RK4 at half the step ({t_acc:g} s runs) on the worst figure, "
                f"{gate['figure'] or 'none'} (allowed: {ACCURACY_TOLERANCE:.0%}, or as far as the RK4 runs at the "
                f"experiment's step land with three sensor-noise seeds)"
                + (" (not reached by the fast run)" if gate["deviation"] == float("inf") else "")}
    for name, method, factor in (("rk4", "rk4", rk4_rate), ("realtime", options["method"], rate)):
        ops, period = hyperperiod_instructions(d, method, inline=name == "realtime")
        figures[f"collision_{name}.instructions_per_hyperperiod"] = {
            "value": ops, "unit": f"SX instructions per {period * 1e6:g} us hyperperiod ({candidate_name(method)})"}
        figures[f"collision_{name}.ns_per_instruction"] = {
            "value": period / factor / ops * 1e9, "unit": "ns (wall time per hyperperiod / its instructions; gcc "
                                                          "merges some, see benchmarks/flagship_elimination.py)"}
    what = "build + run; C found in the cache (empty JOINTSIM_CACHE to time the compile)" if r.info.get("cached") \
        else "build + C compile + run"
    figures["collision.cold_start_s"] = {"value": cold, "target": 30.0, "unit": f"s ({what}, {_label(first)})",
                                         "met": cold < 30.0}
    steps = 200
    t0 = time.perf_counter()
    d.simulate(t_end=steps * 50e-6, engine="stepwise", output_step=steps * 50e-6, method="rk4")
    stepwise_rate = steps / (time.perf_counter() - t0)
    ratio = rk4_rate / 50e-6 / stepwise_rate  # compiled over stepwise steps per second, both in RK4
    figures["collision.compiled_over_stepwise"] = {"value": ratio, "target": 100.0, "unit": "x (both RK4)",
                                                   "met": ratio >= 100.0}
    return figures


PEAK_MEMORY = """  # the child's own peak (VmHWM; ru_maxrss would carry over the bench's through fork + exec)
import sys, tempfile, warnings
warnings.simplefilter("ignore")
from jointsim.experiments import collision
d = collision.build(t_end=float(sys.argv[1]))
with tempfile.TemporaryDirectory(dir=sys.argv[2]) as folder:
    r = d.simulate(native=True, stream_to=folder)
    collision.metrics(r, d)
print(next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")) / 1024)
"""


def _timed_command(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "jointsim", *args], check=True, capture_output=True)
    return time.perf_counter() - t0


def command_rate(quick: bool = False) -> dict[str, dict[str, Any]]:
    """What a user's command delivers: the marginal real-time rate of `jointsim run collision` (its
    own settings: RK4, BLDC + FOC joints, generated C) between a short and a long run of the whole
    command (start-up cancels; recording, writing and plotting count), and the peak memory of a
    streamed 40 s and 400 s run (the records go to disk: memory must not grow with t_end)."""
    short, long = (2.0, 8.0) if quick else (4.0, 40.0)
    with tempfile.TemporaryDirectory() as tmp:
        run = ["run", "collision", "--out", str(Path(tmp) / "out")]
        _timed_command([*run, "--t-end", str(short)])  # the C and the figure fonts cached
        times: dict[float, list[float]] = {short: [], long: []}
        for _ in range(1 if quick else 3):  # in turn, so a slow spell of the VM hits both
            for t in (short, long):
                times[t].append(_timed_command([*run, "--t-end", str(t)]))
        walls = {t: min(v) for t, v in times.items()}
        rate = (long - short) / max(walls[long] - walls[short], 1e-9)
        # the start-up (~7 s) dwarfs the 36 s of simulation's cost (~1.2 s): a scatter of the start-up
        # as large as the difference makes the rate meaningless (once measured 157x for a true ~30x)
        scatter = max(max(v) - min(v) for v in times.values())
        doubtful = walls[long] - walls[short] <= 2 * scatter
        peaks = {}
        for t in ((2.0, 20.0) if quick else (40.0, 400.0)):
            proc = subprocess.run([sys.executable, "-c", PEAK_MEMORY, str(t), tmp], check=True, capture_output=True,
                                  text=True)
            peaks[t] = float(proc.stdout.split()[-1])
    lo, hi = sorted(peaks)
    growth = peaks[hi] / peaks[lo]
    why = (f"; doubtful: the runs scatter by {scatter:.2f} s, the difference is {walls[long] - walls[short]:.2f} s"
           if doubtful else "")
    return {"command.collision_marginal_realtime": {
                "value": rate, "target": 50.0, "met": rate >= 50.0 and not doubtful,
                "unit": f"x real time (`jointsim run collision`, {short:g} s vs {long:g} s, whole command, best of "
                        f"{len(times[short])}{why})"},
            f"command.collision_{long:g}s_wall_s": {"value": walls[long], "unit": "s (the whole command)"},
            f"memory.collision_{lo:g}s_peak_mb": {"value": peaks[lo], "unit": "MB (streamed records)"},
            f"memory.collision_{hi:g}s_peak_mb": {"value": peaks[hi], "unit": "MB (streamed records)"},
            "memory.growth_10x_longer": {"value": growth, "target": 1.25, "met": growth <= 1.25,
                                         "unit": "x (peak of the 10x longer run)"}}


def hyperperiod_instructions(d: Any, method: str, inline: bool = False) -> tuple[int, float]:
    """(SX instructions of the fused one-hyperperiod map the engine compiles, the hyperperiod [s])."""
    from jointsim.systems.layout import RunLayout
    from jointsim.systems.master import cached_engine

    lay = RunLayout(d.plan(d.run.step))
    eng = cached_engine(lay, method, 1, False, inline_parameters=inline)
    hyper = eng.hyper
    ops = hyper.n_instructions() if hyper.is_a("SXFunction") else hyper.expand().n_instructions()
    return ops, lay.plan.hyperperiod * lay.plan.step


def _arm_instructions() -> dict[str, dict[str, Any]]:
    """Instructions of the arm's inverse dynamics (RNEA vs symbolic Lagrangian) and of its forward
    dynamics, what each integration stage evaluates (M from the RNEA + bias + solve vs Lagrangian)."""
    import casadi as ca

    from jointsim.analysis.opcount import count, lagrangian_torque
    from jointsim.experiments import collision

    arm = collision.build(t_end=0.01)._leaf_block("arm").arm
    n = arm.n
    q, dq, ddq, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "ddq", "tau"))
    g = ca.DM(arm.gravity_vector)
    rnea = ca.Function("rnea", [q, dq, ddq], [arm.rnea(q, dq, ddq, g)])
    lag = ca.Function("lag", [q, dq, ddq], [lagrangian_torque(arm.links, q, dq, dq, ddq, g)])
    fd = ca.Function("fd", [q, dq, tau], [arm.forward_dynamics_expr(q, dq, tau, ca.SX.zeros(6), g)])
    lag_bias = lagrangian_torque(arm.links, q, dq, dq, ca.SX.zeros(n), g)
    lag_M = ca.substitute(ca.jacobian(lagrangian_torque(arm.links, q, dq, dq, ddq, g), ddq), ddq, ca.SX.zeros(n))
    fd_lag = ca.Function("fd_lag", [q, dq, tau], [ca.solve(lag_M, tau - lag_bias)])
    unit = {"unit": "instructions"}
    return {"arm.inverse_dynamics_instructions_rnea": {"value": count(rnea)["total"], **unit},
            "arm.inverse_dynamics_instructions_lagrangian": {"value": count(lag)["total"], **unit},
            "arm.forward_dynamics_instructions_recursive": {"value": count(fd)["total"], **unit},
            "arm.forward_dynamics_instructions_lagrangian": {"value": count(fd_lag)["total"], **unit}}


def _analysis_time() -> dict[str, dict[str, Any]]:
    from jointsim.analysis import report
    from jointsim.experiments import collision

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # what `jointsim analyse collision` computes
        report.analyse(collision.EXPERIMENT, collision.build(), native=True)
    an = time.perf_counter() - t0
    return {"analyse.collision_s": {"value": an, "target": 10.0, "unit": f"s ({len(collision.LOOPS)} loops)",
                                    "met": an < 10.0}}


def _example_robot(rel: str) -> Path | None:
    """A URDF of example-robot-data (a test dependency: pip install example-robot-data), if installed."""
    import site

    for root in site.getsitepackages():
        path = Path(root) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" / rel
        if path.exists():
            return path
    return None


def _forward_dynamics(arm: Any) -> Any:
    """An arm's forward dynamics ddq(q, dq, tau) as a CasADi Function: M from the RNEA's Jacobian, the
    RNEA bias, an unrolled LDL^T solve (what each integration stage evaluates)."""
    import casadi as ca

    q, dq, tau = (ca.SX.sym(s, arm.n) for s in ("q", "dq", "tau"))
    ddq = arm.forward_dynamics_expr(q, dq, tau, ca.SX.zeros(6), ca.DM(arm.gravity_vector))
    return ca.Function("fd", [q, dq, tau], [ddq])


def _evaluation_costs_us(functions: dict[str, Any], evaluations: int, native_code: bool) -> dict[str, float]:
    """Microseconds per evaluation of each function, over ``evaluations`` random states in one mapped
    call (no Python per state); the fastest of nine rounds, the functions taking turns in each round
    so that the machine's other work disturbs them alike."""
    from jointsim.systems.codegen import native

    rng = np.random.default_rng(0)
    calls = {}
    for label, f in functions.items():
        mapped = f.map(evaluations, "serial")
        calls[label] = (native(mapped)[0] if native_code else mapped,
                        [rng.uniform(-1.0, 1.0, (f.size1_in(i), evaluations)) for i in range(f.n_in())])
    best = dict.fromkeys(functions, np.inf)
    for _ in range(9):
        for label, (call, args) in calls.items():
            t0 = time.perf_counter()
            call(*args)
            best[label] = min(best[label], time.perf_counter() - t0)
    return {label: t / evaluations * 1e6 for label, t in best.items()}


def run_arms(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Issue 35's speed figure: the compiled forward dynamics of paper B's 4-DOF arm (DH, and the
    same arm as a URDF) beside real robots' URDFs (UR5: 6 joints, xArm7: 7; from example-robot-data
    where installed), per evaluation and as instructions, and how the symbolic model grows with n
    (generic DH chains of 2-8 links: the exponent of a power-law fit)."""
    from jointsim.analysis.opcount import generic_chain
    from jointsim.components.params import __file__ as params_init
    from jointsim.components.physics.manipulator import Manipulator, RigidArm
    from jointsim.components.physics.urdf import URDFArm, parse

    native_code = not quick
    evaluations = 200 if quick else 20000
    how = "compiled C" if native_code else "CasADi VM"
    arms: dict[str, Any] = {"4dof_dh": Manipulator.from_params("sooss_4dof").arm,
                            "4dof_urdf": URDFArm(parse(Path(params_init).parent / "sooss_4dof.urdf"))}
    for label, rel, tool in (("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0"),
                             ("xarm7", "xarm_description/urdf/xarm7.urdf", None)):
        path = _example_robot(rel)
        if path is not None:
            arms[label] = URDFArm(parse(path, tool))
    functions = {label: _forward_dynamics(arm) for label, arm in arms.items()}
    costs = _evaluation_costs_us(functions, evaluations, native_code)
    figures: dict[str, dict[str, Any]] = {}
    for label, arm in arms.items():
        us = costs[label]
        figures[f"arms.{label}_forward_dynamics_us"] = {
            "value": us, "unit": f"us per evaluation ({arm.n} joints, {functions[label].n_instructions()} "
            f"instructions, {how})"}
        figures[f"arms.{label}_relative_to_4dof_dh"] = {"value": us / costs["4dof_dh"],
                                                        "unit": "x the 4-DOF DH arm's cost"}
    if len(arms) == 2:
        figures["arms.real_robots"] = {"value": 0, "unit": "URDFs measured (pip install example-robot-data for "
                                       "the UR5 and xArm7)"}
    sizes = (2, 3, 4, 5, 6, 7, 8)
    counts = [_forward_dynamics(RigidArm(generic_chain(k))).n_instructions() for k in sizes]
    slope = float(np.polyfit(np.log(sizes), np.log(counts), 1)[0])
    figures["arms.instruction_growth_exponent"] = {
        "value": slope, "unit": f"instructions ~ n^p over n = 2..8 ({counts[0]} at n = 2, {counts[-1]} at n = 8; "
        "RNEA is O(n), M from its Jacobian O(n^2), the LDL^T solve O(n^3))"}
    return figures


def solve_ivp_baseline(quick: bool = False) -> dict[str, dict[str, Any]]:
    """The joint_torque closed loop (BLDC + FOC + torque PD at 20 kHz around a flexible joint) in the
    compiled engine against benchmarks/joint_torque_solve_ivp.py, both recording every sample."""
    import shutil

    from jointsim.benchmarks import joint_torque_solve_ivp as baseline
    from jointsim.experiments import joint_torque

    t_end = 0.1 if quick else 0.5
    d = joint_torque.build(**{"joint/tsens.noise": 0.0})  # the baseline has no sensor noise
    native = shutil.which("gcc") is not None
    d.simulate(t_end=t_end, output_step=50e-6, native=native)
    t0 = time.perf_counter()
    r = d.simulate(t_end=t_end, output_step=50e-6, native=native)
    ours = time.perf_counter() - t0
    baseline.simulate(0.005)  # warm-up (imports, first calls)
    t0 = time.perf_counter()
    b = baseline.simulate(t_end)
    theirs = time.perf_counter() - t0
    diff = float(np.max(np.abs(r["joint.tau"] - b["tau"])))
    return {"baseline.solve_ivp_s": {"value": theirs, "unit": f"s for {t_end:g} s of joint_torque"},
            "baseline.compiled_s": {"value": ours, "unit": "s, same run" + (" (generated C)" if native else "")},
            "baseline.compiled_over_solve_ivp": {"value": theirs / ours, "target": 20.0, "unit": "x",
                                                 "met": theirs / ours >= 20.0},
            "baseline.max_torque_difference_nm": {"value": diff, "target": 1e-3, "unit": "N.m (of ~28 N.m)",
                                                  "met": diff < 1e-3}}


def batched_throughput(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Runs per second on one core of N collision runs (4 s each, table stiffness varied), four per
    native call (Diagram.simulate_many) against one at a time, after both are built, timed group by
    group in turn; and whether every batched result is bit for bit its single run."""
    from jointsim.experiments import collision

    n, t_end = (8, 2.0) if quick else (64, 4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = collision.build(t_end=t_end)
        sets = [{"table.k": float(k)} for k in np.linspace(1e5, 4e5, n)]
        t0 = time.perf_counter()
        d.simulate_many(sets[:4])  # the kernel: built once per machine (cached by content)
        build = time.perf_counter() - t0
        d.simulate(params=sets[0], native=True)
        batched = single = 0.0
        same = True
        for i in range(0, n, LANES):  # interleaved by groups, so this VM's slow spells hit both alike
            group = sets[i: i + LANES]
            t0 = time.perf_counter()
            many = d.simulate_many(group)
            batched += time.perf_counter() - t0
            t0 = time.perf_counter()
            singles = [d.simulate(params=p, native=True) for p in group]
            single += time.perf_counter() - t0
            same = same and all(np.array_equal(s.signals[k], r.signals[k], equal_nan=True)
                                for s, r in zip(singles, many) for k in s.signals)
    ratio = single / batched
    # issue 33: batched runs keep the single runs' bits (no libm of our own); 1.8-2.0x is the accepted figure
    return {"batched.throughput_over_single": {"value": ratio, "target": 1.8, "met": ratio >= 1.8,
                                               "unit": f"x runs per core ({n} collision runs of {t_end:g} s)"},
            "batched.same_bits": {"value": float(same), "target": 1.0, "met": same, "unit": "1 = every record equal"},
            "batched.first_build_s": {"value": build, "unit": "s (kernel build, or found in the cache, + 4 runs)"}}


def run_sweep_scaling(quick: bool = False) -> dict[str, dict[str, Any]]:
    """Throughput of a 64-run sweep (1 s joint_step responses over a stiffness grid, ~60 ms per run)
    with 2 workers against 1: runs per second from the first submission to the last result (the
    target), and of the whole ``sweep`` call with the cluster's start (~0.45 s here, the same for any
    sweep size) and the table; best of 3 interleaved tries each (single tries scatter
    by +-6 % on this VM). Shorter runs measure dask rather
    than the sweep: 0.2 s responses take 12 ms once a worker reuses its engine, and each worker's
    start-up (imports, first build, ~0.3 s) then dominates."""
    from jointsim.analysis import sweep as sw
    from jointsim.experiments import registry
    from jointsim.systems.run_config import RunConfig

    n = 16 if quick else 64
    values = ",".join(f"{v:.1f}" for v in np.linspace(4e4, 9e4, n))
    joint_step = functools.partial(registry.load, "joint_step")
    spec = sw.SweepSpec(joint_step, grid=dict([sw.parse_grid(f"joint/spring.K={values}")]),
                        run=RunConfig(t_end=1.0))
    runs = {1: 0.0, 2: 0.0}
    whole = {1: 0.0, 2: 0.0}
    busy = {1: float("inf"), 2: float("inf")}  # the runs' own wall times, summed
    with tempfile.TemporaryDirectory() as tmp:
        # untimed: the first cluster's worker processes read the modules from disk, which would count
        # against the first timed sweep alone (measured as 2.2x, more than 2 workers can give)
        warm = sw.SweepSpec(joint_step, grid=dict([sw.parse_grid("joint/spring.K=5e4,6e4")]),
                            run=RunConfig(t_end=0.2))
        sw.sweep(warm, Path(tmp) / "warm-up", workers=1, progress=False)
        for attempt, workers in enumerate((1, 2) if quick else (1, 2) * 3):
            timings: dict[str, float] = {}
            t0 = time.perf_counter()
            table = sw.sweep(spec, Path(tmp) / f"{attempt}", workers=workers, progress=False, timings=timings)
            whole[workers] = max(whole[workers], len(table) / (time.perf_counter() - t0))
            runs[workers] = max(runs[workers], len(table) / timings["runs_s"])
            busy[workers] = min(busy[workers], sum(row.get("wall_s", 0.0) for row in table))
    ratio = runs[2] / runs[1]
    slowdown = busy[2] / busy[1]
    return {**batched_throughput(quick),
            "sweep.runs_per_s_1_worker": {"value": runs[1], "unit": "runs/s"},
            "sweep.runs_per_s_2_workers": {"value": runs[2], "unit": "runs/s"},
            "sweep.scaling_2_over_1": {"value": ratio, "target": 1.8, "unit": f"x ({n} runs)", "met": ratio >= 1.8},
            "sweep.scaling_2_over_1_whole_call": {"value": whole[2] / whole[1],
                                                  "unit": "x (the same, cluster start and table included)"},
            "sweep.run_slowdown_2_workers": {
                "value": slowdown, "unit": "x (each run's own wall time with both cores busy over one core busy: "
                                           "what the cluster's other processes and the machine take, which "
                                           f"bounds the scaling at {2 / slowdown:.2f}x)"}}


def report(which: str = "all", as_json: bool = False, quick: bool = False) -> int:
    """``jointsim bench [WHICH]``: print the figures of one group (or all, each group as it finishes:
    the whole report takes minutes) or the operation counts; 1 while a target is missed."""
    if which == "opcount":
        from jointsim.analysis import opcount

        t = opcount.table()
        if as_json:
            print(json.dumps({"n": t["n"], "exponents": t["exponents"],
                              "ours": {str(n): v for n, v in t["ours"].items()}}, indent=2))
        else:
            print("Computation load (paper B Tab. 1): CasADi SX instructions of each controller, generic chain")
            print(opcount.markdown(t))
        vdc, lag = t["exponents"]["vdc"]["ours_total"], t["exponents"]["lagrangian"]["ours_total"]
        return 0 if vdc < lag else 1
    module = sys.modules[__name__]  # looked up when called: tests replace a group with a stand-in
    runs = {name: getattr(module, fn) for name, fn in GROUPS.items()}
    figures: dict[str, dict[str, Any]] = {}
    for name in runs if which == "all" else (which,):
        group = runs[name](quick=quick)
        figures.update(group)
        if not as_json:
            for fig_name, f in group.items():
                target = "" if f.get("target") is None else f"  (target {f['target']:.4g}, met: {f['met']})"
                print(f"{fig_name:40s} {f['value']:14.6g} {f['unit']}{target}", flush=True)
    missed = [k for k, f in figures.items() if not f.get("met", True)]
    if as_json:
        print(json.dumps(figures, indent=2))
    elif missed:
        print(f"targets missed: {', '.join(missed)}", file=sys.stderr)
    return 1 if missed else 0


GROUPS = {"core": "run_core", "flagship": "run_flagship", "sweep": "run_sweep_scaling", "acausal": "run_acausal",
          "arms": "run_arms"}  # `jointsim bench all` runs them in this order
