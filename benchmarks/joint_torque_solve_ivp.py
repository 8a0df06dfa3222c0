"""Hand-written baseline: the `joint_torque` closed loop in plain numpy + scipy, as an engineer would
write it without jointsim (issue 9: the compiled engine must be at least 20x faster than this).

One flexible joint (paper B Eq. 12-13 without friction): BLDC dq model driven by a 20 kHz FOC
current loop (PI with decoupling, voltage limit, back-calculation anti-windup), 1:160 harmonic drive
with motor-side inertia B, torsional spring K, D to a 2 kg m^2 link held by a soft spring, a torque
sensor with a first-order filter (one sample of lag) and a 20 kHz torque PD with a filtered
derivative; a 20 N.m step of desired torque at 10 ms. Sensor noise is left out (the jointsim run it
is compared with sets it to zero too).

The controllers are sampled: between samples the voltages are held and the plant is integrated
with `solve_ivp` (RK45) over the 50 us period, restarting at each sample, the usual way to put a
digital controller around an ODE in scipy. Parameters come from the same TOML file, converted to
SI here by hand."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

PARAMS = Path(__file__).resolve().parents[1] / "components" / "params" / "sooss_4dof.toml"
if not PARAMS.exists():  # installed: the parameter file ships inside the components package
    import jointsim.components as components
    PARAMS = Path(components.__file__).parent / "params" / "sooss_4dof.toml"


@dataclass
class JointParameters:
    ratio: float
    B: float  # motor-side inertia, link-side units [kg m^2]
    K: float  # joint stiffness [N m/rad]
    D: float  # joint damping [N m s/rad]
    R: float  # per-phase resistance [ohm]
    L: float  # per-phase inductance [H]
    kt: float  # torque constant [N m/A]
    pole_pairs: float
    v_dc: float  # [V]
    i_max: float  # [A]
    bandwidth_hz: float  # current loop
    sensor_cutoff_hz: float
    h: float = 50e-6  # both controllers and the sensor sample at 20 kHz
    J_link: float = 2.0
    k_ground: float = 200.0
    d_ground: float = 20.0
    kp: float = 3.0  # torque PD
    kd: float = 0.002
    pd_cutoff_hz: float = 1000.0
    k_aw: float = 0.5
    t_step: float = 0.01
    tau_step: float = 20.0


def load(joint: int = 1, path: Path = PARAMS) -> JointParameters:
    """Joint ``joint`` (0-based) of the TOML set; the file's units (mH, mN.m/A, kN.m/rad) to SI."""
    data = tomllib.loads(path.read_text())
    j, m = data["joint"], data["motor"]
    return JointParameters(
        ratio=j["gear_ratio"], B=j["motor_side_inertia_kgm2"][joint], K=j["stiffness_kNm_per_rad"][joint] * 1e3,
        D=j["spring_damping_Nms_per_rad"][joint], R=m["resistance_ohm"][joint] / 2,
        L=m["inductance_mH"][joint] * 1e-3 / 2, kt=m["torque_constant_mNm_per_A"][joint] * 1e-3,
        pole_pairs=m["pole_pairs"][joint], v_dc=m["voltage_V"][joint], i_max=m["current_limit_A"][joint],
        bandwidth_hz=data["current_loop"]["bandwidth_Hz"], sensor_cutoff_hz=data["sensors"]["torque_filter_Hz"])


def plant(t: float, x: np.ndarray, v_d: float, v_q: float, p: JointParameters) -> np.ndarray:
    """x = [i_d, i_q, theta, dtheta, phi, w]: currents, motor side (link units), link."""
    i_d, i_q, theta, dtheta, phi, w = x
    psi = p.kt / (1.5 * p.pole_pairs)
    w_e = p.pole_pairs * p.ratio * dtheta
    tau_spring = p.K * (theta - phi) + p.D * (dtheta - w)
    tau_motor = 1.5 * p.pole_pairs * psi * i_q  # L_d = L_q: no reluctance torque
    return np.array([
        (v_d - p.R * i_d + w_e * p.L * i_q) / p.L,
        (v_q - p.R * i_q - w_e * (p.L * i_d + psi)) / p.L,
        dtheta,
        (p.ratio * tau_motor - tau_spring) / p.B,
        w,
        (tau_spring - p.k_ground * phi - p.d_ground * w) / p.J_link,
    ])


def simulate(t_end: float = 0.1, p: JointParameters | None = None, rtol: float = 1e-3,
             atol: float = 1e-6) -> dict[str, np.ndarray]:
    """Samples at every controller period: time, spring torque, measured torque, i_q, link speed.
    solve_ivp's default tolerances already put its error far below jointsim's fixed-step RK4's."""
    p = p or load()
    h = p.h
    n = int(round(t_end / h))
    x = np.zeros(6)
    y_sensor = 0.0  # filtered torque (sensor state)
    prev, dtau = 0.0, 0.0  # PD: last measurement, filtered derivative
    int_d = int_q = 0.0  # FOC integrators
    a_sensor = 1 - math.exp(-2 * math.pi * p.sensor_cutoff_hz * h)
    a_pd = 1 - math.exp(-2 * math.pi * p.pd_cutoff_hz * h)
    wc = 2 * math.pi * p.bandwidth_hz
    kp_i, ki_i = p.L * wc, p.R * wc
    psi = p.kt / (1.5 * p.pole_pairs)
    v_max = p.v_dc / math.sqrt(3)
    out = {k: np.empty(n + 1) for k in ("t", "tau", "tau_meas", "i_q", "w")}
    for k in range(n + 1):
        t = k * h
        i_d, i_q, theta, dtheta, phi, w = x
        tau_spring = p.K * (theta - phi) + p.D * (dtheta - w)
        out["t"][k], out["tau"][k], out["tau_meas"][k], out["i_q"][k], out["w"][k] = t, tau_spring, y_sensor, i_q, w
        if k == n:
            break
        # torque PD (link side) -> shaft torque -> q-current reference
        tau_d = p.tau_step if t >= p.t_step else 0.0
        tau_m = tau_d + p.kp * (tau_d - y_sensor) - p.kd * dtau
        iq_ref = min(max(tau_m / p.ratio / p.kt, -p.i_max), p.i_max)
        # FOC: PI + decoupling, voltage limited, back-calculation anti-windup
        w_e = p.pole_pairs * p.ratio * dtheta
        vd = kp_i * (-i_d) + int_d - w_e * p.L * i_q
        vq = kp_i * (iq_ref - i_q) + int_q + w_e * (p.L * i_d + psi)
        scale = min(1.0, v_max / math.sqrt(max(vd * vd + vq * vq, 1e-24)))
        vd_s, vq_s = scale * vd, scale * vq
        int_d += h * ki_i * (-i_d) + p.k_aw * (vd_s - vd)
        int_q += h * ki_i * (iq_ref - i_q) + p.k_aw * (vq_s - vq)
        # PD derivative filter and the sensor's first-order filter
        dtau += a_pd * ((y_sensor - prev) / h - dtau)
        prev = y_sensor
        y_sensor += a_sensor * (tau_spring - y_sensor)
        # the plant over one sample period with the voltages held
        sol = solve_ivp(plant, (t, t + h), x, args=(vd_s, vq_s, p), rtol=rtol, atol=atol)
        x = sol.y[:, -1]
    return out


if __name__ == "__main__":
    import time

    t0 = time.perf_counter()
    r = simulate()
    print(f"solve_ivp baseline: 0.1 s of joint_torque in {time.perf_counter() - t0:.2f} s; "
          f"final spring torque {r['tau'][-1]:.4f} N.m")
