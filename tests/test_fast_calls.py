"""Plain robot methods choose their path by themselves (issues 19 and 21): one chooser
(:mod:`dhdyn.codegen.choice`), reported through logging and ``robot.backend``; a compiled build
in the cache is used from the first call, and without one a background build starts while the
NumPy path answers."""

import logging
import shutil

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import choice, compiled

TOL = 1e-10
WAIT = 600  # s: a background build of planar-2r takes seconds; the bound only stops a hang


@pytest.fixture
def auto_backend(monkeypatch, tmp_path):
    monkeypatch.setenv("DHDYN_BACKEND", "auto")
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    yield tmp_path / "cache"
    choice.forget_background_builds()


def _reference(name="planar-2r"):
    robot = dhdyn.load(name)
    return robot.numeric_dynamics  # the NumPy path itself


def _state(dof, seed=7):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, dof) for _ in range(3)]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_a_compiled_model_is_used_by_later_robots(auto_backend, caplog):
    dhdyn.compile(dhdyn.load("planar-2r"))
    robot = dhdyn.load("planar-2r")  # a new robot, as in a new process: finds the cache
    reference = _reference()
    q, qd, qdd = _state(2)
    with caplog.at_level(logging.INFO, logger="dhdyn"):
        tau = robot.inverse_dynamics(q, qd, qdd)
    assert robot.backend.name == "compiled" and not robot.backend.pending
    assert "from the cache" in robot.backend.reason
    assert robot.backend.build.path.parent == auto_backend
    assert any("compiled build from the cache" in r.getMessage() for r in caplog.records)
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


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_the_first_robot_of_a_cached_model_records_its_build(auto_backend):
    """The first robot of a model in a process, with the build in the cache: its first
    ``robot.backend`` is the build (it used to be a KeyError: the chooser returned the build
    without recording it, and the first call went to NumPy)."""
    dhdyn.compile(dhdyn.load("planar-2r"))  # fills the cache; starts no background build
    robot = dhdyn.load("planar-2r")
    first = robot.backend
    assert first.name == "compiled" and "from the cache" in first.reason, first
    assert robot.backend is first  # kept, not chosen again


def test_without_a_build_the_background_makes_one(auto_backend, caplog):
    """First call: NumPy answers and a build starts; then straight-line Python, then (with a
    compiler) the compiled build, each equal to the NumPy path; the cache keeps it."""
    robot = dhdyn.load("planar-2r")
    reference = _reference()
    q, qd, qdd = _state(2)
    want = reference.inverse_dynamics(q[None], qd[None], qdd[None])[0]
    with caplog.at_level(logging.INFO, logger="dhdyn"):
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), want, rtol=TOL, atol=TOL)
        first = robot.backend
        assert first.name == "numpy" and first.pending
        assert "background" in first.reason
        assert first.wait(WAIT)
    final = robot.backend
    assert not final.pending
    expected = "compiled" if shutil.which("gcc") else "python"
    assert final.name == expected, final
    messages = " | ".join(r.getMessage() for r in caplog.records)
    assert "straight-line Python" in messages
    assert robot._fast is not None
    np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), want, rtol=TOL, atol=TOL)
    # a second robot of the model shares the build: no second build starts
    other = dhdyn.load("planar-2r")
    assert other.backend.name == expected and not other.backend.pending
    if expected == "compiled":
        assert compiled.compile_robot(robot, build=False) is not None  # it is in the cache


def test_straight_line_python_without_a_compiler(auto_backend, monkeypatch):
    """No C compiler on the PATH: the background build gives the straight-line Python, which
    agrees with NumPy on single states and hands batches, odd inputs and errors to NumPy."""
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("CC", raising=False)
    robot = dhdyn.load("puma560")
    robot.gravity_torques(np.zeros(6))
    assert robot.backend.wait(WAIT)
    assert robot.backend.name == "python", robot.backend
    reference = _reference("puma560")
    for seed in range(5):
        q, qd, qdd = _state(6, seed)
        tau = reference.inverse_dynamics(q[None], qd[None], qdd[None])[0]
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), tau, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(robot.inverse_dynamics(list(q), list(qd), list(qdd)), tau,
                                   rtol=TOL, atol=TOL)  # fmt: skip
        B = reference.mass_matrix(q[None])[0]
        np.testing.assert_allclose(robot.mass_matrix(q), B, rtol=TOL, atol=TOL)
        C = reference.coriolis_matrix(q[None], qd[None])[0]
        np.testing.assert_allclose(robot.coriolis_matrix(q, qd), C, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(robot.velocity_torques(q, qd), C @ qd, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau), qdd, rtol=1e-8, atol=1e-8)
    batch = np.random.default_rng(3).uniform(-1, 1, (4, 6))
    want = reference.inverse_dynamics(batch, batch, batch)
    np.testing.assert_allclose(robot.inverse_dynamics(batch, batch, batch), want, rtol=TOL)
    with pytest.raises(ValueError, match="q must have shape"):
        robot.inverse_dynamics([0.1], q, q)
    with pytest.raises(ValueError, match="NaN or inf"):
        robot.inverse_dynamics([np.nan] * 6, q, q)
    assert robot.inverse_dynamics([0, 0, 0, 0, 0, 0], q, q).shape == (6,)  # ints: NumPy path


