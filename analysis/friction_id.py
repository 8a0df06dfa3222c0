"""Friction identification (paper A Section 2, Tab. 1, Tab. 2, Fig. 5).

1. The measurements: a user's CSV (``read_csv``) or the simulated experiment on the arm's joints
   (``jointsim.experiments.friction_rig.simulate_experiment``, 16 velocities x 3 trials x 2
   directions).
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components import params as param_sets
from jointsim.components.block import ModelError
from jointsim.components.physics import friction
from jointsim.systems.results import atomic_write, save_png
from scipy.optimize import least_squares

from .paper_table import PaperRow
from .paper_table import markdown as paper_markdown

PAPER_VELOCITIES_DEG = (0.5, 1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 18, 20, 25, 30)  # deg/s, paper A Sec. 2
DIRECTIONS = ("positive", "negative")
# paper A Tab. 1: SSE per joint of the viscous, cubic and Stribeck fits [N^2 m^2]
PAPER_TAB1_SSE = {"1": (20.62, 3.059, 3.101), "2": (51.55, 38.630, 39.110), "3": (33.55, 3.155, 5.437),
                  "4": (96.53, 5.351, 5.916)}


@dataclass(frozen=True, slots=True)  # slots: a million measurements of a large file in ~100 MB, not ~300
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
    """A friction law as the fit sees it: coefficient names, the curve, and a starting point."""

    name: str
    names: tuple[str, ...]
    f: Callable[..., np.ndarray]
    linear: bool
    start: dict[str, tuple[float, ...]]  # direction -> the law's default coefficients


def _spec(law: type[friction.CurveFriction]) -> ModelSpec:
    """The fit's view of a plant friction law: the same curve, evaluated on numpy arrays."""
    model = law()
    values = {prm.name: prm.default for prm in model.parameters}
    start = {d: tuple(float(k) for k in model.coefficient_values(values, s)) for d, s in (("positive", 1),
                                                                                      ("negative", -1))}
    return ModelSpec(law.name, law.coefficients, law.curve, law.linear, start)


# every curve law of the plant is fitted (paper A's three: viscous, cubic, Stribeck Eq. 6)
MODELS = {law.name: _spec(law) for law in friction.MODELS.values()
          if isinstance(law, type) and issubclass(law, friction.CurveFriction)}
PAPER_MODELS = ("viscous", "cubic", "stribeck")  # paper A's three: the columns of its Tab. 1 and Fig. 5


@dataclass
class Fit:
    """One model fitted to one direction's points, with what the data can and cannot tell."""

    model: str
    params: dict[str, float]
    stderr: dict[str, float]
    dof: int
    sse: float
    rmse: float
    n: int
    correlation: list[list[float]] = field(default_factory=list)  # of the coefficients, from the Jacobian
    velocity_range: tuple[float, float] = (0.0, math.inf)  # |v| of the data [rad/s]: where the fit is valid
    torque_max: float = math.inf  # largest |torque| in the data [N.m]
    unidentifiable: dict[str, str] = field(default_factory=dict)  # coefficient -> why the data cannot fix it

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return MODELS[self.model].f(np.asarray(v, float), *self.params.values())

    @property
    def identifiable(self) -> bool:
        return not self.unidentifiable

    @property
    def breakaway_nm(self) -> float:
        """|T(0+)|: the torque the fit implies at the start of motion (extrapolated below the data)."""
        sgn = 1.0 if self.params.get("b", self.params.get("c", 0.0)) >= 0 else -1.0
        return float(abs(self(np.array([sgn * 1e-12]))[0]))

    def plant_refusal(self, factor: float = 2.0) -> str:
        """Why this fit must not be used as a plant model ('' when it may): a breakaway torque far above
        every measured torque is an extrapolation artefact, not friction the data showed."""
        if self.breakaway_nm > factor * self.torque_max:
            return (f"implies {self.breakaway_nm:.4g} N.m at the start of motion, more than {factor:g}x the "
                    f"largest measured torque {self.torque_max:.4g} N.m")
        return ""

    def as_json(self) -> dict[str, Any]:
        return {"params": self.params, "stderr": self.stderr, "dof": self.dof, "sse": self.sse,
                "rmse": self.rmse, "n": self.n, "correlation": self.correlation,
                "valid_velocity_rad_per_s": list(self.velocity_range), "torque_max_nm": self.torque_max,
                "identifiable": self.identifiable, "unidentifiable": self.unidentifiable,
                "breakaway_nm": self.breakaway_nm, "plant_model_refused": self.plant_refusal() or None}


