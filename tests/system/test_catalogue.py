"""The block catalogue (issue 19): generated from the code, so docs/blocks.md cannot drift, and the
commands a new user reaches for first."""

from pathlib import Path

import pytest

from jointsim import catalogue
from jointsim.cli import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "blocks.md"


def test_docs_blocks_md_is_the_current_catalogue():
    """Regenerate with: jointsim blocks --markdown > docs/blocks.md"""
    assert DOC.read_text().rstrip("\n") == catalogue.markdown(catalogue.entries()).rstrip("\n")


def test_every_block_is_in_the_catalogue_with_units():
    names = {e.name for e in catalogue.entries()}
    assert {"Rotor", "DriveFriction", "JointSpring", "AngleToTorqueAdaptor", "FBCSIC", "AdaptiveJointController",
            "Manipulator"} <= names
    rotor = catalogue.entry(catalogue.block_classes()["Rotor"])
    assert ("in", "tau", "Torque", "N.m") in rotor.ports
    assert {p.name: p.unit for p in rotor.parameters}["J"] == "kg.m2"


def test_blocks_and_describe_commands(capsys):
    assert main(["blocks", "JointSpring"]) == 0
    out = capsys.readouterr().out
    assert "flange flange_a" in out and "stiffness" in out and "(> 0)" in out
    assert main(["blocks", "JointSprng"]) == 2
    assert "did you mean 'JointSpring'" in capsys.readouterr().err
    assert main(["describe", "joint_torque"]) == 0
    out = capsys.readouterr().out
    assert "--set joint/spring.K=" in out and "[N.m/rad]" in out  # the names --set takes


def test_run_json_holds_what_is_needed_to_rerun(tmp_path, capsys):
    import json

    assert main(["run", "rotor_pd", "--t-end", "0.2", "--set", "pd.kp=3", "--method", "heun",
                 "--out", str(tmp_path / "r")]) == 0
    doc = json.loads((tmp_path / "r" / "run.json").read_text())
    assert doc["rerun"]["sets"] == ["pd.kp=3"] and doc["rerun"]["t_end"] == 0.2
    assert doc["rerun"]["command"][:3] == ["jointsim", "run", "rotor_pd"]  # through main(), not sys.argv
    assert doc["rerun"]["method"] == "heun" and doc["rerun"]["step"] == 1e-4
    assert {"jointsim", "numpy", "casadi", "fmpy", "python"} <= set(doc["versions"])


def test_a_diagram_draws_itself_expanded_or_collapsed(tmp_path):
    """Issue 19: a picture of every diagram (boxes, ports, arrows labelled with quantities, flanges)."""
    import warnings

    from jointsim.experiments import collision, joint_torque
    from jointsim.systems.drawing import layout

    d = joint_torque.build()
    d.draw(tmp_path / "joint.svg")
    text = (tmp_path / "joint.svg").read_text()
    assert "<svg" in text and "joint/spring" in text and "JointSpring" in text
    lay = layout(d)
    assert ("joint/hd", "joint/friction", "rotational", "flange") in lay["edges"]  # the joint's acausal chain
    assert lay["column"]["ctrl"] > lay["column"]["ref"]  # drawn along the signal flow
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        collapsed = layout(collision.build(), collapse=True)
    assert "joint1" in collapsed["nodes"] and "joint1/hd" not in collapsed["nodes"]
    assert d._repr_svg_().lstrip().startswith("<?xml")


