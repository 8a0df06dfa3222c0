"""The identification experiment in simulation (one joint, one trial per point, for speed; the
full 4 x 96 runs: `jointsim identify --simulate`)."""

import numpy as np
import pytest
from jointsim.analysis import friction_id as fid
from jointsim.experiments.friction_rig import simulate_experiment


@pytest.fixture(scope="module")
def points():
    return simulate_experiment("sooss_4dof", joints=(2,), trials=1, progress=False)


def test_experiment_has_the_papers_design(points):
    assert len(points) == 32  # 16 velocities x 2 directions (x 3 trials in the full run)
    assert sorted({round(abs(np.rad2deg(m.velocity)), 6) for m in points}) == list(map(float, fid.PAPER_VELOCITIES_DEG))


def test_measured_friction_follows_the_true_curve(points):
    # joint 3 of sooss_4dof: Coulomb 2.5, viscous 4.0 N m s/rad (plus Stribeck excess and ripple)
    fast = [m for m in points if abs(m.velocity) > 0.1]
    for m in fast:
        assert m.torque == pytest.approx(np.sign(m.velocity) * 2.5 + 4.0 * m.velocity, abs=0.05)


def test_sse_pattern_and_extrapolation(points):
    fits = fid.fit_all(points)
    for direction in ("positive", "negative"):
        f = fits["3"][direction]
        assert f["viscous"].sse > f["cubic"].sse and f["viscous"].sse > f["stribeck"].sse
        (_, _, v, T), = [g for g in fid.grouped(points) if g[1] == direction]
        ext = fid.extrapolation(v, T, direction)
        assert ext["cubic"]["max_divergence_nm"] > 5 * ext["stribeck"]["max_divergence_nm"]


def test_paper_a_drives_are_identified_and_their_tab_2_coefficients_recovered(tmp_path, capsys):
    """`jointsim identify --simulate` on paper A's drives (Tab. 2 friction, ripple, trial spread), joint 3
    only: the paper's three trials per point, the fit's 95 % region holds the coefficients given."""
    import json

    from jointsim.experiments.friction_rig import identify

    assert identify(tmp_path, simulate=True, params="paper_a_drives", joints="3", trials=3) == 0
    doc = json.loads((tmp_path / "friction_fit.json").read_text())
    recovered = doc["known_law"]["recovered"]["3"]
    assert set(recovered) == {"positive", "negative"} and all(r["consistent"] for r in recovered.values())
    assert recovered["positive"]["given"] == pytest.approx({"a": -8.01 * 0.02, "b": 14.58, "c": 235.5 * 0.02,
                                                           "d": 12.39 * 0.02})  # paper A Tab. 2, joint 3 +
    for direction, fit in doc["joints"]["3"].items():
        s = fit["stribeck"]
        assert fit["viscous"]["sse"] > max(fit["cubic"]["sse"], s["sse"])  # Tab. 1: viscous worst
        lo, hi = s["interval95"]["b"]
        assert lo <= recovered[direction]["given"]["b"] <= hi
    table = (tmp_path / "friction_table.md").read_text()
    assert "| Stribeck fit recovers the drives' coefficients (Tab. 2) |" in table
    assert "inside the 95 % confidence region in 2 of 2" in table
    assert "| + | 3 | -8.01, 14.58, 235.5, 12.39 |" in table  # given, in Tab. 2's units
    capsys.readouterr()
