"""The picture of a loop's margins: Bode (gain crossovers and the phase crossover marked with their
margins), Nyquist near -1 (the crossovers on the unit circle, -1/GM on the axis), the closed-loop
poles and their crowded part. One figure for report.html, ``LoopMargins.figure()`` and Jupyter."""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np


class LoopMargins(Protocol):
    """What a figure reads of margins.LoopMargins (named here, not imported: margins imports this
    module for its figure)."""

    loop: Any  # the open loop's linear.Linearization
    crossings: list[Any]  # margins.Crossover, each with hz and margin_deg
    gain_margin: float
    gain_margin_db: float
    phase_crossover_rad_s: float
    closed_loop_poles: np.ndarray
    verdict: str

    def response(self, omega: np.ndarray) -> np.ndarray: ...


def png_data_uri(fig: Any, dpi: int = 100) -> str:
    """A figure as an embeddable PNG (data: URI), for report.html and Jupyter."""
    import base64
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def loop_figure(m: LoopMargins) -> Any:
    """A matplotlib figure of the loop ``m`` (four panels); the caller saves or shows it."""
    import matplotlib.pyplot as plt

    L = m.loop
    top = math.pi / L.dt * 0.999 if L.dt else 1e5
    w = np.logspace(-1, math.log10(top), 800)
    H = m.response(w)
    f = w / (2 * math.pi)
    fig, ax = plt.subplots(1, 4, figsize=(13, 3.4))
    ax[0].semilogx(f, 20 * np.log10(np.abs(H) + 1e-300), label="|L|")
    ax[0].axhline(0, color="k", lw=0.6)
    ax[0].set_ylabel("|L| [dB]")
    ax[0].set_xlabel("frequency [Hz]")
    phase = ax[0].twinx()
    phase.semilogx(f, np.degrees(np.unwrap(np.angle(H))), color="tab:orange", lw=0.9)
    phase.set_ylabel("phase, unwrapped [deg]", color="tab:orange")
    for c in m.crossings:  # every gain crossover with its phase margin
        ax[0].axvline(c.hz, color="tab:green", ls="--", lw=0.8)
        ax[0].annotate(f"PM {c.margin_deg:.3g} deg\n{c.hz:.3g} Hz", (c.hz, 0), textcoords="offset points",
                       xytext=(4, 6), fontsize=7, color="tab:green")
    if math.isfinite(m.gain_margin):
        hz = m.phase_crossover_rad_s / (2 * math.pi)
        ax[0].axvline(hz, color="tab:red", ls=":", lw=0.8)
        ax[0].annotate(f"GM {m.gain_margin_db:.3g} dB\n{hz:.3g} Hz", (hz, -m.gain_margin_db),
                       textcoords="offset points", xytext=(4, -18), fontsize=7, color="tab:red")
    ax[0].set_title(f"Bode: {m.verdict}")
    ax[1].plot(H.real, H.imag, lw=0.9)
    ax[1].plot(H.real, -H.imag, lw=0.6, ls="--", color="tab:blue")
    th = np.linspace(0, 2 * math.pi, 200)
    ax[1].plot(np.cos(th), np.sin(th), color="0.7", lw=0.5)
    ax[1].plot([-1], [0], "r+", ms=12)
    for c in m.crossings:
        z = np.exp(1j * math.radians(c.phase_deg))
        ax[1].plot([z.real], [z.imag], "o", color="tab:green", ms=4)
    if math.isfinite(m.gain_margin):
        ax[1].plot([-1 / m.gain_margin], [0], "s", color="tab:red", ms=4)
    ax[1].set_xlim(-3, 3)
    ax[1].set_ylim(-3, 3)
    ax[1].set_title("Nyquist near -1 (o crossovers, s: -1/GM)")
    p = m.closed_loop_poles
    if L.dt:
        ax[2].plot(np.cos(th), np.sin(th), "k", lw=0.5)
    ax[2].plot(p.real, p.imag, "x")
    ax[2].set_title("closed-loop poles" + (" (z)" if L.dt else " (s)"))
    # where the poles crowd (near z = 1, or the slowest in s): the panel the whole map cannot show
    near = p[np.abs(p - 1) < 0.2] if L.dt else p[np.argsort(np.abs(p.real))[: max(1, len(p) // 3)]]
    if len(near):
        ax[3].plot(near.real, near.imag, "x", color="tab:red")
        if L.dt:
            arc = np.linspace(-0.25, 0.25, 200)
            ax[3].plot(np.cos(arc), np.sin(arc), "k", lw=0.5)
        pad = max(np.ptp(near.real), np.ptp(near.imag), 1e-6) * 0.2
        ax[3].set_xlim(near.real.min() - pad, near.real.max() + pad)
        ax[3].set_ylim(near.imag.min() - pad, near.imag.max() + pad)
    ax[3].set_title(f"zoom: {len(near)} poles " + ("near z = 1" if L.dt else "(slowest third)"))
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
