"""Sine and cosine as polynomials in CasADi expressions, for the models' hottest calls: in generated C
a libm sin or cos (a call, a range reduction, branches) costs several times these ~25 operations.
Absolute error below 1e-13 (Taylor terms of sin(pi s) up to s^17 on |s| <= 1/2)."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

# sin(pi s) = s sum_k (-1)^k pi^(2k+1) s^(2k) / (2k+1)!, |s| <= 1/2: the terms to s^17 leave < 5e-14
_SIN_PI = [(-1) ** k * math.pi ** (2 * k + 1) / math.factorial(2 * k + 1) for k in range(9)]


def sin_pi(s: Any) -> Any:
    """sin(pi s) for |s| <= 1/2."""
    w = s * s
    acc = _SIN_PI[-1]
    for c in reversed(_SIN_PI[:-1]):
        acc = acc * w + c
    return s * acc


def cos_2pi(u: Any) -> Any:
    """cos(2 pi u) for u in [0, 1]: -sin(pi s) with s = 1/2 - |2u - 1| in [-1/2, 1/2]."""
    return -sin_pi(0.5 - ca.fabs(2 * u - 1))


def sin(x: Any) -> Any:
    """sin(x) for |x| up to ~1e6 rad: x = pi (k + s) with k = round(x / pi), |s| <= 1/2, and
    sin(x) = (-1)^k sin(pi s). The reduction loses ~|x| 1.2e-16 absolutely (2.5e-13 at 2000 rad)."""
    y = x / math.pi
    k = ca.floor(y + 0.5)
    parity = k - 2 * ca.floor(0.5 * k)  # 0 or 1
    return (1 - 2 * parity) * sin_pi(y - k)
