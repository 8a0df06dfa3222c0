"""Paper B 6.4: collision detection and the force-feedback path generator (Eq. 24-29)."""

import numpy as np
import pytest
from jointsim.experiments import collision


@pytest.fixture(scope="module")
def runs():
    out = {}
    for cd in (True, False):
        d = collision.build(collision_detection=cd, t_end=12.0)
        r = d.simulate(native=True)
        out[cd] = (r, d)
    return out


def steady_force(r):
    return float(np.mean(r["table.force_n"][(r.time >= 10.0) & (r.time < 12.0)]))


def test_contact_force_is_held_near_f_cd_and_grows_without_detection(runs):
    with_cd, without = steady_force(runs[True][0]), steady_force(runs[False][0])
    m = collision.metrics(*runs[True])
    assert m["force_settled"] and m["steady_force_n"] == pytest.approx(with_cd, abs=0.2)
    assert abs(with_cd - 10.0) <= 1.0  # F_cd = 10 N within the paper's 1 N (Tab. 4)
    assert without >= 0.9 * 1300 * collision.PEN  # K x penetration = 39 N, and more
    assert without > 3 * with_cd


def test_generated_path_is_the_reference_without_collision_and_smooth_with_it(runs):
    r, _ = runs[True]
    before = r.time < 4.0  # the sideways free-space move (the Ry estimate trips F_cd = 1 N m on the descent)
    assert np.all(r["pg.collision"][before] == 0)
    assert np.max(np.abs(r["pg.x_pg"][before] - r["ref.y"][before])) < 1e-12
    for sig in ("pg.x_pg", "pg.dx_pg", "pg.ddx_pg"):
        values = r[sig]
        assert np.all(np.isfinite(values))
        jumps = np.max(np.abs(np.diff(values, axis=0)), axis=0)
        assert np.max(jumps) < (0.01 if sig != "pg.ddx_pg" else 1.0)  # continuous at the 1 ms records
    z_hold = r["pg.x_pg"][r.time > 10.0, 2]
    assert np.ptp(z_hold) < 1e-3 and np.all(z_hold > r["ref.y"][r.time > 10.0, 2])  # held above the reference


def test_free_space_response_matches_tab4(runs):
    r, d = runs[True]
    m = collision.metrics(r, d)
    assert m["steady_position_error_m"] < collision.PAPER_TAB4["steady_position_error_m"]
    # the 20 mm move overshoots by a fraction of a millimetre, set by the drives' stick-slip and so by the
    # sensor-noise realisation: 0 .. 1.2 % over eight seeds (0.57 % with the default one), the paper's 0.5 %
    # in about half of them; what holds for every seed is the order of magnitude
    assert m["position_overshoot"] < 3 * collision.PAPER_TAB4["position_overshoot"]


def test_a_shortened_run_gets_its_metrics_with_the_unreached_windows_as_nan():
    d = collision.build(t_end=0.6)
    m = collision.metrics(d.simulate(), d)  # the sideways move starts at 0.5 s; contact only after 4 s
    assert np.isnan(m["steady_force_n"]) and np.isnan(m["steady_position_error_m"])
    assert np.isnan(m["force_overshoot"])  # derived from a missing window: missing too, not 0
    assert np.isfinite(m["position_overshoot"]) and m["finite"]
    short = collision.metrics(d.simulate(t_end=0.3), d)  # before the sideways move
    assert np.isnan(short["position_overshoot"])


def test_the_default_experiment_runs_the_bldc_foc_joints():
    d = collision.build(t_end=0.01)
    assert type(d._leaf_block("joint1/motor")).__name__ == "BLDCMotor"
    assert type(collision.build(motor="lag", t_end=0.01)._leaf_block("joint1/motor")).__name__ == "TorqueLagMotor"


def test_tab4_table_is_computed_and_its_verdicts_follow_from_the_numbers(runs):
    r, d = runs[True]
    m = collision.metrics(r, d)
    rows = {row.figure: row for row in collision.paper_rows(m)}
    assert len(rows) == 11 and rows["joint control cycle [us]"].agrees and rows["Cartesian control cycle [us]"].agrees
    force = rows["steady-state force error on the table [N]"]
    assert force.agrees == (abs(m["steady_force_n"] - 10.0) <= 1.0)
    assert float(force.ours) == pytest.approx(abs(m["steady_force_n"] - 10.0), abs=1e-3)
    over = rows["force overshoot [%]"]
    assert over.agrees == (m["force_overshoot"] <= 0.30) and (over.agrees or "impact" in over.reason)
    moment = rows["steady-state moment error Ry [N m]"]  # the pitch estimate about the true (zero) moment
    if m["moment_settled"]:
        assert moment.agrees == (m["steady_moment_error_nm"] <= 0.5) and "no moment reaches the tool" in moment.reason
    else:
        judged = m["checks"]["steady_moment_error"]  # the first window that did not settle, with its reason
        assert moment.agrees is False and "did not settle" in moment.reason and judged["reason"] in moment.reason
    md = collision.markdown([m])
    assert "| force overshoot [%] | 20 |" in md and "comparable figures agree" in md


