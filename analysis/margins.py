"""Loop margins at a named connection (an analysis point) and passivity of a port pair."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from components.block import ModelError

from .linearize import Linearization, connection, linearize, linearize_each

if TYPE_CHECKING:
    from systems.diagram import Diagram


@dataclass
class LoopMargins:
    """Margins of the loop opened at ``at`` (python-control's negative-feedback convention)."""

    at: str
    gain_margin: float  # factor; inf when the phase never crosses -180 deg
    phase_margin_deg: float
    delay_margin_s: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    closed_loop_poles: np.ndarray
    stable: bool
    loop: Linearization

    @property
    def gain_margin_db(self) -> float:
        return 20 * math.log10(self.gain_margin) if np.isfinite(self.gain_margin) and self.gain_margin > 0 \
            else math.inf

    @property
    def verdict(self) -> str:
        """'stable', 'UNSTABLE', or 'stable, conditionally' when a gain crossover has a negative
        phase margin (several crossovers around a resonance: lowering the gain can destabilise)."""
        if not self.stable:
            return "UNSTABLE"
        return "stable, conditionally" if np.isfinite(self.phase_margin_deg) and self.phase_margin_deg < 0 else "stable"

    @property
    def crossover_hz(self) -> float:
        return self.gain_crossover_rad_s / (2 * math.pi)

    def as_json(self) -> dict[str, Any]:
        L = self.loop
        return {"at": self.at, "gain_margin": _num(self.gain_margin), "gain_margin_db": _num(self.gain_margin_db),
                "phase_margin_deg": _num(self.phase_margin_deg), "delay_margin_s": _num(self.delay_margin_s),
                "crossover_hz": _num(self.crossover_hz),
                "phase_crossover_hz": _num(self.phase_crossover_rad_s / (2 * math.pi)),
                "stable": bool(self.stable),
                "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop_poles],
                "A": L.A.tolist(), "B": L.B.tolist(), "C": L.C.tolist(), "D": L.D.tolist(), "dt": L.dt,
                "states": L.states, "operating_point": L.operating_point}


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
    from scipy.linalg import schur, solve_triangular

    n = L.A.shape[0]
    pts = np.exp(1j * omega * L.dt) if L.dt else 1j * omega
    if not n:
        return np.full(len(pts), complex(L.D[0, 0]))
    # A = Q T Q^H once per model (unitary, so as well conditioned as A itself); each point is then
    # one triangular solve, O(n^2) instead of an O(n^3) dense solve (hundreds of states in the arm)
    key = (L.A.ctypes.data, L.B.ctypes.data, L.C.ctypes.data)
    if L.__dict__.get("_schur_key") != key:
        T, Q = schur(L.A.astype(complex), output="complex")
        L.__dict__.update(_schur_key=key, _schur=(-T, np.diag(T).copy(), Q.conj().T @ L.B[:, 0], L.C[0, :] @ Q))
    M, t_diag, Bq, Cq = L.__dict__["_schur"]
    diag = np.diag_indices(n)
    out = np.empty(len(pts), complex)
    for k, z in enumerate(pts):
        M[diag] = z - t_diag
        out[k] = Cq @ solve_triangular(M, Bq, check_finite=False) + L.D[0, 0]
    return out


def _grid(L: Linearization) -> np.ndarray:
    top = math.pi / L.dt * (1 - 1e-6) if L.dt else 1e6
    return np.logspace(-3, math.log10(top), 4000)


def crossovers(L: Linearization) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """([(w, phase margin deg)] at |L| = 1, [(w, gain margin factor)] at phase -180 deg)."""
    from scipy.optimize import brentq

    def resp(w: float) -> complex:
        return complex(frequency_response(L, np.array([w]))[0])

    w = _grid(L)
    H = frequency_response(L, w)
    gains, phases = [], []
    mag = np.log(np.abs(H) + 1e-300)
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        wc = brentq(lambda x: math.log(abs(resp(x)) + 1e-300), w[i], w[i + 1], xtol=1e-12 * w[i])
        gains.append((wc, (math.degrees(np.angle(resp(wc))) + 180.0 + 180.0) % 360.0 - 180.0))
    im = H.imag
    for i in np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (H.real[:-1] + H.real[1:] < 0)):
        wp = brentq(lambda x: resp(x).imag, w[i], w[i + 1], xtol=1e-12 * w[i])
        val = resp(wp)
        if val.real < 0:
            phases.append((wp, -1.0 / val.real))
    return gains, phases


