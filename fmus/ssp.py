"""SSP 1.0 system files: a diagram as SystemStructure.ssd + one co-simulation FMU per block
(``to_ssp``), and any .ssp of co-simulation FMUs read back as a diagram of FMUBlocks
(``from_ssp``). Parameter values travel as the start values of each FMU's parameters."""

from __future__ import annotations

import atexit
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree as ET
from xml.sax.saxutils import escape, quoteattr

from jointsim.components.block import ModelError
from jointsim.systems.diagram import Diagram

from .archive import ArchiveError, extract_private
from .export import export_fmu
from .fmu_block import FMUBlock, port_name

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


def component_name(path: str) -> str:
    return path.replace("/", "__")


def to_ssp(diagram: Diagram, path: str | Path, step: float | None = None) -> Path:
    """Write ``path`` (.ssp): every leaf block exported as its own FMI 2.0 co-simulation FMU,
    all its inputs and outputs as connectors, the diagram's connections between them."""


    path = Path(path)
    if path.suffix != ".ssp":
        raise ModelError(f"to_ssp: {path} must end in .ssp")
    plan = diagram.plan(step or diagram.scenario.get("step"))
    flat = diagram.flatten()
    elements, connections = [], []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fmu_files = {}
        for p, blk in flat.blocks.items():
            single = Diagram(component_name(p).replace("__", "_") or "block")
            single.add(blk)
            name = component_name(p)
            fmu = export_fmu(single, work / f"{name}.fmu", outputs=[f"{blk.name}.{o}" for o in blk.outputs_spec],
                             inputs=[f"{blk.name}.{i}" for i in blk.inputs], step=plan.step, model_name=name)
            fmu_files[name] = fmu
            conns = []
            for port, spec in list(blk.inputs.items()) + list(blk.outputs_spec.items()):
                kind = "input" if port in blk.inputs else "output"
                for i in range(spec.size):
                    cname = f"{blk.name}.{port}" + (f"[{i}]" if spec.size > 1 else "")
                    conns.append(f'          <ssd:Connector name={quoteattr(cname)} kind="{kind}">'
                                 '<ssc:Real/></ssd:Connector>')
            elements.append(f'      <ssd:Component name={quoteattr(name)} source="resources/{escape(name)}.fmu" '
                            'type="application/x-fmu-sharedlibrary">\n        <ssd:Connectors>\n'
                            + "\n".join(conns) + "\n        </ssd:Connectors>\n      </ssd:Component>")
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
<ssd:SystemStructureDescription xmlns:ssc="{NS['ssc']}" xmlns:ssd="{NS['ssd']}" version="1.0"
  name={quoteattr(diagram.name)} generationTool="jointsim">
  <ssd:System name={quoteattr(diagram.name)}>
    <ssd:Elements>
{chr(10).join(elements)}
    </ssd:Elements>
    <ssd:Connections>
{chr(10).join(connections)}
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}"/>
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


def from_ssp(path: str | Path, name: str | None = None) -> Diagram:
    """A diagram of FMUBlocks from an .ssp of co-simulation FMUs (flat systems)."""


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
        d.add(FMUBlock(cname, fmu))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unit checks happen inside each FMU's description
        for con in system.findall("ssd:Connections/ssd:Connection", NS):
            d.connect(f"{con.get('startElement')}.{port_name(con.get('startConnector', ''))}",
                      f"{con.get('endElement')}.{port_name(con.get('endConnector', ''))}")
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is not None and exp.get("stopTime"):
        d.scenario["t_end"] = float(exp.get("stopTime"))
    return d
