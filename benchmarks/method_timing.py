"""The collision flagship's hyperperiod in generated C under each integration method (issue 33), the
methods timed in turn, round after round, so this VM's slow spells hit all alike (a whole run's rate
scatters by 20 % between runs here; this does not). Prints microseconds per 200 us hyperperiod, the
real-time factor of the simulation alone, and the speed over RK4 measured in the same process.

    python -m jointsim.benchmarks.method_timing [--rounds 9] [--folds 5000]

Measured on the 2-core AMD EPYC VM, 2026-12-21, best of 9, parameters inlined: symplectic 3.65 us
(54.8x), the multirate spec with exact currents 4.16 us (48.0x), RK4 currents 4.09 us, Heun 4.81 us,
RK4 7.25 us. Without inlining: the multirate spec 4.93 us, symplectic 4.47 us."""

from __future__ import annotations

import argparse
import sys
import time
import warnings

MULTIRATE = "arm, joint*/hd, box: rk4@200e-6"
CONFIGURATIONS = (("rk4", True), ("symplectic", True), ("heun", True), (f"{MULTIRATE}; rk4", True),
                  (f"{MULTIRATE}; joint*/motor: exact; rk4", True), (f"{MULTIRATE}; joint*/motor: exact; rk4", False),
                  ("symplectic", False))


def hyperperiod_times(rounds: int = 9, folds: int = 5000) -> list[tuple[str, bool, float]]:
    """(method, inlined, best microseconds per hyperperiod) for each of CONFIGURATIONS."""
    from jointsim.experiments import collision
    from jointsim.systems.layout import RunLayout

    from .flagship_elimination import folded_hyperperiod

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lay = RunLayout(collision.build(t_end=0.01).plan(None))
        calls = [folded_hyperperiod(lay, method, inline, folds) for method, inline in CONFIGURATIONS]
    best = [float("inf")] * len(calls)
    for _ in range(rounds):
        for i, (call, X, P) in enumerate(calls):
            t0 = time.perf_counter()
            call(X, P)
            best[i] = min(best[i], (time.perf_counter() - t0) / folds * 1e6)
    return [(m, inline, b) for (m, inline), b in zip(CONFIGURATIONS, best)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--folds", type=int, default=5000, help="hyperperiods per native call")
    args = ap.parse_args(argv)
    rows = hyperperiod_times(args.rounds, args.folds)
    rk4 = rows[0][2]
    for method, inline, us in rows:
        print(f"{us:6.2f} us  {200.0 / us:5.1f}x real time  {rk4 / us:4.2f}x RK4's speed  "
              f"{method}{' + inlined parameters' if inline else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
