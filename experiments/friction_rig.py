"""One joint of the arm alone on the friction identification rig (paper A Sec. 2): the flexible joint
with its link inertia tracks a constant-velocity ramp under a high-gain PD; at steady speed the
friction is the mean motor torque command minus the mean torque-sensor reading, compared with the
drive's own friction law at that speed (averaged over the position ripple, zero load). One point of
`jointsim identify --simulate`, run and judged on its own; ``simulate_experiment`` runs them all
(paper A Sec. 2: 16 velocities x 3 trials x 2 directions per joint) for analysis.friction_id to fit."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from jointsim.analysis.friction_id import PAPER_VELOCITIES_DEG, Measurement
from jointsim.analysis.steady import steady_state
from jointsim.components import params as param_sets
from jointsim.components import rotational
from jointsim.components.block import ModelError
from jointsim.components.control import RampTrackingPD
from jointsim.components.physics import Manipulator
from jointsim.systems.arm import flexible_joint
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment, Option
from jointsim.systems.run_config import RunConfig

T_RAMP, SETTLE = 0.3, 0.4  # s: the reference ramps up, then the speed settles (as friction_id.run_point)
MAIN_SIGNALS = ["pd.theta_ref", "link.w", "pd.tau", "joint.tau_meas"]


# ----------------------------------------------------------------------------------------
# the whole experiment (jointsim identify --simulate): every joint, velocity, direction, trial
# ----------------------------------------------------------------------------------------
@dataclass
class Rig:
    """One joint on the identification rig, built once and re-run with new parameter values."""

    joint: int
    diagram: Any
    link_inertia: float
    ripple_period_rad: float = field(default=0.0)
    trial_spread_nm: float = 0.0  # std of the kinetic level from one measurement to the next
    ratio: float = 1.0  # the gear ratio (the rotor turns ratio times the link side)


def build_rig(params: str, joint: int, motor: str = "lag") -> Rig:
    data = param_sets.load(params)
    arm = Manipulator.from_params(params)
    J = float(arm.mass_matrix(np.zeros(arm.n))[joint, joint])
    d = Diagram(f"friction_rig_j{joint + 1}")
    d.add(flexible_joint("joint", data, joint, motor, sensor_period=1e-4))
    d.add(rotational.Inertia("link", J=J))  # the link: one network with the joint's elements
    B = float(np.atleast_1d(data["joint"]["motor_side_inertia_kgm2"])[joint])
    d.add(RampTrackingPD("pd", kd=100.0 * B, kp=2000.0 * B))
    d.connect("joint.theta_meas", "pd.theta")
    d.connect("pd.tau", "joint.tau_m")
    d.connect("joint.link", "link.flange_a")
    ratio = float(data["joint"]["gear_ratio"])
    periods = float(data.get("friction", {}).get("ripple_periods_per_rev", 2.0))
    spread = data.get("friction", {}).get("trial_spread_Nm", 0.0)  # one value or one per joint
    spread = float(np.atleast_1d(spread)[joint] if np.ndim(spread) else spread)
    return Rig(joint, d, J, 2 * np.pi / (periods * ratio), spread, ratio)


def level_variation(rig: Rig, seed_value: float) -> dict[str, Any]:
    """This measurement's kinetic level (the drive's trial-to-trial spread, drawn from the run's seed):
    run-time values of the drive's friction law, {} without a spread."""
    if not rig.trial_spread_nm:
        return {}
    law = rig.diagram._leaf_block("joint/friction").friction
    delta = float(np.random.default_rng(int(seed_value)).normal(0.0, rig.trial_spread_nm))
    return {f"joint/friction.{k}": v for k, v in law.level_shift(law.default_values(), delta).items()}


def run_point(rig: Rig, velocity: float, trial: int, seed: int = 1) -> float:
    """Friction [N.m] at one signed velocity: mean(command) - mean(sensor) at steady speed."""
    d = rig.diagram
    t_ramp, settle = 0.3, 0.4
    window = max(1.0, 2 * rig.ripple_period_rad / abs(velocity))
    window = min(window, 6.0)
    theta0 = 0.01 * trial  # each trial starts elsewhere on the ripple
    seed_value = float(1 + (seed * 7919 + rig.joint * 1009 + trial * 101 + (velocity > 0) * 13
                            + int(abs(velocity) * 1e5)) % 2147483645)
    params = {"pd.v_ref": velocity, "pd.theta0": theta0, "joint/rotor.phi_start": rig.ratio * theta0,
              "link.phi_start": theta0,
              "joint/tsens.seed": seed_value} | level_variation(rig, seed_value)  # run-time values: the rig
    # is built once and never changed
    t_end = round((t_ramp + settle + window) / 1e-3) * 1e-3
    r = d.simulate(t_end=t_end, step=1e-4, output_step=1e-3, params=params)
    steady = r.time >= t_ramp + settle
    return float(np.mean(r["pd.tau"][steady]) - np.mean(r["joint.tau_meas"][steady]))


