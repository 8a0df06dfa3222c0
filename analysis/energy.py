"""Energy balance of a run: what the actuators did, what friction and damping turned to heat, what
the blocks store (kinetic, potential, springs), what came in from the environment, and what the
couplings themselves created, with the residual. Blocks built with ``energy=True`` integrate their
power flows with the run's own integrator (``work_<flow>`` states) and output ``energy_stored``.

Also paper B's virtual power flows at the joint cuts (Eq. 20-23) for the VDC-controlled arm."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from jointsim.components.block import ModelError

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram
    from jointsim.systems.results import Result

CLOSES = 1e-3  # a balance closes when |residual| is below this fraction of its largest term


@dataclass
class EnergyBalance:
    """Balance over [t0, t_end]: stored_end - stored_start = actuators + environment - dissipated
    + created + residual. All in J; ``terms`` per block and flow."""

    stored_start_j: float
    stored_end_j: float
    by_kind: dict[str, float]
    created_j: float  # at couplings between audited blocks: an adaptor's and its causal model's terms summed
    boundary_j: float = 0.0  # into the audited blocks through couplings whose other side is not audited
    terms: dict[str, float] = field(default_factory=dict)
    stored_by_block: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def residual_j(self) -> float:
        supplied = self.by_kind.get("actuator", 0.0) + self.by_kind.get("external", 0.0) + self.boundary_j
        return (self.stored_end_j - self.stored_start_j) - (supplied - self.by_kind.get("dissipated", 0.0)
                                                            + self.created_j)

    @property
    def scale_j(self) -> float:
        """The size of the flows the residual is judged against."""
        return max([abs(v) for v in self.by_kind.values()] + [abs(self.stored_end_j - self.stored_start_j),
                                                                abs(self.boundary_j), 1e-30])

    def as_json(self) -> dict[str, Any]:
        return {"stored_start_j": self.stored_start_j, "stored_end_j": self.stored_end_j,
                "actuators_j": self.by_kind.get("actuator", 0.0), "environment_j": self.by_kind.get("external", 0.0),
                "dissipated_j": self.by_kind.get("dissipated", 0.0), "created_at_couplings_j": self.created_j,
                "through_unaudited_flanges_j": self.boundary_j,
                "residual_j": self.residual_j, "relative_residual": self.residual_j / self.scale_j,
                "closes": abs(self.residual_j) < CLOSES * self.scale_j, "terms_j": self.terms}


def _audited_blocks(flat: Any) -> dict[str, Any]:
    """The leaf blocks of a flattened diagram built with ``energy=True``, by path (FMU blocks are
    never audited)."""
    return {path: b for path, b in flat.blocks.items() if getattr(b, "energy_audit", False)}


def audited(diagram: Diagram) -> bool:
    """Whether any block of the diagram was built with ``energy=True``."""
    return bool(_audited_blocks(diagram.flatten()))


def markdown_table(rows: list[tuple[str, dict[str, Any]]], title: str = "Energy balance per run") -> str:
    """One row per run from ``EnergyBalance.as_json()`` dicts: what the actuators did, what was
    dissipated and exchanged, the stored change, what couplings created, and the residual."""
    lines = [f"## {title}", "", "Blocks audited with energy=True: links (kinetic + gravity), the drives' elements "
             "(motor torque, rotor inertia, friction), springs (elastic, damping), the adaptors joining them to the "
             "arm; environment = work of the contact wrench on the tool.", "",
             "| run | actuators [J] | dissipated [J] | environment [J] | stored change [J] | created at couplings [J] "
             "| residual [J] | closes |", "|---|---|---|---|---|---|---|---|"]
    for label, e in rows:
        lines.append(f"| {label} | {e['actuators_j']:.5g} | {e['dissipated_j']:.5g} | {e['environment_j']:.4g} | "
                     f"{e['stored_end_j'] - e['stored_start_j']:.4g} | {e['created_at_couplings_j']:.3g} | "
                     f"{e['residual_j']:.3g} | {'yes' if e['closes'] else '**no**'} |")
    lines += ["", f"closes: |residual| < {CLOSES:g} of the largest term. The residual is the integrator's own "
              "energy error (it shrinks when the step is halved, e.g. `--step 25e-6`), largest at contact onsets "
              "inside a step; a friction that would stop within a step sticks in it (the drives' exact stuck phase; "
              "Karnopp with the run's step for the environment's objects), so friction adds none of its own; the "
              "couplings between the arm and its drives (adaptors) create only round-off in these runs."]
    return "\n".join(lines) + "\n"


def energy_balance(result: Result, diagram: Diagram) -> EnergyBalance:
    """The balance of every block audited with ``energy=True`` (a diagram with none is an error)."""
    flat = diagram.flatten()
    audited = _audited_blocks(flat)
    if not audited:
        raise ModelError(f"diagram {diagram.name}: no block was built with energy=True, nothing to balance")
    start = end = 0.0
    by_kind: dict[str, float] = {}
    terms: dict[str, float] = {}
    stored: dict[str, tuple[float, float]] = {}
    both = _coupled_both_sides(flat, audited)
    created = boundary = 0.0
    for path, blk in audited.items():
        E = np.asarray(result[f"{path}.energy_stored"], float)
        stored[path] = (float(E[0]), float(E[-1]))
        start, end = start + float(E[0]), end + float(E[-1])
        for flow, kind in blk.energy_flows:
            W = np.asarray(result[f"{path}.work_{flow}"], float)
            terms[f"{path}.{flow}"] = float(W[-1] - W[0])
            if kind != "coupling":
                by_kind[kind] = by_kind.get(kind, 0.0) + float(W[-1] - W[0])
            elif path in both:  # both sides book what they received: the sum is what the coupling created
                created += float(W[-1] - W[0])
            else:  # its other side is not audited: energy across the audited part's boundary
                boundary += float(W[-1] - W[0])
    return EnergyBalance(start, end, by_kind, created, boundary, terms, stored)


def _coupled_both_sides(flat: Any, audited: dict[str, Any]) -> set[str]:
    """The audited blocks whose coupling terms have an audited other side: an adaptor
    (components.acausal) whose causal model is audited, and a causal model whose adaptors all are."""
    from jointsim.components.acausal import EffortAdaptorBase, MotionAdaptorBase

    partner: dict[str, str] = {}  # adaptor -> the causal block feeding it
    for c in flat.connections:
        blk = flat.blocks[c.dst]
        if isinstance(blk, MotionAdaptorBase) and c.dst_port == blk.domain.pos or \
                isinstance(blk, EffortAdaptorBase) and c.dst_port == blk.domain.flow:
            partner[c.dst] = c.src
    both = {a for a, causal in partner.items() if a in audited and causal in audited}
    for causal in set(partner.values()) & set(audited):
        if all(a in audited for a, c in partner.items() if c == causal):
            both.add(causal)
    return both


def virtual_power_flows(result: Result, n: int = 4) -> dict[str, Any]:
    """Paper B Eq. 20-23 at the joint cuts of the VDC arm: p_i = (dq_ri - dq_i)(tau_ri - tau_i), the
    virtual power between link subsystem i and its joint (it enters the two with opposite signs and
    cancels in their sum), and its integral over the run (trapezoid on the records)."""
    t = result.time
    dq_r, dq = result["cart.dq_r"], result["arm.dq"]
    tau_r = result["cart.tau_r"]
    tau = np.column_stack([result[f"joint{i + 1}.tau_meas"] for i in range(n)])
    p = (dq_r - dq) * (tau_r - tau)
    energy = [float(np.trapezoid(p[:, i], t)) for i in range(n)]
    return {"joint_virtual_energy_j": energy,
            "peak_virtual_power_w": [float(np.max(np.abs(p[:, i]))) for i in range(n)],
            "sum_j": float(sum(energy)), "finite": bool(np.all(np.isfinite(p))) and all(map(math.isfinite, energy))}
