"""The compiled fast path against the NumPy path, and the build cache under stress."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import compiled, generate
from dhdyn.codegen.common import prefix_from_name
from dhdyn.codegen.compiled import Sources, compile_robot
from dhdyn.errors import DhdynError

# Generated C and the NumPy recursion differ only in the order of floating-point operations.
RTOL = 1e-10
N_BATCH = 7


@pytest.fixture(scope="session")
def cache_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("dhdyn-cache")


_COMPILED: dict[str, compiled.CompiledRobot] = {}


@pytest.fixture(params=dhdyn.shipped_models())
def fast(request, cache_root) -> compiled.CompiledRobot:
    """One compiled robot per shipped model and session (constants filled in by the wrapper;
    the default mode, constants folded into the C, is checked on polar below)."""
    name = request.param
    if name not in _COMPILED:
        # the session's derivation (constants as struct fields), shared with the generator's tests
        from codegen_support import collected

        robot = dhdyn.load(name)
        prefix = prefix_from_name(name)
        files = generate(robot, "c", model=collected(name))
        sources = Sources(prefix=prefix, header=f"{prefix}.h", files=files)
        _COMPILED[name] = compile_robot(robot, cache=cache_root, sources=sources)
    return _COMPILED[name]


def states(robot, rng, n=None):
    shape = (robot.dof,) if n is None else (n, robot.dof)
    return [rng.uniform(-1.5, 1.5, shape) for _ in range(3)]


def assert_close(actual, expected):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale)


CALLS = {
    "inverse_dynamics": lambda r, q, qd, qdd: r.inverse_dynamics(q, qd, qdd),
    "mass_matrix": lambda r, q, qd, qdd: r.mass_matrix(q),
    "coriolis_matrix": lambda r, q, qd, qdd: r.coriolis_matrix(q, qd),
    "velocity_torques": lambda r, q, qd, qdd: r.velocity_torques(q, qd),
    "gravity_torques": lambda r, q, qd, qdd: r.gravity_torques(q),
    "forward_kinematics": lambda r, q, qd, qdd: r.forward_kinematics(q),
    "jacobian": lambda r, q, qd, qdd: r.jacobian(q),
    "forward_dynamics": lambda r, q, qd, tau: r.forward_dynamics(q, qd, tau),
}


@pytest.mark.parametrize("method", CALLS)
def test_single_state_matches_numpy(fast, method, rng):
    call = CALLS[method]
    from oracles.models import moves_mass  # here: subprocesses import this module alone

    if method == "forward_dynamics" and not moves_mass(fast.robot):
        args = states(fast.robot, rng)
        for robot in (fast.robot, fast):  # B singular: both refuse
            with pytest.raises(DhdynError, match="not positive definite"):
                call(robot, *args)
        return
    for _ in range(3):
        args = states(fast.robot, rng)
        expected = call(fast.robot, *args)
        actual = call(fast, *args)
        assert actual.shape == expected.shape
        assert_close(actual, expected)


@pytest.mark.parametrize("method", CALLS)
def test_batch_matches_numpy(fast, method, rng):
    call = CALLS[method]
    args = states(fast.robot, rng, N_BATCH)
    from oracles.models import moves_mass  # here: subprocesses import this module alone

    if method == "forward_dynamics" and not moves_mass(fast.robot):
        for robot in (fast.robot, fast):
            with pytest.raises(DhdynError, match="not positive definite"):
                call(robot, *args)
        return
    expected = call(fast.robot, *args)
    actual = call(fast, *args)
    assert actual.shape == expected.shape
    assert_close(actual, expected)


def test_lists_transposed_and_int_inputs_agree(fast, rng):
    q, qd, qdd = states(fast.robot, rng)
    expected = fast.robot.inverse_dynamics(q, qd, qdd)
    assert_close(fast.inverse_dynamics(list(q), tuple(qd), list(qdd)), expected)
    assert_close(fast.inverse_dynamics(q=q, qd=qd, qdd=qdd), expected)
    batch = np.asfortranarray(np.tile(q, (4, 1)))  # not C-contiguous
    assert_close(fast.inverse_dynamics(batch, qd, qdd), np.tile(expected, (4, 1)))
    ones = np.ones(fast.dof, dtype=int)
    assert_close(fast.gravity_torques(ones), fast.robot.gravity_torques(ones.astype(float)))


def test_constants_and_gravity_are_the_robots(fast):
    params = fast.params()
    assert params.pop("gravity") == pytest.approx(fast.robot.gravity)
    assert params == pytest.approx(fast.robot.constants)


@pytest.fixture
def polar_fast(cache_root):
    return compile_robot(dhdyn.load("polar"), cache=cache_root)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0.1, 0.2, 0.3], [0, 0], [0, 0]), r"q must have shape \(2,\) or \(N, 2\)"),
        (([0.1, 0.2], [0, np.nan], [0, 0]), r"qd contains NaN or inf"),
        (([0.1, 0.2], [0, 0], "fast"), r"qdd must be an array of numbers"),
        ((np.zeros((3, 2)), np.zeros((4, 2)), [0, 0]), r"batch sizes differ"),
    ],
)
def test_bad_inputs_are_rejected_like_the_numpy_path(polar_fast, args, match):
    with pytest.raises(ValueError, match=match):
        polar_fast.inverse_dynamics(*args)
    with pytest.raises(ValueError, match=match):
        polar_fast.robot.inverse_dynamics(*args)


def test_arguments_the_compiled_path_does_not_have(polar_fast):
    with pytest.raises(ValueError, match="compiled inverse_dynamics has no 'base' argument"):
        polar_fast.inverse_dynamics([0, 0], [0, 0], [0, 0], base=dhdyn.BaseMotion())
    with pytest.raises(ValueError, match="compiled jacobian has no 'frame' argument"):
        polar_fast.jacobian([0, 0], frame=0)
    with pytest.raises(TypeError, match="missing argument"):
        polar_fast.inverse_dynamics([0, 0], [0, 0])


def test_singular_mass_matrix_is_an_error(cache_root):
    # polar with a massless, inertia-free second link: B[1, 1] = m2 = 0
    robot = dhdyn.load("polar", constants={"m2": 0.0})
    fast = compile_robot(robot, cache=cache_root)
    with pytest.raises(dhdyn.DhdynError, match="not positive definite"):
        robot.forward_dynamics([0.1, 0.2], [0, 0], [0, 0])
    with pytest.raises(dhdyn.DhdynError, match="not positive definite at this state"):
        fast.forward_dynamics([0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(dhdyn.DhdynError, match=r"batch index 0"):
        fast.forward_dynamics(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))


def test_no_compiler_raises_and_numpy_path_stays(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "dhdyn-no-such-compiler")
    robot = dhdyn.load("polar")
    with pytest.raises(dhdyn.CompilerError, match="no C compiler found.*dhdyn-no-such-compiler"):
        dhdyn.compile(robot, cache=tmp_path)
    with pytest.raises(dhdyn.CompilerError, match="no C compiler found"):
        robot.compile(cache=tmp_path)
    assert robot.inverse_dynamics([0.1, 0.2], [0, 0], [0, 0]).shape == (2,)


def test_build_failure_names_the_model(tmp_path):
    broken = Sources(prefix="polar", header="polar.h", files={"polar.h": "#error broken\n"})
    with pytest.raises(dhdyn.CompilerError, match="building the compiled module of 'polar' failed"):
        compile_robot(dhdyn.load("polar"), cache=tmp_path, sources=broken)


def test_not_a_robot_is_an_error():
    with pytest.raises(ValueError, match="dhdyn.compile takes a dhdyn.Robot"):
        compile_robot("polar")


def test_symbolic_constants_mode_computes_the_same(cache_root, rng):
    robot = dhdyn.load("polar", constants={"m2": 1.3}, gravity=(0.5, -9.0, 0.0))
    fast = compile_robot(robot, cache=cache_root, constants="symbolic")
    q, qd, qdd = states(robot, rng, N_BATCH)
    assert_close(fast.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd))
    with pytest.raises(ValueError, match="constants must be 'numeric' or 'symbolic'"):
        compile_robot(robot, cache=cache_root, constants="baked")


# --- the cache, across processes ------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {tests!r})
    import dhdyn
    from test_compiled import compile_polar
    fast = compile_polar({cache!r})
    print(json.dumps({{"built": fast.build.built, "tau": list(fast.gravity_torques([0.3, 0.2]))}}))
    """
)


