"""A first look at any serial arm from its URDF (``jointsim run arm.urdf[:TOOL_FRAME]``): the arm
(components.physics.urdf) held by a joint-space PD with gravity compensation sampled at 1 kHz,
gains placing each joint at 3 Hz with its own inertia; each joint in turn steps by 0.1 rad (0.02 m
for a prismatic one) and back. The joints are rigid and ideally driven; the papers' drive trains
are the paper experiments' (systems.arm)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components.basic import Demux, Mux
from jointsim.components.block import ModelError
from jointsim.components.control import GravityCompensatedPD
from jointsim.components.physics.manipulator import Manipulator
from jointsim.components.physics.urdf import parse
from jointsim.components.ports import Angle, Force, Position, Torque
from jointsim.components.sources import Table
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.run_config import RunConfig

STEP_RAD, STEP_M = 0.1, 0.02  # the step of a revolute and of a prismatic joint
HOLD_S, EACH_S, RISE_S = 0.5, 1.0, 0.01  # hold before the first step; each joint's step: half of EACH_S


def split(target: str) -> tuple[Path, str | None]:
    """``arm.urdf:tool0`` -> (path, "tool0")."""
    path, _, tool = target.partition(".urdf:")
    return (Path(path + ".urdf"), tool or None) if tool else (Path(target), None)


def start_pose(arm: Any) -> np.ndarray:
    """Mid-range of each limited joint, 0 for an unlimited one: away from the limits."""
    lo, hi = arm.limits["lower"], arm.limits["upper"]
    limited = np.isfinite(lo) & np.isfinite(hi)
    mid = np.zeros(len(lo))
    mid[limited] = 0.5 * (lo[limited] + hi[limited])
    return mid


def build_for(target: str, **overrides: Any) -> Diagram:
    path, tool = split(target)
    arm = Manipulator.from_urdf(path, tool_frame=tool, name="arm")
    n = arm.arm.n
    q0 = start_pose(arm.arm)
    arm.set_parameter("q0", q0)
    name = re.sub(r"\W", "_", path.stem)
    d = Diagram(name if name[:1].isalpha() else f"arm_{name}")
    d.add(arm)
    d.add(GravityCompensatedPD.tuned("pd", arm.arm, q0))
    t_end = HOLD_S + EACH_S * n + 0.5
    prismatic = [j.prismatic for j in arm.arm.joints]
    refs = []
    for i in range(n):
        size = STEP_M if prismatic[i] else STEP_RAD
        t_on = HOLD_S + EACH_S * i
        half = t_on + EACH_S / 2
        d.add(Table(f"ref{i + 1}", [0.0, t_on, t_on + RISE_S, half, half + RISE_S, t_end],
                    [q0[i], q0[i], q0[i] + size, q0[i] + size, q0[i], q0[i]],
                    quantity=Position if prismatic[i] else Angle))
        refs.append(f"ref{i + 1}.y")
    d.add(Mux("ref", n, parts=[Position if s else Angle for s in prismatic],
              vector=arm.arm.joint_quantity("position")))
    for i, r in enumerate(refs):
        d.connect(r, f"ref.u{i + 1}")
    d.add(Demux("tau", n, parts=[Force if s else Torque for s in prismatic], vector=arm.arm.joint_quantity("effort")))
    d.connect("arm.q", "pd.q")
    d.connect("arm.dq", "pd.dq")
    d.connect("ref.y", "pd.q_ref")
    d.connect("pd.tau", "tau.u")
    for i in range(n):
        d.connect(f"tau.y{i + 1}", f"arm.j{i + 1}.{'f' if prismatic[i] else 'tau'}")
    for key, value in overrides.items():
        d.set(key, value)
    d.run = RunConfig(t_end=t_end, step=2e-4)
    return d


def experiment(target: str) -> Experiment:
    """The first-look experiment of one URDF file (``FILE.urdf[:TOOL_FRAME]``)."""
    path, _tool = split(target)
    if not path.exists():
        raise ModelError(f"URDF {path}: no such file")
    effort = "f" if parse(path, _tool).joints[0].prismatic else "tau"  # a prismatic joint's flange is translational
    return Experiment(target, lambda **o: build_for(target, **o), __doc__ or "", ("ref.y", "arm.q", "pd.tau"),
                      metrics=metrics, loops={"joint 1 position": {"at": f"arm.j1.{effort}", "kind": "joint position"}})


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """Per joint: the largest tracking error while the others step (coupling), and the error at the
    end of its own step (whether the hold settles)."""
    t, q, ref = result.time, np.asarray(result["arm.q"]), np.asarray(result["ref.y"])
    out: dict[str, Any] = {"joints": q.shape[1]}
    for i in range(q.shape[1]):
        own = (t >= HOLD_S + EACH_S * i) & (t < HOLD_S + EACH_S * (i + 1))
        end = np.flatnonzero(t < HOLD_S + EACH_S * i + EACH_S / 2)[-1]
        out[f"joint{i + 1}_error_at_step_end"] = float(abs(q[end, i] - ref[end, i]))
        out[f"joint{i + 1}_worst_error_while_others_step"] = float(np.max(np.abs(q[~own, i] - ref[~own, i])))
    return out
