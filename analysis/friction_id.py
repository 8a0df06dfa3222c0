"""Friction identification (paper A Section 2, Tab. 1, Tab. 2, Fig. 5).

1. ``simulate_experiment``: each joint of the arm (alone on a rig: flexible joint + its link
   inertia) tracks a constant-velocity ramp under a high-gain PD; the friction at that velocity
   is the mean motor torque command minus the mean torque-sensor reading over the steady part
   (covering whole periods of the position ripple). 16 velocities x 3 trials x 2 directions.
2. ``fit``: the three models of the paper with scipy's least squares, per joint and direction,
   on the per-velocity means (16 points: the paper's RMSE = sqrt(SSE / (n - DOF)) with n = 16):
   kinetic + viscous (2), cubic (4), Stribeck a exp(-b v) + c v + d (4, Eq. 6), with parameter
   standard errors from the Jacobian.
3. ``extrapolation``: refit on the first 14 velocities and compare with the 16-point fit beyond
   the 14th velocity (Fig. 5).
4. ``read_csv`` / ``identify``: the same fits on a user's measurements, written as
   friction_fit.json, friction_table.md and friction_fit.png.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from components.block import ModelError

PAPER_VELOCITIES_DEG = (0.5, 1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 18, 20, 25, 30)  # deg/s, paper A Sec. 2
DIRECTIONS = ("positive", "negative")


@dataclass(frozen=True)
class Measurement:
    joint: str
    velocity: float  # rad/s, signed
    torque: float  # N.m
    direction: str  # positive | negative
    trial: int = 0
    line: int = 0  # source line in a CSV file (0: simulated)


# ----------------------------------------------------------------------------------------
# models
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelSpec:
    name: str
    names: tuple[str, ...]
    f: Callable[..., np.ndarray]


def _viscous(v: np.ndarray, c: float, d: float) -> np.ndarray:
    return c * v + d


def _cubic(v: np.ndarray, k0: float, k1: float, k2: float, k3: float) -> np.ndarray:
    return k0 + k1 * v + k2 * v**2 + k3 * v**3


def _stribeck(v: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    return a * np.exp(-b * v) + c * v + d  # paper A Eq. 6


MODELS = {
    "viscous": ModelSpec("viscous", ("c", "d"), _viscous),
    "cubic": ModelSpec("cubic", ("k0", "k1", "k2", "k3"), _cubic),
    "stribeck": ModelSpec("stribeck", ("a", "b", "c", "d"), _stribeck),
}


@dataclass
class Fit:
    model: str
    params: dict[str, float]
    stderr: dict[str, float]
    dof: int
    sse: float
    rmse: float
    n: int

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return MODELS[self.model].f(np.asarray(v, float), *self.params.values())

    def as_json(self) -> dict[str, Any]:
        return {"params": self.params, "stderr": self.stderr, "dof": self.dof, "sse": self.sse,
                "rmse": self.rmse, "n": self.n}


def fit(v: Sequence[float], T: Sequence[float], model: str, direction: str, where: str = "") -> Fit:
    """Least-squares fit of one model to one direction's (velocity, torque) points."""
    v, T = np.asarray(v, float), np.asarray(T, float)
    spec = MODELS[model]
    p = len(spec.names)
    if len(v) < p + 1:
        raise ModelError(f"{where or 'friction fit'}: {len(v)} velocities, the {model} model needs at "
                         f"least {p + 1} (it has {p} parameters)")
    if model in ("viscous", "cubic"):  # linear in the parameters: exact least squares
        A = np.vander(v, p, increasing=True)
        coef, *_ = np.linalg.lstsq(A, T, rcond=None)
        x = coef[::-1] if model == "viscous" else coef  # viscous: (c, d) = (slope, offset)
        jac = A[:, ::-1] if model == "viscous" else A
    else:
        x, jac = _fit_stribeck(v, T, direction)
    resid = spec.f(v, *x) - T
    sse = float(resid @ resid)
    rmse = math.sqrt(sse / (len(v) - p))
    try:
        cov = sse / (len(v) - p) * np.linalg.inv(jac.T @ jac)
        se = np.sqrt(np.abs(np.diag(cov)))
    except np.linalg.LinAlgError:
        se = np.full(p, np.inf)
    return Fit(model, dict(zip(spec.names, map(float, x))), dict(zip(spec.names, map(float, se))), p, sse,
               rmse, len(v))


