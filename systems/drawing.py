"""A picture of a diagram (issue 19): blocks as boxes with their input ports on the left and outputs
on the right, signal connections as arrows labelled with their quantity, physical (flange)
connections as thick lines, feedback drawn below the boxes. ``collapse=True`` draws each subsystem as
one box (or ``collapse={"joint1", ...}`` only those); ``opened={"plant.tau": "position"}`` marks where
loops are opened for analysis (the connection in red, labelled). Laid out by graphviz's ``dot`` where
it is found (a graphviz install, or ``pip install graphviz-pure``, its Rust port), else in layers of our
own: columns along the signal flow, the rows in each column ordered to cross fewer lines (barycentre
sweeps); drawn with matplotlib (already a dependency)."""

from __future__ import annotations

import shlex
import shutil
import subprocess
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

from .structure import DiagramLike

Collapse = bool | Collection[str]  # every subsystem, or the named ones
OPENED = "#c0392b"
FOLD_ABOVE = 20  # leaf blocks: a larger diagram is drawn with its subsystems folded, one box each


def folding(diagram: DiagramLike, collapse: Collapse | None, expand: Collection[str] = ()) -> Collapse:
    """What to fold: ``collapse`` as given, or (None) every subsystem when the diagram has more than
    FOLD_ABOVE blocks; the subsystems named in ``expand`` are drawn open either way."""
    subsystems = {name for name, item in diagram.items.items() if hasattr(item, "items")}
    unknown = set(expand) - subsystems
    if unknown:
        from jointsim.components.block import ModelError, suggest

        name = sorted(unknown)[0]
        raise ModelError(f"draw: expand names no subsystem '{name}'{suggest(name, sorted(subsystems))}")
    if collapse is None:
        collapse = len(diagram.flatten().blocks) > FOLD_ABOVE
    if not expand:
        return collapse
    chosen = subsystems if collapse is True else set(collapse or ())
    return chosen - set(expand)


def _node(path: str, collapse: Collapse) -> str:
    top = path.split("/", 1)[0]
    if collapse is True or (not isinstance(collapse, bool) and top in collapse):
        return top
    return path


def layout(diagram: DiagramLike, collapse: Collapse = False, opened: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Nodes (with their ports and type), edges (src, dst, label, kind), a column per node, and the
    opened loops: ``marks`` {(src, dst) or (node,): loop label} (a node when the loop is inside it)."""
    flat = diagram.flatten()
    at = {tuple(diagram.resolve(port).rsplit(".", 1)): label for port, label in (opened or {}).items()}
    marks: dict[tuple[str, ...], str] = {}
    nodes: dict[str, dict[str, Any]] = {}
    for path, blk in flat.blocks.items():
        node = nodes.setdefault(_node(path, collapse), {"type": type(blk).__name__, "in": [], "out": []})
        if _node(path, collapse) != path:  # folded into its subsystem's box
            node["type"] = "subsystem"
    edges: list[tuple[str, str, str, str]] = []
    ends: dict[tuple[str, str, str, str], list[str]] = {}  # each edge's connections, 'src.port -> dst.port'
    for c in flat.connections:
        a, b = _node(c.src, collapse), _node(c.dst, collapse)
        if (c.dst, c.dst_port) in at:
            key = (a, b) if a != b else (a,)
            marks[key] = ", ".join(filter(None, [marks.get(key), at[(c.dst, c.dst_port)]]))
        if a == b:
            continue
        q = flat.blocks[c.src].port(c.src_port).quantity
        label = q.name if q else "?"
        if (a, b, label, "signal") not in edges:
            edges.append((a, b, label, "signal"))
        ends.setdefault((a, b, label, "signal"), []).append(f"{c.src}.{c.src_port} -> {c.dst}.{c.dst_port}")
        if not collapse:
            for side, port in ((nodes[b]["in"], c.dst_port), (nodes[a]["out"], c.src_port)):
                if port not in side:
                    side.append(port)
    joined = []
    for (pa, fa), (pb, fb) in flat.acausal:  # network flanges joined at a node
        kind = flat.blocks[pa].flanges[fa].kind
        joined.append((pa, pb, kind, f"{pa}.{fa} <-> {pb}.{fb} ({kind})"))
    for src, dst, kind, text in joined:
        a, b = _node(src, collapse), _node(dst, collapse)
        if a != b and (a, b, kind, "flange") not in edges:
            edges.append((a, b, kind, "flange"))
        if a != b:
            ends.setdefault((a, b, kind, "flange"), []).append(text)
    rank = {n: i for i, n in enumerate(_flow_order(diagram, collapse, list(nodes)))}
    column = {n: 0 for n in nodes}
    for _ in range(len(nodes)):  # longest path along the edges that go forward in the schedule
        changed = False
        for a, b, _label, _kind in edges:
            if rank[a] < rank[b] and column[b] < column[a] + 1:
                column[b], changed = column[a] + 1, True
        if not changed:
            break
    return {"nodes": nodes, "edges": edges, "column": column, "marks": marks, "ends": ends,
            "row": order_rows(list(nodes), column, edges)}


def order_rows(nodes: list[str], column: dict[str, int], edges: list[tuple[str, str, str, str]],
               sweeps: int = 4) -> dict[str, int]:
    """Each node's row within its column, ordered to cross fewer lines (the barycentre heuristic of
    layered graph drawing, Sugiyama et al. 1981): sweeping left to right and back, a node moves to
    the mean row of its neighbours in the columns beside it; ties keep the diagram's order."""
    by_column: dict[int, list[str]] = {}
    for n in nodes:
        by_column.setdefault(column[n], []).append(n)
    row = {n: i for col in by_column.values() for i, n in enumerate(col)}
    neighbours: dict[str, set[str]] = {n: set() for n in nodes}
    for a, b, _label, _kind in edges:
        if a in neighbours and b in neighbours and a != b:
            neighbours[a].add(b)
            neighbours[b].add(a)
    def centre(n: str, side: int) -> float:
        near = [row[m] for m in neighbours[n] if column[m] == side]
        return sum(near) / len(near) if near else row[n]

    cols = sorted(by_column)
    for sweep in range(sweeps):
        forward = sweep % 2 == 0
        for c in cols if forward else reversed(cols):
            side = c - 1 if forward else c + 1
            by_column[c].sort(key=lambda n, side=side: (centre(n, side), row[n]))  # type: ignore[misc]
            row.update({n: i for i, n in enumerate(by_column[c])})
    return row


