"""jointsim: co-simulation of joint-torque-controlled robots.

One namespace: ``jointsim.components`` (ports, blocks, physics, control), ``jointsim.systems``
(diagrams and engines), ``jointsim.analysis``, ``jointsim.fmus``, ``jointsim.benchmarks``, and the
CLI here. The installed package maps the repository's top-level folders to these names
(pyproject.toml, package-dir); run from a source checkout without installing, the folders beside
this one are found the same way."""

from __future__ import annotations

from pathlib import Path

_here = Path(__file__).resolve().parent
if not (_here / "components").is_dir() and (_here.parent / "components" / "block.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 - a source checkout: jointsim.components is ../components
