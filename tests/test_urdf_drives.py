"""URDF export of drives: <dynamics damping friction> per coordinate joint, the armature for
Pinocchio's API, and Pinocchio on the exported file reproducing dhdyn's full dynamics."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import robot_file, robot_from_dict, with_random_drives

import dhdyn
from dhdyn.io.urdf_write import urdf_from_robot

pin = pytest.importorskip("pinocchio")

TOL = 1e-9


def test_pinocchio_with_armature_reproduces_puma560_drives(tmp_path, rng):
    robot = dhdyn.load("puma560-drives")
    doc = urdf_from_robot(robot)
    doc.write(tmp_path / "puma.urdf")
    assert "URDF has no tag for these" in doc.text  # armature and offset, as a comment
    model = pin.buildModelFromUrdf(str(tmp_path / "puma.urdf"))
    model.gravity.linear = np.asarray(robot.gravity)
    drives = robot.numeric_dynamics.drives
    # URDF's <dynamics> is read by Pinocchio; the armature only goes through its API
    np.testing.assert_allclose(model.damping, drives.viscous, rtol=1e-12)
    np.testing.assert_allclose(model.friction, drives.coulomb, rtol=1e-12)
    np.testing.assert_allclose(model.armature, 0.0)
    model.armature = np.asarray(doc.armature)
    data = model.createData()
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, robot.dof))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, robot.mass_matrix(q), atol=TOL)
        # Pinocchio's rnea has the armature; damping, Coulomb friction and offset are added
        tau = pin.rnea(model, data, q, qd, qdd)
        tau = tau + model.damping * qd + model.friction * np.sign(qd) + drives.offset
        np.testing.assert_allclose(tau, robot.inverse_dynamics(q, qd, qdd), atol=TOL)


def test_coupled_transmission_is_a_comment_and_a_note(rng):
    robot = robot_from_dict(with_random_drives(robot_file("planar-2r"), rng))
    doc = urdf_from_robot(robot)
    assert doc.armature is None and "<dynamics" not in doc.text
    assert "coupled transmission q = A m" in doc.text
    assert any(n.startswith("transmission: coupled") for n in doc.notes)