def compile_polar(cache: str):
    """Compile polar into ``cache`` (also run in child processes)."""
    return compile_robot(dhdyn.load("polar"), cache=cache)


def run_child(cache: Path) -> dict:
    code = CHILD.format(tests=str(Path(__file__).parent), cache=str(cache))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _entry_library(cache: Path) -> Path:
    (entry,) = [p for p in cache.iterdir() if p.is_dir() and (p / "manifest.json").exists()]
    return entry / json.loads((entry / "manifest.json").read_text())["library"]


def test_truncated_entry_is_detected_and_rebuilt(tmp_path):
    expected = dhdyn.load("polar").gravity_torques([0.3, 0.2])
    # built in another process: truncating a library this process has mapped would crash it
    assert run_child(tmp_path)["built"]
    library = _entry_library(tmp_path)
    size = library.stat().st_size
    with open(library, "r+b") as handle:  # a build cut short
        handle.truncate(size // 2)
    assert compiled._valid_entry(library.parent) is None
    child = run_child(tmp_path)
    assert child["built"]
    assert library.stat().st_size == size
    assert compiled._valid_entry(library.parent) == library
    np.testing.assert_allclose(child["tau"], expected, rtol=RTOL)


def _compile_in_child(cache: str) -> tuple[bool, list[float]]:
    fast = compile_polar(cache)
    return fast.build.built, list(fast.gravity_torques([0.3, 0.2]))


def test_two_processes_compiling_at_once(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(_compile_in_child, [str(tmp_path)] * 2)
    expected = dhdyn.load("polar").gravity_torques([0.3, 0.2])
    assert sorted(built for built, _ in results) == [False, True]  # the lock let one build
    for _, tau in results:
        np.testing.assert_allclose(tau, expected, rtol=RTOL)
    library = _entry_library(tmp_path)
    assert compiled._valid_entry(library.parent) == library
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".build-")]
    # a third process (this one) finds the entry and builds nothing
    assert not compile_polar(str(tmp_path)).build.built


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "here"))
    assert compiled.cache_dir() == tmp_path / "here"
    monkeypatch.delenv("DHDYN_CACHE_DIR")
    assert compiled.cache_dir() == Path.home() / ".cache" / "dhdyn"
    assert os.fspath(compiled.cache_dir()).endswith(os.path.join(".cache", "dhdyn"))


