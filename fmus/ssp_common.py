"""What SSP writing (fmus/ssp.py) and reading (fmus/ssp_read.py) share: the namespaces, the OSP
step-size annotation and the SI base units of our unit symbols."""

from __future__ import annotations

import re

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
# a component's communication step, as the Open Simulation Platform writes it (libcosim and Vico read it)
STEP_ANNOTATION = "com.opensimulationplatform"
# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) of the unit symbols our ports use
BASE_UNITS = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1}, "mol": {"mol": 1},
              "cd": {"cd": 1}, "rad": {"rad": 1}, "N": {"kg": 1, "m": 1, "s": -2},
              "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
              "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "Hz": {"s": -1}, "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
              "H": {"kg": 1, "m": 2, "s": -2, "A": -2}, "Wb": {"kg": 1, "m": 2, "s": -2, "A": -1},
              "deg": None}


def base_unit(unit: str) -> dict[str, int] | None:
    """The SI base-unit exponents of a unit written like ours ('N.m.s/rad', 'kg.m2', 'm/s2'); None
    when a symbol is not a product of SI units (then the connector carries no unit)."""
    if not unit or unit == "1" or "|" in unit or "(" in unit:
        return None
    exps: dict[str, int] = {}
    for sign, part in zip((1, -1), (unit.split("/", 1) + [""])[:2]):
        for factor in filter(None, part.split(".")):
            match = re.fullmatch(r"([A-Za-z]+?)(-?\d*)", factor)
            symbol = match.group(1) if match else ""
            if BASE_UNITS.get(symbol) is None:
                return None
            power = sign * int(match.group(2) or 1)
            for b, e in BASE_UNITS[symbol].items():
                exps[b] = exps.get(b, 0) + power * e
    return {b: e for b, e in exps.items() if e}