BOX_W, BOX_H, COLUMN_GAP, ROW_GAP = 2.2, 0.9, 1.0, 0.7  # a block's box and the space between [inch]
LAYOUTS = ("auto", "dot", "layers")


def dot_program() -> str | None:
    """Graphviz's ``dot`` on PATH, else graphviz-pure's port of it; None when neither is installed."""
    return shutil.which("dot") or shutil.which("graphviz-pure")


def _dot_id(name: str) -> str:
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


Point = tuple[float, float]
Splines = dict[tuple[str, str, str], list[Point]]  # (tail, head, kind) -> a cubic B-spline's control points


def dot_positions(nodes: Collection[str], edges: list[tuple[str, str, str, str]], program: str,
                  ) -> tuple[dict[str, Point], Splines]:
    """Box centres [inch] and each connection's route from graphviz ``dot`` (left to right, boxes of
    the drawing's size, flanges undirected): the layered layout users know, its lines routed around
    the boxes. Raises OSError / ValueError when dot fails."""
    lines = ["digraph jointsim {", f"rankdir=LR; ranksep={COLUMN_GAP}; nodesep={ROW_GAP};",
             f"node [shape=box, fixedsize=true, width={BOX_W}, height={BOX_H}];"]
    lines += [f"{_dot_id(n)};" for n in nodes]
    routed = list(dict.fromkeys((a, b, kind) for a, b, _label, kind in edges))  # one line per pair and kind
    for a, b, kind in routed:
        lines.append(f"{_dot_id(a)} -> {_dot_id(b)}" + (" [dir=none, weight=2];" if kind == "flange" else ";"))
    lines.append("}")
    try:
        done = subprocess.run([program, "-Tplain"], input="\n".join(lines), capture_output=True, text=True,
                              timeout=60, check=True)
    except subprocess.CalledProcessError as exc:
        raise ValueError(f"{program} failed: {exc.stderr.strip()[:200]}") from None
    except subprocess.TimeoutExpired:
        raise OSError(f"{program} took over 60 s") from None
    pos: dict[str, Point] = {}
    routes: dict[tuple[str, str], list[list[Point]]] = {}  # dot writes the edges in the order given
    for line in done.stdout.splitlines():
        parts = shlex.split(line)
        if parts[:1] == ["node"]:
            pos[parts[1]] = (float(parts[2]), float(parts[3]))
        elif parts[:1] == ["edge"]:
            n = int(parts[3])
            xy = [float(v) for v in parts[4:4 + 2 * n]]
            routes.setdefault((parts[1], parts[2]), []).append(list(zip(xy[::2], xy[1::2])))
    missing = set(nodes) - set(pos)
    if missing:
        raise ValueError(f"{program} placed no box for {sorted(missing)[0]}")
    splines: Splines = {}
    for a, b, kind in routed:
        if routes.get((a, b)):
            splines[(a, b, kind)] = routes[(a, b)].pop(0)
    return pos, splines


