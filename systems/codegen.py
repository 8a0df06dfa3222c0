"""Native code for the compiled engine: CasADi generates C for a fused step function, gcc builds
it once, and the shared library is cached by the SHA-256 of the C source, the flags and the CPU
the code is tuned for (so a rebuild happens only when the model's equations change, never for new
parameter values, which are inputs)."""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from jointsim.components.block import ModelError

from .buffered import BufferedCall


class NativeBuildError(ModelError):
    """Generated C could not be built (no compiler, or it failed): one line, with the way out."""


def cache_dir() -> Path:
    """The folder of built libraries ($JOINTSIM_CACHE or ~/.cache/jointsim), made private (0700).
    A folder that another user owns or that others may write is refused: a library planted there
    would run its code inside jointsim."""
    root = os.environ.get("JOINTSIM_CACHE") or Path.home() / ".cache" / "jointsim"
    path = Path(root)
    if not path.exists():
        path.mkdir(parents=True, mode=0o700, exist_ok=True)
        os.chmod(path, 0o700)  # mkdir's mode is masked by the umask
    problem = _not_private(path)
    if problem:
        raise NativeBuildError(f"the cache folder {path} is {problem}, so a library in it cannot be trusted; set "
                               "JOINTSIM_CACHE to a folder of your own (made 0700), or chmod go-w it")
    return path


def _not_private(path: Path) -> str | None:
    """Why ``path`` cannot be trusted (another user's, or writable by others), or None."""
    st = path.stat()
    if st.st_uid != os.getuid():
        return "owned by another user"
    if st.st_mode & 0o022:
        return f"writable by others (mode {st.st_mode & 0o777:o})"
    return None


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _verified(so: Path) -> str | None:
    """None when the cached library ``so`` may be loaded: this user's, not writable by others, and
    with the content digest recorded when it was built; otherwise what is wrong with it."""
    record = so.with_name(so.name + ".sha256")
    problem = _not_private(so)
    if problem:
        return f"it is {problem}"
    try:
        recorded = record.read_text().strip()
    except OSError:
        return "it has no recorded digest"
    if _digest(so) != recorded:
        return "its content differs from the digest recorded at build (edited, swapped or truncated)"
    return None


