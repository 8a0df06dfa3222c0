"""Paper A Section 3: the arm moves down in z onto a stiff aluminium surface under Cartesian
impedance control, commanded stiffness 5000, 5000, 500 N/m (x, y, z); each scheme with and
without friction compensation (Fig. 7, 8). The reference starts 3 cm above the surface and ends
``penetration`` below it, so an ideal impedance presses with K_z * penetration (less the
environment's own compliance).

Friction compensation uses a Stribeck model (paper A Eq. 6) identified on the rig's friction
without noise (``ideal_identification``), or the coefficients of a ``jointsim identify`` run.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.analysis.energy import audited, energy_balance, markdown_table
from jointsim.analysis.friction_id import PAPER_VELOCITIES_DEG, fit
from jointsim.analysis.linearize import OperatingPoint, linearize
from jointsim.analysis.margins import loop_margins, passivity
from jointsim.analysis.paper_table import PaperRow
from jointsim.analysis.paper_table import markdown as paper_markdown
from jointsim.analysis.steady import steady_state
from jointsim.components import params as param_sets
from jointsim.components.basic import Demux, Mux, Sum
from jointsim.components.block import Block, ModelError, suggest
from jointsim.components.control import JointTorquePD
from jointsim.components.control.impedance import (
    FBCSIC,
    FBJSIC,
    PBCSIC,
    PBJSIC,
    FrictionCompensation,
    GravityCompensation,
    StiffnessControl,
    TaskPosition,
    TaskVelocity,
)
from jointsim.components.physics import ContactPlane, FrictionModel
from jointsim.components.physics.friction import from_params
from jointsim.components.ports import Angle, AngularVelocity, Torque
from jointsim.components.sources import VectorRamp
from jointsim.systems.arm import flexible_arm
from jointsim.systems.diagram import Diagram
from jointsim.systems.errors import SimulationError
from jointsim.systems.experiment import Experiment, Option
from jointsim.systems.results import atomic_write, save_png, write_experiment, write_json
from jointsim.systems.run_config import RunConfig

REPORT = "impact.md"
SCHEMES = {"fb-cs-ic": FBCSIC, "fb-js-ic": FBJSIC, "pb-cs-ic": PBCSIC, "pb-js-ic": PBJSIC,
           "stiffness": StiffnessControl}
DEFAULTS = {"t_end": 3.0, "step": 50e-6, "output_step": 1e-3}  # 3 s: a scheme stuck at 2 s is judged settled
MAIN_SIGNALS = ["arm.tool_pos", "surface.force_n", "ref.y"]
Q0 = (0.0, -0.8, 1.6, -0.8)  # tool about 0.86 m out, 5 cm above the base plane
GAP = 0.03  # m, tool above the surface at the start
SPEED = 0.05  # m/s, approach speed of the reference
T_MOVE = 0.2  # s, the reference starts moving


Coefficients = tuple[tuple[tuple[float, ...], ...], tuple[tuple[float, ...], ...], tuple[float, ...]]


@functools.lru_cache(maxsize=8)
def ideal_identification(params: str) -> Coefficients:
    """Stribeck coefficients (a, b, c, d) per joint and direction, fitted (analysis.friction_id)
    to the drive friction of ``params`` sampled at the paper's 16 velocities, without noise, and
    the lowest identified speed per joint (the compensation holds the model below it)."""
    import casadi as ca

    data = param_sets.load(params)
    ratio = float(data["joint"]["gear_ratio"])
    pos, neg, v_min = [], [], []
    v = np.deg2rad(np.array(PAPER_VELOCITIES_DEG))
    for j in range(len(np.atleast_1d(data["joint"]["motor_side_inertia_kgm2"]))):
        model = from_params(data.get("friction", {"model": "none"}), j, ratio)
        p = {prm.name: ca.DM(prm.default) for prm in model.parameters}
        ctx = {"tau": ca.DM(0.0), "theta": ca.DM(0.0)}
        lowest = []
        for sign, out, direction in ((1.0, pos, "positive"), (-1.0, neg, "negative")):
            T = np.array([float(model.kinetic(ca.DM(sign * vi), p, ctx)) for vi in v])
            f = fit(sign * v, T, "stribeck", direction)
            out.append(tuple(f.params[k] for k in "abcd"))
            lowest.append(f.velocity_range[0])
        v_min.append(max(lowest))
    return tuple(pos), tuple(neg), tuple(v_min)


def coefficients_from_fit(path: str | Path) -> Coefficients:
    """Stribeck coefficients of joints 1..4 and their lowest identified speeds from a
    ``jointsim identify`` friction_fit.json."""
    doc = json.loads(Path(path).read_text())
    try:
        rows = [(doc["joints"][str(j)]["positive"]["stribeck"], doc["joints"][str(j)]["negative"]["stribeck"])
                for j in range(1, 5)]
    except KeyError as exc:
        raise ModelError(f"friction fit {path}: no Stribeck fit for {exc.args[0]}") from None
    try:
        v_min = tuple(max(p["valid_velocity_rad_per_s"][0], n["valid_velocity_rad_per_s"][0]) for p, n in rows)
    except KeyError:
        raise ModelError(f"friction fit {path}: no valid_velocity_rad_per_s (written before jointsim knew the "
                         "fit's range): run jointsim identify again") from None
    return (tuple(tuple(p["params"][k] for k in "abcd") for p, _ in rows),
            tuple(tuple(n["params"][k] for k in "abcd") for _, n in rows), v_min)


def build(scheme: str = "fb-js-ic", friction_comp: bool = True, params: str = "sooss_4dof", motor: str = "lag",
          penetration: float = 0.02, surface_k: float = 1.0e6, surface_c: float = 100.0,
          friction_fit: str | None = None, contact: bool = True, joint_friction: bool = True,
          energy: bool = False, **overrides: Any) -> Diagram:
    """The impact experiment for one scheme; ``friction_comp`` switches the compensation only
    (same gains either way, as the paper requires). ``contact=False`` removes the surface (free
    space); ``joint_friction=False`` makes the drives frictionless (physics checks); ``energy``
    audits the arm for an energy balance (analysis.energy)."""
    if scheme not in SCHEMES:
        raise ModelError(f"unknown scheme '{scheme}'{suggest(scheme, list(SCHEMES))}")
    probe = flexible_arm(params, motor, q0=Q0)._leaf_block("arm").arm
    x0 = probe.task(np.array(Q0))
    z_surface = x0[2] - GAP
    surface = ContactPlane("surface", point=(0.0, 0.0, z_surface), normal=(0.0, 0.0, 1.0), k=surface_k,
                           c=surface_c)  # aluminium-like: stiff and lightly damped

    d = flexible_arm(params, motor, name="impact", q0=Q0, environment=[surface] if contact else [],
                     friction=None if joint_friction else FrictionModel(), energy=energy)
    arm = d._leaf_block("arm").arm
    end = x0 - np.array([0.0, 0.0, GAP + penetration, 0.0])
    d.add(VectorRamp("ref", x0, end, t_start=T_MOVE, duration=(GAP + penetration) / SPEED,
                     quantity=TaskPosition, rate_quantity=TaskVelocity))
    pos, neg, v_min = coefficients_from_fit(friction_fit) if friction_fit else ideal_identification(params)
    fcomp = FrictionCompensation("fcomp", 4, pos, neg, v_min, enabled=1.0 if friction_comp else 0.0)
    cls = SCHEMES[scheme]
    names = {p.name for p in cls.parameters}
    kw: dict[str, Any] = {"q0": Q0} if "q0" in names else {}
    if "K_joint" in names:
        kw["K_joint"] = tuple(np.atleast_1d(param_sets.load(params)["joint"]["stiffness_Nm_per_rad"]).tolist())
    control_with_scheme(d, arm, cls("ctrl", arm, **kw), fcomp, torque_loops=scheme == "fb-js-ic")
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    d.experiment = {"scheme": scheme, "friction_comp": friction_comp, "penetration": penetration,
                    "surface_k": surface_k, "z_surface": z_surface, "x0": x0.tolist(), "z_ref_end": float(end[2])}
    return d


def control_with_scheme(d: Diagram, arm: Any, ctrl: Block, fcomp: FrictionCompensation | None = None,
                        torque_loops: bool = False, reference: str = "ref") -> None:
    """Close paper A's loops on a flexible arm ``d`` (systems.arm.flexible_arm, any number of joints):
    the task controller ``ctrl`` (one of SCHEMES) reads the link encoders, link speeds, joint torque
    sensors, motor-side angles and speeds, gravity compensation and ``reference``'s y, dy;
    ``fcomp``'s torque is added to each motor command; ``torque_loops`` puts a joint torque PD per
    joint (FB-JS-IC, Fig. 2) between the controller's tau_d and the motor."""
    n = arm.n
    d.add(Mux("tau_meas", n, Torque))
    d.add(Mux("dtheta", n, AngularVelocity))
    d.add(Mux("theta", n, Angle))
    for i in range(n):
        d.connect(f"joint{i + 1}.tau_meas", f"tau_meas.u{i + 1}")
        d.connect(f"joint{i + 1}.dtheta", f"dtheta.u{i + 1}")
        d.connect(f"joint{i + 1}.theta_meas", f"theta.u{i + 1}")
    d.add(GravityCompensation("gravity", arm))
    d.connect("enc_q.phi_meas", "gravity.q")
    if fcomp is not None:
        d.add(fcomp)
        d.connect("dtheta.y", f"{fcomp.name}.dtheta")
    d.add(ctrl)
    for src, dst in (("enc_q.phi_meas", "q"), ("arm.dq", "dq"), ("tau_meas.y", "tau_meas"), ("gravity.tau_g", "tau_g"),
                     (f"{reference}.y", "x_ref"), (f"{reference}.dy", "dx_ref"), ("theta.y", "theta"),
                     ("dtheta.y", "dtheta")):
        d.connect(src, f"{ctrl.name}.{dst}")
    if fcomp is not None:
        d.add(Demux("fc", n, Torque))
        d.connect(f"{fcomp.name}.tau_fc", "fc.u")
    d.add(Demux("cmd", n, Torque))
    d.connect(f"{ctrl.name}.tau", "cmd.u")
    for i in range(n):
        motor = f"joint{i + 1}.tau_m"
        if fcomp is not None:
            d.add(Sum(f"motor{i + 1}", "++", Torque))
            d.connect(f"fc.y{i + 1}", f"motor{i + 1}.u2")
            d.connect(f"motor{i + 1}.y", motor)
            motor = f"motor{i + 1}.u1"
        if torque_loops:  # joint torque loops at 20 kHz track tau_d = J^T F_d + g
            d.add(JointTorquePD(f"tq{i + 1}"))
            d.connect(f"cmd.y{i + 1}", f"tq{i + 1}.tau_d")
            d.connect(f"joint{i + 1}.tau_meas", f"tq{i + 1}.tau")
            d.connect(f"tq{i + 1}.tau_m", motor)
        else:
            d.connect(f"cmd.y{i + 1}", motor)


