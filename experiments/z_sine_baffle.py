"""Paper B 6.3: the tool follows a sine along z of 70 mm amplitude, and a baffle 52 mm below the
sine's centre (the paper's z = -357 mm) stops the downward swing. VDC impedance against the
curtailed classical law (Eq. 6 without Lambda and mu). Paper: the classical law leaves the plane
with a large bias and dithers at high acceleration; VDC does not.

By default the whole paper-B controller runs, path generator with collision detection included
("all x_d in the controllers are replaced by the generated ones"); ``collision_detection=False``
gives the bare impedance laws. The paper's claims hold with it and not without: without it VDC's
required-motion feed-forward (M ddx_d of the sine) keeps acting on the blocked arm and lifts it off
the baffle early."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from jointsim.analysis.paper_table import PaperRow, compare, within
from jointsim.analysis.paper_table import markdown as paper_markdown
from jointsim.components.control.cartesian_b import TaskAcceleration
from jointsim.components.control.impedance import TaskPosition, TaskVelocity
from jointsim.components.physics import Baffle
from jointsim.components.sources_task import VectorSine
from jointsim.experiments.paper_b import (
    JOINT_TERMS,
    LAW_OPTION,
    build_arm_b,
    energy_sections,
    paper_b_energy,
    stability_row,
)
from jointsim.systems.arm import flexible_arm
from jointsim.systems.diagram import Diagram
from jointsim.systems.experiment import Experiment
from jointsim.systems.results import over, save_panels, write_experiment
from jointsim.systems.run_config import RunConfig

REPORT = "z_sine_baffle.md"
DEFAULTS = {"t_end": 8.0, "step": 50e-6, "output_step": 1e-3}
NATIVE = True  # 8 s runs at 20 kHz: generated C unless --no-native
MAIN_SIGNALS = ["arm.tool_pos", "ref.y", "baffle.force_n"]
Q0 = (0.0, -0.8, 1.6, -0.8)
AMPLITUDE, LIMIT, FREQUENCY = 0.070, 0.052, 0.5
# the tool port as the environment sees it (contact wrench in, tool velocity out; frequency test):
# pressed on the baffle at the first trough, and free at the next crest
PASSIVITY = {f"tool z, {where} ({t:g} s)": {"input": "arm.f_ext", "output": "arm.tool_vel", "channels": [(2, 2)],
                                           "t_op": t, "lmi": False, "terms": JOINT_TERMS}
             for where, t in (("on the baffle", 1.5), ("free", 2.5))}
BIAS_CLAIM = "the curtailed classical law leaves the plane with a larger bias than VDC"


def build(law: str = "vdc", friction_mode: str = "adaptive", params: str = "sooss_4dof", motor: str = "lag",
          collision_detection: bool = True, energy: bool = False, **overrides: Any) -> Diagram:

    x0 = flexible_arm(params, motor, q0=Q0)._leaf_block("arm").arm.task(np.array(Q0))
    baffle = Baffle("baffle", z=float(x0[2] - LIMIT), k=2e5, c=200.0)
    ref = VectorSine("ref", x0, (0.0, 0.0, 1.0, 0.0), AMPLITUDE, FREQUENCY, TaskPosition, TaskVelocity,
                     TaskAcceleration)
    d = build_arm_b("z_sine_baffle", Q0, ref, [baffle], law, friction_mode, collision_detection, params, motor,
                    energy)
    for path, value in overrides.items():
        d.set(path, value)
    d.run = RunConfig(**DEFAULTS)
    d.experiment = {"law": law, "z_baffle": float(x0[2] - LIMIT), "collision_detection": collision_detection}
    return d


def metrics(result: Any, diagram: Diagram) -> dict[str, Any]:
    t = result.time
    z, zr = result["arm.tool_pos"][:, 2], result["ref.y"][:, 2]
    F = result["baffle.force_n"]
    zb = diagram.experiment["z_baffle"]
    late = t >= 1.0 / FREQUENCY  # after the first cycle
    free = late & (zr > zb + 0.01)  # the reference is above the plane: the tool should follow it
    leaving = late & (zr > zb) & (zr < zb + 0.02) & (np.gradient(zr) > 0)  # just after lift-off
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, 5.0, fs=1.0 / (t[1] - t[0]), output="sos")
    dither = z - sosfiltfilt(sos, z)
    contact = late & (F > 0.1)
    return {"law": diagram.experiment["law"], "collision_detection": diagram.experiment["collision_detection"],
            "free_tracking_rms_m": float(np.sqrt(over(free, (z - zr) ** 2))),
            "leaving_bias_m": over(leaving, np.abs(z - zr)), "leaving_offset_m": over(leaving, z - zr),
            "dither_rms_m": float(np.sqrt(over(late, dither**2))),
            "contact_fraction": over(late, (F > 0.1).astype(float)),
            "peak_force_n": over(late, F, np.max), "mean_contact_force_n":
                float(np.mean(F[contact])) if contact.any() else 0.0,
            "contact_losses": int(np.sum((F[late][:-1] > 0.1) & (F[late][1:] <= 0.1))),
            "lowest_excursion_m": float(z[0] - np.min(z)), **paper_b_energy(result, diagram)}


def run_all(out: Path) -> list[dict[str, Any]]:
    """Both laws with the path generator (the paper's controller) and without it (bare laws)."""

    rows, runs = [], []
    for cd in (True, False):
        for law in ("vdc", "curtailed"):
            d = build(law, collision_detection=cd, energy=True)
            r = d.simulate(native=EXPERIMENT.uses_native())
            rows.append(metrics(r, d))
            runs.append((f"{law}, CD {'on' if cd else 'off'}", r))
    write_experiment(out, rows, REPORT, markdown(rows))
    _plot(runs, diagram_z=build().experiment["z_baffle"], path=out / "z_sine_baffle.png")
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["# Paper B 6.3: z sine against a baffle", "",
             "| law | collision detection | free tracking rms [mm] | bias leaving the plane [mm] | dither rms [mm] | "
             "contact losses | peak force [N] |", "|---|---|---|---|---|---|---|"]
    for m in rows:
        lines.append(f"| {m['law']} | {'on' if m['collision_detection'] else 'off'} | "
                     f"{m['free_tracking_rms_m'] * 1e3:.3g} | {m['leaving_bias_m'] * 1e3:.3g} | "
                     f"{m['dither_rms_m'] * 1e3:.3g} | {m['contact_losses']} | {m['peak_force_n']:.3g} |")
    lines += ["", "![tool z against the baffle](z_sine_baffle.png)", ""]
    paper = {m["law"]: m for m in rows if m["collision_detection"]}
    if set(paper) == {"vdc", "curtailed"}:

        lines.append(paper_markdown(paper_rows(paper["vdc"], paper["curtailed"]),
                                    "Paper B 6.3 against these runs (the paper's controller: collision detection on)"))
    lines.append(energy_sections(rows, lambda r: f"{r['law']}, CD {'on' if r['collision_detection'] else 'off'}"))
    for cd in (True, False):
        pair = {m["law"]: m for m in rows if m["collision_detection"] == cd}
        if set(pair) != {"vdc", "curtailed"}:
            continue
        v, c = pair["vdc"], pair["curtailed"]
        setting = "on (the paper's controller)" if cd else "off (bare laws)"
        lines += [f"With collision detection {setting}:",
                  _claim(v, c, "leaving_bias_m", BIAS_CLAIM),
                  _claim(v, c, "dither_rms_m", "it dithers more"), ""]
    return "\n".join(lines)


def paper_rows(v: dict[str, Any], c: dict[str, Any]) -> list[Any]:
    """Paper B 6.3's statements, each computed from the VDC (v) and curtailed (c) runs."""

    def larger(key: str, figure: str, why_not: str = "VDC's figure is the larger here") -> Any:
        return PaperRow(figure, "curtailed > VDC", f"{c[key] * 1e3:.3g} vs {v[key] * 1e3:.3g} mm", "curtailed larger",
                        bool(c[key] > v[key]), "" if c[key] > v[key] else why_not)

    lead = [m.get("leaving_offset_m", float("nan")) * 1e3 for m in (c, v)]
    # the sign says which way each tool is off: the paper's classical-law bias is a lag (inertia not fed forward)
    departure = (f"the curtailed law's tool lags the reference by {-lead[0]:.3g} mm on leaving (signed mean "
                 f"{lead[0]:+.3g} mm), as the paper's classical law does; VDC's leads it by {lead[1]:+.3g} mm: while "
                 "the plane holds the tool, VDC's feedforward of the required upward acceleration (Eq. 10, M dV_r) "
                 "already pushes the arm up, which the plane does not resist, so it lifts off ahead of the reference")

    return [compare("baffle limits the downward swing [mm]", LIMIT * 1e3, v["lowest_excursion_m"] * 1e3,
                    "within 2 mm", within(2.0), "{:.3g}",
                    reason="the tool presses into the 2e5 N/m baffle and the arm's compliance adds to it"),
            larger("leaving_bias_m", "bias when leaving the plane [mm]", departure),
            larger("dither_rms_m", "dithering at high acceleration (rms above 5 Hz) [mm]"),
            stability_row(v)]


def _claim(v: dict[str, Any], c: dict[str, Any], key: str, text: str) -> str:
    """A paper claim that the curtailed law (c) has the larger figure than VDC (v), checked."""
    verdict = "agrees" if c[key] > v[key] else "disagrees"
    return f"- {text}: **{verdict}** ({c[key] * 1e3:.3g} vs {v[key] * 1e3:.3g} mm)"


def _plot(runs: list[Any], diagram_z: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(runs[0][1].time, runs[0][1]["ref.y"][:, 2] * 1e3, "k--", lw=0.8, label="reference")
    ax[0].axhline(diagram_z * 1e3, color="gray", lw=2, label="baffle")
    for law, r in runs:
        ax[0].plot(r.time, r["arm.tool_pos"][:, 2] * 1e3, lw=1, label=law)
        ax[1].plot(r.time, r["baffle.force_n"], lw=0.8, label=law)
    ax[0].set_ylabel("tool z [mm]")
    ax[1].set_ylabel("baffle force [N]")
    ax[1].set_xlabel("time [s]")
    save_panels(fig, ax, path)


EXPERIMENT = Experiment(
    "z_sine_baffle", build, __doc__ or "", tuple(MAIN_SIGNALS), metrics, passivity=PASSIVITY, native=NATIVE,
    options=(LAW_OPTION,), run_all=run_all, report=REPORT)
