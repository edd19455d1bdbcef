"""Input checking and batching of the numeric dynamics (Robot methods on NumericDynamics)."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import robot_file, robot_from_dict

import dhdyn
from dhdyn.errors import DhdynError

BATCH_TOL = 1e-12  # a batch runs the same arithmetic as single states, in another layout
N_BATCH = 5


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("davinci-xi")


def per_state_methods(robot):
    """(name, call, number of state arguments) for every batched numeric method."""
    return [
        ("inverse_dynamics", robot.inverse_dynamics, 3),
        ("joint_torques", robot.joint_torques, 3),
        ("mass_matrix", robot.mass_matrix, 1),
        ("coriolis_matrix", robot.coriolis_matrix, 2),
        ("velocity_torques", robot.velocity_torques, 2),
        ("gravity_torques", robot.gravity_torques, 1),
        ("forward_dynamics", robot.forward_dynamics, 3),
    ]


@pytest.mark.parametrize("name", ["davinci-xi", "puma560", "nonlinear-coupling.toml"])
def test_batch_equals_per_state_and_single_state_shapes(name, rng):
    robot = robot_from_dict(robot_file(name))
    dof, n_joints = robot.dof, robot.model.n_joints
    states = rng.uniform(-1.5, 1.5, size=(3, N_BATCH, robot.dof))
    expected_shape = {
        "inverse_dynamics": (dof,),
        "joint_torques": (n_joints,),
        "mass_matrix": (dof, dof),
        "coriolis_matrix": (dof, dof),
        "velocity_torques": (dof,),
        "gravity_torques": (dof,),
        "forward_dynamics": (dof,),
    }
    for method, call, n_args in per_state_methods(robot):
        batch = call(*states[:n_args])
        assert batch.shape == (N_BATCH,) + expected_shape[method], method
        for k in range(N_BATCH):
            single = call(*(s[k] for s in states[:n_args]))
            assert single.shape == expected_shape[method], method
            np.testing.assert_allclose(batch[k], single, atol=BATCH_TOL, err_msg=method)


def test_single_state_broadcasts_against_a_batch(robot, rng):
    q = rng.uniform(-1, 1, size=(N_BATCH, robot.dof))
    qd, qdd = rng.uniform(-1, 1, size=(2, robot.dof))
    batch = robot.inverse_dynamics(q, qd, qdd)
    assert batch.shape == (N_BATCH, robot.dof)
    for k in range(N_BATCH):
        np.testing.assert_allclose(batch[k], robot.inverse_dynamics(q[k], qd, qdd), atol=BATCH_TOL)


def test_batched_base_motion_equals_per_state(robot, rng):
    q, qd, qdd = rng.uniform(-1, 1, size=(3, N_BATCH, robot.dof))
    w, wd, a = rng.normal(size=(3, N_BATCH, 3))
    batch = robot.inverse_dynamics(q, qd, qdd, base=dhdyn.BaseMotion(w, wd, a))
    for k in range(N_BATCH):
        single = robot.inverse_dynamics(
            q[k], qd[k], qdd[k], base=dhdyn.BaseMotion(w[k], wd[k], a[k])
        )
        np.testing.assert_allclose(batch[k], single, atol=BATCH_TOL)


def test_lists_and_integers_are_accepted(robot):
    np.testing.assert_allclose(
        robot.inverse_dynamics([0, 1, 0], [1, 0, 0], [0, 0, 1]),
        robot.inverse_dynamics(np.array([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    )


@pytest.mark.parametrize(
    "args, match",
    [
        (
            ([0.0, 0.0], [0.0] * 3, [0.0] * 3),
            r"q must have shape \(3,\) or \(N, 3\); got shape \(2,\)",
        ),
        (([0.0] * 3, np.zeros((2, 4)), [0.0] * 3), r"qd must have shape .*got shape \(2, 4\)"),
        (([0.0] * 3, [0.0] * 3, np.zeros((1, 2, 3))), r"qdd must have shape .*\(1, 2, 3\)"),
        (([0.0] * 3, [0.0] * 3, 0.0), r"qdd must have shape .*got shape \(\)"),
        (([0.0, np.nan, 0.0], [0.0] * 3, [0.0] * 3), r"q contains NaN or inf \(at index 1\)"),
        (([0.0] * 3, [0.0, 0.0, np.inf], [0.0] * 3), r"qd contains NaN or inf \(at index 2\)"),
        (
            ([0.0] * 3, [0.0] * 3, [[0.0] * 3, [0.0, -np.inf, 0.0]]),
            r"qdd contains NaN or inf \(at index \(1, 1\)\)",
        ),
        ((["a", "b", "c"], [0.0] * 3, [0.0] * 3), r"q must be an array of numbers"),
        ((np.zeros((2, 3)), np.zeros((3, 3)), [0.0] * 3), r"batch sizes differ \(q: 2, qd: 3\)"),
    ],
)
def test_bad_states_raise(robot, args, match):
    with pytest.raises(ValueError, match=match):
        robot.inverse_dynamics(*args)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda r: r.mass_matrix([0.0]), r"q must have shape \(3,\)"),
        (lambda r: r.gravity_torques([[np.nan] * 3]), r"q contains NaN or inf"),
        (lambda r: r.coriolis_matrix(np.zeros((2, 3)), np.zeros((4, 3))), r"batch sizes differ"),
        (lambda r: r.velocity_torques([0.0] * 3, [0.0] * 4), r"qd must have shape"),
        (lambda r: r.forward_dynamics([0.0] * 3, [0.0] * 3, [1.0, 2.0]), r"tau must have shape"),
        (lambda r: r.joint_torques([0.0] * 3, [0.0] * 3, [np.inf] * 3), r"qdd contains NaN"),
    ],
)
def test_bad_states_raise_in_every_method(robot, call, match):
    with pytest.raises(ValueError, match=match):
        call(robot)


ZERO3 = [0.0] * 3


@pytest.mark.parametrize(
    "base, match",
    [
        (dhdyn.BaseMotion(angular_velocity=[0.0, 1.0]), r"base.angular_velocity must have shape"),
        (
            dhdyn.BaseMotion(
                angular_velocity=np.zeros((2, 3)), angular_acceleration=np.zeros((4, 3))
            ),
            r"base.angular_velocity must have shape \(3,\) or \(4, 3\); got \(2, 3\)",
        ),
        (
            dhdyn.BaseMotion(linear_acceleration=[0.0, np.nan, 0.0]),
            r"base.linear_acceleration contains NaN",
        ),
        ((0.0, 0.0, 0.0), r"base must be a dhdyn.BaseMotion"),
    ],
)
def test_bad_base_motion_raises(robot, base, match):
    with pytest.raises(ValueError, match=match):
        robot.inverse_dynamics(ZERO3, ZERO3, ZERO3, base=base)


def test_base_motion_batch_must_match_the_states(robot):
    base = dhdyn.BaseMotion(angular_velocity=np.zeros((3, 3)))
    with pytest.raises(
        ValueError, match=r"base.angular_velocity must have shape \(3,\) or \(2, 3\)"
    ):
        robot.inverse_dynamics(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), base=base)


def test_base_motion_batch_broadcasts_a_single_state(robot, rng):
    q, qd, qdd = (rng.uniform(-1, 1, 3) for _ in range(3))
    omegas = rng.uniform(-1, 1, (4, 3))
    batch = robot.inverse_dynamics(q, qd, qdd, base=dhdyn.BaseMotion(angular_velocity=omegas))
    assert batch.shape == (4, 3)
    for k in range(4):
        single = robot.inverse_dynamics(
            q, qd, qdd, base=dhdyn.BaseMotion(angular_velocity=omegas[k])
        )
        np.testing.assert_allclose(batch[k], single, rtol=1e-13, atol=1e-13)


def test_forward_dynamics_of_a_massless_coordinate_is_an_error():
    data = {
        "name": "massless",
        "coordinates": ["q1"],
        "joints": [
            {"name": "joint1", "type": "revolute", "d": "0", "theta": "q1", "a": "1", "alpha": "0"}
        ],
    }
    robot = robot_from_dict(data)
    with pytest.raises(DhdynError, match="massless: the mass matrix is not positive definite"):
        robot.forward_dynamics([0.0], [0.0], [1.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"constants": "exact"},
            r"constants must be one of \('symbolic', 'numeric'\), not 'exact'",
        ),
        ({"gravity": "zero"}, r"gravity must be 'numeric' or 'symbolic', not 'zero'"),
    ],
)
def test_symbolic_modes_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dhdyn.load("polar").symbolic(**kwargs)