RELATIVE_SE_LIMIT = 1.0  # a coefficient whose standard error exceeds its magnitude is not fixed by the data
CORRELATION_LIMIT = 0.999  # two coefficients this correlated are not separable from the data


def fit(v: Sequence[float], T: Sequence[float], model: str, direction: str, where: str = "") -> Fit:
    """Least-squares fit of one model to one direction's (velocity, torque) points, with standard
    errors, correlations and a note on every coefficient the data cannot identify."""
    v, T = np.asarray(v, float), np.asarray(T, float)
    spec = MODELS[model]
    p = len(spec.names)
    if len(v) < p + 1:
        raise ModelError(f"{where or 'friction fit'}: {len(v)} velocities, the {model} model needs at "
                         f"least {p + 1} (it has {p} parameters)")
    notes: dict[str, str] = {}
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(T))):
        raise ModelError(f"{where or 'friction fit'}: velocities and torques must be finite numbers")
    try:
        if spec.linear:  # linear in the coefficients: exact least squares on the curve's columns
            A = np.column_stack([spec.f(v, *unit) * np.ones_like(v) for unit in np.eye(p)])
            x, *_ = np.linalg.lstsq(A, T, rcond=None)
            jac = A
        elif model == "stribeck":
            x, jac, notes = _fit_stribeck(v, T, direction)
        else:  # any other curve law: unbounded least squares from its default coefficients
            res = least_squares(lambda k: spec.f(v, *k) - T, spec.start[direction], x_scale="jac", max_nfev=2000)
            x, jac = res.x, res.jac
    except (np.linalg.LinAlgError, ValueError) as exc:  # "SVD did not converge" on huge values
        raise ModelError(f"{where or 'friction fit'}: the {model} fit failed on these data ({exc}); "
                         f"|v| up to {np.max(np.abs(v)):.3g} rad/s, |T| up to {np.max(np.abs(T)):.3g} N.m") from None
    resid = spec.f(v, *x) - T
    sse = float(resid @ resid)
    rmse = math.sqrt(sse / (len(v) - p))
    se, corr = _uncertainty(jac, sse / (len(v) - p))
    for i, name in enumerate(spec.names):
        if not np.isfinite(se[i]):
            notes.setdefault(name, "no standard error: the data do not constrain it")
        elif se[i] > RELATIVE_SE_LIMIT * abs(x[i]) and abs(x[i]) > 1e-12:
            notes.setdefault(name, f"standard error {se[i]:.3g} exceeds its value {x[i]:.4g}")
        for k in range(i):
            if abs(corr[i, k]) > CORRELATION_LIMIT:
                notes.setdefault(name, f"correlation {corr[i, k]:+.4f} with {spec.names[k]}: not separable")
    speeds = np.abs(v)
    return Fit(model, dict(zip(spec.names, map(float, x))), dict(zip(spec.names, map(float, se))), p, sse,
               rmse, len(v), corr.tolist(), (float(speeds.min()), float(speeds.max())),
               float(np.max(np.abs(T))), notes)


def _uncertainty(jac: np.ndarray, sigma2: float) -> tuple[np.ndarray, np.ndarray]:
    """Standard errors and correlation matrix of least-squares coefficients from the Jacobian."""
    p = jac.shape[1]
    try:
        cov = sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full(p, np.inf), np.eye(p)
    se = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return se, np.nan_to_num(corr, nan=0.0)


