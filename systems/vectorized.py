"""The engine's SX functions as C on GCC vector types (issue 20, batched runs): ``lanes`` instances
side by side, one per vector lane, so that gcc computes them with one AVX instruction where a single
run takes one scalar instruction. Every operation keeps CasADi's scalar semantics and rounding (no FMA
under the engine's -ffp-contract=off; sqrt and division are correctly rounded in both, floor and fabs
exact), and the transcendental functions are called lane by lane from the scalar libm (a sine and
cosine of one value by one sincos, as gcc pairs them in the single run's code), so each lane gives the
bits of the single run (tests/unit/systems/test_batched_kernel.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np

OPS = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
LIBM = {"OP_EXP": "exp", "OP_LOG": "log", "OP_SIN": "sin", "OP_COS": "cos", "OP_TAN": "tan", "OP_ATAN": "atan",
        "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_TANH": "tanh"}  # called lane by lane: the scalar libm's own bits
# exact or correctly rounded in one vector instruction: the bits of the scalar call
EXACT = {"OP_SQRT": "VSQRT", "OP_FLOOR": "VFLOOR", "OP_CEIL": "VCEIL", "OP_FABS": "VFABS"}


def _expression(op: str, a: str, b: str | None) -> str:
    """C for one SX operation on vectors, with CasADi's scalar semantics (comparisons give 1.0 / 0.0)."""
    table = {"OP_ASSIGN": a, "OP_ADD": f"{a}+{b}", "OP_SUB": f"{a}-{b}", "OP_MUL": f"{a}*{b}", "OP_DIV": f"{a}/{b}",
             "OP_NEG": f"-{a}", "OP_SQ": f"{a}*{a}", "OP_TWICE": f"2.*{a}", "OP_INV": f"1./{a}",
             "OP_LT": f"B({a}<{b})", "OP_LE": f"B({a}<={b})", "OP_EQ": f"B({a}=={b})", "OP_NE": f"B({a}!={b})",
             "OP_NOT": f"B({a}==ZERO)", "OP_AND": f"B(({a}!=ZERO)&({b}!=ZERO))",
             "OP_OR": f"B(({a}!=ZERO)|({b}!=ZERO))", "OP_IF_ELSE_ZERO": f"SEL({a}!=ZERO, {b}, ZERO)",
             "OP_FMAX": f"SEL(({a}>{b})|({b}!={b}), {a}, {b})",  # codegen.inline_minmax's semantics
             "OP_FMIN": f"SEL(({a}<{b})|({b}!={b}), {a}, {b})",
             "OP_SIGN": f"SEL({a}<ZERO, ZERO-1., SEL({a}>ZERO, ZERO+1., {a}))"}
    if op in LIBM:
        return f"PER_LANE({LIBM[op]}, {a})"
    if op in EXACT:
        return f"{EXACT[op]}({a})"
    if op not in table:
        raise NotImplementedError(f"batched kernel: operation {op} is not generated yet")
    return table[op]


def header(lanes: int, libm: bool = True) -> str:
    """The vector types and helpers of a generated file (``libm=False`` leaves the transcendental
    calls out: wrong numbers, for timing only)."""
    return "\n".join([
        f"#define _GNU_SOURCE\n#include <math.h>\n#include <string.h>\n#define L {lanes}",
        "typedef double vd __attribute__((vector_size(8 * L)));",
        "typedef long long vl __attribute__((vector_size(8 * L)));",
        "#define B(m) ((vd)((m) & 0x3ff0000000000000LL))  /* mask -> 1.0 / 0.0: AVX2 has no int64 -> double */",
        "#define SEL(m, a, b) ((vd)(((vl)(a) & (m)) | ((vl)(b) & ~(m))))",
        "#define EACH(fn, a) ({ vd _a = (a), _r; for (int _l = 0; _l < L; _l++) _r[_l] = fn(_a[_l]); _r; })",
        "#define PER_LANE(fn, a) EACH(fn, a)" if libm else "#define PER_LANE(fn, a) (a)",
        # glibc's sincos gives sin's and cos's bits (the single runs' code calls it where gcc pairs them)
        "#define SINCOS(a, s, c) do { vd _a = (a); for (int _l = 0; _l < L; _l++) sincos(_a[_l], &s[_l], &c[_l]); "
        "} while (0)" if libm else "#define SINCOS(a, s, c) do { s = (a); c = (a); } while (0)",
        "#define VFABS(a) ((vd)((vl)(a) & 0x7fffffffffffffffLL))",
        "#if defined(__AVX__) && L == 4",
        "#include <immintrin.h>",
        "#define VSQRT(a) ((vd)_mm256_sqrt_pd((__m256d)(a)))",
        "#define VFLOOR(a) ((vd)_mm256_round_pd((__m256d)(a), _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC))",
        "#define VCEIL(a) ((vd)_mm256_round_pd((__m256d)(a), _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC))",
        "#else",
        "#define VSQRT(a) EACH(sqrt, a)\n#define VFLOOR(a) EACH(floor, a)\n#define VCEIL(a) EACH(ceil, a)",
        "#endif", ""])