def positions(lay: dict[str, Any], how: str = "auto") -> tuple[dict[str, Point], str, Splines]:
    """Box centres, the layout that gave them (``dot``, with ``auto`` when installed, or our layers)
    and the lines' routes (dot's; none from our layers: straight lines and arcs)."""
    from jointsim.components.block import ModelError

    if how not in LAYOUTS:
        raise ModelError(f"draw: layout '{how}' is not one of {', '.join(LAYOUTS)}")
    program = dot_program() if how != "layers" else None
    if how == "dot" and program is None:
        raise ModelError("draw: layout='dot' needs graphviz's dot on PATH or `pip install graphviz-pure`")
    if program is not None:
        try:
            pos, splines = dot_positions(list(lay["nodes"]), lay["edges"], program)
            return pos, "dot", splines
        except (OSError, ValueError):
            if how == "dot":
                raise
    return {n: (lay["column"][n] * (BOX_W + COLUMN_GAP), -lay["row"][n] * (BOX_H + ROW_GAP))
            for n in lay["nodes"]}, "layers", {}


def _flow_order(diagram: DiagramLike, collapse: Collapse, fallback: list[str]) -> list[str]:
    """The nodes in the schedule's order (sources and states first, feedthrough after what feeds
    it), or as added when the diagram cannot be planned (an unconnected input: still drawable)."""
    try:
        order = diagram.plan(diagram.run.step).order
    except Exception:
        return fallback
    seen: list[str] = []
    for path in order:
        node = _node(path, collapse)
        if node not in seen:
            seen.append(node)
    return seen + [n for n in fallback if n not in seen]