def test_large_batches_split_over_threads_agree(monkeypatch, fast, rng):
    """A batch above PARALLEL_MIN_STATES runs as slices on a thread pool: same numbers."""
    n = 2 * compiled.PARALLEL_MIN_STATES + 17
    q, qd, qdd = states(fast.robot, rng, n)
    monkeypatch.setenv("DHDYN_THREADS", "1")
    serial = fast.inverse_dynamics(q, qd, qdd)
    monkeypatch.setenv("DHDYN_THREADS", "3")
    threaded = fast.inverse_dynamics(q, qd, qdd)
    np.testing.assert_array_equal(threaded, serial)  # the same C, state by state
    assert_close(threaded[::997], fast.robot.inverse_dynamics(q[::997], qd[::997], qdd[::997]))


def test_singular_state_in_a_later_slice_is_named(monkeypatch, cache_root, rng):
    """planar-2r with all mass at the tip of link 2: B is singular exactly when q2 = 0."""
    robot = dhdyn.load("planar-2r", constants={"m1": 0.0, "I2zz": 0.0})
    fast = compile_robot(robot, cache=cache_root)
    n = 3 * compiled.PARALLEL_MIN_STATES
    q = rng.uniform(0.3, 1.0, (n, 2))
    q[n - 5, 1] = 0.0
    monkeypatch.setenv("DHDYN_THREADS", "2")
    with pytest.raises(dhdyn.DhdynError, match=rf"batch index {n - 5}\)"):
        fast.forward_dynamics(q, np.zeros((n, 2)), np.zeros((n, 2)))


