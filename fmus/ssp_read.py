"""Reading an SSP 1.0 system (``from_ssp``): every standard construct that changes numbers is read,
everything else is refused in one line, nothing is ignored. Read: co-simulation FMU components;
parameter values inline or in an external SSV file (``ParameterBinding source``), with ``prefix``
and a parameter mapping (inline or an SSM file, entries with transformations), at the component and
at the system level; connections with a linear, boolean-mapping or integer-mapping transformation
(a block between the ends); connector units, converted between compatible ones through their
``ssc:Unit`` definitions (factor, offset); the DefaultExperiment; the OSP step-size hint. Annotations
and graphical information do not change numbers and are passed over."""

from __future__ import annotations

import atexit
import math
import shutil
import warnings
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from jointsim.components.basic import Affine, ValueMap
from jointsim.components.block import ModelError
from jointsim.systems.diagram import Diagram

from .archive import ArchiveError, extract_private
from .fmu_block import FMUBlock
from .ssp_common import NS, STEP_ANNOTATION

SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
NSR = {**NS, "ssm": SSM}  # the namespaces the reader looks in
_TAG = {prefix: "{" + uri + "}" for prefix, uri in NSR.items()}
# what the reader reads, by namespace and element name; whatever else the SSD holds is refused
READ = {
    "ssd": {"SystemStructureDescription", "System", "Elements", "Component", "Connectors", "Connector",
            "Connections", "Connection", "ParameterBindings", "ParameterBinding", "ParameterValues",
            "ParameterMapping", "Units", "DefaultExperiment", "Annotations", "ElementGeometry",
            "ConnectorGeometry", "ConnectionGeometry", "SystemGeometry", "GraphicalElements", "Note"},
    "ssc": {"Real", "Integer", "Boolean", "Unit", "BaseUnit", "LinearTransformation",
            "BooleanMappingTransformation", "IntegerMappingTransformation", "MapEntry", "Annotation"},
    "ssv": {"ParameterSet", "Parameters", "Parameter", "Real", "Integer", "Boolean", "Units"},
    "ssm": {"ParameterMapping", "MappingEntry"},
}
FMU_TYPES = ("application/x-fmu-sharedlibrary", None)
SSV_TYPES = ("application/x-ssp-parameter-set", None)
SSM_TYPES = ("application/x-ssp-parameter-mapping", None)


def _local(tag: str) -> tuple[str, str]:
    """(namespace prefix or the URI, local name) of an element tag."""
    uri, _, name = tag[1:].partition("}") if tag.startswith("{") else ("", "", tag)
    prefix = next((p for p, t in _TAG.items() if t == "{" + uri + "}"), uri)
    return prefix, name


def check_supported(root: ET.Element, where: str) -> None:
    """Refuse, naming it, the first element the reader would not read (annotations' contents are
    tool-specific and pass)."""
    def visit(el: ET.Element) -> None:
        prefix, name = _local(el.tag)
        if name not in READ.get(prefix, set()):
            raise ModelError(f"{where}: <{prefix}:{name}> is not supported by jointsim's SSP reader (it reads "
                             "flat systems of co-simulation FMUs, SSV/SSM parameters, linear and boolean/integer "
                             "mapping transformations and units)")
        if (prefix, name) in (("ssc", "Annotation"), ("ssd", "GraphicalElements")):
            return
        if (prefix, name) == ("ssd", "Elements") and el.find("ssd:System", NSR) is not None:
            raise ModelError(f"{where}: nested systems (ssd:System inside ssd:Elements) are not supported")
        for child in el:
            visit(child)

    visit(root)


def _number(text: str | None, what: str) -> float:
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelError(f"{what}: '{text}' is not a number") from None


