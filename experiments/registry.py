"""The runnable systems of the CLI by name: each module of jointsim.experiments that defines
``EXPERIMENT``, a ``jointsim.systems.experiment.Experiment`` value (build, loops, metrics, report,
options), is one."""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

from jointsim.components.block import ModelError, suggest
from jointsim.systems.experiment import Experiment, Option
from jointsim.systems.user_file import is_user_file, load_file


def _discover() -> dict[str, str]:
    """Name -> module path of every module in jointsim.experiments that defines an ``EXPERIMENT``
    (so a new experiment is one new file), in the order of their names."""
    import jointsim.experiments as package

    found = {}
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
        path = f"{package.__name__}.{info.name}"
        experiment = vars(importlib.import_module(path)).get("EXPERIMENT")
        if isinstance(experiment, Experiment):
            found[experiment.name] = path
    return found


SYSTEMS: dict[str, str] = _discover()


def load(name: str) -> Experiment:
    """A registered system by name, or a user's diagram file ``my_model.py[:NAME]`` (systems.user_file)."""
    if is_user_file(name):
        return load_file(name)
    if ".urdf" in name and (name.endswith(".urdf") or ".urdf:" in name):  # any arm: FILE.urdf[:TOOL_FRAME]
        from jointsim.experiments.urdf_arm import experiment

        return experiment(name)
    if name not in SYSTEMS:
        raise ModelError(f"unknown system '{name}'{suggest(name, list(SYSTEMS))}; a diagram of your own: "
                         "FILE.py[:build]")
    return importlib.import_module(SYSTEMS[name]).EXPERIMENT


def describe(name: str) -> str:
    """The first sentence of the system's description."""
    return load(name).summary


def options() -> dict[str, tuple[Option, list[str]]]:
    """Every command-line option the registered systems add: flag -> (option, the systems that take it)."""
    found: dict[str, tuple[Option, list[str]]] = {}
    for name in SYSTEMS:
        for opt in load(name).options:
            found.setdefault(opt.flag, (opt, []))[1].append(name)
    return found


def file_target(path: str, isolate: bool = False, fmu_timeout: float | None = None,
                fmi_type: str | None = None) -> Experiment:
    """A run target from a file: an SSP (its FMUs and connections) or a single FMU, with the run its
    DefaultExperiment gives (``isolate``: each FMU in a child process, ``fmu_timeout`` s per call)."""
    from jointsim.fmus import FMUBlock
    from jointsim.fmus.isolation import DEFAULT_TIMEOUT
    from jointsim.fmus.ssp import from_ssp
    from jointsim.systems.diagram import Diagram
    from jointsim.systems.run_config import RunConfig

    timeout = DEFAULT_TIMEOUT if fmu_timeout is None else fmu_timeout

    def build() -> Diagram:
        if path.endswith(".ssp"):
            return from_ssp(path, isolate=isolate, fmu_timeout=timeout)
        d = Diagram("fmu")
        block = d.add(FMUBlock("fmu", path, input_defaults=True, isolate=isolate, fmu_timeout=timeout,
                               fmi_type=fmi_type))
        d.run = RunConfig(t_end=block.default_t_end or None, step=block.default_step or None)
        return d

    return Experiment(path, build, f"the file {path}")


def target(system: str, isolate: bool = False, fmu_timeout: float | None = None,
           fmi_type: str | None = None) -> Experiment:
    """What ``jointsim run SYSTEM`` runs: a registered system or diagram file by name, or an .fmu / .ssp
    file (``isolate``, ``fmu_timeout`` and ``fmi_type`` apply to files only, and are refused otherwise)."""
    if fmu_timeout is not None and not isolate:
        raise ModelError("--fmu-timeout needs --isolate: an FMU call in this process cannot be stopped; "
                         "with --isolate each FMU runs in a child process that can")
    if fmi_type and not system.endswith(".fmu"):
        raise ModelError("--fmi-type chooses the interface of an .fmu file")
    if system.endswith((".fmu", ".ssp")):
        return file_target(system, isolate, fmu_timeout, fmi_type)
    return load(system)


def file_timing(path: str, diagram: Any, t_end: float | None, step: float | None) -> str:
    """An FMU's or SSP's run length and step: those given, else what the file's DefaultExperiment (and
    an SSP's step-size hints) say; the line saying what was taken ('' when both were given); one line
    naming what is still missing."""
    kind = "SSP" if path.endswith(".ssp") else "FMU"
    given = {"t_end": t_end, "step": step}
    missing = [flag for flag, key in (("--t-end", "t_end"), ("--step", "step"))
               if given[key] is None and getattr(diagram.run, key) is None]
    if missing:
        raise ModelError(f"running {path} needs {' and '.join(missing)}: its {kind} declares no "
                         + " nor ".join({"--t-end": "stopTime", "--step": "stepSize"}[m] for m in missing))
    taken = [f"{key} {getattr(diagram.run, key):g} s" for key in ("t_end", "step") if given[key] is None]
    return f"{path}: {', '.join(taken)} from the {kind}'s DefaultExperiment" if taken else ""
