"""Paper B 6.4: collision detection with force-feedback path generation. The arm first moves
20 mm sideways in free space (position response), then approaches a table vertically with a
reference that ends 30 mm below the surface, then pushes a box on an incline of unknown angle
with a reference 60 mm into it, and at 31 s an instant external z force of 20 N acts on the tool
for 1 s. Tab. 3 impedance (1300 N/m, 10 N s/m, F_cd 10 N; Ry 5 N m/deg, 1 N m s/deg, 1 N m).
With collision detection the contact forces are held at F_cd; without, they grow with the
reference's penetration (K x 30 mm = 39 N on the table)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from jointsim.analysis.paper_table import PaperRow, at_most, compare, within
from jointsim.analysis.paper_table import markdown as paper_markdown
from jointsim.analysis.steady import steady_state
from jointsim.components.control.cartesian_b import TaskAcceleration
from jointsim.components.control.impedance import TaskPosition, TaskVelocity
from jointsim.components.physics import ContactPlane, ForcePulse, InclinedObject
from jointsim.components.sources_task import Waypoints
from jointsim.experiments.paper_b import (
    JOINT_TERMS,
    LAW_OPTION,
    build_arm_b,
    energy_sections,
    paper_b_energy,
    stability_row,
)
from jointsim.systems.arm import flexible_arm
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.results import over, save_panels, write_experiment
from jointsim.systems.run_config import RunConfig

REPORT = "collision.md"
# the method: the mechanics by RK4 at the Cartesian period, the dq currents exactly every 50 us (issue 33;
# README, Multirate integration; `jointsim bench flagship` measures it against the other candidates)
METHOD = "arm, joint*/hd, box: rk4@200e-6; joint*/motor: exact; rk4"
DEFAULTS = {"t_end": 40.0, "step": 50e-6, "output_step": 1e-3, "method": METHOD}  # parameters not inlined: one
# build serves every value (sweeps, the other seeds, simulate_many's bits); --inline-parameters is ~10 % faster
NATIVE = True  # a 40 s run at 20 kHz: generated C unless --no-native
MAIN_SIGNALS = ["arm.tool_pos", "table.force_n", "box.position", "pg.collision"]
Q0 = (0.0, -0.8, 1.6, -0.8)
PAPER_TAB4 = {"steady_force_n": 10.0, "steady_position_error_m": 0.002, "response_time_s": 0.2,
              "position_overshoot": 0.005, "force_overshoot": 0.20, "force_tolerance_n": 1.0}
GAP, PEN, PUSH = 0.03, 0.03, 0.06
# `jointsim analyse collision`: each joint's motor-torque loop (Eq. 19 around the flexible joint, the
# Cartesian impedance closed around it), linearised during the free-space sideways move (drives sliding)
LOOPS = {f"joint {i} torque": {"at": f"joint{i}.tau_m", "kind": "joint torque", "t_op": 1.0} for i in range(1, 5)}
# the tool port as the environment sees it (contact wrench in, tool velocity out; continuous model,
# frequency test: python-control's LMI takes minutes at 300 states): free space, on the table, at the box
PASSIVITY = {"tool z, free space (1 s)": {"input": "arm.f_ext", "output": "arm.tool_vel", "channels": [(2, 2)],
                                          "t_op": 1.0, "lmi": False, "terms": JOINT_TERMS},
             "tool z, on the table (10 s)": {"input": "arm.f_ext", "output": "arm.tool_vel", "channels": [(2, 2)],
                                             "t_op": 10.0, "lmi": False, "terms": JOINT_TERMS},
             "tool x, pushing the box (22 s)": {"input": "arm.f_ext", "output": "arm.tool_vel",
                                                "channels": [(0, 0)], "t_op": 22.0, "lmi": False,
                                                "terms": JOINT_TERMS}}


NEAR = 0.5e-3  # m: the approach ends this far above the table; the final descent then touches slowly


def scenario_points(x0: np.ndarray) -> tuple[list[float], list[list[float]]]:
    """Paper B 6.4 as it describes it: a sideways move in free space, an approach to just above the
    table (4 .. 6 s), a slow final descent that touches it at about 7 mm/s and aims 30 mm below it
    (6 .. 11 s; the paper gives no speeds: ours, so that the first touch is not an impact), the z
    hold, then the lift and the push against the box."""
    side = x0 + np.array([0.0, 0.02, 0.0, 0.0])
    near = side + np.array([0.0, 0.0, -(GAP - NEAR), 0.0])
    down = side + np.array([0.0, 0.0, -(GAP + PEN), 0.0])
    lift = side + np.array([0.0, 0.0, -GAP + 0.01, 0.0])  # back above the table, touching the box's face height
    push = lift + np.array([PUSH + 0.02, 0.0, 0.0, 0.0])
    times = [0.0, 0.5, 2.0, 4.0, 6.0, 11.0, 12.0, 13.0, 25.0, 40.0]
    points = [x0, x0, side, side, near, down, down, lift, push, push]
    return times, [list(map(float, p)) for p in points]


def build(law: str = "vdc", collision_detection: bool = True, friction_mode: str = "adaptive",
          params: str = "sooss_4dof", motor: str = "bldc", t_end: float | None = None, energy: bool = False,
          **overrides: Any) -> Diagram:
    """The 6.4 scenario; ``motor="bldc"`` (default: BLDC + 20 kHz FOC joints, as the benchmark times)
    or ``"lag"`` (current loops as a first-order torque lag)."""

    probe = flexible_arm(params, motor, q0=Q0)._leaf_block("arm").arm
    x0 = probe.task(np.array(Q0))
    z_table = float(x0[2] - GAP)
    table = ContactPlane("table", point=(0.0, 0.0, z_table), normal=(0.0, 0.0, 1.0), k=2e5, c=200.0)
    # the box: its face 20 mm in front of the tool (in x), on a 0.1 rad incline. Paper B 6.4 pushes the
    # object and holds the push at F_cd = 10 N, which needs an object that resists more than F_cd:
    # m g (mu cos b + sin b) = 11.7 N with 2 kg and mu 0.5 (assumed: the paper gives no values; at
    # mu 0.3, 7.8 N, the box slides ahead of the tool and the hold never engages)
    box = InclinedObject("box", mass=2.0, beta=0.1, mu=0.5, origin=(float(x0[0]) + 0.02, 0.0, z_table),
                         k=2e5, c=200.0)
    pulse = ForcePulse("pulse", wrench=(0.0, 0.0, 20.0, 0.0, 0.0, 0.0), t_start=31.0, duration=1.0)
    times, points = scenario_points(x0)
    ref = Waypoints("ref", times, points, TaskPosition, TaskVelocity, TaskAcceleration)
    d = build_arm_b("collision", Q0, ref, [table, box, pulse], law, friction_mode, collision_detection, params, motor,
                    energy)
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS).updated(t_end=t_end or None)
    d.experiment = {"x0": x0.tolist(), "z_table": z_table, "collision_detection": collision_detection,
                    "law": law, "friction_mode": friction_mode, "times": times}
    return d


FORCE_BAND = 0.10  # Tab. 4's response time: the force stays within 10 % of its settled level
# the response time is the last exit from that band: when an isolated spike near the band's edge sets
# it, a band one point narrower or wider moves it a lot (so does the integration step: from the
# detection, 0.10 s at 50 us and 42 % more at 25 us, `jointsim bench flagship`). Judged on these:
BAND_PROBES = (0.09, 0.11)
MARGINAL = 0.10  # the probes moving it by more than 10 % of its value: reported as marginal


def _when(mask: np.ndarray, t: np.ndarray) -> float:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else float("nan")


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """Tab. 4's figures measured from the run. Steady values are reported only when the signal
    settles (analysis.steady: inside the band for the last second of its window, no trend);
    otherwise NaN with ``*_settled`` false and the reason under ``checks``."""

    t = result.time
    pos, ref = result["arm.tool_pos"], result["ref.y"]
    Fz = result["table.force_n"]
    exp = diagram.experiment
    out: dict[str, Any] = {"law": exp["law"], "collision_detection": exp["collision_detection"],
                           "friction_mode": exp["friction_mode"], "paper": PAPER_TAB4,
                           "joint_cycle_s": diagram._leaf_block("jc1").sample_period,
                           "cartesian_cycle_s": diagram._leaf_block("cart").sample_period}
    checks: dict[str, Any] = {}
    # free-space response to the 20 mm sideways move (0.5 .. 2 s), settled by 4 s
    step = 0.02
    y = pos[:, 1] - pos[0, 1]
    window = (t >= 0.5) & (t < 4.0)
    out["position_overshoot"] = float(np.maximum(over(window, y, np.max) - step, 0.0) / step)
    error = np.linalg.norm(pos - ref[:, :3], axis=1)
    settled = steady_state(t, error, 2.0, 4.0, rel_band=0.5, abs_band=1e-4, min_window=1.0)
    checks["steady_position_error"] = settled.as_json()
    out["steady_position_error_m"] = settled.value  # one value: the mean once settled, as checks says
    out["position_settled"] = settled.settled
    # table contact (4 .. 12 s): the steady force, once it has settled inside +-10 %
    contact = (t >= 4.0) & (t < 12.0)
    touch_t = _when(contact & (Fz > 0.1), t)
    force = steady_state(t, Fz, touch_t if np.isfinite(touch_t) else 12.0, 12.0, rel_band=FORCE_BAND,
                         abs_band=0.2, min_window=1.0)
    checks["steady_force"] = force.as_json()
    out["steady_force_n"], out["force_settled"] = force.value, force.settled
    out["peak_force_n"] = over(contact, Fz, np.max)
    held = np.maximum(out["steady_force_n"], 1e-9)  # maximum, not fmax: NaN (not settled) stays NaN
    out["force_overshoot"] = float(np.maximum(out["peak_force_n"] - out["steady_force_n"], 0.0) / held)
    # after the z hold latched (Eq. 25 detection): what the path generator itself lets through
    detected_t = _when(contact & (result["pg.collision"][:, 2] > 0), t)
    out["touch_s"], out["detection_s"] = touch_t, detected_t
    after = contact & (t >= detected_t) if np.isfinite(detected_t) else np.zeros_like(contact)
    out["force_overshoot_after_detection"] = float(np.maximum(over(after, Fz, np.max) - out["steady_force_n"], 0)
                                                   / held)
    out["force_rise_time_s"] = _when(contact & (t > touch_t) & (np.abs(Fz - held) <= FORCE_BAND * held), t) - touch_t
    # response time as the paper measures it: from the collision detection (the z hold latching) until
    # the force stays inside +-10 % of its held level; from the first touch it includes the detection
    # window's wait while the force builds (reported apart)
    out["response_time_s"] = force.since_s - detected_t if force.settled else float("nan")
    out["response_time_from_touch_s"] = force.since_s - touch_t if force.settled else float("nan")
    probes = {band: steady_state(t, Fz, touch_t if np.isfinite(touch_t) else 12.0, 12.0, rel_band=band,
                                 abs_band=0.2, min_window=1.0).since_s - detected_t for band in BAND_PROBES}
    spread = max(abs(v - out["response_time_s"]) for v in probes.values())
    out["response_time_marginal"] = bool(force.settled and not spread <= MARGINAL * out["response_time_s"])
    checks["response_time"] = {"band": FORCE_BAND, "probes": {f"{b:.0%}": float(v) for b, v in probes.items()},
                               "marginal": out["response_time_marginal"]}
    out["approach_speed_m_per_s"] = float(np.interp(touch_t, t, np.gradient(pos[:, 2], t))) \
        if np.isfinite(touch_t) else float("nan")
    # pushing the box (13 .. 25 s): the horizontal contact force while the box slides (from 20 s, once
    # steady), and how far the box moved. Once the reference stops (25 s) the tool holds still against a
    # box at rest, a force set by where the box's last slip stopped (7.8 or 7.3 N in RK4, Heun and
    # semi-implicit Euler runs at 50 and 25 us): reported apart, over 25 .. 30 s
    box_force = -result["box.wrench"][:, 0]
    push_end = exp["times"][-2]
    push = steady_state(t, box_force, 20.0, push_end, rel_band=FORCE_BAND, abs_band=0.2, min_window=2.0)
    checks["push_force"] = push.as_json()
    out["push_force_n"], out["push_settled"] = push.value, push.settled
    hold = steady_state(t, box_force, push_end, 30.0, rel_band=FORCE_BAND, abs_band=0.2, min_window=2.0)
    checks["held_force_after_push"] = hold.as_json()
    out["held_force_after_push_n"], out["held_after_push_settled"] = hold.value, hold.settled
    # the share of the push (13 .. 25 s, the reference moving into the box) during which the generated
    # path holds x (its collision flag set): paper B's push/hold phase, engaged only when the box
    # resists with more than F_cd
    pushing = (t >= exp["times"][-3]) & (t < push_end)
    flags = np.asarray(result["pg.collision"])[:, 0] if "pg.collision" in result else None
    out["hold_share"] = float(np.mean(flags[pushing] > 0.5)) if flags is not None and pushing.any() \
        else float("nan")
    # Tab. 4's moment error: the estimated pitch moment (f_hat's Ry, Eq. 24) against the one the
    # environment applies, on the table (from the touch, as the force) and against the box at rest (25-30 s)
    moment_error = result["cart.f_hat"][:, 3] - result["env_sum.y"][:, 4]
    windows = ((touch_t if np.isfinite(touch_t) else 12.0, 12.0), (push_end, 30.0))
    held = [steady_state(t, moment_error, a, b, rel_band=1.0, abs_band=0.1, min_window=1.0)  # a fifth of Tab. 4's
            for a, b in windows]
    worst = next((h for h in held if not h.settled), max(held, key=lambda h: abs(h.value)))
    checks["steady_moment_error"] = {**worst.as_json(), "windows_s": [list(map(float, w)) for w in windows],
                                     "each": [h.as_json() for h in held]}
    out["steady_moment_error_nm"] = abs(float(worst.value))
    out["moment_settled"] = all(h.settled for h in held)
    out["moment_applied_nm"] = float(np.max(np.abs(result["env_sum.y"][:, 4])))
    box = result.block_values(diagram, "box")
    out["box_resistance_n"] = float(box["mass"] * box["g"] * (box["mu"] * np.cos(box["beta"]) + np.sin(box["beta"])))
    out["box_mu"] = float(box["mu"])
    out["box_travel_m"] = float(result["box.position"][-1] - result["box.position"][0])
    # the external pulse at 31 s: largest z deviation it caused
    pulse = (t >= 31.0) & (t < 33.0)
    out["pulse_z_deviation_m"] = float(np.max(np.abs(pos[pulse, 2] - ref[pulse, 2]))) if pulse.any() else float("nan")
    out["false_detections_free_space"] = int(np.sum(np.any(result["pg.collision"][t < 4.0] != 0, axis=1)))
    out["finite"] = bool(np.all(np.isfinite(pos)))
    out["checks"] = checks
    return {**out, **paper_b_energy(result, diagram)}


def _marginal(m: dict[str, Any]) -> str:
    """Why the response time is not to be read to its digits ('' when it is robust)."""
    texts = [_seed_doubt(m, "response_time_s", "{:.3g} s")]
    if m.get("response_time_marginal"):
        probes = ", ".join(f"{band}: {v:.3g} s" for band, v in m["checks"]["response_time"]["probes"].items())
        texts.insert(0, f"an isolated spike near the band's edge sets it: a band of {probes} (the integration "
                        "step moves it as much)")
    return "; ".join(t for t in texts if t)


SEED_FIGURES = ("steady_position_error_m", "steady_force_n", "response_time_s", "position_overshoot",
                "force_overshoot", "push_force_n", "hold_share")  # the Tab. 4 figures rerun with other seeds
SEED_SPREAD = 0.2  # a figure that moves more than this (relative) under another noise seed is doubtful


def other_seeds(d: Diagram, others: int = 2) -> list[dict[str, float]]:
    """Run parameters giving every torque sensor of ``d`` another noise seed (``others`` sets)."""
    seeds = {f"{path}.seed": float(d._leaf_block(path).values_with({})["seed"]) for path in d.plan(None).blocks
             if path.endswith("/tsens")}
    return [{name: seed + 97 * k for name, seed in seeds.items()} for k in range(1, others + 1)]


def _seed_doubt(m: dict[str, Any], key: str, fmt: str) -> str:
    """'' when the figure holds under the other sensor-noise seeds run (or none were), else what they gave."""
    values = m.get("other_seeds", {}).get(key)
    if not values:
        return ""
    own = m[key]
    moved = [v for v in values if not (np.isfinite(v) and np.isfinite(own)
                                       and abs(v - own) <= SEED_SPREAD * max(abs(own), 1e-12))]
    if not moved:
        return ""
    if not any(np.isfinite(v) for v in values):
        return f"under the other {len(values)} sensor-noise seeds it does not settle: the noise decides this figure"
    shown = ", ".join("not settled" if not np.isfinite(v) else fmt.format(v) for v in values)
    return f"under other sensor-noise seeds it is {shown}: the noise decides this figure"


HELD_MOST = 0.5  # the paper's push is held at F_cd: x held for most of the push


def _hold_row(m: dict[str, Any]) -> Any:
    """Paper B 6.4's push/hold phase: the share of the push during which the path generator holds x."""
    share = m["hold_share"]
    if not np.isfinite(share):
        return PaperRow("x held during the push [% of the push]", "most of it", "not measured", "> 50 %", None,
                        "the run has no path generator collision flag")
    ok = bool(share > HELD_MOST)
    why = "" if ok else (f"the box resists with {m['box_resistance_n']:.3g} N, below F_cd = 10 N: x is held only "
                         "around the first touch of its face, then the box slides and the hold releases (the box's "
                         "mass, mu and incline are assumptions of ours)")
    return PaperRow("x held during the push [% of the push]", "most of it (held at F_cd)", f"{share * 100:.3g}",
                    "> 50 %", ok, why)