def simulate_experiment(params: str = "sooss_4dof", joints: Sequence[int] = (0, 1, 2, 3), trials: int = 3,
                        velocities_deg: Sequence[float] = PAPER_VELOCITIES_DEG, motor: str = "lag",
                        progress: bool = True) -> list[Measurement]:
    """The paper's experiment in simulation: len(velocities) x trials x 2 directions per joint."""
    out = []
    total = len(joints) * len(velocities_deg) * trials * 2
    done = 0
    for j in joints:
        rig = build_rig(params, j, motor)
        for direction, sgn in (("positive", 1.0), ("negative", -1.0)):
            for vdeg in velocities_deg:
                v = sgn * np.deg2rad(vdeg)
                for k in range(trials):
                    out.append(Measurement(str(j + 1), float(v), run_point(rig, v, k), direction, k))
                    done += 1
                    if progress:
                        sys.stderr.write(f"\ridentification runs: {done}/{total}")
                        sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    return out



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
    d.run = RunConfig(t_end=round((T_RAMP + SETTLE + window) / 1e-3) * 1e-3, step=1e-4, output_step=1e-3)
    return d


def law_at(diagram: Diagram, velocity: float, values: dict[str, Any]) -> float:
    """The drive's kinetic friction [N.m] at ``velocity`` [rad/s], zero load, averaged over one period
    of its position ripple: what the rig's measurement should find."""
    friction = diagram._leaf_block("joint/friction").friction
    theta = ca.SX.sym("theta")
    p = {k: ca.DM(np.asarray(v, float)) for k, v in values.items()}
    f = ca.Function("kinetic", [theta], [friction.kinetic(ca.DM(velocity), p, {"tau": 0.0, "theta": theta})])
    per_turn = friction.ripple_periods * friction.ratio  # paper B Eq. 16
    grid = np.linspace(0.0, 2 * np.pi / per_turn, 64, endpoint=False) if per_turn else np.zeros(1)
    return float(np.mean(np.asarray(f.map(grid.size)(grid)).ravel()))


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    """The measured friction (only when the speed settled), the law's value and their gap."""
    v = float(result.block_values(diagram, "pd")["v_ref"])
    start = T_RAMP + SETTLE
    speed = steady_state(result.time, result["link.w"], start, rel_band=0.05, min_window=0.5)
    window = result.time >= start
    measured = float(np.mean(result["pd.tau"][window]) - np.mean(result["joint.tau_meas"][window]))
    law = law_at(diagram, v, result.block_values(diagram, "joint/friction"))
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


def known_law(params: str, joints: Sequence[int]) -> Any:
    """The law the rig's drives follow (analysis.friction_id.KnownLaw): paper A Eq. 6's coefficients
    per joint (1-based keys) and direction when the set's friction is of that form."""
    from jointsim.analysis.friction_id import KnownLaw
    from jointsim.components.physics.friction import Stribeck, from_params

    data = param_sets.load(params)
    section = data.get("friction", {})
    ratio = float(data["joint"]["gear_ratio"])
    laws = {j: from_params(section, j, ratio) for j in joints}
    if not all(isinstance(law, Stribeck) for law in laws.values()):
        model = section.get("model", "none")
        return KnownLaw(f"the '{model}' friction of parameter set {params}")
    given = {}
    for j, law in laws.items():
        values = law.default_values()
        given[str(j + 1)] = {"positive": tuple(values["fr_pos"]), "negative": tuple(values["fr_neg"])}
    return KnownLaw(f"paper A Eq. 6 as parameter set {params} gives it", given,
                    float(section.get("stribeck_torque_unit_Nm", 1.0)))


def identify(out: Path, data: str | None = None, simulate: bool = False, params: str = "paper_a_drives",
             joints: str = "1,2,3,4", trials: int = 3) -> int:
    """``jointsim identify``: paper A's fits of measured data (``data``, a CSV) or of this rig's
    simulated experiment (``simulate``: ``trials`` per velocity and direction on ``joints``, 1-based,
    of parameter set ``params``), written into the folder ``out`` and summarised on stdout."""
    import time

    from jointsim.analysis import friction_id as fid
    from jointsim.systems.outputs import output_folder

    if bool(data) == bool(simulate):
        raise ModelError("identify: give either a DATA.csv file or --simulate")
    if simulate:
        try:
            chosen = [int(j) - 1 for j in joints.split(",")]
        except ValueError:
            raise ModelError(f"--joints '{joints}': expected numbers like 1,2,3,4") from None
        if trials < 1:
            raise ModelError(f"--trials must be >= 1, got {trials}")
        points = simulate_experiment(params, chosen, trials, progress=sys.stderr.isatty())
        source = f"simulated experiment on {params}"
    else:
        started = time.perf_counter()
        points = fid.read_csv(data)  # type: ignore[arg-type]
        source = str(data)
        print(f"read {len(points):,} measurements from {source} in {time.perf_counter() - started:.1f} s; "
              "fitting the friction models", file=sys.stderr, flush=True)  # a large file takes seconds
    with output_folder(out) as stage:
        doc, fits = fid.identify(points, stage, source, known_law(params, chosen) if simulate else None)
        written = ["friction_fit.json", "friction_table.md", "friction_fit.png"]
        if simulate:
            fid.write_csv(points, stage / "measurements.csv")
            written.append("measurements.csv")
        if simulate and sorted(doc["joints"]) == ["1", "2", "3", "4"]:
            try:
                fid.write_stribeck_parameter_set(fits, params, stage / "friction_params.toml")
                written.append("friction_params.toml")
            except ModelError as exc:
                print(f"jointsim: {exc}", file=sys.stderr)
        table = (stage / "friction_table.md").read_text()
    print(table)
    for line in fid.summary_lines(fits):
        print(line)
    for name in written:
        print(f"  wrote {out / name}")
    return 0
