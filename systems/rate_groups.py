"""Multirate integration as a run's method: which continuous blocks integrate at which period, by
which method. A method is one string, so it travels unchanged through a RunConfig, the CLI, the
engine cache, linearisation and FMU export:

    "rk4"                                                   every state by RK4 at the base step
    "arm, joint*/hd, box: rk4@200e-6; joint*/motor: exact; rk4"

Groups are separated by ``;``: block-path patterns (fnmatch, comma or space separated), a colon,
the method and optionally ``@`` the group's period in seconds (a multiple of the base step that
divides the hyperperiod; default: the base step). The one segment without a colon is the method of
every other continuous block (default rk4). Semantics (README, "Multirate integration"): a group
with a longer period takes one step of its method over its period from the states at its start,
seeing every other state and every sampled output held there; at the base steps between, its states
are the method's continuous extension (systems.integrators.Integrator.dense)."""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass

from jointsim.components.block import ModelError

from .integrators import INTEGRATORS

_PER_SECOND = {"s": 1.0, "ms": 1e3, "us": 1e6}  # divided by: 200 / 1e6 is the double nearest 200 us


@dataclass(frozen=True)
class RateGroup:
    """Continuous blocks matched by ``patterns``, integrated by ``method`` every ``period`` seconds
    (None: the base step)."""

    patterns: tuple[str, ...]
    method: str
    period: float | None = None

    def __str__(self) -> str:
        return f"{', '.join(self.patterns)}: {self.method}" + (f"@{self.period!r}" if self.period else "")


@dataclass(frozen=True)
class MethodSpec:
    """A run's integration: ``groups`` first (a block joins the first group that matches it), then
    ``default`` for the rest at the base step."""

    default: str
    groups: tuple[RateGroup, ...] = ()

    @property
    def methods(self) -> tuple[str, ...]:
        return (self.default, *(g.method for g in self.groups))

    def __str__(self) -> str:
        return "; ".join([*map(str, self.groups), self.default]) if self.groups else self.default


def parse_method(spec: str) -> MethodSpec:
    """The MethodSpec a method string describes; a ModelError naming the bad part otherwise."""
    if not isinstance(spec, str) or not spec.strip():
        raise ModelError(f"integration method must be a name or a multirate spec, got {spec!r}")
    default, groups = None, []
    for part in (p.strip() for p in spec.split(";")):
        if ":" not in part:
            if default is not None:
                raise ModelError(f"method '{spec}': two methods for the other blocks ('{default}', '{part}'); "
                                 "give groups as 'patterns: method[@period]'")
            default = _known(part, spec)
            continue
        head, tail = part.split(":", 1)
        patterns = tuple(p for p in re.split(r"[,\s]+", head.strip()) if p)
        if not patterns:
            raise ModelError(f"method '{spec}': group '{part}' names no blocks before its colon")
        name, _, period = tail.strip().partition("@")
        every = _seconds(period.strip(), spec) if period else None
        groups.append(RateGroup(patterns, _known(name.strip(), spec), every))
    return MethodSpec(default or "rk4", tuple(groups))


def expandable(method: str) -> bool:
    """Every method of the spec allows expanding the step to SX (no iterative solver inside)."""
    return all(INTEGRATORS[m].expand for m in parse_method(method).methods)


def _known(name: str, spec: str) -> str:
    if name not in INTEGRATORS:
        where = "" if name == spec.strip() else f"method '{spec}': "
        raise ModelError(f"{where}unknown integration method '{name}'; expected {', '.join(INTEGRATORS)} "
                         "(or a multirate spec, systems.rate_groups)")
    return name


def _seconds(text: str, spec: str) -> float:
    m = re.fullmatch(r"([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*(s|ms|us)?", text)
    if not m or float(m.group(1)) <= 0:
        raise ModelError(f"method '{spec}': period '{text}' is not a positive number of seconds (e.g. 200e-6 or 200us)")
    return float(m.group(1)) / _PER_SECOND[m.group(2) or "s"]


def group_of(spec: MethodSpec, block: str, aliases: tuple[str, ...] = ()) -> int | None:
    """The index of the first group of ``spec`` whose pattern matches ``block`` or one of its
    ``aliases`` (an acausal network answers to its elements' paths); None: the default."""
    names = (block, *aliases)
    return next((i for i, g in enumerate(spec.groups)
                 if any(fnmatch.fnmatchcase(b, p) for p in g.patterns for b in names)), None)


def integration_step(method: str, block: str, base_step: float) -> float:
    """The step [s] ``block`` is integrated over by ``method``: its group's period, else the base step
    (what a ``from_run="step"`` parameter receives; a check that re-evaluates the block needs it too)."""
    spec = parse_method(method)
    i = group_of(spec, block)
    return base_step if i is None or spec.groups[i].period is None else spec.groups[i].period


def assign(spec: MethodSpec, blocks: list[str], stateful: set[str], aliases: dict[str, tuple[str, ...]] | None = None,
           ) -> list[tuple[RateGroup | None, list[str]]]:
    """The continuous ``blocks`` (in order) by group: (group, its blocks) for each group of ``spec``
    and (None, the rest) last; a block also answers to its ``aliases`` (an acausal network to the
    paths of its elements); a pattern that matches no block with states is refused."""
    aliases = aliases or {}
    for g in spec.groups:
        for pat in g.patterns:
            if not any(fnmatch.fnmatchcase(n, pat) for b in blocks if b in stateful for n in (b, *aliases.get(b, ()))):
                raise ModelError(f"method '{spec}': pattern '{pat}' matches no continuous block with states; "
                                 f"those are {', '.join(b for b in blocks if b in stateful) or 'none'}")
    taken = {b: group_of(spec, b, aliases.get(b, ())) for b in blocks if b in stateful}
    out: list[tuple[RateGroup | None, list[str]]] = [(g, [b for b in blocks if b in taken and taken[b] == i])
                                                     for i, g in enumerate(spec.groups)]
    out.append((None, [b for b in blocks if taken.get(b) is None]))
    return out
