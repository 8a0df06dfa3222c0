"""One typed description of a run (issue 30 item 1): RunConfig, taken by simulate, linearize, the
analysis, the export and the CLI, none of which changes the diagram to run it."""

from __future__ import annotations

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.systems.run_config import RunConfig


def test_a_run_config_refuses_what_no_run_can_take():
    for bad, message in (({"t_end": -1.0}, r"t_end must be a positive number of seconds, got -1.0"),
                         ({"step": 0}, r"step must be a positive"),
                         ({"method": "rk5"}, r"unknown integration method 'rk5'; expected rk4"),
                         ({"engine": "fast"}, r"unknown engine 'fast'; expected auto, compiled, stepwise")):
        with pytest.raises(ModelError, match=message):
            RunConfig(**bad)
    with pytest.raises(ModelError, match=r"unknown run setting\(s\) tend; a RunConfig has t_end, step"):
        RunConfig().updated(tend=1.0)


def test_updated_keeps_what_is_not_given_and_adds_params():
    base = RunConfig(t_end=2.0, step=1e-4, params={"pd.kp": 5.0})
    assert base.updated(step=None) is base
    new = base.updated(t_end=1.0, method="heun", params={"pd.kd": 0.1})
    assert (new.t_end, new.step, new.method) == (1.0, 1e-4, "heun")
    assert dict(new.params) == {"pd.kp": 5.0, "pd.kd": 0.1} and dict(base.params) == {"pd.kp": 5.0}
    assert new.updated(native=False).native is False  # False is a choice, not "not given"


def rotor():
    from jointsim.experiments import rotor_pd
    return rotor_pd.EXPERIMENT.build()


def test_the_diagrams_run_is_what_simulate_uses_and_a_config_overrides_it_without_changing_the_diagram():
    d = rotor()
    assert isinstance(d.run, RunConfig) and d.run.t_end == 2.0 and d.run.step == 1e-4
    kp = d._leaf_block("pd").values["kp"]
    plain = d.simulate(t_end=0.5)
    stiff = d.simulate(config=d.run.updated(t_end=0.5, params={"pd.kp": 4 * kp}))
    assert stiff.info["params"] == {"pd.kp": 4 * kp}
    assert plain.info["step"] == stiff.info["step"] == 1e-4
    assert not np.array_equal(plain["plant.phi"], stiff["plant.phi"])
    assert d._leaf_block("pd").values["kp"] == kp and d.simulate(t_end=0.5).info["params"] == {}


def test_linearize_takes_the_runs_step_and_params_without_changing_the_diagram():
    from jointsim.analysis.linearize import linearize

    d = rotor()
    kp = d._leaf_block("pd").values["kp"]
    base = linearize(d, kind="continuous")
    softer = linearize(d, kind="continuous", params={"pd.kp": kp / 4})
    assert d._leaf_block("pd").values["kp"] == kp
    assert not np.allclose(np.linalg.eigvals(base.A), np.linalg.eigvals(softer.A))
    discrete = linearize(d)
    assert discrete.dt == pytest.approx(d.plan(d.run.step).hyperperiod * d.run.step)  # the run's step, 0.1 ms


def test_an_old_style_scenario_dict_still_sets_the_run_and_says_so():
    d = rotor()
    with pytest.warns(DeprecationWarning, match=r"Diagram.scenario is Diagram.run"):
        d.scenario = {"t_end": 0.3, "step": 2e-4}
    assert (d.run.t_end, d.run.step) == (0.3, 2e-4)
    with pytest.raises(ModelError, match=r"unknown run setting\(s\) stop"), pytest.warns(DeprecationWarning):
        d.scenario = {"stop": 1.0}


