"""Stability analysis on a diagram a user writes (issue 28): a joint of one's own with friction in
the drive, the run's own numerics, three-valued verdicts, the Python API and the passivity specs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jointsim.analysis.margins import loop_margins, passivity
from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.basic import PDController
from jointsim.components.block import ModelError
from jointsim.components.physics.friction import FrictionModel, ViscousCoulomb
from jointsim.components.physics.motor import TorqueLagMotor
from jointsim.components.ports import Angle, Torque
from jointsim.components.sources import Constant, Step
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

KP, KD = 1000.0, 40.0  # link-side PD gains [N.m/rad, N.m.s/rad]; not tuned for the library's joints


def bldc_joint(friction: FrictionModel) -> Diagram:
    """BLDC + FOC at 20 kHz, harmonic drive with ``friction``, spring, a 2 kg.m2 link, PD at 1 kHz."""
    d = Diagram("my_bldc")
    d.add(flexible_joint("joint", param_sets.load("sooss_4dof"), 1, "bldc", friction=friction))
    d.add(rotational.Inertia("link", J=2.0))
    d.add(rotational.Torque("push"))  # a torque on the link from outside: the passivity port's input
    d.add(Constant("no_push", 0.0, quantity=Torque))
    d.add(PDController("pd", sample_period=1e-3, kp=KP, kd=KD))
    d.add(Step("ref", t_step=0.05, before=0.0, after=0.2, quantity=Angle))
    d.connect("joint.link", "link.flange_a")
    d.connect("push.flange", "link.flange_b")
    d.connect("no_push.y", "push.tau")
    d.connect("link.phi", "pd.phi")
    d.connect("link.w", "pd.w")
    d.connect("pd.tau", "joint.tau_m")
    d.connect("ref.y", "pd.ref")
    d.run = RunConfig(t_end=3.0, step=50e-6)
    return d


@pytest.fixture(scope="module")
def frictionless():
    return loop_margins(bldc_joint(FrictionModel()), "joint.tau_m")


def test_a_friction_law_with_zero_coefficients_gives_the_frictionless_margins(frictionless):
    zero = loop_margins(bldc_joint(ViscousCoulomb(0.0, 0.0, 0.0, 0.0)), "joint.tau_m")
    assert math.isfinite(frictionless.gain_margin) and frictionless.crossings  # a real loop, not a lock
    assert zero.gain_margin == pytest.approx(frictionless.gain_margin, rel=1e-9)
    assert zero.phase_margin_deg == pytest.approx(frictionless.phase_margin_deg, rel=1e-9)
    assert zero.stuck == []  # a zero breakaway holds no torque: the exact stuck phase never holds it


def test_friction_gives_finite_margins_and_the_stuck_drive_is_named(frictionless):
    m = loop_margins(bldc_joint(ViscousCoulomb()), "joint.tau_m")
    assert math.isfinite(m.gain_margin) and math.isfinite(m.phase_margin_deg) and m.stable
    assert m.gain_margin > frictionless.gain_margin  # its viscous slope damps the drive
    assert "joint/friction (stuck)" in m.how() and "sliding" in m.how()
    held = loop_margins(bldc_joint(ViscousCoulomb()), "joint.tau_m", friction="held")
    assert not math.isfinite(held.gain_margin) and not held.crossings  # the old false "stable": a lock
    assert "no loop gain passes it" in held.explanation()


def _swings(d: Diagram, gain: float) -> tuple[float, float]:
    """Peak-to-peak link angle over the second and the third second of a 3 s run with the PD gains
    scaled by ``gain``."""
    r = d.simulate(params={"pd.kp": KP * gain, "pd.kd": KD * gain})
    phi = r["link.phi"].ravel()
    return tuple(float(np.ptp(phi[(r.time > a) & (r.time <= a + 1.0)])) for a in (1.0, 2.0))  # type: ignore[return-value]


def test_the_gain_margin_with_friction_predicts_the_limit_cycle():
    """A drive that slides (a small Coulomb level): 10 % below the gain margin the step response
    settles, 10 % above it the joint oscillates without end, its swing growing second by second."""
    d = bldc_joint(ViscousCoulomb(10.0, 0.05, 10.0, -0.05))
    m = loop_margins(d, "joint.tau_m")
    assert 1.5 < m.gain_margin < 4.0, m
    assert _swings(d, 0.9 * m.gain_margin)[1] < 1e-5
    second, third = _swings(d, 1.1 * m.gain_margin)
    assert third > second > 1e-4


def lag_joint() -> Diagram:
    """A torque-lag motor (1 kHz current loop) on an inertia under a 1 kHz PD, run at 0.1 ms."""
    d = Diagram("my_joint")
    d.add(TorqueLagMotor("motor", bandwidth=1000.0))
    d.add(rotational.Torque("drive"))
    d.add(rotational.Inertia("link", J=0.05))
    d.add(rotational.Damper("bearing", d=0.1))
    d.add(rotational.Fixed("housing"))
    d.add(PDController("pd", sample_period=1e-3, kp=20.0, kd=1.0))
    d.add(Step("ref", t_step=0.01, before=0.0, after=0.1, quantity=Angle))
    d.connect("motor.tau", "drive.tau")
    d.connect("drive.flange", "link.flange_a")
    d.connect("link.flange_b", "bearing.flange_b")
    d.connect("bearing.flange_a", "housing.flange")
    d.connect("link.phi", "pd.phi")
    d.connect("link.w", "pd.w")
    d.connect("pd.tau", "motor.tau_ref")
    d.connect("ref.y", "pd.ref")
    d.run = RunConfig(t_end=1.0, step=1e-4)
    return d


def test_the_analysis_integrates_with_the_runs_step():
    d = lag_joint()
    r = d.simulate()
    assert abs(float(r["link.phi"][-1]) - 0.1) < 0.01  # the run settles
    m = loop_margins(d, "motor.tau_ref")
    assert m.stable and "base step 0.0001 s" in m.how() and "rk4" in m.how()
    coarse = loop_margins(d, "motor.tau_ref", step=1e-3)  # one RK4 step over the 1 ms lag: unstable numerics
    assert not coarse.stable and coarse.growth() is not None and "grows at" in coarse.explanation()


def test_three_verdicts_of_a_run():
    from jointsim.analysis.steady import steady_state
    from jointsim.experiments.impact import RIPPLE_FRACTION, SETTLE_WINDOW, run_verdict

    t = np.linspace(0.0, 2.5, 2501)
    settled = 10.0 + 2.0 * np.exp(-t / 0.1)
    drifting = 10.0 + 1.5 * t
    ringing = 10.0 + 5.0 * np.sin(2 * np.pi * 60 * t)
    verdicts = {}
    for name, force in (("settled", settled), ("drifting", drifting), ("ringing", ringing)):
        s = steady_state(t, force, 0.0, rel_band=0.05, abs_band=0.2, min_window=SETTLE_WINDOW)
        verdicts[name] = run_verdict(True, True, s, 0)
    assert verdicts["settled"][0] == "stable"
    assert verdicts["drifting"][0] == "not settled" and "+1.5 N/s" in verdicts["drifting"][1]
    assert verdicts["ringing"][0] == "unstable" and "sustained oscillation" in verdicts["ringing"][1]
    assert run_verdict(False, True, s, 0)[0] == "unstable" and RIPPLE_FRACTION < 1


def test_a_claim_naming_an_unsettled_run_is_not_decided():
    from jointsim.experiments.impact import SCHEMES, conclusions

    base = {"approach_tracking_rms_m": 1e-3, "steady_position_error_m": 0.0, "diverged": False,
            "force_settled": True, "steady_force_n": 10.0, "final_force_ripple_n": 0.01}
    table = [{**base, "scheme": s, "friction_comp": fc, "verdict": "stable", "stable": True}
             for s in SCHEMES for fc in (True, False)]
    for row in table:
        if row["scheme"] == "pb-cs-ic" and row["friction_comp"]:
            row.update(verdict="not settled", stable=False, force_settled=False, final_force_n=7.0,
                       force_drift_n_per_s=0.5)
    claim3 = next(c for c in conclusions(table) if c[0].startswith("3."))
    assert not claim3[1] and "not decided: pb-cs-ic with FC did not settle" in claim3[2]


def test_the_open_loop_for_python_control_users(frictionless):
    import control

    ss = frictionless.ss
    assert isinstance(ss, control.StateSpace) and ss.dt == pytest.approx(1e-3)
    # python-control evaluates the same model where we found the margins: |L| = 1 / GM at the phase
    # crossover (phase -180 deg), |L| = 1 at the gain crossover with our phase margin
    at_pc = complex(ss(np.exp(1j * frictionless.phase_crossover_rad_s * ss.dt)))
    at_gc = complex(ss(np.exp(1j * frictionless.gain_crossover_rad_s * ss.dt)))
    assert abs(at_pc) == pytest.approx(1 / frictionless.gain_margin, rel=1e-6) and at_pc.real < 0
    assert abs(at_gc) == pytest.approx(1.0, rel=1e-6)
    assert 180 - abs(math.degrees(np.angle(at_gc))) == pytest.approx(frictionless.phase_margin_deg, abs=1e-6)
    fig = frictionless.figure()
    assert len(fig.axes) >= 4 and "PM" in " ".join(t.get_text() for t in fig.axes[0].texts)
    html = frictionless._repr_html_()
    assert "<table>" in html and "data:image/png;base64," in html and "worst phase margin" in html


def test_passivity_stays_below_the_nyquist_frequency():
    d = bldc_joint(ViscousCoulomb())
    p = passivity(d, "push.tau", "link.w")  # the LMI of python-control: ill-conditioned here
    assert p.worst_hz <= 0.5 / 50e-6  # the fastest sampling's Nyquist frequency (10 kHz)


def test_a_wrong_key_in_a_loop_or_port_spec_is_one_line(tmp_path, capsys):
    from jointsim.analysis.report import check_specs

    wrong = Experiment("mine", lag_joint, loops={"position": {"at": "motor.tau_ref", "t_opp": 0.5}})
    with pytest.raises(ModelError, match=r"loop 'position' of mine: unknown key\(s\) t_opp; a loop spec has at: "):
        check_specs(wrong)
    missing = Experiment("mine", lag_joint, passivity={"tool": {"input": "drive.tau"}})
    with pytest.raises(ModelError, match=r"passivity port 'tool' of mine: missing output"):
        check_specs(missing)
    model = tmp_path / "mine.py"
    model.write_text("from jointsim.systems.experiment import Experiment\n"
                     "from jointsim.experiments.rotor_pd import build\n"
                     "EXPERIMENT = Experiment('mine', build, loops={'position': {'at': 'plant.tau', 'stepp': 1}})\n")
    from jointsim.cli import main

    assert main(["analyse", str(model), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown key(s) stepp" in err and err.count("\n") == 1 and not (tmp_path / "o").exists()


def test_a_passivity_result_names_the_friction_stuck_at_its_operating_point():
    p = passivity(bldc_joint(ViscousCoulomb()), "push.tau", "link.w", lmi=False)
    assert p.stuck == ["joint/friction (stuck)"] and p.as_json()["stuck_friction"] == p.stuck
    held = passivity(bldc_joint(ViscousCoulomb()), "push.tau", "link.w", lmi=False, friction="held")
    assert held.as_json()["friction"] == "held" and held.min_eig != p.min_eig  # the models differ
