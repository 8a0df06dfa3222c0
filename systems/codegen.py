"""Native code for the compiled engine: CasADi generates C for a fused step function, gcc builds
it once, and the shared library is cached by the SHA-256 of the C source (so a rebuild happens
only when the model's equations change, never for new parameter values, which are inputs)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca


def cache_dir() -> Path:
    root = os.environ.get("JOINTSIM_CACHE") or Path.home() / ".cache" / "jointsim"
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


FLAGS = ("-O3", "-fno-semantic-interposition", "-fno-math-errno")


def native(f: ca.Function, flags: tuple[str, ...] = FLAGS) -> tuple[ca.Function, dict[str, float | bool]]:
    """The same function as compiled C; returns (function, {'cached': bool, 'compile_s': s}).
    -fno-semantic-interposition lets gcc call (and inline) the file's own helpers (casadi_sq, ...)
    directly instead of through the PLT that -fPIC implies: ~18 % on the collision flagship;
    -fno-math-errno (nothing reads errno) lets it treat sin, exp, ... as pure: ~5 % more with RK4.
    Both leave the results bit for bit. No -march=native or -ffast-math: they change rounding (FMA
    contraction) or NaN handling, and so the results."""
    import time

    cc = compiler()
    if cc is None:
        raise RuntimeError("native code needs a C compiler (gcc) on PATH")
    gen = ca.CodeGenerator(f"{f.name()}_gen", {})
    gen.add(f)
    source = gen.dump()
    key = hashlib.sha256((source + " ".join(flags)).encode()).hexdigest()[:20]
    so = cache_dir() / f"js_{f.name()}_{key}.so"
    started = time.perf_counter()
    cached = so.exists()
    if not cached:
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp) / "gen.c"
            c_file.write_text(source)
            out = Path(tmp) / "gen.so"
            proc = subprocess.run([cc, *flags, "-shared", "-fPIC", str(c_file), "-o", str(out), "-lm"],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"C compilation of {f.name()} failed:\n{proc.stderr[-2000:]}")
            os.replace(out, so)  # atomic: concurrent runs never load a half-written library
    return ca.external(f.name(), str(so)), {"cached": cached, "compile_s": time.perf_counter() - started}