def test_export_and_analyse_take_set_values_as_run_parameters_not_as_changes_to_the_diagram(tmp_path, capsys):
    """``jointsim export --set`` writes the value as the FMU's start value; ``analyse --set`` analyses
    with it; the built diagram keeps its own (nothing mutates a diagram to run it)."""
    import json

    import fmpy
    from jointsim.analysis import report
    from jointsim.experiments import rotor_pd
    from jointsim.fmus.export import export_fmu

    from jointsim.cli import main

    d = rotor()
    fmu = export_fmu(d, tmp_path / "kp5.fmu", params={"pd.kp": 5.0})
    starts = {v.name: v.start for v in fmpy.read_model_description(str(fmu)).modelVariables}
    assert float(starts["pd.kp"]) == 5.0 and d._leaf_block("pd").values["kp"] == 2.0
    base = report.analyse(rotor_pd.EXPERIMENT, d)["loops"]["position"]
    stiff = report.analyse(rotor_pd.EXPERIMENT, d, params={"pd.kp": 8.0})["loops"]["position"]
    assert stiff.crossover_hz > 1.2 * base.crossover_hz and d._leaf_block("pd").values["kp"] == 2.0
    assert main(["analyse", "rotor_pd", "--set", "pd.kp=8", "--out", str(tmp_path / "a")]) == 0
    doc = json.loads((tmp_path / "a" / "margins.json").read_text())
    assert doc["loops"]["position"]["crossover_hz"] == pytest.approx(stiff.crossover_hz, rel=1e-9)
    assert main(["export", "rotor_pd", "--set", "pd.kp=5", "--out", str(tmp_path / "cli.fmu")]) == 0
    starts = {v.name: v.start for v in fmpy.read_model_description(str(tmp_path / "cli.fmu")).modelVariables}
    assert float(starts["pd.kp"]) == 5.0
    capsys.readouterr()


def test_a_non_passive_band_is_traced_to_the_term_behind_it():
    """Issue 31 item 6, on a diagram the feature was not tuned for: a rotor whose speed is damped
    through two lags (kd w / (T s + 1)^2, a phase lag beyond 90 deg) is not passive above the lags'
    corner; switched off in
    turn as run parameters, the lagged damping is the term behind it, the spring is not, and the
    diagram keeps its values."""
    from jointsim.analysis.margins import passivity, passivity_terms
    from jointsim.components.basic import FirstOrderLag, Gain, Rotor, Sum
    from jointsim.components.ports import AngularVelocity, Torque
    from jointsim.components.sources import Constant
    from jointsim.systems.diagram import Diagram

    d = Diagram("lagged_damping")
    d.add(Rotor("plant", J=0.01, c=0.01, k=1.0))
    d.add(FirstOrderLag("lag", quantity=AngularVelocity, T=0.05))
    d.add(FirstOrderLag("lag2", quantity=AngularVelocity, T=0.05))
    d.add(Gain("kd", k=-2.0, quantity=AngularVelocity, out_quantity=Torque))
    d.add(Sum("sum", "++", Torque))
    d.add(Constant("push", 0.0, quantity=Torque))
    for a, b in (("plant.w", "lag.u"), ("lag.y", "lag2.u"), ("lag2.y", "kd.u"), ("kd.y", "sum.u2"),
                 ("push.y", "sum.u1"), ("sum.y", "plant.tau")):
        d.connect(a, b)
    d.run = RunConfig(step=1e-3)
    port = passivity(d, "sum.u1", "plant.w", lmi=False)
    assert not port.passive_frequency_test
    terms = passivity_terms(d, "sum.u1", "plant.w", {"the lagged damping": {"kd.k": 0.0},
                                                     "the spring": {"plant.k": 0.0}})
    assert [t.passive for t in terms] == [True, False]
    port.terms = terms
    assert port.behind().startswith("passive with the lagged damping switched off; still not passive without "
                                    "the spring")
    assert d._leaf_block("kd").values["k"] == -2.0


def test_a_parameter_taken_from_the_run_gets_its_step_unless_set():
    """Parameter(from_run="step"): a network's stick test h is the run's integration step."""
    from jointsim.components import rotational
    from jointsim.systems import Diagram
    from jointsim.systems.layout import RunLayout

    d = Diagram("h")
    d.add(rotational.Inertia("rotor", J=0.1))
    d.add(rotational.BearingFriction("bearing", tau_pos=((0.0, 1.0),)))
    d.connect("rotor.flange_b", "bearing.flange_a")
    layout = RunLayout(d.plan(2.5e-5))
    network = layout.plan.blocks["network"]
    h = layout.p["network"].start + network.model.p_layout.slices["h"].start
    assert layout.p0()[h] == 2.5e-5
    assert layout.p0({"network.h": 1e-3})[h] == 1e-3  # a value the user gives wins
