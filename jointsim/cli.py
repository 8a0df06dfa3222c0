"""The ``jointsim`` command: list | blocks | describe | run | analyse | export | identify | sweep |
bench. Bad input gives a one-line error and exit code 2, and leaves no output files behind (an output
folder is replaced as a whole, only after a run)."""

from __future__ import annotations

import argparse
import contextlib
import functools
import re
import signal
import sys
import threading
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

from jointsim.analysis.run_files import CSV_AUTO_BYTES, write_run
from jointsim.analysis.sweep import BATCHED_FROM
from jointsim.components.block import ModelError
from jointsim.experiments import registry
from jointsim.fmus import crash_report
from jointsim.fmus.isolation import DEFAULT_TIMEOUT
from jointsim.fmus.ssp import to_ssp
from jointsim.systems.diagram import Diagram
from jointsim.systems.errors import SimulationError
from jointsim.systems.experiment import Experiment
from jointsim.systems.outputs import MARKER, output_folder, records_folder, reserve, save_partial, target
from jointsim.systems.overrides import parse_params
from jointsim.systems.results import Result
from jointsim.systems.stepper import METHODS
from jointsim.systems.user_file import canonical, is_user_file

VALUE_FLAGS = ("--step", "--t-end", "--output-step")  # numbers that may be negative (then refused with a reason)
_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _negative_values_attached(argv: Sequence[str]) -> list[str]:
    """'--step -1e-3' as '--step=-1e-3': argparse takes '-1e-3' for an option and says only
    'expected one argument'; attached, the value reaches the check that says what is wrong."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in VALUE_FLAGS and _NUMBER.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM unwinds like Ctrl-C, so staging folders and temporary files are removed on the way."""
    raise KeyboardInterrupt


