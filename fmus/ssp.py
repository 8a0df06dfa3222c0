"""SSP 1.0 system files: a diagram as SystemStructure.ssd + one co-simulation FMU per block
(``to_ssp``), and any .ssp of co-simulation FMUs read back as a diagram of FMUBlocks
(``from_ssp``). The SSD carries the connectors' units (ssc:Units with SI base units), each
component's communication step (the OSP annotation ``osp:StepSizeHint`` that libcosim reads) and its
parameter values and input defaults as an inline SSV parameter set: an input bound there and left
unconnected keeps that value; an unconnected input without one is an error, as in a diagram."""

from __future__ import annotations

import atexit
import re
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.etree import ElementTree as ET
from xml.sax.saxutils import escape, quoteattr

from fmpy.model_description import read_model_description
from jointsim.components.block import ModelError
from jointsim.systems.diagram import Diagram

from .archive import ArchiveError, extract_private
from .export import export_fmu
from .fmu_block import FMUBlock, port_name

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram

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


def _units_element(units: set[str]) -> str:
    rows = []
    for u in sorted(units):
        base = base_unit(u) or {}
        attrs = " ".join(f'{b}="{e}"' for b, e in sorted(base.items()))
        rows.append(f"    <ssc:Unit name={quoteattr(u)}><ssc:BaseUnit {attrs}/></ssc:Unit>")
    return "  <ssd:Units>\n" + "\n".join(rows) + "\n  </ssd:Units>\n" if rows else ""


def _parameter_bindings(fmu: Path, name: str, input_defaults: dict[str, float]) -> str:
    """The component's parameter values and its inputs' defaults (the inputs a jointsim block gives a
    default; an unconnected one keeps it) as an inline SSV parameter set (names as in its FMU)."""
    md = read_model_description(str(fmu), validate=False)
    pad = " " * 18
    values = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.start is not None}
    values |= input_defaults
    rows = [f"{pad}<ssv:Parameter name={quoteattr(n)}><ssv:Real value={quoteattr(repr(x))}/></ssv:Parameter>"
            for n, x in values.items()]
    if not rows:
        return ""
    return ("        <ssd:ParameterBindings>\n          <ssd:ParameterBinding>\n            <ssd:ParameterValues>\n"
            f'              <ssv:ParameterSet version="1.0" name={quoteattr(name)}>\n                <ssv:Parameters>\n'
            + "\n".join(rows) + "\n                </ssv:Parameters>\n              </ssv:ParameterSet>\n"
            "            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>\n")


def component_name(path: str) -> str:
    return path.replace("/", "__")


