"""The block catalogue, generated from the code so that it cannot drift (issue 19): every block of
``jointsim.components`` with what it models, its ports (quantity and unit), states and parameters
(unit, default, bounds); and a system's blocks, wiring and ``--set`` names. ``jointsim blocks`` and
``jointsim describe`` print it; ``docs/blocks.md`` is its Markdown form, checked by a test."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import jointsim.components as components
from jointsim.components.block import Block, ModelError, Parameter, suggest
from jointsim.systems.network import NetworkBlock
from jointsim.systems.overrides import resolved_unit


@dataclass
class Entry:
    """One block class as the catalogue shows it."""

    name: str
    module: str
    summary: str
    ports: list[tuple[str, str, str, str]] = field(default_factory=list)  # (direction, name, quantity, unit)
    states: list[tuple[str, str]] = field(default_factory=list)  # (name, unit)
    parameters: list[Parameter] = field(default_factory=list)
    needs: str = ""  # constructor arguments without defaults, when the ports depend on them


def block_classes() -> dict[str, type[Block]]:
    """Every concrete Block subclass defined in jointsim.components, by class name."""
    listed: list[tuple[str, type[Block]]] = []
    for info in pkgutil.walk_packages(components.__path__, "jointsim.components."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, Block) and obj is not Block and obj.__module__ == info.name
                    and not name.startswith("_") and not inspect.isabstract(obj)
                    and not getattr(obj, "internal", False)):
                listed.append((name, obj))
    # a name two modules use (rotational.Inertia, translational.Spring, physics' causal Inertia) by its module
    count = {n: sum(1 for m, _ in listed if m == n) for n, _ in listed}
    found = {(n if count[n] == 1 else f"{c.__module__.rsplit('.', 1)[1]}.{n}"): c for n, c in listed}
    return dict(sorted(found.items()))


ABBREVIATIONS = ("Fig", "Figs", "Eq", "Eqs", "Tab", "Sec", "e.g", "i.e", "cf", "vs", "approx", "No", "ref")


def first_sentence(text: str) -> str:
    """The first sentence of ``text``: up to a full stop that is followed by a space and a capital
    letter (or the end), outside brackets and not after an abbreviation (paper A Fig. 2, Eq. 3)."""
    doc = " ".join(text.split())
    depth = 0
    for i, ch in enumerate(doc):
        depth += ch in "([{"
        depth -= ch in ")]}"
        if ch != "." or depth > 0:
            continue
        after = doc[i + 1: i + 3]
        word = doc[:i].rsplit(" ", 1)[-1].lstrip("([")
        if (after == "" or (after[:1] == " " and after[1:2].isupper())) and word not in ABBREVIATIONS:
            return doc[: i + 1]
    return doc


def _summary(cls: type) -> str:
    """The first sentence of the class docstring (else of its module's)."""
    return first_sentence(cls.__doc__ or inspect.getmodule(cls).__doc__ or "")


def entry(cls: type[Block], name: str | None = None) -> Entry:
    """A catalogue entry: ports and states of an instance built with the defaults, if it can be."""
    e = Entry(name or cls.__name__, cls.__module__, _summary(cls))  # the import path that works
    try:
        block = cls("b")  # type: ignore[call-arg]
    except NotImplementedError:  # a base that its subclasses complete (components.acausal)
        return e
    except (TypeError, ModelError):
        required = [p.name for p in inspect.signature(cls).parameters.values()
                    if p.default is inspect.Parameter.empty and p.kind is p.POSITIONAL_OR_KEYWORD and p.name != "name"]
        e.needs = ", ".join(required)
        e.parameters = list(getattr(cls, "parameters", ()))
        return e
    for direction, ports in (("in", block.inputs), ("out", block.outputs_spec)):
        for pname, spec in ports.items():
            q = spec.quantity
            e.ports.append((direction, pname, q.name if q else "-", spec.unit or "-"))
    for flange_name, fl in getattr(block, "flanges", {}).items():
        e.ports.append(("flange", flange_name, f"{fl.kind} (acausal: joins a node)", "-"))
    e.states = [(s.name, s.quantity.unit if s.quantity else "-") for s in block.states.values()]
    e.parameters = list(block.parameters)
    return e


def entries() -> list[Entry]:
    """The catalogue: every block but the bare bases others build on (no ports of their own)."""
    classes = block_classes()
    out = []
    for name, cls in classes.items():
        e = entry(cls, name)
        is_base = any(issubclass(other, cls) and other is not cls for other in classes.values())
        if is_base and ((not e.ports and not e.needs) or cls.__name__.endswith("Base")):
            continue
        out.append(e)
    return out


def friction_laws() -> list[Entry]:
    """The friction laws ``DriveFriction(friction=...)`` takes (components.physics.friction), each with
    its parameters as built by default: pluggable parts, not blocks."""
    from jointsim.components.physics import friction

    out = []
    for name, cls in sorted(vars(friction).items()):
        is_law = inspect.isclass(cls) and issubclass(cls, friction.FrictionModel)
        if not is_law or cls.__module__ != friction.__name__:
            continue
        try:
            law = cls()
        except TypeError:  # a base others complete (a curve without its coefficients)
            continue
        e = Entry(name, cls.__module__, _summary(cls))
        e.states = [(s, "-") for s in law.states]
        e.parameters = list(law.parameters)
        out.append(e)
    return out


def _bounds(p: Parameter) -> str:
    parts = []
    if p.positive:
        parts.append("> 0")
    if p.lower is not None:
        parts.append(f">= {p.lower:g}")
    if p.upper is not None:
        parts.append(f"<= {p.upper:g}")
    return ", ".join(parts)


def _value(v: Any) -> str:
    arr = np.asarray(v, float)
    if arr.size > 6:
        return f"[{arr.size} values]"
    return f"{float(arr):g}" if arr.ndim == 0 else "[" + ", ".join(f"{x:g}" for x in arr.ravel()) + "]"


def markdown(entries: list[Entry], laws: list[Entry] | None = None) -> str:
    """The catalogue as Markdown (docs/blocks.md): the blocks, then the pluggable friction laws."""
    lines = ["# Block catalogue", "", "Generated by `jointsim blocks --markdown` from the code "
             "(a test checks this file is current). Units are SI.", ""]
    laws = friction_laws() if laws is None else laws
    for e in entries + ([Entry("Friction laws", "", "")] if laws else []) + laws:
        if not e.module:  # the heading of the laws
            lines += ["# Friction laws", "", "What `DriveFriction(friction=...)` and `flexible_joint(..., "
                      "friction=...)` take (`jointsim.components.physics.friction`); parameters as the law is "
                      "built by default.", ""]
            continue
        lines += [f"## {e.name}", "", f"`{e.module}` — {e.summary}", ""]
        if e.needs:
            lines += [f"Ports depend on the constructor arguments: {e.needs}.", ""]
        if e.ports:
            lines += ["| port | direction | quantity | unit |", "|---|---|---|---|"]
            lines += [f"| {n} | {d} | {q} | {u} |" for d, n, q, u in e.ports] + [""]
        if e.states:
            lines += ["States: " + ", ".join(f"{n} [{u}]" for n, u in e.states), ""]
        if e.parameters:
            lines += ["| parameter | default | unit | bounds | meaning |", "|---|---|---|---|---|"]
            lines += [f"| {p.name} | {_value(p.default)} | {p.unit} | {_bounds(p)} | {p.description} |"
                      for p in e.parameters] + [""]
    return "\n".join(lines)


def text(e: Entry) -> str:
    """One block for the terminal."""
    lines = [f"{e.name} ({e.module}): {e.summary}"]
    if e.needs:
        lines.append(f"  constructor needs: {e.needs}")
    for d, n, q, u in e.ports:
        lines.append(f"  {d:6s} {n:14s} {q:18s} [{u}]")
    if e.states:
        lines.append("  states: " + ", ".join(f"{n} [{u}]" for n, u in e.states))
    for p in e.parameters:
        bounds = _bounds(p)
        lines.append(f"  param  {p.name:14s} = {_value(p.default):10s} [{p.unit}]" + (f"  ({bounds})" if bounds else "")
                     + (f"  {p.description}" if p.description else ""))
    return "\n".join(lines)


def find(name: str) -> type[Block]:
    classes = block_classes()
    if name not in classes:
        raise ModelError(f"no block '{name}'{suggest(name, list(classes))}; `jointsim blocks` lists them")
    return classes[name]


def describe(diagram: Any) -> str:
    """A built system: its blocks (type), parameters as --set names with value and unit, and wiring."""
    flat = diagram.flatten()
    lines = [f"{diagram.name}: {len(flat.blocks)} blocks", ""]
    for path, blk in flat.blocks.items():
        lines.append(f"{path}  ({type(blk).__name__})")
        for p in blk.parameters:
            lines.append(f"    --set {path}.{p.name}={_value(blk.values[p.name])}  [{resolved_unit(blk, p.unit)}]")
    lines += ["", diagram.connection_table()]
    if flat.acausal:  # how the framework reduced each network (systems.network)
        try:
            plan = diagram.plan(diagram.run.step or 1e-3)
        except ModelError as exc:
            lines += ["", f"acausal network: {exc}"]
        else:
            for path, blk in plan.blocks.items():
                if isinstance(blk, NetworkBlock):
                    lines += ["", f"{path}: acausal network of {len(blk.members)} elements, {blk.dof} degree(s) of "
                              f"freedom ({2 * blk.dof} states q, qd); its variables are results by element name"]
    return "\n".join(lines)
