"""A validated, flattened diagram with its schedule: the order in which blocks are evaluated,
the base step, each discrete block's period in base steps, and where every input comes from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from jointsim.components.block import Block, ModelError

from .network import absorb
from .structure import DiagramLike, Flat, is_multiple

MAX_HYPERPERIOD_STEPS = 4096


@dataclass(frozen=True)
class Rate:
    """Sampling of one block in base steps: hit when k % period == offset (period 0: continuous)."""

    period: int
    offset: int

    def hit(self, k: int) -> bool:
        return self.period == 0 or k % self.period == self.offset


class Plan:
    """Flattened + validated diagram: schedule order, input sources, rates, base step."""

    def __init__(self, diagram: DiagramLike, flat: Flat, step: float | None,
                 open_inputs: set[tuple[str, str]] | None = None) -> None:
        self.diagram = diagram
        self.blocks: dict[str, Block] = flat.blocks
        if not self.blocks:
            raise ModelError(f"diagram {diagram.name} has no blocks")
        # every input driven exactly once (twice is refused in connect), or has a default; checked on the
        # blocks as the user wrote them (an acausal element's inputs by its own name)
        driven = flat.driven()
        exempt = open_inputs or set()  # inputs an exported FMU or an analysis drives from outside
        missing = [f"{p}.{n} [{s.describe()}]" for p, b in self.blocks.items()
                   for n, s in b.inputs.items()
                   if (p, n) not in driven and s.default is None and (p, n) not in exempt]
        if missing:
            raise ModelError(f"diagram {diagram.name}: unconnected input(s): {', '.join(missing)}")
        self.step = self._base_step(step)
        # acausal elements become one network block per network, its causality derived (systems.network)
        flat, self.networks = absorb(flat)
        self.blocks = flat.blocks
        self.source: dict[tuple[str, str], tuple[str, str]] = {}
        for c in flat.connections:
            self.source[(c.dst, c.dst_port)] = (c.src, c.src_port)
        self.rates = {p: self._rate(p, b) for p, b in self.blocks.items()}
        periods = [r.period for r in self.rates.values() if r.period]
        self.hyperperiod = math.lcm(*periods) if periods else 1
        if self.hyperperiod > MAX_HYPERPERIOD_STEPS:
            raise ModelError(f"diagram {diagram.name}: sample periods {sorted(set(periods))} (base "
                             f"steps) repeat only every {self.hyperperiod} steps; choose periods "
                             "with a smaller common multiple")
        self.order = self._schedule()

    # ----- rates -------------------------------------------------------------------------
    def _base_step(self, step: float | None) -> float:
        periods = {p: b.sample_period for p, b in self.blocks.items() if b.sample_period > 0}
        fastest = min(periods.values()) if periods else None
        if step is None:
            if fastest is None:
                raise ModelError(f"diagram {self.diagram.name} has no sampled block: give step=")
            return fastest
        if not (isinstance(step, (int, float)) and np.isfinite(step) and step > 0):
            raise ModelError(f"step must be a positive number of seconds, got {step!r}")
        if fastest is not None and step > fastest * (1 + 1e-12):
            blk = min(periods, key=periods.get)  # type: ignore[arg-type]
            raise ModelError(f"step {step:g} s is larger than the fastest sample period "
                             f"({blk}: {fastest:g} s)")
        return float(step)

    def _rate(self, path: str, block: Block) -> Rate:
        if block.sample_period <= 0:
            return Rate(0, 0) if block.is_symbolic else Rate(1, 0)  # black boxes: every step
        n = is_multiple(block.sample_period, self.step)
        if n is None:
            raise ModelError(f"block {path}: sample period {block.sample_period:g} s is not an "
                             f"integer multiple of the base step {self.step:g} s")
        off = 0
        if block.offset > 0:
            off = is_multiple(block.offset, self.step) or -1
            if off < 0:
                raise ModelError(f"block {path}: offset {block.offset:g} s is not an integer "
                                 f"multiple of the base step {self.step:g} s")
        return Rate(n, off)

    # ----- schedule and algebraic loops --------------------------------------------------
    def _schedule(self) -> list[str]:
        """Topological order of blocks over direct-feedthrough edges (ties: insertion order)."""
        deps: dict[str, set[str]] = {p: set() for p in self.blocks}
        for p, blk in self.blocks.items():
            for (u, _y) in blk.feedthrough():
                src = self.source.get((p, u))
                if src is not None:
                    deps[p].add(src[0])
        order: list[str] = []
        done: set[str] = set()
        pending = list(self.blocks)
        while pending:
            ready = [p for p in pending if deps[p] <= done]
            if not ready:
                raise ModelError(f"algebraic loop: {self._describe_cycle(pending, deps)}")
            for p in ready:
                order.append(p)
                done.add(p)
            pending = [p for p in pending if p not in done]
        return order

    def _describe_cycle(self, pending: list[str], deps: dict[str, set[str]]) -> str:
        """One cycle, port by port: 'a.y -> b.u => b.y -> c.u => c.y -> a.u'."""
        start = pending[0]
        path, seen = [start], {start: 0}
        node = start
        while True:
            node = next(d for d in deps[node] if d in pending)
            if node in seen:
                cycle = path[seen[node]:] + [node]
                break
            seen[node] = len(path)
            path.append(node)
        cycle.reverse()  # follow signal flow: source first
        parts = []
        for a, b in zip(cycle, cycle[1:]):
            blk_b = self.blocks[b]
            u, y = next((u, y) for (u, y) in sorted(blk_b.feedthrough())
                        if self.source.get((b, u), ("",))[0] == a)
            src = self.source[(b, u)]
            parts.append(f"{src[0]}.{src[1]} -> {b}.{u} => {b}.{y}")
        return " ; ".join(parts) + " (closes the loop)"

    # ----- queries -----------------------------------------------------------------------
    @property
    def symbolic(self) -> bool:
        return all(b.is_symbolic for b in self.blocks.values())

    def continuous(self) -> list[str]:
        """Symbolic continuous blocks, in schedule order (integrated together)."""
        return [p for p in self.order if self.blocks[p].is_symbolic and not self.blocks[p].is_discrete]