@pytest.mark.parametrize(("value", "match"), [("two", "a whole number"), ("0", "at least 1")])
def test_bad_thread_count(monkeypatch, value, match):
    monkeypatch.setenv("DHDYN_THREADS", value)
    with pytest.raises(ValueError, match=f"DHDYN_THREADS must be {match}"):
        compiled.batch_threads()


def test_the_cpu_target_is_part_of_the_cache_key(monkeypatch, tmp_path):
    """A build for this CPU (-march=native) is never found by a process that builds for the
    compiler's default target (DHDYN_NATIVE=0), as it would not be on another CPU."""
    robot = dhdyn.load("planar-2r")
    native = compile_robot(robot, cache=tmp_path)
    assert compiled.target_flags(compiled.find_compiler())[1].startswith(("native ", "generic"))
    monkeypatch.setenv("DHDYN_NATIVE", "0")
    compiled.target_flags.cache_clear()
    try:
        assert compiled.target_flags(compiled.find_compiler()) == ((), "generic")
        generic = compile_robot(robot, cache=tmp_path)
        assert generic.build.built and generic.build.key != native.build.key
        assert len(list((tmp_path / "index").iterdir())) == 2
        q = np.array([[0.3, -0.2]] * 5)
        np.testing.assert_allclose(generic.mass_matrix(q), native.mass_matrix(q), rtol=1e-14)
    finally:
        compiled.target_flags.cache_clear()


def test_the_compiler_flags_are_part_of_the_cache_key(monkeypatch, tmp_path):
    """Other optimisation flags never load a build made with the old ones: the index's
    fingerprint and the entry's key both hold them (the sources are the same)."""
    robot = dhdyn.load("planar-2r")
    first = compile_robot(robot, cache=tmp_path)
    monkeypatch.setattr(compiled, "optimisation_level", lambda path: ("-O3",))
    assert compiled.compile_flags(compiled.find_compiler())[0] == "-O3"
    other = compile_robot(robot, cache=tmp_path)
    assert other.build.built and other.build.key != first.build.key
    assert len(list((tmp_path / "index").iterdir())) == 2
    q = np.array([[0.3, -0.2]] * 5)
    np.testing.assert_allclose(other.mass_matrix(q), first.mass_matrix(q), rtol=1e-14)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_gcc_builds_at_o1_with_the_loop_vectoriser_and_other_compilers_at_o2(tmp_path):
    gcc = shutil.which("gcc")
    assert compiled.optimisation_level(gcc) == compiled.OPT_LEVEL
    assert compiled.compile_flags(gcc)[:4] == (
        "-O1", "-ftree-loop-vectorize", "-ftree-slp-vectorize", "-fipa-cp"
    )  # fmt: skip
    fake = tmp_path / "cc"  # a compiler that is not gcc: it defines __clang__
    fake.write_text(f'#!/bin/sh\nexec {gcc} -D__clang__=1 "$@"\n')
    fake.chmod(0o755)
    assert compiled.optimisation_level(str(fake)) == compiled.OPT_LEVEL_FALLBACK == ("-O2",)
