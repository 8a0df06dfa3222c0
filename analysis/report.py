"""``jointsim analyse``: every declared loop's margins (and each declared port's passivity) of a
system, written as margins.json and a self-contained report.html (images embedded)."""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from jointsim.components.block import ModelError
from jointsim.systems.drawing import svg
from jointsim.systems.layout import Params
from jointsim.systems.results import atomic_write

from .linearize import OperatingPoint, run_numerics
from .loop_plots import png_data_uri
from .margins import LoopMargins, PassivityResult, loop_margins_each, passivity, passivity_terms

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram
    from jointsim.systems.experiment import Experiment
    from jointsim.systems.run_config import RunConfig


LOOP_KEYS = {"at": "the connection to open (block.input)", "kind": "a label (joint position, current, ...)",
             "t_op": "operating time [s] on the run's trajectory (default: the start, solved for a steady state)",
             "model": "discrete (default) or continuous", "friction": "sliding (default) or held"}
PORT_KEYS = {"input": "the force-like input (block.port)", "output": "its velocity (block.port)",
             "channels": "[(input element, output element), ...]", "lmi": "run the LMI test (default true)",
             "t_op": LOOP_KEYS["t_op"], "friction": LOOP_KEYS["friction"],
             "terms": "{term: {block.param: value that switches it off}}: a port found not passive is tested "
                      "again with each term off (one linearisation each), naming the term behind the band"}


def require_loops(experiment: Experiment, system: str) -> None:
    """Refuse a system with no loops and no ports to analyse; for a file of one's own, say how to declare them."""
    from jointsim.systems.user_file import is_user_file

    if not experiment.loops and not experiment.passivity:
        hint = (" (in the file: EXPERIMENT = Experiment(name, build, loops={'position': {'at': 'plant.tau', "
                "'kind': 'joint position'}}), as examples/my_rotor.py does)") if is_user_file(system) else ""
        raise ModelError(f"system '{system}' declares no loops to analyse{hint}")


def check_specs(experiment: Experiment) -> None:
    """Refuse a loop or port spec with a key ``analyse`` does not read, or without its required
    ones, in one line naming the spec and the keys it may have."""
    for what, specs, known, required in (("loop", experiment.loops, LOOP_KEYS, ("at",)),
                                         ("passivity port", experiment.passivity, PORT_KEYS, ("input", "output"))):
        for name, spec in specs.items():
            if not isinstance(spec, dict):
                raise ModelError(f"{what} '{name}' of {experiment.name}: expected a dict of {', '.join(known)}")
            wrong = sorted(set(spec) - set(known))
            missing = [k for k in required if k not in spec]
            if wrong or missing:
                what_is = f"unknown key(s) {', '.join(wrong)}" if wrong else f"missing {', '.join(missing)}"
                raise ModelError(f"{what} '{name}' of {experiment.name}: {what_is}; a {what} spec has "
                                 + "; ".join(f"{k}: {v}" for k, v in known.items()))