def test_opened_loops_are_marked_and_subsystems_collapse_one_by_one(tmp_path):
    """The analysis report's picture: each loop's opening in red; collapse=True or only named subsystems."""
    import base64
    import re
    import warnings

    from jointsim.experiments import collision, rotor_pd
    from jointsim.systems.drawing import layout

    assert layout(rotor_pd.build(), opened={"plant.tau": "position"})["marks"] == {("pd", "plant"): "position"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = collision.build()
    opened = {spec["at"]: name for name, spec in collision.EXPERIMENT.loops.items()}
    marks = layout(c, collapse=True, opened=opened)["marks"]
    assert marks[("jc1", "joint1")] == "joint 1 torque" and len(marks) == 4
    some = layout(c, collapse={"joint1"}, opened=opened)
    assert "joint1" in some["nodes"] and "joint2/hd" in some["nodes"] and "joint1/hd" not in some["nodes"]
    assert main(["analyse", "rotor_pd", "--out", str(tmp_path / "a")]) == 0
    page = (tmp_path / "a" / "report.html").read_text()
    picture = base64.b64decode(re.search(r"data:image/svg\+xml;base64,([A-Za-z0-9+/=]+)", page).group(1)).decode()
    assert "opened: position" in picture and "#c0392b" in picture


def test_the_guide_example_runs_and_a_first_blocks_mistakes_are_explained():
    """docs/writing_a_block.md's block, and the two errors a first block typically hits."""
    import re

    import pytest
    from jointsim.components.block import Block, ModelError
    from jointsim.components.ports import AngularVelocity, Torque
    from jointsim.systems import Diagram

    guide = (DOC.parent / "writing_a_block.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", guide, re.S))
    exec(compile(code, "writing_a_block.md", "exec"), {})  # its own assert checks the saturation

    class IfBlock(Block):
        def declare(self):
            self.add_input("w", AngularVelocity, default=1.0)
            self.add_output("tau", Torque)

        def outputs(self, t, x, u, p):
            return {"tau": u["w"] if u["w"] > 0 else 0 * u["w"]}

    class Undeclared(IfBlock):
        def outputs(self, t, x, u, p):
            return {"tau": p["k"] * u["w"]}

    cases = ((IfBlock, r"used a Python if .* ca.if_else"), (Undeclared, r"parameter 'k', which it does not declare"))
    for cls, message in cases:
        d = Diagram("first")
        d.add(cls("b"))
        with pytest.raises(ModelError, match=message):
            d.simulate(t_end=0.01, step=1e-3)


def test_printing_a_result_or_margins_shows_figures_not_arrays():
    import warnings

    from jointsim.analysis import report
    from jointsim.experiments import rotor_pd
    from jointsim.experiments.registry import load

    r = rotor_pd.build().simulate(t_end=0.1)
    assert repr(r).startswith("Result(101 records, t = 0..0.1 s, signals: plant.phi [rad]") and "array" not in repr(r)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = report.analyse(load("rotor_pd"), rotor_pd.build())["loops"]["position"]
    assert repr(m).startswith("LoopMargins(plant.tau: GM inf, worst PM 51.") and "array" not in repr(m)


def test_the_report_folds_long_state_vectors_and_zooms_the_pole_map(tmp_path, capsys):
    from jointsim.analysis.report import _folded

    rows = _folded({"a.x": 1.0, **{f"pg.buffer[{i}]": float(i) for i in range(400)}})
    assert rows == [("a.x", "1"), ("pg.buffer[0..399]", "0, 1, 2, ... (400 entries, 0 to 399)")]
    assert main(["analyse", "rotor_pd", "--out", str(tmp_path / "a")]) == 0
    page = (tmp_path / "a" / "report.html").read_text()
    assert "<h2>summary</h2>" in page and page.index("<h2>summary</h2>") < page.index("loop at")
    assert "operating point (" in page and "max-width:100%" in page
    assert "<td>plant.w</td><td>0 rad/s</td>" in page and "<td>pd.held_output[0]</td><td>0 N.m</td>" in page
    units = _folded({"q[0]": 0.5, "q[1]": 1.0, "n": 3.0}, {"q[0]": "rad", "q[1]": "rad", "n": "1"})
    assert units == [("q[0]", "0.5 rad"), ("q[1]", "1 rad"), ("n", "3")]


def test_a_two_parameter_sweep_figure_maps_the_metric(tmp_path, monkeypatch):
    """A 2-D grid's figure showed the grid points only; now the metric colours them (and names itself)."""
    from jointsim.analysis import sweep as sw

    seen = {}
    real = sw.save_png

    def keep(fig, path):
        seen["labels"] = [a.get_ylabel() for a in fig.axes] + [a.get_title() for a in fig.axes]
        return real(fig, path)

    monkeypatch.setattr(sw, "save_png", keep)
    table = [{"run": i, "pd.kp": kp, "plant.J": J, "plant.phi.final": kp / J, "wall_s": 0.1, "error": ""}
             for i, (kp, J) in enumerate([(1, 0.01), (2, 0.01), (1, 0.02), (2, 0.02)])]
    sw.write_table(table, tmp_path, ["pd.kp", "plant.J"], "plant.phi.final")
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert "plant.phi.final" in seen["labels"] and "plant.J" in seen["labels"]