def draw(diagram: DiagramLike, path: str | Path | None = None, collapse: Collapse | None = None,
         opened: Mapping[str, str] | None = None, expand: Collection[str] = (), layout_by: str = "auto") -> Any:
    """Draw ``diagram``; write ``path`` (.svg, .png or .pdf) when given; returns the figure. A large
    diagram folds its subsystems unless ``collapse`` says otherwise; ``expand`` opens named ones;
    ``layout_by``: auto (graphviz dot when installed, else our layers), dot or layers."""
    collapse = folding(diagram, collapse, expand)
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch
    from matplotlib.path import Path as Curve

    lay = layout(diagram, collapse, opened)
    nodes, edges, marks = lay["nodes"], lay["edges"], lay["marks"]
    pos, laid_out_by, splines = positions(lay, layout_by)
    xs = [p[0] for p in pos.values()] or [0.0]
    ys = [p[1] for p in pos.values()] or [0.0]
    width = max(6.0, max(xs) - min(xs) + BOX_W + COLUMN_GAP)
    height = max(3.0, max(ys) - min(ys) + BOX_H + ROW_GAP + 1.5)
    fig, ax = plt.subplots(figsize=(min(width, 40), min(height, 40)))
    w, h = BOX_W, BOX_H
    for name, node in nodes.items():
        x, y = pos[name]
        inside = marks.get((name,))  # a loop opened inside this (collapsed) box
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.05",
                                    fc="#eef3fb" if node["type"] != "subsystem" else "#f4efe6",
                                    ec=OPENED if inside else "#34495e", lw=2.2 if inside else 1.0))
        if inside:
            ax.text(x, y + h / 2 + 0.12, f"opened inside: {inside}", ha="center", fontsize=6, color=OPENED)
        ax.text(x, y + 0.12, name, ha="center", va="center", fontsize=8, weight="bold")
        ax.text(x, y - 0.18, node["type"], ha="center", va="center", fontsize=6.5, color="#555")
        for side, ports in ((-1, node["in"]), (1, node["out"])):
            for i, port in enumerate(ports[:6]):
                ax.text(x + side * (w / 2 - 0.05), y + h / 2 - 0.15 - i * 0.13, port, fontsize=5,
                        ha="left" if side < 0 else "right", va="center", color="#2c3e50")
    drawn = {(a, b) for a, b, _label, kind in edges}
    edges = edges + [(a, b, "", "signal") for a, b, *rest in [k for k in marks if len(k) == 2]
                     if (a, b) not in drawn]  # an opened flange signal: its own arrow
    titles: dict[str, str] = {}  # SVG group id -> the connections it draws (a <title> each, as graphviz writes)
    merged: dict[tuple[str, str, str], list[str]] = {}  # one arrow per node pair and kind, its labels joined
    for a, b, label, kind in edges:
        if label not in merged.setdefault((a, b, kind), []):
            merged[(a, b, kind)].append(label)
    connections: dict[tuple[str, str, str], list[str]] = {key: [] for key in merged}
    for (a, b, _label, k), these in lay["ends"].items():
        if (a, b, k) in connections:
            connections[(a, b, k)] += these
    for n, ((a, b, kind), labels) in enumerate(merged.items()):
        label = ", ".join(x for x in labels if x)
        (xa, ya), (xb, yb) = pos[a], pos[b]
        loop = marks.get((a, b))
        forward = xb > xa
        start = (xa + w / 2, ya) if forward else (xa, ya - h / 2)
        end = (xb - w / 2, yb) if forward else (xb, yb - h / 2)
        style = "-" if kind == "flange" else "-|>"
        color = OPENED if loop else "#8e5b2b" if kind == "flange" else "#2c3e50"
        look = {"arrowstyle": style, "mutation_scale": 8, "lw": 2.4 if kind == "flange" or loop else 0.9,
                "color": color, "linestyle": "--" if loop else "-"}
        route = splines.get((a, b, kind), [])
        if len(route) >= 4 and (len(route) - 1) % 3 == 0:  # dot's B-spline, around the boxes
            codes = [Curve.MOVETO] + [Curve.CURVE4] * (len(route) - 1)
            arrow = FancyArrowPatch(path=Curve(route, codes), **look)
            mid_x, mid_y = route[len(route) // 2]
            label_at = (mid_x, mid_y + 0.08)
        else:
            arrow = FancyArrowPatch(start, end, connectionstyle="arc3,rad=0.0" if forward else "arc3,rad=0.35",
                                    **look)
            label_at = ((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + (0.08 if forward else -0.35))
        arrow.set_gid(f"js-edge-{n}")
        titles[f"js-edge-{n}"] = "\n".join(connections[(a, b, kind)] or [f"{a} -> {b}"])
        ax.add_patch(arrow)
        text = f"{label} (opened: {loop})" if loop else label
        ax.text(*label_at, text, fontsize=5.5, ha="center", color=OPENED if loop else "#7f8c8d")
    ax.set_xlim(min(xs) - 1.6, max(xs) + 1.6)
    ax.set_ylim(min(ys) - 1.6, max(ys) + 0.9)
    ax.set_axis_off()
    ax.set_title(f"{diagram.name}" + (" (subsystems collapsed)" if collapse else ""), fontsize=9)
    fig.tight_layout()
    fig._js_titles = titles  # type: ignore[attr-defined]  # for svg_text
    fig._js_layout = laid_out_by  # type: ignore[attr-defined]  # dot or layers: what placed the boxes
    if path is not None:
        from .results import atomic_write

        kind = Path(path).suffix.lstrip(".") or "svg"
        with atomic_write(path, "w" if kind == "svg" else "wb") as f:
            if kind == "svg":
                f.write(svg_text(fig))
            else:
                fig.savefig(f, format=kind)
        plt.close(fig)
    return fig


def svg_text(fig: Any) -> str:
    """A drawn diagram's SVG with a <title> in each connection's group naming its two ends
    ('link.flange.phi -> pd.phi'): shown on hover, and what a test reads."""
    import io
    from xml.sax.saxutils import escape

    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    text = buf.getvalue()
    for gid, title in getattr(fig, "_js_titles", {}).items():
        text = text.replace(f'<g id="{gid}">', f'<g id="{gid}"><title>{escape(title)}</title>', 1)
    return text


def svg(diagram: DiagramLike, collapse: Collapse = True, opened: Mapping[str, str] | None = None) -> str:
    """The picture as SVG text (a DiagramLike's _repr_svg_ in Jupyter, the analysis report)."""

    import matplotlib.pyplot as plt

    fig = draw(diagram, collapse=collapse, opened=opened)
    text = svg_text(fig)
    plt.close(fig)
    return text