def _fit_stribeck(v: np.ndarray, T: np.ndarray, direction: str) -> tuple[np.ndarray, np.ndarray]:
    """Multi-start bounded fit; b >= 0 for positive velocities, b <= 0 for negative ones, so that
    a exp(-b v) is the low-speed (Stribeck) excess that decays with |v| (as in paper A Tab. 2)."""
    sgn = 1.0 if direction == "positive" else -1.0
    order = np.argsort(np.abs(v))
    hi = order[len(v) // 2:]
    c0, d0 = np.polyfit(v[hi], T[hi], 1)
    a0 = T[order[0]] - (c0 * v[order[0]] + d0)
    vmax = np.max(np.abs(v))
    lo, up = ([-np.inf, 0.0, -np.inf, -np.inf], [np.inf, np.inf, np.inf, np.inf]) if sgn > 0 else \
        ([-np.inf, -np.inf, -np.inf, -np.inf], [np.inf, 0.0, np.inf, np.inf])
    best = None
    for scale in (1.0, 3.0, 10.0, 30.0, 100.0, 300.0):
        x0 = [a0, sgn * scale / vmax, c0, d0]
        res = least_squares(lambda x: _stribeck(v, *x) - T, x0, bounds=(lo, up), method="trf",
                            x_scale="jac", max_nfev=2000)
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    return best.x, best.jac


def fit_all(points: Sequence[Measurement], where: str = "") -> dict[str, dict[str, dict[str, Fit]]]:
    """{joint: {direction: {model: Fit}}} on per-velocity means."""
    out: dict[str, dict[str, dict[str, Fit]]] = {}
    for joint, direction, v, T in grouped(points):
        label = f"{where}joint {joint}, {direction} direction"
        out.setdefault(joint, {})[direction] = {m: fit(v, T, m, direction, label) for m in MODELS}
    return out


def grouped(points: Sequence[Measurement]) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(joint, direction, velocities sorted by |v|, mean torque at each) per joint and direction."""
    groups: dict[tuple[str, str], dict[float, list[float]]] = {}
    for m in points:
        groups.setdefault((m.joint, m.direction), {}).setdefault(round(m.velocity, 12), []).append(m.torque)
    out = []
    for (joint, direction), by_v in sorted(groups.items()):
        vs = np.array(sorted(by_v, key=abs))
        out.append((joint, direction, vs, np.array([np.mean(by_v[v]) for v in vs])))
    return out


def extrapolation(v: np.ndarray, T: np.ndarray, direction: str, n_first: int = 14) -> dict[str, dict[str, float]]:
    """Per model: how far the fit on the first ``n_first`` velocities strays from the fit on all,
    over [v_n_first, v_last] (Fig. 5), in N.m and relative to the full fit's torque there."""
    out = {}
    grid = np.linspace(v[n_first - 1], v[-1], 50)
    for m in MODELS:
        full, part = fit(v, T, m, direction), fit(v[:n_first], T[:n_first], m, direction)
        gap = np.abs(part(grid) - full(grid))
        out[m] = {"max_divergence_nm": float(gap.max()),
                  "relative": float(gap.max() / max(np.max(np.abs(full(grid))), 1e-12)),
                  "at_last_velocity_nm": float(abs(part(v[-1:]) - full(v[-1:]))[0])}
    return out


# ----------------------------------------------------------------------------------------
# the simulated experiment
# ----------------------------------------------------------------------------------------
@dataclass
class Rig:
    """One joint on the identification rig, built once and re-run with new parameter values."""

    joint: int
    diagram: Any
    link_inertia: float
    ripple_period_rad: float = field(default=0.0)


def build_rig(params: str, joint: int, motor: str = "lag") -> Rig:
    from components import params as param_sets
    from components.control import RampTrackingPD
    from components.physics import Inertia, Manipulator
    from systems.arm import flexible_joint
    from systems.diagram import Diagram

    data = param_sets.load(params)
    arm = Manipulator.from_params(params)
    J = float(arm.mass_matrix(np.zeros(arm.n))[joint, joint])
    d = Diagram(f"friction_rig_j{joint + 1}")
    d.add(flexible_joint("joint", data, joint, motor, sensor_period=1e-4))
    d.add(Inertia("link", J=J))
    B = float(np.atleast_1d(data["joint"]["motor_side_inertia_kgm2"])[joint])
    d.add(RampTrackingPD("pd", kd=100.0 * B, kp=2000.0 * B))
    d.connect("joint.theta_meas", "pd.theta")
    d.connect("pd.tau", "joint.tau_m")
    d.connect("joint.link", "link.flange")
    ratio = float(data["joint"]["gear_ratio"])
    periods = float(data.get("friction", {}).get("ripple_periods_per_rev", 2.0))
    return Rig(joint, d, J, 2 * np.pi / (periods * ratio))


def run_point(rig: Rig, velocity: float, trial: int, seed: int = 1) -> float:
    """Friction [N.m] at one signed velocity: mean(command) - mean(sensor) at steady speed."""
    d = rig.diagram
    t_ramp, settle = 0.3, 0.4
    window = max(1.0, 2 * rig.ripple_period_rad / abs(velocity))
    window = min(window, 6.0)
    theta0 = 0.01 * trial  # each trial starts elsewhere on the ripple
    d.set("pd.v_ref", velocity)
    d.set("pd.theta0", theta0)
    d.set("joint/hd.theta0", theta0)
    d.set("link.phi0", theta0)
    d.set("joint/tsens.seed", float(1 + (seed * 7919 + rig.joint * 1009 + trial * 101
                                         + (velocity > 0) * 13 + int(abs(velocity) * 1e5)) % 2147483645))
    t_end = round((t_ramp + settle + window) / 1e-3) * 1e-3
    r = d.simulate(t_end=t_end, step=1e-4, output_step=1e-3)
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


# ----------------------------------------------------------------------------------------
# measured data
# ----------------------------------------------------------------------------------------
DIRECTION_ALIASES = {"+": "positive", "-": "negative", "pos": "positive", "neg": "negative"}
VELOCITY_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180, "rpm": 2 * math.pi / 60}
TORQUE_UNITS = {"N.m": 1.0, "Nm": 1.0, "N m": 1.0, "mN.m": 1e-3, "mNm": 1e-3}


