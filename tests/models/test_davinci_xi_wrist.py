"""davinci-xi-wrist: the notes' Xi arm with an EndoWrist instrument on its insertion axis."""

from __future__ import annotations

import numpy as np
import pytest
from model_checks import (
    assert_matches_lagrange,
    assert_matches_pinocchio,
    assert_urdf_matches_pinocchio,
    configurations,
)

import dhdyn
from dhdyn.kinematics.rcm import rcm_error

TOL = 1e-12


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("davinci-xi-wrist")


def test_arm_is_the_shipped_xi_chain(robot, rng):
    arm = dhdyn.load("davinci-xi")
    q = configurations(robot, rng, 50)
    np.testing.assert_allclose(robot.frames(q)[:, :6], arm.frames(q[:, :3]), atol=TOL)


def test_remote_centre_and_a_straight_wrist_on_the_shaft(robot, rng):
    q = configurations(robot, rng, 300, widen=1.5)
    assert rcm_error(robot, q).max() < TOL
    shaft = robot.frames(q)[:, 5, :3, 2]  # z_5, the insertion axis through P_0
    straight = q.copy()
    straight[:, 4:6] = 0.0  # wrist pitch and yaw zero, any roll and jaw
    tip = robot.forward_kinematics(straight)[:, :3, 3]
    assert np.linalg.norm(np.cross(tip, shaft), axis=-1).max() < TOL
    # and the tip is l_p2y + l_jaw beyond the wrist, away from the remote centre
    wrist = robot.frames(q)[:, 5, :3, 3]
    c = robot.model.constants
    reach = np.einsum("ni,ni->n", tip - wrist, shaft / np.linalg.norm(shaft, axis=-1)[:, None])
    np.testing.assert_allclose(np.abs(reach), c["l_p2y"] + c["l_jaw"], atol=TOL)


def test_wrist_axes(robot, rng):
    """Wrist pitch turns about an axis across the shaft, wrist yaw about one across both;
    the tip's distance from the wrist depends on the wrist yaw alone."""
    q = configurations(robot, rng, 100)
    F = robot.frames(q)
    shaft, pitch_axis, yaw_axis = F[:, 5, :3, 2], F[:, 6, :3, 2], F[:, 7, :3, 2]
    assert np.abs(np.einsum("ni,ni->n", shaft, pitch_axis)).max() < TOL
    assert np.abs(np.einsum("ni,ni->n", pitch_axis, yaw_axis)).max() < TOL
    c = robot.model.constants
    a, b = c["l_p2y"], c["l_jaw"]
    dist = np.linalg.norm(robot.forward_kinematics(q)[:, :3, 3] - F[:, 5, :3, 3], axis=-1)
    np.testing.assert_allclose(dist, np.sqrt(a * a + b * b + 2 * a * b * np.cos(q[:, 5])), atol=TOL)


def test_dynamics_equal_the_lagrangian_oracle(robot, rng):
    assert_matches_lagrange(robot, rng)


def test_dynamics_equal_pinocchio(robot, rng):
    pytest.importorskip("pinocchio")
    assert_matches_pinocchio(robot, rng)


def test_urdf_export_loads_in_pinocchio(robot, rng, tmp_path):
    pytest.importorskip("pinocchio")
    doc = assert_urdf_matches_pinocchio(robot, rng, tmp_path / "davinci-xi-wrist.urdf")
    assert doc.coordinate_joints[3:] == ("roll", "wrist_pitch", "wrist_yaw", "jaw_angle")
