"""The floors of DESIGN.md hold: each package imports only from its own floor or below, and no
modules import each other in a circle (every import that runs counts, also one inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOORS = {"components": 1, "systems": 2, "analysis": 3, "fmus": 3, "experiments": 4, "jointsim": 5,
          "benchmarks": 5}
FOLDERS = {name: ROOT / name for name in FLOORS}


def module_name(path: Path) -> str:
    folder = path.relative_to(ROOT).parts[0]
    rel = path.relative_to(FOLDERS[folder]).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(["jointsim"] + ([] if folder == "jointsim" else [folder]) + parts)


def modules() -> dict[str, Path]:
    found = {}
    for path in FOLDERS.values():
        for f in path.rglob("*.py"):
            found[module_name(f)] = f
    return found


def package_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in FLOORS else "jointsim"


def imports(path: Path, module: str, known: set[str]) -> set[str]:
    """The jointsim modules ``module`` imports anywhere in its file (relative ones resolved), but for
    annotations only (``if TYPE_CHECKING:``), which never run."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            node.body = []
    is_pkg = path.name == "__init__.py"
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - node.level + 1]
                prefix = ".".join(anchor + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            names = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name.startswith("jointsim") and name != module:
                out.add(name)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports(p, m, known) for m, p in mods.items()}


def test_no_package_imports_from_a_higher_floor():
    upward = sorted(f"{m} -> {d}" for m, deps in graph().items() for d in deps
                    if FLOORS[package_of(d)] > FLOORS[package_of(m)])
    assert not upward, "imports from a higher floor:\n" + "\n".join(upward)


def test_no_modules_import_each_other_in_a_circle():
    g = graph()
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(g.get(node, ())):
            if dep.endswith("__init__") or dep not in g:
                continue
            if state.get(dep) == 1:
                cycles.append(" -> ".join(stack[stack.index(dep):] + [dep]))
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(g):
        if node not in state:
            visit(node, [])
    assert not cycles, "import circles:\n" + "\n".join(cycles)
