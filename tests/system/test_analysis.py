"""Analysis predicts simulation, and the analyse command's outputs."""

import json

import numpy as np
import pytest
from jointsim.analysis.margins import loop_margins
from jointsim.experiments import joint_torque

from jointsim.cli import main


@pytest.fixture(scope="module")
def torque_loop():
    d = joint_torque.build()
    d.set("joint/tsens.noise", 0.0)
    d.set("ref.after", 0.01)  # a small step: stays far from the current and voltage limits
    return d


def test_gain_margin_predicts_simulated_stability(torque_loop):
    d = torque_loop
    gm = loop_margins(d, "joint.tau_m").gain_margin
    assert 10 < gm < 1e3
    verdicts = {}
    for factor in (0.8, 1.2):
        d.set("ctrl.k_loop", factor * gm)
        predicted = loop_margins(d, "joint.tau_m").stable
        r = d.simulate(t_end=0.2)
        tau, t = r["joint.tau"], r.time
        early, late = np.ptp(tau[(t > 0.02) & (t < 0.04)]), np.ptp(tau[t > 0.18])
        verdicts[factor] = (predicted, late < early and late < 1e-3 * 0.01 * factor * gm)
        if factor > 1:
            assert late > 10 * 0.01  # an oscillation far beyond the step, sustained
    d.set("ctrl.k_loop", 1.0)
    assert verdicts[0.8] == (True, True)
    assert verdicts[1.2] == (False, False)


def test_analyse_writes_margins_and_a_self_contained_report(tmp_path, capsys):
    out = tmp_path / "an"
    assert main(["analyse", "joint_torque", "--out", str(out)]) == 0
    doc = json.loads((out / "margins.json").read_text())
    loop = doc["loops"]["joint torque"]
    for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "crossover_hz", "stable", "A", "B", "C",
                "D", "dt"):
        assert key in loop
    assert loop["dt"] == pytest.approx(50e-6)
    A, B, C, D = (np.array(loop[k]) for k in "ABCD")
    assert A.shape[0] == A.shape[1] == B.shape[0] == C.shape[1]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2 and "<script" not in page
    assert "passivity: link port" in page
    printed = capsys.readouterr().out
    assert "joint torque" in printed and "current (q axis)" in printed


def test_analyse_refuses_a_system_without_loops(tmp_path, capsys):
    assert main(["analyse", "arm_free_swing", "--out", str(tmp_path / "x")]) == 2
    assert "declares no loops" in capsys.readouterr().err


def test_fmu_loops_are_linearised_by_finite_differences_with_a_warning(fmu_dir):
    from jointsim.analysis.linearize import LinearizationWarning, linearize
    from jointsim.components.basic import PDController, Rotor
    from jointsim.components.block import ModelError
    from jointsim.components.ports import Angle
    from jointsim.components.sources import Step
    from jointsim.fmus import FMUBlock
    from jointsim.systems import Diagram

    def loop(fmu: bool) -> Diagram:
        d = Diagram("fmu_loop" if fmu else "symbolic_loop")
        d.add(FMUBlock("plant", fmu_dir / "rotor_fmi2.fmu") if fmu else Rotor("plant"))
        d.add(FMUBlock("pd", fmu_dir / "pd_fmi2.fmu") if fmu else PDController("pd", sample_period=1e-3))
        d.add(Step("ref", 0.0, 0.0, 0.0, quantity=Angle))
        d.connect("plant.phi", "pd.phi")
        d.connect("plant.w", "pd.w")
        d.connect("pd.tau", "plant.tau")
        d.connect("ref.y", "pd.ref")
        return d

    with pytest.warns(LinearizationWarning, match="linearised by finite differences"):
        fd = loop_margins(loop(True), "plant.tau", step=1e-3)
    exact = loop_margins(loop(False), "plant.tau", step=1e-4)  # same 1 ms sampling, plant at 0.1 ms
    assert fd.loop.dt == pytest.approx(exact.loop.dt)
    assert fd.phase_margin_deg == pytest.approx(exact.phase_margin_deg, rel=1e-6)
    assert fd.crossover_hz == pytest.approx(exact.crossover_hz, rel=1e-6)
    assert fd.stable and exact.stable
    with pytest.raises(ModelError, match="kind='discrete'"):
        linearize(loop(True), ["plant.tau"], ["pd.tau"], kind="continuous", step=1e-3)


def test_analyse_collision_gives_every_joint_torque_loop(tmp_path, capsys):
    # the flagship's four joint loops, linearised together during the free-space move
    assert main(["analyse", "collision", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "margins.json").read_text())
    assert sorted(doc["loops"]) == [f"joint {i} torque" for i in range(1, 5)]
    for loop in doc["loops"].values():
        assert loop["stable"] and float(loop["delay_margin_s"]) > 1e-4  # > 0.1 ms everywhere
    assert "conditionally" in capsys.readouterr().out  # joints 1-3 cross unity gain three times


@pytest.fixture(scope="module")
def collision_loops():
    import warnings

    from jointsim.analysis import report
    from jointsim.experiments import collision

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return report.analyse(collision.EXPERIMENT, collision.build(), native=True)["loops"]


def test_collision_joint_loops_report_every_crossover_and_why_they_are_stable(collision_loops):
    """Issue 15: joint 1 read 'stable' with PM -129 deg (a wrapped phase at the middle of three
    crossovers). Each crossover now carries its unwrapped phase, the headline is the smallest
    margin, and the Nyquist counts explain the verdict: Z = P - N = 0."""
    for name, m in collision_loops.items():
        assert m.stable and 0 < m.phase_margin_deg <= 180, name
        assert m.phase_margin_deg == pytest.approx(min(c.margin_deg for c in m.crossings))
        assert m.encirclements is not None and m.open_loop_unstable - m.encirclements == 0, name
        assert "Z = P - N = 0" in m.explanation()
    j1 = collision_loops["joint 1 torque"]
    assert len(j1.crossings) == 3 and j1.conditionally_stable and 0 < j1.gain_reduction_margin < 1
    middle = j1.crossings[1]
    assert middle.margin_deg > 90  # 129 deg of lead to -180, not a negative margin
    assert (middle.phase_deg + 180) % 360 == pytest.approx(middle.lag_to_critical_deg)
    assert max(m.open_loop_unstable for m in collision_loops.values()) >= 1  # the rest of the arm, opened


def test_delay_margin_holds_by_simulation_on_a_multi_crossover_collision_loop(collision_loops):
    """A pure delay of 0.8x the delay margin at the analysis point keeps the lifted loop stable,
    1.2x breaks it (simulated impulse responses of the delayed closed loop)."""
    from jointsim.analysis.margins import closed_loop_with_delay

    for name in ("joint 1 torque", "joint 3 torque"):
        m = collision_loops[name]
        assert len(m.crossings) == 3
        assert m.delay_check() == {0.8: True, 1.2: False}, name
        k = round(1.2 * m.delay_margin_s / m.loop.dt)
        assert np.abs(np.linalg.eigvals(closed_loop_with_delay(m.loop, k))).max() > 1  # and by its poles
