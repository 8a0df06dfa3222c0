"""Batched runs (issue 20): several parameter sets of one diagram in one native call, LANES instances
side by side in every vector register (systems.vectorized), bit for bit the single native runs. The
kernel is the engine's own one-hyperperiod maps (hyper_rec, then hyper for the rest of a recording
unit) generated on vector types with a chunk loop around them, built once per content like the
engine's native code. A lane that diverges is run again alone, so its result (partial, with the
reason) is exactly the single run's."""

from __future__ import annotations

import ctypes
from collections.abc import Sequence

import numpy as np

from .codegen import shared_library
from .layout import Params
from .master import CompiledEngine, run_compiled
from .progress import first_bad
from .vectorized import header, vector_function

LANES = 4  # AVX2: four doubles per register (eight spill registers and ran slower: 1.15x against 1.9x)

DRIVER = """
void js_batch_chunk(int units, int per, double* X, const double* P, double* S, double* XS) {
  double X1[NX * L];
  for (int u = 0; u < units; u++) {
    const double* a[2] = {X, P};
    double* r[3] = {X1, S + (size_t)u * NS * L, XS + (size_t)u * NXS * L};
    hyper_rec_v(a, r);
    for (int j = 1; j < per; j++) {
      const double* b[2] = {X1, P};
      double* q[1] = {X};
      hyper_v(b, q);
      memcpy(X1, X, sizeof X1);
    }
    memcpy(X, X1, sizeof X1);
  }
}
"""


class BatchKernel:
    """The compiled chunk loop of an engine for LANES instances: ``chunk(units, X, P)``."""

    def __init__(self, eng: CompiledEngine) -> None:
        rec, hyper = eng.hyper_rec, eng.hyper
        if not (rec.is_a("SXFunction") and hyper.is_a("SXFunction")):
            raise ValueError("batched runs need an expanded (SX) engine: every method but implicit")
        self.nx, self.ns, self.nxs = rec.nnz_out(0), rec.nnz_out(1), rec.nnz_out(2)
        source = "\n".join([header(LANES), f"#define NX {self.nx}\n#define NS {self.ns}\n#define NXS {self.nxs}",
                            vector_function(rec, LANES, "hyper_rec_v"), vector_function(hyper, LANES, "hyper_v"),
                            DRIVER])
        so, self.cached = shared_library(source, "batch", what="batched runs")
        self.fn = ctypes.CDLL(str(so)).js_batch_chunk
        pointer = ctypes.c_void_p
        self.fn.argtypes = [ctypes.c_int, ctypes.c_int, pointer, pointer, pointer, pointer]
        self.per = eng.per

    def chunk(self, units: int, X: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance the lane-minor state ``X`` (nx * LANES, in place) by ``units`` recording units;
        returns the records (units, nonzeros, LANES) of the signals and of the recorded states."""
        S = np.empty((units, self.ns, LANES))
        XS = np.empty((units, self.nxs, LANES))
        self.fn(units, self.per, X.ctypes.data, P.ctypes.data, S.ctypes.data, XS.ctypes.data)
        return S, XS


_KERNELS: dict[int, BatchKernel] = {}


def kernel(eng: CompiledEngine) -> BatchKernel:
    """The batch kernel of an engine's equations (one per engine object; the library is cached on disk)."""
    key = id(eng.hyper)
    if key not in _KERNELS:
        _KERNELS[key] = BatchKernel(eng)
    return _KERNELS[key]


Run = tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None]


def run_batched(eng: CompiledEngine, n_rec: int, params: Sequence[Params | None]) -> list[Run]:
    """``run_compiled`` for each parameter set, LANES at a time in one native loop: the same
    (history of recorded states, signal history, final state, stop reason) per run, bit for bit."""
    out: list[Run] = []
    for first in range(0, len(params), LANES):
        out += _run_lanes(eng, n_rec, list(params[first:first + LANES]))
    return out


def _run_lanes(eng: CompiledEngine, n_rec: int, params: list[Params | None]) -> list[Run]:
    lay, k = eng.lay, kernel(eng)
    n = len(params)
    padded = params + [params[-1]] * (LANES - n)  # idle lanes repeat the last run
    X = np.ascontiguousarray(np.stack([lay.x0(p) for p in padded]).T).ravel()  # nonzero i of lane l at i*L + l
    P = np.ascontiguousarray(np.stack([lay.p0(p) for p in padded]).T).ravel()
    rpu = eng.records_per_unit
    n_units = n_rec // rpu
    n_sig, n_xr = lay.sig.size, lay.recorded.size
    S_hist = np.empty((LANES, n_rec + 1, n_sig))
    X_hist = np.empty((LANES, n_rec + 1, n_xr))
    batch = eng.units_per_chunk
    done = 0
    while done < n_units:
        units = min(batch, n_units - done)
        S, XS = k.chunk(units, X, P)
        r0, r1 = done * rpu, (done + units) * rpu
        # a unit's records: column-major (signal, record) nonzeros -> rows of records
        S_hist[:, r0:r1] = S.reshape(units, rpu, n_sig, LANES).transpose(3, 0, 1, 2).reshape(LANES, -1, n_sig)
        X_hist[:, r0:r1] = XS.reshape(units, rpu, n_xr, LANES).transpose(3, 0, 1, 2).reshape(LANES, -1, n_xr)
        done += units
    bounds = lay.bounds()[lay.recorded]
    runs: list[Run] = []
    for lane, p in enumerate(params):
        x = X.reshape(-1, LANES)[:, lane].copy()
        pl = P.reshape(-1, LANES)[:, lane]
        eng.close_record(x, pl, X_hist[lane, n_rec], S_hist[lane, n_rec])
        bad = first_bad(X_hist[lane], S_hist[lane], bounds)
        if bad is not None:  # diverged: the single run stops where it must and says why
            runs.append(run_compiled(eng, n_rec, False, {}, p))
            continue
        runs.append((X_hist[lane], S_hist[lane], x, None))
    return runs
