"""An FMU's variables as jointsim sees them: which become ports, parameters and 64-bit exact values,
their names (one rule for every legal FMI name), sizes, start values, bounds, units and quantities, and
the typed groups the runtime sets and gets them in. Read from fmpy's modelDescription; no FMU runs here."""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components.block import ModelError
from jointsim.components.ports import Boolean, Integer, quantity_for_unit

from .fmi_versions import FMI2, FMI3

BITS64 = ("Int64", "UInt64")  # FMI 3 types whose values travel exactly beside the float64 signals
MAX_NAME = 1024  # characters of an FMU variable name that becomes a port (and a column of every result file)


class FMUError(ModelError):
    """An FMU file cannot be used: missing, corrupt, wrong kind or version, no binary."""



def _declared_version(path: Path) -> str:
    """fmiVersion of modelDescription.xml, read before fmpy parses the rest."""
    import zipfile
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(path) as zf:
        if "modelDescription.xml" not in zf.namelist():
            raise FMUError(f"FMU {path}: no modelDescription.xml")
        try:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        except ET.ParseError as exc:
            raise FMUError(f"FMU {path}: modelDescription.xml is not valid XML: {exc}") from None
    return root.get("fmiVersion", "unknown")


REAL_TYPES = (FMI2.real, FMI3.real, "Float32")
INTEGER_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def kind_of(v: Any) -> str | None:
    """'real', 'integer' or 'boolean': how a variable travels as a diagram signal (None: String,
    Binary and Clock variables, which no signal carries)."""
    if v.type in REAL_TYPES:
        return "real"
    if v.type in INTEGER_TYPES:
        return "integer"
    return "boolean" if v.type == "Boolean" else None


def size_of(v: Any) -> int:
    """Elements of a variable: the product of its FMI 3 <Dimension>s (1 for a scalar)."""
    return int(np.prod(v.shape)) if getattr(v, "shape", None) else 1


def _starts(v: Any) -> list[float]:
    """A variable's start values as floats: FMI 3 arrays list them separated by spaces; booleans are
    'true'/'false' (or 1/0)."""
    text = str(v.start).strip()
    words = text.split() if text else []
    try:
        out = [1.0 if w.lower() == "true" else 0.0 if w.lower() == "false" else float(w) for w in words]
    except ValueError:
        raise FMUError(f"variable {v.name}: start value {text!r} is not a number") from None
    n = size_of(v)
    if len(out) == 1 and n > 1:
        out = out * n
    if len(out) != n:
        raise FMUError(f"variable {v.name}: {len(out)} start values for {n} elements")
    return out


FMI_TYPES = ("CoSimulation", "ModelExchange")


def _interface(md: Any, fmi_type: str | None, path: Path) -> Any:
    """The interface element of ``md`` that ``fmi_type`` asks for (default: co-simulation if offered)."""
    if fmi_type is None:
        return md.coSimulation or md.modelExchange
    if fmi_type not in FMI_TYPES:
        raise FMUError(f"FMU {path}: fmi_type '{fmi_type}' must be one of {', '.join(FMI_TYPES)}")
    chosen = md.coSimulation if fmi_type == "CoSimulation" else md.modelExchange
    if chosen is None:
        have = "ModelExchange" if md.modelExchange is not None else "CoSimulation"
        raise FMUError(f"FMU {path}: fmi_type {fmi_type} asked, but the FMU offers {have} only")
    return chosen


def _bound(v: Any, which: str) -> float | None:
    """A variable's declared ``min`` or ``max`` as a number (None when it declares none)."""
    value = getattr(v, which, None)
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        raise FMUError(f"variable {v.name}: {which}={value!r} is not a number") from None


def exact_starts(v: Any) -> list[int]:
    """A 64-bit integer variable's start values exactly (float would round those beyond 2^53)."""
    words = str(v.start).split()
    n = size_of(v)
    try:
        ints = [int(w) for w in words]
    except ValueError:
        raise FMUError(f"variable {v.name}: start value {v.start!r} is not a whole number") from None
    return ints * n if len(ints) == 1 and n > 1 else ints


def _parameter_default(v: Any) -> float | tuple[float, ...]:
    if v.start is None:
        return 0.0 if size_of(v) == 1 else (0.0,) * size_of(v)
    values = _starts(v)
    return values[0] if size_of(v) == 1 and not getattr(v, "shape", None) else tuple(values)


def _quantity(v: Any) -> Any:
    kind = kind_of(v)
    if kind == "integer":
        return Integer(size_of(v))
    if kind == "boolean":
        return Boolean(size_of(v))
    return quantity_for_unit(_unit(v), size_of(v))


