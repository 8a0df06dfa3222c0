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
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jointsim.components import params as param_sets
from jointsim.components.block import ModelError
from jointsim.components.physics import friction
from jointsim.systems.results import atomic_write, save_png, write_json
from scipy.optimize import least_squares
from scipy.stats import binom
from scipy.stats import f as f_dist
from scipy.stats import t as student_t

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
    values = model.default_values()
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
    interval95: dict[str, tuple[float, float]] = field(default_factory=dict)  # 95 % confidence, from the data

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
                "interval95": {k: list(iv) for k, iv in self.interval95.items()},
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
    t = float(student_t.ppf(0.975, len(v) - p))
    intervals = {name: (float(x[i] - t * se[i]), float(x[i] + t * se[i])) for i, name in enumerate(spec.names)}
    if model == "stribeck":  # nonlinear in b: the Jacobian's errors can be far too small (issue 31)
        intervals, why = _stribeck_intervals(v, T, x, direction, sse)
        for name, text in why.items():
            notes.setdefault(name, text)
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
               float(np.max(np.abs(T))), notes, intervals)


def _stribeck_intervals(v: np.ndarray, T: np.ndarray, x: np.ndarray, direction: str,
                        sse_min: float) -> tuple[dict[str, tuple[float, float]], dict[str, str]]:
    """95 % intervals of a, b, c, d by profiling b: for a fixed b the law is linear in a, c, d, so the
    admissible b are those whose best SSE stays within the F-test bound of the minimum, and a, c, d
    range over their conditional intervals at those b. Unlike the Jacobian's standard errors this holds
    where b is poorly fixed (paper A Tab. 2's b = 1.88 or 3.76: the decay spans the whole range)."""
    n, sgn = len(v), (1.0 if direction == "positive" else -1.0)
    b_max = 1.0 / np.min(np.abs(v))
    grid = sgn * np.union1d(np.r_[0.0, np.geomspace(1e-4 * b_max, b_max, 600)], [abs(x[1])])
    s2 = sse_min / (n - 4)
    bound = sse_min + s2 * float(f_dist.ppf(0.95, 1, n - 4))
    t = float(student_t.ppf(0.975, n - 4))
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    admitted = []
    for b in grid:
        A = np.column_stack([np.exp(-b * v), v, np.ones_like(v)])
        k, *_ = np.linalg.lstsq(A, T, rcond=None)
        r = A @ k - T
        if r @ r > bound:
            continue
        admitted.append(b)
        if np.linalg.cond(A) > 1e12:  # b = 0: exp(-b v) is the constant column, a and d not separable
            half = np.full(3, np.inf)
        else:
            half = t * np.sqrt(s2 * np.abs(np.diag(np.linalg.inv(A.T @ A))))
        lo, hi = np.minimum(lo, k - half), np.maximum(hi, k + half)
    b_lo, b_hi = (min(admitted), max(admitted)) if admitted else (x[1], x[1])
    out = {"a": (lo[0], hi[0]), "b": (b_lo, b_hi), "c": (lo[1], hi[1]), "d": (lo[2], hi[2])}
    out = {k: (float(a), float(b)) for k, (a, b) in out.items()}
    why = {}
    if 0.0 in admitted:
        why["b"] = "the data admit b = 0 (no Stribeck decay at all) at 95 % confidence"
    for name, (a, b) in out.items():
        if not (math.isfinite(a) and math.isfinite(b)):
            why.setdefault(name, "the data leave it unbounded at 95 % confidence")
        elif name != "b" and a < 0 < b:
            why.setdefault(name, f"its 95 % interval {a:.4g}..{b:.4g} includes 0")
    return out, why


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
@dataclass(frozen=True)
class KnownLaw:
    """What a simulated experiment's drives follow: one line saying so and, when it is paper A Eq. 6,
    the Stribeck coefficients {joint: {direction: (a, b, c, d)}} [N.m, s/rad, N.m.s/rad, N.m] that the
    fit should recover (in Tab. 2's units when ``table_unit_nm`` says what one unit is)."""

    description: str
    stribeck: dict[str, dict[str, tuple[float, ...]]] = field(default_factory=dict)
    table_unit_nm: float = 1.0