def analyse(experiment: Experiment, diagram: Diagram, native: bool = False, step: float | None = None,
            method: str | None = None, t_op: float | None = None, friction: str | None = None,
            params: Params | None = None, config: RunConfig | None = None) -> dict[str, Any]:
    """Margins of the experiment's loops and passivity of its ports on ``diagram``; a spec's
    ``t_op`` linearises on the run's trajectory at that time (e.g. drives sliding, or in contact),
    all found by one run to the latest of them, in generated C when ``native``. ``step`` and
    ``method`` (default: the run's, ``config`` or the diagram's ``run``) are the run's and the
    linearisation's numerics, ``params`` parameter values over the run's (the diagram unchanged);
    ``t_op`` and ``friction`` given here apply to every spec instead of its own."""
    check_specs(experiment)
    step, method, params = run_numerics(diagram, step, method, params, config)

    def spec_of(s: dict[str, Any]) -> dict[str, Any]:
        return {**s, **({"t_op": t_op} if t_op is not None else {}), **({"friction": friction} if friction else {})}

    specs = {n: spec_of(s) for n, s in experiment.loops.items()}
    ports_spec = {n: spec_of(s) for n, s in experiment.passivity.items()}
    times = sorted({s["t_op"] for s in [*specs.values(), *ports_spec.values()] if s.get("t_op")})
    operating: dict[float | None, dict[str, Any]] = {None: {}}
    for t, x in _states_at(diagram, times, native, step, method, params).items():
        operating[t] = {"op": OperatingPoint(t, x, steady=False)}

    def at(spec: dict[str, Any]) -> dict[str, Any]:
        return {**operating[spec.get("t_op") or None], "step": step, "method": method,
                "friction": spec.get("friction", "sliding"), "params": params}

    groups: dict[tuple[Any, str, str], list[str]] = {}  # loops at one operating point are linearised together
    for name, spec in specs.items():
        groups.setdefault((spec.get("t_op"), spec.get("model", "discrete"), spec.get("friction", "sliding")),
                          []).append(name)
    found: dict[str, LoopMargins] = {}
    for (_, kind, _), names in groups.items():
        ats = [specs[n]["at"] for n in names]
        for name, m in zip(names, loop_margins_each(diagram, ats, kind, **at(specs[names[0]]))):
            found[name] = m
    loops = {name: found[name] for name in specs}  # declaration order
    ports: dict[str, PassivityResult] = {}
    for name, spec in ports_spec.items():
        ports[name] = passivity(diagram, spec["input"], spec["output"], spec.get("channels"),
                                lmi=spec.get("lmi", True), **at(spec))
        if spec.get("terms") and not ports[name].passive_frequency_test:
            ports[name].terms = passivity_terms(diagram, spec["input"], spec["output"], spec["terms"],
                                                spec.get("channels"), **at(spec))
    return {"loops": loops, "passivity": ports, "numerics": {"step": diagram.plan(step).step, "method": method}}


def _states_at(diagram: Diagram, times: list[float], native: bool, step: float | None = None,
               method: str | None = None, params: Params | None = None) -> dict[float, Any]:
    """The engine's complete state at each of ``times`` on the diagram's trajectory: from one compiled
    run to the latest of them, or for FMU diagrams (which run stepwise) from a run each; ``step``,
    ``method`` and ``params`` default to the diagram's run."""
    if not times:
        return {}
    step, method, params = run_numerics(diagram, step, method, params)
    numerics = {"step": step, "method": method, "params": params}  # None: the diagram's run's
    if diagram.plan(step).symbolic:
        return dict(diagram.simulate(t_end=times[-1], native=native, snapshot_times=times, **numerics).snapshots)
    return {t: diagram.simulate(t_end=t, native=native, **numerics).final_state for t in times}


def write(system: str, results: dict[str, Any], out: Path, diagram: Diagram | None = None) -> list[Path]:
    """margins.json and report.html; with ``diagram``, the report opens with its picture, every
    analysed loop's opening marked (subsystems collapsed)."""
    loops: dict[str, LoopMargins] = results["loops"]
    ports: dict[str, PassivityResult] = results["passivity"]
    doc = {"system": system,
           "loops": {n: {**m.as_json(), "kind": n} for n, m in loops.items()},
           "passivity": {n: p.as_json() for n, p in ports.items()}}
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "margins.json") as f:
        json.dump(doc, f, indent=2, default=_json_default)
    with atomic_write(out / "report.html") as f:
        f.write(_html(system, loops, ports, _picture(diagram, loops) if diagram is not None else ""))
    return [out / "margins.json", out / "report.html"]


def _picture(diagram: Diagram, loops: dict[str, LoopMargins]) -> str:
    """The diagram as an embedded SVG with each loop's opening in red."""
    opened: dict[str, str] = {}
    for name, m in loops.items():
        opened[m.at] = ", ".join(filter(None, [opened.get(m.at), name]))
    text = svg(diagram, collapse=True, opened=opened)
    data = base64.b64encode(text.encode()).decode()
    return (f'<img style="max-width:100%" src="data:image/svg+xml;base64,{data}" '
            f'alt="the diagram, where each loop is opened marked in red">')


def lmi_text(p: PassivityResult) -> str:
    """python-control's LMI verdict in words, or why there is none (not requested: the LMI takes
    seconds for tens of states; cvxopt missing; the solver failed)."""
    return {True: "passive", False: "not passive"}.get(p.passive_lmi, p.lmi_note)  # type: ignore[arg-type]


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    raise TypeError(type(x))


