"""One joint of the arm alone on the friction identification rig (paper A Sec. 2): the flexible joint
with its link inertia tracks a constant-velocity ramp under a high-gain PD; at steady speed the
friction is the mean motor torque command minus the mean torque-sensor reading, compared with the
drive's own friction law at that speed (averaged over the position ripple, zero load). One point of
`jointsim identify --simulate`, run and judged on its own."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.analysis.friction_id import build_rig
from jointsim.analysis.steady import steady_state
from jointsim.components.block import ModelError
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment, Option

T_RAMP, SETTLE = 0.3, 0.4  # s: the reference ramps up, then the speed settles (as friction_id.run_point)
MAIN_SIGNALS = ["pd.theta_ref", "link.w", "pd.tau", "joint.tau_meas"]


def build(joint: int = 1, velocity_deg: float = 10.0, params: str = "sooss_4dof") -> Diagram:
    """Joint ``joint`` (1-based) of parameter set ``params`` driven at ``velocity_deg`` [deg/s] (signed)."""
    if not 1 <= joint <= 4:
        raise ModelError(f"friction_rig: joint {joint} is not one of 1..4")
    if velocity_deg == 0:
        raise ModelError("friction_rig: velocity_deg must be nonzero (friction is measured in motion)")
    rig = build_rig(params, joint - 1)
    v = float(np.deg2rad(velocity_deg))
    d = rig.diagram
    d.set("pd.v_ref", v)
    window = min(max(1.0, 2 * rig.ripple_period_rad / abs(v)), 6.0)  # whole ripple periods
    d.scenario = {"t_end": round((T_RAMP + SETTLE + window) / 1e-3) * 1e-3, "step": 1e-4, "output_step": 1e-3}
    return d


def law_at(diagram: Diagram, velocity: float, values: dict[str, Any]) -> float:
    """The drive's kinetic friction [N.m] at ``velocity`` [rad/s], zero load, averaged over one period
    of its position ripple: what the rig's measurement should find."""
    friction = diagram._leaf_block("joint/hd").friction
    theta = ca.SX.sym("theta")
    p = {k: ca.DM(np.asarray(v, float)) for k, v in values.items()}
    f = ca.Function("kinetic", [theta], [friction.kinetic(ca.DM(velocity), p, {"tau": 0.0, "theta": theta})])
    per_turn = getattr(friction, "ripple_periods", 0.0) * getattr(friction, "ratio", 0.0)  # paper B Eq. 16
    grid = np.linspace(0.0, 2 * np.pi / per_turn, 64, endpoint=False) if per_turn else np.zeros(1)
    return float(np.mean(np.asarray(f.map(grid.size)(grid)).ravel()))


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """The measured friction (only when the speed settled), the law's value and their gap."""
    v = float(result.block_values(diagram, "pd")["v_ref"])
    start = T_RAMP + SETTLE
    speed = steady_state(result.time, result["link.w"], start, rel_band=0.05, min_window=0.5)
    window = result.time >= start
    measured = float(np.mean(result["pd.tau"][window]) - np.mean(result["joint.tau_meas"][window]))
    law = law_at(diagram, v, result.block_values(diagram, "joint/hd"))
    out = {"velocity_rad_per_s": v, "speed_settled": speed.settled, "speed_reason": speed.reason,
           "law_friction_nm": law}
    if speed.settled:
        out |= {"friction_nm": measured, "gap_nm": measured - law}
    else:  # the mean over an unsettled window is not the friction at this speed
        out |= {"friction_nm": float("nan"), "gap_nm": float("nan")}
    return out


EXPERIMENT = Experiment(
    "friction_rig", build, __doc__ or "", tuple(MAIN_SIGNALS), metrics=metrics,
    options=(Option("--joint", "joint", "joint on the rig, 1..4 (default 1)", convert=int),
             Option("--velocity-deg", "velocity_deg", "rig speed [deg/s], signed (default 10)", convert=float)))