FORCE_BAND_REL, FORCE_BAND_ABS = 0.05, 0.2  # a settled force stays within 5 % (at least 0.2 N) of its level
SETTLE_WINDOW = 0.5  # s it must stay there, before the end of the run
RIPPLE_FRACTION = 0.1  # stable: peak-to-peak ripple of the settled force below this fraction of it


def stiction_band_n(result: Any, diagram: Diagram) -> float:
    """The z force error the drives' stiction can hold at the run's final pose [N]: a stuck drive
    i stays stuck while its applied torque is below breakaway F_s,i, i.e. while its joint torque error
    is below F_s,i / g_i (g_i: torque error to applied torque; 1 + kp of FB-JS-IC's torque loop, 1
    for the schemes that command the motor directly); mapped to the tool by the z row of J^-T."""
    import casadi as ca

    arm = diagram._leaf_block("arm").arm
    q = result["arm.q"][-1]
    Jinv_T = np.linalg.inv(arm.task_jacobian(q)).T
    bands = []
    for i in range(arm.n):
        law = diagram._leaf_block(f"joint{i + 1}/friction").friction
        values = result.block_values(diagram, f"joint{i + 1}/friction")
        p = {k: ca.DM(v) for k, v in values.items()}
        tau = float(result["tau_meas.y"][-1, i])
        ratio = float(result.block_values(diagram, f"joint{i + 1}/hd")["ratio"])
        period = 2 * np.pi / ratio / 2  # the ripple's shortest period (two per turn)
        breakaway = max(float(law.breakaway(sgn, p, {"tau": ca.DM(tau), "theta": ca.DM(th)}))
                        for sgn in (1, -1) for th in np.linspace(0, period, 16))
        gain = 1.0
        if f"tq{i + 1}" in diagram.items:
            tq = result.block_values(diagram, f"tq{i + 1}")
            gain = (1 + float(tq["kp"])) * float(tq["k_loop"])
        bands.append(breakaway / gain)
    return float(np.abs(Jinv_T[2]) @ np.array(bands))


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """Stability and contact figures of one run (SI units). The steady force is reported only when
    the force settles (analysis.steady): inside +-5 % (0.2 N) of its level for the last 0.5 s with no
    trend; otherwise ``force_settled`` is false, ``steady_force_n`` NaN, with the drift and why."""

    exp = diagram.experiment
    K = np.asarray(result.block_values(diagram, "ctrl")["K"])
    kz = float(K[2, 2])
    t = result.time
    z = result["arm.tool_pos"][:, 2]
    F = result["surface.force_n"] if "surface.force_n" in result else np.zeros_like(t)
    finite = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(F)))
    contact = F > 0.1
    first = int(np.argmax(contact)) if contact.any() else None
    bounces = int(np.sum(contact[:-1] & ~contact[1:])) if contact.any() else 0
    expected = kz * exp["penetration"] / (1 + kz / exp["surface_k"])
    start = float(t[first]) if first is not None else float(t[-1])
    force = steady_state(t, F, start, rel_band=FORCE_BAND_REL, abs_band=FORCE_BAND_ABS, min_window=SETTLE_WINDOW)
    steady = force.value
    peak = float(np.max(F)) if finite else float("nan")
    tail = t >= t[-1] - SETTLE_WINDOW
    contact_kept = bool(contact[tail].all())
    slip = slip_after_hold(result, diagram, float(t[-1]) - SETTLE_WINDOW) if finite and first is not None else None
    verdict, why = run_verdict(finite, contact_kept, force, int(np.sum(contact[tail][:-1] & ~contact[tail][1:])), slip)
    stable = verdict == "stable"
    z_ref = result["ref.y"][:, 2]
    approach = (t > T_MOVE) & (t < (t[first] if first is not None else t[-1]))
    track = float(np.sqrt(np.mean((z[approach] - z_ref[approach]) ** 2))) if approach.any() else float("nan")
    impedance_error = float(np.mean(z[tail]) - (exp["z_ref_end"] + steady / kz)) if finite else float("nan")
    band = stiction_band_n(result, diagram) if finite and contact_kept else float("nan")
    reached = float(T_MOVE + GAP / SPEED)  # the reference reaches the surface
    return {"scheme": exp["scheme"], "friction_comp": exp["friction_comp"], "stable": bool(stable),
            "verdict": verdict, "verdict_reason": why,
            "steady_force_n": steady, "force_settled": force.settled, "force": force.as_json(),
            "final_force_n": force.last, "force_drift_n_per_s": force.drift_per_s,
            "expected_force_n": float(expected), "force_error_n": steady - expected,
            "stiction_band_n": band, "within_stiction_band": bool(abs(steady - expected) <= band),
            "peak_force_n": peak,
            "force_overshoot": float((peak - steady) / steady) if steady > 0 else float("nan"),
            "settling_time_s": force.since_s - start if force.settled else float("nan"),
            "steady_position_error_m": impedance_error,
            "approach_tracking_rms_m": track, "contact_losses": bounces, "final_force_ripple_n": force.ripple,
            "contact_at_end": contact_kept, "stiffness_z": kz, "reference_penetration_m": exp["penetration"],
            "surface_stiffness_n_per_m": exp["surface_k"], "diverged": not finite,
            "first_contact_s": start if first is not None else float("nan"), "reference_at_surface_s": reached,
            **_energy(result, diagram)}


