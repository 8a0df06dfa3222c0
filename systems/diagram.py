"""Diagram builder: blocks, typed connections, subsystems, and the validation of a whole diagram.

``Diagram.connect`` checks each connection as it is made (direction, quantity, unit, size,
causality) and names both ends on error. ``Diagram.plan()`` flattens subsystems and validates the
whole: every input driven, sample periods compatible, no algebraic loop; the master runs a plan.
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from jointsim.components.block import Block, ModelError, check_name, suggest
from jointsim.components.ports import FlangeSpec, PortRef, PortSpec, units_compatible

from .drawing import draw as draw_picture
from .drawing import svg as svg_picture
from .run_config import RunConfig
from .schedule import Plan
from .simulate import simulate, simulate_many
from .structure import Connection, Flat, UnitWarning, is_multiple  # noqa: F401

if TYPE_CHECKING:
    from .results import Result

Endpoint = str | PortRef


class Diagram:
    """A system diagram. ``add`` blocks or sub-diagrams, ``connect`` ports, ``simulate``."""

    def __init__(self, name: str) -> None:
        self.name = check_name("diagram", name, casadi=False)
        self.items: dict[str, Block | Diagram] = {}
        self.connections: list[Connection] = []
        self.acausal: list[tuple[tuple[str, str], tuple[str, str]]] = []  # network flanges joined
        self.exports: dict[str, tuple[str, str]] = {}  # exported port -> (leaf path, port)
        self.export_flanges: dict[str, tuple[str, str, FlangeSpec]] = {}
        self.run = RunConfig()  # the run an experiment gives its diagram (simulate's defaults)
        self.experiment: dict[str, Any] = {}  # what an experiment module needs to measure its runs

    # ----- building ----------------------------------------------------------------------
    def add(self, item: Block | Diagram) -> Any:
        """Add a block or a sub-diagram (used as a subsystem); returns it."""
        if not isinstance(item, (Block, Diagram)):
            raise ModelError(f"diagram {self.name}: can only add Block or Diagram, got {item!r}")
        if item.name in self.items:
            raise ModelError(f"diagram {self.name} already has a block named '{item.name}'")
        self.items[item.name] = item
        return item

    def connect(self, a: Endpoint, b: Endpoint) -> None:
        """Connect an output to an input (either order), or flanges (components.rotational /
        translational) into one node of their network."""
        ra, rb = self._ref(a), self._ref(b)
        fa, fb = self._flange(ra), self._flange(rb)
        if fa or fb:
            if not (fa and fb):
                raise ModelError(f"cannot connect {ra} to {rb}: a flange connects only to a flange")
            self._connect_flanges(ra, fa, rb, fb)
            return
        la, sa = self._leaf_port(ra)
        lb, sb = self._leaf_port(rb)
        if sa.direction == sb.direction:
            kind = "outputs" if sa.direction == "out" else "inputs"
            raise ModelError(f"cannot connect {ra} to {rb}: both are {kind}")
        (src, ssrc, rsrc), (dst, sdst, rdst) = ((la, sa, ra), (lb, sb, rb))
        if sa.direction == "in":
            (src, ssrc, rsrc), (dst, sdst, rdst) = ((lb, sb, rb), (la, sa, ra))
        self._add_signal(src, ssrc, rsrc, dst, sdst, rdst)

    def _add_signal(self, src: tuple[str, str], ssrc: PortSpec, rsrc: PortRef,
                    dst: tuple[str, str], sdst: PortSpec, rdst: PortRef) -> None:
        ends = f"{rdst} [{sdst.describe()}] <- {rsrc} [{ssrc.describe()}]"
        if not units_compatible(ssrc, sdst):
            qs, qd = ssrc.quantity, sdst.quantity
            raise ModelError(f"unit mismatch: {ends} ({qd.name if qd else '?'} expected, "
                             f"{qs.name if qs else '?'} given)")
        if ssrc.size != sdst.size:
            raise ModelError(f"size mismatch: {ends}")
        for c in self.connections:
            if (c.dst, c.dst_port) == dst:
                raise ModelError(f"input {rdst} is driven twice: by {c.src}.{c.src_port} and by {rsrc}")
        unchecked = ssrc.quantity is None or sdst.quantity is None
        if unchecked:
            warnings.warn(f"connection {ends}: one end declares no unit; not checked",
                          UnitWarning, stacklevel=3)
        self.connections.append(Connection(src[0], src[1], dst[0], dst[1], unchecked))

    def _connect_flanges(self, ra: PortRef, fa: tuple[str, FlangeSpec],
                         rb: PortRef, fb: tuple[str, FlangeSpec]) -> None:
        (pa, spa), (pb, spb) = fa, fb
        if spa.kind != spb.kind:
            raise ModelError(f"cannot connect {ra} ({spa.kind}) to {rb} ({spb.kind})")
        if spa.size != spb.size:
            raise ModelError(f"cannot connect {ra} (size {spa.size}) to {rb} (size {spb.size})")
        self.acausal.append(((pa, spa.name), (pb, spb.name)))

    def export(self, name: str, inner: Endpoint) -> None:
        """Expose an inner port or flange as a port of this diagram (for use as a subsystem)."""
        check_name("exported port", name)
        if name in self.exports or name in self.export_flanges:
            raise ModelError(f"diagram {self.name}: port '{name}' exported twice")
        ref = self._ref(inner)
        fl = self._flange(ref)
        if fl:
            self.export_flanges[name] = (fl[0], fl[1].name, fl[1])
        else:
            self.exports[name] = self._leaf_port(ref)[0]

    def set(self, path: str, value: Any) -> None:
        """Set a parameter: ``set("block.param", v)``, nested blocks as ``sub/block.param``."""
        if "." not in path:
            raise ModelError(f"parameter path '{path}' must look like block.param")
        blk, pname = path.rsplit(".", 1)
        self._leaf_block(blk).set_parameter(pname, value)

    # ----- name resolution ---------------------------------------------------------------
    def _ref(self, e: Endpoint) -> PortRef:
        if isinstance(e, PortRef):
            return e
        if not isinstance(e, str) or "." not in e:
            raise ModelError(f"endpoint {e!r} must be 'block.port' or a port object")
        blk, port = e.split(".", 1)
        return PortRef(blk, port)

    def _item(self, name: str) -> Block | Diagram:
        if name not in self.items:
            raise ModelError(f"diagram {self.name} has no block '{name}'{suggest(name, list(self.items))}")
        return self.items[name]

    def _leaf_block(self, path: str) -> Block:
        head, _, rest = path.partition("/")
        item = self._item(head)
        if rest:
            if not isinstance(item, Diagram):
                raise ModelError(f"'{head}' in {path} is a block, not a subsystem")
            return item._leaf_block(rest)
        if isinstance(item, Diagram):
            raise ModelError(f"'{path}' is a subsystem; name a block inside it ({path}/...)")
        return item

    def _flange(self, ref: PortRef) -> tuple[str, FlangeSpec] | None:
        """(leaf path, flange spec) when ref names a flange, else None."""
        item = self._item(ref.block.partition("/")[0])
        if "/" in ref.block:
            if not isinstance(item, Diagram):
                raise ModelError(f"'{ref.block}' is not a subsystem path")
            inner = item._flange(PortRef(ref.block.partition("/")[2], ref.port))
            return None if inner is None else (f"{item.name}/{inner[0]}", inner[1])
        if isinstance(item, Diagram):
            if ref.port in item.export_flanges:
                path, _, spec = item.export_flanges[ref.port]
                return f"{item.name}/{path}", spec
            return None
        spec = item.flanges.get(ref.port)
        return None if spec is None else (item.name, spec)

    def _leaf_port(self, ref: PortRef) -> tuple[tuple[str, str], PortSpec]:
        """((leaf path, port name), spec) of a signal port, resolving subsystem exports."""
        head, _, rest = ref.block.partition("/")
        item = self._item(head)
        if rest:
            if not isinstance(item, Diagram):
                raise ModelError(f"'{head}' in {ref} is a block, not a subsystem")
            (p, port), spec = item._leaf_port(PortRef(rest, ref.port))
            return (f"{head}/{p}", port), spec
        if isinstance(item, Diagram):
            if ref.port in item.exports:
                path, port = item.exports[ref.port]
                return (f"{head}/{path}", port), item._leaf_block(path).port(port)
            known = list(item.exports) + list(item.export_flanges)
            raise ModelError(f"subsystem {head} exports no port '{ref.port}'{suggest(ref.port, known)}")
        port = getattr(item, "port_aliases", {}).get(ref.port, ref.port)  # an FMU variable by its own name
        return (head, port), item.port(port)

    def resolve(self, name: str) -> str:
        """The leaf 'path.port' behind a (possibly exported) 'block.port' name."""
        (path, port), _ = self._leaf_port(self._ref(name))
        return f"{path}.{port}"

    # ----- flattening and validation -----------------------------------------------------
    def flatten(self) -> Flat:
        flat = Flat()
        for name, item in self.items.items():
            if isinstance(item, Diagram):
                sub = item.flatten()
                for p, b in sub.blocks.items():
                    flat.blocks[f"{name}/{p}"] = b
                for c in sub.connections:
                    flat.connections.append(Connection(f"{name}/{c.src}", c.src_port,
                                                       f"{name}/{c.dst}", c.dst_port, c.unchecked_unit))
                flat.acausal += [((f"{name}/{a}", fa), (f"{name}/{b}", fb)) for (a, fa), (b, fb) in sub.acausal]
            else:
                flat.blocks[name] = item
        flat.connections.extend(self.connections)
        flat.acausal.extend(self.acausal)
        return flat

    def plan(self, step: float | None = None, open_inputs: set[tuple[str, str]] | None = None) -> Plan:
        """Flatten and validate; raises ModelError naming what is wrong. ``open_inputs``:
        (block, input) pairs that will be driven from outside (exported FMU inputs)."""
        return Plan(self, self.flatten(), step, open_inputs)

    def aliases(self, prefix: str = "") -> dict[str, str]:
        """Exported subsystem port names -> leaf names, so r['joint1.tau'] works; FMU variables' own
        names -> their ports, so r['fmu.y[1]'] works."""
        out: dict[str, str] = {}
        for name, item in self.items.items():
            if isinstance(item, Diagram):
                for exp, (path, port) in item.exports.items():
                    out[f"{prefix}{name}.{exp}"] = f"{prefix}{name}/{path}.{port}"
                out.update(item.aliases(f"{prefix}{name}/"))
            else:  # an FMU's variables by their own names (y[1], der(x)) for its ports (y_1, der_x)
                out.update({f"{prefix}{name}.{own}": f"{prefix}{name}.{port}"
                            for own, port in getattr(item, "port_aliases", {}).items()})
        return out

    def draw(self, path: str | Path | None = None, collapse: bool | Collection[str] | None = None,
             opened: Mapping[str, str] | None = None, expand: Collection[str] = (), layout_by: str = "auto") -> Any:
        """A picture of the diagram (systems.drawing): boxes, arrows labelled with quantities, flanges
        as thick lines; ``collapse`` every subsystem (True) or the named ones to one box (default: all
        of them in a diagram of more than 20 blocks), ``expand`` the named ones open; ``opened``
        {input port: loop name} in red; laid out by graphviz dot where installed (``layout_by``: auto,
        dot or layers); written to ``path`` (.svg/.png/.pdf) when given; returns the figure."""
        return draw_picture(self, path, collapse, opened, expand, layout_by)

    def _repr_svg_(self) -> str:  # Jupyter shows a diagram as its picture (subsystems collapsed)
        return svg_picture(self)

    def connection_table(self) -> str:
        """The wiring, one line per driven input, with units; unchecked units are marked."""
        flat = self.flatten()
        driven = {(c.dst, c.dst_port): c for c in flat.connections}
        rows = [("input", "unit", "driven by", "unit", "note")]
        for path, blk in flat.blocks.items():
            for pname, spec in blk.inputs.items():
                c = driven.get((path, pname))
                if c is None:
                    src = (f"(default {', '.join(f'{v:g}' for v in spec.default)})" if spec.default
                           else "UNCONNECTED")
                    su = ""
                    note = "" if spec.default else "error"
                else:
                    src = f"{c.src}.{c.src_port}"
                    su = flat.blocks[c.src].port(c.src_port).unit or "-"
                    note = "unit unchecked" if c.unchecked_unit else ""
                rows.append((f"{path}.{pname}", spec.unit or "-", src, su, note))
        widths = [max(len(r[i]) for r in rows) for i in range(5)]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        if flat.acausal:
            lines.append("")
            lines.append("network connections (flanges joined at a node; causality derived):")
            lines.extend(f"  {a}.{fa} -- {b}.{fb} ({flat.blocks[a].flanges[fa].kind})"
                         for (a, fa), (b, fb) in flat.acausal)
        return "\n".join(lines)

    @property
    def scenario(self) -> dict[str, Any]:
        """Deprecated: the run's settings, read-only (``Diagram.run`` is the RunConfig)."""
        return MappingProxyType({k: v for k, v in self.run.as_json().items() if v is not None and v != {}})

    @scenario.setter
    def scenario(self, settings: Mapping[str, Any]) -> None:
        warnings.warn("Diagram.scenario is Diagram.run now: d.run = RunConfig(t_end=..., step=...) "
                      "(jointsim.systems.run_config); this dict was taken as one", DeprecationWarning, stacklevel=2)
        self.run = RunConfig().updated(**dict(settings))

    # ----- running -----------------------------------------------------------------------
    def simulate(self, t_end: float | None = None, step: float | None = None,
                 output_step: float | None = None, config: RunConfig | None = None, **options: Any) -> Result:
        """Run the diagram from t = 0 to t_end: ``config`` (default: this diagram's ``run``) with the
        arguments given here over it; see ``systems.simulate.simulate`` for the options."""
        return simulate(self, t_end=t_end, step=step, output_step=output_step, config=config or self.run, **options)

    def simulate_many(self, params: Sequence[Mapping[str, Any] | None], t_end: float | None = None,
                      step: float | None = None, output_step: float | None = None,
                      config: RunConfig | None = None, **options: Any) -> list[Result]:
        """One run per parameter set, four at a time in one native loop, each bit for bit
        ``simulate(params=p, native=True)``; see ``systems.simulate.simulate_many``."""
        return simulate_many(self, [dict(p) if p else None for p in params], t_end=t_end, step=step,
                             output_step=output_step, config=config or self.run, **options)
