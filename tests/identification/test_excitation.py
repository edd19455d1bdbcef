"""Excitation trajectories: the Fourier series, the limits, the optimisation."""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.identification import FourierTrajectory
from dhdyn.identification.excitation import (
    DEFAULT_ACCELERATION,
    DEFAULT_VELOCITY,
    POSITION_MARGIN,
    excitation,
    excitation_limits,
)
from dhdyn.identification.fit import base_of

DERIVATIVE_TOL = 1e-6


def test_rates_are_the_derivatives_of_the_positions(rng):
    traj = FourierTrajectory(
        3.0, rng.normal(size=2), rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
    )
    t = np.linspace(0.1, 2.9, 50)
    h = 1e-5
    q_p, qd_p, _ = traj.evaluate(t + h)
    q_m, qd_m, _ = traj.evaluate(t - h)
    _, qd, qdd = traj.evaluate(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, atol=DERIVATIVE_TOL)
    np.testing.assert_allclose((qd_p - qd_m) / (2 * h), qdd, atol=DERIVATIVE_TOL)
    # periodic
    for a, b in zip(traj.evaluate(0.0), traj.evaluate(3.0), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_save_and_load_round_trip(tmp_path, rng):
    traj = FourierTrajectory(
        2.5, [0.1, -0.2], rng.normal(size=(2, 3)), rng.normal(size=(2, 3)), ("a", "b")
    )
    back = FourierTrajectory.load(traj.save(tmp_path / "e.toml"))
    t = np.linspace(0, 2.5, 17)
    for x, y in zip(traj.evaluate(t), back.evaluate(t), strict=True):
        np.testing.assert_array_equal(x, y)
    assert back.coordinates == ("a", "b")


def test_limits_from_the_file_and_stated_defaults():
    robot = dhdyn.load("puma560")  # position limits in the file, no velocity limits
    lims = excitation_limits(robot, {"q2": {"acceleration": 0.7}})
    assert lims[0].lower == robot.model.limits["q1"].lower
    assert lims[0].velocity == DEFAULT_VELOCITY["revolute"]
    assert lims[0].acceleration == DEFAULT_ACCELERATION["revolute"]
    assert "file: position" in lims[0].source and "default: velocity" in lims[0].source
    assert lims[1].acceleration == 0.7 and "given: acceleration" in lims[1].source
    with pytest.raises(ValueError, match="unknown coordinates: q9"):
        excitation_limits(robot, {"q9": {"velocity": 1.0}})


def test_optimised_trajectory_keeps_the_limits_and_lowers_the_condition_number():
    robot = dhdyn.load("puma560")
    exc = excitation(robot, period=6.0, harmonics=3, samples=30, starts=2, max_iterations=3)
    assert exc.condition_number <= exc.initial_condition_number * 1.05
    assert np.isfinite(exc.condition_number) and exc.condition_number > 1
    # independent check of the condition number on the same states
    t = np.arange(30) * 6.0 / 30
    W = base_of(robot).regressor(*exc.trajectory.evaluate(t))
    np.testing.assert_allclose(np.linalg.cond(W), exc.condition_number, rtol=1e-6)
    # limits on a grid much finer than the optimiser's, and at rest at t = 0
    q, qd, qdd = exc.trajectory.evaluate(np.linspace(0, 6.0, 3001))
    for k, lim in enumerate(exc.limits):
        margin = 0.5 * POSITION_MARGIN * (lim.upper - lim.lower)
        assert (
            lim.lower + margin - 1e-9 <= q[:, k].min()
            and q[:, k].max() <= lim.upper - margin + 1e-9
        )
        assert np.abs(qd[:, k]).max() <= lim.velocity * (1 + 1e-9)
        assert np.abs(qdd[:, k]).max() <= lim.acceleration * (1 + 1e-9)
    _, qd0, qdd0 = exc.trajectory.evaluate(0.0)
    np.testing.assert_allclose(qd0, 0, atol=1e-9)
    np.testing.assert_allclose(qdd0, 0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"harmonics": 0}, "harmonics must be an integer"),
        ({"samples": 5}, "samples must be an integer"),
        ({"period": -1.0}, "period must be a positive"),
        ({"limits": {"q1": {"velocity": -1}}}, "positive velocity"),
        ({"limits": {"q1": {"speed": 1}}}, "unknown keys speed"),
    ],
)
def test_bad_arguments_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        excitation(dhdyn.load("planar-2r"), **kwargs)


def test_a_trajectory_file_that_is_not_one(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text("period = 1.0\n")
    with pytest.raises(ValueError, match="not an excitation trajectory file"):
        FourierTrajectory.load(path)