HELD = 0.2  # s: the drives all stuck this long before one breaks away is a stick-slip slip


def slip_after_hold(result: Any, diagram: Diagram, after: float) -> dict[str, float] | None:
    """The last time after ``after`` that every drive had been stuck for HELD s or more and one broke
    away, with the force before and after it and when the drives all stuck again (NaN: not yet); None
    when there is none. What a force integrator hunting against stiction does."""
    t = result.time
    joints = [p.split("/")[0] for p in diagram.flatten().blocks if p.endswith("/friction")]
    if not joints:
        return None
    stuck = np.all([result[f"{j}/friction.mode"] == 0 for j in joints], axis=0)
    breaks = np.flatnonzero(stuck[:-1] & ~stuck[1:]) + 1
    held = [i for i in breaks if t[i] > after and t[i] - t[max(np.flatnonzero(~stuck[:i]), default=0)] >= HELD]
    if not held:
        return None
    i = held[-1]
    again = np.flatnonzero(stuck[i:])
    F = result["surface.force_n"]
    end = i + int(again[0]) if again.size else len(t) - 1
    return {"t_break_s": float(t[i]), "t_stuck_again_s": float(t[end]) if again.size else float("nan"),
            "force_before_n": float(F[i - 1]), "force_after_n": float(F[end]), "stuck_at_end": bool(stuck[-1])}