def _column(header: list[str], name: str, units: dict[str, float], default: str, path: Path) -> tuple[int, float]:
    for i, h in enumerate(header):
        base, _, rest = h.strip().partition("[")
        if base.strip().lower() == name:
            unit = rest.rstrip("]").strip() if rest else default
            if unit not in units:
                raise ModelError(f"{path}: column '{h}': unit [{unit}] is not one of {', '.join(units)}")
            return i, units[unit]
    raise ModelError(f"{path}: no '{name}' column (header: {', '.join(header)})")


def read_csv(path: str | Path) -> list[Measurement]:
    """Measurements from CSV: velocity [rad/s], torque [N.m], optional joint and direction;
    ``velocity[deg/s]``-style headers are converted. Errors name the file and line."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"measurement file not found: {path}")
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ModelError(f"{path}: not a readable CSV file: {exc}") from None
    rows = [(i + 1, r) for i, r in enumerate(rows) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ModelError(f"{path}: empty file")
    (_, header), data = rows[0], rows[1:]
    iv, fv = _column(header, "velocity", VELOCITY_UNITS, "rad/s", path)
    it, ft = _column(header, "torque", TORQUE_UNITS, "N.m", path)
    lower = [h.strip().lower() for h in header]
    ij = lower.index("joint") if "joint" in lower else None
    idr = lower.index("direction") if "direction" in lower else None
    out = []
    for line, r in data:
        if len(r) != len(header):
            raise ModelError(f"{path}, line {line}: {len(r)} fields, expected {len(header)}")
        try:
            v, T = float(r[iv]) * fv, float(r[it]) * ft
        except ValueError:
            raise ModelError(f"{path}, line {line}: velocity '{r[iv]}' or torque '{r[it]}' is not a number") from None
        if not (math.isfinite(v) and math.isfinite(T)):
            raise ModelError(f"{path}, line {line}: velocity and torque must be finite numbers")
        if idr is not None:
            direction = r[idr].strip().lower()
            direction = DIRECTION_ALIASES.get(direction, direction)
            if direction not in DIRECTIONS:
                raise ModelError(f"{path}, line {line}: direction '{r[idr]}' must be positive or negative")
        else:
            direction = "positive" if v > 0 else "negative"
        if v == 0 or (v > 0) != (direction == "positive"):
            raise ModelError(f"{path}, line {line}: velocity {r[iv]} cannot be fitted in the {direction} "
                             "direction (zero or opposite sign)")
        joint = r[ij].strip() if ij is not None else "1"
        out.append(Measurement(joint or "1", v, T, direction, 0, line))
    if not out:
        raise ModelError(f"{path}: no data rows")
    return out


def write_csv(points: Sequence[Measurement], path: Path) -> None:
    from systems.results import atomic_write

    with atomic_write(path) as f:
        f.write("joint,direction,trial,velocity[rad/s],torque[N.m]\n")
        for m in points:
            f.write(f"{m.joint},{m.direction},{m.trial},{m.velocity!r},{m.torque!r}\n")


# ----------------------------------------------------------------------------------------
# reports
# ----------------------------------------------------------------------------------------
def identify(points: Sequence[Measurement], out: str | Path, source: str = "") -> dict[str, Any]:
    """Fit, compare extrapolation, and write friction_fit.json, friction_table.md, friction_fit.png."""
    from systems.results import atomic_write

    out = Path(out)
    fits = fit_all(points, f"{source}: " if source else "")
    extra = {}
    for joint, direction, v, T in grouped(points):
        if len(v) >= 16:
            extra.setdefault(joint, {})[direction] = extrapolation(v, T, direction)
    doc = {"source": source, "velocity_unit": "rad/s", "torque_unit": "N.m",
           "joints": {j: {d: {m: f.as_json() for m, f in by_m.items()} for d, by_m in by_d.items()}
                      for j, by_d in fits.items()},
           "extrapolation_14_of_16": extra}
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "friction_fit.json") as f:
        json.dump(doc, f, indent=2)
    with atomic_write(out / "friction_table.md") as f:
        f.write(markdown_tables(fits, extra))
    plot_fits(points, fits, out / "friction_fit.png")
    return doc


def markdown_tables(fits: dict[str, dict[str, dict[str, Fit]]], extra: dict[str, Any]) -> str:
    lines = ["# Friction fits", "", "Like paper A Tab. 1: SSE [N^2 m^2] and RMSE [N m] = sqrt(SSE / (n - DOF)) "
             "on the per-velocity means.", "",
             "| joint | direction | viscous SSE | RMSE | cubic SSE | RMSE | Stribeck SSE | RMSE |",
             "|---|---|---|---|---|---|---|---|"]
    for j, by_d in fits.items():
        for d, by_m in by_d.items():
            cells = " | ".join(f"{by_m[m].sse:.4g} | {by_m[m].rmse:.4g}" for m in MODELS)
            lines.append(f"| {j} | {d} | {cells} |")
    lines += ["", "Like paper A Tab. 2: Stribeck coefficients T(v) = a exp(-b v) + c v + d (v in rad/s, T in N m),"
              " with standard errors.", "", "| direction | joint | a | b | c | d |", "|---|---|---|---|---|---|"]
    for d in DIRECTIONS:
        for j, by_d in fits.items():
            if d in by_d:
                s = by_d[d]["stribeck"]
                lines.append(f"| {'+' if d == 'positive' else '-'} | {j} | " + " | ".join(
                    f"{s.params[k]:.4g} ± {s.stderr[k]:.2g}" for k in "abcd") + " |")
    if extra:
        lines += ["", "Extrapolation (Fig. 5): fit on the first 14 velocities vs all 16, largest gap beyond "
                  "the 14th velocity [N m].", "",
                  "| joint | direction | viscous | cubic | Stribeck | cubic / Stribeck |",
                  "|---|---|---|---|---|---|"]
        for j, by_d in extra.items():
            for d, e in by_d.items():
                ratio = e["cubic"]["max_divergence_nm"] / max(e["stribeck"]["max_divergence_nm"], 1e-12)
                lines.append(f"| {j} | {d} | " + " | ".join(f"{e[m]['max_divergence_nm']:.3g}" for m in MODELS)
                             + f" | {ratio:.3g} |")
    return "\n".join(lines) + "\n"


def plot_fits(points: Sequence[Measurement], fits: dict[str, dict[str, dict[str, Fit]]], path: Path) -> None:
    """Fig. 5 style: data (deg/s on the axis), the three fits, and the 14-point refits dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from systems.results import save_png

    groups = grouped(points)
    joints = sorted({g[0] for g in groups})
    fig, axes = plt.subplots(1, len(joints), figsize=(4.2 * len(joints), 3.6), squeeze=False)
    colors = {"viscous": "tab:gray", "cubic": "tab:red", "stribeck": "tab:blue"}
    for ax, joint in zip(axes[0], joints):
        for j, direction, v, T in groups:
            if j != joint:
                continue
            raw = [m for m in points if m.joint == j and m.direction == direction]
            ax.plot(np.rad2deg([m.velocity for m in raw]), [m.torque for m in raw], ".", color="k", ms=3)
            grid = np.linspace(v[0], 1.17 * v[-1], 200)  # from the slowest measured speed
            for m, f in fits[j][direction].items():
                ax.plot(np.rad2deg(grid), f(grid), color=colors[m], lw=1.2,
                        label=m if direction == "positive" else None)
                if len(v) >= 16 and m != "viscous":
                    part = fit(v[:14], T[:14], m, direction)
                    ax.plot(np.rad2deg(grid), part(grid), "--", color=colors[m], lw=1.0,
                            label=f"{m} (first 14)" if direction == "positive" else None)
        lo = min(m.torque for m in points if m.joint == joint)
        hi = max(m.torque for m in points if m.joint == joint)
        ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
        ax.set_title(f"joint {joint}")
        ax.set_xlabel("velocity [deg/s]")
        ax.set_ylabel("friction torque [N m]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def write_stribeck_parameter_set(fits: dict[str, dict[str, dict[str, Fit]]], base: str, path: Path) -> Path:
    """A copy of parameter set ``base`` whose [friction] is the identified Stribeck model."""
    from components import params as param_sets
    from systems.results import atomic_write

    src = param_sets.resolve(base).read_text().splitlines()
    kept, skip = [], False
    for line in src:
        if line.strip().startswith("["):
            skip = line.strip() == "[friction]"
        if not skip:
            kept.append(line)
    joints = sorted(fits, key=lambda s: int(s) if s.isdigit() else s)

    def rows(direction: str) -> str:
        return "[" + ", ".join("[" + ", ".join(f"{fits[j][direction]['stribeck'].params[k]!r}" for k in "abcd")
                               + "]" for j in joints) + "]"

    kept += ["", "[friction]", "# identified by jointsim identify (paper A Eq. 6: a exp(-b v) + c v + d, v in rad/s)",
             'model = "stribeck"', f"stribeck_pos = {rows('positive')}", f"stribeck_neg = {rows('negative')}"]
    with atomic_write(path) as f:
        f.write("\n".join(kept) + "\n")
    return path
