"""Paper A's schemes and the impact experiment: physics first, then free space, then contact."""

import json
import re

import numpy as np
import pytest
from jointsim.experiments import impact

from jointsim.cli import main


@pytest.mark.parametrize("penetration, surface_k", [(0.01, 1e6), (0.02, 1e5)])
def test_steady_force_is_stiffness_times_penetration(penetration, surface_k):
    """FB-JS-IC on frictionless drives: F = K_z d / (1 + K_z / k_env) (the surface's own give)."""
    m, _, _ = impact.run("fb-js-ic", False, joint_friction=False, penetration=penetration, surface_k=surface_k)
    expected = 500.0 * penetration / (1 + 500.0 / surface_k)
    assert m["stable"] and m["steady_force_n"] == pytest.approx(expected, rel=0.02)
    assert m["expected_force_n"] == pytest.approx(expected)


@pytest.mark.parametrize("scheme", list(impact.SCHEMES))
def test_each_scheme_tracks_in_free_space_then_meets_the_surface(scheme):
    m, r, _ = impact.run(scheme, True, contact=False, t_end=1.6)
    z, zr = r["arm.tool_pos"][:, 2], r["ref.y"][:, 2]
    assert not m["diverged"]
    # settled after a 5 cm move: a compliant 500 N/m in z holds ~2-3 N of residual friction (< 6 mm)
    assert abs(z[-1] - zr[-1]) < 6e-3
    # PB-CS-IC's 1250 N/m position loop (issue 15: the stiffest stable in free space) lets x stray 6.2 mm
    lateral = 7e-3 if scheme == "pb-cs-ic" else 5e-3
    assert np.max(np.abs(r["arm.tool_pos"][:, :2] - r["ref.y"][:, :2])) < lateral
    hit, r, _ = impact.run(scheme, True)
    assert hit["peak_force_n"] > 0  # it reached the surface
    if hit["stable"]:  # the verdict is the metrics' own rule
        assert hit["contact_at_end"] and not hit["diverged"] and hit["steady_force_n"] > 0
    else:
        ripple = hit["final_force_ripple_n"]
        assert hit["diverged"] or not hit["contact_at_end"] or not hit["force_settled"] \
            or ripple >= 0.1 * hit["steady_force_n"]


STIFFER = {"fb-cs-ic": {"ctrl.kp_f": 0.125, "ctrl.ki_f": 2.5},  # twice the default gains
           "pb-cs-ic": {"ctrl.Kp": np.diag([2500.0, 2500.0, 2500.0, 50.0]).tolist(),
                        "ctrl.Kd": np.diag([141.0, 141.0, 141.0, 2.0]).tolist()}}


@pytest.mark.parametrize("scheme", list(STIFFER))
def test_the_cartesian_gains_follow_their_rule_the_next_stiffer_ones_diverge_in_free_space(scheme):
    """The gains of the schemes without an inner joint loop come from free-space stability with
    friction compensation on (documented in components/control/impedance.py): twice the default
    diverges. (Before issue 15 the compensator's extrapolated Stribeck term, slope -a b exp(-b v)
    between 2 and 8.7 mrad/s, damped the joint resonance and hid this.)"""
    m, _, _ = impact.run(scheme, True, contact=False, t_end=2.0, **STIFFER[scheme])
    assert m["diverged"] and not m["stable"]


def test_impact_verdicts_come_from_the_metrics():
    good, _, _ = impact.run("fb-js-ic", True)
    bad, _, _ = impact.run("pb-js-ic", True)
    assert good["stable"] and good["contact_at_end"] and good["final_force_ripple_n"] < 0.2 * good["steady_force_n"]
    assert not bad["stable"] and bad["contact_losses"] > 5
    table = [good, bad]
    md = impact.markdown(table)
    assert good["verdict"] == "stable" and bad["verdict"] == "unstable"
    assert "sustained oscillation" in bad["verdict_reason"]
    assert re.search(r"contact lost \d+ time\(s\)", bad["verdict_reason"]), bad["verdict_reason"]  # a count
    assert "| fb-js-ic | on | stable |" in md and "| pb-js-ic | on | unstable |" in md


