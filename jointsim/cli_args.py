"""The ``jointsim`` command line's grammar: its commands, their arguments and help (argparse), and
the one rewrite argparse needs (a negative number after a value flag). jointsim.cli dispatches."""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence

from jointsim.analysis.run_files import CSV_AUTO_BYTES
from jointsim.analysis.sweep import BATCHED_FROM
from jointsim.components.block import ModelError
from jointsim.experiments import registry
from jointsim.fmus.isolation import DEFAULT_TIMEOUT
from jointsim.systems.rate_groups import parse_method
from jointsim.systems.stepper import METHODS

METHOD_HELP = (f"{', '.join(METHODS)}, or a multirate spec such as 'arm, joint*/hd: rk4@200e-6; joint*/motor: exact; "
               "rk4' (README, Multirate integration)")

VALUE_FLAGS = ("--step", "--t-end", "--output-step")  # numbers that may be negative (then refused with a reason)
_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def negative_values_attached(argv: Sequence[str]) -> list[str]:
    """'--step -1e-3' as '--step=-1e-3': argparse takes '-1e-3' for an option and says only
    'expected one argument'; attached, the value reaches the check that says what is wrong."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in VALUE_FLAGS and _NUMBER.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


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


def parser(description: str) -> argparse.ArgumentParser:
    """Every command and its arguments; ``args.command`` names the one given."""
    p = argparse.ArgumentParser(prog="jointsim", description=description)
    sub = p.add_subparsers(dest="command")
    sp = sub.add_parser("list", help="list the runnable systems")

    sp = sub.add_parser("blocks", help="the block catalogue: ports, states and parameters with units")
    sp.add_argument("name", nargs="?", help="one block (class name), e.g. DriveFriction")
    sp.add_argument("--markdown", action="store_true", help="the whole catalogue as Markdown (docs/blocks.md)")

    sp = sub.add_parser("describe", help="a system's blocks, its parameters as --set names, and its wiring")
    sp.add_argument("system", help=SYSTEM_HELP)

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
    sp.add_argument("--method", type=method_arg, metavar="METHOD",
                    help=f"integration method of every state (default: the system's run): {METHOD_HELP}")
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

    sp = sub.add_parser("analyse", help="loop margins and passivity of a system, as margins.json + report.html")
    _system_arguments(sp)
    sp.add_argument("--step", type=float, help="base step [s] of the run and of the linearised model "
                                               "(default: the system's, as `run` uses)")
    sp.add_argument("--method", type=method_arg, metavar="METHOD",
                    help=f"integration method of the linearised model (default: the system's, as `run` uses): "
                         f"{METHOD_HELP}")
    sp.add_argument("--t-op", type=float, metavar="T",
                    help="linearise every loop and port at time T [s] of the run (default: each spec's own t_op, "
                         "else the start, solved for a steady state)")
    sp.add_argument("--friction", choices=["sliding", "held"],
                    help="friction stuck at the operating point: linearised sliding (its law's slope at zero speed; "
                         "the default) or held (a rigid lock, no loop gain through it)")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")

    sp = sub.add_parser("export", help="export a system's closed-loop run as an FMI 2.0 or 3.0 co-simulation FMU, "
                                        "or as an SSP")
    _system_arguments(sp)
    _experiment_options(sp)
    sp.add_argument("--fmi", choices=["2", "3"], default="2", help="FMI version: 2.0 (default) or 3.0")
    target = sp.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", help="the .fmu file to write (the whole closed loop as one FMU)")
    target.add_argument("--ssp", help="the .ssp file to write (one FMU per block + SystemStructure.ssd)")
    sp.set_defaults(all=False)

    sp = sub.add_parser("identify", help="fit friction models (paper A) to measured or simulated data")
    sp.add_argument("data", nargs="?", help="CSV with velocity[rad/s], torque[N.m], optional joint, direction")
    sp.add_argument("--simulate", action="store_true", help="run the paper's identification experiment first")
    sp.add_argument("--params", default="paper_a_drives",
                    help="parameter set of the simulated arm (default: paper A Tab. 2's drive friction)")
    sp.add_argument("--joints", default="1,2,3,4", help="joints to identify in simulation (1-based)")
    sp.add_argument("--trials", type=int, default=3, help="trials per velocity and direction")
    sp.add_argument("--out", default="out", help="output folder (default ./out)")

    sp = sub.add_parser("sweep", help="parameter sweeps on a dask.distributed cluster")
    sp.add_argument("system", help=SYSTEM_HELP)
    sp.add_argument("--grid", action="append", default=[], metavar="BLOCK.PARAM=V1,V2,...[UNIT]")
    sp.add_argument("--samples", type=int, default=0, help="Monte-Carlo samples of the --vary distributions")
    sp.add_argument("--vary", action="append", default=[], metavar="BLOCK.PARAM=uniform(A,B)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--t-end", type=float, help="end time of every run [s]")
    sp.add_argument("--method", type=method_arg, default="rk4", metavar="METHOD",
                    help=f"integration method of every run: {METHOD_HELP}")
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

    sp = sub.add_parser("bench", help="benchmarks that print their figures")
    sp.add_argument("which", nargs="?", default="all",
                    choices=["all", "core", "opcount", "flagship", "sweep", "acausal", "arms"],
                    help="all (default): core, flagship, sweep, acausal and arms, every speed target in one report")
    sp.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    sp.add_argument("--quick", action="store_true", help="shorter runs (for smoke tests)")
    return p


def method_arg(text: str) -> str:
    """--method's value: a method name or a multirate spec (systems.rate_groups), checked here."""
    try:
        parse_method(text)
    except ModelError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text
