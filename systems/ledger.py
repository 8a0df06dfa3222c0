"""The energy ledger: the energy through every physical connection, received by its motion side
and delivered by its force side, updated once per base step (symbolically in the compiled
engine, numerically in the stepwise one)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .layout import Entry, RunLayout, assemble


def ledger_increment(h: float, coupled: bool, tau0: Any, w0: Any, phi0: Any,
                     tau1: Any, w1: Any, phi1: Any) -> tuple[Any, Any]:
    """(energy received by the motion side, energy delivered by the force side) over one step.

    Integrated coupling: both sides see the same trajectories, trapezoid for both. Held
    coupling: the motion side moved under the held torque tau0, the force side saw the held
    speed w0 while its torque went from tau0 to tau1.
    """
    dot = ca.dot if isinstance(tau0, (ca.SX, ca.MX)) else np.dot
    if coupled:
        e = 0.5 * h * (dot(tau0, w0) + dot(tau1, w1))
        return e, e
    return dot(tau0, phi1 - phi0), 0.5 * h * dot(w0, tau0 + tau1)


def ledger_update(lay: RunLayout, X: Any, sig: Any, k: Any, h: float) -> Any:
    """Add the interval [t_{k-1}, t_k] to every physical connection's ledger (no-op at k=0)."""
    if not lay.ledger:
        return X
    plan = lay.plan
    pieces = {name: X[sl] for name, sl in lay.X.slices.items()}
    valid = k > 0
    for pc, (lsl, n, coupled) in zip(plan.physical, lay.ledger):
        tau1, w1, phi1 = flange_signals(lay, pc, sig)
        L = X[lsl]
        tau0, w0, phi0 = L[2:2 + n], L[2 + n:2 + 2 * n], L[2 + 2 * n:2 + 3 * n]
        em, ef = ledger_increment(h, coupled, tau0, w0, phi0, tau1, w1, phi1)
        pieces[Entry("ledger", pc.label)] = ca.vertcat(L[0] + valid * em, L[1] + valid * ef, tau1, w1, phi1)
    return assemble(lay, pieces)


def ledger_update_numeric(lay: RunLayout, X: np.ndarray, sig: np.ndarray, k: int, h: float) -> None:
    """The numeric twin of ``ledger_update`` (stepwise engine, and the final interval)."""
    for pc, (lsl, n, coupled) in zip(lay.plan.physical, lay.ledger):
        tau1, w1, phi1 = (np.asarray(v, float) for v in flange_signals(lay, pc, sig))
        L = X[lsl]
        if k > 0:
            em, ef = ledger_increment(h, coupled, L[2:2 + n], L[2 + n:2 + 2 * n],
                                      L[2 + 2 * n:2 + 3 * n], tau1, w1, phi1)
            L[0] += em
            L[1] += ef
        L[2:2 + n], L[2 + n:2 + 2 * n], L[2 + 2 * n:2 + 3 * n] = tau1, w1, phi1


def flange_signals(lay: RunLayout, pc: Any, sig: Any) -> tuple[Any, Any, Any]:
    fl = lay.plan.blocks[pc.motion].flanges[pc.motion_flange]
    pos, spd, eff = fl.signal_names()
    fforce = lay.plan.blocks[pc.force].flanges[pc.force_flange]
    eff = f"{pc.force}.{fforce.signal_names()[2]}"
    return (sig[lay.sig.slices[eff]], sig[lay.sig.slices[f"{pc.motion}.{spd}"]],
            sig[lay.sig.slices[f"{pc.motion}.{pos}"]])