def _loop_figures(m: LoopMargins) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = m.figure()
    img = png_data_uri(fig)
    plt.close(fig)
    return f'<img style="max-width:100%" src="{img}" alt="Bode and Nyquist with the margins marked, pole map, zoom">'


def _folded(values: dict[str, float], units: dict[str, str] | None = None,
            keep: int = 3) -> list[tuple[str, str]]:
    """Operating-point rows with their units and long vectors folded: 'pg.buffer[0..399]' shows its
    first entries and its range instead of 400 rows."""
    groups: dict[str, list[tuple[str, float]]] = {}
    for k, v in values.items():
        groups.setdefault(re.sub(r"\[\d+\]$", "", k), []).append((k, float(v)))
    rows = []
    for base, entries in groups.items():
        unit = (units or {}).get(entries[0][0], "")
        sfx = f" {unit}" if unit and unit != "1" else ""
        if len(entries) <= keep + 1:
            rows += [(k, f"{v:.6g}{sfx}") for k, v in entries]
        else:
            vals = [v for _, v in entries]
            head = ", ".join(f"{v:.4g}" for v in vals[:keep])
            rows.append((f"{base}[0..{len(vals) - 1}]", f"{head}, ... ({len(vals)} entries, {min(vals):.4g} to "
                                                      f"{max(vals):.4g}{sfx})"))
    return rows


def _fmt(x: float, unit: str = "") -> str:
    return "inf" if not math.isfinite(x) else f"{x:.4g}{unit}"


def _summary(loops: dict[str, LoopMargins], ports: dict[str, PassivityResult]) -> str:
    """All loops (and ports) in one table, before the details."""
    rows = ["<h2>summary</h2><table><tr><th>loop</th><th>verdict</th><th>worst PM [deg]</th><th>at [Hz]</th>"
            "<th>GM [dB]</th><th>delay margin [ms]</th><th>crossovers</th><th>P</th><th>N</th></tr>"]
    for name, m in loops.items():
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(m.verdict)}</td>"
                    f"<td>{_fmt(m.phase_margin_deg)}</td><td>{_fmt(m.crossover_hz)}</td>"
                    f"<td>{_fmt(m.gain_margin_db)}</td><td>{_fmt(m.delay_margin_s * 1e3)}</td>"
                    f"<td>{len(m.crossings)}</td><td>{m.open_loop_unstable}</td>"
                    f"<td>{'?' if m.encirclements is None else m.encirclements}</td></tr>")
    rows.append("</table><p>P: unstable open-loop poles; N: counter-clockwise encirclements of -1; the closed "
                "loop has P - N unstable poles.</p>")
    for name, p in ports.items():
        rows.append(f"<p>passivity of {html.escape(name)}: "
                    f"{'passive' if p.passive_frequency_test else 'NOT passive'} (min eig {p.min_eig:.3g} at "
                    f"{p.worst_hz:.3g} Hz)</p>")
    return "".join(rows)


