"""Paper B 6.4: collision detection with force-feedback path generation. The arm first moves
20 mm sideways in free space (position response), then approaches a table vertically with a
reference that ends 30 mm below the surface, then pushes a box on an incline of unknown angle
with a reference 60 mm into it, and at 31 s an instant external z force of 20 N acts on the tool
for 1 s. Tab. 3 impedance (1300 N/m, 10 N s/m, F_cd 10 N; Ry 5 N m/deg, 1 N m s/deg, 1 N m).
With collision detection the contact forces are held at F_cd; without, they grow with the
reference's penetration (K x 30 mm = 39 N on the table)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from components.control.cartesian_b import TaskAcceleration
from components.control.impedance import TaskPosition, TaskVelocity
from components.physics import ContactPlane, ForcePulse, InclinedObject
from components.sources_task import Waypoints
from systems.diagram import Diagram
from systems.paper_b import build_arm_b
from systems.registry import native_default
from systems.results import over, write_experiment

REPORT = "collision.md"
DEFAULTS = {"t_end": 40.0, "step": 50e-6, "output_step": 1e-3}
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
                                          "t_op": 1.0, "lmi": False},
             "tool z, on the table (10 s)": {"input": "arm.f_ext", "output": "arm.tool_vel", "channels": [(2, 2)],
                                             "t_op": 10.0, "lmi": False},
             "tool x, pushing the box (22 s)": {"input": "arm.f_ext", "output": "arm.tool_vel",
                                                "channels": [(0, 0)], "t_op": 22.0, "lmi": False}}


def scenario_points(x0: np.ndarray) -> tuple[list[float], list[list[float]]]:
    side = x0 + np.array([0.0, 0.02, 0.0, 0.0])
    down = side + np.array([0.0, 0.0, -(GAP + PEN), 0.0])
    lift = side + np.array([0.0, 0.0, -GAP + 0.01, 0.0])  # back above the table, touching the box's face height
    push = lift + np.array([PUSH + 0.02, 0.0, 0.0, 0.0])
    times = [0.0, 0.5, 2.0, 4.0, 9.0, 12.0, 13.0, 25.0, 40.0]
    points = [x0, x0, side, side, down, down, lift, push, push]
    return times, [list(map(float, p)) for p in points]


def build(law: str = "vdc", collision_detection: bool = True, friction_mode: str = "adaptive",
          params: str = "sooss_4dof", motor: str = "lag", t_end: float | None = None, **overrides: Any) -> Diagram:
    from systems.arm import flexible_arm

    probe = flexible_arm(params, motor, q0=Q0)._leaf_block("arm").arm
    x0 = probe.task(np.array(Q0))
    z_table = float(x0[2] - GAP)
    table = ContactPlane("table", point=(0.0, 0.0, z_table), normal=(0.0, 0.0, 1.0), k=2e5, c=200.0)
    # the box: its face 20 mm in front of the tool (in x), sliding on a 0.1 rad incline
    box = InclinedObject("box", mass=2.0, beta=0.1, mu=0.3, origin=(float(x0[0]) + 0.02, 0.0, z_table),
                         k=2e5, c=200.0)
    pulse = ForcePulse("pulse", wrench=(0.0, 0.0, 20.0, 0.0, 0.0, 0.0), t_start=31.0, duration=1.0)
    times, points = scenario_points(x0)
    ref = Waypoints("ref", times, points, TaskPosition, TaskVelocity, TaskAcceleration)
    d = build_arm_b("collision", Q0, ref, [table, box, pulse], law, friction_mode, collision_detection, params, motor)
    for path, value in overrides.items():
        d.set(path, value)
    d.scenario = dict(DEFAULTS, **({"t_end": t_end} if t_end else {}))
    d.experiment = {"x0": x0.tolist(), "z_table": z_table, "collision_detection": collision_detection,
                    "law": law, "friction_mode": friction_mode, "times": times}
    return d


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """Tab. 4's figures measured from the run, beside the paper's."""
    t = result.time
    pos, ref = result["arm.tool_pos"], result["ref.y"]
    Fz = result["table.force_n"]
    exp = diagram.experiment
    out: dict[str, Any] = {"law": exp["law"], "collision_detection": exp["collision_detection"],
                           "friction_mode": exp["friction_mode"], "paper": PAPER_TAB4}
    # free-space response to the 20 mm sideways move (0.5 .. 2 s), settled by 4 s
    step = 0.02
    y = pos[:, 1] - pos[0, 1]
    window = (t >= 0.5) & (t < 4.0)
    out["position_overshoot"] = float(np.maximum(over(window, y, np.max) - step, 0.0) / step)
    settled = (t >= 3.0) & (t < 4.0)
    out["steady_position_error_m"] = over(settled, np.linalg.norm(pos - ref[:, :3], axis=1), np.max)
    # table contact (4 .. 12 s)
    contact = (t >= 4.0) & (t < 12.0)
    steady = (t >= 10.0) & (t < 12.0)
    out["steady_force_n"] = over(steady, Fz)
    out["peak_force_n"] = over(contact, Fz, np.max)
    held = np.maximum(out["steady_force_n"], 1e-9)  # maximum, not fmax: NaN (window not reached) stays NaN
    out["force_overshoot"] = float(np.maximum(out["peak_force_n"] - out["steady_force_n"], 0.0) / held)
    touch = np.flatnonzero(contact & (Fz > 0.1))
    out["response_time_s"] = out["force_rise_time_s"] = float("nan")
    if touch.size:  # from the first touch: settled = stays within 10 % of the steady force from then on
        t0 = t[touch[0]]
        far = np.abs(Fz - out["steady_force_n"]) > 0.1 * max(out["steady_force_n"], 1)
        after = (t > t0) & contact
        near, outside = np.flatnonzero(after & ~far), np.flatnonzero(after & far)
        out["force_rise_time_s"] = float(t[near[0]] - t0) if near.size else float("nan")
        out["response_time_s"] = float(t[outside[-1]] - t0) if outside.size else 0.0
    # pushing the box (13 .. 30 s): horizontal contact force and how far the box moved
    push = (t >= 20.0) & (t < 30.0)
    box_force = -result["box.wrench"][:, 0]
    out["push_force_n"] = float(np.mean(box_force[push])) if push.any() else float("nan")
    out["box_travel_m"] = float(result["box.position"][-1] - result["box.position"][0])
    # the external pulse at 31 s: largest z deviation it caused
    pulse = (t >= 31.0) & (t < 33.0)
    out["pulse_z_deviation_m"] = float(np.max(np.abs(pos[pulse, 2] - ref[pulse, 2]))) if pulse.any() else float("nan")
    out["false_detections_free_space"] = int(np.sum(np.any(result["pg.collision"][t < 6.0] != 0, axis=1)))
    out["finite"] = bool(np.all(np.isfinite(pos)))
    return out


def run_all(out: Path) -> list[dict[str, Any]]:
    """VDC with and without collision detection (and the curtailed classical law with it)."""

    rows, runs = [], []
    for law, cd in (("vdc", True), ("vdc", False), ("curtailed", True)):
        d = build(law, cd)
        r = d.simulate(native=native_default(sys.modules[__name__]))  # generated C: ~20x faster than the VM
        rows.append(metrics(r, d))
        runs.append((f"{law}, collision detection {'on' if cd else 'off'}", r))
    write_experiment(out, rows, REPORT, markdown(rows))
    _plot(runs, out / "collision.png")
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    keys = [("steady_force_n", "steady table force [N]", "10 +- 1"), ("force_overshoot", "force overshoot", "0.20"),
            ("response_time_s", "force settling time, 10 % band [s]", "0.2"),
            ("force_rise_time_s", "force first within 10 % [s]", "-"),
            ("position_overshoot", "position overshoot", "0.005"),
            ("steady_position_error_m", "free-space position error [m]", "0.002"),
            ("push_force_n", "push force on the box [N]", "10 (F_cd)"), ("box_travel_m", "box travel [m]", "-"),
            ("pulse_z_deviation_m", "z deviation under the 31 s pulse [m]", "-")]
    head = "| figure | paper (Tab. 4) | " + " | ".join(
        f"{r['law']}, CD {'on' if r['collision_detection'] else 'off'}" for r in rows) + " |"
    lines = ["# Paper B 6.4: collision detection", "", head, "|---|---|" + "---|" * len(rows)]
    for key, label, paper in keys:
        lines.append(f"| {label} | {paper} | " + " | ".join(f"{r[key]:.4g}" for r in rows) + " |")
    on = next((r for r in rows if r["collision_detection"] and r["law"] == "vdc"), None)
    off = next((r for r in rows if not r["collision_detection"]), None)
    if on and off:
        held = abs(on["steady_force_n"] - 10.0) <= 1.0
        grows = off["steady_force_n"] > 2 * on["steady_force_n"]
        lines += ["", "- contact force held at F_cd within 1 N with collision detection: "
                  f"**{'yes' if held else 'no'}** ({on['steady_force_n']:.3g} N)",
                  f"- without it the force grows with the penetration: **{'yes' if grows else 'no'}** "
                  f"({off['steady_force_n']:.3g} N; K x 30 mm = 39 N)"]
    return "\n".join(lines) + "\n"


def _plot(runs: list[Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from systems.results import save_panels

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