def _fit_stribeck(v: np.ndarray, T: np.ndarray, direction: str) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """Multi-start bounded fit; b >= 0 for positive velocities, b <= 0 for negative ones, so that
    a exp(-b v) is the low-speed (Stribeck) excess that decays with |v| (as in paper A Tab. 2).
    |b| is bounded by 1 / (lowest measured speed): a Stribeck velocity 1/|b| below every measured
    speed would be an excess the data never saw, extrapolated to any height at v -> 0 (issue 15: a
    free fit gave a + d = 116 N.m on a 9 N.m drive). A fit on that bound is flagged."""
    sgn = 1.0 if direction == "positive" else -1.0
    order = np.argsort(np.abs(v))
    hi = order[len(v) // 2:]
    c0, d0 = np.polyfit(v[hi], T[hi], 1)
    a0 = T[order[0]] - (c0 * v[order[0]] + d0)
    vmin, vmax = np.min(np.abs(v)), np.max(np.abs(v))
    b_max = 1.0 / vmin
    lo, up = ([-np.inf, 0.0, -np.inf, -np.inf], [np.inf, b_max, np.inf, np.inf]) if sgn > 0 else \
        ([-np.inf, -b_max, -np.inf, -np.inf], [np.inf, 0.0, np.inf, np.inf])
    best = None
    for scale in (1.0, 3.0, 10.0, 30.0, 100.0):
        x0 = [a0 * math.exp(min(scale * vmin / vmax, 1.0)), sgn * min(scale / vmax, 0.999 * b_max), c0, d0]
        res = least_squares(lambda x: friction.stribeck_curve(v, *x) - T, x0, bounds=(lo, up), method="trf",
                            x_scale="jac", max_nfev=2000)
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    notes = {}
    if abs(best.x[1]) >= 0.999 * b_max:
        vs = 1.0 / max(abs(best.x[1]), 1e-300)
        notes["b"] = (f"at its bound: the Stribeck velocity 1/|b| = {vs * 1e3:.3g} mrad/s would lie below the "
                      f"lowest measured speed {vmin * 1e3:.3g} mrad/s, so the data do not show where the "
                      "excess decays")
        notes["a"] = "with b at its bound, a is the excess at the lowest measured speed extrapolated to v = 0"
    return best.x, best.jac, notes


Groups = list[tuple[str, str, np.ndarray, np.ndarray]]  # grouped(): (joint, direction, speeds, mean torques)


def fit_all(points: Sequence[Measurement], where: str = "",
            groups: Groups | None = None) -> dict[str, dict[str, dict[str, Fit]]]:
    """{joint: {direction: {model: Fit}}} on per-velocity means (``groups``: grouped(points), if at hand)."""
    out: dict[str, dict[str, dict[str, Fit]]] = {}
    for joint, direction, v, T in groups if groups is not None else grouped(points):
        label = f"{where}joint {joint}, {direction} direction"
        out.setdefault(joint, {})[direction] = {m: fit(v, T, m, direction, label) for m in MODELS}
    return out


def grouped(points: Sequence[Measurement]) -> Groups:
    """(joint, direction, velocities sorted by |v|, mean torque at each) per joint and direction
    (vectorised: a million rows take a fraction of a second)."""
    if not points:
        return []
    keys = sorted({(m.joint, m.direction) for m in points})
    group = {k: i for i, k in enumerate(keys)}
    g = np.fromiter((group[(m.joint, m.direction)] for m in points), np.int64, len(points))
    v = np.round(np.fromiter((m.velocity for m in points), float, len(points)), 12)
    T = np.fromiter((m.torque for m in points), float, len(points))
    out = []
    for i, (joint, direction) in enumerate(keys):
        speeds, where = np.unique(v[g == i], return_inverse=True)
        sums = np.bincount(where, weights=T[g == i], minlength=len(speeds))
        means = sums / np.bincount(where, minlength=len(speeds))
        order = np.argsort(np.abs(speeds), kind="stable")
        out.append((joint, direction, speeds[order], means[order]))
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


def _number(text: str, line: int, path: Path, what: str) -> float:
    """A CSV field as a float; a field that is not a number is named with its line."""
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{path}, line {line}: {what} '{text}' is not a number") from None


def read_csv(path: str | Path) -> list[Measurement]:
    """Measurements from CSV: velocity [rad/s], torque [N.m], optional joint and direction;
    ``velocity[deg/s]``-style headers are converted. Errors name the file and line. Read row by
    row (a 30 MB file never sits in memory as text, rows and columns at once)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"measurement file not found: {path}")
    out: list[Measurement] = []
    names: dict[str, str] = {}  # one string object per joint name, shared by its measurements
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:  # a BOM is no header
            reader = csv.reader(f)
            header: list[str] | None = None
            for r in reader:
                line = reader.line_num
                if not r or r[0].lstrip().startswith("#"):
                    continue
                if header is None:
                    header = r
                    iv, fv = _column(header, "velocity", VELOCITY_UNITS, "rad/s", path)
                    it, ft = _column(header, "torque", TORQUE_UNITS, "N.m", path)
                    lower = [h.strip().lower() for h in header]
                    ij = lower.index("joint") if "joint" in lower else None
                    idr = lower.index("direction") if "direction" in lower else None
                    continue
                if len(r) != len(header):
                    raise ModelError(f"{path}, line {line}: {len(r)} fields, expected {len(header)}")
                v = _number(r[iv], line, path, "velocity") * fv
                T = _number(r[it], line, path, "torque") * ft
                if not (math.isfinite(v) and math.isfinite(T)):
                    raise ModelError(f"{path}, line {line}: velocity and torque must be finite numbers")
                if idr is not None:
                    raw = r[idr]
                    d = DIRECTION_ALIASES.get(raw.strip().lower(), raw.strip().lower())
                    if d not in DIRECTIONS:
                        raise ModelError(f"{path}, line {line}: direction '{raw}' must be positive or negative")
                else:
                    d = "positive" if v > 0 else "negative"
                if v == 0 or (v > 0) != (d == "positive"):
                    raise ModelError(f"{path}, line {line}: velocity {r[iv]} cannot be fitted in the "
                                     f"{d} direction (zero or opposite sign)")
                j = (r[ij].strip() or "1") if ij is not None else "1"
                out.append(Measurement(names.setdefault(j, j), v, T, DIRECTIONS[DIRECTIONS.index(d)], 0, line))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ModelError(f"{path}: not a readable CSV file: {exc}") from None
    if header is None:
        raise ModelError(f"{path}: empty file")
    if not out:
        raise ModelError(f"{path}: no data rows")
    return out


def write_csv(points: Sequence[Measurement], path: Path) -> None:
    with atomic_write(path) as f:
        f.write("joint,direction,trial,velocity[rad/s],torque[N.m]\n")
        for m in points:
            f.write(f"{m.joint},{m.direction},{m.trial},{m.velocity!r},{m.torque!r}\n")


# ----------------------------------------------------------------------------------------
# reports
# ----------------------------------------------------------------------------------------
def identify(points: Sequence[Measurement], out: str | Path,
             source: str = "") -> tuple[dict[str, Any], dict[str, dict[str, dict[str, Fit]]]]:
    """Fit, compare extrapolation, and write friction_fit.json, friction_table.md, friction_fit.png;
    returns (the JSON document, the fits). The points are grouped once (a million rows: ~1 s each time)."""
    out = Path(out)
    groups = grouped(points)
    fits = fit_all(points, f"{source}: " if source else "", groups)
    extra = {}
    for joint, direction, v, T in groups:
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
    plot_fits(points, fits, out / "friction_fit.png", groups)
    return doc, fits


def summary_lines(fits: dict[str, dict[str, dict[str, Fit]]], model: str = "stribeck") -> list[str]:
    """One line per joint: where the ``model`` fit is valid, what it implies at the start of motion,
    which coefficients the data cannot identify, and whether it may serve as a plant model."""
    lines = []
    for j, by_d in fits.items():
        parts = []
        for d, by_m in by_d.items():
            f = by_m[model]
            lo, hi = f.velocity_range
            sign = "+" if d == "positive" else "-"
            text = (f"{sign}: valid {lo * 1e3:.3g}..{hi * 1e3:.3g} mrad/s, RMSE {f.rmse:.3g} N.m, "
                    f"breakaway {f.breakaway_nm:.3g} N.m")
            if f.unidentifiable:
                text += "; not identifiable: " + "; ".join(f"{k} ({why})" for k, why in f.unidentifiable.items())
            if f.plant_refusal():
                text += f"; REFUSED as a plant model: {f.plant_refusal()}"
            parts.append(text)
        lines.append(f"joint {j} {model}: " + " | ".join(parts))
    return lines


def plant_refusals(fits: dict[str, dict[str, dict[str, Fit]]], model: str = "stribeck") -> list[str]:
    """Every joint and direction whose ``model`` fit must not become a plant model, with why."""
    return [f"joint {j} {d}: {by_m[model].plant_refusal()}" for j, by_d in fits.items()
            for d, by_m in by_d.items() if by_m[model].plant_refusal()]


def paper_rows(fits: dict[str, dict[str, dict[str, Fit]]], extra: dict[str, Any]) -> list[Any]:
    """Paper A Tab. 1 / Tab. 2 / Fig. 5 findings against these fits, verdicts computed."""

    keys = [(j, d) for j, by_d in fits.items() for d in by_d]
    n = len(keys)
    worst = sum(by["viscous"].sse > max(by["cubic"].sse, by["stribeck"].sse) for j, d in keys for by in [fits[j][d]])
    cubic = sum(fits[j][d]["cubic"].sse <= fits[j][d]["stribeck"].sse for j, d in keys)
    paper_cubic = sum(c <= s for _, c, s in PAPER_TAB1_SSE.values())
    rows = [PaperRow("viscous fit has the largest SSE (Tab. 1)", "4 of 4 joints", f"{worst} of {n} joint-directions",
                     "all", worst == n),
            PaperRow("cubic SSE at most Stribeck's (Tab. 1)", f"{paper_cubic} of 4 joints",
                     f"{cubic} of {n} joint-directions", "most", cubic * 2 > n,
                     "" if cubic * 2 > n else "our drives' friction is itself of Stribeck form (paper B Eq. 14), which "
                     "the Stribeck model fits better than a cubic; the paper's real drives were not")]
    ext = [(j, d, e) for j, by_d in extra.items() for d, e in by_d.items()]
    if ext:
        ratios = [e["cubic"]["max_divergence_nm"] / max(e["stribeck"]["max_divergence_nm"], 1e-12) for _, _, e in ext]
        rows.append(PaperRow("cubic refit on 14 of 16 speeds strays, Stribeck barely changes (Fig. 5)",
                             "markedly", f"cubic / Stribeck divergence {min(ratios):.3g}..{max(ratios):.3g}x",
                             ">= 5x in every joint-direction", min(ratios) >= 5.0))
    rows.append(PaperRow("Stribeck coefficients (Tab. 2)", "per joint, e.g. a = -41.97, c = 941.3 (joint 1 +)",
                         "see the table above", "-", None, "not comparable: Tab. 2 belongs to the paper's drives "
                         "(units not printed), our data come from the model's assumed friction or from your file"))
    return rows


def markdown_tables(fits: dict[str, dict[str, dict[str, Fit]]], extra: dict[str, Any]) -> str:
    lines = ["# Friction fits", "", "Like paper A Tab. 1: SSE [N^2 m^2] and RMSE [N m] = sqrt(SSE / (n - DOF)) "
             "on the per-velocity means.", "",
             "| joint | direction | viscous SSE | RMSE | cubic SSE | RMSE | Stribeck SSE | RMSE |",
             "|---|---|---|---|---|---|---|---|"]
    for j, by_d in fits.items():
        for d, by_m in by_d.items():
            cells = " | ".join(f"{by_m[m].sse:.4g} | {by_m[m].rmse:.4g}" for m in PAPER_MODELS)
            lines.append(f"| {j} | {d} | {cells} |")
    lines += ["", "Like paper A Tab. 2: Stribeck coefficients T(v) = a exp(-b v) + c v + d (v in rad/s, T in N m),"
              " with standard errors; * marks a coefficient the data cannot identify (see below). The fit is "
              "valid over the measured speeds only.", "",
              "| direction | joint | a | b | c | d | valid [mrad/s] | breakaway [N m] |", "|---" * 8 + "|"]
    for d in DIRECTIONS:
        for j, by_d in fits.items():
            if d in by_d:
                s = by_d[d]["stribeck"]
                lo, hi = s.velocity_range
                lines.append(f"| {'+' if d == 'positive' else '-'} | {j} | " + " | ".join(
                    f"{s.params[k]:.4g} ± {s.stderr[k]:.2g}{'*' if k in s.unidentifiable else ''}" for k in "abcd")
                    + f" | {lo * 1e3:.3g}..{hi * 1e3:.3g} | {s.breakaway_nm:.3g} |")
    lines += ["", "What the data can tell (one line per joint):", ""] + [f"- {x}" for x in summary_lines(fits)]

    lines += ["", paper_markdown(paper_rows(fits, extra), "Paper A Tab. 1, Tab. 2 and Fig. 5 against these fits")]
    if extra:
        lines += ["", "Extrapolation (Fig. 5): fit on the first 14 velocities vs all 16, largest gap beyond "
                  "the 14th velocity [N m].", "",
                  "| joint | direction | viscous | cubic | Stribeck | cubic / Stribeck |",
                  "|---|---|---|---|---|---|"]
        for j, by_d in extra.items():
            for d, e in by_d.items():
                ratio = e["cubic"]["max_divergence_nm"] / max(e["stribeck"]["max_divergence_nm"], 1e-12)
                lines.append(f"| {j} | {d} | " + " | ".join(f"{e[m]['max_divergence_nm']:.3g}" for m in PAPER_MODELS)
                             + f" | {ratio:.3g} |")
    return "\n".join(lines) + "\n"


MAX_PLOTTED = 4000  # measured points drawn per joint and direction


def plot_fits(points: Sequence[Measurement], fits: dict[str, dict[str, dict[str, Fit]]], path: Path,
              groups: Groups | None = None) -> None:
    """Fig. 5 style: data (deg/s on the axis), the three fits, and the 14-point refits dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = groups if groups is not None else grouped(points)
    joints = sorted({g[0] for g in groups})
    fig, axes = plt.subplots(1, len(joints), figsize=(4.2 * len(joints), 3.6), squeeze=False)
    colors = {"viscous": "tab:gray", "cubic": "tab:red", "stribeck": "tab:blue"}  # others: the next default
    for ax, joint in zip(axes[0], joints):
        for j, direction, v, T in groups:
            if j != joint:
                continue
            raw = [m for m in points if m.joint == j and m.direction == direction]
            raw = raw[:: max(1, len(raw) // MAX_PLOTTED)]  # a figure of a million dots shows no more
            ax.plot(np.rad2deg([m.velocity for m in raw]), [m.torque for m in raw], ".", color="k", ms=3)
            grid = np.linspace(v[0], 1.17 * v[-1], 200)  # from the slowest measured speed
            for m, f in fits[j][direction].items():
                ax.plot(np.rad2deg(grid), f(grid), color=colors.get(m), lw=1.2,
                        label=m if direction == "positive" else None)
                if len(v) >= 16 and m != "viscous":
                    part = fit(v[:14], T[:14], m, direction)
                    ax.plot(np.rad2deg(grid), part(grid), "--", color=colors.get(m), lw=1.0,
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
    """A copy of parameter set ``base`` whose [friction] is the identified Stribeck model; refused
    (ModelError, nothing written) when a fit implies a breakaway far above every measured torque."""

    refused = plant_refusals(fits)
    if refused:
        raise ModelError(f"{path}: not written, the Stribeck fit is no plant model: {'; '.join(refused)}")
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
