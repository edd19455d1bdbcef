"""dvrk-psm-si-gc reproduces the dVRK's production gravity compensation of the Si PSM.

The dVRK (sawIntuitiveResearchKit, GravityCompensationPSM::compute) maps the arm's coordinates
(yaw, pitch, insertion) to the 7 rows of share/kinematic/PSM_Si_physical.json as
[q1, 0, q2, -q2, q2, q3/2, q3/2], runs cisst's modified-DH Newton-Euler with zero velocity and
acceleration (CCG_MDH) under the base acceleration (0, 9.81 sin p, 9.81 cos p) for a mounting
pitch p, and keeps [tau_0, tau_2 - tau_3 + tau_4, tau_6]. This test does exactly that, on its
own copy of the published table, twice: with a static-torque sum written here and with the
Robotics Toolbox; dhdyn's ``gravity_torques`` must equal both.
"""

from __future__ import annotations

import numpy as np
import pytest
from model_checks import assert_matches_lagrange, assert_matches_pinocchio

import dhdyn

GC_TOL = 1e-9

# share/kinematic/PSM_Si_physical.json, as published: alpha, A, theta, D, type, mass, (cx, cy, cz)
PHYSICAL = [
    (1.570796327, 0.0, 1.570796327, 0.0, "R", 0.994, (-0.094, 0.082, 0.0)),
    (-1.570796327, -0.0712, 1.570796327, 0.0, "R", 0.0, (0.0, 0.0, 0.0)),
    (0.0, 0.2913, -2.04193, 0.0, "R", 1.005, (0.011, -0.056, 0.0)),
    (0.0, 0.203130, 1.83474, 0.0, "R", 2.060, (0.004, -0.020, 0.0)),
    (0.0, 0.346122, 0.207187, 0.0, "R", 2.041, (0.019, 0.013, 0.0)),
    (-1.570796327, 0.0602, 3.14159625, -0.1800, "P", 0.0, (0.0, 0.0, 0.0)),
    (0.0, -0.0320, 0.0, -0.1215, "P", 0.637, (0.018, 0.0, 0.060)),
]


def physical_positions(q):
    """The dVRK's map of (yaw, pitch, insertion) to the 7 physical rows."""
    return np.array([q[0], 0.0, q[1], -q[1], q[1], 0.5 * q[2], 0.5 * q[2]])


def project(tau7):
    """The dVRK's projection of the 7 physical efforts onto the arm's coordinates."""
    return np.array([tau7[0], tau7[2] - tau7[3] + tau7[4], tau7[6]])


def mdh(alpha, a, theta, d):
    """Craig's row Rx(alpha) Tx(a) Rz(theta) Tz(d), written out."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def static_torques(q7, base_acceleration):
    """Efforts holding the 7-row chain still: per row, the moment (revolute) or force
    (prismatic) along its axis of the weights of all bodies beyond it."""
    frames, T = [], np.eye(4)
    for (alpha, a, theta, d, kind, _, _), qi in zip(PHYSICAL, q7, strict=True):
        T = T @ (mdh(alpha, a, theta + qi, d) if kind == "R" else mdh(alpha, a, theta, d + qi))
        frames.append(T)
    weights = [m * np.asarray(base_acceleration) for *_, m, _ in PHYSICAL]
    centres = [
        F[:3, :3] @ np.asarray(c) + F[:3, 3] for F, (*_, c) in zip(frames, PHYSICAL, strict=True)
    ]
    tau = np.zeros(7)
    for i, F in enumerate(frames):
        z, o = F[:3, 2], F[:3, 3]
        force = sum(weights[i:])
        moment = sum(np.cross(c - o, w) for c, w in zip(centres[i:], weights[i:], strict=True))
        tau[i] = z @ (moment if PHYSICAL[i][4] == "R" else force)
    return tau


def mounting_gravity(pitch):
    """The base acceleration the dVRK passes for a mounting pitch, and the gravity it means."""
    up = np.array([0.0, np.sin(pitch) * 9.81, np.cos(pitch) * 9.81])
    return up, tuple(-up)


def configurations(robot, rng, n):
    lim = robot.model.limits
    low = [lim[c].lower for c in robot.coordinates]
    high = [lim[c].upper for c in robot.coordinates]
    return rng.uniform(low, high, size=(n, robot.dof))


@pytest.mark.parametrize("pitch", [0.0, -0.7853981634, 0.4])
def test_gravity_torques_equal_the_dvrk_compensation(pitch, rng):
    up, gravity = mounting_gravity(pitch)
    robot = dhdyn.load("dvrk-psm-si-gc", gravity=gravity)
    q = configurations(robot, rng, 40)
    expected = np.array([project(static_torques(physical_positions(x), up)) for x in q])
    np.testing.assert_allclose(robot.gravity_torques(q), expected, rtol=0, atol=GC_TOL)
    for x, e in zip(q[:5], expected[:5], strict=True):
        np.testing.assert_allclose(robot.gravity_torques(x), e, rtol=0, atol=GC_TOL)
    assert np.abs(expected).max() > 1.0  # the comparison is not between zeros


def test_gravity_torques_equal_the_robotics_toolbox(rng):
    rtb = pytest.importorskip("roboticstoolbox")
    links = []
    for alpha, a, theta, d, kind, m, c in PHYSICAL:
        if kind == "R":
            links.append(rtb.RevoluteMDH(alpha=alpha, a=a, d=d, offset=theta, m=m, r=c))
        else:
            links.append(rtb.PrismaticMDH(alpha=alpha, a=a, theta=theta, offset=d, m=m, r=c))
    chain = rtb.DHRobot(links, name="PSM_Si_physical")
    robot = dhdyn.load("dvrk-psm-si-gc")
    q = configurations(robot, rng, 20)
    expected = np.array(
        [project(chain.gravload(physical_positions(x), gravity=[0, 0, -9.81])) for x in q]
    )
    np.testing.assert_allclose(robot.gravity_torques(q), expected, rtol=0, atol=GC_TOL)


def test_projection_is_the_coupling_transpose(rng):
    """Why the dVRK keeps tau_6 alone for insertion: J^T tau adds tau_5/2 + tau_6/2, and the
    massless stage 5 is parallel to stage 6, so tau_5 = tau_6 at rest."""
    robot = dhdyn.load("dvrk-psm-si-gc")
    for x in configurations(robot, rng, 5):
        J = robot.coupling_jacobian(x)
        rows = robot.joint_torques(x, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(J.T @ rows, project(rows), atol=GC_TOL)
        np.testing.assert_allclose(rows[5], rows[6], atol=GC_TOL)


def test_dynamics_equal_the_lagrangian_oracle_and_pinocchio(rng):
    """Point masses, but a full dynamic model all the same: every path agrees."""
    robot = dhdyn.load("dvrk-psm-si-gc")
    assert_matches_lagrange(robot, rng)
    pytest.importorskip("pinocchio")
    assert_matches_pinocchio(robot, rng)