def test_the_impact_figure_marks_the_surface_and_clips_a_diverging_trace(tmp_path, monkeypatch):
    import numpy as np
    from jointsim.experiments import impact

    seen = {}
    real = impact.save_png

    def keep(fig, path):
        seen["titles"] = [a.get_title() for a in fig.axes] + [fig._suptitle.get_text()]
        seen["ylim"] = fig.axes[0].get_ylim()
        return real(fig, path)

    monkeypatch.setattr(impact, "save_png", keep)
    t = np.linspace(0, 1, 101)
    runs = [{"metrics": {"scheme": s, "friction_comp": fc, "stable": s != "pb-cs-ic"}, "time": t,
             "z": (0.3 - 0.002 * t) if s != "pb-cs-ic" else 0.3 + t, "force": 10 * t, "z_surface": 0.299}
            for s in ("fb-js-ic", "pb-cs-ic", "stiffness") for fc in (True, False)]
    impact.plot(runs, tmp_path / "impact.png")
    assert any("clipped: pb-cs-ic diverges" in s for s in seen["titles"]) and "paper A" in seen["titles"][-1]
    assert seen["ylim"][1] < 320  # the diverging metre does not flatten the millimetres of the others


def test_figures_are_drawn_from_an_envelope_that_keeps_spikes():
    import numpy as np
    from jointsim.analysis.run_files import envelope

    t = np.linspace(0, 1, 100_001)
    y = np.sin(50 * t)
    y[31_234] = 9.0  # one sample: a decimation by striding would drop it
    tt, yy = envelope(t, y)
    assert len(tt) == 2000 and yy.max() == 9.0 and np.all(np.diff(tt) >= 0)


def test_result_npz_says_which_leaf_each_subsystem_name_is(tmp_path):
    import numpy as np
    from jointsim.experiments import joint_torque

    joint_torque.build().simulate(t_end=0.01).write_npz(tmp_path / "r.npz")
    aliases = dict(a.split("=", 1) for a in np.load(tmp_path / "r.npz")["aliases"])
    assert aliases["joint.tau"] == "joint/spring.tau"


def test_every_summary_is_a_whole_sentence_and_every_module_imports():
    import importlib

    from jointsim import catalogue

    for e in catalogue.entries():
        assert e.summary.endswith((".", ")")) and not e.summary.endswith((" .", "Fig.", "Eq.", "Tab.")), e
        assert e.summary[:1].isalnum() or e.summary[:1] in "y(", e  # not a fragment of a parameter's text
        own = e.name.rsplit(".", 1)[-1]  # a name two modules use is listed by its module (rotational.Inertia)
        assert getattr(importlib.import_module(e.module), own).__name__ == own  # the path printed works
    assert catalogue.first_sentence("Half-space {x : (x - point) . normal >= 0} is free. More.") == \
        "Half-space {x : (x - point) . normal >= 0} is free."
    assert catalogue.first_sentence("FB-CS-IC (paper A Fig. 1): F_d from Eq. 1, F = J^-T tau. Then.") == \
        "FB-CS-IC (paper A Fig. 1): F_d from Eq. 1, F = J^-T tau."


def test_results_and_margins_show_themselves_in_a_notebook():
    from jointsim.analysis.margins import loop_margins
    from jointsim.experiments import rotor_pd

    d = rotor_pd.build()
    page = d.simulate(t_end=0.2)._repr_html_()
    assert "<table>" in page and "plant.phi" in page and "<td>rad</td>" in page and "records" in page
    assert "data:image/png;base64," in loop_margins(d, "plant.tau")._repr_html_()


def test_figure_axes_say_1_for_dimensionless_and_vectors_name_their_elements():
    from jointsim.analysis.run_files import element_labels

    assert element_labels("m", 3) == ["x", "y", "z"] and element_labels("N|N.m", 6)[3] == "mx"
    assert element_labels("m/s|rad/s", 6)[0] == "vx" and element_labels("1", 2) == ["[0]", "[1]"]


def test_set_names_show_the_unit_of_the_port_a_placeholder_stands_for(capsys):
    assert main(["describe", "rotor_pd"]) == 0
    out = capsys.readouterr().out
    assert "--set ref.after=1  [rad]" in out and "(of y)" not in out


def test_a_paper_row_that_is_not_reported_says_why_with_the_drift():
    from jointsim.experiments.collision import _unsettled

    m = {"checks": {"steady_force": {"drift_per_s": 0.171, "reason": "still drifting at the window's end"}}}
    assert _unsettled(m, "steady_force", "the table force did not settle") == \
        "the table force did not settle (drifting +0.171/s; still drifting at the window's end)"
    assert _unsettled({}, "steady_force", "x") == "x"


