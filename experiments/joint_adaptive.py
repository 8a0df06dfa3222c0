"""Paper B 6.2: one flexible joint (joint 2 of the arm, harmonic-drive friction with Stribeck
effect, load dependence and position ripple) tracks a variable-frequency sine in free space under
the controller of Eq. 12-19 with adaptive, fixed-parameter and no friction compensation. The true
friction differs from the controller's nominal model (Coulomb x1.5, viscous x1.3), as on a real
drive. Paper: tracking error 0.03 (adaptive), 0.05 (fixed), 0.20 rad (none); no stick-slip when
adaptive.

The controller is Eq. 19 as printed (no torque integral; the arm experiments add one). The paper
prints no gains; ours (GAINS) are chosen so that the uncompensated error is the paper's order: the
error of a drive held by friction is about breakaway / loop stiffness, and 0.20 rad for this drive's
12 N.m of Coulomb + Stribeck friction implies ~60 N.m/rad, so round gains give the link side
k_link lam = 60 N.m/rad and the motor side k lam_m = 90 N.m/rad (the paper's adaptive and fixed
figures were not used to choose them)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from jointsim.analysis.energy import audited, energy_balance, markdown_table
from jointsim.analysis.paper_table import PaperRow, compare, within
from jointsim.analysis.paper_table import markdown as paper_markdown
from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.block import ModelError, suggest
from jointsim.components.control.flexible_joint import AdaptiveJointController
from jointsim.components.physics.friction import PaperBFriction
from jointsim.components.physics.friction import from_params as friction_from_params
from jointsim.components.ports import Angle, AngularAcceleration, AngularVelocity
from jointsim.components.sources import ChirpTrajectory
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment, Option
from jointsim.systems.results import over, save_panels, write_experiment
from jointsim.systems.run_config import RunConfig

MODES = {"adaptive": 2.0, "fixed": 1.0, "none": 0.0}
REPORT = "joint_adaptive.md"
PAPER_ERROR_RAD = {"adaptive": 0.03, "fixed": 0.05, "none": 0.20}  # paper B 6.2
DEFAULTS = {"t_end": 20.0, "step": 50e-6, "output_step": 1e-3}
MAIN_SIGNALS = ["ref.y", "link.phi", "ctrl.F_hat", "ctrl.K_hat"]
JOINT = 1  # joint 2
TRUE_SCALE = {"a0": 1.5, "a2": 1.3}
GAINS = {"lam": 6.0, "k_link": 10.0, "lam_m": 6.0, "k": 15.0}  # 1/s, N.m.s/rad: see the module docstring


def build(mode: str = "adaptive", params: str = "sooss_4dof", motor: str = "lag", energy: bool = False,
          **overrides: Any) -> Diagram:

    if mode not in MODES:
        raise ModelError(f"unknown friction compensation mode '{mode}'{suggest(mode, list(MODES))}")
    data = param_sets.load(params)
    ratio = float(data["joint"]["gear_ratio"])
    nominal = friction_from_params(data["friction"], JOINT, ratio)
    assert isinstance(nominal, PaperBFriction)
    nom = {k: float(nominal.parameters[i].default) for i, k in enumerate(("a0", "a1", "a2", "H", "vs", "g1"))}
    true = PaperBFriction(a0=nom["a0"] * TRUE_SCALE["a0"], a1=nom["a1"], a2=nom["a2"] * TRUE_SCALE["a2"],
                          H=nom["H"], v_s=nom["vs"], g1=nom["g1"], ratio=ratio)
    B = float(np.atleast_1d(data["joint"]["motor_side_inertia_kgm2"])[JOINT])
    K = float(np.atleast_1d(data["joint"]["stiffness_Nm_per_rad"])[JOINT])
    d = Diagram("joint_adaptive")
    d.add(flexible_joint("joint", data, JOINT, motor, friction=true, energy=energy))
    d.add(rotational.Inertia("link", J=2.0, energy=energy))
    d.add(ChirpTrajectory("ref", quantity=Angle, rate=AngularVelocity, accel=AngularAcceleration,
                          amplitude=0.5, f0=0.05, f1=0.5, duration=DEFAULTS["t_end"]))
    d.add(AdaptiveJointController("ctrl", nominal, J_link=2.0, B=B, K=K, mode=MODES[mode],
                                  K_nominal=(nom["a0"], nom["a1"], nom["a2"], nom["H"]), **GAINS))
    for src, dst in (("link.phi", "q"), ("link.w", "dq"), ("joint.theta_meas", "theta"),
                     ("joint.dtheta", "dtheta"), ("joint.tau_meas", "tau"), ("ref.y", "q_d"), ("ref.dy", "dq_d"),
                     ("ref.ddy", "ddq_d")):
        d.connect(src, f"ctrl.{dst}")
    d.connect("ctrl.tau_m", "joint.tau_m")
    d.connect("joint.link", "link.flange_a")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    d.experiment = {"mode": mode, "true_K": (true.parameters[0].default, true.parameters[1].default,
                                            true.parameters[2].default, true.parameters[3].default)}
    return d


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    t = result.time
    q, qd = result["link.phi"], result["ref.y"]
    dq, dqd = result["link.w"], result["ref.dy"]
    late = t >= 2.0  # after the start transient
    err = q - qd
    moving = np.abs(dqd) > 0.05
    stuck = moving & (np.abs(dq) < 0.2 * np.abs(dqd))
    K_hat = result["ctrl.K_hat"]
    mode = diagram.experiment["mode"]
    stuck_fraction = over(late, stuck.astype(float))
    ctrl = result.block_values(diagram, "ctrl")  # the values this run used

    energy = {"energy_balance": energy_balance(result, diagram).as_json()} if audited(diagram) else {}
    return {**energy, "mode": mode, "tracking_error_max_rad": over(late, np.abs(err), np.max),
            "tracking_error_rms_rad": float(np.sqrt(over(late, err**2))),
            "paper_tracking_error_rad": PAPER_ERROR_RAD[mode],
            "stuck_fraction": stuck_fraction, "stick_slip": bool(stuck_fraction > 0.02),
            "K_hat_final": K_hat[-1].tolist(), "K_true": list(map(float, diagram.experiment["true_K"])),
            "K_hat_within_bounds": bool(np.all(K_hat >= np.asarray(ctrl["K_min"]) - 1e-12)
                                        and np.all(K_hat <= np.asarray(ctrl["K_max"])
                                                   + 1e-12))}


def paper_rows(rows: list[dict[str, Any]], diagram: Diagram) -> list[Any]:
    """Paper B 6.2's figures against the three runs, verdicts computed."""

    by = {m["mode"]: m for m in rows}
    ctrl = diagram._leaf_block("ctrl").values
    # N.m/rad: the static stiffness against friction of Eq. 19 (motor side) and of the VDC link side
    stiffness = float(ctrl["k"]) * float(ctrl["lam_m"]) + float(ctrl["k_link"]) * float(ctrl["lam"])
    static = float(sum(by["none"]["K_true"][:2]))  # a0 + a1: the drive's breakaway at zero load
    true, found = np.asarray(by["adaptive"]["K_true"]), np.asarray(by["adaptive"]["K_hat_final"])
    identified = (f"the adaptation identifies the simulated drive's friction (final a0 {found[0]:.3g} vs {true[0]:.3g} "
                  f"N.m, a2 {found[2]:.3g} vs {true[2]:.3g} N.m.s/rad, at most "
                  f"{np.max(np.abs(found - true)[:3] / np.abs(true[:3])):.0%} off): it has exactly the form of Eq. "
                  "14-16, so little is left to track; the paper's real drive leaves friction its model does not "
                  "capture, which a simulation of the model's own friction has not")
    out = []
    for mode in MODES:
        paper = PAPER_ERROR_RAD[mode]
        why = {"none": f"error ~ friction / loop stiffness: {stiffness:.3g} N.m/rad holds {static:.3g} N.m of "
                       f"breakaway to about {static / stiffness:.2g} rad against the paper's {paper} rad",
               "fixed": "the Coulomb and viscous levels the fixed parameters miss (x1.5, x1.3), over the loop "
                        "stiffness",
               "adaptive": identified}[mode]
        out.append(compare(f"max tracking error, {mode} [rad]", paper, by[mode]["tracking_error_max_rad"],
                           "within 2x of the paper", lambda p, o: 0.5 * p <= o <= 2 * p, "{:.3g}", reason=why))
    for a, b in (("fixed", "adaptive"), ("none", "adaptive")):
        paper = PAPER_ERROR_RAD[a] / PAPER_ERROR_RAD[b]
        ours = by[a]["tracking_error_max_rad"] / by[b]["tracking_error_max_rad"]
        out.append(compare(f"error ratio {a} / {b}", paper, ours, "within 2x of the paper's ratio",
                           lambda p, o: 0.5 * p <= o <= 2 * p, "{:.3g}",
                           reason=f"the adaptive run's error is the small one: {identified}"))
    order = all(by[x]["tracking_error_max_rad"] < by[y]["tracking_error_max_rad"]
                for x, y in (("adaptive", "fixed"), ("fixed", "none")))
    out.append(PaperRow("ordering adaptive < fixed < none", "yes", "yes" if order else "no", "same order", order))
    adaptive_slips = by["adaptive"]["stick_slip"]
    out.append(PaperRow("stick-slip with adaptive compensation", "none",
                        f"{by['adaptive']['stuck_fraction']:.1%} stuck", "< 2 % of the moving time stuck",
                        not adaptive_slips))
    others = [m for m in ("fixed", "none") if by[m]["stick_slip"]]
    out.append(compare("stick-slip without adaptation (implied by the paper)", 1.0, float(bool(others)),
                       "present in fixed or none", within(0.0), "{:.0f}",
                       reason=("no mode sticks here: the joint loop keeps the drive sliding through the "
                               "sine's reversals, so the phenomenon the adaptive law removes in the paper does "
                               "not occur in this simulation")))
    return out