def run_verdict(finite: bool, contact_kept: bool, force: Any, losses: int,
                slip: dict[str, float] | None = None) -> tuple[str, str]:
    """One run's verdict, with what says so: 'unstable' (diverged, or a sustained oscillation: contact
    lost at the end, or a ripple above RIPPLE_FRACTION of the force), 'stick-slip' (that ripple comes
    from a drive breaking away after the drives were all held, and they hold again at the end: the
    force hunts against stiction, a longer run shows the next slip), 'not settled' (bounded and in
    contact, but still drifting when the run ends: a longer run decides), 'stable' (settled, small ripple)."""
    if not finite:
        return "unstable", "diverged (NaN or unbounded)"
    level = abs(force.value) if force.settled else abs(force.last)
    rippled = not contact_kept or force.ripple > RIPPLE_FRACTION * max(level, FORCE_BAND_ABS)
    if slip and slip["stuck_at_end"] and (rippled or not force.settled):
        return "stick-slip", (f"the drives held, one broke away at t = {slip['t_break_s']:.3g} s and they held again "
                              f"at {slip['t_stuck_again_s']:.3g} s, the force going {slip['force_before_n']:.3g} -> "
                              f"{slip['force_after_n']:.3g} N (ripple {force.ripple:.3g} N as it rang down): the force "
                              "hunts against stiction, each slip after the integrator has wound up")
    if rippled:
        return "unstable", (f"sustained oscillation: force ripple {force.ripple:.3g} N over the last {SETTLE_WINDOW} s"
                            + (f", contact lost {losses} time(s) there" if losses else "")
                            + ("" if contact_kept else ", not in contact at the end"))
    if not force.settled:
        return "not settled", (f"still drifting {force.drift_per_s:+.3g} N/s when the run ends (ripple "
                               f"{force.ripple:.3g} N): bounded, but not settled within the run; a longer run "
                               "(--t-end) decides")
    return "stable", f"settled at {force.value:.3g} N, ripple {force.ripple:.3g} N"


def _energy(result: Any, diagram: Diagram) -> dict[str, Any]:
    return {"energy_balance": energy_balance(result, diagram).as_json()} if audited(diagram) else {}


def run(scheme: str, friction_comp: bool, t_end: float | None = None, **kw: Any,
        ) -> tuple[dict[str, Any], Any, Diagram]:
    """One run: (metrics, result, diagram); a divergence is a run that is not stable."""

    d = build(scheme, friction_comp, **kw)
    try:
        r = d.simulate(t_end=t_end)
    except SimulationError as exc:
        r = exc.result
        if r is None or len(r.time) < 2:
            raise
    m = metrics(r, d)
    if r.partial:
        m.update(stable=False, diverged=True, stopped=str(r.info.get("stopped", "")), diverged_at_s=float(r.time[-1]),
                 verdict="unstable", verdict_reason=f"diverged at t = {float(r.time[-1]):.4g} s")
    return m, r, d