def test_the_response_time_is_measured_from_the_detection_and_a_marginal_one_says_so(runs):
    """Tab. 4's response time as the paper measures it: from the collision detection until the force
    stays inside +-10 % (with the slow final approach, 0.1-0.17 s over three noise seeds; 1.2 s more
    from the first touch, the detection window's wait). A figure that a band one point narrower or
    wider moves by more than 10 % is reported as marginal."""
    import copy

    m = collision.metrics(*runs[True])
    assert m["touch_s"] < m["detection_s"] and m["response_time_s"] < 0.3  # <= 1.5 x the paper's 0.2 s
    assert m["response_time_from_touch_s"] == pytest.approx(m["response_time_s"] + m["detection_s"] - m["touch_s"])
    probes = m["checks"]["response_time"]["probes"]
    spread = max(abs(v - m["response_time_s"]) for v in probes.values())
    assert m["response_time_marginal"] == (spread > collision.MARGINAL * m["response_time_s"])
    row = next(r for r in collision.paper_rows(m) if r.figure == "response time, from the detection [s]")
    assert row.agrees and not row.ours.endswith("(marginal)")
    spiky = copy.deepcopy(m)  # one spike at the band's edge: an 11 % band settles much earlier
    spiky["checks"]["response_time"]["probes"] = {"9%": m["response_time_s"], "11%": 0.5 * m["response_time_s"]}
    spiky["response_time_marginal"] = True
    row = next(r for r in collision.paper_rows(spiky) if r.figure == "response time, from the detection [s]")
    assert row.ours.endswith("(marginal)") and "11%" in row.reason
    assert "(marginal)" in collision.markdown([spiky]).split("## ")[0]


def test_the_push_force_is_judged_while_the_box_slides_and_the_hold_after_it_apart():
    d = collision.build(t_end=30.0)
    r = d.simulate(native=True, params={"box.mu": 0.3})  # a box that resists less than F_cd: it slides
    m = collision.metrics(r, d)
    push_end = d.experiment["times"][-2]
    moving = np.abs(r["ref.dy"][:, 0]) > 0  # the reference pushes until push_end, then holds still
    assert r.time[moving].max() == pytest.approx(push_end, abs=2e-3) and push_end < 30.0
    # sliding at about its own resistance m g (mu cos b + sin b); at rest, whatever the drives hold
    assert m["push_settled"] and abs(m["push_force_n"] - m["box_resistance_n"]) < 0.05 * m["box_resistance_n"]
    assert m["checks"]["push_force"]["since_s"] < push_end
    assert isinstance(m["held_after_push_settled"], bool)
    assert m["held_after_push_settled"] == np.isfinite(m["held_force_after_push_n"])


def test_the_push_is_held_at_f_cd_only_when_the_box_resists_more():
    """Paper B 6.4's push/hold phase, measured: a box of 7.8 N resistance (mu 0.3, below F_cd) is held
    only around the first touch of its face; the default box, 11.7 N (mu 0.5), is pushed at F_cd with
    x held for most of the push, and its Tab. 4 rows agree."""
    shares = {}
    for mu in (0.3, 0.5):
        d = collision.build(t_end=26.0)
        r = d.simulate(native=True, params={"box.mu": mu})
        m = collision.metrics(r, d)
        shares[mu] = (m["hold_share"], m["push_force_n"], m["box_resistance_n"])
    (low, push_low, res_low), (high, push_high, res_high) = shares[0.3], shares[0.5]
    assert res_low < 10.0 < res_high
    assert low < 0.2 and push_low == pytest.approx(res_low, abs=0.3)  # slides at its own resistance
    assert high > 0.5 and push_high == pytest.approx(10.0, abs=0.5)  # held at F_cd
    row = collision._hold_row({"hold_share": low, "box_resistance_n": res_low})
    assert row.agrees is False and "below F_cd = 10 N" in row.reason
    assert collision.build().items["box"].values["mu"] == 0.5  # the default is the box that is held


def test_each_figure_has_one_value_and_one_convention(runs):
    """The free-space error is one number in metrics.json (the settled mean, as its check says), and
    an overshoot reads in % in both of the report's tables."""
    m = collision.metrics(*runs[True])
    assert m["steady_position_error_m"] == m["checks"]["steady_position_error"]["value"]
    md = collision.markdown([m])
    row = next(line for line in md.splitlines() if line.startswith("| force overshoot (from the impact peak) [%]"))
    assert row.split("|")[2].strip() == f"{m['force_overshoot'] * 100:.4g}"
    assert f"| force overshoot [%] | 20 | {m['force_overshoot'] * 100:.3g}" in md