def test_a_run_without_named_signals_plots_what_its_controllers_measure_and_command():
    from jointsim.analysis.run_files import controlled_signals
    from jointsim.experiments import rotor_pd

    assert controlled_signals(rotor_pd.build()) == ["plant.phi", "plant.w", "ref.y", "pd.tau"]  # not the first four


def test_every_connection_of_a_diagram_is_in_its_svg_with_its_two_ends(tmp_path):
    """Signals read from a flange (a measured angle into a controller) were not drawn: the feedback
    loop looked open. Each connection carries its ends in a <title>, as graphviz writes edges."""
    import xml.etree.ElementTree as ET

    from jointsim.experiments import joint_adaptive, rotor_pd

    for d in (rotor_pd.build(), joint_adaptive.build()):
        d.draw(tmp_path / "d.svg")
        root = ET.parse(tmp_path / "d.svg").getroot()
        titles = "\n".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}title"))
        flat = d.flatten()
        for c in flat.connections:
            assert f"{c.src}.{c.src_port} -> {c.dst}.{c.dst_port}" in titles, (d.name, c)


def test_every_friction_law_is_listed_with_its_parameters():
    from jointsim.components.physics import friction

    from jointsim.catalogue import friction_laws

    laws = {e.name: e for e in friction_laws()}
    assert {"ViscousCoulomb", "Cubic", "Stribeck", "LuGre", "PaperBFriction"} <= set(laws)
    assert [p.name for p in laws["LuGre"].parameters] == [p.name for p in friction.LuGre().parameters]
    docs = (Path(__file__).resolve().parents[2] / "docs" / "blocks.md").read_text()
    assert "# Friction laws" in docs and "## LuGre" in docs and "| fr_sigma0 |" in docs


def test_a_large_diagram_folds_its_subsystems_and_expand_opens_one():
    import warnings

    from jointsim.components.block import ModelError
    from jointsim.experiments import collision
    from jointsim.systems.drawing import folding, layout

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = collision.build()
    assert folding(d, None) is True  # 47 blocks: each joint one box by default
    opened = layout(d, folding(d, None, expand={"joint1"}))
    assert "joint1/hd" in opened["nodes"] and opened["nodes"]["joint1/hd"]["type"] == "IdealGear"
    assert "joint2" in opened["nodes"] and opened["nodes"]["joint2"]["type"] == "subsystem"
    with pytest.raises(ModelError, match="expand names no subsystem 'joint9'"):
        d.draw(expand={"joint9"})


def test_the_layered_layout_orders_rows_to_cross_fewer_lines():
    from jointsim.systems.drawing import order_rows

    nodes = ["a1", "a2", "b1", "b2"]
    column = {"a1": 0, "a2": 0, "b1": 1, "b2": 1}
    edges = [("a1", "b2", "Torque", "signal"), ("a2", "b1", "Torque", "signal")]  # crossed as added
    row = order_rows(nodes, column, edges)
    assert row["b2"] < row["b1"] and row["a1"] < row["a2"]  # uncrossed


def test_graphviz_dot_lays_out_the_picture_where_installed_and_our_layers_otherwise(tmp_path, monkeypatch):
    """graphviz-pure (the test extra) gives `dot`; every connection stays titled in the SVG either way."""
    import xml.etree.ElementTree as ET

    from jointsim.components.block import ModelError
    from jointsim.experiments import joint_adaptive
    from jointsim.systems import drawing

    d = joint_adaptive.build()
    assert drawing.dot_program() is not None, "pip install graphviz-pure (in the test extra)"
    fig = d.draw(tmp_path / "dot.svg", layout_by="dot")
    assert fig._js_layout == "dot"
    lay = drawing.layout(d, True)
    pos, by, routes = drawing.positions(lay, "dot")
    assert by == "dot" and set(pos) == set(lay["nodes"])
    assert set(routes) == {(a, b, kind) for a, b, _label, kind in lay["edges"]}  # every line routed by dot
    assert len({round(x, 3) for x, _ in pos.values()}) >= 3  # laid out along the flow, not in one column
    titles = [t.text for t in ET.parse(tmp_path / "dot.svg").getroot().iter("{http://www.w3.org/2000/svg}title")]
    assert len(titles) >= len(lay["edges"])
    monkeypatch.setattr(drawing, "dot_program", lambda: None)
    assert d.draw(layout_by="auto")._js_layout == "layers"  # the pure-Python fallback
    with pytest.raises(ModelError, match="layout='dot' needs graphviz's dot"):
        d.draw(layout_by="dot")
    with pytest.raises(ModelError, match="layout 'spring' is not one of auto, dot, layers"):
        d.draw(layout_by="spring")