def _unsettled(m: dict[str, Any], check: str, what: str) -> str:
    """Why a figure is not reported: ``what``, with the drift and the judge's reason from the run's
    checks (metrics.json says the same)."""
    c = m.get("checks", {}).get(check, {})
    drift = f"drifting {c['drift_per_s']:+.3g}/s" if c.get("drift_per_s") is not None else ""
    detail = "; ".join(x for x in (drift, c.get("reason", "")) if x)
    return f"{what} ({detail})" if detail else what


def _push_reason(m: dict[str, Any]) -> str:
    """Why the push force is off F_cd: a box that slides below F_cd, or the drives holding the hold off it."""
    if m["box_resistance_n"] < PAPER_TAB4["steady_force_n"]:
        return (f"the box slides at its own resistance m g (mu cos b + sin b) = {m['box_resistance_n']:.3g} N "
                f"(2 kg, mu {m.get('box_mu', float('nan')):.2g}, 0.1 rad: assumed, the paper gives none), below "
                "F_cd, so the x hold never engages; the paper's object resisted more")
    return ("the box is held (it resists with more than F_cd); the drives stick short of the held force and the "
            "joint controllers' torque integrals (lam_i) wind them free, as on the table")


def paper_rows(m: dict[str, Any]) -> list[Any]:
    """Tab. 4 figure by figure (one run: VDC with collision detection), verdicts computed."""

    tab = PAPER_TAB4
    rows = [compare("joint control cycle [us]", 50.0, m["joint_cycle_s"] * 1e6, "equal", within(1e-9), "{:.0f}"),
            compare("Cartesian control cycle [us]", 200.0, m["cartesian_cycle_s"] * 1e6, "equal", within(1e-9),
                    "{:.0f}"),
            compare("steady-state position error, free space [mm]", tab["steady_position_error_m"] * 1e3,
                    m["steady_position_error_m"] * 1e3, "<= paper", at_most(), "{:.3g}",
                    settled=m["position_settled"], doubt=_unsettled(m, "steady_position_error",
                                                                    "the error did not settle in 2-4 s"),
                    marginal=_seed_doubt(m, "steady_position_error_m", "{:.3g} m")),
            compare("steady-state force error on the table [N]", tab["force_tolerance_n"],
                    abs(m["steady_force_n"] - tab["steady_force_n"]), "<= 1 N around F_cd = 10 N", at_most(),
                    "{:.3g}", settled=m["force_settled"], doubt=_unsettled(m, "steady_force",
                                                                             "the table force did not settle"),
                    marginal=_seed_doubt(m, "steady_force_n", "{:.3g} N")),
            compare("response time, from the detection [s]", tab["response_time_s"], m["response_time_s"],
                    "<= 1.5 x paper",
                    at_most(1.5), "{:.3g}", settled=m["force_settled"],
                    doubt=_unsettled(m, "steady_force", "the table force did not settle"),
                    marginal=_marginal(m),
                    reason=(f"after the {m['force_overshoot_after_detection']:.0%} overshoot the drives stick (Karnopp "
                            "stiction, static 9 / 3.8 N.m assumed) short of the held force, and the torque "
                            "integral of the joint controller (lam_i) winds them free over about a second; the "
                            "paper gives no drive friction magnitudes to compare")),
            compare("position overshoot [%]", tab["position_overshoot"] * 100, m["position_overshoot"] * 100,
                    "<= 3 x paper (stick-slip spread over noise seeds 0-1.2 %)", at_most(3.0), "{:.3g}",
                    marginal=_seed_doubt(m, "position_overshoot", "{:.1%}")),
            compare("force overshoot [%]", tab["force_overshoot"] * 100, m["force_overshoot"] * 100,
                    "<= 1.5 x paper", at_most(1.5), "{:.3g}", settled=m["force_settled"],
                    doubt="the table force did not settle", marginal=_seed_doubt(m, "force_overshoot", "{:.1%}"),
                    reason=(f"the peak is the elastic impact at first touch ({m['peak_force_n']:.3g} N within "
                            f"{m['force_rise_time_s'] * 1e3:.2g} ms of touching at "
                            f"{abs(m['approach_speed_m_per_s']) * 1e3:.3g} mm/s: about v sqrt(k m_eff) for the "
                            "2e5 N/m table), before the 10 ms detection window (Eq. 25) can act; after the z hold "
                            f"latched the force overshoots by {m['force_overshoot_after_detection']:.0%}: the true "
                            "contact force runs ahead of the impedance estimate (about 14 N when the 10 ms mean of "
                            "f_hat reaches F_cd, with adaptive, fixed or no friction compensation alike; cause not "
                            "isolated). The paper gives neither its approach speed nor the object's stiffness")),
            compare("push force on the box [N]", tab["steady_force_n"], m["push_force_n"], "within 1 N of F_cd",
                    within(tab["force_tolerance_n"]), "{:.3g}", settled=m["push_settled"],
                    doubt=_unsettled(m, "push_force", "the push force did not settle"),
                    marginal=_seed_doubt(m, "push_force_n", "{:.3g} N"), reason=_push_reason(m)),
            _hold_row(m)]
    no_moment = m["moment_applied_nm"] < 1e-9
    rows.append(compare("steady-state moment error Ry [N m]", 0.5, m["steady_moment_error_nm"], "<= paper",
                        at_most(), "{:.3g}", settled=m["moment_settled"],
                        doubt=_unsettled(m, "steady_moment_error", "the moment estimate did not settle"),
                        marginal=("no moment reaches the tool (the table and the box press through the tool "
                                  "point): the figure is the estimate's error about a true 0") if no_moment else ""))
    rows.append(stability_row(m))
    return rows


