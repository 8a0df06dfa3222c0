"""Friction fits on data with a known answer, and the measured-data reader."""

import json

import numpy as np
import pytest
from jointsim.analysis import friction_id as fid
from jointsim.components import params as param_sets
from jointsim.components.block import ModelError
from jointsim.components.physics import Stribeck, friction
from jointsim.systems.arm import flexible_joint

from jointsim.cli import main

V = np.deg2rad(fid.PAPER_VELOCITIES_DEG)
TRUE = {"a": 3.0, "b": 20.0, "c": 10.0, "d": 5.0}


def synthetic(seed, noise=0.02, sign=1.0):
    rng = np.random.default_rng(seed)
    v = sign * V
    T = friction.stribeck_curve(v, TRUE["a"] * sign, TRUE["b"] * sign, TRUE["c"], TRUE["d"] * sign)
    return v, T + noise * rng.standard_normal(v.size)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_stribeck_fit_recovers_known_parameters_within_standard_errors(seed):
    v, T = synthetic(seed)
    f = fid.fit(v, T, "stribeck", "positive")
    for k, true in TRUE.items():
        assert abs(f.params[k] - true) < 3.5 * f.stderr[k], (k, f.params[k], f.stderr[k])
    assert f.dof == 4 and f.n == 16
    assert f.rmse == pytest.approx(np.sqrt(f.sse / 12))


def test_negative_direction_keeps_the_papers_sign_convention():
    v, T = synthetic(9, sign=-1.0)
    f = fid.fit(v, T, "stribeck", "negative")
    assert f.params["b"] < 0 and f.params["a"] < 0 and f.params["d"] < 0
    assert f.params["b"] == pytest.approx(-20.0, rel=0.2)


def test_linear_models_are_exact_least_squares():
    v = np.linspace(0.01, 0.5, 16)
    T = 2.0 + 3.0 * v
    vis = fid.fit(v, T, "viscous", "positive")
    assert vis.params == pytest.approx({"c": 3.0, "d": 2.0}) and vis.sse < 1e-20
    cub = fid.fit(v, 1 + v - v**2 + 2 * v**3, "cubic", "positive")
    assert [cub.params[k] for k in ("k0", "k1", "k2", "k3")] == pytest.approx([1, 1, -1, 2])


def test_too_few_points_is_an_error():
    with pytest.raises(ModelError, match="4 velocities, the stribeck model needs at least 5"):
        fid.fit(V[:4], V[:4], "stribeck", "positive")


def write(path, text):
    path.write_text(text)
    return path


def csv_text(unit="rad/s", scale=1.0, joints=("1",)):
    lines = [f"joint,velocity[{unit}],torque[N.m]"]
    for j in joints:
        for sign in (1.0, -1.0):
            v, T = synthetic(int(j), sign=sign)
            lines += [f"{j},{float(vi) / scale!r},{float(Ti)!r}" for vi, Ti in zip(v, T)]
    return "\n".join(lines) + "\n"