def _html(system: str, loops: dict[str, LoopMargins], ports: dict[str, PassivityResult], picture: str = "") -> str:
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(system)}: loop analysis</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:0 1em}td,th{padding:2px 10px;"
             "border-bottom:1px solid #ddd}table{border-collapse:collapse}</style></head><body>",
             f"<h1>{html.escape(system)}: stability margins and passivity</h1>",
             "<p>Loops are opened at the named connection and linearised exactly from the model's equations; "
             "L = -dy/dw in python-control's negative-feedback convention. Discrete models are lifted over the "
             "hyperperiod (zero-order holds and sampling included).</p>"]
    parts.append(_summary(loops, ports))
    if picture:
        parts += ["<h2>the diagram: where each loop is opened (red)</h2>", picture]
    for name, m in loops.items():
        L = m.loop
        parts.append(f"<h2>{html.escape(name)} loop at <code>{html.escape(m.at)}</code></h2><table>")
        checked = m.delay_check()
        rows = [("gain margin", "none (no phase crossover with |L| < 1)" if not math.isfinite(m.gain_margin) else
                 f"{_fmt(m.gain_margin_db, ' dB')} ({_fmt(m.gain_margin)}x) at "
                 f"{_fmt(m.phase_crossover_rad_s / (2 * math.pi), ' Hz')}"),
                ("worst phase margin", "none (|L| never crosses 1)" if not m.crossings else
                 f"{_fmt(m.phase_margin_deg, ' deg')} at {_fmt(m.crossover_hz, ' Hz')} "
                 f"(smallest of {len(m.crossings)} crossover(s))"),
                ("delay margin", _fmt(m.delay_margin_s * 1e3, " ms") + (
                    " (simulated: " + ", ".join(f"{f:g}x {'stable' if ok else 'unstable'}" for f, ok in checked.items())
                    + ")" if checked else "")),
                ("closed loop", m.verdict),
                ("why", m.explanation()),
                ("model", m.how())]
        parts += [f"<tr><th>{k}</th><td>{html.escape(v)}</td></tr>" for k, v in rows]
        parts.append("</table>")
        if m.crossings:
            parts.append("<table><tr><th>crossover [Hz]</th><th>phase, unwrapped [deg]</th><th>from -180 deg "
                         "[deg]</th><th>delay to -1 [ms]</th></tr>" + "".join(
                             f"<tr><td>{c.hz:.4g}</td><td>{c.phase_deg:.4g}</td><td>{c.margin_deg:.3g}</td>"
                             f"<td>{c.delay_margin_s * 1e3:.3g}</td></tr>" for c in m.crossings) + "</table>")
        parts.append(_loop_figures(m))
        op = L.operating_point.get("states", {})
        rows_op = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                          for k, v in _folded(op, L.operating_point.get("units")))
        parts.append(f"<details><summary>operating point ({len(op)} state entries)</summary><table>{rows_op}"
                     "</table></details>")
    if not ports:
        parts.append("<h2>passivity</h2><p>This system declares no port for a passivity test.</p>")
    for name, p in ports.items():
        parts.append(f"<h2>passivity: {html.escape(name)}</h2><table>")
        rows = [("port", f"{p.input} -> {p.output}"),
                ("min eig (G + G^H)/2", f"{p.min_eig:.4g} at {p.worst_hz:.4g} Hz ({p.relative_min_eig:.2g} of the "
                                        f"largest gain {p.scale:.3g})"),
                ("frequency test", "passive" if p.passive_frequency_test else "not passive"),
                ("LMI test", lmi_text(p)),
                ("input feedforward index", "n/a" if p.input_index is None else f"{p.input_index:.4g}"),
                ("stuck friction", p.model.friction_note() or "none")]
        if p.terms:
            rows.append(("terms switched off", p.behind()))
        parts += [f"<tr><th>{k}</th><td>{html.escape(v)}</td></tr>" for k, v in rows]
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)


def console_lines(results: dict[str, Any]) -> list[str]:
    """What ``jointsim analyse`` prints: per loop its margins, how it was linearised and the verdict
    explained; per port its passivity and, where it is not passive, the term behind it."""
    lines = []
    for name, m in results["loops"].items():
        lines.append(f"{name:20s} GM {m.gain_margin_db:8.3g} dB  worst PM {m.phase_margin_deg:7.3g} deg at "
                     f"{m.crossover_hz:8.4g} Hz ({len(m.crossings)} crossover(s))  delay margin "
                     f"{m.delay_margin_s * 1e3:8.3g} ms  {m.verdict}")
        lines.append(f"{'':20s} {m.how()}")
        lines.append(f"{'':20s} {m.explanation()}")
    for name, p in results["passivity"].items():
        stuck = f"; {p.model.friction_note()}" if p.stuck else ""
        lines.append(f"{name:20s} passive: {p.passive_frequency_test} (frequency test); LMI: {lmi_text(p)}; "
                     f"min eig {p.min_eig:.3g} at {p.worst_hz:.3g} Hz ({p.relative_min_eig:.2g} of the largest gain "
                     f"{p.scale:.3g}){stuck}")
        if p.terms:
            lines.append(f"{'':20s} behind it: {p.behind()}")
    return lines
