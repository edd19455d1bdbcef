"""Numeric inputs (issue 9, class 9): complex, text and oversized entries are one ValueError;
empty batches give empty results; the NumPy and compiled paths agree on all of it."""

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import CompilerError

METHODS = [
    ("inverse_dynamics", 3, (None,)),
    ("mass_matrix", 1, (None, None)),
    ("coriolis_matrix", 2, (None, None)),
    ("velocity_torques", 2, (None,)),
    ("gravity_torques", 1, (None,)),
    ("forward_dynamics", 3, (None,)),
    ("forward_kinematics", 1, (4, 4)),
    ("jacobian", 1, (6, None)),
]


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("polar")


@pytest.fixture(scope="module")
def paths(robot):
    out = [("numpy", robot)]
    try:
        out.append(("compiled", robot.compile()))
    except CompilerError:  # no C compiler: the NumPy path is still checked
        pass
    return out


def _unaligned(values):
    buf = np.zeros(8 * len(values) + 1, dtype=np.uint8)
    out = np.ndarray(len(values), dtype=np.float64, buffer=bytearray(buf), offset=1)
    out[:] = values
    assert not out.flags.aligned
    return out


@pytest.mark.parametrize(("method", "nargs", "tail"), METHODS)
def test_empty_batch_gives_an_empty_result_on_every_path(paths, robot, method, nargs, tail):
    empty = np.zeros((0, robot.dof))
    shape = (0, *(robot.dof if t is None else t for t in tail))
    for name, obj in paths:
        out = getattr(obj, method)(*[empty] * nargs)
        assert out.shape == shape, (name, method)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (np.array([0.1 + 1e-3j, 0.2]), "q must be real; it has complex entries"),
        ([0.1j, 0.2], "q must be real; it has complex entries"),
        ([10**400, 0.2], "q has a number too large for a float"),
        (["0.1", "0.2"], "q must be an array of numbers"),
        ([[0.1, 0.2], [0.3]], "q must be an array of numbers"),
    ],
)
def test_bad_entries_are_one_value_error_on_every_path(paths, value, message):
    for _name, obj in paths:
        with pytest.raises(ValueError, match=message):
            obj.gravity_torques(value)
        with pytest.raises(ValueError, match=message):
            obj.inverse_dynamics(value, [0.0, 0.0], [0.0, 0.0])


def test_unaligned_and_byteswapped_arrays_are_accepted(paths, robot):
    q = _unaligned([0.3, 0.2])
    batch = np.array([[0.3, 0.2], [0.1, -0.4]], dtype=">f8")
    expected = robot.inverse_dynamics([0.3, 0.2], [0.3, 0.2], [0.3, 0.2])
    for name, obj in paths:
        assert np.allclose(obj.inverse_dynamics(q, q, q), expected, atol=1e-12), name
        want = robot.inverse_dynamics(batch.astype(float), batch.astype(float), batch.astype(float))
        assert np.allclose(obj.inverse_dynamics(batch, batch, batch), want, atol=1e-12), name
        assert np.allclose(obj.mass_matrix(batch[:, ::1]), robot.mass_matrix(batch.astype(float)))


def test_base_motion_refuses_complex(robot):
    base = dhdyn.BaseMotion(angular_velocity=[0, 0, 1j])
    with pytest.raises(ValueError, match="base.angular_velocity must be real"):
        robot.inverse_dynamics([0.1, 0.2], [0, 0], [0, 0], base=base)
