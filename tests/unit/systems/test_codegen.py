"""The native build: tuned for this CPU without changing a bit of the results, cached per CPU."""

import casadi as ca
import numpy as np
import pytest
from jointsim.systems import codegen

pytestmark = pytest.mark.skipif(codegen.compiler() is None, reason="needs a C compiler")


def _mixed_step() -> ca.Function:
    """A step with the operations the models use: products and sums that -march=native would fuse
    into FMAs, libm calls, floor (inline with SSE4.1), fmin/fmax, division, sqrt, branches."""
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", 3)
    quant = ca.floor(x[0] * p[0]) / p[0]
    # a contraction (each new value is 0.9 x plus something bounded), so 20 000 steps stay finite
    y = ca.vertcat(0.9 * x[0] + 0.1 * (p[1] * ca.sin(x[1] * x[2]) * ca.exp(-x[0] ** 2) + ca.cos(x[3])),
                   0.9 * x[1] + 0.1 * ca.fmin(ca.fmax(x[0] * x[3] - quant, -p[2]), p[2]),
                   0.9 * x[2] + 0.1 * ca.sqrt(x[1] ** 2 + x[3] ** 2 + 1) / (1 + ca.cos(x[0]) ** 2),
                   0.9 * x[3] + 0.1 * ca.if_else(x[1] > 0, ca.sin(x[2] * x[3] + x[0]),
                                                 -x[1] * p[1] + ca.log(1 + x[3] ** 2)))
    return ca.Function("mixed", [x, p], [y]).fold(20_000)


def test_tuned_build_gives_the_portable_result_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path))
    cc = codegen.compiler()
    if codegen.native_target(cc) is None:
        pytest.skip("this compiler cannot tune for the host CPU")
    f = _mixed_step()
    x0, p = np.array([0.3, -0.2, 0.7, 1.1]), np.array([4096.0, 1.7, 0.4])
    tuned, _ = codegen.native(f)
    portable, _ = codegen.native(f, codegen.FLAGS)
    contracted, _ = codegen.native(f, codegen.FLAGS + ("-march=native",))  # FMA contraction allowed
    a, b = np.asarray(tuned(x0, p)), np.asarray(portable(x0, p))
    assert np.all(np.isfinite(a)) and np.array_equal(a, b)
    # the check can fail: letting gcc fuse a * b + c into FMAs changes the last bits
    assert not np.array_equal(np.asarray(contracted(x0, p)), b)
    assert len(list(tmp_path.glob("js_*.so"))) == 3


def test_the_cache_key_holds_the_cpu(tmp_path, monkeypatch):
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path))
    f = ca.Function("twice", [x := ca.SX.sym("x")], [2 * x])
    monkeypatch.setattr(codegen, "native_target", lambda cc: "-march=cpu-a -mavx2")
    _, first = codegen.native(f)
    _, again = codegen.native(f)
    monkeypatch.setattr(codegen, "native_target", lambda cc: "-march=cpu-b -mno-avx2")
    _, other_cpu = codegen.native(f)
    assert first["cached"] is False and again["cached"] is True and other_cpu["cached"] is False
    assert len(list(tmp_path.glob("js_twice_*.so"))) == 2


def test_a_compiler_that_cannot_tune_gets_the_portable_flags(monkeypatch):
    monkeypatch.setattr(codegen, "native_target", lambda cc: None)
    assert codegen.default_flags("gcc") == codegen.FLAGS


def test_fmax_and_fmin_are_inline_and_keep_c99_semantics(tmp_path, monkeypatch):
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path))
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function("minmax", [a, b], [ca.fmax(a, b), ca.fmin(a, b)])
    source = codegen.c_source("minmax_gen", f)  # what native() and the FMU exporter compile
    assert "fmax(x, y)" not in source and "fmin(x, y)" not in source  # no libm call left to make
    fast, _ = codegen.native(f)
    values = [np.nan, -np.inf, -2.5, -0.0, 0.0, 1e-300, 3.0, np.inf]
    for x in values:
        for y in values:
            got = [float(v) for v in fast(x, y)]
            want = [float(np.fmax(x, y)), float(np.fmin(x, y))]  # C99: a NaN operand yields the other
            assert np.array_equal(got, want, equal_nan=True), (x, y, got, want)


def test_a_function_over_every_record_is_the_function_on_each_record():
    """codegen.over_records: chunked through one compiled map (the last chunk padded), constant inputs
    broadcast; each record's outputs bit for bit one call of the function on that record."""
    import casadi as ca
    import numpy as np
    from jointsim.systems import codegen

    x, k = ca.SX.sym("x", 2), ca.SX.sym("k", 2, 2)
    f = ca.Function("over_records_test", [x, k], [ca.sin(x) * x[1], ca.mtimes([x.T, k, x])])
    n = codegen.RECORD_CHUNK + 37  # two chunks, the second padded
    xs = np.vstack([np.linspace(-2, 2, n), np.linspace(0.5, 3, n)])
    K = np.array([[2.0, 0.5], [0.5, 1.0]])
    first, second = codegen.over_records(f, [xs], [K])
    assert first.shape == (2, n) and second.shape == (1, n)
    for j in (0, 5, codegen.RECORD_CHUNK - 1, codegen.RECORD_CHUNK, n - 1):
        one = f(xs[:, j], K)
        assert np.array_equal(first[:, j], np.ravel(one[0])) and second[0, j] == float(one[1])
