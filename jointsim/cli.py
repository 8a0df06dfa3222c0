"""The ``jointsim`` command: list | blocks | describe | run | analyse | export | identify | sweep |
bench. Bad input gives a one-line error and exit code 2, and leaves no output files behind (an output
folder is replaced as a whole, only after a run)."""

from __future__ import annotations

import argparse
import contextlib
import functools
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from jointsim.analysis.run_files import rerun_record, write_matrix, write_run
from jointsim.components.block import ModelError
from jointsim.experiments import registry
from jointsim.fmus import crash_report
from jointsim.fmus.ssp import to_ssp
from jointsim.systems.diagram import Diagram
from jointsim.systems.errors import SimulationError
from jointsim.systems.experiment import Experiment
from jointsim.systems.outputs import MARKER, output_folder, records_folder, reserve, save_partial, target
from jointsim.systems.overrides import parse_params
from jointsim.systems.results import Result
from jointsim.systems.simulate import streams_records
from jointsim.systems.user_file import canonical, is_user_file

from .cli_args import negative_values_attached, parser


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
    grammar = parser(__doc__ or "")
    arguments = negative_values_attached(sys.argv[1:] if argv is None else argv)
    args = grammar.parse_args(arguments)
    args.argv = arguments  # the command as given (run.json records it)
    if not getattr(args, "command", None):
        grammar.print_help()
        return 2
    try:
        folder = getattr(args, "out", None) if args.command in FOLDER_COMMANDS else None
        with reserve(folder) if folder else contextlib.nullcontext():  # refused now, not after the work
            return int(COMMANDS[args.command](args) or 0)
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
        print("\nfriction laws (DriveFriction(friction=...)):")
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
    experiment = registry.target(args.system, args.isolate, args.fmu_timeout, args.fmi_type)
    options = _system_options(experiment, args)
    if args.all:
        if experiment.run_all is None:
            raise ModelError(f"system '{args.system}' has no --all matrix")
        if args.set:
            raise ModelError("--all runs the embedded defaults; --set is not supported with it")
        runs, text = write_matrix(experiment.run_all, args.out, experiment.report)
        print(text)
        print(f"{runs} runs; wrote {Path(args.out) / 'metrics.json'}, {experiment.report} and the figure")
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
    with records_folder(args.out) as scratch, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = diagram.simulate(config=run, progress=True if args.progress else None,
                                  stream_to=scratch if streams_records(diagram, run) else None)
        return _finish_run(args, experiment, diagram, options, result)


def _finish_run(args: argparse.Namespace, experiment: Experiment, diagram: Diagram, options: dict[str, object],
                result: Result) -> int:
    """Write a finished run's files into --out (replaced whole) and say what was written."""
    rerun = rerun_record(args.argv, args.set, result, args.t_end if args.t_end is not None else diagram.run.t_end,
                         args.output_step, options)
    with output_folder(args.out) as stage:
        written = write_run(stage, args.system, result, experiment, diagram, rerun, args.csv)
    out = Path(args.out)
    print(f"{args.system}: {len(result.time)} records to t = {result.time[-1]:g} s, "
          f"{result.info['engine']} engine, {result.info['wall_time_s']:.3f} s wall")
    if "ended_early" in result.info:
        print(f"  ended before t_end: {result.info['ended_early']}")
    for path in written:
        print(f"  wrote {out / path.relative_to(stage)}")
    return 0


def cmd_analyse(args: argparse.Namespace) -> int:
    from jointsim.analysis import report

    experiment = registry.load(args.system)
    if experiment.analyse_matrix is not None:
        if args.set:
            raise ModelError(f"analyse {args.system} runs its embedded matrix; --set is not supported")
        runs, text = write_matrix(experiment.analyse_matrix, args.out, "analysis.md")
        print(text)
        print(f"{runs} runs analysed; wrote {Path(args.out) / 'analysis.json'}, analysis.md")
        return 0
    report.require_loops(experiment, args.system)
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
    from jointsim.fmus.export import export_fmu, signal_outputs

    experiment = registry.load(args.system)
    diagram = experiment.build(**_system_options(experiment, args))
    params = parse_params(diagram, args.set)  # the FMU's parameter start values; the diagram is not changed
    if args.ssp:
        if args.fmi != "2":
            raise ModelError("--ssp writes FMI 2.0 components (fmpy's SSP simulator runs FMI 2)")
        path = to_ssp(diagram, args.ssp, params=params)
        print(f"wrote {path} (SSP 1.0, {len(diagram.flatten().blocks)} FMI 2.0 components)")
        return 0
    outputs = signal_outputs(diagram, experiment.main_signals)
    path = export_fmu(diagram, args.out, outputs=outputs, fmi_version=int(args.fmi), params=params)
    print(f"wrote {path} (FMI {args.fmi}.0 co-simulation; outputs: {', '.join(outputs or ['all signals'])})")
    return 0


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


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "list": cmd_list, "blocks": cmd_blocks, "describe": cmd_describe, "run": cmd_run, "analyse": cmd_analyse,
    "export": cmd_export, "identify": cmd_identify, "sweep": cmd_sweep, "bench": cmd_bench}