def run_all(out: Path, schemes: tuple[str, ...] = tuple(SCHEMES), **kw: Any) -> list[dict[str, Any]]:
    """The full matrix: every scheme with and without friction compensation; writes
    metrics.json (all runs), impact.md (table and the paper's conclusions checked) and
    impact_z_force.png (Fig. 7/8 style)."""

    runs = []
    for scheme in schemes:
        for fc in (True, False):
            m, r, d = run(scheme, fc, energy=True, **kw)
            runs.append({"metrics": m, "time": r.time, "z": r["arm.tool_pos"][:, 2],
                         "force": r["surface.force_n"], "z_surface": d.experiment["z_surface"]})
    table = [x["metrics"] for x in runs]
    write_experiment(out, table, REPORT, markdown(table))
    plot(runs, out / "impact_z_force.png")
    return table


def _by(table: list[dict[str, Any]], scheme: str, fc: bool) -> dict[str, Any]:
    return next(m for m in table if m["scheme"] == scheme and m["friction_comp"] == fc)


def conclusions(table: list[dict[str, Any]]) -> list[tuple[str, bool, str]]:
    """Paper A's four conclusions (DIGEST), each (claim, agrees, the numbers that say so). A claim
    that names a run that did not settle is not decided by these runs: it does not agree, and its
    numbers say which run and why."""
    def m(s: str, fc: bool) -> dict[str, Any]:
        return _by(table, s, fc)

    def is_(s: str, fc: bool, verdict: str) -> bool:
        return m(s, fc)["verdict"] == verdict

    def st(s: str, fc: bool) -> str:
        x = m(s, fc)
        return (f"{s} {'with' if fc else 'without'} FC: {x['verdict']}, "
                f"{force_text(x)}, impedance error {x['steady_position_error_m'] * 1e3:.3g} mm, "
                f"tracking {x['approach_tracking_rms_m'] * 1e3:.3g} mm")

    def undecided(*runs: tuple[str, bool]) -> str:
        open_ = [f"{s} {'with' if fc else 'without'} FC" for s, fc in runs if is_(s, fc, "not settled")]
        return f" (not decided: {', '.join(open_)} did not settle within the run)" if open_ else ""

    out = []
    c1 = is_("fb-cs-ic", True, "stable") and is_("fb-cs-ic", False, "stable")
    out.append(("1. FB-CS-IC is stable at low stiffness, small steady error; without FC more stable but "
                "worse tracking", c1, f"{st('fb-cs-ic', True)}; {st('fb-cs-ic', False)}"
                + undecided(("fb-cs-ic", True), ("fb-cs-ic", False))))
    c2 = is_("fb-js-ic", True, "stable") and is_("fb-js-ic", False, "stable")
    out.append(("2. FB-JS-IC is the best trade-off: stable with and without FC", c2,
                f"{st('fb-js-ic', True)}; {st('fb-js-ic', False)}"
                + undecided(("fb-js-ic", True), ("fb-js-ic", False))))
    pb_track = all(m(s, True)["approach_tracking_rms_m"] < m(s, False)["approach_tracking_rms_m"]
                   for s in ("pb-cs-ic", "pb-js-ic"))
    pb_contact = is_("pb-cs-ic", True, "unstable") and is_("pb-js-ic", True, "unstable")
    pb_without = is_("pb-js-ic", False, "unstable")
    out.append(("3. PB-CS-IC / PB-JS-IC track well with FC, but contact with the stiff surface is unstable "
                "with the same gains; without FC PB-CS-IC tracks worse and PB-JS-IC is unstable",
                pb_track and pb_contact and pb_without,
                f"{st('pb-cs-ic', True)}; {st('pb-cs-ic', False)}; {st('pb-js-ic', True)}; {st('pb-js-ic', False)}"
                + undecided(("pb-cs-ic", True), ("pb-js-ic", True), ("pb-js-ic", False))))
    present = [s for s in SCHEMES if any(x["scheme"] == s for x in table)]
    better_tracking = sum(m(s, True)["approach_tracking_rms_m"] < m(s, False)["approach_tracking_rms_m"]
                          for s in present)
    less_stable = sum(is_(s, False, "stable") and is_(s, True, "unstable") for s in present)
    more_stable = sum(is_(s, True, "stable") and is_(s, False, "unstable") for s in present)
    out.append(("4. Friction compensation improves tracking but reduces stability", better_tracking >= 3
                and less_stable >= 1 and more_stable == 0,
                f"FC improved approach tracking in {better_tracking} of {len(SCHEMES)} schemes; removed stability in "
                f"{less_stable}, added it in {more_stable}"
                + undecided(*[(s, fc) for s in present for fc in (True, False)])))
    return out


