"""Plain robot methods use a cached compiled build automatically (issue: fast single calls)."""

import numpy as np
import pytest

import dhdyn
from dhdyn.robot import _ANNOUNCED

TOL = 1e-10


@pytest.fixture
def auto_backend(monkeypatch, tmp_path):
    monkeypatch.setenv("DHDYN_BACKEND", "auto")
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    _ANNOUNCED.clear()


def test_no_build_means_numpy(auto_backend):
    robot = dhdyn.load("planar-2r")
    robot.inverse_dynamics([0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    assert robot._fast is None


def test_a_compiled_model_is_used_by_later_robots(auto_backend, capsys):
    dhdyn.compile(dhdyn.load("planar-2r"))
    robot = dhdyn.load("planar-2r")  # a new robot, as in a new process: finds the cache
    reference = dhdyn.load("planar-2r")._dynamics  # the NumPy path itself
    rng = np.random.default_rng(7)
    q, qd, qdd = (rng.uniform(-1, 1, 2) for _ in range(3))
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert robot._fast is not None
    assert "compiled build from the cache" in capsys.readouterr().err
    want = reference.inverse_dynamics(q[None], qd[None], qdd[None])[0]
    np.testing.assert_allclose(tau, want, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(
        robot.mass_matrix(q), reference.mass_matrix(q[None])[0], rtol=TOL, atol=TOL
    )
    np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau), qdd, rtol=1e-8, atol=1e-8)
    # the same errors as the NumPy path
    with pytest.raises(ValueError, match="q must have shape"):
        robot.inverse_dynamics([0.1], qd, qdd)
    # a base motion is NumPy-only: it still works
    base = dhdyn.BaseMotion(linear_acceleration=(0.0, 1.0, 0.0))
    assert robot.inverse_dynamics(q, qd, qdd, base=base).shape == (2,)
    # the announcement is made once
    robot2 = dhdyn.load("planar-2r")
    robot2.gravity_torques(q)
    assert "compiled build" not in capsys.readouterr().err


def test_a_build_that_disagrees_is_never_used(auto_backend, monkeypatch):
    dhdyn.compile(dhdyn.load("planar-2r"))
    robot = dhdyn.load("planar-2r")
    from dhdyn.codegen import compiled

    real = compiled.compile_robot

    def stale(robot, **kwargs):  # a cache entry that computes something else
        fast = real(robot, **kwargs)
        fast.inverse_dynamics = lambda q, qd, qdd: np.asarray(q) * 0 + 1.0
        return fast

    monkeypatch.setattr(compiled, "compile_robot", stale)
    assert robot._fast is None


def test_backend_variable_is_checked(monkeypatch):
    monkeypatch.setenv("DHDYN_BACKEND", "gpu")
    with pytest.raises(ValueError, match="DHDYN_BACKEND must be one of auto, numpy"):
        dhdyn.load("polar").gravity_torques([0.1, 0.2])


def test_numpy_backend_keeps_a_compiled_robot_on_numpy(monkeypatch, tmp_path):
    monkeypatch.setenv("DHDYN_BACKEND", "numpy")
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    robot = dhdyn.load("planar-2r")
    dhdyn.compile(robot)
    assert robot._fast is None
