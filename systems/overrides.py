"""Parsing of ``--set block.param=value`` overrides: numbers, lists, optional unit in brackets
(``arm.K=72.154[kN.m/rad]``), converted to the parameter's SI unit where the factor is known."""

from __future__ import annotations

import json
import math
import re

from jointsim.components.block import ModelError

# (given unit, SI unit) -> factor; degrees and millimetres only at the edges, converted once.
CONVERSIONS: dict[tuple[str, str], float] = {
    ("mm", "m"): 1e-3, ("cm", "m"): 1e-2, ("deg", "rad"): math.pi / 180,
    ("deg/s", "rad/s"): math.pi / 180, ("ms", "s"): 1e-3, ("us", "s"): 1e-6, ("g", "kg"): 1e-3,
    ("kN.m/rad", "N.m/rad"): 1e3, ("N.m/deg", "N.m/rad"): 180 / math.pi, ("kHz", "Hz"): 1e3,
    ("N/mm", "N/m"): 1e3, ("mm/s", "m/s"): 1e-3,
}
_PATH = re.compile(r"^[A-Za-z_][\w/]*\.[A-Za-z_]\w*$")

# unit symbols as (factor to SI, SI base exponents): what compound units like 'mN.m/deg' are made of
_SYMBOLS: dict[str, tuple[float, dict[str, int]]] = {
    "m": (1.0, {"m": 1}), "g": (1e-3, {"kg": 1}), "s": (1.0, {"s": 1}), "A": (1.0, {"A": 1}),
    "K": (1.0, {"K": 1}), "mol": (1.0, {"mol": 1}), "cd": (1.0, {"cd": 1}), "rad": (1.0, {"rad": 1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}), "J": (1.0, {"kg": 1, "m": 2, "s": -2}),
    "W": (1.0, {"kg": 1, "m": 2, "s": -3}), "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "Ohm": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -2}), "H": (1.0, {"kg": 1, "m": 2, "s": -2, "A": -2}),
    "Pa": (1.0, {"kg": 1, "m": -1, "s": -2}), "Hz": (1.0, {"s": -1}),
    "deg": (math.pi / 180, {"rad": 1}), "rpm": (2 * math.pi / 60, {"rad": 1, "s": -1}),
    "min": (60.0, {"s": 1}), "h": (3600.0, {"s": 1}), "1": (1.0, {}),
}
_PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6,
             "G": 1e9}


def unit_factor(unit: str) -> tuple[float, dict[str, int]] | None:
    """(factor to SI, SI base exponents) of a unit written like ours: symbols joined by '.', one '/',
    exponents after the symbol, SI prefixes ('mN.m/deg', 'g.cm2', 'kN.m/rad'); None if unknown."""
    factor, exps = 1.0, {}
    num, _, den = unit.partition("/")
    for sign, part in ((1, num), (-1, den)):
        for token in filter(None, part.split(".")):
            m = re.fullmatch(r"([A-Za-zµ]+|1)(-?\d+)?", token)
            if m is None:
                return None
            sym, power = m.group(1), sign * int(m.group(2) or 1)
            if sym in _SYMBOLS:
                f, base = _SYMBOLS[sym]
            elif sym[:1] in _PREFIXES and sym[1:] in _SYMBOLS:
                f, base = _PREFIXES[sym[0]] * _SYMBOLS[sym[1:]][0], _SYMBOLS[sym[1:]][1]
            else:
                return None
            factor *= f**power
            for b, e in base.items():
                exps[b] = exps.get(b, 0) + power * e
    return factor, {b: e for b, e in exps.items() if e}


def parse_set(text: str) -> tuple[str, float | list, str | None]:
    """'block.param=value[unit]' -> (path, value, unit or None); a clear error otherwise."""
    path, eq, rest = text.strip().partition("=")
    if not eq or not _PATH.match(path):
        raise ModelError(f"--set '{text}': expected block.param=value or block.param=value[unit]")
    raw, unit = rest.strip(), None
    cut = raw.rfind("[")
    if raw.endswith("]") and cut > 0 and not _parses(raw):  # 'value[unit]', not a (nested) list
        raw, unit = raw[:cut].strip(), raw[cut + 1:-1].strip()
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        glued = re.fullmatch(r"([-+0-9.eE]+)\s*([A-Za-zµ][\w./µ-]*)", raw)
        hint = f"; a unit goes in brackets: {path}={glued.group(1)}[{glued.group(2)}]" if glued else ""
        raise ModelError(f"--set '{text}': value '{raw}' is not a number or a [list]{hint}") from None
    if not _numeric(value):
        raise ModelError(f"--set '{text}': value '{raw}' is not a number or a list of numbers")
    return path, value, unit


def _parses(text: str) -> bool:
    try:
        json.loads(text)
    except json.JSONDecodeError:
        return False
    return True


def _numeric(v: object) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, list) and all(_numeric(x) for x in v)


def to_si(value: float | list, unit: str | None, expected: str, where: str) -> float | list:
    """Convert ``value`` given in ``unit`` to the parameter's unit ``expected``."""
    if unit is None or unit == expected:
        return value
    factor = CONVERSIONS.get((unit, expected))
    if factor is None:
        given, target = unit_factor(unit), unit_factor(expected)
        if given is None or target is None or given[1] != target[1]:
            raise ModelError(f"{where}: unit [{unit}] does not convert to the parameter's unit [{expected}]")
        factor = given[0] / target[0]
    return _scale(value, factor)


def resolved_unit(block: object, unit: str) -> str:
    """A generic block's parameter unit with its placeholders filled in: '(of y)' is the unit of the
    block's port y (a Step driving an Angle takes --set ref.after=10[deg]); '(of y)/(of u)' a ratio."""
    if "(of " not in unit:
        return unit
    ports = {**getattr(block, "inputs", {}), **getattr(block, "outputs_spec", {})}

    def port_unit(m: re.Match[str]) -> str:
        spec = ports.get(m.group(1))
        return spec.unit if spec is not None and spec.unit else m.group(0)

    filled = re.sub(r"\(of (\w+)\)", port_unit, unit)
    return filled if "(of " in filled else filled.replace("(", "").replace(")", "")


def _scale(v: float | list, f: float) -> float | list:
    return [_scale(x, f) for x in v] if isinstance(v, list) else v * f


def parse_params(diagram: object, sets: list[str]) -> dict[str, float | list]:
    """CLI overrides as a run's parameters ("block.param" -> value in the parameter's SI unit),
    each unit checked against the parameter's; the diagram is not changed."""
    params = {}
    for text in sets:
        path, value, unit = parse_set(text)
        blk_path, pname = path.rsplit(".", 1)
        blk = diagram._leaf_block(blk_path)  # type: ignore[attr-defined]
        spec = next((p for p in blk.parameters if p.name == pname), None)
        if spec is not None:
            value = to_si(value, unit, resolved_unit(blk, spec.unit), f"--set {path}")
        params[path] = value
    return params