WHY = {  # the physics behind a disagreement, shown when a claim fails
    "1.": "without an inner joint torque loop, the Cartesian force loop (5 kHz) acts through the lightly "
          "damped motor-spring resonance of each harmonic-drive joint (about 30 Hz, ~3 % damping) and the "
          "force estimate J^-T (tau - g) also carries the links' inertial forces, so the loop has little "
          "phase margin; the stiff, lightly damped aluminium contact then sustains (without FC) or grows "
          "(with FC, friction no longer damping) a 50-100 Hz oscillation. FB-JS-IC's 20 kHz torque loops "
          "with their torque-derivative term damp exactly that resonance.",
    "3.": "the position loops of the PB schemes are stiff and non-collocated through the joint springs; "
          "how often contact chatters depends on how close those loops sit to their stability limit.",
    "2.": "the 20 kHz torque loops of FB-JS-IC normally damp the joint resonance; a failure here points to "
          "friction-compensation limit cycles at the contact.",
    "4.": "compensating friction removes damping; where it did not reduce stability the remaining loops "
          "had enough margin.",
}


def force_text(x: dict[str, Any]) -> str:
    """The steady force with its evidence: settled (with its sustained ripple) or why not."""
    if x["diverged"]:
        return "diverged"
    if x["force_settled"]:
        return f"settled at {x['steady_force_n']:.3g} N (ripple {x['final_force_ripple_n']:.3g} N)"
    return (f"not settled (last {x['final_force_n']:.3g} N, ripple {x['final_force_ripple_n']:.3g} N, drift "
            f"{x['force_drift_n_per_s']:+.3g} N/s)")


def _band(band: float) -> str:
    return f"+-{band:.3g}" if math.isfinite(band) else "- (no contact kept)"


def paper_rows(table: list[dict[str, Any]]) -> list[Any]:
    """Paper A's four conclusions as rows of the paper table, verdicts computed from the runs."""

    rules = {"1.": "stable with and without FC", "2.": "stable with and without FC",
             "3.": "PB track better with FC; both unstable in contact with FC; PB-JS-IC unstable without",
             "4.": "FC improves tracking in >= 3 schemes, removes stability in >= 1, adds it in none"}
    return [PaperRow(claim.split(". ", 1)[1], "holds (Sec. 3, Fig. 7-8)", numbers, rules[claim[:2]], agrees,
                     "" if agrees else early_divergence(table, claim[:2]) + (hunting(table, claim[:2])
                                                                            or WHY.get(claim[:2], "")))
            for claim, agrees, numbers in conclusions(table)]


CLAIM_SCHEMES = {"1.": ("fb-cs-ic",), "2.": ("fb-js-ic",), "3.": ("pb-cs-ic", "pb-js-ic")}  # the schemes each names


def hunting(table: list[dict[str, Any]], claim: str) -> str:
    """The runs of a claim's schemes whose force hunts against stiction (verdict stick-slip), as the reason."""
    schemes = CLAIM_SCHEMES.get(claim, ())
    runs = [m for m in table if m["scheme"] in schemes and m["verdict"] == "stick-slip"]
    return " ".join(f"{m['scheme']} {'with' if m['friction_comp'] else 'without'} FC is neither settled nor "
                    f"oscillating: {m['verdict_reason']}." for m in runs)


def early_divergence(table: list[dict[str, Any]], claim: str) -> str:
    """Which runs of the schemes a claim names went unstable before the reference reached the
    surface (so in free space, not through the contact)."""
    schemes = CLAIM_SCHEMES.get(claim, ())
    early = [m for m in table if m["scheme"] in schemes and m["diverged"]
             and m.get("first_contact_s", math.inf) < m["reference_at_surface_s"] - 0.01]
    return "".join(f"{m['scheme']} {'with' if m['friction_comp'] else 'without'} FC diverges in free space (it "
                   f"hits the surface at t = {m['first_contact_s']:.3g} s, before the reference reaches it at "
                   f"{m['reference_at_surface_s']:.3g} s). " for m in early)


