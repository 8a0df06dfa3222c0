"""The runnable systems of the CLI by name: each module of jointsim.experiments that defines
``EXPERIMENT``, a ``jointsim.systems.experiment.Experiment`` value (build, loops, metrics, report,
options), is one."""

from __future__ import annotations

import importlib
import pkgutil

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

