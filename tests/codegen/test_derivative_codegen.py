"""d tau / dq and d tau / dqd in generated Python, MATLAB/Octave, compiled C and sympy, against
the NumPy dual-number path (tests/dynamics/test_derivatives.py checks that one against finite
differences and Pinocchio) and, for sympy, against sympy's own jacobian of sym.tau."""

from __future__ import annotations

import importlib.util
import os
import platform
import shutil
import subprocess
import sys

import numpy as np
import pytest
from oracles.differences import central

import dhdyn
from dhdyn.codegen import generate
from dhdyn.codegen.compiled import compile_robot

TOL = 1e-10
OCTAVE = shutil.which("octave")
DERIVATIVES = ("dtau_dq", "dtau_dqd")


def _states(robot, n=4, seed=5):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.5, 1.5, size=(3, n, robot.dof))


def _load_module(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _close(actual, expected):
    scale = max(1.0, np.abs(expected).max())
    np.testing.assert_allclose(actual, expected, atol=TOL * scale)


@pytest.mark.parametrize(
    ("name", "constants"),
    [("davinci-xi", "symbolic"), ("puma560-drives", "numeric"), ("dvrk-psm-si-gc", "symbolic")],
)
def test_python(name, constants, tmp_path):
    """Coupled (symbolic constants: hoisted derived constants), drives, modified DH."""
    robot = dhdyn.load(name)
    files = generate(robot, "python", constants=constants, functions=DERIVATIVES)
    ((file_name, text),) = files.items()
    (tmp_path / file_name).write_text(text)
    module = _load_module(tmp_path / file_name)
    q, qd, qdd = _states(robot)
    dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    _close(module.dtau_dq(q, qd, qdd), dq)
    _close(module.dtau_dqd(q, qd, qdd), dqd)
    _close(module.dtau_dq(q[0], qd[0], qdd[0]), dq[0])


def test_python_friction_along_a_transmission_of_constants(tmp_path):
    """sign(s qd) of a [friction.NAME] term, s of the transmission's constants: sympy cannot
    tell the argument is real and leaves Derivative(sign(...)) unevaluated, which the
    derivative program takes as 0 as it does DiracDelta (it used to reach the printer)."""
    from test_friction_codegen import friction_robot

    robot = friction_robot()
    files = generate(robot, "python", constants="symbolic", functions=DERIVATIVES)
    ((file_name, text),) = files.items()
    (tmp_path / file_name).write_text(text)
    module = _load_module(tmp_path / file_name)
    q, qd, qdd = _states(robot)
    dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    _close(module.dtau_dq(q, qd, qdd), dq)
    _close(module.dtau_dqd(q, qd, qdd), dqd)


def _octave_vector(x) -> str:
    return "[" + "; ".join(repr(float(v)) for v in x) + "]"


def _octave(folder, script: str) -> np.ndarray:
    """Run ``script`` (which writes D.txt) with Octave in ``folder``; D.txt's numbers."""
    (folder / "run.m").write_text(script)
    result = subprocess.run(
        [OCTAVE, "--no-gui", "--quiet", "--norc", "run.m"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr + result.stdout
    return np.loadtxt(folder / "D.txt", delimiter=",")


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_octave(tmp_path):
    robot = dhdyn.load("polar")
    for file_name, text in generate(robot, "matlab", functions=DERIVATIVES).items():
        (tmp_path / file_name).write_text(text)
    q, qd, qdd = (s[0] for s in _states(robot))

    args = f"{_octave_vector(q)}, {_octave_vector(qd)}, {_octave_vector(qdd)}, p"
    script = (
        "p = polar_default_params();\n"
        f"A = polar_dtau_dq({args}); A = A.';\n"
        f"B = polar_dtau_dqd({args}); B = B.';\n"
        "dlmwrite('D.txt', [A(:).', B(:).'], 'precision', '%.17g');\n"
    )
    got = _octave(tmp_path, script)
    dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    _close(got, np.concatenate([dq.reshape(-1), dqd.reshape(-1)]))


def test_compiled(tmp_path):
    robot = dhdyn.load("davinci-xi")
    fast = compile_robot(robot, cache=tmp_path, functions=DERIVATIVES)
    q, qd, qdd = _states(robot, n=37)  # blocks of the SIMD width and a remainder
    expected = robot.inverse_dynamics_derivatives(q, qd, qdd)
    for got, want in zip(fast.inverse_dynamics_derivatives(q, qd, qdd), expected, strict=True):
        _close(got, want)
    _close(fast.dtau_dq(q[3], qd[3], qdd[3]), expected[0][3])
    _close(fast.dtau_dqd(q[3], qd[3], qdd[3]), expected[1][3])
    with pytest.raises(ValueError, match=r"qdd must have shape"):
        fast.dtau_dq(q[0], qd[0], qdd[0, :1])
    plain = compile_robot(robot, cache=tmp_path)
    with pytest.raises(ValueError, match="compiled without derivatives"):
        plain.inverse_dynamics_derivatives(q, qd, qdd)


@pytest.mark.parametrize("name", ["polar", "planar-2r", "davinci-xi-reduced"])
def test_symbolic_equals_sympy_jacobian(name):
    import sympy as sp

    sym = dhdyn.load(name).symbolic()
    assert sp.simplify(sym.tau.jacobian(sym.q) - sym.dtau_dq) == sp.zeros(*sym.dtau_dq.shape)
    assert sp.simplify(sym.tau.jacobian(sym.qd) - sym.dtau_dqd) == sp.zeros(*sym.dtau_dq.shape)


def test_symbolic_numeric_values(rng):
    robot = dhdyn.load("puma560")
    sym = robot.symbolic(constants="numeric")
    q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, robot.dof))
    subs = {}
    for symbols, values in ((sym.q, q), (sym.qd, qd), (sym.qdd, qdd)):
        subs.update(zip(symbols, values, strict=True))
    dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    _close(np.array(sym.dtau_dq.xreplace(subs), dtype=float), dq)
    _close(np.array(sym.dtau_dqd.xreplace(subs), dtype=float), dqd)


def test_cli_extra(tmp_path, capsys):
    from dhdyn.cli.main import main

    argv = ["codegen", "polar", "--lang", "c", "-o", str(tmp_path), "--extra", "dtau_dq"]
    assert main(argv) == 0
    assert "dtau_dq" in capsys.readouterr().out
    assert "polar_dtau_dq_batch" in (tmp_path / "polar.h").read_text()


# The tangent program of planar-2r's and polar's tau as text. Its temporaries are sympy Dummy
# symbols, which hash differently in every process (a random base index; strings with
# PYTHONHASHSEED): any order taken from a set of them shows here.
_PROGRAM_TEXT = """
import dhdyn
from dhdyn.dynamics.program_derivatives import differentiate
from dhdyn.dynamics.straightline import programs
from dhdyn.dynamics.symbolic import rate_symbols

for name in ("planar-2r", "polar"):
    model = dhdyn.load(name).model
    program, tau = programs(model, "symbolic", "symbolic", ("inverse_dynamics",))[
        "inverse_dynamics"
    ]
    qd, _ = rate_symbols(model)
    rows = differentiate(program, tau, [*model.q, *qd])
    print([(str(s), str(e)) for s, e in program.assignments.items()], rows)
"""


def test_derivative_programs_are_the_same_in_every_process():
    """The tangents are bound in one order whatever the process: puma560's generated
    dtau_dq, and with it its FMU's sources and GUID, used to change from one run to the next
    (the order of a set of the program's symbols)."""
    texts = []
    for seed in ("1", "2"):
        env = os.environ | {"PYTHONHASHSEED": seed}
        run = subprocess.run(
            [sys.executable, "-c", _PROGRAM_TEXT], capture_output=True, text=True, env=env
        )
        assert run.returncode == 0, run.stderr
        texts.append(run.stdout)
    assert texts[0] == texts[1]


# --- the forward dynamics' derivatives (composed: forward dynamics, rnea_derivatives, solves) --
FDD = "forward_dynamics_derivatives"
FD_RTOL = 1e-6
FD_STEP = 1e-4


def _fd_states(robot, n=4, seed=7):
    rng = np.random.default_rng(seed)
    q, qd = rng.uniform(-1.0, 1.0, size=(2, n, robot.dof))
    return q, qd, 5.0 * rng.uniform(-1.0, 1.0, size=(n, robot.dof))


def _stacked(parts):
    return np.concatenate(parts, axis=-2)  # the three (.., dof, dof) as (.., 3 dof, dof)


def _relative(actual, expected, rtol, what):
    """Each state's matrix relative to its largest entry (as tests/dynamics/test_derivatives)."""
    scale = np.maximum(np.abs(expected).max(axis=(-2, -1), keepdims=True), 1e-3)
    err = np.abs(actual - expected) / scale
    assert err.max() <= rtol, f"{what}: relative error {err.max():.2e}"


@pytest.mark.parametrize(
    ("name", "constants"), [("dvrk-psm-si-gc", "symbolic"), ("puma560-drives", "numeric")]
)
def test_python_forward_dynamics_derivatives(name, constants, tmp_path):
    """Coupled (symbolic constants), drives: asking for the composed function brings tau, B
    and rnea_derivatives into the module."""
    robot = dhdyn.load(name)
    files = generate(robot, "python", constants=constants, functions=(FDD,))
    ((file_name, text),) = files.items()
    (tmp_path / file_name).write_text(text)
    module = _load_module(tmp_path / file_name)
    q, qd, tau = _fd_states(robot)
    want = _stacked(robot.forward_dynamics_derivatives(q, qd, tau))
    got = module.forward_dynamics_derivatives(q, qd, tau)
    assert got.shape == (len(q), 3 * robot.dof, robot.dof)
    _relative(got, want, TOL, name)
    _relative(module.forward_dynamics_derivatives(q[1], qd[1], tau[1])[None], want[1:2], TOL, name)


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_octave_forward_dynamics_derivatives(tmp_path):
    robot = dhdyn.load("polar")
    for file_name, text in generate(robot, "matlab", functions=(FDD,)).items():
        (tmp_path / file_name).write_text(text)
    q, qd, tau = (s[0] for s in _fd_states(robot))

    script = (
        f"D = polar_{FDD}({', '.join(_octave_vector(x) for x in (q, qd, tau))}); D = D.';\n"
        "dlmwrite('D.txt', D(:).', 'precision', '%.17g');\n"
    )
    got = _octave(tmp_path, script).reshape(3 * robot.dof, robot.dof)
    want = _stacked(robot.forward_dynamics_derivatives(q, qd, tau))
    _relative(got[None], want[None], TOL, "polar")


@pytest.mark.parametrize("name", ["dvrk-psm", "puma560-drives"])
def test_compiled_forward_dynamics_derivatives(name, tmp_path):
    """dvrk-psm: coupled, with drives (friction, rotor inertia, a transmission). Against the
    NumPy path and five-point central differences of the compiled forward dynamics; the
    batch (blocks of 4 and a remainder) against single calls."""
    robot = dhdyn.load(name)
    fast = compile_robot(robot, cache=tmp_path, functions=DERIVATIVES)
    n = 13  # three blocks and one state through the scalar function
    q, qd, tau = _fd_states(robot, n=n)
    got = fast.forward_dynamics_derivatives(q, qd, tau)
    assert [g.shape for g in got] == [(n, robot.dof, robot.dof)] * 3
    want = robot.forward_dynamics_derivatives(q, qd, tau)
    for g, w, what in zip(got, want, ("dqdd/dq", "dqdd/dqd", "dqdd/dtau"), strict=True):
        _relative(g, w, TOL, f"{name} {what} against NumPy")
    fd = fast.forward_dynamics
    differences = (
        central(lambda x: fd(x, qd, tau), q, FD_STEP),
        central(lambda x: fd(q, x, tau), qd, FD_STEP),
        central(lambda x: fd(q, qd, x), tau, FD_STEP),
    )
    for g, c, what in zip(got, differences, ("dqdd/dq", "dqdd/dqd", "dqdd/dtau"), strict=True):
        _relative(g, c, FD_RTOL, f"{name} {what} against central differences")
    singles = [fast.forward_dynamics_derivatives(q[k], qd[k], tau[k]) for k in range(n)]
    for part in range(3):
        single = np.array([s[part] for s in singles])
        # the remainder runs the scalar function itself: the same bits; the blocks differ
        # only through their sin and cos (bit for bit with the C library's: the test below)
        np.testing.assert_array_equal(got[part][-1], single[-1])
        _relative(got[part], single, 1e-12, f"{name} batch against single calls")


@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_compiled_forward_dynamics_derivatives_equal_pinocchio(name, tmp_path):
    pin = pytest.importorskip("pinocchio")
    from oracles.pinocchio_dh import pinocchio_from_dh

    robot = dhdyn.load(name)
    fast = compile_robot(robot, cache=tmp_path, functions=DERIVATIVES)
    pm, moving = pinocchio_from_dh(robot.model)
    assert moving == list(range(robot.dof))
    data = pm.createData()
    for q, qd, tau in zip(*_fd_states(robot, n=3), strict=True):
        qj = robot.joint_values(q)  # shipped offsets: q_joint = q + offset, J = 1
        fq, fv, ft = (np.array(m) for m in pin.computeABADerivatives(pm, data, qj, qd, tau))
        ft = np.triu(ft) + np.triu(ft, 1).T  # Pinocchio fills the upper triangle of B^-1
        scale = max(1.0, np.abs(fq).max(), np.abs(fv).max(), np.abs(ft).max())
        for got, want in zip(fast.forward_dynamics_derivatives(q, qd, tau), (fq, fv, ft),
                             strict=True):  # fmt: skip
            np.testing.assert_allclose(got, want, atol=1e-9 * scale)


def test_compiled_forward_dynamics_derivatives_errors(tmp_path):
    """Bad shapes, NaN and a singular mass matrix: the messages of the other compiled methods
    (and of forward_dynamics), in single calls and batches."""
    robot = dhdyn.load("planar-2r", constants={"m1": 0.0, "I2zz": 0.0})  # B singular at q2 = 0
    fast = compile_robot(robot, cache=tmp_path, functions=DERIVATIVES)
    z = np.zeros(2)
    method = fast.forward_dynamics_derivatives
    with pytest.raises(ValueError, match=r"tau must have shape \(2,\) or \(N, 2\)"):
        method(z + 0.5, z, np.zeros(3))
    with pytest.raises(ValueError, match=r"qd must have shape \(2,\) or \(N, 2\)"):
        method(np.full((5, 2), 0.5), np.zeros((5, 3)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="batch sizes differ"):
        method(np.full((5, 2), 0.5), np.zeros((4, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"q contains NaN or inf"):
        method([np.nan, 0.5], z, z)
    with pytest.raises(TypeError, match="takes 3 arguments"):
        method(z, z, z, z)
    with pytest.raises(dhdyn.DhdynError, match="not positive definite at this state$"):
        method(z, z, z)
    q = np.full((9, 2), 0.5)
    q[6, 1] = 0.0  # in the second block
    with pytest.raises(
        dhdyn.DhdynError, match=r"not positive definite at this state \(batch index 6\)"
    ):
        method(q, np.zeros_like(q), np.zeros_like(q))
    # the same errors as the forward dynamics
    with pytest.raises(dhdyn.DhdynError, match=r"\(batch index 6\)"):
        fast.forward_dynamics(q, np.zeros_like(q), np.zeros_like(q))
    # the block's solve finds some state of the block bad; the first one is named
    for bad in ([5, 7], [4, 6, 7], [7]):
        q = np.full((9, 2), 0.5)
        q[bad, 1] = 0.0
        with pytest.raises(dhdyn.DhdynError, match=rf"\(batch index {bad[0]}\)"):
            method(q, np.zeros_like(q), np.zeros_like(q))
    (dq, dqd, dtau) = method(q[:6], np.zeros((6, 2)), np.zeros((6, 2)))
    assert dq.shape == (6, 2, 2)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("kernels", ["all", "parted", "derivatives only", "all, no AVX"])
def test_forward_dynamics_derivatives_batch_is_bit_for_bit_with_libm_trig(
    kernels, tmp_path, monkeypatch
):
    """The generated C alone (davinci-xi: coupled), built with the compiled path's flags and
    PREFIX_LIBM_TRIG: every state of the batch (three blocks of 4 and a remainder) equals the
    single call bit for bit, and both equal the NumPy path. With block kernels for B, tau
    and the derivatives; (bounds lowered, as a 12-joint chain has them) with the three in
    parts (block.PARTED_BLOCKS); and for the derivatives alone, in parts: B and tau of a
    block then come from their scalar functions. The single call's products run in AVX
    registers where the target has AVX and FMA (composed.simd_macro); "no AVX" builds
    without them, where every sum is the scalar code's."""
    from dhdyn.codegen import c as c_backend
    from dhdyn.codegen.c import block
    from dhdyn.codegen.compiled import OPT_FLAGS, find_compiler, target_flags

    if kernels not in ("all", "all, no AVX"):  # tau and B (196 and 98 statements) in parts
        monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 50)
        monkeypatch.setattr(block, "BLOCK_PART_REFERENCES", 100 if kernels == "parted" else 300)
    if kernels == "derivatives only":
        monkeypatch.setattr(block, "PARTED_BLOCKS", {"rnea_derivatives": 4000})
    robot = dhdyn.load("davinci-xi")
    cmodel = dhdyn.codegen.collect(
        robot, "numeric", functions=(*dhdyn.codegen.EXPRESSION_FUNCTIONS, FDD)
    )
    files = c_backend.render(cmodel)
    p = cmodel.prefix
    assert f"{p}_rnea_derivatives_block(" in files[f"{p}.c"]
    assert f"#define {p}_AVX_FMA 1" in files[f"{p}.c"]
    assert (f"{p}_mass_matrix_block(" in files[f"{p}.c"]) == (kernels != "derivatives only")
    assert (f"{p}_mass_matrix_block_part1(" in files[f"{p}.c"]) == (kernels == "parted")
    assert (f"{p}_inverse_dynamics_block_part1(" in files[f"{p}.c"]) == (kernels == "parted")
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    n, dof = 13, robot.dof
    q, qd, tau = _fd_states(robot, n=n, seed=8)
    values = ", ".join(repr(float(v)) for v in np.concatenate([q, qd, tau]).ravel())
    (tmp_path / "driver.c").write_text(
        "#include <stdio.h>\n#include <string.h>\n"
        f'#include "{p}.h"\n'
        f"static const double x[3 * {n} * {dof}] = {{{values}}};\n"
        f"static double batch[{n} * 3 * {dof} * {dof}], single[{n} * 3 * {dof} * {dof}];\n"
        "int main(void) {\n"
        f"    {p}_params p;\n    int k, i;\n    {p}_default_params(&p);\n"
        f"    if ({p}_{FDD}_batch(&p, {n}, x, x + {n * dof}, x + {2 * n * dof}, batch) != 0)"
        " return 2;\n"
        f"    for (k = 0; k < {n}; ++k)\n"
        f"        if ({p}_{FDD}(&p, x + k * {dof}, x + {n * dof} + k * {dof}, "
        f"x + {2 * n * dof} + k * {dof}, single + k * 3 * {dof} * {dof}) != 0) return 3;\n"
        f'    printf("%d\\n", memcmp(batch, single, sizeof batch) == 0);\n'
        f'    for (i = 0; i < {n} * 3 * {dof} * {dof}; ++i) printf("%.17g\\n", batch[i]);\n'
        "    return 0;\n}\n"
    )
    exe = tmp_path / "driver"
    cc = find_compiler()
    flags = [*OPT_FLAGS, *target_flags(cc)[0], "-std=c99", "-Wall", "-Wextra", "-Werror"]
    if kernels == "all, no AVX":
        if platform.machine() not in ("x86_64", "AMD64"):
            pytest.skip("-mno-avx is an x86 option")
        flags += ["-mno-avx", "-mno-fma"]
    command = [cc, *flags, f"-D{p}_LIBM_TRIG", "-o", str(exe), str(tmp_path / f"{p}.c"),
               str(tmp_path / "driver.c"), "-lm"]  # fmt: skip
    build = subprocess.run(command, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.split()
    assert lines[0] == "1", "the batch differs from the single calls"
    got = np.array(lines[1:], dtype=float).reshape(n, 3 * dof, dof)
    _relative(got, _stacked(robot.forward_dynamics_derivatives(q, qd, tau)), TOL, "davinci-xi")


def test_a_long_source_with_the_derivatives_is_built_in_units(monkeypatch):
    """The forward dynamics' derivatives have one-line signatures, as the build's split into
    translation units reads a file's functions (dhdyn.codegen.compiled_units): a long source
    with them is cut into units that define each function once. (Their two-line signatures
    had the file compiled whole, on one core: every build with the derivatives.)"""
    from dhdyn.codegen import c as c_backend
    from dhdyn.codegen import compiled_units

    cmodel = dhdyn.codegen.collect(
        dhdyn.load("puma560"), "numeric", functions=(*dhdyn.codegen.EXPRESSION_FUNCTIONS, FDD)
    )
    text = c_backend.render(cmodel)["puma560.c"]
    monkeypatch.setattr(compiled_units, "SPLIT_BYTES", 0)  # puma560's file is short
    units = compiled_units.split_source(text, 2)
    assert len(units) == 2
    for name in (FDD, f"{FDD}_batch", "rnea_derivatives_batch", "forward_dynamics_batch"):
        definition = f"int puma560_{name}(" if "forward" in name else f"void puma560_{name}("
        starts = [line for u in units for line in u.split("\n") if line.startswith(definition)]
        assert len(starts) == 1 and not starts[0].endswith(";"), (name, starts)
