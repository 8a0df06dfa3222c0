"""Result access and the atomic CSV / NPZ / MAT writers."""

import numpy as np
import pytest
import scipy.io
from jointsim.experiments import rotor_pd
from jointsim.systems.results import atomic_write


@pytest.fixture(scope="module")
def result():
    return rotor_pd.build().simulate(t_end=0.5)


def test_signals_have_units_and_suggestions(result):
    assert result.unit("plant.phi") == "rad" and result.unit("pd.tau") == "N.m"
    assert result["plant.phi"].shape == result.time.shape
    with pytest.raises(KeyError, match="did you mean 'plant.phi'"):
        result["plant.ph"]


def test_csv_header_has_units_and_round_trips(result, tmp_path):
    path = result.write_csv(tmp_path / "r.csv")
    header = path.read_text().splitlines()[0]
    assert header.startswith("time[s],") and "plant.phi[rad]" in header and "pd.tau[N.m]" in header
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    col = header.split(",").index("plant.phi[rad]")
    assert np.array_equal(data[:, col], result["plant.phi"])


def test_npz_and_mat(result, tmp_path):
    npz = np.load(result.write_npz(tmp_path / "r.npz"))
    assert np.array_equal(npz["plant.phi"][:, 0], result["plant.phi"])
    mat = scipy.io.loadmat(result.write_mat(tmp_path / "r.mat"))
    assert np.allclose(mat["plant_phi"].ravel(), result["plant.phi"])
    with pytest.raises(ValueError, match="unknown format '.xlsx'"):
        result.write(tmp_path / "r.xlsx")


def test_atomic_write_keeps_the_previous_file_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("previous")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as f:
            f.write("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_runs_are_bit_identical(tmp_path):
    a = rotor_pd.build().simulate(t_end=0.5).write_npz(tmp_path / "a.npz").read_bytes()
    b = rotor_pd.build().simulate(t_end=0.5).write_npz(tmp_path / "b.npz").read_bytes()
    assert a == b