def port_name(variable: str) -> str:
    """Our port name for an FMU variable name (the one documented rule): each dot-separated part
    keeps its letters and digits, every run of other characters becomes one '_' ('q[2]' -> 'q_2',
    'der(x)' -> 'der_x', 'motor speed' -> 'motor_speed'), a letter without an ASCII form is spelled
    by its Unicode name ('ω' -> 'omega'), leading and trailing '_' go, and a part that would not start
    with a letter gets a 'v' in front ('2x' -> 'v2x'). Two variables that map to one name are told
    apart by ``port_names``."""
    parts = []
    for part in variable.split("."):
        spelled = "".join(ch if ch.isascii() else _ascii(ch) for ch in part)
        cleaned = re.sub(r"[^A-Za-z0-9]+", "_", spelled).strip("_")
        parts.append(cleaned if cleaned[:1].isalpha() else f"v{cleaned}")
    return ".".join(parts)


def _ascii(ch: str) -> str:
    """An ASCII spelling of a character: its decomposition ('é' -> 'e') or its Unicode name's last
    word ('ω' -> 'omega'); '_' for what has neither."""
    base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
    if base:
        return base
    name = unicodedata.name(ch, "")
    return f"_{name.split()[-1].lower()}_" if name else "_"


def port_names(names: list[str]) -> dict[str, str]:
    """FMU variable name -> port name for every name, without collisions: a name that is a port name
    already keeps it; the others take theirs in modelDescription order, _2, _3, ... where taken (so
    'y_1' stays y_1 and 'y[1]' beside it becomes y_1_2: every own name still means one variable)."""
    out: dict[str, str] = {n: n for n in names if port_name(n) == n}
    taken: set[str] = set(out)
    for n in names:
        if n in out:
            continue
        base = port_name(n)
        name, k = base, 1
        while name in taken:
            k += 1
            name = f"{base}_{k}"
        taken.add(name)
        out[n] = name
    return {n: out[n] for n in names}


def _unit(v: Any) -> str | None:
    if getattr(v, "unit", None):
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) or None


@dataclass(frozen=True)
class TypedGroup:
    """The variables of one FMI type among a list of ports: one typed set/get call moves them all.
    ``index`` places their elements in the ports' concatenated vector."""

    call: str  # the FMI type in the call's name: Real, Integer, Boolean (FMI 2); Float64, Int32, ... (FMI 3)
    kind: str  # real | integer | boolean
    vrs: tuple[int, ...]
    names: tuple[str, ...]
    index: np.ndarray
    n: int
    element_names: tuple[str, ...] = ()  # per element: the variable's name, name[i] in an array

    def __post_init__(self) -> None:
        if not self.element_names:
            object.__setattr__(self, "element_names", self.names)


def bits64(variables: list[Any]) -> list[tuple[Any, int, int]]:
    """(variable, offset in the concatenated vector of ``variables``, elements) of each 64-bit integer."""
    out, at = [], 0
    for v in variables:
        if v.type in BITS64:
            out.append((v, at, size_of(v)))
        at += size_of(v)
    return out


def _exact_parameters(pvars: list[Any]) -> dict[int, int]:
    """Element -> exact start of the 64-bit integer parameters (the concatenated parameter vector's
    positions): a parameter left at the FMU's own start is set to it exactly, not to its float64."""
    return {at + e: start for v, at, _ in bits64(pvars) if v.start is not None
            for e, start in enumerate(exact_starts(v))}


def typed_groups(variables: list[Any], fmi3: bool) -> list[TypedGroup]:
    """Group variables (in port order, arrays flattened) by the FMI call that sets or gets them."""
    groups: dict[str, list[Any]] = {}
    offset = 0
    for v in variables:
        kind, n = kind_of(v), size_of(v)
        if fmi3:
            call = "Int64" if v.type == "Enumeration" else v.type
        else:
            call = {"real": FMI2.real, "integer": FMI2.integer, "boolean": "Boolean"}[kind or "real"]
        groups.setdefault(call, []).append((v, kind, list(range(offset, offset + n))))
        offset += n
    return [TypedGroup(call, members[0][1], tuple(v.valueReference for v, _, _ in members),
                       tuple(v.name for v, _, _ in members),
                       np.array([i for _, _, idx in members for i in idx], dtype=int),
                       sum(len(idx) for _, _, idx in members),
                       tuple(v.name + (f"[{e}]" if len(idx) > 1 else "") for v, _, idx in members
                             for e in range(len(idx))))
            for call, members in groups.items()]