def test_identify_cli_writes_the_documented_json(tmp_path, capsys):
    data = write(tmp_path / "m.csv", csv_text())
    out = tmp_path / "out"
    assert main(["identify", str(data), "--out", str(out)]) == 0
    doc = json.loads((out / "friction_fit.json").read_text())
    entry = doc["joints"]["1"]["positive"]["stribeck"]
    assert set(entry) >= {"params", "dof", "sse", "rmse"} and set(entry["params"]) == {"a", "b", "c", "d"}
    assert set(doc["joints"]["1"]) == {"positive", "negative"}
    assert set(doc["joints"]["1"]["negative"]) == set(fid.MODELS) >= {"viscous", "cubic", "stribeck"}
    assert (out / "friction_fit.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 1 | positive |" in (out / "friction_table.md").read_text()
    ext = doc["extrapolation_14_of_16"]["1"]["positive"]
    assert ext["cubic"]["max_divergence_nm"] > 0


def test_degrees_per_second_header_is_converted(tmp_path):
    a = fid.fit_all(fid.read_csv(write(tmp_path / "a.csv", csv_text())))
    b = fid.fit_all(fid.read_csv(write(tmp_path / "b.csv", csv_text("deg/s", np.pi / 180))))
    assert b["1"]["positive"]["stribeck"].params["c"] == pytest.approx(a["1"]["positive"]["stribeck"].params["c"])


@pytest.mark.parametrize("text, message", [
    ("velocity,torque\n0.1,abc\n", "line 2: torque 'abc' is not a number"),
    ("velocity,torque\n0.1,1\nnan,2\n", "line 3: velocity and torque must be finite"),
    ("velocity,torque\n0.0,1\n", "line 2: velocity 0.0 cannot be fitted"),
    ("velocity,torque,direction\n0.1,1,negative\n", "line 2: velocity 0.1 cannot be fitted in the negative"),
    ("velocity,torque,direction\n0.1,1,up\n", "line 2: direction 'up' must be positive or negative"),
    ("speed,torque\n0.1,1\n", "no 'velocity' column"),
    ("velocity[m/s],torque\n0.1,1\n", "unit [m/s] is not one of"),
    ("velocity,torque\n0.1,1,3\n", "line 2: 3 fields, expected 2"),
    ("velocity,torque\n0.1,1\n0.2,2\n0.3,3\n", "3 velocities, the cubic model needs at least 5"),
])
def test_bad_csv_rows_name_the_line_and_leave_nothing(tmp_path, capsys, text, message):
    data = write(tmp_path / "bad.csv", text)
    out = tmp_path / "out"
    assert main(["identify", str(data), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.csv" in err
    assert not out.exists()


def test_identified_stribeck_set_is_used_by_the_arm(tmp_path):
    points = fid.read_csv(write(tmp_path / "m.csv", csv_text(joints=("1", "2", "3", "4"))))
    fits = fid.fit_all(points)
    path = fid.write_stribeck_parameter_set(fits, "sooss_4dof", tmp_path / "identified.toml")
    data = param_sets.load(path)
    assert data["friction"]["model"] == "stribeck" and data["arm"]["mass_kg"][0] == pytest.approx(4.229)
    joint = flexible_joint("j", data, 2, motor="lag")
    hd = joint._leaf_block("friction")
    assert isinstance(hd.friction, Stribeck)
    assert hd.values["fr_pos"][2] == pytest.approx(fits["3"]["positive"]["stribeck"].params["c"])


def drive_curve(joint, sign=1.0):
    """Paper B friction of sooss_4dof joint ``joint`` (0-based) at the paper's 16 speeds."""
    import casadi as ca
    from jointsim.components.physics.friction import from_params

    data = param_sets.load("sooss_4dof")
    model = from_params(data["friction"], joint, 160.0)
    p = {prm.name: ca.DM(prm.default) for prm in model.parameters}
    ctx = {"tau": ca.DM(0.0), "theta": ca.DM(0.0)}
    return sign * V, np.array([float(model.kinetic(ca.DM(sign * v), p, ctx)) for v in V])


def test_a_stribeck_velocity_below_the_data_is_flagged_and_bounded():
    """Issue 15: joints 1-2 (v_s = 6.5 mrad/s, lowest speed 8.7 mrad/s) gave a + d = 116 N.m
    from a free fit; the bounded fit flags a and b and stays near the drive's 9 N.m breakaway."""
    v, T = drive_curve(0)
    f = fid.fit(v, T, "stribeck", "positive")
    assert set(f.unidentifiable) >= {"a", "b"} and "lowest measured speed" in f.unidentifiable["b"]
    assert f.velocity_range == pytest.approx((V[0], V[-1]))
    assert f.breakaway_nm < 9.0 and not f.plant_refusal()
    assert np.asarray(f.correlation).shape == (4, 4)
    clean = fid.fit(*synthetic(1), "stribeck", "positive")  # v_s = 50 mrad/s: inside the data
    assert clean.identifiable and clean.unidentifiable == {}


def test_a_fit_implying_a_huge_breakaway_is_refused_as_a_plant_model(tmp_path):
    v, T = drive_curve(0)
    f = fid.fit(v, T, "stribeck", "positive")
    bad = fid.Fit("stribeck", {"a": 1.6e5, "b": 620.0, "c": 12.0, "d": 6.0}, f.stderr, 4, f.sse, f.rmse, 16,
                  f.correlation, f.velocity_range, f.torque_max)
    assert "1.6e+05 N.m at the start of motion" in bad.plant_refusal()
    fits = {"1": {"positive": {"stribeck": bad}, "negative": {"stribeck": f}}}
    with pytest.raises(ModelError, match="not written.*joint 1 positive"):
        fid.write_stribeck_parameter_set(fits, "sooss_4dof", tmp_path / "p.toml")
    assert not (tmp_path / "p.toml").exists()


def test_identify_cli_says_in_one_line_per_joint_what_the_data_tell(tmp_path, capsys):
    lines = ["joint,velocity[rad/s],torque[N.m]"]
    for j, joint in (("1", 0), ("3", 2)):
        for sign in (1.0, -1.0):
            v, T = drive_curve(joint, sign)
            lines += [f"{j},{float(vi)!r},{float(Ti)!r}" for vi, Ti in zip(v, T)]
    data = write(tmp_path / "drive.csv", "\n".join(lines) + "\n")
    assert main(["identify", str(data), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    summary = [x for x in out.splitlines() if x.startswith("joint ") and " stribeck: " in x]
    assert len(summary) == 2 and all("not identifiable: b" in x and "valid 8.73..524 mrad/s" in x for x in summary)
    doc = json.loads((tmp_path / "o" / "friction_fit.json").read_text())
    entry = doc["joints"]["1"]["positive"]["stribeck"]
    assert entry["identifiable"] is False and "b" in entry["unidentifiable"]
    assert entry["valid_velocity_rad_per_s"] == pytest.approx([V[0], V[-1]])
    assert entry["plant_model_refused"] is None


class TanhCoulomb(friction.CurveFriction):
    """A law written only here: T = a tanh(v / b) + c v (smooth Coulomb + viscous)."""

    name = "tanh_test"
    coefficients = ("a", "b", "c")

    @staticmethod
    def curve(v, a, b, c):
        return a * np.tanh(v / b) + c * v

    def __init__(self, pos=(5.0, 0.02, 10.0), neg=(5.0, 0.02, 10.0)):
        super().__init__(pos, neg)


def test_every_plant_curve_law_is_fitted_with_the_plants_own_curve():
    """One definition per law (issue 16): the fit evaluates the class the plant uses."""
    laws = [m for m in friction.MODELS.values() if issubclass(m, friction.CurveFriction)]
    assert sorted(fid.MODELS) == sorted(m.name for m in laws)
    assert set(fid.PAPER_MODELS) <= set(fid.MODELS)
    for law in laws:
        assert fid.MODELS[law.name].f is law.curve


def test_a_new_curve_law_is_fitted_without_touching_the_fit(monkeypatch):
    monkeypatch.setitem(fid.MODELS, TanhCoulomb.name, fid._spec(TanhCoulomb))
    v = np.linspace(0.005, 0.5, 16)
    T = TanhCoulomb.curve(v, 6.0, 0.03, 12.0)
    f = fid.fit(v, T, "tanh_test", "positive")
    assert f.params == pytest.approx({"a": 6.0, "b": 0.03, "c": 12.0}, rel=1e-5)
    assert f.sse < 1e-12 and f.dof == 3


def test_a_csv_with_a_byte_order_mark_reads_and_huge_values_name_the_joint(tmp_path):
    """Issue 18: a UTF-8 BOM gave "no 'velocity' column"; values near the float limit gave 'SVD did not
    converge' naming neither file nor joint."""
    data = tmp_path / "bom.csv"
    data.write_text("\ufeff" + csv_text(), encoding="utf-8")
    assert len(fid.read_csv(data)) == 2 * len(V)
    huge = tmp_path / "huge.csv"
    rows = [line.split(",") for line in csv_text().splitlines()[1:]]
    body = "".join(f"{j},{v},{float(t) * 1e306!r}\n" for j, v, t in rows)
    huge.write_text("joint,velocity[rad/s],torque[N.m]\n" + body)
    with pytest.raises(ModelError, match="joint 1, (positive|negative) direction: the .* fit failed|must be finite"):
        fid.fit_all(fid.read_csv(huge))


def test_stribeck_intervals_hold_where_the_decay_spans_the_whole_range():
    """Paper A Tab. 2 joint 1 (b = 1.88 s/rad: exp(-b v) falls only to 0.37 over the 16 speeds): a, c and
    d trade against each other, so the Jacobian's standard errors understate them; the profiled 95 %
    intervals hold the drive's own coefficients in about 19 of 20 draws of the paper's scatter."""
    true = (-41.97, 1.88, 941.3, 62.72)
    held, jacobian = np.zeros(4), np.zeros(4)
    for seed in range(12):
        T = friction.stribeck_curve(V, *true) + np.random.default_rng(seed).normal(0.0, 0.5, V.size)
        f = fid.fit(V, T, "stribeck", "positive")
        for i, k in enumerate("abcd"):
            lo, hi = f.interval95[k]
            held[i] += lo <= true[i] <= hi
            jacobian[i] += abs(f.params[k] - true[i]) <= 2.179 * f.stderr[k]  # t(0.975, 12)
    assert np.all(held >= 11), held
    assert jacobian.min() < held.min(), (jacobian, held)  # what the profile adds


def test_a_fit_that_admits_no_decay_says_so_and_leaves_a_and_d_unbounded():
    T = 0.4 + 19.0 * V + np.random.default_rng(3).normal(0.0, 0.01, V.size)  # a straight line: no Stribeck term
    f = fid.fit(V, T, "stribeck", "positive")
    assert "b" in f.unidentifiable and f.interval95["b"][0] == 0.0  # no decay at all is admitted
    assert f.interval95["a"] == (-np.inf, np.inf) and "a" in f.unidentifiable
