"""The MATLAB/Octave backend: golden files, and the .m files run in GNU Octave (one call)."""

from __future__ import annotations

import shutil
import subprocess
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
from oracles.models import moves_mass

import dhdyn
from dhdyn.codegen import matlab as matlab_backend

GOLDEN = Path(__file__).parent / "golden" / "matlab"
OCTAVE = shutil.which("octave")
# Octave runs the Simulink block (forward dynamics) of each: the arms whose mass matrix is
# singular (see oracles.models.moves_mass) have none, and their other functions are checked
# through the same expressions by the C and Python tests.
EXEC_MODELS = tuple(m for m in dhdyn.shipped_models() if moves_mass(dhdyn.load(m)))

# (function, arguments) as the .m files take them; outputs are flattened row-major.
CALLS = [
    ("inverse_dynamics", ("q", "qd", "qdd")),
    ("mass_matrix", ("q",)),
    ("coriolis_matrix", ("q", "qd")),
    ("velocity_torques", ("q", "qd")),
    ("gravity_torques", ("q",)),
    ("forward_kinematics", ("q",)),
    ("jacobian", ("q",)),
    ("forward_dynamics", ("q", "qd", "tau")),
    ("block", ("q", "qd", "tau")),
]


@pytest.mark.parametrize("name", GOLDEN_MODELS)
def test_golden(name, update_golden):
    check_golden(matlab_backend.render(collected(name)), GOLDEN / name, update_golden)


def _script(cases) -> str:
    """One Octave script for all cases: (tag, folder, prefix, params assignments)."""
    lines = ["format long;"]
    for tag, folder, prefix, assignments in cases:
        lines.append(f"addpath('{folder}');")
        lines.append(f"S = dlmread('{folder}/states.txt'); n = size(S, 1);")
        lines.append(f"p = {prefix}_default_params();")
        lines += assignments
        lines.append("dof = size(S, 2) / 4;")
        lines.append("for k = 1:n")
        lines.append("  q = S(k, 1:dof)'; qd = S(k, dof+1:2*dof)'; qdd = S(k, 2*dof+1:3*dof)';")
        lines.append("  tau = S(k, 3*dof+1:4*dof)';")
        for fn, args in CALLS:
            call_args = ", ".join(args) if fn == "block" else ", ".join([*args, "p"])
            lines.append(f"  x = {prefix}_{fn}({call_args}); x = x.';")
            lines.append(
                f"  dlmwrite('{folder}/{tag}_{fn}.txt', x(:).', '-append', 'precision', '%.17g');"
            )
        lines.append("end")
        lines.append(f"rmpath('{folder}');")
    return "\n".join(lines) + "\n"


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_octave_matches_numpy(tmp_path):
    cases, expected = [], {}
    for name in EXEC_MODELS:
        robot = dhdyn.load(name)
        folder = tmp_path / name
        folder.mkdir()
        cmodel = collected(name)
        for file_name, text in matlab_backend.render(cmodel).items():
            (folder / file_name).write_text(text)
        states = random_states(robot, seed=31)
        np.savetxt(folder / "states.txt", np.hstack(states), delimiter=",", fmt="%.17g")
        cases.append(("default", folder, cmodel.prefix, []))
        ref = reference(robot, *states)
        ref["block"] = ref["forward_dynamics"]
        expected[(name, "default")] = ref
        if name == "davinci-xi":
            changed, constants, gravity = changed_robot(name)
            assign = [f"p.{cmodel.field_names[k]} = {v!r};" for k, v in constants.items()]
            assign.append(f"p.gravity = [{'; '.join(repr(g) for g in gravity)}];")
            cases.append(("changed", folder, cmodel.prefix, assign))
            ref = reference(changed, *states)
            ref["block"] = expected[(name, "default")]["forward_dynamics"]  # block: defaults
            expected[(name, "changed")] = ref
    (tmp_path / "run_all.m").write_text(_script(cases))
    result = subprocess.run(
        [OCTAVE, "--no-gui", "--quiet", "--norc", "run_all.m"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr + result.stdout
    for (name, tag), ref in expected.items():
        for fn, value in ref.items():
            got = np.loadtxt(tmp_path / name / f"{tag}_{fn}.txt", delimiter=",", ndmin=2)
            np.testing.assert_allclose(got, value, rtol=RTOL, atol=ATOL, err_msg=f"{name} {fn}")


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_octave_forward_dynamics_rejects_a_singular_mass_matrix(tmp_path):
    for file_name, text in matlab_backend.render(collected("polar")).items():
        (tmp_path / file_name).write_text(text)
    code = (
        "p = polar_default_params(); p.m2 = 0;"
        " try, polar_forward_dynamics([0.1; 0.2], [0; 0], [1; 1], p); disp('no error');"
        " catch err, disp(err.identifier); disp(err.message); end"
    )
    result = subprocess.run(
        [OCTAVE, "--no-gui", "--quiet", "--norc", "--eval", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "polar:notPositiveDefinite" in result.stdout, result.stdout + result.stderr
    assert "not positive definite" in result.stdout


def test_block_is_fixed_size_codegen():
    files = matlab_backend.render(collected("davinci-xi"))
    block = files["davinci_xi_block.m"]
    assert block.startswith("function qdd = davinci_xi_block(q, qd, tau)\n")
    assert "%#codegen" in block
    assert "reshape(q, 3, 1)" in block
    for text in files.values():
        assert "%#codegen" in text and "do not edit" in text
