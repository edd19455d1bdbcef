"""Built-in controllers: the closed-loop properties their control laws promise."""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.simulation import (
    ComputedTorque,
    FreeMotion,
    GravityCompensation,
    PDGravity,
    Quintic,
    make_controller,
)

TOL = 1e-9


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("davinci-xi")


def test_computed_torque_imposes_the_linear_error_dynamics(robot, rng):
    # with an exact model, qdd = qdd_r + Kd (qd_r - qd) + Kp (q_r - q) (Siciliano eq. 8.58)
    ref = Quintic([0.0, 0.0, 0.0], [0.5, 0.3, 0.1], duration=1.0)
    ctl = ComputedTorque(robot, ref, kp=[100.0, 64.0, 49.0], kd=[20.0, 16.0, 14.0])
    for t in rng.uniform(0.0, 1.0, size=5):
        q = rng.uniform(-0.4, 0.4, size=3)
        qd = rng.uniform(-0.5, 0.5, size=3)
        q_r, qd_r, qdd_r = ref.evaluate(t)
        qdd = robot.forward_dynamics(q, qd, ctl(t, q, qd))
        np.testing.assert_allclose(qdd, qdd_r + ctl.kd * (qd_r - qd) + ctl.kp * (q_r - q), atol=TOL)


def test_pd_at_its_set_point_gives_the_gravity_torques(robot, rng):
    q = rng.uniform(-0.4, 0.4, size=3)
    ctl = PDGravity(robot, q_desired=q)
    np.testing.assert_allclose(ctl(0.3, q, np.zeros(3)), robot.gravity_torques(q), atol=TOL)
    np.testing.assert_allclose(
        GravityCompensation(robot)(0.0, q, np.zeros(3)), robot.gravity_torques(q), atol=TOL
    )
    np.testing.assert_array_equal(FreeMotion(robot)(0.0, q, q), np.zeros(3))


def test_batch_agrees_with_single_calls(robot, rng):
    ref = Quintic([0.0, 0.0, 0.0], [0.5, 0.3, 0.1], duration=1.0)
    ctl = PDGravity(robot, ref)
    t = rng.uniform(0, 1, size=4)
    q = rng.uniform(-0.4, 0.4, size=(4, 3))
    qd = rng.uniform(-0.4, 0.4, size=(4, 3))
    single = np.array([ctl(t[k], q[k], qd[k]) for k in range(4)])
    np.testing.assert_allclose(ctl.batch(t, q, qd), single, atol=TOL)


def test_controller_errors(robot):
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        make_controller("lqr", robot)
    with pytest.raises(ValueError, match="kp must be finite and non-negative"):
        PDGravity(robot, kp=-1.0)
    with pytest.raises(ValueError, match="either a reference or q_desired"):
        ComputedTorque(robot, Quintic([0, 0, 0], [1, 1, 1], 1.0), q_desired=[0, 0, 0])
    with pytest.raises(ValueError, match="reference must have evaluate"):
        ComputedTorque(robot, reference=[0, 0, 0])
    assert make_controller("computed-torque", robot).name == "computed-torque"