# ---- units ---------------------------------------------------------------------------------------
Unit = tuple[tuple[tuple[str, int], ...], float, float]  # (base exponents, factor, offset)
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_definitions(*roots: ET.Element | None) -> dict[str, Unit]:
    """name -> (SI base exponents, factor, offset) of the ssc:Unit elements under ``roots``."""
    units: dict[str, Unit] = {}
    for root in roots:
        if root is None:
            continue
        for u in root.iter(_TAG["ssc"] + "Unit"):
            b = u.find("ssc:BaseUnit", NSR)
            attrs = b.attrib if b is not None else {}
            exps = tuple((k, int(attrs[k])) for k in BASE if int(attrs.get(k, 0)))
            units[u.get("name", "")] = (exps, float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)))
    return units


def conversion(src: str, dst: str, units: dict[str, Unit], where: str) -> tuple[float, float] | None:
    """(factor, offset) taking a value in unit ``src`` to unit ``dst``; None when they are the same
    (or either is not given); a ModelError when they measure different things or are not defined."""
    if not src or not dst or src == dst:
        return None
    missing = [u for u in (src, dst) if u not in units]
    if missing:
        raise ModelError(f"{where}: unit '{missing[0]}' has no ssc:Unit definition to convert {src} -> {dst}")
    (e1, f1, o1), (e2, f2, o2) = units[src], units[dst]
    if e1 != e2:
        raise ModelError(f"{where}: units {src} and {dst} measure different quantities; no conversion")
    factor, offset = f1 / f2, (o1 - o2) / f2  # v_dst = (f1 v + o1 - o2) / f2
    return None if factor == 1.0 and offset == 0.0 else (factor, offset)


# ---- parameters ----------------------------------------------------------------------------------
def _parameter_set(ps: ET.Element, where: str) -> tuple[dict[str, float], dict[str, str]]:
    """(name -> value, name -> unit) of an ssv:ParameterSet (String parameters are refused)."""
    values, units = {}, {}
    for prm in ps.findall("ssv:Parameters/ssv:Parameter", NSR):
        name = prm.get("name", "")
        typed = next((prm.find(f"ssv:{k}", NSR) for k in ("Real", "Integer", "Boolean")
                      if prm.find(f"ssv:{k}", NSR) is not None), None)
        if typed is None:
            kinds = ", ".join(_local(c.tag)[1] for c in prm) or "none"
            raise ModelError(f"{where}: parameter {name}: type {kinds} is not supported (Real, Integer, Boolean)")
        values[name] = _number(typed.get("value"), f"{where}: parameter {name}")
        if typed.get("unit"):
            units[name] = typed.get("unit", "")
    return values, units


def _read_xml(folder: Path, source: str, where: str) -> ET.Element:
    """The XML file ``source`` names, relative to the SSD at the archive's root (never outside it)."""
    path = (folder / source).resolve()
    if folder.resolve() not in path.parents:
        raise ModelError(f"{where}: {source} points outside the archive")
    if not path.is_file():
        raise ModelError(f"{where}: {source} is not in the archive")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{where}: {source} is not valid XML: {exc}") from None


def _transform(el: ET.Element | None, value: float, where: str) -> float:
    """A parameter value through a mapping entry's transformation."""
    if el is None:
        return value
    prefix, name = _local(el.tag)
    if name == "LinearTransformation":
        return float(el.get("factor", 1.0)) * value + float(el.get("offset", 0.0))
    table = {_number(m.get("source"), where): _number(m.get("target"), where) for m in el.findall("ssc:MapEntry", NSR)}
    return table.get(value, value)


