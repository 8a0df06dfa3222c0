"""What a diagram is made of once flattened: connections between leaf blocks, the causal bonds
of physical flanges, and the rate arithmetic the schedule and the engines share."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from jointsim.components.block import Block


class DiagramLike(Protocol):
    """A diagram as the modules below systems.diagram read it (schedule, simulate, drawing):
    systems.diagram.Diagram is the one implementation; naming it here keeps those modules from
    importing the diagram that imports them (an import circle, even for types only)."""

    name: str
    items: dict[str, Any]
    run: Any  # systems.run_config.RunConfig

    def flatten(self) -> Flat: ...

    def plan(self, step: float | None = None, open_inputs: set[tuple[str, str]] | None = None) -> Any: ...

    def resolve(self, name: str) -> str: ...

    def aliases(self, prefix: str = "") -> dict[str, str]: ...


class UnitWarning(UserWarning):
    """A connection where one end declares no unit (typical of third-party FMUs)."""


@dataclass(frozen=True)
class Connection:
    """A signal connection from an output port to an input port (leaf paths)."""

    src: str  # leaf block path
    src_port: str
    dst: str
    dst_port: str
    unchecked_unit: bool = False  # one end declares no unit

    def __str__(self) -> str:
        return f"{self.src}.{self.src_port} -> {self.dst}.{self.dst_port}"


@dataclass(frozen=True)
class PhysicalConnection:
    """A causal bond between a motion-side flange and a force-side flange."""

    motion: str
    motion_flange: str
    force: str
    force_flange: str
    kind: str

    @property
    def label(self) -> str:
        return f"{self.motion}.{self.motion_flange}<->{self.force}.{self.force_flange}"


@dataclass
class Flat:
    """A diagram with subsystems flattened: leaf blocks by path, connections between them."""

    blocks: dict[str, Block] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    physical: list[PhysicalConnection] = field(default_factory=list)
    # acausal flanges joined at one node (systems.network): ((leaf path, flange), (leaf path, flange))
    acausal: list[tuple[tuple[str, str], tuple[str, str]]] = field(default_factory=list)
    # a causal block's flange on a network flange: ((path, flange, causality, kind), (element path, flange))
    bonds: list[tuple[tuple[str, str, str, str], tuple[str, str]]] = field(default_factory=list)

    def driven(self) -> set[tuple[str, str]]:
        """The (block, input) pairs something drives: a connection, or a network through a bond."""
        out = {(c.dst, c.dst_port) for c in self.connections}
        for (path, flange, _causality, _kind), _pin in self.bonds:
            out |= {(path, n) for n in self.blocks[path].inputs if n.startswith(f"{flange}.")}
        return out


def is_multiple(value: float, base: float, rel: float = 1e-9) -> int | None:
    """n when value == n * base (n >= 1 integer, within rel), else None."""
    n = round(value / base)
    if n >= 1 and math.isclose(n * base, value, rel_tol=rel, abs_tol=0.0):
        return n
    return None