def recovery(v: np.ndarray, T: np.ndarray, best: Fit, given: Sequence[float]) -> dict[str, Any]:
    """Whether coefficients ``given`` lie in the Stribeck fit's 95 % confidence region: the F-test on
    the SSE at ``given`` against the minimum (exact for a linear law, the standard test for a nonlinear
    one, where per-coefficient intervals can miss a correlated truth); ``best`` is the data's Stribeck fit."""
    direction = "positive" if float(np.mean(v)) > 0 else "negative"
    exact = friction.stribeck_curve(np.asarray(v, float), *given)  # the drive's own curve, without scatter
    r = exact - T
    n, p = len(v), 4
    F = ((float(r @ r) - best.sse) / p) / (best.sse / (n - p))
    bound = float(f_dist.ppf(0.95, p, n - p))
    return {"given": dict(zip("abcd", map(float, given))), "F": float(F), "F_bound_95": bound,
            "consistent": bool(F <= bound), "cubic_sse_on_the_law": fit(v, exact, "cubic", direction).sse}


def identify(points: Sequence[Measurement], out: str | Path, source: str = "",
             known: KnownLaw | None = None) -> tuple[dict[str, Any], dict[str, dict[str, dict[str, Fit]]]]:
    """Fit, compare extrapolation, and write friction_fit.json, friction_table.md, friction_fit.png;
    returns (the JSON document, the fits). The points are grouped once (a million rows: ~1 s each time).
    ``known``: the law a simulation's drives follow, whose coefficients the fits are checked against."""
    out = Path(out)
    groups = grouped(points)
    fits = fit_all(points, f"{source}: " if source else "", groups)
    extra: dict[str, Any] = {}
    recovered: dict[str, Any] = {}
    for joint, direction, v, T in groups:
        if len(v) >= 16:
            extra.setdefault(joint, {})[direction] = extrapolation(v, T, direction)
        given = known.stribeck.get(joint, {}).get(direction) if known else None
        if given is not None:
            recovered.setdefault(joint, {})[direction] = recovery(v, T, fits[joint][direction]["stribeck"], given)
    doc = {"source": source, "velocity_unit": "rad/s", "torque_unit": "N.m",
           "joints": {j: {d: {m: f.as_json() for m, f in by_m.items()} for d, by_m in by_d.items()}
                      for j, by_d in fits.items()},
           "extrapolation_14_of_16": extra,
           "known_law": {"description": known.description, "table_unit_nm": known.table_unit_nm,
                         "recovered": recovered} if known else None}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "friction_fit.json", doc)  # strict JSON: an unbounded interval is null
    with atomic_write(out / "friction_table.md") as f:
        f.write(markdown_tables(fits, extra, known, recovered))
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


WIDE_B = 10.0  # a Stribeck b whose 95 % interval spans more than this factor is not fixed by the data


def _b_loosely_fixed(f: Fit) -> bool:
    lo, hi = sorted(abs(x) for x in f.interval95.get("b", (f.params["b"], f.params["b"])))
    return "b" in f.unidentifiable or lo <= 0 or hi / lo > WIDE_B


