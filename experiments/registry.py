"""The runnable systems of the CLI: each a module with ``build(**overrides) -> Diagram``,
``DEFAULTS`` (simulate arguments), ``MAIN_SIGNALS`` (what the PNG shows) and optionally
``NATIVE = True`` (long runs: generated C unless the user says ``--no-native``)."""

from __future__ import annotations

import importlib
from types import ModuleType

from jointsim.components.block import ModelError, suggest

SYSTEMS: dict[str, str] = {
    "rotor_pd": "jointsim.experiments.rotor_pd",
    "joint_step": "jointsim.experiments.joint_step",
    "arm_free_swing": "jointsim.experiments.arm_free_swing",
    "joint_torque": "jointsim.experiments.joint_torque",
    "impact": "jointsim.experiments.impact",
    "joint_adaptive": "jointsim.experiments.joint_adaptive",
    "collision": "jointsim.experiments.collision",
    "z_sine_baffle": "jointsim.experiments.z_sine_baffle",
}


def load(name: str) -> ModuleType:
    if name not in SYSTEMS:
        raise ModelError(f"unknown system '{name}'{suggest(name, list(SYSTEMS))}")
    return importlib.import_module(SYSTEMS[name])


def describe(name: str) -> str:
    """The first sentence of the system module's docstring."""
    import re

    doc = " ".join((load(name).__doc__ or "").split())
    end = re.search(r"\.\s+[A-Z]", doc)  # "Tab. 2" is not the end of a sentence
    return doc if end is None else doc[: end.start() + 1]


def native_default(module: ModuleType, asked: bool | None = None) -> bool:
    """Whether runs of this system use generated C: what the user ``asked`` (--native / --no-native),
    else whether the system asks for it (``NATIVE``) and a C compiler is on PATH."""
    from jointsim.systems.codegen import compiler

    if asked is not None:
        return asked
    return bool(getattr(module, "NATIVE", False)) and compiler() is not None
