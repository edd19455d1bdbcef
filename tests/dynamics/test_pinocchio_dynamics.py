"""dhdyn's Newton-Euler and mass matrix against Pinocchio's RNEA, CRBA and ABA on the same robot.

The Pinocchio model is built by hand from the DH table (tests/oracles/pinocchio_dh.py).
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from oracles.models import random_davinci_constants, robot_file, robot_from_dict  # noqa: E402
from oracles.pinocchio_dh import full_mass_matrix, pinocchio_from_dh  # noqa: E402

import dhdyn  # noqa: E402

PIN_TOL = 1e-9  # both are exact recursions; observed differences are ~1e-14
N_STATES = 5


def joint_space(robot, moving, q, qd, qdd):
    """Pinocchio's inputs for an affine coupling: q_joint, J qd, J qdd on the moving rows."""
    J = robot.coupling_jacobian(q)[moving]
    return robot.joint_values(q)[moving], J @ qd, J @ qdd, J


def states(rng, dof):
    return [rng.uniform(-2.0, 2.0, size=(3, dof)) for _ in range(N_STATES)]


def test_puma560_rnea_and_crba(rng):
    robot = dhdyn.load("puma560")
    pm, moving = pinocchio_from_dh(robot.model)
    assert moving == list(range(6))
    data = pm.createData()
    for q, qd, qdd in states(rng, robot.dof):
        tau_pin = pin.rnea(pm, data, q, qd, qdd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), tau_pin, atol=PIN_TOL)
        np.testing.assert_allclose(robot.mass_matrix(q), full_mass_matrix(pm, q), atol=PIN_TOL)
        np.testing.assert_allclose(
            robot.gravity_torques(q), pin.computeGeneralizedGravity(pm, data, q), atol=PIN_TOL
        )


def test_puma560_forward_dynamics_matches_aba(rng):
    robot = dhdyn.load("puma560")
    pm, _ = pinocchio_from_dh(robot.model)
    data = pm.createData()
    for q, qd, tau in states(rng, robot.dof):
        tau = 20.0 * tau
        expected = pin.aba(pm, data, q, qd, tau)
        # B is ill-conditioned near wrist singularities: compare relative to the solution's size.
        np.testing.assert_allclose(
            robot.forward_dynamics(q, qd, tau),
            expected,
            atol=PIN_TOL * max(1, np.abs(expected).max()),
        )


@pytest.mark.parametrize(
    "name",
    [
        "davinci-xi",
        "polar",
        "tree-two-branches.toml",
        "fixed-hub-tree.toml",
        "spatial-rpr-modified.toml",
    ],
)
@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_other_robots_match_pinocchio(name, convention, rng):
    """Coupled (da Vinci, random parameters), prismatic, tree and fixed rows, both conventions:
    tau_joint equals Pinocchio's RNEA and B equals J^T M_pin J."""
    data = robot_file(name)
    data["convention"] = convention
    constants = random_davinci_constants(rng) if name == "davinci-xi" else None
    robot = robot_from_dict(data, constants=constants)
    pm, moving = pinocchio_from_dh(robot.model)
    pdata = pm.createData()
    for q, qd, qdd in states(rng, robot.dof):
        qj, vj, aj, J = joint_space(robot, moving, q, qd, qdd)
        tau_pin = pin.rnea(pm, pdata, qj, vj, aj)
        np.testing.assert_allclose(robot.joint_torques(q, qd, qdd)[moving], tau_pin, atol=PIN_TOL)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), J.T @ tau_pin, atol=PIN_TOL)
        M = full_mass_matrix(pm, qj)
        np.testing.assert_allclose(robot.mass_matrix(q), J.T @ M @ J, atol=PIN_TOL)
