"""The delay check's impulse response: the skipped middle (one matrix power) gives the verdict that
stepping every sample gives, for loops that decay, grow or sit near the unit circle."""

import numpy as np
import pytest
from jointsim.analysis.linearize import Linearization
from jointsim.analysis.margins import _decays


def _stepped(A, L, steps):
    x = np.zeros(A.shape[0])
    x[:L.A.shape[0]] = L.B[:, 0]
    y = []
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(steps):
            x = A @ x
            y.append(L.C[0] @ x[:L.A.shape[0]])
    y = np.abs(np.array(y))
    return bool(y[-steps // 10:].max() < y[:steps // 10].max())


@pytest.mark.parametrize("radius", [0.97, 0.999, 1.0005, 1.02, 1.5])
def test_skipping_the_middle_gives_the_stepped_verdict(radius):
    rng = np.random.default_rng(int(radius * 1e4))
    n = 12
    A = rng.standard_normal((n, n))
    A *= radius / np.abs(np.linalg.eigvals(A)).max()
    L = Linearization(A, rng.standard_normal((n, 1)), rng.standard_normal((1, n)), np.zeros((1, 1)), 1e-3,
                      [f"x{i}" for i in range(n)], ["w"], ["y"])
    assert _decays(A, L, 3000) == _stepped(A, L, 3000) == (radius < 1)
