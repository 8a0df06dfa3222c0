"""A user's own diagram as a run target: ``my_model.py`` or ``my_model.py:NAME``, where NAME (default:
``EXPERIMENT`` if the file defines one, else ``build``) is an ``Experiment``, a function returning a
``Diagram``, or a ``Diagram``. Used by ``jointsim run|describe|analyse|export|sweep``."""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import sys
from pathlib import Path
from types import ModuleType

from jointsim.components.block import ModelError, suggest

from .diagram import Diagram
from .experiment import Experiment


def is_user_file(target: str) -> bool:
    """Whether a system name on the command line names a Python file (``x.py`` or ``x.py:build``)."""
    path = target.rpartition(":")[0] if ".py:" in target else target
    return path.endswith(".py")


def split_target(target: str) -> tuple[Path, str | None]:
    """``dir/my_model.py:build`` -> (absolute path, "build"); no ``:NAME`` -> (path, None)."""
    path, name = (target.rsplit(":", 1) if ".py:" in target else (target, None))
    return Path(path).expanduser().resolve(), name or None


def canonical(target: str) -> str:
    """The target with its path made absolute (for sweep workers started in another folder)."""
    path, name = split_target(target)
    return f"{path}:{name}" if name else str(path)


def _module(path: Path) -> ModuleType:
    """The file imported once per process under a name unique to its path (so two files called
    model.py do not collide, and the file's own imports of its folder work)."""
    key = "jointsim_user_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
    if key in sys.modules:
        return sys.modules[key]
    if not path.is_file():
        raise ModelError(f"no such diagram file: {path}")
    spec = importlib.util.spec_from_file_location(key, path)
    if spec is None or spec.loader is None:
        raise ModelError(f"{path}: not importable as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[key]
        raise
    finally:
        sys.path.remove(str(path.parent))
    return module


def load_file(target: str) -> Experiment:
    """The Experiment a user file names (see the module docstring); its name is the target as given."""
    path, name = split_target(target)
    module = _module(path)
    if name is None:
        name = "EXPERIMENT" if isinstance(getattr(module, "EXPERIMENT", None), Experiment) else "build"
    if not hasattr(module, name):
        found = [k for k, v in vars(module).items() if not k.startswith("_") and (
            isinstance(v, (Diagram, Experiment)) or inspect.isfunction(v) and v.__module__ == module.__name__)]
        raise ModelError(f"{path}: no '{name}'{suggest(name, found)}; give FILE.py:NAME where NAME is a function "
                         "returning a Diagram, a Diagram or an Experiment")
    obj = getattr(module, name)
    if isinstance(obj, Experiment):
        return obj
    doc = (getattr(obj, "__doc__", None) if callable(obj) and not isinstance(obj, Diagram) else None) \
        or module.__doc__ or f"the diagram {name} of {path.name}"
    if isinstance(obj, Diagram):
        return Experiment(str(path), lambda: obj, doc)
    if not callable(obj):
        raise ModelError(f"{path}:{name} is a {type(obj).__name__}; expected a function returning a Diagram, "
                         "a Diagram or an Experiment")

    def build(**options: object) -> Diagram:
        diagram = obj(**options)
        if not isinstance(diagram, Diagram):
            raise ModelError(f"{path}:{name}() returned a {type(diagram).__name__}, not a Diagram")
        return diagram

    return Experiment(str(path), build, doc)
