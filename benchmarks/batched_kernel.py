"""How far batched runs can go (issue 20, item 2): the collision flagship's one-hyperperiod map as C on
GCC vector types, ``LANES`` instances side by side (one lane each), against CasADi's own C for one
instance run ``LANES`` times; both compiled with the engine's flags, both fed their own output for
``n`` hyperperiods from the experiment's start state. Prints the throughput ratio and whether every
lane's state is bit for bit the single run's.

    python -m jointsim.benchmarks.batched_kernel [--lanes 4] [--steps 20000] [--no-libm]

Measured on the 2-core AMD EPYC VM (AVX2), best of 5: 2.4x, same bits (batched 3.65 us per instance and
hyperperiod against single 9.0 us). It was 2.0x (4.95 us) while comparisons became doubles lane by lane
(AVX2 has no int64 -> double: now a mask of 1.0's bits), sqrt, floor and fabs went lane by lane, and a
sine and cosine of one value were two calls (now one sincos, as gcc pairs them in the single code).
With the transcendental calls left out (``--no-libm``: wrong numbers, timing only) 4.6x (1.95 us): the
84 exp, 73 sincos and 16 log per hyperperiod are called lane by lane, and every call makes gcc spill the
live vector registers, because a vector libm (libmvec) rounds differently from the scalar one and
would break "batched == single, bit for bit". The generator covers the operations
the flagship uses."""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
from jointsim.systems.codegen import FLAGS, TUNED, compiler, inline_minmax
from jointsim.systems.vectorized import vector_c

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
typedef long long casadi_int;
int hyper(const double** arg, double** res, casadi_int* iw, double* w, int mem);
void batched(const double** arg, double** res);
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  int nx = atoi(argv[1]), np_ = atoi(argv[2]), n = atoi(argv[3]);
  double *x0 = malloc(8 * nx), *p0 = malloc(8 * np_), *out = malloc(8 * nx), *w = malloc(8 * 1000000);
  casadi_int iw[1000];
  FILE* f = fopen(argv[4], "rb"); if (fread(x0, 8, nx, f) != (size_t)nx) return 2; fclose(f);
  f = fopen(argv[5], "rb"); if (fread(p0, 8, np_, f) != (size_t)np_) return 2; fclose(f);
  double* xs = malloc(8 * nx * L);
  for (int l = 0; l < L; l++) memcpy(xs + l * nx, x0, 8 * nx);
  double t0 = now();
  for (int l = 0; l < L; l++) for (int k = 0; k < n; k++) {
    const double* a[2] = {xs + l * nx, p0}; double* r[1] = {out};
    hyper(a, r, iw, w, 0);
    memcpy(xs + l * nx, out, 8 * nx);
  }
  double single = now() - t0;
  double *xv = malloc(8 * nx * L), *pv = malloc(8 * np_ * L), *ov = malloc(8 * nx * L);
  for (int i = 0; i < nx; i++) for (int l = 0; l < L; l++) xv[i * L + l] = x0[i];
  for (int i = 0; i < np_; i++) for (int l = 0; l < L; l++) pv[i * L + l] = p0[i];
  t0 = now();
  for (int k = 0; k < n; k++) {
    const double* a[2] = {xv, pv}; double* r[1] = {ov};
    batched(a, r);
    memcpy(xv, ov, 8 * nx * L);
  }
  double batch = now() - t0;
  int same = 1;
  for (int i = 0; i < nx; i++) for (int l = 0; l < L; l++) if (memcmp(&xs[l * nx + i], &xv[i * L + l], 8)) same = 0;
  printf("%.6f %.6f %d\n", single / (n * L) * 1e6, batch / (n * L) * 1e6, same);
  return 0;
}
"""


def measure(lanes: int = 4, steps: int = 20000, libm: bool = True, repeats: int = 5) -> dict[str, float]:
    """Microseconds per instance and hyperperiod, single and batched (each the best of ``repeats``
    runs of the harness: single runs here scatter by up to 50 %), the ratio, and bit equality."""
    from jointsim.experiments import collision
    from jointsim.systems.layout import RunLayout
    from jointsim.systems.master import cached_engine

    cc = compiler()
    if cc is None:
        raise RuntimeError("the batched kernel needs a C compiler")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = collision.build(t_end=1.0)
    lay = RunLayout(d.plan(d.scenario.get("step")))
    hyper = cached_engine(lay, "rk4", 1, False).hyper  # SX, common subexpressions computed once
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        gen = ca.CodeGenerator("single.c", {})
        gen.add(hyper)
        (folder / "single.c").write_text(inline_minmax(gen.dump()))
        (folder / "batched.c").write_text(vector_c(hyper, lanes, libm=libm))
        (folder / "harness.c").write_text(f"#define L {lanes}\n" + HARNESS)
        lay.x0().tofile(folder / "x0.bin")
        lay.p0().tofile(folder / "p0.bin")
        flags = [*FLAGS, *TUNED]
        for name in ("single", "batched", "harness"):
            subprocess.run([cc, *flags, "-c", str(folder / f"{name}.c"), "-o", str(folder / f"{name}.o")], check=True)
        subprocess.run([cc, *(str(folder / f"{n}.o") for n in ("single", "batched", "harness")), "-o",
                        str(folder / "run"), "-lm"], check=True)
        runs = [subprocess.run([str(folder / "run"), str(hyper.nnz_in(0)), str(hyper.nnz_in(1)), str(steps),
                                str(folder / "x0.bin"), str(folder / "p0.bin")], capture_output=True, text=True,
                               check=True).stdout.split() for _ in range(repeats)]
    single, batched = min(float(r[0]) for r in runs), min(float(r[1]) for r in runs)
    same = all(r[2] == "1" for r in runs)
    return {"single_us": single, "batched_us": batched, "throughput": single / batched, "same_bits": same}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lanes", type=int, default=4)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--no-libm", action="store_true", help="leave the transcendental calls out (timing only)")
    args = p.parse_args()
    m = measure(args.lanes, args.steps, not args.no_libm)
    print(f"single {m['single_us']:.3f} us, batched {m['batched_us']:.3f} us per instance and hyperperiod: "
          f"{m['throughput']:.2f}x throughput per core ({args.lanes} lanes), same bits: {m['same_bits']}")


if __name__ == "__main__":
    main()
