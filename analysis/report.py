"""``jointsim analyse``: every declared loop's margins (and each declared port's passivity) of a
system, written as margins.json and a self-contained report.html (images embedded)."""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from .margins import LoopMargins, PassivityResult, frequency_response, loop_margins_each, passivity

if TYPE_CHECKING:
    from systems.diagram import Diagram


def analyse(module: ModuleType, diagram: Diagram) -> dict[str, Any]:
    """Margins of ``module.LOOPS`` and passivity of ``module.PASSIVITY`` on ``diagram``."""
    specs: dict[str, dict[str, Any]] = getattr(module, "LOOPS", {})
    groups: dict[tuple[Any, str], list[str]] = {}  # loops at one operating point are linearised together
    for name, spec in specs.items():
        groups.setdefault((spec.get("t_op"), spec.get("model", "discrete")), []).append(name)
    found: dict[str, LoopMargins] = {}
    for (t_op, kind), names in groups.items():
        op: dict[str, Any] = {}
        if t_op is not None:  # linearise on the run's trajectory at t_op (e.g. drives moving, not stuck)
            r = diagram.simulate(t_end=t_op)
            op = {"x_op": r.final_state, "t_op": float(r.time[-1]), "steady": False}
        for name, m in zip(names, loop_margins_each(diagram, [specs[n]["at"] for n in names], kind, **op)):
            found[name] = m
    loops = {name: found[name] for name in specs}  # declaration order
    ports: dict[str, PassivityResult] = {}
    for name, spec in getattr(module, "PASSIVITY", {}).items():
        ports[name] = passivity(diagram, spec["input"], spec["output"], spec.get("channels"))
    return {"loops": loops, "passivity": ports}


def write(system: str, results: dict[str, Any], out: Path) -> list[Path]:
    from systems.results import atomic_write

    loops: dict[str, LoopMargins] = results["loops"]
    ports: dict[str, PassivityResult] = results["passivity"]
    doc = {"system": system,
           "loops": {n: {**m.as_json(), "kind": n} for n, m in loops.items()},
           "passivity": {n: p.as_json() for n, p in ports.items()}}
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "margins.json") as f:
        json.dump(doc, f, indent=2, default=_json_default)
    with atomic_write(out / "report.html") as f:
        f.write(_html(system, loops, ports))
    return [out / "margins.json", out / "report.html"]


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    raise TypeError(type(x))


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _loop_figures(m: LoopMargins) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L = m.loop
    top = math.pi / L.dt * 0.999 if L.dt else 1e5
    w = np.logspace(-1, math.log10(top), 800)
    H = frequency_response(L, w)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    f = w / (2 * math.pi)
    ax[0].semilogx(f, 20 * np.log10(np.abs(H) + 1e-300))
    ax[0].axhline(0, color="k", lw=0.6)
    ax[0].set_ylabel("|L| [dB]")
    ax[0].set_xlabel("frequency [Hz]")
    ax0b = ax[0].twinx()
    ax0b.semilogx(f, np.degrees(np.unwrap(np.angle(H))), color="tab:orange", lw=0.9)
    ax0b.set_ylabel("phase [deg]", color="tab:orange")
    ax[0].set_title("Bode")
    ax[1].plot(H.real, H.imag, lw=0.9)
    ax[1].plot(H.real, -H.imag, lw=0.6, ls="--", color="tab:blue")
    ax[1].plot([-1], [0], "r+", ms=12)
    lim = 3.0
    ax[1].set_xlim(-lim, lim)
    ax[1].set_ylim(-lim, lim)
    ax[1].set_title("Nyquist (zoom on -1)")
    p = m.closed_loop_poles
    if L.dt:
        th = np.linspace(0, 2 * math.pi, 200)
        ax[2].plot(np.cos(th), np.sin(th), "k", lw=0.5)
    ax[2].plot(p.real, p.imag, "x")
    ax[2].set_title("closed-loop poles" + (" (z)" if L.dt else " (s)"))
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    img = _png(fig)
    plt.close(fig)
    return f'<img src="{img}" alt="Bode, Nyquist and pole map">'


def _fmt(x: float, unit: str = "") -> str:
    return "inf" if not math.isfinite(x) else f"{x:.4g}{unit}"


def _html(system: str, loops: dict[str, LoopMargins], ports: dict[str, PassivityResult]) -> str:
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(system)}: loop analysis</title>",
             "<style>body{font-family:sans-serif;max-width:1300px;margin:auto}td,th{padding:2px 10px;"
             "border-bottom:1px solid #ddd}table{border-collapse:collapse}</style></head><body>",
             f"<h1>{html.escape(system)}: stability margins and passivity</h1>",
             "<p>Loops are opened at the named connection and linearised exactly from the model's equations; "
             "L = -dy/dw in python-control's negative-feedback convention. Discrete models are lifted over the "
             "hyperperiod (zero-order holds and sampling included).</p>"]
    for name, m in loops.items():
        L = m.loop
        parts.append(f"<h2>{html.escape(name)} loop at <code>{html.escape(m.at)}</code></h2><table>")
        rows = [("gain margin", f"{_fmt(m.gain_margin_db, ' dB')} ({_fmt(m.gain_margin)}x) at "
                                f"{_fmt(m.phase_crossover_rad_s / (2 * math.pi), ' Hz')}"),
                ("phase margin", _fmt(m.phase_margin_deg, " deg")),
                ("delay margin", _fmt(m.delay_margin_s * 1e3, " ms")),
                ("gain crossover", _fmt(m.crossover_hz, " Hz")),
                ("closed loop", m.verdict),
                ("model", f"{'discrete, dt = ' + _fmt(L.dt, ' s') if L.dt else 'continuous'}, {len(L.states)} states")]
        parts += [f"<tr><th>{k}</th><td>{html.escape(v)}</td></tr>" for k, v in rows]
        parts.append("</table>")
        parts.append(_loop_figures(m))
        op = L.operating_point.get("states", {})
        parts.append("<details><summary>operating point</summary><table>" + "".join(
            f"<tr><td>{html.escape(k)}</td><td>{v:.6g}</td></tr>" for k, v in op.items()) + "</table></details>")
    for name, p in ports.items():
        parts.append(f"<h2>passivity: {html.escape(name)}</h2><table>")
        rows = [("port", f"{p.input} -> {p.output}"),
                ("min eig (G + G^H)/2", f"{p.min_eig:.4g} at {p.worst_hz:.4g} Hz"),
                ("frequency test", "passive" if p.passive_frequency_test else "not passive"),
                ("LMI test", {True: "passive", False: "not passive", None: "unavailable (cvxopt)"}[p.passive_lmi]),
                ("input feedforward index", "n/a" if p.input_index is None else f"{p.input_index:.4g}")]
        parts += [f"<tr><th>{k}</th><td>{html.escape(v)}</td></tr>" for k, v in rows]
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