def loop_margins(diagram: Diagram, at: str, kind: str = "discrete", **kw: Any) -> LoopMargins:
    """Gain, phase and delay margins, crossovers and closed-loop poles of the loop at ``at``.

    The gain margin is the smallest factor > 1 that brings a phase crossover to -1 (raising the
    gain destabilises); the phase margin is the smallest over all gain crossovers."""
    return margins_of(at, open_loop(diagram, at, kind, **kw))


def loop_margins_each(diagram: Diagram, ats: Sequence[str], kind: str = "discrete", **kw: Any) -> list[LoopMargins]:
    """``loop_margins`` of several loops at one operating point, linearised together."""
    return [margins_of(at, L) for at, L in zip(ats, open_loops(diagram, ats, kind, **kw))]


def margins_of(at: str, L: Linearization) -> LoopMargins:
    """Margins, crossovers and closed-loop poles of the open loop ``L`` (negative feedback)."""
    gains, phases = crossovers(L)
    upper = [(w, g) for w, g in phases if g > 1]
    gm, wpc = min(upper, key=lambda t: t[1])[::-1] if upper else (math.inf, math.nan)
    pm, wgc = min(gains, key=lambda t: t[1])[::-1] if gains else (math.inf, math.nan)
    Acl = L.A - L.B @ np.linalg.solve(np.eye(1) + L.D, L.C)  # L was negated: close w = -L-output
    poles = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0)
    # neutral poles (a stuck drive, a free integrator) count as marginally stable
    stable = bool(np.all(np.abs(poles) <= 1 + 1e-9)) if L.dt else bool(np.all(poles.real <= 1e-9))
    # the smallest delay that turns some gain crossover onto -1: its phase lag to -180 deg over its
    # frequency. With several crossovers (a joint resonance) the one with the least phase margin
    # is not always the one with the least delay margin; a negative margin there (conditionally
    # stable loop) still needs 360 deg + PM of lag.
    delay = (min(math.radians(p % 360.0) / w for w, p in gains) if stable else 0.0) if gains else math.inf
    return LoopMargins(at, gm, pm, delay, wgc, wpc, poles, stable, L)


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

    def as_json(self) -> dict[str, Any]:
        return {"input": self.input, "output": self.output, "min_eig": self.min_eig, "worst_hz": self.worst_hz,
                "passive_frequency_test": self.passive_frequency_test, "passive_lmi": self.passive_lmi,
                "input_feedforward_index": self.input_index}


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


def passivity_of(G: Linearization, input: str = "u", output: str = "y", omega: np.ndarray | None = None,
                 lmi: bool = True) -> PassivityResult:
    """``lmi=False`` skips python-control's LMI (seconds for tens of states)."""
    import control

    sys = G.ss
    nyq = math.pi / G.dt if G.dt else None
    if omega is None:
        top = nyq * 0.999 if nyq else 1e6
        omega = np.logspace(-3, math.log10(top), 2000)
    resp = sys(1j * omega) if not G.dt else sys(np.exp(1j * omega * G.dt))
    resp = np.asarray(resp).reshape(sys.noutputs, sys.ninputs, -1)
    eigs = np.array([np.linalg.eigvalsh((resp[:, :, k] + resp[:, :, k].conj().T) / 2).min()
                     for k in range(resp.shape[2])])
    worst = int(np.argmin(eigs))
    passive_lmi: bool | None
    index: float | None
    try:
        if not lmi:
            raise ImportError("LMI not requested")
        import cvxopt  # noqa: F401

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            passive_lmi = bool(control.ispassive(sys))
            try:
                index = float(control.passivity.get_input_ff_index(sys))
            except Exception:
                index = None
    except ImportError:
        passive_lmi, index = None, None
    return PassivityResult(input, output, float(eigs[worst]), float(omega[worst] / (2 * math.pi)),
                           bool(eigs.min() >= -1e-9), passive_lmi, index, G)
