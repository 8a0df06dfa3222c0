"""Discrete-time filter laws shared by sampled blocks (sensors, estimators, controllers): each
written once, evaluated on CasADi expressions at the block's sample period ts [s]."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


def lowpass(y: Any, u: Any, cutoff: Any, ts: float) -> Any:
    """One step of the first-order low-pass y[k+1] = y[k] + alpha (u[k] - y[k]), with
    alpha = 1 - exp(-2 pi f_c ts) (the exact discretisation of a first-order lag of cut-off f_c [Hz])."""
    alpha = 1 - ca.exp(-2 * np.pi * cutoff * ts)
    return y + alpha * (u - y)


def filtered_difference(prev: Any, u: Any, rate: Any, cutoff: Any, ts: float) -> tuple[Any, Any]:
    """One step of a backward difference (u[k] - u[k-1]) / ts through the low-pass above: the rate
    estimate of a sampled signal. Returns (the new ``prev``, the new filtered rate)."""
    return u, lowpass(rate, (u - prev) / ts, cutoff, ts)