def run_all(out: Path) -> list[dict[str, Any]]:
    """VDC with and without collision detection (and the curtailed classical law with it)."""

    rows, runs = [], []
    for law, cd in (("vdc", True), ("vdc", False), ("curtailed", True)):
        d = build(law, cd, energy=True)
        r = d.simulate(native=EXPERIMENT.uses_native())  # generated C: ~20x faster than the VM
        rows.append(metrics(r, d))
        runs.append((f"{law}, collision detection {'on' if cd else 'off'}", r))
        if law == "vdc" and cd:  # Tab. 4's run: its figures again under two other sensor-noise seeds
            again = [metrics(d.simulate(native=EXPERIMENT.uses_native(), params=p), d) for p in other_seeds(d)]
            rows[-1]["other_seeds"] = {k: [float(a[k]) for a in again] for k in SEED_FIGURES}
    write_experiment(out, rows, REPORT, markdown(rows))
    _plot(runs, out / "collision.png")
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    keys = [("steady_force_n", "steady table force [N]"), ("force_settled", "table force settled"),
            ("force_overshoot", "force overshoot (from the impact peak) [%]"),
            ("force_overshoot_after_detection", "force overshoot after the z hold latched [%]"),
            ("response_time_s", "response time: force inside +-10 % from the detection [s]"),
            ("response_time_from_touch_s", "the same from the first touch [s]"),
            ("approach_speed_m_per_s", "approach speed at first touch [m/s]"),
            ("position_overshoot", "position overshoot [%]"),
            ("steady_position_error_m", "free-space position error, mean once settled [m]"),
            ("push_force_n", "push force on the box during the push, 20-25 s [N]"),
            ("hold_share", "share of the push during which the path holds x [%]"),
            ("box_resistance_n", "box sliding resistance [N]"),
            ("held_force_after_push_n", "force held against the box at rest, 25-30 s [N] (set by where the "
                                        "push's last slip stops: differs between integrators and steps)"),
            ("held_after_push_settled", "held force settled"),
            ("box_travel_m", "box travel [m]"), ("pulse_z_deviation_m", "z deviation under the 31 s pulse [m]")]
    head = "| figure | " + " | ".join(
        f"{r['law']}, CD {'on' if r['collision_detection'] else 'off'}" for r in rows) + " |"
    lines = ["# Paper B 6.4: collision detection", "", head, "|---|" + "---|" * len(rows)]
    for key, label in keys:
        lines.append(f"| {label} | " + " | ".join(_cell(r, key) for r in rows) + " |")
    lines += ["", "![tool z, table force, push force](collision.png)", ""]
    on = next((r for r in rows if r["collision_detection"] and r["law"] == "vdc"), None)
    off = next((r for r in rows if not r["collision_detection"]), None)
    if on:
        lines.append(paper_markdown(paper_rows(on), "Tab. 4 against this run (VDC, collision detection on)"))
        if on.get("other_seeds"):
            lines.append(f"This run was repeated with two other torque-sensor noise seeds; a figure that moves by "
                         f"more than {SEED_SPREAD:.0%} there (or does not settle) is marked marginal with their "
                         "values.\n")
    if on and off:
        # the force without detection follows the reference down to the end of the descent, so it is not
        # held steady: judged by the largest force it reached against the held one
        grows = off["peak_force_n"] > 2 * on["steady_force_n"]
        lines += [f"- without detection the force grows with the penetration: **{'yes' if grows else 'no'}** "
                  f"(up to {off['peak_force_n']:.3g} N; K x 30 mm = 39 N)", ""]
    lines.append(energy_sections(rows, lambda r: f"{r['law']}, CD {'on' if r['collision_detection'] else 'off'}"))
    return "\n".join(lines) + "\n"


