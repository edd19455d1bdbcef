"""dvrk-psm: the dVRK Classic PSM as a tree of parallelogram bars.

Its tool pose must be the dVRK's own virtual chain, the product of the modified-DH rows of
sawIntuitiveResearchKit's share/kinematic/PSM.json and the Large Needle Driver's tool file
(copied below, 1.5708 read as pi/2), although the model reaches the tool through the bars
(back, front, bottom, carriage); the tool shaft must pass through the remote centre; the
dynamics of the tree must agree with the Lagrangian oracle and with Pinocchio.
"""

from __future__ import annotations

import numpy as np
import pytest
from model_checks import assert_matches_lagrange, assert_matches_pinocchio, configurations

import dhdyn
from dhdyn.kinematics.rcm import rcm_error, symbolic_rcm_residual

FK_TOL = 1e-12
RCM_TOL = 1e-12
HALF_PI = np.pi / 2

# (alpha, A, theta, D, type, offset) of PSM.json and LARGE_NEEDLE_DRIVER_400006.json
PUBLISHED = [
    (HALF_PI, 0.0, 0.0, 0.0, "R", HALF_PI),  # yaw
    (-HALF_PI, 0.0, 0.0, 0.0, "R", -HALF_PI),  # pitch
    (HALF_PI, 0.0, 0.0, 0.0, "P", -0.4318),  # insertion
    (0.0, 0.0, 0.0, 0.4162, "R", 0.0),  # roll
    (-HALF_PI, 0.0, 0.0, 0.0, "R", -HALF_PI),  # wrist pitch
    (-HALF_PI, 0.0091, 0.0, 0.0, "R", -HALF_PI),  # wrist yaw
]
TOOLTIP_OFFSET = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def mdh(alpha, a, theta, d):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dvrk_tool_pose(q):
    """The dVRK's forward kinematics: its six rows, then the tool tip offset (jaw not used)."""
    T = np.eye(4)
    for (alpha, a, theta, d, kind, offset), qi in zip(PUBLISHED, q[:6], strict=True):
        if kind == "R":
            T = T @ mdh(alpha, a, theta + offset + qi, d)
        else:
            T = T @ mdh(alpha, a, theta, d + offset + qi)
    return T @ TOOLTIP_OFFSET


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("dvrk-psm")


def test_tool_pose_is_the_product_of_the_published_rows(robot, rng):
    q = np.vstack([configurations(robot, rng, 200), configurations(robot, rng, 50, widen=2.0)])
    expected = np.array([dvrk_tool_pose(x) for x in q])
    np.testing.assert_allclose(robot.forward_kinematics(q), expected, rtol=0, atol=FK_TOL)
    assert robot.model.joint_names[-1] == "tool_tip"


def test_tool_shaft_stays_on_the_remote_centre(robot, rng):
    q = np.vstack([configurations(robot, rng, 500), configurations(robot, rng, 100, widen=2.0)])
    assert rcm_error(robot, q).max() < RCM_TOL
    # the wrist (roll and wrist-pitch origins) is on that line too: |p x z_shaft| = 0
    frames = robot.frames(q)
    names = robot.model.joint_names
    shaft = frames[:, names.index("pitch_end") + 1, :3, 2]
    for row in ("roll", "wrist_pitch"):
        p = frames[:, names.index(row) + 1, :3, 3]
        assert np.linalg.norm(np.cross(p, shaft), axis=-1).max() < RCM_TOL


def test_remote_centre_holds_for_any_bar_lengths(robot):
    assert all(e == 0 for e in symbolic_rcm_residual(robot.model))


def test_bars_turn_by_plus_or_minus_pitch(robot, rng):
    """Back, bottom, top and carriage turn with pitch (parallel bars); the front bar keeps its
    orientation in the yaw frame."""
    names = robot.model.joint_names
    q = configurations(robot, rng, 1)[0]
    moved = q.copy()
    moved[1] += 0.3
    F0, F1 = robot.frames(q), robot.frames(moved)
    yaw = F0[names.index("yaw") + 1, :3, :3]
    assert np.allclose(F0[names.index("yaw") + 1], F1[names.index("yaw") + 1], atol=FK_TOL)

    def relative(F, row):  # a bar's orientation in the yaw frame
        return yaw.T @ F[names.index(row) + 1, :3, :3]

    np.testing.assert_allclose(relative(F0, "pitch_front"), relative(F1, "pitch_front"), atol=1e-12)
    axis = yaw.T @ F0[names.index("pitch_back") + 1, :3, 2]  # the pitch axis, in the yaw frame
    for row in ("pitch_back", "pitch_bottom", "pitch_top", "pitch_end", "main_insertion"):
        turn = relative(F1, row) @ relative(F0, row).T
        c, s = np.cos(0.3), np.sin(0.3)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        sign = 1.0 if np.allclose(turn, np.eye(3) + s * K + (1 - c) * K @ K, atol=1e-12) else -1.0
        np.testing.assert_allclose(
            turn, np.eye(3) + sign * s * K + (1 - c) * K @ K, atol=1e-12, err_msg=row
        )


def test_dynamics_equal_the_lagrangian_oracle(robot, rng):
    assert_matches_lagrange(robot, rng)


def test_dynamics_equal_pinocchio(robot, rng):
    pytest.importorskip("pinocchio")
    assert_matches_pinocchio(robot, rng)