def binding_values(binding: ET.Element, folder: Path, units: dict[str, Unit], where: str,
                   ) -> tuple[dict[str, float], dict[str, str], dict[str, Unit]]:
    """The connector values one ssd:ParameterBinding gives: its inline or external (SSV) parameter
    set, names with ``prefix``, through its parameter mapping (inline or SSM); (values, their units,
    ``units`` with the unit definitions of the parameter set added)."""
    if binding.get("type") not in SSV_TYPES:
        raise ModelError(f"{where}: parameter binding of type {binding.get('type')} is not supported (SSV)")
    inline = binding.find("ssd:ParameterValues/ssv:ParameterSet", NSR)
    if binding.get("source"):
        ps = _read_xml(folder, binding.get("source", ""), where)
        units = {**units, **unit_definitions(ps)}
    elif inline is not None:
        ps = inline
        units = {**units, **unit_definitions(ps)}
    else:
        raise ModelError(f"{where}: a ParameterBinding with neither a source nor inline ParameterValues")
    values, value_units = _parameter_set(ps, where)
    mapping = binding.find("ssd:ParameterMapping", NSR)
    if mapping is not None:
        if mapping.get("type") not in SSM_TYPES:
            raise ModelError(f"{where}: parameter mapping of type {mapping.get('type')} is not supported (SSM)")
        ssm = _read_xml(folder, mapping.get("source", ""), where) if mapping.get("source") else \
            mapping.find("ssm:ParameterMapping", NSR)
        if ssm is None:
            raise ModelError(f"{where}: a ParameterMapping with neither a source nor an inline ssm:ParameterMapping")
        mapped, mapped_units = dict(values), dict(value_units)
        for entry in ssm.findall("ssm:MappingEntry", NSR):
            src, dst = entry.get("source", ""), entry.get("target", "")
            if src not in values:
                raise ModelError(f"{where}: parameter mapping entry {src} -> {dst}: no parameter {src}")
            mapped.pop(src, None)
            mapped[dst] = _transform(next(iter(entry), None), values[src], where)
            if src in value_units:
                mapped_units[dst] = mapped_units.pop(src)
        values, value_units = mapped, mapped_units
    prefix = binding.get("prefix", "")
    return ({prefix + k: v for k, v in values.items()}, {prefix + k: u for k, u in value_units.items()}, units)


# ---- the system ----------------------------------------------------------------------------------
def from_ssp(path: str | Path, name: str | None = None, **fmu_options: Any) -> Diagram:
    """A diagram of FMUBlocks from an .ssp of co-simulation FMUs (a flat system); see the module
    docstring for what is read. ``fmu_options`` go to every FMUBlock (``isolate``, ``fmu_timeout``)."""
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
    where = f"SSP {path}"
    check_supported(root, where)
    system = root.find("ssd:System", NSR)
    if system is None:
        raise ModelError(f"{where}: SystemStructure.ssd has no ssd:System")
    units = unit_definitions(root)
    d = Diagram("".join(ch if ch.isalnum() or ch == "_" else "_" for ch in (name or root.get("name") or "ssp")))
    # system-level bindings name connectors "component.connector"
    system_values: dict[str, float] = {}
    for binding in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NSR):
        system_values.update(_converted(binding, folder, units, {}, f"{where}: system parameters"))
    connector_units: dict[tuple[str, str], str] = {}
    for comp in system.findall("ssd:Elements/ssd:Component", NSR):
        cname, source = comp.get("name", ""), comp.get("source", "")
        at = f"{where}: component {cname}"
        if comp.get("type") not in FMU_TYPES:
            raise ModelError(f"{at}: type {comp.get('type')} is not supported (co-simulation FMUs)")
        fmu = (folder / source).resolve()
        if folder.resolve() not in fmu.parents:
            raise ModelError(f"{at} points outside the archive ({source})")
        kinds = {}
        for c in comp.findall("ssd:Connectors/ssd:Connector", NSR):
            kinds[c.get("name", "")] = c.get("kind")
            typed = next(iter(c), None)
            if typed is not None and typed.get("unit"):
                connector_units[(cname, c.get("name", ""))] = typed.get("unit", "")
        own = {k.split(".", 1)[1]: v for k, v in system_values.items() if k.split(".", 1)[0] == cname}
        for binding in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NSR):
            own.update(_converted(binding, folder, units, {n: connector_units.get((cname, n), "") for n in kinds}, at))
        values = {n: v for n, v in own.items() if kinds.get(n) != "input"}
        defaults = {n: v for n, v in own.items() if kinds.get(n) == "input"}
        step_note = next((e for e in comp.iterfind(f"ssd:Annotations/ssc:Annotation[@type='{STEP_ANNOTATION}']/*", NSR)
                          if e.tag.endswith("}StepSizeHint")), None)  # any namespace URI, as OSP tools read it
        comm_step = float(step_note.get("value", "")) if step_note is not None else None
        try:
            d.add(FMUBlock(cname, fmu, communication_step=comm_step, input_defaults=defaults, **fmu_options,
                           **values))
        except ModelError as exc:
            raise ModelError(f"{at}: {exc}") from None
        if comm_step is not None:
            d.run = d.run.updated(step=min(comm_step, d.run.step or comm_step))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unit checks happen inside each FMU's description
        for i, con in enumerate(system.findall("ssd:Connections/ssd:Connection", NSR)):
            _connect(d, con, i, units, connector_units, where)
    exp = root.find("ssd:DefaultExperiment", NSR)
    if exp is not None and exp.get("stopTime"):
        d.run = d.run.updated(t_end=float(exp.get("stopTime", "")) - float(exp.get("startTime", 0.0) or 0.0))
    return d


