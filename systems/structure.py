"""What a diagram is made of once flattened: connections between leaf blocks, the flanges joined
into network nodes, and the rate arithmetic the schedule and the engines share."""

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


@dataclass
class Flat:
    """A diagram with subsystems flattened: leaf blocks by path, connections between them."""

    blocks: dict[str, Block] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    # acausal flanges joined at one node (systems.network): ((leaf path, flange), (leaf path, flange))
    acausal: list[tuple[tuple[str, str], tuple[str, str]]] = field(default_factory=list)

    def driven(self) -> set[tuple[str, str]]:
        """The (block, input) pairs a connection drives."""
        return {(c.dst, c.dst_port) for c in self.connections}


def is_multiple(value: float, base: float, rel: float = 1e-9) -> int | None:
    """n when value == n * base (n >= 1 integer, within rel), else None."""
    n = round(value / base)
    if n >= 1 and math.isclose(n * base, value, rel_tol=rel, abs_tol=0.0):
        return n
    return None