PERCENT = ("force_overshoot", "force_overshoot_after_detection", "position_overshoot", "hold_share")


def _cell(r: dict[str, Any], key: str) -> str:
    """One figure of one run in the report's table (fractions in %, as the paper table has them); a
    marginal figure says so beside its value."""
    if isinstance(r[key], bool):
        return "yes" if r[key] else "**no**"
    value = r[key] * 100 if key in PERCENT else r[key]
    return f"{value:.4g}" + (" (marginal)" if r.get(key.removesuffix("_s") + "_marginal") else "")


def _plot(runs: list[Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for label, r in runs:
        ax[0].plot(r.time, r["arm.tool_pos"][:, 2] * 1e3, lw=0.9, label=label)
        ax[1].plot(r.time, r["table.force_n"], lw=0.9, label=label)
        ax[2].plot(r.time, -r["box.wrench"][:, 0], lw=0.9, label=label)
    ax[0].set_ylabel("tool z [mm]")
    ax[1].set_ylabel("table force [N]")
    ax[2].set_ylabel("push force on the box [N]")
    ax[2].set_xlabel("time [s]")
    save_panels(fig, ax, path)


EXPERIMENT = Experiment(
    "collision", build, __doc__ or "", tuple(MAIN_SIGNALS), metrics, LOOPS, PASSIVITY, NATIVE, (LAW_OPTION,),
    run_all, REPORT)
