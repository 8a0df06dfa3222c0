"""The floors of DESIGN.md hold: each package imports only from its own floor or below, no modules
import each other in a circle, and the modules of ``systems/`` keep their order (SYSTEMS_ORDER).
Every import counts: at module level, inside a function, under ``if TYPE_CHECKING:`` (a type-level
import ties two modules as much as a running one) and ``importlib.import_module("jointsim...")``
or ``__import__`` with a literal name. The last tests plant each kind and see it caught."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOORS = {"components": 1, "systems": 2, "analysis": 3, "fmus": 3, "experiments": 4, "jointsim": 5,
          "benchmarks": 5}
FOLDERS = {name: ROOT / name for name in FLOORS}
# systems/ from the bottom up: each module imports only modules before it (README, Layout)
SYSTEMS_ORDER = ("buffered", "codegen", "outputs", "overrides", "recording", "vectorized", "results", "errors",
                 "integrators", "rate_groups", "run_config", "structure", "network", "schedule", "layout", "progress",
                 "stepper", "master", "batch", "exact_integers", "stepwise", "simulate", "drawing", "diagram",
                 "experiment", "user_file", "arm", "__init__")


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


def _dynamic_name(node: ast.Call) -> str | None:
    """The literal module name of ``importlib.import_module("...")`` or ``__import__("...")``."""
    f = node.func
    called = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
    if called in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant) \
            and isinstance(node.args[0].value, str):
        return node.args[0].value
    return None


def imports(source: str, module: str, known: set[str], is_pkg: bool = False) -> set[str]:
    """The jointsim modules ``module`` (source text ``source``) imports, of every kind (module docstring)."""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - node.level + 1]
                prefix = ".".join(anchor + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            names = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and _dynamic_name(node):
            names = [_dynamic_name(node)]  # type: ignore[list-item]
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
    return {m: imports(p.read_text(), m, known, p.name == "__init__.py") for m, p in mods.items()}


def upward(g: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} -> {d}" for m, deps in g.items() for d in deps if FLOORS[package_of(d)] > FLOORS[package_of(m)])


def circles(g: dict[str, set[str]]) -> list[str]:
    found, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(g.get(node, ())):
            if dep not in g:
                continue
            if state.get(dep) == 1:
                found.append(" -> ".join(stack[stack.index(dep):] + [dep]))
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(g):
        if node not in state:
            visit(node, [])
    return found


def out_of_order(g: dict[str, set[str]]) -> list[str]:
    """systems/ imports that do not go down SYSTEMS_ORDER (a module it does not list is named too)."""
    rank = {f"jointsim.systems.{m}": i for i, m in enumerate(SYSTEMS_ORDER)}
    rank["jointsim.systems"] = rank["jointsim.systems.__init__"]
    bad = [f"{m} is not in SYSTEMS_ORDER" for m in g if package_of(m) == "systems" and m not in rank]
    bad += sorted(f"{m} -> {d}" for m, deps in g.items() if m in rank for d in deps
                  if d in rank and rank[d] >= rank[m] and m != "jointsim.systems")
    return bad


def test_no_package_imports_from_a_higher_floor():
    found = upward(graph())
    assert not found, "imports from a higher floor:\n" + "\n".join(found)


def test_no_modules_import_each_other_in_a_circle():
    found = circles(graph())
    assert not found, "import circles:\n" + "\n".join(found)


def test_the_modules_of_systems_import_only_those_below_them():
    found = out_of_order(graph())
    assert not found, "systems/ out of its order:\n" + "\n".join(found)


KNOWN = {"jointsim.analysis.sweep", "jointsim.experiments.collision", "jointsim.systems.diagram",
         "jointsim.systems.simulate"}


def test_a_planted_upward_type_level_or_importlib_import_is_caught():
    plants = {
        "upward": "def f():\n    from jointsim.experiments import collision\n",
        "type-level": "from typing import TYPE_CHECKING\n"
                      "if TYPE_CHECKING:\n    from jointsim.experiments.collision import X\n",
        "importlib": "import importlib\n"
                     "def f():\n    return importlib.import_module('jointsim.experiments.collision')\n",
        "__import__": "m = __import__('jointsim.experiments.collision')\n",
    }
    for kind, source in plants.items():
        g = {"jointsim.analysis.sweep": imports(source, "jointsim.analysis.sweep", KNOWN)}
        assert upward(g) == ["jointsim.analysis.sweep -> jointsim.experiments.collision"], kind


def test_a_planted_type_level_circle_and_a_systems_import_upward_in_its_order_are_caught():
    type_only = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .diagram import Diagram\n"
    g = {"jointsim.systems.simulate": imports(type_only, "jointsim.systems.simulate", KNOWN),
         "jointsim.systems.diagram": {"jointsim.systems.simulate"}}
    assert circles(g) and out_of_order(g) == ["jointsim.systems.simulate -> jointsim.systems.diagram"]