def test_cli_runs_one_scheme_and_writes_metrics(tmp_path, capsys):
    out = tmp_path / "imp"
    assert main(["run", "impact", "--scheme", "fb-js-ic", "--friction-comp", "off", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("stable", "steady_force_n", "stiffness_z", "reference_penetration_m", "force_overshoot",
                "settling_time_s", "steady_position_error_m", "contact_losses", "peak_force_n"):
        assert key in m
    assert m["stiffness_z"] == 500.0 and m["reference_penetration_m"] == 0.02 and m["friction_comp"] is False
    assert main(["run", "impact", "--scheme", "fb-xx-ic", "--out", str(tmp_path / "x")]) == 2
    assert "unknown scheme 'fb-xx-ic'" in capsys.readouterr().err
    assert main(["run", "rotor_pd", "--scheme", "fb-js-ic", "--out", str(tmp_path / "y")]) == 2


def test_analysis_at_the_operating_point_agrees_with_simulation():
    good = impact.analyse_run(*impact.run("fb-js-ic", False))
    bad = impact.analyse_run(*impact.run("pb-js-ic", True))
    assert good["simulated_stable"] and good["agree"] and good["stuck_drives"]  # stuck in contact at the end
    assert good["analysis_stable_held"]  # as the run holds its drives; sliding says what stiction holds back
    assert not bad["simulated_stable"] and not bad["analysis_stable"] and bad["spectral_radius"] > 1 + 1e-4
    # the growing oscillation: the joints' motor-spring resonance region (~30 Hz) and above
    assert 15 < bad["growing_oscillation_hz"] < 200
    assert np.isnan(good["growing_oscillation_hz"])


def test_analysis_table_is_strict_json_with_null_for_an_infinite_margin(tmp_path):
    rows = impact.analyse_matrix(tmp_path, ("stiffness",))
    infinite = [(i, k) for i, r in enumerate(rows) for k in ("joint2_gain_margin_db", "joint2_phase_margin_deg")
                if np.isinf(r[k])]
    assert infinite  # the case this guards (no phase crossover without compensation)
    def refuse(constant: str) -> None:
        raise ValueError(f"non-JSON constant {constant}")
    written = json.loads((tmp_path / "analysis.json").read_text(), parse_constant=refuse)
    assert [r["scheme"] for r in written] == ["stiffness", "stiffness"]
    assert all(written[i][k] is None for i, k in infinite)
    assert (tmp_path / "analysis.md").exists()


def test_fb_js_ic_with_compensation_settles_at_the_commanded_force_also_twice_as_long():
    """Issue 15: with the extrapolated Stribeck excess the force climbed past 20 N; now it settles
    within the drives' stiction band around K_z d / (1 + K_z / k_env) (the joints stick: where in the
    band depends on the approach) and stays there over 5 s."""
    on, r, _ = impact.run("fb-js-ic", True, t_end=5.0)
    assert on["force_settled"] and on["stable"], on["force"]["reason"]
    assert on["within_stiction_band"] and on["steady_force_n"] < 1.5 * on["expected_force_n"]
    assert abs(on["force_drift_n_per_s"]) < 0.05
    F = r["surface.force_n"]
    assert np.ptp(F[r.time > 2.0]) < 0.1 * on["expected_force_n"]  # the trace behind it: no late slip
    off, _, _ = impact.run("fb-js-ic", False, t_end=5.0)
    assert off["force_settled"] and off["within_stiction_band"]
    assert 0 < off["stiction_band_n"] < off["expected_force_n"]


def test_compensation_on_a_frictionless_plant_is_not_called_stable():
    """Issue 15 item 3: 22 N of ripple on a frictionless plant with FC on passed the old test."""
    m, _, _ = impact.run("fb-js-ic", True, joint_friction=False)
    assert not m["stable"] and not m["force_settled"] and np.isnan(m["steady_force_n"])
    assert m["final_force_ripple_n"] > 1.0 and m["force"]["reason"]
    md = impact.markdown([m])
    assert "not settled" in md


def test_energy_audit_closes_and_does_not_change_the_run():
    plain, r0, _ = impact.run("fb-js-ic", True)
    audited, r1, _ = impact.run("fb-js-ic", True, energy=True)
    assert np.array_equal(r0["surface.force_n"], r1["surface.force_n"])  # the audit only observes
    e = audited["energy_balance"]
    # the drives' adaptors and the arm integrate the joint power together: the coupling creates only round-off
    assert abs(e["relative_residual"]) < 1e-3 and e["dissipated_j"] > 0
    assert abs(e["created_at_couplings_j"]) < 1e-9 * abs(e["actuators_j"])
    assert e["environment_j"] < 0  # pressing into the damped surface: energy leaves the arm
    assert "energy_balance" not in plain


def test_a_force_hunting_against_stiction_is_called_stick_slip_not_stable_or_unstable():
    """FB-CS-IC without FC held its drives from 1.7 s, settled-looking, until one broke away at 2.6 s (a
    2.5 s run called it stable); the slip rings the contact for 0.3 s and the drives hold again."""
    m, r, d = impact.run("fb-cs-ic", False)
    assert m["verdict"] == "stick-slip" and not m["stable"], m["verdict_reason"]
    slip = impact.slip_after_hold(r, d, 2.0)
    assert 2.5 < slip["t_break_s"] < slip["t_stuck_again_s"] < r.time[-1] and slip["stuck_at_end"]
    # the force moved with the slip: 8.48 -> 7.99 N with the drives' exact stuck phase (more than 1 N with
    # the Karnopp band they had before)
    assert abs(slip["force_after_n"] - slip["force_before_n"]) > 0.2
    assert "fb-cs-ic without FC is neither settled nor oscillating" in impact.hunting([m], "1.")  # claim 1's reason
    assert impact.hunting([m], "2.") == ""  # FB-JS-IC's claim: not this run