def to_ssp(diagram: Diagram, path: str | Path, step: float | None = None) -> Path:
    """Write ``path`` (.ssp): every leaf block exported as its own FMI 2.0 co-simulation FMU,
    all its inputs and outputs as connectors (with units), the diagram's connections between them,
    each component's communication step and parameter values."""
    path = Path(path)
    if path.suffix != ".ssp":
        raise ModelError(f"to_ssp: {path} must end in .ssp")
    plan = diagram.plan(step or diagram.scenario.get("step"))
    flat = diagram.flatten()
    elements, connections = [], []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fmu_files = {}
        units: set[str] = set()
        for p, blk in flat.blocks.items():
            single = Diagram(component_name(p).replace("__", "_") or "block")
            single.add(blk)
            name = component_name(p)
            fmu = export_fmu(single, work / f"{name}.fmu", outputs=[f"{blk.name}.{o}" for o in blk.outputs_spec],
                             inputs=[f"{blk.name}.{i}" for i in blk.inputs], step=plan.step, model_name=name)
            fmu_files[name] = fmu
            conns = []
            defaults = {f"{blk.name}.{port}" + (f"[{i}]" if spec.size > 1 else ""): float(spec.default[i])
                        for port, spec in blk.inputs.items() if spec.default is not None for i in range(spec.size)}
            for port, spec in list(blk.inputs.items()) + list(blk.outputs_spec.items()):
                kind = "input" if port in blk.inputs else "output"
                unit = spec.unit if spec.unit and base_unit(spec.unit) else ""
                if unit:
                    units.add(unit)
                for i in range(spec.size):
                    cname = f"{blk.name}.{port}" + (f"[{i}]" if spec.size > 1 else "")
                    real = f"<ssc:Real unit={quoteattr(unit)}/>" if unit else "<ssc:Real/>"
                    conns.append(f'          <ssd:Connector name={quoteattr(cname)} kind="{kind}">{real}'
                                 '</ssd:Connector>')
            rate = plan.rates[p].period or 1  # continuous blocks step with the base step
            comm_step = rate * plan.step
            elements.append(f'      <ssd:Component name={quoteattr(name)} source="resources/{escape(name)}.fmu" '
                            'type="application/x-fmu-sharedlibrary">\n        <ssd:Connectors>\n'
                            + "\n".join(conns) + "\n        </ssd:Connectors>\n"
                            + _parameter_bindings(fmu, name, defaults)
                            + f'        <ssd:Annotations>\n          <ssc:Annotation type="{STEP_ANNOTATION}">'
                            f'<osp:StepSizeHint value="{comm_step!r}"/></ssc:Annotation>\n'
                            "        </ssd:Annotations>\n      </ssd:Component>")
        for c in flat.connections:
            sblk, dblk = flat.blocks[c.src], flat.blocks[c.dst]
            size = sblk.port(c.src_port).size
            for i in range(size):
                sfx = f"[{i}]" if size > 1 else ""
                connections.append(
                    f'      <ssd:Connection startElement={quoteattr(component_name(c.src))} '
                    f'startConnector={quoteattr(f"{sblk.name}.{c.src_port}{sfx}")} '
                    f'endElement={quoteattr(component_name(c.dst))} '
                    f'endConnector={quoteattr(f"{dblk.name}.{c.dst_port}{sfx}")}/>')
        stop = float(diagram.scenario.get("t_end", 1.0))
        ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="{NS['ssc']}" xmlns:ssd="{NS['ssd']}" xmlns:ssv="{NS['ssv']}"
  xmlns:osp="{NS['osp']}" version="1.0" name={quoteattr(diagram.name)} generationTool="jointsim">
  <ssd:System name={quoteattr(diagram.name)}>
    <ssd:Elements>
{chr(10).join(elements)}
    </ssd:Elements>
    <ssd:Connections>
{chr(10).join(connections)}
    </ssd:Connections>
  </ssd:System>
{_units_element(units)}  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}"/>
</ssd:SystemStructureDescription>
"""
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f".{path.name}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for name, fmu in fmu_files.items():
                zf.write(fmu, f"resources/{name}.fmu")
        part.replace(path)
    return path


def from_ssp(path: str | Path, name: str | None = None, **fmu_options: Any) -> Diagram:
    """A diagram of FMUBlocks from an .ssp of co-simulation FMUs (flat systems): inline SSV parameter
    values (and input defaults) set the FMUs' parameters, a step-size hint each component's
    communication step (the diagram's step defaults to the smallest). ``fmu_options`` go to every
    FMUBlock (``isolate``, ``fmu_timeout``)."""
    try:
        folder = extract_private(path, "SSP")
    except ArchiveError as exc:
        raise ModelError(str(exc)) from None
    atexit.register(shutil.rmtree, folder, True)  # the FMUBlocks read their files from here
    ssd_file = folder / "SystemStructure.ssd"
    if not ssd_file.is_file():
        raise ModelError(f"SSP {path}: no SystemStructure.ssd")
    try:
        root = ET.parse(ssd_file).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"SSP {path}: SystemStructure.ssd is not valid XML: {exc}") from None
    system = root.find("ssd:System", NS)
    if system is None:
        raise ModelError(f"SSP {path}: SystemStructure.ssd has no ssd:System")
    d = Diagram("".join(ch if ch.isalnum() or ch == "_" else "_" for ch in (name or root.get("name") or "ssp")))
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        cname, source = comp.get("name"), comp.get("source", "")
        fmu = (folder / source).resolve()
        if folder.resolve() not in fmu.parents:
            raise ModelError(f"SSP {path}: component {cname} points outside the archive ({source})")
        bound = _bound_values(comp)
        inputs = {c.get("name", "") for c in comp.findall("ssd:Connectors/ssd:Connector[@kind='input']", NS)}
        values = {n: v for n, v in bound.items() if n not in inputs}
        defaults = {n: v for n, v in bound.items() if n in inputs}
        step_note = next((e for e in comp.iterfind(f"ssd:Annotations/ssc:Annotation[@type='{STEP_ANNOTATION}']/*", NS)
                          if e.tag.endswith("}StepSizeHint")), None)  # any namespace URI, as OSP tools read it
        comm_step = float(step_note.get("value")) if step_note is not None else None
        try:
            d.add(FMUBlock(cname, fmu, communication_step=comm_step, input_defaults=defaults, **fmu_options,
                           **values))
        except ModelError as exc:
            raise ModelError(f"SSP {path}: component {cname}: {exc}") from None
        if comm_step is not None:
            d.scenario["step"] = min(comm_step, d.scenario.get("step", comm_step))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unit checks happen inside each FMU's description
        for con in system.findall("ssd:Connections/ssd:Connection", NS):
            d.connect(f"{con.get('startElement')}.{port_name(con.get('startConnector', ''))}",
                      f"{con.get('endElement')}.{port_name(con.get('endConnector', ''))}")
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is not None and exp.get("stopTime"):
        d.scenario["t_end"] = float(exp.get("stopTime"))
    return d


def _bound_values(comp: ET.Element) -> dict[str, float]:
    """Parameter values of a component's inline SSV parameter sets (Real, Integer, Boolean)."""
    values: dict[str, float] = {}
    for prm in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                            "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
        for kind in ("Real", "Integer", "Boolean"):
            value = prm.find(f"ssv:{kind}", NS)
            if value is not None:
                text = value.get("value", "")
                values[prm.get("name", "")] = 1.0 if text == "true" else 0.0 if text == "false" else float(text)
    return values