def paper_rows(fits: dict[str, dict[str, dict[str, Fit]]], extra: dict[str, Any], known: KnownLaw | None = None,
               recovered: dict[str, Any] | None = None) -> list[Any]:
    """Paper A Tab. 1 / Tab. 2 / Fig. 5 findings against these fits, verdicts and reasons computed."""

    keys = [(j, d) for j, by_d in fits.items() for d in by_d]
    n = len(keys)
    worst = sum(by["viscous"].sse > max(by["cubic"].sse, by["stribeck"].sse) for j, d in keys for by in [fits[j][d]])
    cubic = sum(fits[j][d]["cubic"].sse <= fits[j][d]["stribeck"].sse for j, d in keys)
    paper_cubic = sum(c <= s for _, c, s in PAPER_TAB1_SSE.values())
    if known is None:
        why_cubic = ""  # measured data: no law to explain it by
    elif known.stribeck and recovered:
        worse = [(j, d) for j, d in keys if fits[j][d]["cubic"].sse > fits[j][d]["stribeck"].sse]
        bent = [(j, d) for j, d in worse if recovered.get(j, {}).get(d, {}).get("cubic_sse_on_the_law", 0.0)
                > 0.5 * fits[j][d]["stribeck"].sse]  # a cubic misses the law itself by half the scatter or more
        named = ", ".join(f"joint {j} {d}" for j, d in bent) or "none"
        why_cubic = (f"the simulated drives follow Eq. 6 itself ({known.description}), so Stribeck is their true law; "
                     f"a cubic cannot follow the law's own curve at these speeds in {named} (its SSE on the exact "
                     "curve is half the scatter's or more) and loses to it by the scatter elsewhere; the paper's "
                     "real drives deviated from Eq. 6")
    else:
        why_cubic = (f"the simulated drives' friction is of Stribeck form ({known.description}), which the Stribeck "
                     "model fits better than a cubic; the paper's real drives were not")
    rows = [PaperRow("viscous fit has the largest SSE (Tab. 1)", "4 of 4 joints", f"{worst} of {n} joint-directions",
                     "all", worst == n),
            PaperRow("cubic SSE at most Stribeck's (Tab. 1)", f"{paper_cubic} of 4 joints",
                     f"{cubic} of {n} joint-directions", "most", cubic * 2 > n, "" if cubic * 2 > n else why_cubic)]
    ext = [(j, d, e) for j, by_d in extra.items() for d, e in by_d.items()]
    if ext:
        ratios = {(j, d): e["cubic"]["max_divergence_nm"] / max(e["stribeck"]["max_divergence_nm"], 1e-12)
                  for j, d, e in ext}
        strays = [k for k, r in ratios.items() if r >= 2.0]
        others = [k for k in ratios if k not in strays]
        loose = [k for k in others if _b_loosely_fixed(fits[k[0]][k[1]]["stribeck"])]
        ok = len(strays) * 2 > len(ratios)
        why = "" if not others else (
            f"{', '.join(f'joint {j} {d}' for j, d in others)}: " +
            ("the Stribeck b is not fixed by the data there (95 % interval wider than 10x), so its refit moves too"
             if len(loose) == len(others) else "not explained by the fit's uncertainty"))
        rows.append(PaperRow("cubic refit on 14 of 16 speeds strays more than Stribeck's (Fig. 5)",
                             "markedly (one joint shown)",
                             f"cubic / Stribeck divergence >= 2x in {len(strays)} of {len(ratios)} "
                             f"(median {float(np.median(list(ratios.values()))):.3g}x)",
                             ">= 2x in most joint-directions", ok, why))
    if known is not None and known.stribeck and recovered:
        found = [(j, d, r) for j, by_d in recovered.items() for d, r in by_d.items()]
        misses = [f"joint {j} {d} (F = {r['F']:.3g} > {r['F_bound_95']:.3g})" for j, d, r in found
                  if not r["consistent"]]
        allowed = int(binom.ppf(0.99, len(found), 0.05))  # a 95 % region misses 1 in 20: more is a bias
        rows.append(PaperRow("Stribeck fit recovers the drives' coefficients (Tab. 2)",
                             "the coefficients the drives were given",
                             f"inside the 95 % confidence region in {len(found) - len(misses)} of {len(found)}",
                             f"at most {allowed} outside (chance, at 99 %)", len(misses) <= allowed,
                             "; ".join(misses)))
    else:
        rows.append(PaperRow("Stribeck coefficients (Tab. 2)", "per joint, e.g. a = -41.97, c = 941.3 (joint 1 +)",
                             "see the table above", "-", None, "not comparable: Tab. 2 belongs to the paper's drives "
                             "(units not printed), these data come from "
                             + (known.description if known else "your file")))
    return rows