def markdown(table: list[dict[str, Any]]) -> str:
    lines = ["# Impact experiment (paper A Sec. 3)", "",
             "Commanded stiffness 5000, 5000, 500 N/m; reference "
             f"{table[0]['reference_penetration_m'] * 1e3:.0f} mm below a {table[0]['surface_stiffness_n_per_m']:.0e} "
             "N/m surface. Same gains with and without friction compensation (FC).", "",
             f"A steady force is reported only once it stays within +-{FORCE_BAND_REL:.0%} (at least "
             f"{FORCE_BAND_ABS} N) of its level for the last {SETTLE_WINDOW} s with no trend. Verdict: stable = "
             f"bounded, in contact, settled, sustained ripple < {RIPPLE_FRACTION:.0%} of the force; unstable = "
             "diverged, or a sustained oscillation (that ripple exceeded, or contact lost at the end); stick-slip = "
             "that ripple or drift comes from a drive breaking away after the drives were all held, and they hold "
             "again at the end (the force hunts against stiction); not settled = "
             "bounded and in contact but still drifting when the run ends (a longer run decides). The stiction band "
             "is the z-force error the stuck drives can hold at the final pose (breakaway over the loop's torque gain, "
             "mapped by J^-T).", "",
             "| scheme | FC | verdict | steady F [N] | expected [N] | stiction band [N] | peak [N] | "
             "overshoot [% of steady F] | settling [s] | impedance error [mm] | approach rms [mm] | contact losses |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in table:
        steady = f"{m['steady_force_n']:.3g}" if m["force_settled"] else force_text(m)
        lines.append(f"| {m['scheme']} | {'on' if m['friction_comp'] else 'off'} | {m['verdict']} | "
                     f"{steady} | {m['expected_force_n']:.3g} | {_band(m['stiction_band_n'])} | "
                     f"{m['peak_force_n']:.3g} | {m['force_overshoot'] * 100:.3g} | {m['settling_time_s']:.3g} | "
                     f"{m['steady_position_error_m'] * 1e3:.3g} | {m['approach_tracking_rms_m'] * 1e3:.3g} | "
                     f"{m['contact_losses']} |")
    complete = {(m["scheme"], m["friction_comp"]) for m in table} >= {(s, fc) for s in SCHEMES for fc in (True, False)}
    lines += ["", "![z position and force](impact_z_force.png)", ""]
    if not complete:
        lines.append("(the paper's conclusions need the full matrix: `jointsim run impact --all`)")
        return "\n".join(lines) + "\n"

    lines.append(paper_markdown(paper_rows(table), "Paper A's conclusions, checked against these runs"))
    balances = [(f"{m['scheme']} FC {'on' if m['friction_comp'] else 'off'}", m["energy_balance"]) for m in table
                if "energy_balance" in m and not m["diverged"]]
    lines.append(markdown_table(balances) if balances else "## Energy balance per run\n\n(no audited run)\n")
    return "\n".join(lines) + "\n"


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    """Fig. 7/8 style: z position and z force of every scheme, with and without FC; the surface is
    marked, and a diverging trace is clipped to the range of the others (with a note) instead of
    flattening them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    z_surface = runs[0].get("z_surface") if runs else None
    kept = [r_["z"] * 1e3 for r_ in runs if r_["metrics"]["stable"] and np.all(np.isfinite(r_["z"]))]
    lo, hi = (min(float(z.min()) for z in kept), max(float(z.max()) for z in kept)) if kept else (None, None)
    force_top = max([float(np.nanmax(r_["force"])) for r_ in runs if r_["metrics"]["stable"]] or [200.0]) * 1.3
    for col, fc in enumerate((True, False)):
        clipped = []
        for run_ in runs:
            m = run_["metrics"]
            if m["friction_comp"] != fc:
                continue
            label = m["scheme"] + ("" if m["stable"] else f" ({m.get('verdict', 'unstable')})")
            axes[0, col].plot(run_["time"], run_["z"] * 1e3, lw=1, label=label)
            axes[1, col].plot(run_["time"], np.clip(run_["force"], 0, force_top), lw=1, label=label)
            if lo is not None and (np.nanmin(run_["z"] * 1e3) < lo - 2 or np.nanmax(run_["z"] * 1e3) > hi + 2):
                clipped.append(m["scheme"])
        if z_surface is not None:
            axes[0, col].axhline(z_surface * 1e3, color="k", ls="--", lw=0.8, label="surface")
        if lo is not None:
            pad = max(hi - lo, 1.0) * 0.15
            axes[0, col].set_ylim(lo - pad, hi + pad)
        title = f"friction compensation {'on' if fc else 'off'}"
        axes[0, col].set_title(title + (f"\n(clipped: {', '.join(clipped)} diverges)" if clipped else ""), fontsize=9)
        axes[0, col].set_ylabel("tool z [mm]")
        axes[1, col].set_ylabel(f"contact force z [N] (clipped at {force_top:.0f})")
        axes[1, col].set_xlabel("time [s]")
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
        axes[0, col].legend(fontsize=7)
    fig.suptitle("Impact on a stiff surface (paper A Sec. 3, Fig. 7/8): every scheme with and without "
                 "friction compensation", fontsize=10)
    fig.tight_layout()
    save_png(fig, path)


def analyse_run(metrics_: dict[str, Any], result: Any, diagram: Diagram, lmi: bool = False) -> dict[str, Any]:
    """Paper A's claims as analysis: linearise the run at its last state (friction linearised at
    the operating velocity: a stuck drive gives a neutral pole at z = 1) and report the
    closed-loop spectral radius, the margins of joint 2's motor-command loop and the passivity of
    the tool's z port (force in, velocity out), beside the simulated verdict."""
    import warnings


    op = OperatingPoint.of_run(result)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lin = linearize(diagram, op=op)  # drives stuck at the end linearised as sliding
        stuck = lin.operating_point.get("stuck", [])
        # and as the run holds them: a run can be stable only because stiction locks its drives
        held = linearize(diagram, op=op, friction="held") if stuck else lin
        ev = np.linalg.eigvals(lin.A)
        i = int(np.argmax(np.abs(ev)))
        rho = float(np.abs(ev[i]))
        rho_held = float(np.max(np.abs(np.linalg.eigvals(held.A))))
        loop = loop_margins(diagram, "joint2.tau_m", op=op)
        port = passivity(diagram, "arm.f_ext", "arm.tool_vel", channels=[(2, 2)], lmi=lmi, op=op)
    stable, stable_held = rho <= 1 + 1e-6, rho_held <= 1 + 1e-6
    growing = ev[(np.abs(ev) > 1 + 1e-6) & (np.abs(ev.imag) > 1e-9)]  # growing oscillations (complex pairs)
    fastest = growing[int(np.argmax(np.abs(growing)))] if growing.size else None
    # the run is compared with the model of the state it is in: drives stuck -> held
    as_run = stable_held if stuck else stable
    return {"scheme": metrics_["scheme"], "friction_comp": metrics_["friction_comp"],
            "simulated_stable": metrics_["stable"], "simulated_verdict": metrics_["verdict"],
            "simulated_reason": metrics_["verdict_reason"], "analysis_stable": stable,
            "analysis_stable_held": stable_held, "stuck_drives": stuck,
            "held_by_stiction": bool(stuck) and stable_held and not stable,
            "agree": None if metrics_["verdict"] in ("not settled", "stick-slip") else as_run == metrics_["stable"],
            "spectral_radius": rho, "spectral_radius_held": rho_held,
            "dominant_hz": float(abs(np.angle(ev[i])) / (2 * np.pi * lin.dt)),
            "growing_oscillation_hz": float("nan") if fastest is None else float(abs(np.angle(fastest))
                                                                                 / (2 * np.pi * lin.dt)),
            "joint2_gain_margin_db": loop.gain_margin_db, "joint2_phase_margin_deg": loop.phase_margin_deg,
            "joint2_crossover_hz": loop.crossover_hz,
            "z_port_passive": port.passive_frequency_test if not lmi else bool(port.passive_lmi),
            "z_port_min_eig": port.min_eig, "z_port_worst_hz": port.worst_hz,
            "operating_time_s": float(result.time[-1])}