def test_a_build_that_disagrees_is_never_used(auto_backend, monkeypatch, caplog):
    dhdyn.compile(dhdyn.load("planar-2r"))
    robot = dhdyn.load("planar-2r")
    real = compiled.compile_robot

    def stale(robot, **kwargs):  # a cache entry that computes something else
        fast = real(robot, **kwargs)
        fast.inverse_dynamics = lambda q, qd, qdd: np.asarray(q) * 0 + 1.0
        return fast

    monkeypatch.setattr(compiled, "compile_robot", stale)
    with caplog.at_level(logging.WARNING, logger="dhdyn"):
        assert robot._fast is None
    assert robot.backend.name == "numpy"
    assert "inverse_dynamics disagrees with the NumPy path" in robot.backend.reason
    assert any("disagrees" in r.getMessage() for r in caplog.records)


def test_background_builds_of_several_models_run_one_at_a_time(auto_backend, monkeypatch):
    """Three models used at once start three background builds; their build processes run
    one after the other (choice.BUILDS_AT_ONCE), each model on NumPy until its own is over."""
    import threading
    import time

    running, most, ran = [0], [0], []
    lock = threading.Lock()

    def worker(robot, job, cache, t0):  # stands in for the build process
        with lock:
            running[0] += 1
            most[0] = max(most[0], running[0])
        time.sleep(0.2)
        with lock:
            running[0] -= 1
            ran.append(robot.name)
        return choice.Choice("numpy", "a stand-in build")

    monkeypatch.setattr(choice, "_run_worker", worker)
    robots = [dhdyn.load(name) for name in ("planar-2r", "polar", "puma560")]
    for robot in robots:
        robot.gravity_torques(np.zeros(robot.dof))
        assert robot.backend.name == "numpy"
    for robot in robots:
        assert robot.backend.wait(WAIT)
        assert robot.backend.reason == "a stand-in build", robot.backend
    assert sorted(ran) == sorted(robot.name for robot in robots)
    assert most[0] == choice.BUILDS_AT_ONCE == 1


def test_spot_check_finds_each_wrong_method():
    robot = dhdyn.load("planar-2r")

    class Wrong:
        def __init__(self, name):
            setattr(self, name, lambda *a: np.asarray(getattr(robot, name)(*a)) * 1.001)

    for name in choice.DYNAMICS:
        assert name in choice.spot_check(robot, Wrong(name))
    assert choice.spot_check(robot, robot) is None


def test_backend_variable_is_checked(monkeypatch):
    monkeypatch.setenv("DHDYN_BACKEND", "gpu")
    with pytest.raises(ValueError, match="DHDYN_BACKEND must be one of auto, numpy, compiled"):
        dhdyn.load("polar").gravity_torques([0.1, 0.2])


def test_numpy_backend_keeps_a_compiled_robot_on_numpy(monkeypatch, tmp_path):
    monkeypatch.setenv("DHDYN_BACKEND", "numpy")
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    robot = dhdyn.load("planar-2r")
    dhdyn.compile(robot)
    assert robot._fast is None
    assert robot.backend.name == "numpy" and "DHDYN_BACKEND=numpy" in robot.backend.reason


def test_one_name_set_everywhere():
    from dhdyn.simulation import integrate

    assert integrate.BACKENDS is choice.BACKENDS
    assert choice.backend_from(None) in choice.BACKENDS
    with pytest.raises(ValueError, match="backend must be one of auto, numpy, compiled"):
        choice.backend_from("fast")
