"""Saving and reading runs: CSV and NPZ round trips."""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.simulation import ComputedTorque, Quintic, SimulationResult

ARRAYS = (
    "t",
    "q",
    "qd",
    "qdd",
    "tau",
    "tool",
    "kinetic",
    "potential",
    "work",
    "q_ref",
    "rcm_error",
)


@pytest.fixture(scope="module")
def run():
    robot = dhdyn.load("davinci-xi")
    ref = Quintic([0.0, 0.0, 0.0], [0.2, 0.1, 0.05], duration=0.5)
    return dhdyn.simulate(robot, 0.05, ComputedTorque(robot, ref), dt=0.01, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_round_trip(run, tmp_path, suffix):
    path = run.save(tmp_path / f"run{suffix}")
    back = SimulationResult.load(path)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name), err_msg=name)
    assert (back.model, back.controller, back.coordinates) == (
        run.model,
        run.controller,
        run.coordinates,
    )
    assert (back.status, back.method, back.nfev) == (run.status, run.method, run.nfev)


def test_csv_header_names_the_columns(run, tmp_path):
    path = run.save(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# dhdyn simulation {")
    columns = lines[1][2:].split(",")
    assert columns[:4] == ["t", "q_theta1", "q_theta2", "q_d5"]
    assert {"tau_d5", "q_ref_theta1", "kinetic", "work", "rcm_error", "tool_23"} <= set(columns)
    assert len(lines) == 2 + len(run.t)
    assert all(len(line.split(",")) == len(columns) for line in lines[2:])


def test_bad_files(run, tmp_path):
    with pytest.raises(ValueError, match="save as .csv or .npz, not '.json'"):
        run.save(tmp_path / "run.json")
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a CSV written by dhdyn"):
        SimulationResult.load(other)
    with pytest.raises(ValueError, match="expected a .csv or .npz"):
        SimulationResult.load(tmp_path / "run.txt")
