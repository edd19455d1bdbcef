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
    """inverse_dynamics and mass_matrix equal the energy-based oracle's (rigid bodies, rotor
    inertia through the transmission, friction, springs: all the file models)."""
    oracle = LagrangeOracle(robot.model)
    for q, qd, qdd in states(robot, rng, n):
        expected = oracle.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), expected, atol=DYN_TOL)
    np.testing.assert_allclose(robot.mass_matrix(q), oracle.mass_matrix(q), atol=DYN_TOL)


def assert_matches_pinocchio(robot, rng, n=5):
    """RNEA, CRBA and generalized gravity of the same tree built in Pinocchio, projected
    through the coupling Jacobian (the rows' variables are affine in the coordinates), for the
    rigid bodies (Pinocchio has no coupled transmission)."""
    import pinocchio as pin

    robot = robot.rigid_body()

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


def assert_urdf_matches_pinocchio(robot, rng, path, n=4):
    """``dhdyn export-urdf``'s file, loaded by Pinocchio with its mimic joints, has dhdyn's
    coordinates as its configuration, and its rnea and crba are the rigid bodies' tau and B
    (URDF carries no coupled transmission and no springs)."""
    import pinocchio as pin

    from dhdyn.io.urdf_write import urdf_from_robot

    doc = urdf_from_robot(robot)
    doc.write(path)
    model = pin.buildModelFromUrdf(str(path), mimic=True)
    model.gravity.linear = np.asarray(robot.gravity)
    assert model.nq == model.nv == robot.dof
    ids = [model.getJointId(name) for name in doc.coordinate_joints]
    idx_q = [model.joints[j].idx_q for j in ids]
    idx_v = [model.joints[j].idx_v for j in ids]
    rigid = robot.rigid_body()
    for q, qd, qdd in states(robot, rng, n):
        pq, v, a = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
        pq[idx_q], v[idx_v], a[idx_v] = q, qd, qdd
        tau = pin.rnea(model, model.createData(), pq, v, a)[idx_v]
        np.testing.assert_allclose(tau, rigid.inverse_dynamics(q, qd, qdd), atol=DYN_TOL)
        # a fresh Data for crba: Pinocchio 4.1 is wrong on a reused one with mimics (see
        # tests/test_urdf.py)
        B = pin.crba(model, model.createData(), pq)
        B = np.triu(B) + np.triu(B, 1).T
        np.testing.assert_allclose(B[np.ix_(idx_v, idx_v)], rigid.mass_matrix(q), atol=DYN_TOL)
    return doc
