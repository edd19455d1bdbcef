"""One answer for a coordinate's kind, its limits and where it is sampled: the model's, read by
the facade, IK, the RCM checks, `dhdyn check`'s sweep and the simulator."""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.kinematics.ik import Bounds
from dhdyn.model.robot_model import DEFAULT_RANGES

UNLIMITED = """
name = "unlimited"
coordinates = ["t1", "d2", "t3"]

[limits.t3]
position = [-0.5, 1.25]
effort = 7.0

[[joints]]
type = "revolute"
theta = "t1"
d = 0
a = 0
alpha = 0
mass = 1.0

[[joints]]
type = "prismatic"
theta = 0
d = "d2"
a = 0
alpha = "pi/2"
mass = 1.0

[[joints]]
type = "revolute"
theta = "t3"
d = 0
a = 0.2
alpha = 0
mass = 1.0
"""


def test_kinds_and_ranges_of_a_file_without_limits(tmp_path):
    path = tmp_path / "unlimited.toml"
    path.write_text(UNLIMITED, encoding="utf-8")
    robot = dhdyn.load(path)
    assert robot.model.coordinate_kinds == ("revolute", "prismatic", "revolute")
    lower, upper = robot.model.sampling_range
    np.testing.assert_array_equal(lower, [-np.pi, DEFAULT_RANGES["prismatic"][0], -0.5])
    np.testing.assert_array_equal(upper, [np.pi, DEFAULT_RANGES["prismatic"][1], 1.25])
    limits = robot.limits
    np.testing.assert_array_equal(limits.lower, [-np.inf, -np.inf, -0.5])
    np.testing.assert_array_equal(limits.effort, [np.inf, np.inf, 7.0])
    with pytest.raises(ValueError, match="read-only"):
        limits.lower[0] = 0.0  # shared by every caller: nobody can change it for the others
    q = robot.random_configuration(4000, seed=1)
    assert np.all(q >= lower) and np.all(q <= upper)
    # drawn over the whole range, not a part of it
    assert np.all(q.min(axis=0) < lower + 0.01 * (upper - lower))
    assert np.all(q.max(axis=0) > upper - 0.01 * (upper - lower))


@pytest.mark.parametrize("name", dhdyn.shipped_models())
def test_every_sampler_draws_from_the_models_range(name):
    robot = dhdyn.load(name)
    lower, upper = robot.model.sampling_range
    bounds = Bounds.of(robot)
    np.testing.assert_array_equal(bounds.sample_lower, lower)
    np.testing.assert_array_equal(bounds.sample_upper, upper)
    np.testing.assert_array_equal(bounds.lower, robot.limits.lower)
    q = robot.random_configuration(500, seed=np.random.default_rng(0))
    assert np.all(q >= lower) and np.all(q <= upper)
    # the kind is the one of the rows a coordinate drives (a prismatic row makes it a length)
    J = robot.model.coupling.J
    for k, kind in enumerate(robot.model.coordinate_kinds):
        rows = [j.type.value for i, j in enumerate(robot.joints) if J[i, k] != 0]
        assert kind == ("prismatic" if "prismatic" in rows else "revolute")
