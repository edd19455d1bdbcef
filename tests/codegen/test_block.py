"""Block kernels of the batch functions (dhdyn.codegen.c.block) against the scalar functions.

The compiled module is built with the flags of every ``dhdyn.compile`` (gcc: ``-O1
-ftree-loop-vectorize -ffp-contract=off``, ``-march=native`` where the compiler takes it: the
block loops are vectorised there). A batch of 13 states runs three blocks of 4 and one state
through the scalar function; each state of it must equal the scalar function's result for
that state.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import c as c_backend
from dhdyn.codegen.c.block import BLOCK
from dhdyn.codegen.compiled import METHODS, compile_robot

DATA = Path(__file__).parents[1] / "data"
N_STATES = 13  # not a multiple of the block: blocks and the scalar remainder
BLOCK_RTOL = 1e-14
"""Brief's bound: the block kernels' own vectorised sin and cos differ from libm's in the last
bits; with ``PREFIX_LIBM_TRIG`` and the build's flags the two paths give the same bits
(:func:`test_libm_trig_makes_blocks_bit_equal`)."""

MODELS = {
    "puma560": "puma560",
    "tree": DATA / "tree-two-branches.toml",  # a tree: branches off link 1
    "modified-dh": DATA / "spatial-rpr-modified.toml",  # sin/cos of offset angles
    "coupled": DATA / "nonlinear-coupling.toml",  # asin of a coordinate inside sin and cos
}


def _states(robot, seed: int):
    rng = np.random.default_rng(seed)
    lower, upper = -np.ones(robot.dof), np.ones(robot.dof)
    for k, name in enumerate(robot.coordinates):
        lim = robot.model.limits.get(name)
        if lim is not None and lim.lower is not None:
            lower[k], upper[k] = lim.lower, lim.upper
    q = rng.uniform(lower, upper, (N_STATES, robot.dof))
    rest = (rng.uniform(-1.0, 1.0, (N_STATES, robot.dof)) for _ in range(2))
    return {"q": q, "qd": next(rest), "qdd": next(rest), "tau": None}


@pytest.mark.parametrize("key", list(MODELS))
def test_block_path_equals_the_scalar_path(key, tmp_path):
    robot = dhdyn.load(MODELS[key])
    fast = compile_robot(robot, cache=tmp_path)
    sources = (fast.build.path / "sources").glob("*.c")
    source = "".join(p.read_text() for p in sources if p.name != "module.c")
    assert N_STATES % BLOCK and N_STATES > 2 * BLOCK
    values = _states(robot, seed=21)
    values["tau"] = fast.inverse_dynamics(values["q"], values["qd"], values["qdd"]) + 0.1
    for name, args in METHODS:
        kernel = "inverse_dynamics" if name == "forward_dynamics" else name  # and B's
        assert f"_{kernel}_block(" in source, f"{key}: no block kernel for {name}"
        batch = getattr(fast._module, f"_batch_{name}")(*(values[a] for a in args))
        if name == "forward_dynamics":
            batch, bad = batch
            assert bad == -1, key
        single = np.array(
            [getattr(fast, name)(*(values[a][k] for a in args)) for k in range(N_STATES)]
        )
        assert batch.shape == single.shape, name
        scale = np.max(np.abs(single))
        np.testing.assert_allclose(
            batch, single, rtol=BLOCK_RTOL, atol=BLOCK_RTOL * scale, err_msg=f"{key} {name}"
        )


def test_a_singular_state_inside_a_block_is_named(tmp_path):
    """planar-2r with all mass at the tip of link 2: B is singular exactly when q2 = 0. The
    first singular state, inside the third block, is the one named."""
    robot = dhdyn.load("planar-2r", constants={"m1": 0.0, "I2zz": 0.0})
    fast = compile_robot(robot, cache=tmp_path)
    q = np.random.default_rng(22).uniform(0.3, 1.0, (N_STATES, 2))
    first = 2 * BLOCK + 1
    q[[first, first + 2], 1] = 0.0
    zero = np.zeros_like(q)
    _, bad = fast._module._batch_forward_dynamics(q, zero, zero)
    assert bad == first
    with pytest.raises(dhdyn.DhdynError, match=rf"batch index {first}\)"):
        fast.forward_dynamics(q, zero, zero)


def test_large_functions_batch_through_the_scalar_function(monkeypatch):
    """Above BLOCK_MAX_STATEMENTS (and PARTED_BLOCKS' bound) a function gets no block kernel;
    its batch loops the scalar one, and forward dynamics then solves state by state too."""
    from dhdyn.codegen import c as c_backend
    from dhdyn.codegen.c import block

    cmodel = dhdyn.codegen.collect(dhdyn.load("polar"))
    monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 0)
    monkeypatch.setattr(block, "PARTED_BLOCKS", {})
    source = c_backend.render(cmodel)["polar.c"]
    assert "_block(" not in source
    assert "polar_inverse_dynamics(p, q + k * polar_DOF" in source


SINCOS_ULPS = 1.5
"""fdlibm's kernels after a three-part reduction: 1.27 ulp from exact measured here; 1 ulp from
glibc's (correctly rounded nearly always) on 8 million arguments up to 9e4."""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("flags", ["-O2", "build"])
def test_block_sincos_is_within_an_ulp_and_a_half_of_exact(tmp_path, flags):
    """PREFIX_sincos (the block kernels' sin and cos) against mpmath at 40 digits, on lanes
    of small, large and near-multiple-of-pi/2 arguments; a block with a lane past 1e5, inf
    or NaN takes the C library's values. At -O2 alone and with the compiled path's flags
    (-march=native: the loop vectorised)."""
    import mpmath

    from dhdyn.codegen.compiled import OPT_FLAGS, target_flags

    files = c_backend.render(dhdyn.codegen.collect(dhdyn.load("polar")))
    assert "static void polar_sincos(" in files["polar.c"]
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    rng = np.random.default_rng(23)
    near = np.arange(-40, 40) * (np.pi / 2)
    x = np.concatenate(
        [
            [0.0, -0.0, 1e-300, -1e-8, np.pi / 4, -np.pi / 4, 99999.0, -99999.0],
            rng.uniform(-1, 1, 400),
            rng.uniform(-10, 10, 400),
            rng.uniform(-1e4, 1e4, 400),
            np.nextafter(near, np.inf),
            np.nextafter(near, -np.inf),
            near + rng.uniform(-1e-9, 1e-9, near.size),
        ]
    )
    special = np.array([3e5, 0.5, -0.25, 1.0, np.inf, 0.5, 1.0, 2.0, np.nan, 1.0, 2.0, 3.0])
    x = np.concatenate([x[: x.size // BLOCK * BLOCK], special])
    driver = tmp_path / "driver.c"
    driver.write_text(
        '#include <stdio.h>\n#include "polar.c"\n'
        "int main(void) {\n"
        "    double x[polar_BLOCK], s[polar_BLOCK], c[polar_BLOCK];\n"
        "    int i;\n"
        "    for (;;) {\n"
        '        for (i = 0; i < polar_BLOCK; ++i) if (scanf("%lf", &x[i]) != 1) return 0;\n'
        "        polar_sincos(x, s, c);\n"
        '        for (i = 0; i < polar_BLOCK; ++i) printf("%.17g %.17g\\n", s[i], c[i]);\n'
        "    }\n}\n"
    )
    exe = tmp_path / "driver"
    build_flags = [*OPT_FLAGS, *target_flags(shutil.which("gcc"))[0]]
    flags = [
        *(build_flags if flags == "build" else ["-O2", "-ffp-contract=off"]),
        *("-std=c99", "-Wall", "-Wextra", "-Werror"),
    ]
    build = subprocess.run(
        ["gcc", *flags, "-o", str(exe), str(driver), "-lm"], capture_output=True, text=True
    )
    assert build.returncode == 0, build.stderr
    run = subprocess.run(
        [str(exe)], input=" ".join(repr(float(v)) for v in x), capture_output=True, text=True
    )
    got = np.array([line.split() for line in run.stdout.splitlines()], dtype=float)
    assert got.shape == (x.size, 2)
    mpmath.mp.dps = 40
    body = x.size - special.size
    worst = 0.0
    for k in range(x.size):
        if not np.isfinite(x[k]):
            assert np.isnan(got[k]).all()
            continue
        for value, exact in zip(got[k], (mpmath.sin(x[k]), mpmath.cos(x[k])), strict=True):
            error = abs(mpmath.mpf(value) - exact) / np.spacing(abs(float(exact)))
            bound = SINCOS_ULPS if k < body else 1  # the C library's in the special blocks
            assert error <= bound, (x[k], value, float(exact), float(error))
            worst = max(worst, float(error))
    assert worst > 0.5  # the test sees the kernel's own rounding, not libm's


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("vectorise", ["-O1", "-O3", "build", "parted"])
def test_libm_trig_makes_blocks_bit_equal(tmp_path, vectorise, monkeypatch):
    """With PREFIX_LIBM_TRIG defined the blocks call sin() and cos() like the scalar
    functions: every batch output equals the one-state output bit for bit (13 states), and
    with the compiled path's flags and numeric constants, as it builds them; ``parted``: so
    too, bounds lowered, with tau's and B's kernels in parts (block.PARTED_BLOCKS) and the
    other functions batched through their scalar ones. (With -ffp-contract=fast the numeric
    build's batched forward dynamics differed in the last bits: gcc contracts the block
    loop and the scalar function differently.)"""
    from codegen_support import random_states
    from test_c import CALLS, driver_source, run_driver

    from dhdyn.codegen.c import block
    from dhdyn.codegen.compiled import OPT_FLAGS, target_flags
    from dhdyn.codegen.toolchain import optimisation_level

    parted = vectorise == "parted"
    if parted:
        monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 50)
        monkeypatch.setattr(block, "BLOCK_PART_REFERENCES", 100)
        vectorise = "build"
    robot = dhdyn.load("davinci-xi")
    cmodel = dhdyn.codegen.collect(robot, "numeric" if vectorise == "build" else "symbolic")
    files = c_backend.render(cmodel)
    for name in ("inverse_dynamics", "mass_matrix"):
        assert (f"_{name}_block_part1(" in files[f"{cmodel.prefix}.c"]) == parted, name
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "driver.c").write_text(driver_source(cmodel, None, None))
    exe = tmp_path / "driver"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", vectorise, "-ffp-contract=off"]
    if vectorise == "build":  # the compiled path's level, flags and target (FMA: PREFIX_FMA)
        gcc = shutil.which("gcc")
        flags = [*flags[:4], *optimisation_level(gcc), *OPT_FLAGS, *target_flags(gcc)[0]]
    sources = [str(tmp_path / f"{cmodel.prefix}.c"), str(tmp_path / "driver.c")]
    command = ["gcc", *flags, f"-D{cmodel.prefix}_LIBM_TRIG", "-o", str(exe), *sources, "-lm"]
    build = subprocess.run(command, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    got = run_driver(exe, *random_states(robot, seed=24, n=N_STATES), robot.dof)
    for name, _ in CALLS:
        np.testing.assert_array_equal(got[name + "_batch"], got[name], err_msg=name)


def test_nan_or_inf_in_a_batch_is_named(tmp_path, monkeypatch):
    """The C batches find NaN and inf themselves (each thread its slice); the fallback then
    names the argument and index, in a block, in the remainder and in a later slice."""
    from dhdyn.codegen.compiled import PARALLEL_MIN_STATES

    robot = dhdyn.load("polar")
    fast = compile_robot(robot, cache=tmp_path)
    values = _states(robot, seed=25)
    q, qd, qdd = values["q"], values["qd"], values["qdd"]
    for k, bad in ((2 * BLOCK + 1, np.nan), (N_STATES - 1, -np.inf)):
        broken = qdd.copy()
        broken[k, 1] = bad
        assert fast._module._batch_inverse_dynamics(q, qd, broken) is None
        with pytest.raises(ValueError, match=rf"qdd contains NaN or inf \(at index \({k}, 1\)\)"):
            fast.inverse_dynamics(q, qd, broken)
    n = 2 * PARALLEL_MIN_STATES
    big = np.zeros((n, robot.dof))
    big[n - 3, 0] = np.inf
    monkeypatch.setenv("DHDYN_THREADS", "2")
    with pytest.raises(ValueError, match=rf"tau contains NaN or inf \(at index \({n - 3}, 0\)\)"):
        fast.forward_dynamics(np.full_like(big, 0.5), np.zeros_like(big), big)


def test_batch_writes_into_a_given_output(tmp_path):
    """The threads' slices write into one array given after the inputs; an output of the
    wrong shape, type or layout, or read-only, is refused."""
    robot = dhdyn.load("polar")
    fast = compile_robot(robot, cache=tmp_path)
    values = _states(robot, seed=26)
    q, qd, qdd = values["q"], values["qd"], values["qdd"]
    out = np.full((N_STATES + 2, robot.dof), 7.0)
    got = fast._module._batch_inverse_dynamics(q, qd, qdd, out[1:-1])
    assert got.base is out
    np.testing.assert_array_equal(out[1:-1], fast._module._batch_inverse_dynamics(q, qd, qdd))
    assert (out[[0, -1]] == 7.0).all()
    frozen = np.zeros((N_STATES, robot.dof))
    frozen.flags.writeable = False
    for bad in (np.zeros((N_STATES, 3)), np.zeros((N_STATES, 2), np.float32),
                np.zeros((N_STATES, 4))[:, ::2], frozen, [[0.0] * 2] * N_STATES):  # fmt: skip
        with pytest.raises(ValueError, match="batch output must be"):
            fast._module._batch_inverse_dynamics(q, qd, qdd, bad)


def _sources(fast) -> str:
    paths = (fast.build.path / "sources").glob("*.c")
    return "".join(p.read_text() for p in paths if p.name != "module.c")


def _batches_equal_single_calls(key, fast, values, names):
    """Each state of the batches of ``names`` (compiled methods, forward dynamics and its
    derivatives included) equals the single call's result to BLOCK_RTOL."""
    inputs = dict(METHODS) | {"forward_dynamics_derivatives": ("q", "qd", "tau")}
    for name in names:
        method = getattr(fast, name)
        args = [values[a] for a in inputs[name]]
        batch = method(*args)
        rows = [method(*(a[k] for a in args)) for k in range(N_STATES)]
        if isinstance(batch, tuple):  # the three derivatives of forward dynamics
            batch = np.concatenate(batch, axis=1)
            rows = [np.concatenate(r) for r in rows]
        single = np.array(rows)
        assert batch.shape == single.shape, name
        scale = np.max(np.abs(single))
        np.testing.assert_allclose(
            batch, single, rtol=BLOCK_RTOL, atol=BLOCK_RTOL * scale, err_msg=f"{key} {name}"
        )


@pytest.mark.parametrize("key", ["puma560", "coupled"])
def test_parted_block_kernel_equals_the_scalar_path(key, tmp_path, monkeypatch):
    """Block kernels printed in parts (block.PARTED_BLOCKS: rnea_derivatives, tau and B above
    BLOCK_MAX_STATEMENTS), here with bounds small enough that puma560's (about 660, 240 and
    135 statements) and a coupled model's (asin inside sin and cos: the calls computed state
    by state) are parts, several for the derivatives and tau: each state of the batch equals
    the scalar function's, and so does each state of the forward dynamics and its
    derivatives, composed from the three kernels."""
    from dhdyn.codegen.c import block

    monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 50)
    monkeypatch.setattr(block, "BLOCK_PART_REFERENCES", 100)
    robot = dhdyn.load(MODELS[key])
    fast = compile_robot(robot, cache=tmp_path, functions=("rnea_derivatives",))
    source = _sources(fast)
    for name in ("rnea_derivatives", "inverse_dynamics", "mass_matrix"):
        assert f"_{name}_block_part0(" in source, (key, name)
    assert "_rnea_derivatives_block_part2(" in source, key
    assert "_inverse_dynamics_block_part2(" in source, key
    assert "_coriolis_matrix_block(" not in source, key  # the bound itself still holds
    assert "_mass_matrix_block(p, q + o, L);" in source  # forward dynamics (+ derivatives)
    values = _states(robot, seed=25)
    args = (values["q"], values["qd"], values["qdd"])
    batch = fast._module._batch_rnea_derivatives(*args)
    rows = [fast._module.rnea_derivatives(*(a[k] for a in args)) for k in range(N_STATES)]
    single = np.array([np.concatenate(r) for r in rows])  # [dtau_dq; dtau_dqd; B]
    batch = np.asarray(batch).reshape(single.shape)
    scale = np.max(np.abs(single))
    np.testing.assert_allclose(batch, single, rtol=BLOCK_RTOL, atol=BLOCK_RTOL * scale)
    values["tau"] = fast.inverse_dynamics(*args) + 0.1
    names = ("inverse_dynamics", "mass_matrix", "forward_dynamics")
    _batches_equal_single_calls(key, fast, values, (*names, "forward_dynamics_derivatives"))


def test_forward_dynamics_blocks_mix_kernels_and_scalar_functions(tmp_path, monkeypatch):
    """tau with a block kernel (in parts) and B without one, as where only B passes its
    bound (a 48-joint chain's B): the blocks of the forward dynamics and of its derivatives
    take the bias from tau's kernel and B state by state, and each state equals the single
    call's result."""
    from dhdyn.codegen.c import block

    monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 50)
    monkeypatch.setattr(block, "BLOCK_PART_REFERENCES", 100)
    bounds = {"rnea_derivatives": 10**6, "inverse_dynamics": 10**6}  # none for B
    monkeypatch.setattr(block, "PARTED_BLOCKS", bounds)
    robot = dhdyn.load("puma560")
    fast = compile_robot(robot, cache=tmp_path, functions=("rnea_derivatives",))
    source = _sources(fast)
    assert "_inverse_dynamics_block_part1(" in source
    assert "_mass_matrix_block(" not in source
    blocks = source.count("puma560_inverse_dynamics_block(p, q + o, qd + o, zero, bias);")
    scalar_b = source.count("puma560_mass_matrix(p, q + s, L + i * puma560_DOF * puma560_DOF);")
    assert blocks == scalar_b == 2  # forward dynamics and its derivatives
    values = _states(robot, seed=27)
    values["tau"] = fast.inverse_dynamics(values["q"], values["qd"], values["qdd"]) - 0.2
    names = ("inverse_dynamics", "forward_dynamics", "forward_dynamics_derivatives")
    _batches_equal_single_calls("puma560", fast, values, names)
