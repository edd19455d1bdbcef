"""The regressor in generated Python, MATLAB/Octave and compiled C, against robot.regressor."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import collect, generate
from dhdyn.codegen.compiled import compile_robot

TOL = 1e-10
OCTAVE = shutil.which("octave")


def _states(robot, n=5, seed=3):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.5, 1.5, size=(3, n, robot.dof))


def _load_module(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["polar", "davinci-xi", "puma560-drives"])
def test_python_regressor(name, tmp_path):
    """Rigid, coupled, and with drives (friction's sign(md) printed for NumPy)."""
    robot = dhdyn.load(name)
    files = generate(robot, "python", functions=("regressor",))
    assert len(files) == 1
    ((file_name, text),) = files.items()
    (tmp_path / file_name).write_text(text)
    module = _load_module(tmp_path / file_name)
    q, qd, qdd = _states(robot)
    n, dof, p = q.shape[0], robot.dof, len(robot.parameters)
    got = np.asarray(module.regressor(q, qd, qdd)).reshape(n * dof, p)
    np.testing.assert_allclose(got, robot.regressor(q, qd, qdd), atol=TOL)
    single = np.asarray(module.regressor(q[0], qd[0], qdd[0])).reshape(dof, p)
    np.testing.assert_allclose(single, robot.regressor(q[0], qd[0], qdd[0]), atol=TOL)


def test_unknown_function_is_refused():
    with pytest.raises(ValueError, match="unknown function"):
        collect(dhdyn.load("polar"), functions=("regresor",))
    with pytest.raises(ValueError, match="unknown compiled function"):
        compile_robot(dhdyn.load("polar"), functions=("mass",))


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_octave_regressor(tmp_path):
    robot = dhdyn.load("polar")
    for file_name, text in generate(robot, "matlab", functions=("regressor",)).items():
        (tmp_path / file_name).write_text(text)
    q, qd, qdd = (s[0] for s in _states(robot))

    def vector(x):
        return "[" + "; ".join(repr(float(v)) for v in x) + "]"

    script = (
        "p = polar_default_params();\n"
        f"Y = polar_regressor({vector(q)}, {vector(qd)}, {vector(qdd)}, p);\n"
        "Y = Y.';\n"
        "dlmwrite('Y.txt', Y(:).', 'precision', '%.17g');\n"
    )
    (tmp_path / "run_regressor.m").write_text(script)
    result = subprocess.run(
        [OCTAVE, "--no-gui", "--quiet", "--norc", "run_regressor.m"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr + result.stdout
    got = np.loadtxt(tmp_path / "Y.txt", delimiter=",")
    np.testing.assert_allclose(got, robot.regressor(q, qd, qdd).reshape(-1), atol=TOL)


def test_compiled_regressor(tmp_path):
    robot = dhdyn.load("polar")
    fast = compile_robot(robot, cache=tmp_path, functions=("regressor",))
    q, qd, qdd = _states(robot)
    np.testing.assert_allclose(fast.regressor(q, qd, qdd), robot.regressor(q, qd, qdd), atol=TOL)
    np.testing.assert_allclose(
        fast.regressor(q[0], qd[0], qdd[0]), robot.regressor(q[0], qd[0], qdd[0]), atol=TOL
    )
    np.testing.assert_allclose(
        fast.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd), atol=TOL
    )
    with pytest.raises(ValueError, match=r"qdd must have shape"):
        fast.regressor(q[0], qd[0], qdd[0, :1])
    # without the option the standard methods only (and the same build as before)
    assert not hasattr(compile_robot(robot, cache=tmp_path), "regressor")


def test_cli_extra_regressor(tmp_path, capsys):
    from dhdyn.cli.main import main

    assert (
        main(["codegen", "polar", "--lang", "python", "-o", str(tmp_path), "--extra", "regressor"])
        == 0
    )
    assert "regressor" in capsys.readouterr().out
    module = _load_module(tmp_path / "polar.py")
    robot = dhdyn.load("polar")
    q, qd, qdd = (s[0] for s in _states(robot))
    got = np.asarray(module.regressor(q, qd, qdd)).reshape(robot.dof, -1)
    np.testing.assert_allclose(got, robot.regressor(q, qd, qdd), atol=TOL)
