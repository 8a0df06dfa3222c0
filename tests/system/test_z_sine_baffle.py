"""Paper B 6.3: a z sine against a baffle, VDC against the curtailed classical law."""

import numpy as np
import pytest
from jointsim.experiments import z_sine_baffle as zsb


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


def test_with_the_path_generator_vdc_follows_better_and_dithers_less(runs):
    # the paper's controller (path generator with collision detection on, the default): VDC follows the
    # free part of the sine several times better and dithers less than the curtailed law (paper 6.3)
    v, c = runs["vdc"][0], runs["curtailed"][0]
    assert v["collision_detection"] and c["collision_detection"]
    assert v["free_tracking_rms_m"] < 0.5 * c["free_tracking_rms_m"] and v["free_tracking_rms_m"] < 3e-3
    assert v["dither_rms_m"] < c["dither_rms_m"]


def test_paper_b_v_holds_through_the_baffle_impacts(runs):
    """Paper B Eq. 20-23 on a diagram with one environment block (the baffle drives arm.f_ext itself, no
    sum): its power must enter the bound, or every impact breaks it (by 16 W at 7.26 s), for the links'
    part and for the whole V. The curtailed law is not VDC: no verdict, and its row says so."""
    v = runs["vdc"][0]["virtual_power_stability"]
    assert v["holds"] and v["worst_excess_w"] <= v["tolerance_w"] and v["links"]["holds"]
    assert v["joints"] is not None and max(v["joints"]["V_max_j"]) > 0.0
    assert v["environment_j"] != 0.0
    curtailed = runs["curtailed"][0]["virtual_power_stability"]
    assert curtailed["holds"] is None and "not a VDC run" in curtailed["scope"]


def test_vdc_leaves_the_plane_ahead_of_the_reference_because_of_its_acceleration_feedforward(runs):
    """6.3's bias on leaving the plane, signed: the curtailed law's tool lags the reference (the paper's
    classical-law bias); VDC's leads it, because its feedforward of the required upward acceleration
    (Eq. 10) already pushes the held arm up, which the plane does not resist. Without that feedforward
    (cart.ddx_d left at 0) VDC lags too; the paper row says so with the computed offsets."""
    v, c = runs["vdc"][0], runs["curtailed"][0]
    assert v["leaving_offset_m"] > 1e-3 and c["leaving_offset_m"] < -1e-3
    d = zsb.build("vdc")
    d.connections = [k for k in d.connections if (k.dst, k.dst_port) != ("cart", "ddx_d")]
    assert zsb.metrics(d.simulate(t_end=6.0, native=True), d)["leaving_offset_m"] < 0.0
    row = next(r for r in zsb.paper_rows(v, c) if r.figure.startswith("bias when leaving"))
    assert row.agrees or ("lags the reference" in row.reason and "leads it" in row.reason)