# their --out is a folder: checked (systems.outputs.check_out) and locked for the whole command by _main
FOLDER_COMMANDS = ("run", "analyse", "identify", "sweep")


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; returns the exit code. SIGTERM's handler is jointsim's only while it runs."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main_thread else None
    try:
        with crash_report.sigterm_watchdog() if in_main_thread else contextlib.nullcontext():
            return _main(argv)
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    arguments = _negative_values_attached(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(arguments)
    args.argv = arguments  # the command as given (run.json records it)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        folder = getattr(args, "out", None) if args.command in FOLDER_COMMANDS else None
        with reserve(folder) if folder else contextlib.nullcontext():  # refused now, not after the work
            return int(args.func(args) or 0)
    except BrokenPipeError:  # `jointsim blocks | head`: the reader has what it wanted
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("jointsim: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if _interrupted(exc):  # Ctrl-C inside CasADi or its numpy conversion arrives wrapped
            print("jointsim: interrupted", file=sys.stderr)
            return 130
        if isinstance(exc, SimulationError):
            if exc.result is not None and getattr(args, "out", None):
                kept = (target(args.out) / MARKER).exists()
                path = save_partial(args.out, exc.result.write_npz)
                print(f"jointsim: partial result saved to {path}"
                      + (" (the previous complete output beside it is kept)" if kept else ""), file=sys.stderr)
            print(f"jointsim: error: {exc}", file=sys.stderr)
            return 1
        if isinstance(exc, (ModelError, ValueError, OSError)):
            print(f"jointsim: error: {exc}", file=sys.stderr)
            return 2
        raise


def _interrupted(exc: BaseException) -> bool:
    """True when a Ctrl-C caused this exception (CasADi and numpy wrap KeyboardInterrupt)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt) or "keyboardinterrupt" in str(seen).lower():
            return True
        seen = seen.__cause__ or seen.__context__
    return False


SYSTEM_HELP = "system name (see `jointsim list`), or your own diagram file FILE.py[:build]"


def _system_arguments(sp: argparse.ArgumentParser, what: str = SYSTEM_HELP) -> None:
    """The system to act on and its parameter overrides (run, analyse, export)."""
    sp.add_argument("system", help=what)
    sp.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE[UNIT]",
                    help="override a parameter (repeatable)")


def _experiment_options(sp: argparse.ArgumentParser) -> None:
    """The options the registered experiments add (each says which systems take it)."""
    for flag, (opt, systems) in registry.options().items():
        values = f": {' | '.join(opt.choices)}" if opt.choices else ""
        sp.add_argument(flag, dest=opt.key, choices=opt.choices if opt.strict else None,
                        help=f"{', '.join(systems)}: {opt.help}{values}")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jointsim", description=__doc__)
    sub = p.add_subparsers(dest="command")
    sp = sub.add_parser("list", help="list the runnable systems")
    sp.set_defaults(func=cmd_list)

    sp = sub.add_parser("blocks", help="the block catalogue: ports, states and parameters with units")
    sp.add_argument("name", nargs="?", help="one block (class name), e.g. HarmonicDrive")
    sp.add_argument("--markdown", action="store_true", help="the whole catalogue as Markdown (docs/blocks.md)")
    sp.set_defaults(func=cmd_blocks)

    sp = sub.add_parser("describe", help="a system's blocks, its parameters as --set names, and its wiring")
    sp.add_argument("system", help=SYSTEM_HELP)
    sp.set_defaults(func=cmd_describe)

    sp = sub.add_parser("run", help="run a system (or an .fmu / .ssp file) and write results + a figure")
    _system_arguments(sp, f"{SYSTEM_HELP}, or an .fmu or .ssp file")
    sp.add_argument("--t-end", type=float, help="end time [s]")
    sp.add_argument("--step", type=float, help="base step [s]")
    sp.add_argument("--output-step", type=float, help="recording interval [s]")
    sp.add_argument("--engine", choices=["auto", "compiled", "stepwise"],
                    help="auto (default: compiled when every block is symbolic), compiled or stepwise")
    sp.add_argument("--isolate", action="store_true",
                    help="run an .fmu/.ssp file's FMUs in child processes: a crash or hang becomes an error")
    sp.add_argument("--fmu-timeout", type=float, metavar="S",
                    help=f"with --isolate: seconds one FMU call may take (default {DEFAULT_TIMEOUT:g})")
    sp.add_argument("--fmi-type", choices=["CoSimulation", "ModelExchange"],
                    help="an .fmu file that offers both interfaces: which one to run (default CoSimulation)")
    sp.add_argument("--method", choices=list(METHODS), help="integration method (default: the system's run, rk4)")
    sp.add_argument("--native", action=argparse.BooleanOptionalAction, default=None,
                    help="compiled engine in generated C (gcc; cached by content hash); default: on for the "
                         "systems with long runs (collision, z_sine_baffle) when gcc is present")
    sp.add_argument("--inline-parameters", action="store_true",
                    help="compiled engine: parameter values as constants in the equations (faster; a new "
                         "build for every new set of values)")
    sp.add_argument("--progress", action="store_true", help="force the progress bar on")
    sp.add_argument("--csv", action="store_true",
                    help=f"write result.csv whatever its size (default: only up to {CSV_AUTO_BYTES / 1e6:g} MB; "
                         "result.npz always holds every record)")
    _experiment_options(sp)
    with_all = [n for n in registry.SYSTEMS if registry.load(n).run_all is not None]
    sp.add_argument("--all", action="store_true", help=f"the full comparison matrix ({', '.join(with_all)})")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("analyse", help="loop margins and passivity of a system, as margins.json + report.html")
    _system_arguments(sp)
    sp.add_argument("--step", type=float, help="base step [s] of the run and of the linearised model "
                                               "(default: the system's, as `run` uses)")
    sp.add_argument("--method", choices=list(METHODS), help="integration method of the linearised model "
                                                            "(default: the system's, as `run` uses)")
    sp.add_argument("--t-op", type=float, metavar="T",
                    help="linearise every loop and port at time T [s] of the run (default: each spec's own t_op, "
                         "else the start, solved for a steady state)")
    sp.add_argument("--friction", choices=["sliding", "held"],
                    help="friction stuck at the operating point: linearised sliding (its law's slope at zero speed; "
                         "the default) or held (a rigid lock, no loop gain through it)")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")
    sp.set_defaults(func=cmd_analyse)

    sp = sub.add_parser("export", help="export a system's closed-loop run as an FMI 2.0 or 3.0 co-simulation FMU, "
                                        "or as an SSP")
    _system_arguments(sp)
    _experiment_options(sp)
    sp.add_argument("--fmi", choices=["2", "3"], default="2", help="FMI version: 2.0 (default) or 3.0")
    target = sp.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", help="the .fmu file to write (the whole closed loop as one FMU)")
    target.add_argument("--ssp", help="the .ssp file to write (one FMU per block + SystemStructure.ssd)")
    sp.set_defaults(func=cmd_export, all=False)

    sp = sub.add_parser("identify", help="fit friction models (paper A) to measured or simulated data")
    sp.add_argument("data", nargs="?", help="CSV with velocity[rad/s], torque[N.m], optional joint, direction")
    sp.add_argument("--simulate", action="store_true", help="run the paper's identification experiment first")
    sp.add_argument("--params", default="paper_a_drives",
                    help="parameter set of the simulated arm (default: paper A Tab. 2's drive friction)")
    sp.add_argument("--joints", default="1,2,3,4", help="joints to identify in simulation (1-based)")
    sp.add_argument("--trials", type=int, default=3, help="trials per velocity and direction")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")
    sp.set_defaults(func=cmd_identify)

    sp = sub.add_parser("sweep", help="parameter sweeps on a dask.distributed cluster")
    sp.add_argument("system", help=SYSTEM_HELP)
    sp.add_argument("--grid", action="append", default=[], metavar="BLOCK.PARAM=V1,V2,...[UNIT]")
    sp.add_argument("--samples", type=int, default=0, help="Monte-Carlo samples of the --vary distributions")
    sp.add_argument("--vary", action="append", default=[], metavar="BLOCK.PARAM=uniform(A,B)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--t-end", type=float, help="end time of every run [s]")
    sp.add_argument("--method", choices=list(METHODS), default="rk4", help="integration method of every run")
    sp.add_argument("--native", action=argparse.BooleanOptionalAction, default=None,
                    help="runs in generated C (built once per worker; ~20x faster on the arm systems); "
                         "default as for `jointsim run`")
    sp.add_argument("--batched", action=argparse.BooleanOptionalAction, default=None,
                    help="with --native: four runs per native call on vector registers (the same results bit for "
                         "bit, ~1.9x the runs per core; its kernel is built once, ~50 s for collision); default: "
                         f"on from {BATCHED_FROM} runs per worker")
    sp.add_argument("--scheduler", help="tcp://HOST:PORT of an existing dask scheduler")
    sp.add_argument("--workers", type=int, help="local workers (default: one per core)")
    sp.add_argument("--track", action="append", default=[], metavar="SIGNAL=REFERENCE",
                    help="step-response metrics of SIGNAL following REFERENCE in every run: SIGNAL.overshoot_pct, "
                         ".settling_time_s, .steady_error, .rms_error, .settled (e.g. plant.phi=ref.y)")
    sp.add_argument("--metric", help="the column the figure shows (checked before the runs)")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")
    sp.set_defaults(func=cmd_sweep)

    sp = sub.add_parser("bench", help="benchmarks that print their figures")
    sp.add_argument("which", nargs="?", default="all",
                    choices=["all", "core", "opcount", "flagship", "sweep", "acausal", "arms"],
                    help="all (default): core, flagship, sweep, acausal and arms, every speed target in one report")
    sp.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    sp.add_argument("--quick", action="store_true", help="shorter runs (for smoke tests)")
    sp.set_defaults(func=cmd_bench)
    return p


def cmd_list(args: argparse.Namespace) -> int:
    for name in registry.SYSTEMS:
        print(f"{name:16s} {registry.describe(name)}")
    return 0


def cmd_blocks(args: argparse.Namespace) -> int:
    from . import catalogue

    laws = {e.name: e for e in catalogue.friction_laws()}
    if args.name in laws:
        print(catalogue.text(laws[args.name]))
    elif args.name:
        print(catalogue.text(catalogue.entry(catalogue.find(args.name))))
    elif args.markdown:
        print(catalogue.markdown(catalogue.entries()))
    else:
        for e in catalogue.entries():
            print(f"{e.name:26s} {e.summary}")
        print("\nfriction laws (HarmonicDrive(friction=...)):")
        for e in catalogue.friction_laws():
            print(f"{e.name:26s} {e.summary}")
    return 0


def cmd_describe(args: argparse.Namespace) -> int:
    from . import catalogue

    experiment = registry.load(args.system)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        print(catalogue.describe(experiment.build()))
    return 0


def _system_options(experiment: Experiment, args: argparse.Namespace) -> dict[str, object]:
    """The experiment options given on the command line, converted for its build."""
    options: dict[str, object] = {}
    own = {opt.flag: opt for opt in experiment.options}
    for flag, (opt, _systems) in registry.options().items():
        value = getattr(args, opt.key, None)
        if value is None:
            continue
        if flag not in own:
            raise ModelError(f"system '{args.system}' has no {flag} option")
        options[opt.key] = own[flag].convert(value)
    return options


def cmd_run(args: argparse.Namespace) -> int:
    if args.fmu_timeout is not None and not args.isolate:
        raise ModelError("--fmu-timeout needs --isolate: an FMU call in this process cannot be stopped; "
                         "with --isolate each FMU runs in a child process that can")
    if args.fmi_type and not args.system.endswith(".fmu"):
        raise ModelError("--fmi-type chooses the interface of an .fmu file")
    if args.system.endswith((".fmu", ".ssp")):
        experiment = registry.file_target(args.system, args.isolate,
                                          DEFAULT_TIMEOUT if args.fmu_timeout is None else args.fmu_timeout,
                                          args.fmi_type)
    else:
        experiment = registry.load(args.system)
    options = _system_options(experiment, args)
    if args.all:
        if experiment.run_all is None:
            raise ModelError(f"system '{args.system}' has no --all matrix")
        if args.set:
            raise ModelError("--all runs the embedded defaults; --set is not supported with it")
        with output_folder(args.out) as stage:
            table = experiment.run_all(stage)
            report_text = (stage / experiment.report).read_text()
        print(report_text)
        print(f"{len(table)} runs; wrote {Path(args.out) / 'metrics.json'}, {experiment.report} and the figure")
        return 0
    diagram = experiment.build(**options)
    if args.system.endswith((".fmu", ".ssp")):
        said = registry.file_timing(args.system, diagram, args.t_end, args.step)
        if said:
            print(said, file=sys.stderr)
    # the run: the experiment's, with the flags and --set over it (the built diagram is not changed)
    run = diagram.run.updated(t_end=args.t_end, step=args.step, output_step=args.output_step, engine=args.engine,
                              method=args.method, native=experiment.uses_native(args.native),
                              inline_parameters=args.inline_parameters or None,
                              params=parse_params(diagram, args.set))
    # the compiled engine streams its records to disk beside --out (flat memory on long runs);
    # result.npz is written from them, then they go
    symbolic = all(b.is_symbolic for b in diagram.flatten().blocks.values())
    with records_folder(args.out) as scratch, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = diagram.simulate(config=run, progress=True if args.progress else None,
                                  stream_to=scratch if symbolic and run.engine != "stepwise" else None)
        return _finish_run(args, experiment, diagram, options, result)


def _finish_run(args: argparse.Namespace, experiment: Experiment, diagram: Diagram, options: dict[str, object],
                result: Result) -> int:
    """Write a finished run's files into --out (replaced whole) and say what was written."""
    rerun = {"command": ["jointsim", *args.argv], "sets": list(args.set),
             "t_end": float(result.time[-1]) if len(result.time) else None,
             "t_end_asked": args.t_end if args.t_end is not None else diagram.run.t_end,
             "step": result.info.get("step"), "output_step": args.output_step, "method": result.info.get("method"),
             "engine": result.info.get("engine"), "native": result.info.get("native"), "options": options}
    with output_folder(args.out) as stage:
        written = write_run(stage, args.system, result, experiment, diagram, rerun, args.csv)
    out = Path(args.out)
    written = [out / p.relative_to(stage) for p in written]
    print(f"{args.system}: {len(result.time)} records to t = {result.time[-1]:g} s, "
          f"{result.info['engine']} engine, {result.info['wall_time_s']:.3f} s wall")
    if "ended_early" in result.info:
        print(f"  ended before t_end: {result.info['ended_early']}")
    for path in written:
        print(f"  wrote {path}")
    return 0


def cmd_analyse(args: argparse.Namespace) -> int:
    from jointsim.analysis import report

    experiment = registry.load(args.system)
    if experiment.analyse_matrix is not None:
        if args.set:
            raise ModelError(f"analyse {args.system} runs its embedded matrix; --set is not supported")
        with output_folder(args.out) as stage:
            rows = experiment.analyse_matrix(stage)
            text = (stage / "analysis.md").read_text()
        print(text)
        print(f"{len(rows)} runs analysed; wrote {Path(args.out) / 'analysis.json'}, analysis.md")
        return 0
    if not experiment.loops and not experiment.passivity:
        hint = (" (in the file: EXPERIMENT = Experiment(name, build, loops={'position': {'at': 'plant.tau', "
                "'kind': 'joint position'}}), as examples/my_rotor.py does)") if is_user_file(args.system) else ""
        raise ModelError(f"system '{args.system}' declares no loops to analyse{hint}")
    diagram = experiment.build()
    run = diagram.run.updated(step=args.step, method=args.method, params=parse_params(diagram, args.set))
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = report.analyse(experiment, diagram, native=experiment.uses_native(), config=run, t_op=args.t_op,
                                 friction=args.friction)
    with output_folder(args.out) as stage:
        written = [Path(args.out) / p.relative_to(stage) for p in report.write(args.system, results, stage, diagram)]
    for line in report.console_lines(results):
        print(line)
    print(f"analysed in {time.perf_counter() - started:.2f} s")
    for path in written:
        print(f"  wrote {path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from jointsim.fmus.export import export_fmu

    experiment = registry.load(args.system)
    diagram = experiment.build(**_system_options(experiment, args))
    params = parse_params(diagram, args.set)  # the FMU's parameter start values; the diagram is not changed
    if args.ssp:
        if args.fmi != "2":
            raise ModelError("--ssp writes FMI 2.0 components (fmpy's SSP simulator runs FMI 2)")
        path = to_ssp(diagram, args.ssp, params=params)
        print(f"wrote {path} (SSP 1.0, {len(diagram.flatten().blocks)} FMI 2.0 components)")
        return 0
    outputs = [s for s in experiment.main_signals if _is_signal(diagram, s)] or None  # states are not outputs
    path = export_fmu(diagram, args.out, outputs=outputs, fmi_version=int(args.fmi), params=params)
    print(f"wrote {path} (FMI {args.fmi}.0 co-simulation; outputs: {', '.join(outputs or ['all signals'])})")
    return 0


def _is_signal(diagram: Diagram, name: str) -> bool:
    """Whether ``name`` is a port's signal of ``diagram`` (a main signal may also be a recorded state)."""
    try:
        leaf = diagram.resolve(name)
        path, port = leaf.split(".", 1)
        return port in diagram.flatten().blocks[path].outputs_spec
    except (ModelError, KeyError, ValueError):
        return False


def cmd_identify(args: argparse.Namespace) -> int:
    from jointsim.experiments.friction_rig import identify

    return identify(Path(args.out), args.data, args.simulate, args.params, args.joints, args.trials)


def cmd_sweep(args: argparse.Namespace) -> int:
    from jointsim.analysis import sweep as sw

    native = registry.load(args.system).uses_native(args.native)
    system = canonical(args.system) if is_user_file(args.system) else args.system
    spec = sw.spec_of_command(functools.partial(registry.load, system), args.grid, args.vary, args.samples,
                              args.seed, args.t_end, args.method, native, args.track, args.batched, args.workers,
                              args.metric)
    started = time.perf_counter()
    with output_folder(args.out) as stage:  # replaced whole; a second sweep on the folder is refused
        timings: dict[str, float] = {}
        table = sw.sweep(spec, stage, args.scheduler, args.workers, metric=args.metric, timings=timings)
    print(sw.summary(table, args.metric, time.perf_counter() - started, timings, Path(args.out) / "sweep.csv"))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    return bench.report(args.which, as_json=args.json, quick=args.quick)
