"""Force-feedback path generation with collision detection (paper B Eq. 24-29, reconstructed).

Per task axis (x, y, z, Ry), at the Cartesian rate:
- the estimated external force f_hat = D ddx + K dx (Eq. 24) is averaged over a window Dt
  (Eq. 25; "10 s" as printed, read as 10 ms) with a ring buffer;
- a collision is declared when |mean| reaches F_cd, and released when the unmodified reference
  would press into the contact with less than ``release`` x F_cd (its own impedance force
  K dx + D ddx, signed along the contact force: it retreats) or when the held contact presses with
  less than that (the object gave way, an external push ended);
- the generated path blends the reference with a holding target (Eq. 27-28):
  x_pg = C1 x_d + C2 x_h, C1 = 1 - c, C2 = c, so C1 + C2 = I and both lie in [0, 1] (we read the
  paper's C2 in [-1, 0] as a sign convention on its second term). The holding target
  x_h = x - sign(f) F_cd / K is the pose at which the impedance presses with exactly F_cd
  (Eq. 26 at rest), latched at detection (``latch`` = 1; re-solving it every cycle from the
  measured pose lets the hold chase an axis that yields, e.g. the tool pushed away in free space,
  without end) and low-pass filtered; c follows the collision flag through a third-order filter,
  so x_pg, dx_pg and ddx_pg stay continuous and bounded, and ddx_pg is the rate of dx_pg (its
  c ddx_h term included: VDC's feedforward and paper B Eq. 20-23 need it). Without collision
  c = 0: x_pg = x_d.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from jointsim.components.block import Block, Parameter, SymDict

from .cartesian_b import D_PAPER_B, K_PAPER_B, TaskAcceleration
from .impedance import TaskPosition, TaskVelocity, sized_parameters


class PathGenerator(Block):
    cartesian_period = 200e-6

    def __init__(self, name: str, window: float = 10e-3, size: int = 4, **params: Any) -> None:
        """``size``: the task coordinates (4: paper B's x, y, z, Ry; 6: a URDF arm's pose, every
        rotation with Ry's defaults)."""
        self.n_window = max(1, int(round(window / self.cartesian_period)))
        self.m = size
        self.parameters = (
            Parameter("K", np.diag(K_PAPER_B).tolist(), "N/m|N.m/rad", "impedance stiffness per axis", positive=True),
            Parameter("D", np.diag(D_PAPER_B).tolist(), "N.s/m|N.m.s/rad", "impedance damping per axis", lower=0.0),
            Parameter("F_cd", (10.0, 10.0, 10.0, 1.0), "N|N.m", "collision threshold (paper B Tab. 3)", positive=True),
            Parameter("release", 0.9, "1", "release when the reference presses below this x F_cd", lower=0.0,
                      upper=1.0),
            Parameter("w_blend", 30.0, "rad/s", "bandwidth of the blend c (third order)", positive=True),
            Parameter("w_hold", 30.0, "rad/s", "bandwidth of the holding target", positive=True),
            Parameter("latch", 1.0, "1", "1: hold the pose latched at detection, 0: re-solve Eq. 26 each cycle",
                      lower=0.0, upper=1.0),
            Parameter("enabled", 1.0, "1", "1: collision detection on, 0: x_pg = x_d", lower=0.0, upper=1.0),
        )
        self.parameters = sized_parameters(self.parameters, size, size)
        super().__init__(name, sample_period=self.cartesian_period, **params)

    def declare(self) -> None:
        m = self.m
        self.add_input("x_d", TaskPosition(m))
        self.add_input("dx_d", TaskVelocity(m), default=0.0)
        self.add_input("ddx_d", TaskAcceleration(m), default=0.0)
        self.add_input("x", TaskPosition(m), description="measured task pose")
        self.add_input("dx", TaskVelocity(m), description="measured task velocity")
        self.add_output("x_pg", TaskPosition(m))
        self.add_output("dx_pg", TaskVelocity(m))
        self.add_output("ddx_pg", TaskAcceleration(m))
        self.add_output("collision", None, size=m, description="collision flag per axis")
        self.add_output("f_mean", None, size=m, description="windowed mean of f_hat (Eq. 25)")
        self.add_state("buffer", None, size=m * self.n_window, recorded=False)  # f_mean is the output
        # x_lock: the pose latched at detection; ddx_h: the holding target's acceleration (in ddx_pg)
        for state in ("flag", "c", "dc", "ddc", "x_h", "dx_h", "ddx_h", "x_lock"):
            self.add_state(state, None, size=m)
        self.add_state("started", None)  # the holding target starts at the first measured pose

    def _pg(self, x: SymDict, u: SymDict) -> dict[str, Any]:
        c, dc, ddc = x["c"], x["dc"], x["ddc"]
        xh, dxh, ddxh = x["x_h"], x["dx_h"], x["ddx_h"]
        x_pg = (1 - c) * u["x_d"] + c * xh
        dx_pg = (1 - c) * u["dx_d"] + c * dxh + dc * (xh - u["x_d"])
        ddx_pg = (1 - c) * u["ddx_d"] + c * ddxh + 2 * dc * (dxh - u["dx_d"]) + ddc * (xh - u["x_d"])
        return {"x_pg": x_pg, "dx_pg": dx_pg, "ddx_pg": ddx_pg}

    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        mean = ca.sum2(ca.reshape(x["buffer"], self.m, self.n_window)) / self.n_window
        return {**self._pg(x, u), "collision": x["flag"], "f_mean": mean}

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        ts = self.sample_period
        pg = self._pg(x, u)
        f_hat = p["D"] * (u["dx"] - pg["dx_pg"]) + p["K"] * (u["x"] - pg["x_pg"])  # Eq. 24
        buf = ca.vertcat(x["buffer"][self.m:], f_hat) if self.n_window > 1 else f_hat
        mean = ca.sum2(ca.reshape(buf, self.m, self.n_window)) / self.n_window  # Eq. 25
        hit = ca.fabs(mean) >= p["F_cd"]
        # the plain reference's static pressing force K (x - x_d): its damping term D (dx - dx_d) is
        # instantaneous (not windowed like Eq. 25) and, on the Ry axis (D = 57 N.m.s/rad), a 0.02 rad/s
        # pitch ripple after the impact alone swung it by the whole 1 N.m threshold, so the hold released
        # and re-latched every few cycles (issue 15)
        ref_force = p["K"] * (u["x"] - u["x_d"])
        # release when the plain reference itself would press into the contact with less than release x F_cd
        # (it retreats), or when the held contact no longer presses (the object gave way, the push ended)
        level = p["release"] * p["F_cd"]
        retreats = ca.sign(mean) * ref_force < level
        gave_way = ca.fabs(mean) < level
        flag = p["enabled"] * ca.if_else(retreats, 0, ca.if_else(hit, 1, ca.if_else(gave_way, 0, x["flag"])))
        w = p["w_blend"]  # third-order critically damped filter: c, dc, ddc continuous
        dddc = w**3 * (flag - x["c"]) - 3 * w**2 * x["dc"] - 3 * w * x["ddc"]
        ddc1 = x["ddc"] + ts * dddc
        dc1 = x["dc"] + ts * ddc1
        c1 = ca.fmin(ca.fmax(x["c"] + ts * dc1, 0), 1)
        press = u["x"] - ca.sign(mean) * p["F_cd"] / p["K"]  # the pose that presses with F_cd (Eq. 26)
        rising = (flag > 0) * (x["flag"] <= 0)
        lock = ca.if_else(rising, press, x["x_lock"])
        target = ca.if_else(flag > 0, p["latch"] * lock + (1 - p["latch"]) * press, u["x"])
        wh = p["w_hold"]
        # the holding target starts at the latched pose at detection (it follows the measured pose
        # before): c, dc, ddc are still zero then, so x_pg and its rates stay continuous; filtering it
        # from the measured pose instead lifted x_pg toward the stopped tool while c rose, and the tool
        # left the table for 50 ms and came back with 18 N (issue 15)
        fresh = rising * p["latch"] * (x["c"] <= 0)  # a first hold: the blend has not begun
        xh = ca.if_else(x["started"] > 0, ca.if_else(fresh > 0, lock, x["x_h"]), u["x"])
        dxh = ca.if_else(fresh > 0, 0, x["dx_h"])
        ddxh = wh**2 * (target - xh) - 2 * wh * dxh
        dxh1 = dxh + ts * ddxh
        return {"buffer": buf, "flag": flag, "c": c1, "dc": dc1, "ddc": ddc1, "x_h": xh + ts * dxh1,
                "dx_h": dxh1, "ddx_h": ddxh, "x_lock": lock,
                "started": 1}