def analyse_matrix(out: Path, schemes: tuple[str, ...] = tuple(SCHEMES)) -> list[dict[str, Any]]:
    """Every scheme with and without compensation: simulate, linearise at the end, compare."""

    rows = []
    for scheme in schemes:
        for fc in (True, False):
            m, r, d = run(scheme, fc)
            rows.append(analyse_run(m, r, d))
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "analysis.json", rows)  # strict JSON: an infinite margin is null
    lines = ["# Impact schemes: analysis against simulation", "",
             "Linearised (exact, lifted over 200 us) at each run's last state; stable when the closed-loop "
             "spectral radius is <= 1. Drives stuck there are linearised twice: sliding (their friction law's "
             "slope at zero speed: the loops as they are when the drives move; the margins use this) and held "
             "(locked, as the run has them). A run is compared with the model of the state it is in (held when "
             "stuck); 'held by stiction' marks a contact that is stable only while the drives stay stuck.", "",
             "| scheme | FC | simulated | analysis, sliding | analysis, held | held by stiction | agree | "
             "spectral radius | at [Hz] | growing oscillation [Hz] | joint 2 GM [dB] | PM [deg] | z port passive | "
             "min eig |", "|---" * 14 + "|"]
    for x in rows:
        held = ("stable" if x["analysis_stable_held"] else "unstable") if x["stuck_drives"] else "(none stuck)"
        lines.append(f"| {x['scheme']} | {'on' if x['friction_comp'] else 'off'} | "
                     f"{x['simulated_verdict']} | "
                     f"{'stable' if x['analysis_stable'] else 'unstable'} | "
                     f"{held} | "
                     f"{'yes' if x['held_by_stiction'] else 'no'} | "
                     f"{'n/a (not settled)' if x['agree'] is None else 'yes' if x['agree'] else 'no'} | "
                     f"{x['spectral_radius']:.6f} | {x['dominant_hz']:.3g} | {x['growing_oscillation_hz']:.3g} | "
                     f"{x['joint2_gain_margin_db']:.3g} | "
                     f"{x['joint2_phase_margin_deg']:.3g} | {'yes' if x['z_port_passive'] else 'no'} | "
                     f"{x['z_port_min_eig']:.3g} |")
    decided = [x for x in rows if x["agree"] is not None]
    n_agree = sum(x["agree"] for x in decided)
    lines += ["", f"Analysis and simulation agree on {n_agree} of {len(decided)} runs whose simulation decided "
              f"({len(rows) - len(decided)} did not settle within the run: "
              + ("; ".join(f"{x['scheme']} FC {'on' if x['friction_comp'] else 'off'}: {x['simulated_reason']}"
                           for x in rows if x["agree"] is None) or "none") + ")."]
    with atomic_write(out / "analysis.md") as f:
        f.write("\n".join(lines) + "\n")
    return rows


EXPERIMENT = Experiment(
    "impact", build, __doc__ or "", tuple(MAIN_SIGNALS), metrics, run_all=run_all, report=REPORT,
    analyse_matrix=analyse_matrix,
    options=(Option("--scheme", "scheme", "impedance scheme (paper A Fig. 1-4, Eq. 3-5)", tuple(SCHEMES)),
             Option("--friction-comp", "friction_comp", "friction compensation", ("on", "off"),
                    lambda v: v == "on", strict=True)))
