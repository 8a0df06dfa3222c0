"""Records streamed to disk chunk by chunk (issue 20): the same result as in memory, bit for bit,
partial results too, and a memory that does not grow with the run's length."""

import subprocess
import sys

import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.experiments import arm_free_swing, rotor_pd
from jointsim.systems.errors import DivergenceError


@pytest.mark.parametrize("build, t_end", [(rotor_pd.build, 2.0), (arm_free_swing.build, 0.2)])
def test_streamed_records_equal_the_in_memory_ones(tmp_path, build, t_end):
    d = build()
    kept = d.simulate(t_end=t_end)
    streamed = d.simulate(t_end=t_end, stream_to=tmp_path / "records")
    assert isinstance(streamed.signals[next(iter(streamed.signals))], np.memmap)
    assert set(kept.signals) == set(streamed.signals)
    for name in kept.signals:
        assert np.array_equal(kept.signals[name], streamed.signals[name]), name
    kept.write_npz(tmp_path / "a.npz")
    streamed.write_npz(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_a_diverging_streamed_run_keeps_the_same_partial_result(tmp_path):
    partial = []
    for stream in (None, tmp_path / "records"):
        with pytest.raises(DivergenceError) as err:
            rotor_pd.build().simulate(t_end=0.5, params={"pd.kp": 20000.0}, stream_to=stream)
        partial.append(err.value.result)
    assert 10 < len(partial[0].time) == len(partial[1].time) < 5001
    for name in partial[0].signals:
        assert np.array_equal(partial[0][name], partial[1][name], equal_nan=True)


def test_streaming_needs_the_compiled_engine(tmp_path):
    with pytest.raises(ModelError, match="stream_to needs the compiled engine"):
        rotor_pd.build().simulate(t_end=0.1, engine="stepwise", stream_to=tmp_path)


PEAK = """
import sys, tempfile
from jointsim.experiments import rotor_pd
stream = tempfile.mkdtemp(dir=sys.argv[2]) if sys.argv[1] == "stream" else None
r = rotor_pd.build().simulate(t_end=100.0, output_step=1e-4, stream_to=stream)
assert len(r.time) == 1_000_001
print(next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")) / 1024)
"""


def test_streamed_memory_does_not_hold_the_records(tmp_path):
    """1e6 records x 6 columns (48 MB) held in memory, or not. The peak is the child's own VmHWM:
    ru_maxrss would carry over the (large) test process's peak through fork and exec."""
    peak = {mode: float(subprocess.run([sys.executable, "-c", PEAK, mode, str(tmp_path)], capture_output=True,
                                       text=True, check=True).stdout) for mode in ("memory", "stream")}
    assert peak["memory"] - peak["stream"] > 30, peak