def run_all(out: Path) -> list[dict[str, Any]]:
    """The three modes; metrics.json, joint_adaptive.md and joint_adaptive.png."""

    rows, traces = [], []
    for mode in MODES:
        d = build(mode, energy=True)
        r = d.simulate()
        m = metrics(r, d)
        rows.append(m)
        traces.append((mode, r.time, r["link.phi"] - r["ref.y"], r["ctrl.K_hat"]))
    lines = ["# Paper B 6.2: single joint, variable-frequency sine", "",
             "| mode | max error [rad] | rms [rad] | paper [rad] | stick-slip | final K_hat (a0, a1, a2, H) |",
             "|---|---|---|---|---|---|"]
    for m in rows:
        lines.append(f"| {m['mode']} | {m['tracking_error_max_rad']:.3g} | {m['tracking_error_rms_rad']:.3g} | "
                     f"{m['paper_tracking_error_rad']} | {'yes' if m['stick_slip'] else 'no'} "
                     f"({m['stuck_fraction'] * 100:.1f} % stuck) | "
                     + ", ".join(f"{v:.3g}" for v in m["K_hat_final"]) + " |")
    lines += ["", f"True friction (a0, a1, a2, H): {', '.join(f'{v:.3g}' for v in rows[0]['K_true'])}.",
              "", "![tracking error and estimates](joint_adaptive.png)", "",
              paper_markdown(paper_rows(rows, d), "Paper B 6.2 against these runs"),
              markdown_table([(m["mode"], m["energy_balance"]) for m in rows])]
    write_experiment(out, rows, REPORT, "\n".join(lines) + "\n")
    _plot(traces, out / "joint_adaptive.png")
    return rows


def _plot(traces: list[Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for mode, t, err, K in traces:
        ax[0].plot(t, err, lw=0.8, label=mode)
        if mode == "adaptive":
            for i, name in enumerate(("a0", "a1", "a2", "H")):
                ax[1].plot(t, K[:, i], lw=0.9, label=f"K_hat {name}")
    ax[0].set_ylabel("tracking error q - q_d [rad]")
    ax[1].set_ylabel("adaptive estimate")
    ax[1].set_xlabel("time [s]")
    save_panels(fig, ax, path)


EXPERIMENT = Experiment(
    "joint_adaptive", build, __doc__ or "", tuple(MAIN_SIGNALS), metrics, run_all=run_all, report=REPORT,
    options=(Option("--mode", "mode", "friction compensation of Eq. 19", tuple(MODES)),))
