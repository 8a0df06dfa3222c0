"""Sensors, seeded so a run is reproducible: the joint torque sensor (noise + low-pass filter,
sampled) and quantising encoders. Noise comes from a Park-Miller generator kept as a discrete
state (exact in double precision) and Box-Muller, so it is part of the CasADi model itself."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict
from jointsim.components.discrete import lowpass
from jointsim.components.fastmath import cos_2pi
from jointsim.components.ports import Angle, Torque

LCG_A, LCG_M = 16807.0, 2147483647.0  # Park & Miller (1988) minimal standard
LCG_INV_M = 1.0 / LCG_M


def _mod_m(x: Any) -> Any:
    """x mod LCG_M for the integers x = A s < 2^46 the generator makes, without fmod or a division:
    floor(x (1/M)) equals floor(x / M) here (x / M is at least 1/M ~ 5e-10 away from an integer,
    the product's rounding is below 2^-38), so x - M floor(x / M) is exact and the sequence is bit
    for bit Park-Miller's; fmod of large arguments is a slow libm loop, a division ~15 cycles."""
    return x - LCG_M * ca.floor(x * LCG_INV_M)


def lcg_normal(state: Any) -> tuple[Any, Any]:
    """(standard normal sample, next generator state) from two uniforms (Box-Muller)."""
    s1 = _mod_m(LCG_A * state)
    s2 = _mod_m(LCG_A * s1)
    u1, u2 = s1 * LCG_INV_M, s2 * LCG_INV_M
    return ca.sqrt(-2 * ca.log(u1)) * cos_2pi(u2), s2  # the polynomial cosine: a third of libm's cost here


class TorqueSensor(Block):
    """Measures the spring torque: y[k+1] = y[k] + alpha (tau + noise - y[k]), alpha from the
    filter cut-off; output y (one sample of lag)."""

    parameters = (
        Parameter("noise", 0.05, "N.m", "noise standard deviation", lower=0.0),
        Parameter("cutoff", 2000.0, "Hz", "first-order low-pass cut-off", positive=True),
        Parameter("seed", 1.0, "1", "generator seed (1 .. 2^31 - 2)", lower=1.0, upper=LCG_M - 1),
    )
    sample_period = 50e-6

    def declare(self) -> None:
        self.add_input("tau", Torque)
        self.add_output("tau_meas", Torque)
        self.add_state("y", Torque)
        self.add_state("rng", None, start="seed", exogenous=True)

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"tau_meas": x["y"]}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        n, nxt = lcg_normal(x["rng"])
        return {"y": lowpass(x["y"], u["tau"] + p["noise"] * n, p["cutoff"], self.sample_period), "rng": nxt}


class Encoder(Block):
    """Quantised angle: floor(phi cpr / 2 pi) 2 pi / cpr, divided by ``ratio`` (a motor encoder
    reporting the link-side angle uses ratio = gear ratio). Vector inputs with ``size``."""

    parameters = (
        Parameter("counts", 4096.0, "1", "counts per revolution", positive=True),
        Parameter("ratio", 1.0, "1", "divide the measured angle by this", positive=True),
    )

    def __init__(self, name: str, size: int = 1, **params: Any) -> None:
        self.size = size
        super().__init__(name, **params)

    def declare(self) -> None:
        self.add_input("phi", Angle(self.size))
        self.add_output("phi_meas", Angle(self.size))

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        step = 2 * np.pi / p["counts"]
        return {"phi_meas": ca.floor(u["phi"] / step) * step / p["ratio"]}

    def small_signal_outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        return {"phi_meas": u["phi"] / p["ratio"]}  # a quantiser is unity gain for small signals


