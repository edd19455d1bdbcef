"""Checks shared by the tests of the shipped real arms (a plain module, not a conftest)."""

from __future__ import annotations

import numpy as np
from oracles.lagrange import LagrangeOracle
from oracles.pinocchio_dh import full_mass_matrix, pinocchio_from_dh

DYN_TOL = 1e-9


def configurations(robot, rng, n, widen=1.0):
    """``n`` configurations (n, dof) uniform in the file's limits, stretched by ``widen``
    about their middle."""
    lim = robot.model.limits
    low = np.array([lim[c].lower for c in robot.coordinates])
    high = np.array([lim[c].upper for c in robot.coordinates])
    mid, half = (low + high) / 2, (high - low) / 2
    return rng.uniform(mid - widen * half, mid + widen * half, size=(n, robot.dof))


def states(robot, rng, n):
    """``n`` states (q, qd, qdd): q within the limits, rates in [-1.5, 1.5]."""
    q = configurations(robot, rng, n)
    qd, qdd = rng.uniform(-1.5, 1.5, (2, n, robot.dof))
    return list(zip(q, qd, qdd, strict=True))


def assert_matches_lagrange(robot, rng, n=3):
    """inverse_dynamics and mass_matrix equal the energy-based oracle's."""
    oracle = LagrangeOracle(robot.model)
    for q, qd, qdd in states(robot, rng, n):
        expected = oracle.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), expected, atol=DYN_TOL)
    np.testing.assert_allclose(robot.mass_matrix(q), oracle.mass_matrix(q), atol=DYN_TOL)


def assert_matches_pinocchio(robot, rng, n=5):
    """RNEA, CRBA and generalized gravity of the same tree built in Pinocchio, projected
    through the coupling Jacobian (the rows' variables are affine in the coordinates)."""
    import pinocchio as pin

    pm, moving = pinocchio_from_dh(robot.model)
    data = pm.createData()
    for q, qd, qdd in states(robot, rng, n):
        J = robot.coupling_jacobian(q)[moving]
        qj = robot.joint_values(q)[moving]
        tau = pin.rnea(pm, data, qj, J @ qd, J @ qdd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), J.T @ tau, atol=DYN_TOL)
        M = full_mass_matrix(pm, qj)
        np.testing.assert_allclose(robot.mass_matrix(q), J.T @ M @ J, atol=DYN_TOL)
        g = pin.computeGeneralizedGravity(pm, data, qj)
        np.testing.assert_allclose(robot.gravity_torques(q), J.T @ g, atol=DYN_TOL)
