"""The common arms shipped with dhdyn against the Robotics Toolbox's models of the same name.

The toolbox (``rtb.models.DH.*``) is an independent implementation: its own DH conventions, its
own recursive Newton-Euler (``rne``) and joint-space inertia. Motor inertias and friction are
turned off there (drive terms, not shipped). Where the toolbox has a unit slip the shipped file
corrects (the IRB 140's centres of mass, see its ``source``) the toolbox link is given the
corrected value first.
"""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn

rtb = pytest.importorskip("roboticstoolbox")

TOL = 1e-9
ARMS = {
    "stanford": "Stanford",
    "panda": "Panda",
    "ur5": "UR5",
    "ur10": "UR10",
    "kuka-lwr4": "LWR4",
    "abb-irb140": "IRB140",
    "kuka-kr5": "KR5",
}
KINEMATICS_ONLY = {"kuka-lwr4", "kuka-kr5"}  # no published dynamic parameters
CORRECTED_COM = {"abb-irb140": {1: 1e-6, 2: 1e-3}}  # ARTE's millimetres (see the file)


def _toolbox(name):
    model = getattr(rtb.models.DH, ARMS[name])()
    for j, link in enumerate(model.links):
        link.Jm, link.B, link.Tc = 0.0, 0.0, [0.0, 0.0]
        factor = CORRECTED_COM.get(name, {}).get(j)
        if factor:
            link.r = np.asarray(link.r, dtype=float) * factor
    return model


@pytest.mark.parametrize("name", sorted(ARMS))
def test_kinematics_equal_the_toolbox(name, rng):
    ours, theirs = dhdyn.load(name), _toolbox(name)
    assert ours.dof == theirs.n
    for q in rng.uniform(-2, 2, (5, ours.dof)):
        np.testing.assert_allclose(ours.forward_kinematics(q), theirs.fkine(q).A, atol=1e-12)
        np.testing.assert_allclose(ours.jacobian(q), theirs.jacob0(q), atol=1e-12)
    for coord, link in zip(ours.coordinates, theirs.links, strict=True):
        if link.qlim is None:
            assert coord not in ours.model.limits
        else:
            lim = ours.model.limits[coord]
            assert (lim.lower, lim.upper) == tuple(float(v) for v in link.qlim)


@pytest.mark.parametrize("name", sorted(set(ARMS) - KINEMATICS_ONLY))
def test_dynamics_equal_the_toolbox(name, rng):
    ours, theirs = dhdyn.load(name), _toolbox(name)
    for q, qd, qdd in rng.uniform(-2, 2, (4, 3, ours.dof)):
        tau = theirs.rne(q, qd, qdd)
        assert np.abs(ours.inverse_dynamics(q, qd, qdd) - tau).max() < TOL * max(
            1, np.abs(tau).max()
        )
        np.testing.assert_allclose(ours.mass_matrix(q), theirs.inertia(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(
            ours.gravity_torques(q), theirs.gravload(q), rtol=0, atol=TOL * 100
        )
        np.testing.assert_allclose(
            ours.velocity_torques(q, qd), theirs.coriolis(q, qd) @ qd, rtol=0, atol=TOL * 10
        )


@pytest.mark.parametrize("name", sorted(KINEMATICS_ONLY))
def test_arms_without_published_dynamics_say_so(name):
    robot = dhdyn.load(name)
    assert (
        "no dynamic parameters" in robot.model.reference.lower()
        or "publishes no" in robot.model.reference
    )
    assert all(j.mass == 0 for j in robot.joints)


def test_poses_are_the_toolbox_configurations():
    theirs = _toolbox("panda")
    np.testing.assert_allclose(dhdyn.load("panda").pose("qr"), theirs.configs["qr"], atol=1e-15)
