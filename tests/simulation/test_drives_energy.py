"""Simulation with drives: the energy balance with friction's dissipated work accounted for."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import robot_file, robot_from_dict, with_random_drives

import dhdyn

ENERGY_TOL = 1e-6  # J, with rtol 1e-8 / atol 1e-10 (observed ~1e-8)


def robot_with_drives(rng):
    data = with_random_drives(robot_file("planar-2r"), rng)
    for table in data["drives"].values():
        table["coulomb"] = 0.8  # velocities cross zero under it: the smoothing is exercised
    return robot_from_dict(data)


def test_energy_balance_with_friction_springs_and_rotors(rng):
    robot = robot_with_drives(rng)
    res = dhdyn.simulate(robot, 1.0, q0=[0.4, -0.3], qd0=[2.0, -3.0])
    assert res.status == "success"
    assert res.dissipated[-1] > 1.0  # friction took a real share of the energy
    assert np.abs(res.energy_balance_error).max() < ENERGY_TOL
    # without the dissipated work the balance is far off: the check can fail
    assert np.abs(res.energy - res.energy[0] - res.work).max() > 1.0
    assert res.nfev < 20000  # the smoothed Coulomb term does not stall the integrator


def test_energy_balance_under_a_controller_with_work_done(rng):
    robot = robot_with_drives(rng)
    res = dhdyn.simulate(robot, 1.0, lambda t, q, qd: np.array([np.sin(3 * t), 0.5]), q0=[0.1, 0.2])
    assert abs(res.work[-1]) > 0.01
    assert np.abs(res.energy_balance_error).max() < ENERGY_TOL


def test_puma560_drives_energy_balance():
    robot = dhdyn.load("puma560-drives")
    res = dhdyn.simulate(robot, 0.1, q0=[0.1, -0.5, 0.3, 0.2, 0.4, 0.1], qd0=[1, -1, 0.5, 2, -1, 1])
    assert res.dissipated[-1] > 1.0
    assert np.abs(res.energy_balance_error).max() < ENERGY_TOL


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_dissipated_work_is_saved(rng, tmp_path, suffix):
    res = dhdyn.simulate(robot_with_drives(rng), 0.1, q0=[0.4, -0.3])
    back = type(res).load(res.save(tmp_path / f"run{suffix}"))
    np.testing.assert_allclose(back.dissipated, res.dissipated)
