"""Paper B 6.2 and Eq. 12-19: adaptive friction compensation on one flexible joint."""

import json

import numpy as np
import pytest
from jointsim.experiments import joint_adaptive as ja

from jointsim.cli import main


@pytest.fixture(scope="module")
def runs():
    out = {}
    for mode in ja.MODES:
        d = ja.build(mode)
        r = d.simulate(t_end=10.0)
        out[mode] = (ja.metrics(r, d), r)
    return out


def test_adaptive_beats_fixed_beats_none_when_the_true_friction_differs(runs):
    rms = {m: runs[m][0]["tracking_error_rms_rad"] for m in ja.MODES}
    assert rms["adaptive"] < 0.7 * rms["fixed"] and rms["fixed"] < rms["none"]  # clearly lower, not just lower


def test_eq_19_as_printed_sticks_and_slips_without_adaptation(runs):
    """Issue 31 item 3: the joint controller of 6.2 is Eq. 19 as printed (no torque integral) with gains
    chosen for the paper's uncompensated error (module docstring); then the drive sticks at the
    sine's reversals unless the adaptation compensates, as the paper describes."""
    assert ja.build("none")._leaf_block("ctrl").values["lam_i"] == 0.0
    assert runs["none"][0]["stick_slip"] and runs["fixed"][0]["stick_slip"] and not runs["adaptive"][0]["stick_slip"]
    assert 0.1 < runs["none"][0]["tracking_error_max_rad"] < 0.4  # the paper's 0.20 rad, within 2x


def test_estimate_stays_within_bounds_and_moves_towards_the_truth(runs):
    m, r = runs["adaptive"]
    assert m["K_hat_within_bounds"]
    K = r["ctrl.K_hat"]
    true = np.array(m["K_true"])
    # Coulomb level and viscous coefficient (the well-excited parameters) approach the truth
    for i in (0, 2):
        assert abs(K[-1, i] - true[i]) < 0.5 * abs(K[0, i] - true[i])
    fixed = runs["fixed"][1]["ctrl.K_hat"]
    assert np.ptp(fixed, axis=0).max() == 0.0  # fixed parameters stay put


def test_cli_matrix_writes_metrics_and_report(tmp_path, capsys):
    assert main(["run", "joint_adaptive", "--mode", "fixed", "--t-end", "2", "--out", str(tmp_path / "one")]) == 0
    one = json.loads((tmp_path / "one" / "metrics.json").read_text())
    assert one["mode"] == "fixed" and one["paper_tracking_error_rad"] == 0.05
    assert main(["run", "joint_adaptive", "--mode", "sometimes", "--out", str(tmp_path / "bad")]) == 2


def test_paper_table_rows_follow_from_the_runs(runs):
    rows = {r.figure: r for r in ja.paper_rows([runs[m][0] for m in ja.MODES], ja.build("adaptive"))}
    none = rows["max tracking error, none [rad]"]
    err = runs["none"][0]["tracking_error_max_rad"]
    assert none.agrees == (0.1 <= err <= 0.4) and float(none.ours) == pytest.approx(err, rel=1e-2)
    assert none.agrees or "loop stiffness" in none.reason
    assert rows["ordering adaptive < fixed < none"].agrees
    assert rows["stick-slip with adaptive compensation"].agrees == (not runs["adaptive"][0]["stick_slip"])
