"""The batched-kernel generator (benchmarks/batched_kernel.py, issue 20 item 2's measurement): every
operation it emits gives, in every lane, the bits CasADi's own evaluation gives for that instance."""

import ctypes
import subprocess

import casadi as ca
import numpy as np
from jointsim.systems.codegen import FLAGS, TUNED, compiler
from jointsim.systems.vectorized import vector_c

LANES = 4


def test_every_generated_operation_matches_casadi_bit_for_bit(tmp_path):
    x = ca.SX.sym("x", 3)
    a, b, c = x[0], x[1], x[2]
    outs = [a + b, a - b, a * b, a / b, -a, a**2, 2 * a, 1 / a, a < b, a <= b, a == b, a != b, ca.logic_not(a),
            ca.logic_and(a, b), ca.logic_or(a, c), ca.if_else(a < b, c, 0), ca.fmax(a, b), ca.fmin(a, c),
            ca.sign(a), ca.exp(a), ca.log(ca.fabs(b)), ca.sin(c), ca.cos(a * c), ca.sqrt(ca.fabs(a)),
            ca.floor(b), ca.fabs(c), a * 0.1 + 3.0, ca.sin(a + b), ca.cos(a + b), ca.ceil(c), ca.sqrt(b)]
    f = ca.Function("f", [x], [ca.cse(ca.vertcat(*outs))])
    source = vector_c(f, LANES, name="k")
    assert source.count("SINCOS(") == 1 + 1  # its definition, and the one pair: sin and cos of a + b
    (tmp_path / "k.c").write_text(source)
    so = tmp_path / "k.so"
    subprocess.run([compiler(), *FLAGS, *TUNED, "-shared", "-fPIC", str(tmp_path / "k.c"), "-o", str(so), "-lm"],
                   check=True)
    kernel = ctypes.CDLL(str(so)).k
    rng = np.random.default_rng(3)
    for _ in range(20):
        inputs = rng.normal(scale=3.0, size=(LANES, 3))
        edge = rng.choice([0.0, -0.0, np.nan, np.inf, -np.inf, 1.5])
        inputs[rng.integers(LANES), rng.integers(3)] = edge
        inputs[1, 1] = inputs[1, 0]  # equal operands (fmax/fmin ties, ==)
        arg = np.ascontiguousarray(inputs.T).ravel()  # nonzero k of lane l at [k * LANES + l]
        res = np.zeros(f.nnz_out(0) * LANES)
        arg_ptrs = (ctypes.c_void_p * 1)(arg.ctypes.data)
        res_ptrs = (ctypes.c_void_p * 1)(res.ctypes.data)
        kernel(arg_ptrs, res_ptrs)
        for lane in range(LANES):
            expected = np.asarray(f(inputs[lane]), float).ravel()
            got = res.reshape(-1, LANES)[:, lane]
            assert expected.tobytes() == got.tobytes(), (lane, inputs[lane], expected, got)


def test_simulate_many_is_bit_for_bit_the_single_native_runs():
    """Batched runs (issue 20): five rotor_pd runs (two groups of lanes, one diverging) and three of the
    4-DOF arm, each equal to ``simulate(params=p, native=True)`` in every record and state."""
    import warnings

    import pytest
    from jointsim.experiments import arm_free_swing, rotor_pd
    from jointsim.systems.errors import DivergenceError

    warnings.simplefilter("ignore")
    for build, t_end, sets in ((rotor_pd.build, 1.0, [{"pd.kp": v} for v in (1.0, 2.0, 20000.0, 8.0, 16.0)]),
                               (arm_free_swing.build, 0.2, [None, {"arm.q0": [0.1, -0.5, 0.8, 0.2]}, None])):
        d = build()
        many = d.simulate_many(sets, t_end=t_end)
        for p, r in zip(sets, many):
            try:
                single = d.simulate(t_end=t_end, params=p, native=True)
            except DivergenceError as exc:
                single = exc.result
                assert r.partial and r.info["stopped"] == single.info["stopped"]
            assert r.info["batched"] == 4 and len(r.time) == len(single.time)
            for name in single.signals:
                assert np.array_equal(single.signals[name], r.signals[name], equal_nan=True), name
    d = rotor_pd.build()  # several records per hyperperiod, and several hyperperiods per record
    for output_step in (1e-4, 5e-3):
        many = d.simulate_many([{"pd.kp": 3.0}], t_end=0.5, output_step=output_step)
        single = d.simulate(t_end=0.5, output_step=output_step, params={"pd.kp": 3.0}, native=True)
        assert all(np.array_equal(single.signals[n], many[0].signals[n]) for n in single.signals)
    with pytest.raises(Exception, match="implicit"):
        rotor_pd.build().simulate_many([None], t_end=0.1, method="implicit")