def test_a_tab4_figure_that_moves_under_other_noise_seeds_is_marked_marginal():
    """run_all repeats Tab. 4's run with two other torque-sensor seeds (other_seeds); a figure that moves
    by more than 20 % there, or does not settle, says so in its row."""
    nan = float("nan")
    unsettled = {"push_force_n": 9.93, "other_seeds": {"push_force_n": [nan, nan]}}
    assert "does not settle" in collision._seed_doubt(unsettled, "push_force_n", "{:.3g} N")
    moved = collision._seed_doubt({"x": 1.0, "other_seeds": {"x": [1.05, 1.6]}}, "x", "{:.3g}")
    assert "1.05, 1.6" in moved
    assert collision._seed_doubt({"x": 1.0, "other_seeds": {"x": [1.05, 0.9]}}, "x", "{:.3g}") == ""
    assert collision._seed_doubt({"x": 1.0}, "x", "{:.3g}") == ""  # no reruns: nothing to say
    d = collision.build(t_end=0.01)
    seeds = collision.other_seeds(d)
    assert len(seeds) == 2 and all(k.endswith("/tsens.seed") for k in seeds[0]) and len(seeds[0]) == 4


def test_paper_b_v_stays_within_its_bound_through_touch_hold_and_release():
    """Paper B Eq. 20-23 along the VDC run through the table's touch, hold and release (12.55 s): V (the
    links' 1/2 e^T M e + 1/2 dx~^T K dx~ and each joint's motor, spring and integral energies) rises no
    faster than -dx~^T D dx~ + the environment's power + the two inputs the paper assumes away, within
    the tolerance; the links' part alone holds against the joints' virtual power. Before ddx_pg carried
    c ddx_h the links broke their bound by 1.6 W at the release. The bound as printed (no inputs) breaks
    there: the release's acceleration step puts a step into tau_r, which the joint controllers'
    dtheta_d = dq_d does not feed forward (Eq. 18 differentiated), and the drives' friction is not
    F_hat (the compensation's error is most of what the joints dissipate). The virtual power flows
    telescope (Eq. 22): W_A(1) + sum (W_A(i) - W_B(i-1)) is the joints' virtual power less what VDC's
    velocity feedback dissipates, and what leaves at the tip (W_B(4)) nearly matches the flows."""
    d = collision.build(t_end=13.0)
    m = collision.metrics(d.simulate(native=True), d)
    v = m["virtual_power_stability"]
    assert v["holds"] and v["worst_excess_w"] <= v["tolerance_w"] < 0.01
    assert v["links"]["holds"] and "joints" in v["scope"]
    joints = v["joints"]
    assert not joints["as_printed"]["holds"] and 12.52 <= joints["as_printed"]["at_s"] <= 12.55
    assert joints["torque_steps_j"][1] > 0.01 and joints["torque_steps_peak_w"] > 10.0  # joint 2 at the release
    drives, friction = sum(joints["drive_error_j"]), sum(joints["friction_error_j"])
    assert 0.8 * drives < friction < 1.2 * drives  # the actuators' lag is the small rest
    assert 0.3 * sum(joints["dissipation_j"]) < drives < sum(joints["dissipation_j"])
    W_A, W_B = v["W_A_j"], v["W_B_j"]
    telescoped = W_A[0] + sum(W_A[i] - W_B[i - 1] for i in range(1, 4))
    # VDC's velocity feedback k_v (dq_r - dq) is joint-level: the links dissipate it beside the flows
    assert telescoped - v["velocity_feedback_j"] == pytest.approx(v["joint_virtual_power_j"], rel=0.01)
    assert v["velocity_feedback_j"] < 0
    assert W_B[-1] == pytest.approx(telescoped, rel=0.1) and abs(W_B[-1]) > 1e-3
    row = next(r for r in collision.paper_rows(m) if r.figure.startswith("V (Eq. 20-23)"))
    assert row.agrees and "two inputs the paper assumes away" in row.reason


def test_the_v_check_reads_a_run_in_windows_and_gets_the_one_pass_figures(monkeypatch):
    """analysis.vdc_stability passes over a run in windows of CHUNK_RECORDS records (a streamed 400 s run's
    memory stays flat: the bench's memory.growth_10x_longer); each window is led in by the record before
    it, so three windows give the one-pass verdict, flows and sums (to rounding)."""
    from jointsim.analysis import vdc_stability

    d = collision.build(t_end=2.0)
    r = d.simulate(native=True)
    whole = vdc_stability.virtual_power_stability(r, d)
    monkeypatch.setattr(vdc_stability, "CHUNK_RECORDS", 700)  # 2001 records: three windows
    windows = vdc_stability.virtual_power_stability(r, d)
    assert windows["holds"] == whole["holds"] and windows["at_s"] == whole["at_s"]
    for key in ("worst_excess_w", "tolerance_w", "environment_j", "joint_virtual_power_j"):
        assert windows[key] == pytest.approx(whole[key], rel=1e-9, abs=1e-15), key
    assert windows["W_A_j"] == pytest.approx(whole["W_A_j"], rel=1e-9, abs=1e-15)
    assert windows["joints"]["drive_error_j"] == pytest.approx(whole["joints"]["drive_error_j"], rel=1e-9, abs=1e-15)
    assert windows["joints"]["V_max_j"] == whole["joints"]["V_max_j"]
