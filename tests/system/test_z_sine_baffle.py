"""Paper B 6.3: a z sine against a baffle, VDC against the curtailed classical law."""

import numpy as np
import pytest

from systems import z_sine_baffle as zsb


@pytest.fixture(scope="module")
def runs():
    out = {}
    for law in ("vdc", "curtailed"):
        d = zsb.build(law)
        r = d.simulate(t_end=6.0, native=True)
        out[law] = (zsb.metrics(r, d), r, d)
    return out


def test_the_baffle_stops_the_swing_every_cycle(runs):
    m, r, d = runs["vdc"]
    z = r["arm.tool_pos"][:, 2]
    zb = d.experiment["z_baffle"]
    assert np.min(z) > zb - 2e-3 and np.min(r["ref.y"][:, 2]) < zb - 0.015  # 70 mm asked, 52 mm allowed
    assert m["contact_losses"] >= 2 and m["peak_force_n"] > 10


def test_both_laws_follow_the_free_part_of_the_sine(runs):
    # 70 mm amplitude: both stay within a few mm once off the baffle (which law tracks the free part
    # better flips with the joint controller's gains: 4.6 vs 4.9 mm at lam_i = 5000, 4.1 vs 2.5 at 2000)
    for law in ("vdc", "curtailed"):
        assert runs[law][0]["free_tracking_rms_m"] < 0.006, law
