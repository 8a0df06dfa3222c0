"""SSP 1.0 system files: a diagram as SystemStructure.ssd + one co-simulation FMU per block
(``to_ssp``), and any .ssp of co-simulation FMUs read back as a diagram of FMUBlocks
(``from_ssp``, fmus/ssp_read.py). The SSD carries the connectors' units (ssc:Units with SI base units), each
component's communication step (the OSP annotation ``osp:StepSizeHint`` that libcosim reads) and its
parameter values and input defaults as an inline SSV parameter set: an input bound there and left
unconnected keeps that value; an unconnected input without one is an error, as in a diagram."""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import escape, quoteattr

from fmpy.model_description import read_model_description
from jointsim.components.block import ModelError
from jointsim.systems.diagram import Diagram
from jointsim.systems.layout import Params, RunLayout
from jointsim.systems.network import Absorbed, absorb
from jointsim.systems.results import atomic_write

from .export import export_fmu
from .ssp_common import NS, STEP_ANNOTATION, base_unit
from .ssp_read import from_ssp

__all__ = ["from_ssp", "to_ssp"]

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram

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


def _component_parameter(name: str, networks: Absorbed) -> str:
    """A run parameter 'block.param' as its component names it: an element's is its network's."""
    path, _, param = name.rpartition(".")
    if path in networks.members:
        hub, rel = networks.members[path]
        return f"{hub}.{rel}.{param}"
    return name


def to_ssp(diagram: Diagram, path: str | Path, step: float | None = None, params: Params | None = None) -> Path:
    """Write ``path`` (.ssp): every leaf block exported as its own FMI 2.0 co-simulation FMU,
    all its inputs and outputs as connectors (with units), the diagram's connections between them,
    each component's communication step and parameter values (``params`` over the blocks' own,
    "block.param" as for a run; the diagram is not changed)."""
    path = Path(path)
    if path.suffix != ".ssp":
        raise ModelError(f"to_ssp: {path} must end in .ssp")
    plan = diagram.plan(step or diagram.run.step)
    RunLayout(plan).values(params)  # every name and value checked before anything is built
    # an acausal network is two components, as in a run: its states (no feedthrough) and its readout
    flat, networks = absorb(diagram.flatten())
    params = {_component_parameter(k, networks): v for k, v in (params or {}).items()}
    unused = [k for k in params if not any(k.startswith(f"{q}.") for q in flat.blocks)]
    if unused:
        raise ModelError(f"to_ssp: parameter {unused[0]} is no component's (components: {', '.join(flat.blocks)})")
    elements, connections = [], []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fmu_files = {}
        units: set[str] = set()
        for p, blk in flat.blocks.items():
            single = Diagram(component_name(p).replace("__", "_") or "block")
            single.add(blk)
            name = component_name(p)
            own = {f"{blk.name}.{k[len(p) + 1:]}": v for k, v in params.items() if k.startswith(f"{p}.")}
            fmu = export_fmu(single, work / f"{name}.fmu", outputs=[f"{blk.name}.{o}" for o in blk.outputs_spec],
                             inputs=[f"{blk.name}.{i}" for i in blk.inputs], step=plan.step, model_name=name,
                             params=own or None)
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
        stop = float(diagram.run.t_end or 1.0)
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
        # atomic with a temporary name of its own, as export_fmu writes: two writers never share one file
        with atomic_write(path, "wb") as raw, zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for name, fmu in fmu_files.items():
                zf.write(fmu, f"resources/{name}.fmu")
    return path
