"""Loop margins at a named connection (an analysis point) and passivity of a port pair."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from jointsim.components.block import ModelError

from .linearize import Linearization, connection, linearize, linearize_each

if TYPE_CHECKING:
    from jointsim.systems.diagram import Diagram


@dataclass(frozen=True)
class Crossover:
    """One gain crossover |L| = 1, its phase unwrapped from the lowest frequency."""

    rad_s: float
    phase_deg: float  # phase of L here, unwrapped from low frequency
    lag_to_critical_deg: float  # extra phase lag that brings this point onto -1: (180 + phase) mod 360
    margin_deg: float  # the smallest phase change, lag or lead, onto -1: min(lag, 360 - lag)

    @property
    def hz(self) -> float:
        return self.rad_s / (2 * math.pi)

    @property
    def delay_margin_s(self) -> float:
        """The pure delay whose phase lag at this frequency reaches -1."""
        return math.radians(self.lag_to_critical_deg) / self.rad_s

    def as_json(self) -> dict[str, Any]:
        return {"hz": self.hz, "phase_deg": self.phase_deg, "lag_to_critical_deg": self.lag_to_critical_deg,
                "margin_deg": self.margin_deg, "delay_margin_s": self.delay_margin_s}


@dataclass
class LoopMargins:
    """Margins of the loop opened at ``at`` (python-control's negative-feedback convention).

    ``phase_margin_deg`` is the headline: the smallest phase change (lag or lead) at any gain
    crossover that brings the loop onto -1, so it is never a wrapped artefact; every crossover is
    in ``crossings`` with its unwrapped phase. ``open_loop_unstable`` poles and the Nyquist
    ``encirclements`` (counter-clockwise, of -1) explain the closed-loop verdict: Z = P - N."""

    at: str
    gain_margin: float  # factor > 1 that destabilises; inf when no phase crossover has |L| < 1
    phase_margin_deg: float
    delay_margin_s: float
    gain_crossover_rad_s: float  # the crossover with the smallest margin
    phase_crossover_rad_s: float
    closed_loop_poles: np.ndarray
    stable: bool
    loop: Linearization
    crossings: list[Crossover] = field(default_factory=list)
    gain_reduction_margin: float = 0.0  # factor < 1 below which lowering the gain destabilises (0: none)
    open_loop_unstable: int = 0  # open-loop poles outside the stability region (P)
    open_loop_neutral: int = 0  # open-loop poles on its boundary (stuck drives, integrators)
    encirclements: int | None = None  # counter-clockwise encirclements of -1 (N); None: not resolved

    def __repr__(self) -> str:
        """The figures, not the poles and the linearisation (print(m) used to dump whole arrays)."""
        def fig(v: float, unit: str) -> str:
            return "inf" if not np.isfinite(v) else f"{v:.4g} {unit}"

        return (f"LoopMargins({self.at}: GM {fig(self.gain_margin_db, 'dB')}, worst PM "
                f"{fig(self.phase_margin_deg, 'deg')} at {fig(self.gain_crossover_rad_s / (2 * math.pi), 'Hz')}, "
                "delay margin "
                f"{fig(self.delay_margin_s * 1e3, 'ms')}, {len(self.crossings)} crossover(s), "
                f"{'stable' if self.stable else 'UNSTABLE'})")

    @property
    def gain_margin_db(self) -> float:
        return 20 * math.log10(self.gain_margin) if np.isfinite(self.gain_margin) and self.gain_margin > 0 \
            else math.inf

    @property
    def closed_loop_unstable(self) -> int:
        p = self.closed_loop_poles
        return int(np.sum(np.abs(p) > 1 + 1e-9)) if self.loop.dt else int(np.sum(p.real > 1e-9))

    @property
    def conditionally_stable(self) -> bool:
        """Stable, but lowering the gain destabilises it: a phase crossover with |L| > 1, or an
        unstable open loop that the feedback must hold."""
        return self.stable and (self.gain_reduction_margin > 0 or self.open_loop_unstable > 0)

    @property
    def verdict(self) -> str:
        """'stable', 'UNSTABLE', or 'stable, conditionally' (see ``conditionally_stable``)."""
        if not self.stable:
            return "UNSTABLE"
        return "stable, conditionally" if self.conditionally_stable else "stable"

    @property
    def crossover_hz(self) -> float:
        return self.gain_crossover_rad_s / (2 * math.pi)

    @property
    def ss(self) -> Any:
        """The open loop L as a python-control StateSpace (discrete with its dt, or continuous)."""
        return self.loop.ss

    def response(self, omega: np.ndarray) -> np.ndarray:
        """L(jw) (discrete: L(e^{jw dt})) at ``omega`` [rad/s]."""
        return frequency_response(self.loop, np.asarray(omega, float))

    def figure(self) -> Any:
        """Bode and Nyquist with every crossover and the gain margin marked, and the closed-loop poles
        (a matplotlib Figure)."""
        from .loop_plots import loop_figure

        return loop_figure(self)

    def _repr_html_(self) -> str:
        """Jupyter: the figures' table and the picture."""
        import html

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .loop_plots import png_data_uri

        fig = self.figure()
        img = png_data_uri(fig, dpi=80)
        plt.close(fig)
        rows = [("verdict", self.verdict), ("gain margin", f"{self.gain_margin_db:.4g} dB"),
                ("worst phase margin", f"{self.phase_margin_deg:.4g} deg at {self.crossover_hz:.4g} Hz"),
                ("delay margin", f"{self.delay_margin_s * 1e3:.4g} ms"), ("model", self.how()),
                ("why", self.explanation())]
        table = "".join(f"<tr><th style='text-align:left'>{k}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
        return f"<b>loop at {html.escape(self.at)}</b><table>{table}</table><img src='{img}'>"

    @property
    def stuck(self) -> list[str]:
        """Friction elements stuck at the operating point (linearised as the loop spec says)."""
        return self.loop.stuck

    def growth(self) -> tuple[float, float] | None:
        """(growth rate [1/s], frequency [Hz]) of the fastest-growing closed-loop mode, None if stable."""
        p = self.closed_loop_poles
        if self.stable or not p.size:
            return None
        if self.loop.dt:
            i = int(np.argmax(np.abs(p)))
            return math.log(abs(p[i])) / self.loop.dt, abs(float(np.angle(p[i]))) / (2 * math.pi * self.loop.dt)
        i = int(np.argmax(p.real))
        return float(p[i].real), abs(float(p[i].imag)) / (2 * math.pi)

    def how(self) -> str:
        """How the loop was modelled: time base, integration, operating point, stuck friction."""
        L, op = self.loop, self.loop.operating_point
        base = (f"discrete, dt = {L.dt:g} s (one hyperperiod), integrated by {op.get('method', 'rk4')} at the base "
                f"step {op['step']:g} s" if L.dt and "step" in op else "discrete" if L.dt else
                "continuous (sampled blocks as their continuous equivalents)")
        where = f"operating point t = {op.get('t', 0.0):g} s"
        return "; ".join(filter(None, [base, f"{len(L.states)} states", where, L.friction_note()]))

    def explanation(self) -> str:
        """Why the verdict is what it is, in the Nyquist criterion's terms, and what a designer can
        change without losing stability."""
        parts = []
        grows = self.growth()
        if grows is not None:
            parts.append(f"The closed loop grows at {grows[0]:.3g} 1/s (doubling in {math.log(2) / grows[0]:.3g} s)"
                         + (f", oscillating at {grows[1]:.4g} Hz." if grows[1] > 0 else ", without oscillating."))
        if self.stuck and self.loop.operating_point.get("friction") == "held":
            parts.append(f"Friction held stuck at the operating point ({', '.join(self.stuck)}): no loop gain passes "
                         "it, so these margins describe the locked drive only.")
        if self.encirclements is None:
            parts.append(f"open loop: {self.open_loop_unstable} unstable pole(s), {self.open_loop_neutral} on the "
                         "stability boundary; the Nyquist curve's encirclements of -1 are not resolved there, the "
                         f"closed-loop poles decide ({self.closed_loop_unstable} unstable).")
        else:
            parts.append(f"Nyquist: the open loop has P = {self.open_loop_unstable} unstable pole(s) and L encircles "
                         f"-1 N = {self.encirclements} time(s) counter-clockwise, so the closed loop has Z = P - N = "
                         f"{self.open_loop_unstable - self.encirclements} unstable pole(s) (eigenvalues: "
                         f"{self.closed_loop_unstable}).")
        if self.conditionally_stable:
            why = []
            if self.gain_reduction_margin > 0:
                why.append(f"lowering the loop gain by a factor {self.gain_reduction_margin:.3g} "
                           f"({20 * math.log10(self.gain_reduction_margin):.3g} dB) brings a phase crossover onto -1")
            if self.open_loop_unstable:
                why.append("the open loop is unstable, so the feedback must keep enough gain")
            parts.append("Conditionally stable: " + "; ".join(why) + ".")
        for c in self.crossings:
            parts.append(f"|L| = 1 at {c.hz:.4g} Hz: phase {c.phase_deg:.4g} deg (unwrapped), {c.margin_deg:.3g} deg "
                         f"from -180 deg, a delay of {c.delay_margin_s * 1e3:.3g} ms reaches -1.")
        return " ".join(parts)

    def delay_check(self, factors: Sequence[float] = (0.8, 1.2), steps: int = 20000) -> dict[float, bool]:
        """Whether the loop stays stable with a pure delay of ``factor`` x the delay margin inserted
        at the analysis point (rounded to whole samples): the delayed closed loop simulated from an
        impulse for ``steps`` samples, stable when its response at the end is below its start's.
        Computed once per loop (the JSON and the report both show it)."""
        if not self.loop.dt or not math.isfinite(self.delay_margin_s) or not self.stable:
            return {}
        cache = self.__dict__.setdefault("_delay_checks", {})
        key = (tuple(factors), steps)
        if key not in cache:
            cache[key] = {f: _decays(closed_loop_with_delay(self.loop, max(1, round(f * self.delay_margin_s
                                                                                   / self.loop.dt))),
                                     self.loop, steps) for f in factors}
        return dict(cache[key])

    def as_json(self) -> dict[str, Any]:
        L = self.loop
        return {"at": self.at, "gain_margin": _num(self.gain_margin), "gain_margin_db": _num(self.gain_margin_db),
                "phase_margin_deg": _num(self.phase_margin_deg), "delay_margin_s": _num(self.delay_margin_s),
                "crossover_hz": _num(self.crossover_hz),
                "phase_crossover_hz": _num(self.phase_crossover_rad_s / (2 * math.pi)),
                "gain_reduction_margin": self.gain_reduction_margin,
                "crossings": [c.as_json() for c in self.crossings],
                "open_loop_unstable_poles": self.open_loop_unstable, "open_loop_neutral_poles": self.open_loop_neutral,
                "encirclements": self.encirclements, "closed_loop_unstable_poles": self.closed_loop_unstable,
                "delay_check": {f"{f:g}x": ok for f, ok in self.delay_check().items()},
                "stable": bool(self.stable), "verdict": self.verdict, "explanation": self.explanation(),
                "model": self.how(), "stuck_friction": self.stuck,
                "growth_rate_per_s": None if self.growth() is None else self.growth()[0],
                "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop_poles],
                "A": L.A.tolist(), "B": L.B.tolist(), "C": L.C.tolist(), "D": L.D.tolist(), "dt": L.dt,
                "states": L.states, "operating_point": L.operating_point}


def closed_loop_with_delay(L: Linearization, samples: int) -> np.ndarray:
    """State matrix of the discrete loop closed through a pure delay of ``samples`` (>= 1) steps:
    w_k = -y_(k - samples); the state is L's followed by a line of the last outputs."""
    n = L.A.shape[0]
    A = np.zeros((n + samples, n + samples))
    A[:n, :n] = L.A
    A[:n, -1] = -L.B[:, 0]  # the oldest output in the line drives the opened input
    A[n, :n] = L.C[0]
    A[n, -1] -= L.D[0, 0]
    A[n + np.arange(1, samples), n + np.arange(samples - 1)] = 1.0
    return A


def _decays(A: np.ndarray, L: Linearization, steps: int) -> bool:
    """Whether the impulse response y_k = C x_k, x_k = A^k B, is smaller over its last tenth of
    ``steps`` than over its first: both tenths stepped sample by sample, the samples between skipped
    with one matrix power (repeated squaring: ~20 products where stepping takes 16 000 steps)."""
    n, tenth = L.A.shape[0], max(steps // 10, 1)

    def window(x: np.ndarray) -> np.ndarray:
        y = np.empty(tenth)
        for k in range(tenth):
            x = A @ x
            y[k] = L.C[0] @ x[:n]
        return y

    x0 = np.zeros(A.shape[0])
    x0[:n] = L.B[:, 0]
    with np.errstate(over="ignore", invalid="ignore"):  # a growing loop may overflow: inf or NaN, not below
        late = window(np.linalg.matrix_power(A, steps - tenth) @ x0)
    return bool(np.max(np.abs(late)) < np.max(np.abs(window(x0))))


def _num(x: float) -> float | str:
    return float(x) if np.isfinite(x) else ("inf" if x > 0 else "-inf")


def _loop_pair(diagram: Diagram, at: str) -> tuple[str, str]:
    """(opened input, its source) of the scalar connection ``at``."""
    (dst, src, size) = connection(diagram, at)
    if size != 1:
        raise ModelError(f"loop at '{at}' carries {size} signals; margins are for single loops "
                         "(open one element through a scalar connection)")
    return f"{dst[0]}.{dst[1]}", f"{src[0]}.{src[1]}"


def _negated(lin: Linearization) -> Linearization:
    lin.C, lin.D = -lin.C, -lin.D
    return lin


def open_loop(diagram: Diagram, at: str, kind: str = "discrete", **kw: Any) -> Linearization:
    """L = -dy/dw at the connection ``at`` (w injected at its input, y read at its source)."""
    w, y = _loop_pair(diagram, at)
    return _negated(linearize(diagram, [w], [y], kind=kind, **kw))


def open_loops(diagram: Diagram, ats: Sequence[str], kind: str = "discrete", **kw: Any) -> list[Linearization]:
    """``open_loop`` for each connection in ``ats`` (the others closed), from one symbolic build."""
    return [_negated(lin) for lin in linearize_each(diagram, [_loop_pair(diagram, a) for a in ats], kind, **kw)]


def frequency_response(L: Linearization, omega: np.ndarray) -> np.ndarray:
    """L(jw) (or L(e^{jw dt})) of a SISO model, evaluated from the state space (well
    conditioned, unlike transfer-function polynomials of many states)."""
    from scipy.linalg import solve_triangular

    n = L.A.shape[0]
    pts = np.exp(1j * omega * L.dt) if L.dt else 1j * omega
    if not n:
        return np.full(len(pts), complex(L.D[0, 0]))
    # A = Q T Q^H once per model (unitary, so as well conditioned as A itself); each point is then
    # one triangular solve, O(n^2) instead of an O(n^3) dense solve (hundreds of states in the arm)
    T, Q = L.schur
    M, t_diag, Bq, Cq = -T, np.diag(T).copy(), Q.conj().T @ L.B[:, 0], L.C[0, :] @ Q
    diag = np.diag_indices(n)
    out = np.empty(len(pts), complex)
    for k, z in enumerate(pts):
        M[diag] = z - t_diag
        out[k] = Cq @ solve_triangular(M, Bq, check_finite=False) + L.D[0, 0]
    return out


def _grid(L: Linearization) -> np.ndarray:
    """A log grid from 1e-3 rad/s, or lower: two decades below the slowest pole that the Nyquist count
    takes as at the origin without being exactly there (within 1e-5 of z = 1), so that the low end sees
    it as an integrator, its phase whole."""
    top = math.pi / L.dt * (1 - 1e-6) if L.dt else 1e6
    poles = np.diag(L.schur[0]) if L.A.size else np.zeros(0)  # the eigenvalues, from the Schur form
    s = np.abs(np.log(poles[np.abs(poles - 1) <= 1e-5]) / L.dt) if L.dt else np.abs(poles[np.abs(poles) <= 1e-5])
    slow = s[s > 1e-9]
    low = min(1e-3, 0.01 * float(slow.min())) if slow.size else 1e-3
    return np.logspace(math.log10(low), math.log10(top), 4000)


def response_grid(L: Linearization, max_step_deg: float = 20.0, rounds: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """(w, L(jw)) on a log grid refined wherever the phase of L or of 1 + L steps by more than
    ``max_step_deg`` between neighbours, so unwrapping follows lightly damped resonances."""
    w = _grid(L)
    H = frequency_response(L, w)
    for _ in range(rounds):
        with np.errstate(invalid="ignore", divide="ignore"):  # L = 0 (a locked loop) has no phase: no refinement
            jump = np.maximum(np.abs(np.angle(H[1:] / H[:-1])), np.abs(np.angle((1 + H[1:]) / (1 + H[:-1]))))
        jump = np.nan_to_num(jump)
        coarse = np.flatnonzero(np.degrees(jump) > max_step_deg)
        if not coarse.size:
            break
        mid = np.sqrt(w[coarse] * w[coarse + 1])
        w = np.insert(w, coarse + 1, mid)
        H = np.insert(H, coarse + 1, frequency_response(L, mid))
    return w, H


Response = tuple[np.ndarray, np.ndarray]  # (w, L(jw)) on a grid, lowest frequency first


def crossovers(L: Linearization) -> tuple[list[Crossover], list[tuple[float, float]], Response]:
    """(gain crossovers with unwrapped phases, [(w, gain factor)] at phase -180 deg, L on the refined
    grid from the lowest frequency to the top)."""
    from scipy.optimize import brentq

    def resp(x: float) -> complex:
        return complex(frequency_response(L, np.array([x]))[0])

    w, H = response_grid(L)
    unwrapped = np.unwrap(np.angle(H))
    gains = []
    mag = np.log(np.abs(H) + 1e-300)
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        wc = brentq(lambda x: math.log(abs(resp(x)) + 1e-300), w[i], w[i + 1], xtol=1e-12 * w[i])
        phase = math.degrees(unwrapped[i] + np.angle(resp(wc) / H[i]))
        lag = (180.0 + phase) % 360.0
        gains.append(Crossover(wc, phase, lag, min(lag, 360.0 - lag)))
    phases = []
    im = H.imag
    for i in np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (H.real[:-1] + H.real[1:] < 0)):
        wp = brentq(lambda x: resp(x).imag, w[i], w[i + 1], xtol=1e-12 * w[i])
        val = resp(wp)
        if val.real < 0:
            phases.append((wp, -1.0 / val.real))
    return gains, phases, (w, H)


def encirclements(H: np.ndarray, poles_at_origin: int) -> int | None:
    """Counter-clockwise encirclements of -1 by the whole Nyquist curve of a real loop from L on a
    grid w > 0 (``H``, lowest frequency first), None when they do not come out whole.

    The curve for w < 0 mirrors w > 0, so each half turns arg(1 + L) by the same amount; the top
    end (the Nyquist frequency, or w -> inf) lies on the real axis. ``poles_at_origin`` poles of L at
    z = 1 (s = 0) are passed on a small arc that counts them as stable: that arc turns arg L by
    -pi per pole. Without such poles the low end lies on the real axis too."""
    start = [] if poles_at_origin else [H[0].real]
    closed = np.concatenate([start, H, [H[-1].real]])
    half = float(np.sum(np.angle((1 + closed[1:]) / (1 + closed[:-1]))))
    n = (2 * half - poles_at_origin * math.pi) / (2 * math.pi)
    return round(n) if abs(n - round(n)) < 0.05 else None


def loop_margins(diagram: Diagram, at: str, kind: str = "discrete", **kw: Any) -> LoopMargins:
    """Gain, phase and delay margins, crossovers and closed-loop poles of the loop at ``at``.

    The gain margin is the smallest factor > 1 that brings a phase crossover to -1 (raising the
    gain destabilises); the phase margin is the smallest over all gain crossovers."""
    return margins_of(at, open_loop(diagram, at, kind, **kw))


def loop_margins_each(diagram: Diagram, ats: Sequence[str], kind: str = "discrete", **kw: Any) -> list[LoopMargins]:
    """``loop_margins`` of several loops at one operating point, linearised together."""
    return [margins_of(at, L) for at, L in zip(ats, open_loops(diagram, ats, kind, **kw))]


BOUNDARY_TOL = 1e-6  # an eigenvalue this close to the stability boundary is on it (repeated poles split ~1e-8)


def margins_of(at: str, L: Linearization) -> LoopMargins:
    """Margins, crossovers, Nyquist counts and closed-loop poles of the open loop ``L`` (negative
    feedback)."""
    gains, phases, response = crossovers(L)
    upper = [(w, g) for w, g in phases if g > 1]
    gm, wpc = min(upper, key=lambda t: t[1])[::-1] if upper else (math.inf, math.nan)
    lower = [g for _, g in phases if g < 1]
    worst = min(gains, key=lambda c: c.margin_deg) if gains else None
    Acl = L.A - L.B @ np.linalg.solve(np.eye(1) + L.D, L.C)  # L was negated: close w = -L-output
    poles = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0)
    open_poles = np.linalg.eigvals(L.A) if L.A.size else np.zeros(0)
    # neutral poles (a stuck drive, a free integrator) count as marginally stable
    if L.dt:
        stable = bool(np.all(np.abs(poles) <= 1 + 1e-9))
        distance, origin = np.abs(open_poles) - 1, np.abs(open_poles - 1) <= 1e-5
    else:
        stable = bool(np.all(poles.real <= 1e-9))
        distance, origin = open_poles.real, np.abs(open_poles) <= 1e-5
    boundary = np.abs(distance) <= BOUNDARY_TOL
    p_out = int(np.sum(distance > BOUNDARY_TOL))
    at_origin = _poles_at_origin(*response) if np.any(boundary & origin) else 0
    elsewhere = _visible_modes(L, open_poles[boundary & ~origin])
    z_out = int(np.sum(np.abs(poles) > 1 + 1e-9)) if L.dt else int(np.sum(poles.real > 1e-9))
    n = encirclements(response[1], at_origin) if at_origin is not None and not elsewhere else None
    at_origin = at_origin or 0
    if n is not None and p_out - n != z_out:
        n = None  # the grid missed a turn of the curve: not resolved rather than wrong
    # the smallest delay that turns some gain crossover onto -1: with several crossovers (a joint
    # resonance) the one with the least phase margin is not always the one with the least delay margin
    delay = (min(c.delay_margin_s for c in gains) if stable else 0.0) if gains else math.inf
    return LoopMargins(at, gm, worst.margin_deg if worst else math.inf, delay,
                       worst.rad_s if worst else math.nan, wpc, poles, stable, L, gains,
                       max(lower) if lower else 0.0, p_out, at_origin + elsewhere, n)


def _poles_at_origin(w: np.ndarray, H: np.ndarray) -> int | None:
    """How many poles L has at z = 1 (s = 0), from the low-frequency slope of |L| (-20 dB/decade
    per pole; poles of A at z = 1 that the loop does not see leave no slope); None if not whole."""
    slope = -float(np.diff(np.log(np.abs(H[:2]) + 1e-300))[0] / np.diff(np.log(w))[0])
    if abs(slope - round(slope)) > 0.1:
        return None
    return max(round(slope), 0)


def _visible_modes(L: Linearization, eigs: np.ndarray, rel_tol: float = 1e-8) -> int:
    """How many of the eigenvalues ``eigs`` of L.A are modes that the loop's input reaches and its
    output sees (PBH rank tests per distinct value): a stuck drive or a sensor integrator elsewhere
    in the diagram is a boundary pole of A but not of L, and does not bend the Nyquist contour."""
    n = L.A.shape[0]
    visible, seen = 0, np.zeros(len(eigs), bool)
    for i, lam in enumerate(eigs):
        if seen[i]:
            continue
        same = np.abs(eigs - lam) <= 1e-6 * max(1.0, abs(lam))
        seen |= same
        shifted = L.A - lam * np.eye(n)
        ranks = []
        for M in (np.hstack([shifted, L.B]), np.vstack([shifted, L.C])):
            sv = np.linalg.svd(M, compute_uv=False)
            ranks.append(int(np.sum(sv > rel_tol * sv[0])))
        hidden = max(n - ranks[0], n - ranks[1])
        visible += max(int(same.sum()) - hidden, 0)
    return visible


@dataclass
class TermTest:
    """The port's passivity with one term of the diagram switched off (run parameters ``params``): which
    term is behind a non-passive band."""

    term: str
    params: dict[str, Any]
    min_eig: float
    worst_hz: float
    relative_min_eig: float
    passive: bool

    def as_json(self) -> dict[str, Any]:
        return {"term": self.term, "switched_off_by": self.params, "min_eig": self.min_eig,
                "worst_hz": self.worst_hz, "relative_min_eig": self.relative_min_eig, "passive": self.passive}


@dataclass
class PassivityResult:
    """Passivity of the map from ``input`` (a force-like port) to ``output`` (its velocity)."""

    input: str
    output: str
    min_eig: float  # min over the grid of lambda_min(G(jw) + G(jw)^H) / 2
    worst_hz: float
    passive_frequency_test: bool
    passive_lmi: bool | None  # python-control's LMI (needs cvxopt); None if not available
    input_index: float | None  # input feedforward passivity index nu (LMI)
    model: Linearization
    scale: float = 1.0  # max over the grid of |G(jw)| (2-norm): min_eig / scale says how far from passive
    lmi_note: str = ""  # how the LMI verdict came about, or why there is none
    terms: list[TermTest] = field(default_factory=list)  # each declared term switched off (passivity_terms)

    def behind(self) -> str:
        """In words, which switched-off terms make the port passive ('' when none were tried)."""
        if not self.terms:
            return ""
        gone = [t.term for t in self.terms if t.passive]
        left = [f"{t.term} ({t.relative_min_eig:.2g} at {t.worst_hz:.4g} Hz)" for t in self.terms if not t.passive]
        text = (f"passive with {' or '.join(gone)} switched off" if gone else
                "no single term switched off makes it passive")
        return text + (f"; still not passive without {', '.join(left)}" if left and gone else
                       (f": {', '.join(left)}" if left else ""))

    @property
    def stuck(self) -> list[str]:
        """Friction elements stuck at the operating point (linearised as the port spec says)."""
        return self.model.stuck

    @property
    def relative_min_eig(self) -> float:
        return self.min_eig / self.scale if self.scale > 0 else self.min_eig

    def as_json(self) -> dict[str, Any]:
        return {"input": self.input, "output": self.output, "min_eig": self.min_eig, "worst_hz": self.worst_hz,
                "max_gain": self.scale, "relative_min_eig": self.relative_min_eig,
                "passive_frequency_test": self.passive_frequency_test, "passive_lmi": self.passive_lmi,
                "lmi_note": self.lmi_note, "stuck_friction": self.stuck, "friction": self.model.operating_point.get(
                    "friction", "sliding"),
                "input_feedforward_index": self.input_index, "terms": [t.as_json() for t in self.terms],
                "passive_without": [t.term for t in self.terms if t.passive]}


def passivity(diagram: Diagram, input: str, output: str, channels: Sequence[tuple[int, int]] | None = None,
              kind: str = "continuous", omega: np.ndarray | None = None, lmi: bool = True,
              **kw: Any) -> PassivityResult:
    """Frequency-domain test (min eigenvalue of G + G^H over a dense grid) and python-control's
    exact LMI test of the linearised port map; ``channels`` picks (input, output) element pairs."""
    G = linearize(diagram, [input], [output], kind=kind, **kw)
    if channels is not None:
        ii = [c[0] for c in channels]
        oo = [c[1] for c in channels]
        G = Linearization(G.A, G.B[:, ii], G.C[oo, :], G.D[np.ix_(oo, ii)], G.dt, G.states,
                          [G.inputs[i] for i in ii], [G.outputs[o] for o in oo], G.operating_point)
    if G.B.shape[1] != G.C.shape[0]:
        raise ModelError(f"passivity of {input} -> {output}: the port map is {G.C.shape[0]}x{G.B.shape[1]}; "
                         "choose channels that make it square")
    return passivity_of(G, input, output, omega, lmi)


def passivity_terms(diagram: Diagram, input: str, output: str, terms: Mapping[str, Mapping[str, Any]],
                    channels: Sequence[tuple[int, int]] | None = None, kind: str = "continuous",
                    **kw: Any) -> list[TermTest]:
    """The port's frequency test with each of ``terms`` switched off in turn ({label: {"block.param":
    value}}, run parameters over the run's own; the diagram is not changed), at the same operating
    point: which term is behind a non-passive band (issue 31 item 6)."""
    base = dict(kw.pop("params", None) or {})
    out = []
    for label, switch in terms.items():
        p = passivity(diagram, input, output, channels, kind=kind, lmi=False, params={**base, **switch}, **kw)
        out.append(TermTest(label, dict(switch), p.min_eig, p.worst_hz, p.relative_min_eig, p.passive_frequency_test))
    return out


def passivity_of(G: Linearization, input: str = "u", output: str = "y", omega: np.ndarray | None = None,
                 lmi: bool = True) -> PassivityResult:
    """``lmi=False`` skips python-control's LMI (seconds for tens of states)."""

    sys = G.ss
    # the Nyquist frequency of the lifted model, or of the fastest sampling in a continuous one
    # (its sampled blocks as continuous equivalents say nothing of frequencies the samples cannot carry)
    base = G.operating_point.get("step") if not G.dt else None
    nyq = math.pi / G.dt if G.dt else math.pi / base if base else None
    if omega is None:
        top = nyq * 0.999 if nyq else 1e6
        omega = np.logspace(-3, math.log10(top), 2000)
    if sys.ninputs == sys.noutputs == 1:  # Schur form: O(n^2) per frequency instead of a dense solve
        resp = frequency_response(G, omega).reshape(1, 1, -1)
    else:
        resp = sys(1j * omega) if not G.dt else sys(np.exp(1j * omega * G.dt))
        resp = np.asarray(resp).reshape(sys.noutputs, sys.ninputs, -1)
    eigs = np.array([np.linalg.eigvalsh((resp[:, :, k] + resp[:, :, k].conj().T) / 2).min()
                     for k in range(resp.shape[2])])
    worst = int(np.argmin(eigs))
    passive_lmi, index, lmi_note = _lmi(sys) if lmi else (None, None, "not requested (lmi: false)")
    scale = float(max(np.linalg.norm(resp[:, :, k], 2) for k in range(resp.shape[2])))
    return PassivityResult(input, output, float(eigs[worst]), float(omega[worst] / (2 * math.pi)),
                           bool(eigs.min() >= -1e-9), passive_lmi, index, G, scale, lmi_note)


def _lmi(sys: Any) -> tuple[bool | None, float | None, str]:
    """python-control's LMI passivity test and input feedforward index: (verdict, index, note);
    verdict None with the reason when cvxopt is missing or its SDP fails (ill-conditioned models)."""
    import control

    try:
        import cvxopt  # noqa: F401
    except ImportError:
        return None, None, "not run: cvxopt is not installed"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            verdict = bool(control.ispassive(sys))
        except ValueError as exc:  # cvxopt's SDP on an ill-conditioned model: no verdict
            return None, None, f"no verdict: python-control's LMI failed ({exc})"
        try:
            index = float(control.passivity.get_input_ff_index(sys))
        except Exception:  # the index LMI can fail where the feasibility one did not
            index = None
    return verdict, index, "python-control's LMI"
