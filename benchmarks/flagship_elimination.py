"""Where the collision flagship's time goes: time one fused hyperperiod in generated C with one model
part replaced by a trivial stand-in at a time. More reliable than instruction counts (gcc merges
much; libm calls and PLT calls cost far more than their count says).

    python -m jointsim.benchmarks.flagship_elimination [--method rk4|symplectic] [--inline] [PART ...]
    python -m jointsim.benchmarks.flagship_elimination --blocks   # instructions per block and hyperperiod

PART: base (nothing replaced), noise (torque-sensor noise), friction_exp (the Stribeck exponential),
arm (the rigid arm's forward dynamics), encoder (quantisers), curtailed (the curtailed law instead of
VDC). Each part runs in a fresh process, because the stand-ins patch model classes. The stand-ins
change the dynamics, so read differences of a few per cent as noise."""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from typing import Any

EVALUATIONS = {"rk4": 4, "symplectic": 1}  # plant evaluations per step
PARTS = ("base", "noise", "friction_exp", "arm", "encoder", "curtailed")


def _patch(part: str) -> str:
    """Replace one model part by a trivial stand-in; returns the Cartesian law to build."""
    import casadi as ca

    if part == "noise":
        from jointsim.components.physics import sensors

        sensors.lcg_normal = lambda state: (0 * state, state)
    elif part == "friction_exp":
        from jointsim.components.physics import friction

        def regressor(self, v, p, ctx):  # noqa: ANN001, ANN202 - same signature as the patched method
            sgn = ca.sign(v)
            return ca.horzcat(sgn, sgn, v, 0 * v)

        friction.PaperBFriction.regressor = regressor
    elif part == "arm":
        from jointsim.components.physics import manipulator

        manipulator.RigidArm.forward_dynamics_expr = lambda self, q, dq, tau, f_ext, g: (tau - 0.1 * dq) / 3.0
    elif part == "encoder":
        from jointsim.components.physics import sensors

        sensors.Encoder.outputs = lambda self, t, x, u, p: {"phi_meas": u["phi"] / p["ratio"]}
    return "curtailed" if part == "curtailed" else "vdc"


def hyperperiod_us(part: str, method: str, inline: bool = False, n: int = 5000, repeats: int = 7) -> float:
    """Microseconds per hyperperiod (4 base steps) of the collision diagram, native, folded n times;
    the best of ``repeats`` (this machine's timing noise is +-10 %). ``inline``: parameters as constants."""
    from jointsim.experiments import collision
    from jointsim.systems.layout import RunLayout

    law = _patch(part)
    lay = RunLayout(collision.build(law=law, motor="bldc", t_end=0.01).plan(None))
    call, X, P = folded_hyperperiod(lay, method, inline, n)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        call(X, P)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def folded_hyperperiod(lay: Any, method: str, inline: bool, n: int) -> tuple[Any, Any, Any]:
    """(a native call running ``n`` hyperperiods of ``lay``'s diagram by ``method``, its start state and
    parameters), called once (built, warm)."""
    from jointsim.systems import codegen
    from jointsim.systems.buffered import BufferedCall
    from jointsim.systems.master import CompiledEngine

    fn, _ = codegen.native(CompiledEngine(lay, method, 20, inline_parameters=inline).hyper.fold(n))
    call, X, P = BufferedCall(fn), lay.x0(), lay.p0()
    call(X, P)
    return call, X, P


def block_instructions(method: str = "rk4") -> list[tuple[str, int, int, bool]]:
    """(block, its instructions per evaluation (outputs + update or derivatives), per hyperperiod, an
    upper bound?) for every block, most first: discrete blocks count their hits, continuous ones with
    states their evaluations (4 per RK4 step, and the output phase), stateless ones one per base step at
    most (an upper bound: the fused map drops what nothing reads, such as the waypoints between the
    Cartesian controller's hits). Counted before the fused map's common subexpressions are merged (its
    total is smaller: forward kinematics shared by outputs and dynamics, constants folded)."""
    from jointsim.experiments import collision

    plan = collision.build(t_end=0.01).plan(None)
    m = plan.hyperperiod
    stages = EVALUATIONS[method]
    rows = []
    for name, blk in plan.blocks.items():
        model = blk.model
        if model is None:
            continue
        rate = plan.rates.get(name)
        per = model.out.n_instructions() + model.dyn.n_instructions()
        stateless = not blk.states
        if rate is not None and rate.period:
            hits = m // rate.period
        else:
            hits = m if stateless else m * (stages + 1)
        rows.append((name, per, per * hits, stateless and not (rate is not None and rate.period)))
    return sorted(rows, key=lambda r: -r[2])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("parts", nargs="*", help=f"any of {', '.join(PARTS)} (default: all)")
    ap.add_argument("--method", default="symplectic", choices=("rk4", "symplectic"))
    ap.add_argument("--inline", action="store_true", help="parameters inlined as constants (the real-time set-up)")
    ap.add_argument("--blocks", action="store_true", help="instructions per block instead of timings")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # the child process: time this part and print it
    args = ap.parse_args(argv)
    if args.one:
        print(hyperperiod_us(args.one, args.method, args.inline))
        return 0
    if args.blocks:
        rows = block_instructions(args.method)
        total = sum(r[2] for r in rows)
        for name, per, hyper, bound in rows:
            print(f"{name:16s} {per:6d} per evaluation {'<=' if bound else '  '}{hyper:7d} per hyperperiod "
                  f"({hyper / total:5.1%})")
        print(f"{'total':16s} {'':6s}                {total:9d} (<=: stateless, at most once per step; before "
              "common subexpressions are merged)")
        return 0
    unknown = [p for p in args.parts if p not in PARTS]
    if unknown:
        ap.error(f"unknown part {unknown[0]!r}; expected one of {', '.join(PARTS)}")
    base = None
    for part in args.parts or PARTS:
        out = subprocess.run([sys.executable, "-m", "jointsim.benchmarks.flagship_elimination", "--one", part,
                              "--method", args.method] + ["--inline"] * args.inline,
                             capture_output=True, text=True, check=True)
        us = float(out.stdout.strip().splitlines()[-1])
        base = us if part == "base" else base
        delta = f"  ({us - base:+.2f} us against base)" if base is not None and part != "base" else ""
        print(f"{part:14s} {us:6.2f} us per hyperperiod ({args.method}){delta}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