def _sincos_pairs(f: ca.Function) -> dict[int, int]:
    """{instruction of a sine or cosine: the later cosine or sine of the same work slot}, where the
    slot keeps its value in between: both are computed at the first by one sincos per lane."""
    pairs: dict[int, int] = {}
    open_: dict[int, tuple[int, int]] = {}  # slot -> (instruction, its op) of an unpaired sin / cos
    partner = {ca.OP_SIN: ca.OP_COS, ca.OP_COS: ca.OP_SIN}
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op in partner:
            first = open_.get(i[0])
            if first is not None and first[1] == partner[op]:
                pairs[first[0]] = k
                del open_[i[0]]
            elif o[0] != i[0]:
                open_[i[0]] = (k, op)
        for slot in o:  # a slot written anew holds another value: what waited on it has no partner
            open_.pop(slot, None)
    return pairs


def vector_function(f: ca.Function, lanes: int, name: str) -> str:
    """``void name(const double** arg, double** res)``: argument and result i hold nonzero k of lane
    l at [k * lanes + l]; one local per work-vector slot, as CasADi's own code generator does."""
    pairs = _sincos_pairs(f)
    lines = [f"static void {name}(const double** arg, double** res) {{", "  const vd ZERO = {0};",
             "  vd " + ", ".join([f"w{i}" for i in range(max(f.sz_w(), 1))] + [f"t{k}" for k in pairs.values()]) + ";"]
    later = set(pairs.values())
    for k in range(f.n_instructions()):
        op, i, o = OPS[f.instruction_id(k)], f.instruction_input(k), f.instruction_output(k)
        if k in pairs:  # this result into its slot, the partner's into t<partner> until the partner's turn
            s_, c_ = (f"w{o[0]}", f"t{pairs[k]}") if op == "OP_SIN" else (f"t{pairs[k]}", f"w{o[0]}")
            lines.append(f"  SINCOS(w{i[0]}, {s_}, {c_});")
        elif k in later:
            lines.append(f"  w{o[0]} = t{k};")
        elif op == "OP_INPUT":
            lines.append(f"  memcpy(&w{o[0]}, arg[{i[0]}] + {i[1] * lanes}, sizeof(vd));")
        elif op == "OP_OUTPUT":
            lines.append(f"  memcpy(res[{o[0]}] + {o[1] * lanes}, &w{i[0]}, sizeof(vd));")
        elif op == "OP_CONST":
            c = f.instruction_constant(k)
            literal = "NAN" if np.isnan(c) else ("INFINITY" if c > 0 else "-INFINITY") if np.isinf(c) else repr(c)
            lines.append(f"  w{o[0]} = ZERO + {literal};")
        else:
            lines.append(f"  w{o[0]} = {_expression(op, f'w{i[0]}', f'w{i[1]}' if len(i) > 1 else None)};")
    return "\n".join(lines + ["}", ""])


def vector_c(f: ca.Function, lanes: int, name: str = "batched", libm: bool = True) -> str:
    """A file defining ``name`` (exported) for ``f`` on ``lanes``-wide vectors."""
    body = vector_function(f, lanes, f"{name}_impl")
    export = f"void {name}(const double** arg, double** res) {{ {name}_impl(arg, res); }}\n"
    return header(lanes, libm) + body + export
