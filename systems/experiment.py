"""An experiment as a value: how to build its diagram, what to show, how to judge a run, which
loops and ports to analyse, and the command-line options it adds. The CLI, the analysis report
and the sweeps read these fields; nothing probes a module for attributes."""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .codegen import compiler

if TYPE_CHECKING:
    from .diagram import Diagram
    from .results import Result


@dataclass(frozen=True)
class Option:
    """A command-line option of ``jointsim run`` / ``export``: ``--flag VALUE`` passes
    ``key=convert(VALUE)`` to the experiment's build."""

    flag: str
    key: str
    help: str
    choices: tuple[str, ...] | None = None  # listed in --help; the build rejects others, with a suggestion
    convert: Callable[[str], Any] = str
    strict: bool = False  # argparse itself refuses values outside ``choices`` (for values a build cannot name)


@dataclass(frozen=True)
class Experiment:
    """One runnable system (a paper experiment or a demonstration)."""

    name: str
    build: Callable[..., Diagram]
    description: str = ""
    main_signals: tuple[str, ...] = ()  # what the run's figure shows
    metrics: Callable[[Result, Diagram], dict[str, Any]] | None = None
    loops: Mapping[str, dict[str, Any]] = field(default_factory=dict)  # `jointsim analyse`: loop specs
    passivity: Mapping[str, dict[str, Any]] = field(default_factory=dict)  # port specs
    native: bool = False  # long runs: generated C unless the user says --no-native
    options: tuple[Option, ...] = ()
    run_all: Callable[[Path], list[dict[str, Any]]] | None = None  # `--all`: the comparison matrix
    report: str = ""  # the Markdown file run_all writes
    analyse_matrix: Callable[[Path], list[dict[str, Any]]] | None = None  # `analyse` runs its own matrix
    tracking: Mapping[str, str] = field(default_factory=dict)  # output signal -> its reference (step metrics)

    def uses_native(self, asked: bool | None = None) -> bool:
        """Whether runs use generated C: what the user ``asked`` (--native / --no-native), else
        ``native`` when a C compiler is on PATH."""
        return asked if asked is not None else self.native and compiler() is not None

    @property
    def summary(self) -> str:
        """The first sentence of the description ("Tab. 2" does not end one)."""
        doc = " ".join(self.description.split())
        end = re.search(r"\.\s+[A-Z]", doc)
        return doc if end is None else doc[: end.start() + 1]
