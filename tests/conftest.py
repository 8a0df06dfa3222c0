"""Shared fixtures: reference FMUs compiled once per test session (gcc + fmpy's FMI headers)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from jointsim.fmus.reference_fmus import build_reference_fmu


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reference_fmus")
    for model in ("rotor", "pd"):
        for version in (2, 3):
            for units in (True, False):
                build_reference_fmu(model, out, fmi_version=version, units=units)
    return out


@pytest.fixture
def quiet_units():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield
