"""Acausal rotational and translational networks (issue 34): MSL's elements joined at nodes, the
causality derived by the framework, rigidly coupled inertias as one degree of freedom, friction
with an exact stuck phase, and the structural errors, checked against physics (analytic transfer
functions, energy balances, exact holding), not against a reference trace."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from jointsim.analysis.linearize import linearize
from jointsim.components import rotational as rot
from jointsim.components import translational as tr
from jointsim.components.basic import Gain
from jointsim.components.block import ModelError
from jointsim.components.ports import AngularVelocity, Dimensionless, Force, Torque, Velocity
from jointsim.components.sources import Constant
from jointsim.systems.diagram import Diagram

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "msl"
sys.path.insert(0, str(EXAMPLES))
import first  # noqa: E402
import friction  # noqa: E402

J1, J2, J3, C, D, RATIO = 0.1, 2.0, 2.0, 1e4, 10.0, 10.0  # First's parameters (MSL Rotational.Examples.First)


def last(r, name: str) -> float:
    return float(np.ravel(r[name])[-1])


def chain(*pairs: tuple[str, str], blocks: list, name: str = "net") -> Diagram:
    d = Diagram(name)
    for b in blocks:
        d.add(b)
    for a, b in pairs:
        d.connect(a, b)
    return d


# ----- MSL First: gear index reduction, linearisation, energy -------------------------------

def test_first_geared_inertias_are_one_degree_of_freedom():
    d = first.build()
    plan = d.plan(1e-4)
    hub = plan.blocks["network"]
    assert hub.dof == 2  # inertia1 + inertia2 (through the gear) and inertia3
    r = d.simulate()
    w1, w2 = np.ravel(r["inertia1.w"]), np.ravel(r["inertia2.w"])
    assert np.max(np.abs(w1 - RATIO * w2)) <= 1e-12 * np.max(np.abs(w1))
    assert r.unit("damper.w_rel") == "rad/s" and r.unit("inertia1.a") == "rad/s2"
    assert np.allclose(np.ravel(r["damper.w_rel"]), -w2, rtol=0, atol=1e-15)  # flange_b fixed: w_rel = -w2


def test_first_linearisation_is_its_analytic_transfer_function():
    lin = linearize(first.build(), ["torque.tau"], ["inertia3.w"], kind="continuous", steady=False)
    Ja = J2 + J1 * RATIO ** 2  # inertia1 seen through the gear
    for f in (0.5, 3.0, 12.0, 40.0):
        s = 2j * np.pi * f
        got = (lin.C @ np.linalg.solve(s * np.eye(lin.A.shape[0]) - lin.A, lin.B) + lin.D)[0, 0]
        want = s * RATIO * C / ((Ja * s * s + D * s + C) * (J3 * s * s + C) - C * C)
        assert abs(got - want) <= 1e-9 * abs(want)


def test_first_natural_frequency_undamped():
    d = first.build()
    d.set("damper.d", 0.0)
    lin = linearize(d, ["torque.tau"], ["inertia3.w"], kind="continuous", steady=False)
    wn = max(np.abs(np.linalg.eigvals(lin.A).imag))
    Ja = J2 + J1 * RATIO ** 2
    assert wn == pytest.approx(math.sqrt(C * (1 / Ja + 1 / J3)), rel=1e-12)


def test_lossless_network_conserves_energy():
    d = first.build()
    d.set("damper.d", 0.0)
    d.set("sine.amplitude", 0.0)
    d.set("inertia3.w_start", 1.0)  # inertia3 alone: no constraint ties its start
    r = d.simulate(t_end=1.0, step=1e-4)
    E = (0.5 * J1 * np.ravel(r["inertia1.w"]) ** 2 + 0.5 * J2 * np.ravel(r["inertia2.w"]) ** 2
         + 0.5 * J3 * np.ravel(r["inertia3.w"]) ** 2 + 0.5 * C * np.ravel(r["spring.phi_rel"]) ** 2)
    assert E[0] == pytest.approx(1.0)
    assert np.max(np.abs(E - E[0])) < 1e-8  # RK4 at 0.1 ms, the fast mode at 12 Hz
    assert np.ptp(np.ravel(r["inertia1.w"])) > 0.1  # energy moved through the spring and the gear


def test_run_parameters_reach_the_elements():
    d = first.build()
    stiff = d.simulate(t_end=0.2)
    soft = d.simulate(t_end=0.2, params={"spring.c": 1e3})
    assert abs(last(stiff, "spring.tau") - last(soft, "spring.tau")) > 1e-3
    assert d.items["spring"].values["c"] == C  # the diagram is not changed by a run's parameters


# ----- each element's equations -----------------------------------------------------------

def test_torque_on_inertia_and_flange_variables():
    d = chain(("tau.y", "torque.tau"), ("torque.flange", "body.flange_b"),
              blocks=[Constant("tau", 2.0, quantity=Torque), rot.Torque("torque"), rot.Inertia("body", J=0.5)])
    r = d.simulate(t_end=1.0, step=1e-3)
    assert last(r, "body.a") == pytest.approx(4.0, rel=1e-12)
    assert last(r, "body.w") == pytest.approx(4.0, rel=1e-12)
    assert last(r, "body.phi") == pytest.approx(2.0, rel=1e-12)  # RK4 is exact for a quadratic


def test_spring_damper_laws_and_fixed_offset():
    d = chain(("fixed.flange", "sd.flange_a"), ("sd.flange_b", "body.flange_a"), ("fixed.flange", "angle.flange"),
              blocks=[rot.Fixed("fixed", phi0=0.3), rot.SpringDamper("sd", c=50.0, d=2.0, phi_rel0=0.1),
                      rot.Inertia("body", J=0.2, phi_start=0.3), rot.AngleSensor("angle")])
    r = d.simulate(t_end=0.5, step=1e-4)
    rel, w_rel, tau = (np.ravel(r[f"sd.{k}"]) for k in ("phi_rel", "w_rel", "tau"))
    assert np.allclose(tau, 50.0 * (rel - 0.1) + 2.0 * w_rel, rtol=0, atol=1e-12)
    assert np.allclose(rel, np.ravel(r["body.phi"]) - 0.3, atol=1e-15)
    assert np.all(np.ravel(r["angle.phi"]) == 0.3)
    # the body settles toward the spring's rest position, phi0 + phi_rel0
    wn, zeta = math.sqrt(50.0 / 0.2), 2.0 / (2 * math.sqrt(50.0 * 0.2))
    t = r.time
    wd = wn * math.sqrt(1 - zeta ** 2)
    expected = 0.4 - 0.1 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(np.ravel(r["body.phi"]) - expected)) < 1e-9


def test_torque_sensor_reads_the_torque_through_a_rigid_cut():
    d = chain(("tau.y", "torque.tau"), ("torque.flange", "a.flange_b"), ("a.flange_b", "sensor.flange_a"),
              ("sensor.flange_b", "b.flange_a"),
              blocks=[Constant("tau", 3.0, quantity=Torque), rot.Torque("torque"), rot.Inertia("a", J=1.0),
                      rot.TorqueSensor("sensor"), rot.Inertia("b", J=2.0)])
    r = d.simulate(t_end=0.1, step=1e-3)
    # flange_a.tau, the cut torque on the sensor: what accelerates b (J2 * 1 rad/s2), positive from a to b
    assert last(r, "sensor.tau") == pytest.approx(2.0, rel=1e-12)
    assert np.max(np.abs(np.ravel(r["a.w"]) - np.ravel(r["b.w"]))) < 1e-14


def test_mass_length_and_translational_force():
    d = chain(("f.y", "force.f"), ("force.flange", "m.flange_a"), ("m.flange_b", "pos.flange"),
              blocks=[Constant("f", 4.0, quantity=Force), tr.Force("force"), tr.Mass("m", m=2.0, L=0.4, s_start=1.0),
                      tr.PositionSensor("pos")])
    r = d.simulate(t_end=1.0, step=1e-3)
    assert last(r, "m.s") == pytest.approx(1.0 + 0.5 * 2.0 * 1.0, rel=1e-12)
    assert last(r, "pos.s") == pytest.approx(last(r, "m.s") + 0.2, rel=1e-12)  # flange_b is L/2 ahead
    assert r.unit("m.v") == "m/s"


def test_speed_source_follows_its_filter():
    d = chain(("ref.y", "speed.w_ref"), ("speed.flange", "load.flange_a"),
              blocks=[Constant("ref", 3.0, quantity=AngularVelocity), rot.Speed("speed", f_crit=10.0),
                      rot.Inertia("load", J=1.0)])
    r = d.simulate(t_end=0.2, step=1e-4)
    expected = 3.0 * (1 - np.exp(-2 * np.pi * 10.0 * r.time))
    assert np.max(np.abs(np.ravel(r["load.w"]) - expected)) < 1e-9


def test_speed_feedback_through_a_sensor_is_no_algebraic_loop():
    """A controller reading a network speed and driving its torque: the network's states are read
    without feedthrough, so the loop is causal; w decays as exp(-k t / J)."""
    d = chain(("body.flange_b", "speed.flange"), ("speed.w", "k.u"), ("k.y", "torque.tau"),
              ("torque.flange", "body.flange_a"),
              blocks=[rot.Inertia("body", J=0.5, w_start=2.0), rot.SpeedSensor("speed"),
                      Gain("k", -1.5, quantity=AngularVelocity, out_quantity=Torque), rot.Torque("torque")])
    r = d.simulate(t_end=1.0, step=1e-4)
    assert last(r, "body.w") == pytest.approx(2.0 * math.exp(-1.5 / 0.5), rel=1e-9)


# ----- friction: exact stuck phases -------------------------------------------------------

def test_msl_friction_clutch_sticks_exactly_and_the_brake_holds():
    r = friction.build().simulate()
    mode, w_rel = np.ravel(r["clutch.mode"]), np.ravel(r["clutch.w_rel"])
    switches = [(int(a), int(b)) for a, b in zip(mode[:-1], mode[1:]) if a != b]
    assert (-1, 0) in switches and (0, -1) in switches  # slips, sticks and slips again
    held = (mode[1:] == 0) & (mode[:-1] == 0)  # inside a stuck phase (its first record is where it caught)
    assert held.sum() > 1000
    assert np.max(np.abs(w_rel[1:][held])) < 1e-12
    tau = np.ravel(r["clutch.tau"])
    assert np.all(np.abs(tau[1:][held]) <= 160.0 * 0.5 + 1e-9)  # within breakaway, peak * mu0 * fn
    assert np.all(np.abs(tau[mode == -1]) == pytest.approx(80.0))  # sliding: mu * fn
    brake_mode, t = np.ravel(r["brake.mode"]), r.time
    assert np.all(brake_mode[t < 0.5 - 1e-9] == 2)  # free before it is pressed
    stopped = np.flatnonzero(brake_mode == 0)
    assert len(stopped) and t[stopped[0]] < 1.0  # the brake stops the train
    assert np.max(np.abs(np.ravel(r["inertia1.w"])[stopped[0] + 1:])) < 1e-12


def test_msl_friction_energy_balance_closes_with_the_step():
    """Stored energy change = input work - friction and damper losses, away from the brake's
    step at 0.5 s (a jump the records' trapezoid cannot integrate): the residual falls ~h^2."""
    residuals = []
    for h in (2e-4, 1e-4):
        r = friction.build().simulate(step=h)
        g = {k: np.ravel(r[k]) for k in ("inertia1.w", "inertia2.w", "inertia3.w", "spring.phi_rel", "drive.y",
                                         "clutch.tau", "clutch.w_rel", "brake.tau", "brake.w", "spring.w_rel")}
        E = (0.5 * g["inertia1.w"] ** 2 + 0.025 * g["inertia2.w"] ** 2 + 0.5 * g["inertia3.w"] ** 2
             + 80.0 * g["spring.phi_rel"] ** 2)
        p_in = g["drive.y"] * g["inertia3.w"]
        p_loss = g["clutch.tau"] * g["clutch.w_rel"] + g["brake.tau"] * g["brake.w"] + g["spring.w_rel"] ** 2
        worst = 0.0
        for a, b in ((0.0, 0.45), (0.55, 3.0)):
            i, j = round(a / h), round(b / h)
            span = slice(i, j + 1)
            res = E[j] - E[i] - np.trapezoid(p_in[span], r.time[span]) + np.trapezoid(p_loss[span], r.time[span])
            worst = max(worst, abs(res))
        residuals.append(worst)
    assert residuals[1] < 1e-3 and residuals[1] < residuals[0] / 2.5  # of 9252 J stored at the start


def test_translational_brake_stops_a_mass_and_holds_it():
    d = chain(("m.flange_b", "brake.flange_a"), ("on.y", "brake.f_normalized"),
              blocks=[tr.Mass("m", m=2.0, v_start=1.0), tr.Brake("brake", fn_max=10.0, mu_pos=[[0.0, 0.4]]),
                      Constant("on", 1.0, quantity=Dimensionless)])
    r = d.simulate(t_end=1.0, step=1e-3)
    v, t = np.ravel(r["m.v"]), r.time
    sliding = t < 0.5 - 2e-3
    assert np.allclose(v[sliding], 1.0 - 2.0 * t[sliding], atol=1e-12)  # decelerated by mu fn / m = 2 m/s2
    assert np.all(np.abs(v[t > 0.5 + 2e-3]) < 1e-15)
    assert r.unit("brake.f") == "N"


def test_two_clutches_in_a_chain():
    """Friction elements coupled dynamically: a driven inertia, two clutches to two loads; each
    load is taken up and held once its clutch can carry what the motion needs."""
    d = chain(("drive.y", "torque.tau"), ("torque.flange", "a.flange_a"), ("a.flange_b", "c1.flange_a"),
              ("c1.flange_b", "b.flange_a"), ("b.flange_b", "c2.flange_a"), ("c2.flange_b", "c.flange_a"),
              ("on.y", "c1.f_normalized"), ("on.y", "c2.f_normalized"),
              blocks=[Constant("drive", 1.0, quantity=Torque), rot.Torque("torque"),
                      rot.Inertia("a", J=1.0, w_start=10.0),
                      rot.Clutch("c1", fn_max=20.0), rot.Inertia("b", J=1.0), rot.Clutch("c2", fn_max=10.0),
                      rot.Inertia("c", J=1.0), Constant("on", 1.0, quantity=Dimensionless)])
    r = d.simulate(t_end=3.0, step=1e-4)
    w = {k: np.ravel(r[f"{k}.w"]) for k in "abc"}
    assert np.max(np.abs(w["a"][-100:] - w["c"][-100:])) < 1e-12  # all three locked together at the end
    assert last(r, "a.w") == pytest.approx((10.0 + 1.0 * 3.0) / 3.0, rel=1e-6)  # momentum plus the drive's impulse
    assert set(np.unique(np.ravel(r["c1.mode"]))) >= {0.0, 1.0} or set(np.unique(np.ravel(r["c1.mode"]))) >= {0.0, -1.0}


# ----- structural errors ------------------------------------------------------------------

def test_two_speed_sources_on_one_node_are_refused():
    blocks = [Constant("r", 1.0, quantity=AngularVelocity), rot.Speed("s1"), rot.Speed("s2"), rot.Inertia("body")]
    d = chain(("r.y", "s1.w_ref"), ("r.y", "s2.w_ref"), ("s1.flange", "body.flange_a"), ("s2.flange", "body.flange_a"),
              blocks=blocks)
    with pytest.raises(ModelError, match=r"structurally singular network: s2 constrains .*already determined by s1"):
        d.simulate(t_end=0.1, step=1e-3)
    # on the body's two flanges: the body itself is then the constraint too many
    d = chain(("r.y", "s1.w_ref"), ("r.y", "s2.w_ref"), ("s1.flange", "body.flange_a"), ("s2.flange", "body.flange_b"),
              blocks=blocks)
    with pytest.raises(ModelError, match=r"singular network: body constrains .*already determined by s1, s2"):
        d.plan(1e-3)


def test_gear_between_two_fixed_points_is_refused():
    d = chain(("f1.flange", "gear.flange_a"), ("gear.flange_b", "f2.flange"),
              blocks=[rot.Fixed("f1"), rot.IdealGear("gear", ratio=2.0), rot.Fixed("f2")])
    with pytest.raises(ModelError, match=r"structurally singular network: (gear|f2) constrains"):
        d.plan(1e-3)


def test_flange_without_inertia_is_refused():
    d = chain(("body.flange_b", "spring.flange_a"), blocks=[rot.Inertia("body"), rot.Spring("spring")])
    with pytest.raises(ModelError, match=r"spring.flange_b move\(s\) with no inertia"):
        d.plan(1e-3)


def test_inconsistent_start_values_are_named():
    d = chain(("a.flange_b", "gear.flange_a"), ("gear.flange_b", "b.flange_a"),
              blocks=[rot.Inertia("a", w_start=1.0), rot.IdealGear("gear", ratio=2.0), rot.Inertia("b", w_start=1.0)])
    with pytest.raises(ModelError, match=r"start velocities of .*disagree"):
        d.simulate(t_end=0.1, step=1e-3)
    d.set("b.w_start", 0.5)  # a = 2 b: consistent
    r = d.simulate(t_end=0.1, step=1e-3)
    assert last(r, "a.w") == pytest.approx(1.0)


def test_connection_errors_name_both_ends():
    d = Diagram("bad")
    d.add(rot.Inertia("shaft"))
    d.add(tr.Mass("cart"))
    d.add(Constant("c", 1.0, quantity=Velocity))
    with pytest.raises(ModelError, match=r"shaft.flange_a \(rotational\) to cart.flange_a \(translational\)"):
        d.connect("shaft.flange_a", "cart.flange_a")
    with pytest.raises(ModelError, match=r"cannot connect c.y to shaft.flange_a: a flange connects only to a flange"):
        d.connect("c.y", "shaft.flange_a")
    with pytest.raises(ModelError, match=r"exact=True"):
        rot.Speed("s", exact=True)


def test_cli_refuses_a_singular_network_with_code_2_and_writes_nothing(tmp_path):
    from jointsim.cli import main
    model = tmp_path / "bad_net.py"
    model.write_text("from jointsim.components import rotational as rot\n"
                     "from jointsim.systems.diagram import Diagram\n"
                     "from jointsim.systems.run_config import RunConfig\n"
                     "def build():\n"
                     "    d = Diagram('bad')\n"
                     "    d.add(rot.Fixed('f1')); d.add(rot.IdealGear('gear', ratio=2.0)); d.add(rot.Fixed('f2'))\n"
                     "    d.connect('f1.flange', 'gear.flange_a'); d.connect('gear.flange_b', 'f2.flange')\n"
                     "    d.run = RunConfig(t_end=0.1, step=1e-3)\n"
                     "    return d\n")
    out = tmp_path / "out"
    assert main(["run", str(model), "--out", str(out)]) == 2
    assert not out.exists() or not any(p for p in out.iterdir() if not p.name.startswith("."))


# ----- engines and export -----------------------------------------------------------------

def test_engines_agree_on_the_friction_example():
    d = friction.build()
    compiled = d.simulate(t_end=1.0, engine="compiled")
    stepwise = d.simulate(t_end=1.0, engine="stepwise")
    for name in ("inertia1.w", "inertia3.w", "clutch.tau", "clutch.mode"):
        assert np.array_equal(np.ravel(compiled[name]), np.ravel(stepwise[name])), name


def test_exported_fmu_reproduces_the_run_in_fmpy(tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from jointsim.fmus.export import export_fmu
    d = first.build()
    path = export_fmu(d, tmp_path / "first.fmu", outputs=["inertia3.w", "damper.w_rel", "inertia1.a"])
    names = {v.name for v in fmpy.read_model_description(str(path)).modelVariables}
    assert {"spring.c", "inertia1.J", "idealGear.ratio"} <= names  # parameters by the elements' names
    res = fmpy.simulate_fmu(str(path), stop_time=1.0, step_size=1e-4, output_interval=1e-4)
    r = d.simulate()
    for name in ("inertia3.w", "damper.w_rel", "inertia1.a"):
        assert np.array_equal(res[name], np.ravel(r[name])[:len(res[name])]), name


# ----- where causal blocks meet a network: adaptors ----------------------------------------

def test_a_causal_spring_on_a_network_inertia_through_an_adaptor():
    """A causal law that takes phi, w and returns tau (a PD law as a 50 N.m/rad spring) acts on a
    network through a TorqueToAngleAdaptor: 0.5 kg.m2 swings at 10 rad/s; audited, the adaptor books
    the spring's work on the network, the energy its potential gave up."""
    from jointsim.components.basic import PDController
    d = chain(("body.flange_b", "k_in.flange"), ("k_in.phi", "k.phi"), ("k_in.w", "k.w"), ("k.tau", "k_in.tau"),
              blocks=[rot.Inertia("body", J=0.5, phi_start=0.1), rot.TorqueToAngleAdaptor("k_in", energy=True),
                      PDController("k", kp=50.0, kd=0.0)])
    r = d.simulate(t_end=1.0, step=1e-4)
    assert np.max(np.abs(np.ravel(r["body.phi"]) - 0.1 * np.cos(10.0 * r.time))) < 1e-9
    work = last(r, "k_in.work_coupling")
    assert work == pytest.approx(0.5 * 50.0 * (0.1 ** 2 - last(r, "body.phi") ** 2), abs=1e-6)


def test_a_causal_inertia_moves_a_network_spring_through_an_adaptor():
    """A causal body (it gives phi, w and takes tau: basic.Rotor) moves a node through an
    AngleToTorqueAdaptor; the network returns the spring's torque: momentum and energy of the two
    bodies are conserved."""
    from jointsim.components.basic import Rotor
    d = chain(("old.phi", "old_flange.phi"), ("old.w", "old_flange.w"), ("old_flange.tau", "old.tau"),
              ("old_flange.flange", "s.flange_a"), ("s.flange_b", "new.flange_a"),
              blocks=[Rotor("old", J=1.0, c=0.0, k=0.0), rot.AngleToTorqueAdaptor("old_flange"),
                      rot.Spring("s", c=100.0), rot.Inertia("new", J=1.0, w_start=1.0)])
    r = d.simulate(t_end=1.0, step=1e-4)
    w1, w2 = np.ravel(r["old.w"]), np.ravel(r["new.w"])
    energy = 0.5 * w1 ** 2 + 0.5 * w2 ** 2 + 50.0 * np.ravel(r["s.phi_rel"]) ** 2
    assert np.ptp(w1 + w2) < 1e-12 and np.ptp(energy) < 1e-9
    assert np.ptp(w1) > 0.9  # the momentum went across


def test_an_adaptor_cannot_move_a_network_inertia_rigidly():
    from jointsim.components.basic import Rotor
    d = chain(("old.phi", "old_flange.phi"), ("old.w", "old_flange.w"), ("old_flange.tau", "old.tau"),
              ("old_flange.flange", "new.flange_a"),
              blocks=[Rotor("old"), rot.AngleToTorqueAdaptor("old_flange"), rot.Inertia("new")])
    with pytest.raises(ModelError, match=r"the adaptor old_flange moves new rigidly.*Spring or Damper"):
        d.plan(1e-3)


def test_a_causal_flange_is_gone_a_flange_joins_only_flanges():
    """One way to connect physical things: a flange to a signal port is refused, naming both ends."""
    from jointsim.components.basic import Rotor
    d = chain(blocks=[Rotor("old"), rot.Inertia("new")])
    with pytest.raises(ModelError, match=r"cannot connect old.phi to new.flange_a: a flange connects only to a flange"):
        d.connect("old.phi", "new.flange_a")


def test_a_network_across_a_subsystem_boundary():
    """A drive subsystem exports its output flange; the load outside joins it: one network, its
    elements and parameters by their paths (sub/element), results and --set alike."""
    drive = Diagram("drive")
    for b in (Constant("cmd", 2.0, quantity=Torque), rot.Torque("motor"), rot.Inertia("rotor", J=0.1),
              rot.IdealGear("gear", ratio=4.0)):
        drive.add(b)
    drive.connect("cmd.y", "motor.tau")
    drive.connect("motor.flange", "rotor.flange_a")
    drive.connect("rotor.flange_b", "gear.flange_a")
    drive.export("out", "gear.flange_b")
    d = Diagram("machine")
    d.add(drive)
    d.add(rot.Inertia("load", J=1.0))
    d.add(rot.Damper("bearing", d=0.5))
    d.add(rot.Fixed("ground"))
    d.connect("drive.out", "load.flange_a")
    d.connect("load.flange_b", "bearing.flange_a")
    d.connect("bearing.flange_b", "ground.flange")
    r = d.simulate(t_end=2.0, step=1e-3, params={"drive/gear.ratio": 2.0})
    # one degree of freedom: (J_load + J_rotor ratio^2) dw/dt = ratio tau - d w
    J, tau, damp = 1.0 + 0.1 * 4.0, 2.0 * 2.0, 0.5
    expected = tau / damp * (1 - np.exp(-damp / J * r.time))
    assert np.max(np.abs(np.ravel(r["load.w"]) - expected)) < 1e-9
    assert np.allclose(np.ravel(r["drive/rotor.w"]), 2.0 * np.ravel(r["load.w"]), rtol=1e-12)


def test_a_speed_source_starting_at_speed_drives_an_inertia_that_starts_there_too():
    d = chain(("ref.y", "speed.w_ref"), ("speed.flange", "shaft.flange_a"),
              blocks=[Constant("ref", 10.0, quantity=AngularVelocity), rot.Speed("speed", w_start=10.0),
                      rot.Inertia("shaft", w_start=10.0)])
    r = d.simulate(t_end=0.1, step=1e-3)
    assert np.allclose(np.ravel(r["shaft.w"]), 10.0)
    d.set("shaft.w_start", 0.0)  # a constraint the start values do not keep: named
    with pytest.raises(ModelError, match=r"start velocities of shaft disagree"):
        d.simulate(t_end=0.1, step=1e-3)


def test_describe_lists_the_network_connections_and_its_degrees_of_freedom():
    from jointsim import catalogue
    text = catalogue.describe(first.build())
    assert "inertia1.flange_b -- idealGear.flange_a (rotational)" in text
    assert "acausal network of 8 elements, 2 degree(s) of freedom" in text
    assert "--set idealGear.ratio=10" in text
