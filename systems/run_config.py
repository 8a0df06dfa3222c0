"""A run, described as one typed value: how long, with which step, method and engine, what is
recorded, and this run's parameter values. A diagram carries its default one (``Diagram.run``, set
by an experiment's build); ``simulate``, ``linearize``, the analysis report, the FMU/SSP export, the
sweeps and the CLI all take one, and none of them changes the diagram to run it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from jointsim.components.block import ModelError

from .rate_groups import parse_method

ENGINES = ("auto", "compiled", "stepwise")
COUPLINGS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class RunConfig:
    """``t_end`` [s]; ``step`` [s] the base step (None: the fastest sample period); ``output_step`` [s]
    between records (None: every hyperperiod); ``method`` the integrator of the continuous states (a name, or a
    multirate spec: systems.rate_groups);
    ``engine`` auto | compiled | stepwise; ``native`` generated C (None: the experiment decides, see
    ``Experiment.uses_native``; a plain run takes it as False); ``inline_parameters`` the values baked
    into the generated equations; ``coupling`` of black boxes (FMUs); ``params`` this run's parameter
    values, "block.param" -> value in the parameter's SI unit (validated as ``Diagram.set`` does)."""

    t_end: float | None = None
    step: float | None = None
    output_step: float | None = None
    method: str = "rk4"
    engine: str = "auto"
    native: bool | None = None
    inline_parameters: bool = False
    coupling: str = "gauss-seidel"
    params: Mapping[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        for name, value in (("t_end", self.t_end), ("step", self.step), ("output_step", self.output_step)):
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ModelError(f"{name} must be a positive number of seconds, got {value!r}")
        parse_method(self.method)  # a method name or a multirate spec (systems.rate_groups)
        for name, value, allowed in (("engine", self.engine, ENGINES), ("coupling", self.coupling, COUPLINGS)):
            if value not in allowed:
                raise ModelError(f"unknown {name} '{value}'; expected {', '.join(allowed)}")

    def updated(self, **changes: Any) -> RunConfig:
        """A copy with every change that is not None; ``params`` are added to (and override) this run's."""
        unknown = sorted(set(changes) - {f.name for f in fields(self)})
        if unknown:
            raise ModelError(f"unknown run setting(s) {', '.join(unknown)}; a RunConfig has "
                             f"{', '.join(f.name for f in fields(self))}")
        given = {k: v for k, v in changes.items() if v is not None}
        if "params" in given:
            given["params"] = {**self.params, **given["params"]}
        return replace(self, **given) if given else self

    def simulate_options(self) -> dict[str, Any]:
        """The keyword arguments of ``systems.simulate.simulate`` this run gives (native None: False)."""
        return {"t_end": self.t_end, "step": self.step, "output_step": self.output_step, "method": self.method,
                "engine": self.engine, "native": bool(self.native), "inline_parameters": self.inline_parameters,
                "coupling": self.coupling, "params": dict(self.params) or None}

    def as_json(self) -> dict[str, Any]:
        """The run's settings as plain values (run.json's provenance)."""
        return {f.name: (dict(getattr(self, f.name)) if f.name == "params" else getattr(self, f.name))
                for f in fields(self)}