def _interval(f: Fit, k: str) -> str:
    lo, hi = f.interval95.get(k, (math.nan, math.nan))
    return f"{f.params[k]:.4g} ({lo:.3g}..{hi:.3g}){'*' if k in f.unidentifiable else ''}"


def markdown_tables(fits: dict[str, dict[str, dict[str, Fit]]], extra: dict[str, Any], known: KnownLaw | None = None,
                    recovered: dict[str, Any] | None = None) -> str:
    lines = ["# Friction fits", "", "Like paper A Tab. 1: SSE [N^2 m^2] and RMSE [N m] = sqrt(SSE / (n - DOF)) "
             "on the per-velocity means.", "",
             "| joint | direction | viscous SSE | RMSE | cubic SSE | RMSE | Stribeck SSE | RMSE |",
             "|---|---|---|---|---|---|---|---|"]
    for j, by_d in fits.items():
        for d, by_m in by_d.items():
            cells = " | ".join(f"{by_m[m].sse:.4g} | {by_m[m].rmse:.4g}" for m in PAPER_MODELS)
            lines.append(f"| {j} | {d} | {cells} |")
    lines += ["", "Like paper A Tab. 2: Stribeck coefficients T(v) = a exp(-b v) + c v + d (v in rad/s, T in N m),"
              " each with its 95 % confidence interval (b profiled: a, c and d are linear for a given b); * marks a "
              "coefficient the data cannot identify (see below). The fit is valid over the measured speeds only.", "",
              "| direction | joint | a | b | c | d | valid [mrad/s] | breakaway [N m] |", "|---" * 8 + "|"]
    for d in DIRECTIONS:
        for j, by_d in fits.items():
            if d in by_d:
                s = by_d[d]["stribeck"]
                lo, hi = s.velocity_range
                cells = " | ".join(_interval(s, k) for k in "abcd")
                lines.append(f"| {'+' if d == 'positive' else '-'} | {j} | {cells} | {lo * 1e3:.3g}..{hi * 1e3:.3g} | "
                             f"{s.breakaway_nm:.3g} |")
    if known is not None and recovered:
        u = known.table_unit_nm
        lines += ["", f"The drives' own coefficients ({known.description}) in Tab. 2's units (1 unit = {u:g} N m), "
                  "the fit's in the same units, and the F-test of the given ones against the fit (consistent when "
                  "F is at most its 95 % bound).", "",
                  "| direction | joint | given a, b, c, d | fitted a, b, c, d | F | bound | consistent |",
                  "|---|---|---|---|---|---|---|"]
        for d in DIRECTIONS:
            for j, by_d in recovered.items():
                if d in by_d:
                    r, f = by_d[d], fits[j][d]["stribeck"]
                    scale = {"a": u, "b": 1.0, "c": u, "d": u}
                    given = ", ".join(f"{r['given'][k] / scale[k]:.4g}" for k in "abcd")
                    fitted = ", ".join(f"{f.params[k] / scale[k]:.4g}" for k in "abcd")
                    lines.append(f"| {'+' if d == 'positive' else '-'} | {j} | {given} | {fitted} | {r['F']:.3g} | "
                                 f"{r['F_bound_95']:.3g} | {'yes' if r['consistent'] else '**no**'} |")
    lines += ["", "What the data can tell (one line per joint):", ""] + [f"- {x}" for x in summary_lines(fits)]

    lines += ["", paper_markdown(paper_rows(fits, extra, known, recovered),
                                 "Paper A Tab. 1, Tab. 2 and Fig. 5 against these fits")]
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
