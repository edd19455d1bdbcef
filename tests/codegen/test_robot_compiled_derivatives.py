"""A robot whose build has the derivatives (``robot.compile(functions=("rnea_derivatives",))``)
computes its own ``inverse_dynamics_derivatives``, ``forward_dynamics_derivatives`` and
``linearize`` with it where the build computes what the NumPy path would (no base motion,
sign Coulomb friction), and on the NumPy path elsewhere.

The reference is the NumPy path's dual numbers (:class:`dhdyn.dynamics.derivatives.
DynamicsDerivatives`), which tests/dynamics/test_derivatives.py checks against finite
differences and Pinocchio; that the build was called shows as bit-for-bit equality with the
build's own method.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import robot_file, robot_from_dict, with_random_drives

from dhdyn.codegen import choice
from dhdyn.dynamics import derivatives

FUNCTIONS = ("rnea_derivatives",)


@pytest.fixture
def auto(monkeypatch):
    """The chooser's default (the suite runs on NumPy, tests/conftest.py)."""
    monkeypatch.setenv("DHDYN_BACKEND", "auto")


def _close(got, want):
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * scale)


def _drives_robot(rng):
    """planar-2r with random drives (Coulomb friction), a spring and a dense transmission."""
    return robot_from_dict(with_random_drives(robot_file("planar-2r"), rng))


def test_the_robot_methods_use_the_build(auto, tmp_path, rng):
    robot = _drives_robot(rng)
    fast = robot.compile(functions=FUNCTIONS, cache=tmp_path)
    assert robot.backend.name == "compiled"
    reference = derivatives.DynamicsDerivatives(robot.numeric_dynamics)
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, 5, robot.dof))
    tau, *want = reference.inverse_dynamics(q, qd, qdd)

    got = robot.inverse_dynamics_derivatives(q, qd, qdd)
    for g, own, w in zip(got, fast.rnea_derivatives(q, qd, qdd), want, strict=True):
        assert np.array_equal(g, own)
        _close(g, w)
    one = robot.inverse_dynamics_derivatives(list(q[2]), qd[2], qdd[2])  # a list is a state
    for g, w in zip(one, want, strict=True):
        assert g.shape == (robot.dof, robot.dof)
        _close(g, w[2])

    _, *want_fd = reference.forward_dynamics(q, qd, tau)
    got = robot.forward_dynamics_derivatives(q, qd, tau)
    for g, own, w in zip(got, fast.forward_dynamics_derivatives(q, qd, tau), want_fd, strict=True):
        assert np.array_equal(g, own)
        _close(g, w)

    # in actuator space: the same change of variables as the NumPy path's
    A = robot.coordinates_from_actuators
    A_inv = np.linalg.inv(A)
    got = robot.inverse_dynamics_derivatives(q, qd, qdd, space="actuators")
    for g, w in zip(got, want, strict=True):
        _close(g, A.T @ w @ A)
    got = robot.forward_dynamics_derivatives(q, qd, tau, space="actuators")
    for g, w, right in zip(got, want_fd, (A, A, A_inv.T), strict=True):
        _close(g, A_inv @ w @ right)

    # linearize with the build's sign Coulomb friction
    Ac, Bc = robot.linearize(q[0], qd[0], tau[0], coulomb="sign")
    Aw, Bw = derivatives.state_space(*(w[0] for w in want_fd))
    _close(Ac, Aw)
    _close(Bc, Bw)


def test_the_numpy_path_where_the_build_differs(auto, tmp_path, rng):
    """A base motion, and smooth Coulomb friction on a model that has Coulomb friction."""
    import dhdyn

    robot = _drives_robot(rng)
    robot.compile(functions=FUNCTIONS, cache=tmp_path)
    reference = derivatives.DynamicsDerivatives(robot.numeric_dynamics)
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, 4, robot.dof))
    _, *want = reference.inverse_dynamics(q, qd, qdd, coulomb="smooth")
    got = robot.inverse_dynamics_derivatives(q, qd, qdd, coulomb="smooth")
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
    base = tuple(rng.uniform(-1.0, 1.0, 3) for _ in range(3))
    _, *want = reference.inverse_dynamics(q, qd, qdd, *base)
    got = robot.inverse_dynamics_derivatives(q, qd, qdd, base=dhdyn.BaseMotion(*base))
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
    with pytest.raises(ValueError, match="coulomb must be one of"):
        robot.inverse_dynamics_derivatives(q, qd, qdd, coulomb="tanh")


def test_smooth_coulomb_without_coulomb_friction_uses_the_build(auto, tmp_path, rng):
    robot = robot_from_dict(robot_file("planar-2r"))  # no drives: the two shapes agree
    fast = robot.compile(functions=FUNCTIONS, cache=tmp_path)
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, robot.dof))
    got = robot.inverse_dynamics_derivatives(q, qd, qdd, coulomb="smooth")
    for g, own in zip(got, fast.rnea_derivatives(q, qd, qdd), strict=True):
        assert np.array_equal(g, own)


def test_on_numpy_compile_changes_nothing(monkeypatch, tmp_path, rng):
    monkeypatch.setenv("DHDYN_BACKEND", "numpy")
    robot = robot_from_dict(robot_file("planar-2r"))
    robot.compile(functions=FUNCTIONS, cache=tmp_path)
    assert robot.backend.name == "numpy"
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, 3, robot.dof))
    _, *want = derivatives.DynamicsDerivatives(robot.numeric_dynamics).inverse_dynamics(q, qd, qdd)
    for g, w in zip(robot.inverse_dynamics_derivatives(q, qd, qdd), want, strict=True):
        assert np.array_equal(g, w)


def test_a_background_build_never_replaces_an_explicit_one():
    """A background build has the default functions: installing it over the build of
    ``robot.compile(functions=...)`` would drop the derivatives."""
    explicit, background = object(), object()
    in_use = choice.InUse()
    in_use.use(explicit, choice.Choice("compiled", choice.EXPLICIT), explicit=True)
    choice._install(
        in_use, background, choice.Choice("compiled", "background"), pending=False, done=None
    )
    assert in_use.fast is explicit
    chosen = choice.InUse(None, choice.Choice("numpy", "no build yet"))
    choice._install(
        chosen, background, choice.Choice("compiled", "background"), pending=False, done=None
    )
    assert chosen.fast is background


def test_spot_check_of_the_derivatives_finds_a_wrong_build(tmp_path, rng):
    """The check :meth:`Robot.compile` runs before the robot uses a build's derivatives."""
    robot = robot_from_dict(robot_file("planar-2r"))
    fast = robot.compile(functions=FUNCTIONS, cache=tmp_path)
    assert choice.spot_check_derivatives(robot, fast) is None

    class Wrong:
        def rnea_derivatives(self, q, qd, qdd):
            dq, dqd, B = fast.rnea_derivatives(q, qd, qdd)
            return dq, dqd, 1.001 * B

    assert choice.spot_check_derivatives(robot, Wrong()) == (
        "its rnea_derivatives disagrees with the NumPy path"
    )
    assert choice.spot_check_derivatives(robot, object()) is None  # no derivatives: nothing