def _install(built: Path, so: Path) -> None:
    """Put a freshly built library into the cache: data and digest fsynced, then renamed in (the
    digest last, so a library is never trusted before it is whole)."""
    os.chmod(built, 0o700)
    with open(built, "rb") as f:
        os.fsync(f.fileno())
    record = built.with_name(built.name + ".sha256")
    with open(record, "w") as f:
        f.write(_digest(built) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.chmod(record, 0o600)
    os.replace(built, so)
    os.replace(record, so.with_name(so.name + ".sha256"))
    dir_fd = os.open(so.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


# -fno-semantic-interposition lets gcc call (and inline) the file's own helpers (casadi_sq, ...)
# directly instead of through the PLT that -fPIC implies: ~18 % on the collision flagship;
# -fno-math-errno (nothing reads errno) lets it treat sin, exp, ... as pure: ~5 % more with RK4.
FLAGS = ("-O3", "-fno-semantic-interposition", "-fno-math-errno")
# This CPU's instruction set (SSE4.1 rounds floor() inline, AVX's three-operand forms spill less):
# 15-20 % on the flagship. -ffp-contract=off forbids fusing a * b + c into one FMA, which would
# round differently: with it the results stay bit for bit those of the portable FLAGS build.
# No -ffast-math: it changes NaN handling and reassociates sums, and so the results.
TUNED = ("-march=native", "-ffp-contract=off")


# CasADi's helpers call libm's fmax/fmin, which gcc inlines only under -ffinite-math-only: a call
# through the PLT that spills every live xmm register (the flagship has ~300 per hyperperiod).
# The same C99 semantics inline (a NaN operand yields the other; equal operands yield y, as maxsd):
_LIBM_MINMAX = {"return fmax(x, y);": "return (x > y || y != y) ? x : y;",
                "return fmin(x, y);": "return (x < y || y != y) ? x : y;"}


def inline_minmax(source: str) -> str:
    """CasADi-generated C with its fmax/fmin helpers computed inline instead of calling libm."""
    for call, inline in _LIBM_MINMAX.items():
        source = source.replace(call, inline)
    return source


def c_source(name: str, *functions: ca.Function) -> str:
    """One C file (CasADi's code generator, file prefix ``name``) defining ``functions``, as both the
    compiled engine and the exported FMUs build it: fmax/fmin inline (see ``inline_minmax``)."""
    gen = ca.CodeGenerator(name, {})
    for f in functions:
        gen.add(f)
    return inline_minmax(gen.dump())


@functools.cache
def native_target(cc: str) -> str | None:
    """What -march=native means on this machine (the expanded -m options gcc passes to cc1), or
    None when the compiler cannot tune for the host. Part of the cache key: a library tuned on
    one CPU is never loaded on another that shares the cache folder."""
    try:
        proc = subprocess.run([cc, "-###", "-march=native", "-x", "c", "-c", os.devnull, "-o", os.devnull],
                              capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    if proc.returncode != 0:
        return None
    lines = [ln for ln in proc.stderr.splitlines() if "cc1" in ln] or proc.stderr.splitlines()[-1:]
    return " ".join(tok for ln in lines for tok in ln.split() if tok.strip('"').startswith(("-m", "--param")))


def default_flags(cc: str) -> tuple[str, ...]:
    """FLAGS plus TUNED where the compiler can tune for this CPU."""
    return FLAGS + TUNED if native_target(cc) is not None else FLAGS


def shared_library(source: str, stem: str, flags: tuple[str, ...] | None = None,
                   what: str = "native code") -> tuple[Path, bool]:
    """``source`` built as a shared library in the cache folder, keyed by the SHA-256 of the source,
    the flags and the CPU; returns (path, whether it was cached). Built inside the cache folder and
    renamed into place, so concurrent runs never load a half-written library. A cached library is
    loaded only after its owner, mode and content digest are checked; a bad one is rebuilt with a
    one-line notice."""
    cc = compiler()
    if cc is None:
        raise NativeBuildError(f"{what} needs a C compiler (gcc or $CC) on PATH; run without --native")
    flags = default_flags(cc) if flags is None else flags
    target = native_target(cc) if "-march=native" in flags else ""
    key = hashlib.sha256("\n".join((source, " ".join(flags), target or "")).encode()).hexdigest()[:20]
    so = cache_dir() / f"js_{stem}_{key}.so"
    if so.exists():
        problem = _verified(so)
        if problem is None:
            return so, True
        print(f"jointsim: {what}: the cached library {so.name} is not used ({problem}); rebuilding it",
              file=sys.stderr)
    # built inside the cache folder, so the final rename never crosses filesystems (a tmpfs /tmp)
    with tempfile.TemporaryDirectory(dir=so.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / "gen.c"
        c_file.write_text(source)
        out = Path(tmp) / "gen.so"
        try:
            proc = subprocess.run([cc, *flags, "-shared", "-fPIC", str(c_file), "-o", str(out), "-lm"],
                                  capture_output=True, text=True)
        except OSError as exc:
            raise NativeBuildError(f"{what}: cannot run the C compiler {cc}: {exc}; run without --native") from None
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr.strip()[:200])
            raise NativeBuildError(f"{what}: {cc} failed building {stem}: {first}; run without --native")
        _install(out, so)
    return so, False


def native(f: ca.Function, flags: tuple[str, ...] | None = None) -> tuple[ca.Function, dict[str, float | bool]]:
    """The same function as compiled C; returns (function, {'cached': bool, 'compile_s': s}).
    ``flags``: gcc options (default: ``default_flags``)."""
    started = time.perf_counter()
    so, cached = shared_library(c_source(f"{f.name()}_gen", f), f.name(), flags)
    return ca.external(f.name(), str(so)), {"cached": cached, "compile_s": time.perf_counter() - started}



RECORD_CHUNK = 8192  # records per call of a mapped analysis function (one compiled size for every run length)


def over_records(f: ca.Function, per_record: list[np.ndarray], constants: list[np.ndarray]) -> list[np.ndarray]:
    """``f`` evaluated on every column of ``per_record`` (one array per input, size x records), the
    ``constants`` inputs the same for all: through f mapped over RECORD_CHUNK records and compiled to C
    where a compiler is found (once per function, cached by content; CasADi's VM otherwise), chunk by
    chunk, the last padded with its final record. For analyses that evaluate one function on each
    record of a run (C is ~10x the VM there). Returns one array per output, size x records."""
    n = per_record[0].shape[1]
    mapped = f.map(RECORD_CHUNK)
    try:
        mapped = native(mapped)[0]
    except NativeBuildError:
        pass
    call = BufferedCall(mapped)
    outs = [np.empty((f.size1_out(i) * f.size2_out(i), n)) for i in range(f.n_out())]
    for a in range(0, n, RECORD_CHUNK):
        b = min(a + RECORD_CHUNK, n)
        cols = [np.pad(np.asarray(x[:, a:b], float), ((0, 0), (0, RECORD_CHUNK - (b - a))), mode="edge")
                for x in per_record]
        for out, r in zip(outs, call(*cols, *constants)):
            out[:, a:b] = np.asarray(r).reshape(out.shape[0], RECORD_CHUNK, order="F")[:, : b - a]
    return outs
