"""The Python/NumPy backend: golden files, and the module run where dhdyn cannot be imported."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from codegen_support import (
    ATOL,
    GOLDEN_MODELS,
    RTOL,
    changed_robot,
    check_golden,
    collected,
    random_states,
    reference,
)

import dhdyn
from dhdyn.codegen import python as python_backend

GOLDEN = Path(__file__).parent / "golden" / "python"

# Runs in a fresh interpreter (python -I: no user site, no PYTHONPATH) with dhdyn blocked, so
# the generated module can only rely on NumPy.
RUNNER = textwrap.dedent(
    """
    import importlib, json, sys
    sys.modules["dhdyn"] = None  # any `import dhdyn` now raises ImportError
    sys.path.insert(0, ".")
    try:
        import dhdyn  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("dhdyn is importable")
    import numpy as np
    module = importlib.import_module(sys.argv[1])
    data = np.load("states.npz")
    params = json.loads(open("params.json").read()) or None
    q, qd, qdd, tau = data["q"], data["qd"], data["qdd"], data["tau"]
    n = q.shape[0]
    calls = {
        "inverse_dynamics": (q, qd, qdd), "mass_matrix": (q,), "coriolis_matrix": (q, qd),
        "velocity_torques": (q, qd), "gravity_torques": (q,), "forward_kinematics": (q,),
        "jacobian": (q,), "forward_dynamics": (q, qd, tau),
    }
    out = {}
    for name, args in calls.items():
        f = getattr(module, name)
        try:
            out[name] = f(*args, params=params).reshape(n, -1)
            out[name + "_single"] = np.array([f(*(a[k] for a in args), params=params)
                                              for k in range(n)]).reshape(n, -1)
        except ValueError:  # a singular mass matrix (a coordinate that moves no mass)
            if name != "forward_dynamics":
                raise
            out["forward_dynamics_refused"] = np.array(1)
    np.savez("out.npz", **out)
    """
)


def run_module(tmp_path: Path, name: str, files, states, params=None) -> dict:
    for file_name, text in files.items():
        (tmp_path / file_name).write_text(text)
    (tmp_path / "runner.py").write_text(RUNNER)
    q, qd, qdd, tau = states
    np.savez(tmp_path / "states.npz", q=q, qd=qd, qdd=qdd, tau=tau)
    import json

    if params and "gravity" in params:
        params = {**params, "gravity": list(params["gravity"])}
    (tmp_path / "params.json").write_text(json.dumps(params or {}))
    module = next(iter(files)).removesuffix(".py")
    result = subprocess.run(
        [sys.executable, "-I", "runner.py", module],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr + result.stdout
    with np.load(tmp_path / "out.npz") as data:
        return dict(data)


@pytest.mark.parametrize("name", GOLDEN_MODELS)
def test_golden(name, update_golden):
    check_golden(python_backend.render(collected(name)), GOLDEN / name, update_golden)


@pytest.mark.parametrize("name", dhdyn.shipped_models())
def test_module_matches_numpy(name, tmp_path):
    robot = dhdyn.load(name)
    states = random_states(robot, seed=21)
    got = run_module(tmp_path, name, python_backend.render(collected(name)), states)
    expected = reference(robot, *states)
    for key, value in expected.items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)
        np.testing.assert_allclose(got[key + "_single"], got[key], rtol=1e-14, atol=1e-14)
    assert ("forward_dynamics" in expected) != ("forward_dynamics_refused" in got)


def test_parameters_change_the_results(tmp_path):
    changed, constants, gravity = changed_robot("davinci-xi")
    states = random_states(changed, seed=22)
    files = python_backend.render(collected("davinci-xi"))
    got = run_module(tmp_path, "davinci-xi", files, states, {**constants, "gravity": gravity})
    for key, value in reference(changed, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


@pytest.fixture(scope="module")
def polar_module(tmp_path_factory):
    """The generated polar module, imported in this process."""
    import importlib.util

    folder = tmp_path_factory.mktemp("polar_module")
    (path := folder / "polar.py").write_text(python_backend.render(collected("polar"))["polar.py"])
    spec = importlib.util.spec_from_file_location("generated_polar", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_module_rejects_unknown_parameters(polar_module):
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['mass2'\]"):
        polar_module.mass_matrix([0.1, 0.2], params={"mass2": 1.0})


def test_module_rejects_wrong_shapes(polar_module):
    with pytest.raises(
        ValueError, match=r"qd must have shape \(2,\) or \(N, 2\); got shape \(3,\)"
    ):
        polar_module.velocity_torques([0.1, 0.2], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="batch sizes differ"):
        polar_module.velocity_torques(np.zeros((3, 2)), np.zeros((4, 2)))


def test_module_forward_dynamics_rejects_a_singular_mass_matrix(polar_module):
    with pytest.raises(ValueError, match="not positive definite"):
        polar_module.forward_dynamics([0.1, 0.2], [0.0, 0.0], [1.0, 1.0], params={"m2": 0.0})


def test_module_defaults_are_the_model_file(polar_module):
    robot = dhdyn.load("polar")
    assert polar_module.DEFAULT_PARAMS == {**robot.constants, "gravity": robot.gravity}
    assert polar_module.COORDINATES == robot.coordinates


def test_numeric_constants_with_a_coupled_row(tmp_path):
    """A coupled row (theta = -q1 - 0.3) takes the substitute-after-CSE path; same numbers."""
    text = (Path(dhdyn.__file__).parent / "models" / "polar.toml").read_text()
    text = text.replace('theta = "theta1"', 'theta = "-theta1 - 0.3"')
    path = tmp_path / "coupled-polar.toml"
    path.write_text(text.replace('name = "polar"', 'name = "coupled-polar"'))
    robot = dhdyn.load(path)
    from dhdyn.codegen.common import _distribution_safe

    assert not _distribution_safe(robot.model)
    cmodel = dhdyn.codegen.collect(robot, constants="numeric")
    for f in cmodel.functions.values():
        assert not set(cmodel.constant_symbols.values()) & f.free_symbols()
    states = random_states(robot, seed=23)
    work = tmp_path / "run"
    work.mkdir()
    got = run_module(work, "coupled-polar", python_backend.render(cmodel), states)
    for key, value in reference(robot, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)