def _converted(binding: ET.Element, folder: Path, units: dict[str, Unit], connector_units: dict[str, str],
               where: str) -> dict[str, float]:
    """A binding's values in their connectors' units (a value given in another, compatible unit is
    converted; the FMU's own unit is its connector's where one is declared)."""
    values, value_units, units = binding_values(binding, folder, units, where)
    out = {}
    for n, v in values.items():
        conv = conversion(value_units.get(n, ""), connector_units.get(n, ""), units, f"{where}: parameter {n}")
        out[n] = v if conv is None else conv[0] * v + conv[1]
    return out


def _connect(d: Diagram, con: ET.Element, index: int, units: dict[str, Unit],
             connector_units: dict[tuple[str, str], str], where: str) -> None:
    """One connection; a transformation or a unit conversion becomes a block between its ends."""
    s_el, s_con = con.get("startElement", ""), con.get("startConnector", "")
    e_el, e_con = con.get("endElement", ""), con.get("endConnector", "")
    if not s_el or not e_el:
        raise ModelError(f"{where}: connection {s_con} -> {e_con}: connections to the system's own connectors "
                         "are not supported (give startElement and endElement)")
    src, dst = f"{s_el}.{s_con}", f"{e_el}.{e_con}"  # the FMUs' own names (FMUBlock.port_aliases)
    at = f"{where}: connection {s_el}.{s_con} -> {e_el}.{e_con}"
    transform = next((c for c in con if _local(c.tag)[1].endswith("Transformation")), None)
    s_unit, e_unit = connector_units.get((s_el, s_con), ""), connector_units.get((e_el, e_con), "")
    if s_unit and e_unit and s_unit in units and e_unit in units and units[s_unit][0] != units[e_unit][0]:
        raise ModelError(f"unit mismatch: {e_el}.{e_con} [{e_unit}] <- {s_el}.{s_con} [{s_unit}] ({where}: the "
                         "connectors' units measure different quantities)")
    conv = conversion(s_unit, e_unit, units, at)
    if transform is None and conv is None:
        d.connect(src, dst)
        return
    if transform is not None and conv is not None:
        raise ModelError(f"{at}: a transformation between connectors of different units is not supported")
    q_in, q_out = (d.items[el].port(d.items[el].port_aliases.get(c, c)).quantity
                   for el, c in ((s_el, s_con), (e_el, e_con)))
    label = f"ssp_map{index + 1}"
    if conv is not None:
        block = Affine(label, conv[0], conv[1], quantity=q_in, out_quantity=q_out)
    elif _local(transform.tag)[1] == "LinearTransformation":
        factor, offset = float(transform.get("factor", 1.0)), float(transform.get("offset", 0.0))
        if not (math.isfinite(factor) and math.isfinite(offset)):
            raise ModelError(f"{at}: LinearTransformation factor {factor} / offset {offset} must be finite")
        block = Affine(label, factor, offset, quantity=q_in, out_quantity=q_out)
    else:
        entries = [(_number(m.get("source"), at), _number(m.get("target"), at))
                   for m in transform.findall("ssc:MapEntry", NSR)]
        block = ValueMap(label, entries, quantity=q_in, out_quantity=q_out)
    d.add(block)
    d.connect(src, f"{label}.u")
    d.connect(f"{label}.y", dst)
