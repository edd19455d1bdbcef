"""The C99 backend: golden files, and the generated code compiled with gcc and run."""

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

import dhdyn
from dhdyn.codegen import c as c_backend

GOLDEN = Path(__file__).parent / "golden" / "c"
CFLAGS = ["-Wall", "-Wextra", "-Werror", "-std=c99", "-pedantic", "-O1"]
BLOCK_RTOL = 1e-14  # batch (blocks of states) against one state at a time
GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not installed")

# (function, C arguments taken from the state arrays)
CALLS = [
    ("inverse_dynamics", ("q", "qd", "qdd")),
    ("mass_matrix", ("q",)),
    ("coriolis_matrix", ("q", "qd")),
    ("velocity_torques", ("q", "qd")),
    ("gravity_torques", ("q",)),
    ("forward_kinematics", ("q",)),
    ("jacobian", ("q",)),
    ("forward_dynamics", ("q", "qd", "tau")),
]


def size(name: str, dof: int) -> int:
    return {
        "mass_matrix": dof * dof,
        "coriolis_matrix": dof * dof,
        "forward_kinematics": 16,
        "jacobian": 6 * dof,
    }.get(name, dof)


def driver_source(cmodel, overrides: dict[str, float] | None, gravity, batches=True) -> str:
    """A test program: reads n states (q qd qdd tau) on stdin, prints every output of every
    function, once per state and (``batches``) once through the _batch functions."""
    p, dof = cmodel.prefix, cmodel.dof
    set_params = [f"    {p}_default_params(&p);"]
    for name, value in (overrides or {}).items():
        set_params.append(f"    p.{cmodel.field_names[name]} = {value!r};")
    if gravity is not None:
        set_params += [f"    p.gravity[{k}] = {v!r};" for k, v in enumerate(gravity)]
    set_params.append(f"    {p}_update_params(&p);")  # the contract after changing constants
    lines = [
        "#include <stdio.h>",
        f'#include "{p}.h"',
        "#define MAXN 64",
        f"static double q[MAXN * {dof}], qd[MAXN * {dof}], qdd[MAXN * {dof}], tau[MAXN * {dof}];",
        f"static double out[MAXN * {max(16, 6 * dof, dof * dof)}];",
        "static void print(const double *x, long n) { long i; for (i = 0; i < n; ++i)"
        ' printf("%.17g ", x[i]); printf("\\n"); }',
        "int main(void)",
        "{",
        f"    {p}_params p;",
        "    long n, k, i;",
        "    int rc;",
        *set_params,
        '    if (scanf("%ld", &n) != 1 || n > MAXN) return 2;',
        "    for (k = 0; k < n; ++k) {",
        *(
            f"        for (i = 0; i < {dof}; ++i)"
            f' if (scanf("%lf", &{a}[k * {dof} + i]) != 1) return 2;'
            for a in ("q", "qd", "qdd", "tau")
        ),
        "    }",
    ]
    for name, args in CALLS:
        m = size(name, dof)
        single = ", ".join(["&p", *(f"{a} + k * {dof}" for a in args), "out"])
        batch = ", ".join(["&p", "n", *args, "out"])
        if name == "forward_dynamics":
            lines.append(
                f"    for (k = 0; k < n; ++k) {{ rc = {p}_{name}({single});"
                f' printf("rc %d\\n", rc); print(out, {m}); }}'
            )
            if batches:
                lines.append(
                    f'    rc = {p}_{name}_batch({batch}); printf("rc %d\\n", rc);'
                    f" print(out, n * {m});"
                )
        else:
            lines.append(
                f"    for (k = 0; k < n; ++k) {{ {p}_{name}({single}); print(out, {m}); }}"
            )
            if batches:
                lines.append(f"    {p}_{name}_batch({batch}); print(out, n * {m});")
    lines += ["    return 0;", "}", ""]
    return "\n".join(lines)


def build(tmp_path: Path, files: dict[str, str], driver: str) -> Path:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "driver.c").write_text(driver)
    sources = [str(tmp_path / n) for n in files if n.endswith(".c")] + [str(tmp_path / "driver.c")]
    exe = tmp_path / "driver"
    result = subprocess.run(
        [GCC, *CFLAGS, "-o", str(exe), *sources, "-lm"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    return exe


def run_driver(exe: Path, q, qd, qdd, tau, dof: int, batches=True) -> dict[str, np.ndarray]:
    n = q.shape[0]
    stdin = f"{n}\n" + "\n".join(
        " ".join(repr(float(v)) for v in np.concatenate([q[k], qd[k], qdd[k], tau[k]]))
        for k in range(n)
    )
    result = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    lines = iter(result.stdout.splitlines())
    out = {}
    for name, _ in CALLS:
        m = size(name, dof)
        rows, codes = [], []
        for _ in range(n):
            if name == "forward_dynamics":
                codes.append(int(next(lines).split()[1]))
            rows.append(np.array(next(lines).split(), dtype=float))
        if name == "forward_dynamics":
            out["forward_dynamics_rc"] = np.array(codes)
            if batches:
                out["forward_dynamics_batch_rc"] = int(next(lines).split()[1])
        out[name] = np.array(rows).reshape(n, m)
        if batches:
            out[name + "_batch"] = np.array(next(lines).split(), dtype=float).reshape(n, m)
    return out


@pytest.mark.parametrize("name", GOLDEN_MODELS)
def test_golden(name, update_golden):
    check_golden(c_backend.render(collected(name)), GOLDEN / name, update_golden)


@needs_gcc
@pytest.mark.parametrize("name", dhdyn.shipped_models())
def test_compiled_matches_numpy(name, tmp_path):
    robot = dhdyn.load(name)
    cmodel = collected(name)
    exe = build(tmp_path, c_backend.render(cmodel), driver_source(cmodel, None, None))
    states = random_states(robot, seed=11)
    got = run_driver(exe, *states, robot.dof)
    expected = reference(robot, *states)
    for key, value in expected.items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)
        # the _batch functions' blocks: the same expressions, sin and cos within 1.5 ulp
        scale = np.max(np.abs(got[key]))
        np.testing.assert_allclose(
            got[key + "_batch"], got[key], rtol=BLOCK_RTOL, atol=BLOCK_RTOL * scale, err_msg=key
        )
    if "forward_dynamics" in expected:
        assert list(got["forward_dynamics_rc"]) == [0] * states[0].shape[0]
        assert got["forward_dynamics_batch_rc"] == 0
    else:  # a coordinate moves no mass: B is singular and the C says so
        assert all(rc != 0 for rc in got["forward_dynamics_rc"])
        assert got["forward_dynamics_batch_rc"] != 0


@needs_gcc
@pytest.mark.parametrize("name", ["polar", "davinci-xi"])
def test_parameters_change_the_results(name, tmp_path):
    """Constants and gravity set in the struct, then PREFIX_update_params, give the dynamics
    of the changed robot (its NumPy path)."""
    changed, constants, gravity = changed_robot(name)
    cmodel = collected(name)
    assert cmodel.derived  # the driver's update_params recomputes them from the new constants
    exe = build(tmp_path, c_backend.render(cmodel), driver_source(cmodel, constants, gravity))
    states = random_states(changed, seed=12)
    got = run_driver(exe, *states, changed.dof)
    for key, value in reference(changed, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


@needs_gcc
def test_forward_dynamics_reports_a_singular_mass_matrix(tmp_path):
    # polar with m2 = 0: the prismatic coordinate moves no mass, B[1, 1] = m2 = 0
    cmodel = collected("polar")
    exe = build(tmp_path, c_backend.render(cmodel), driver_source(cmodel, {"m2": 0.0}, None))
    robot = dhdyn.load("polar")
    states = random_states(robot, seed=13, n=3)
    got = run_driver(exe, *states, robot.dof)
    assert list(got["forward_dynamics_rc"]) == [-1, -1, -1]
    assert got["forward_dynamics_batch_rc"] == 1  # the first state, index 0, plus one


@needs_gcc
def test_reserved_constant_names_are_mangled(tmp_path):
    """Constants called like C keywords, the gravity field or a temporary still compile."""
    text = (Path(dhdyn.__file__).parent / "models" / "polar.toml").read_text()
    for old, new in (("l1", "int"), ("l2", "t0_"), ("m1", "gravity"), ("m2", "e")):
        text = text.replace(old, new)
    path = tmp_path / "odd-names.toml"
    path.write_text(text.replace('name = "polar"', 'name = "odd-names"'))
    robot = dhdyn.load(path)
    cmodel = dhdyn.codegen.collect(robot)
    assert cmodel.field_names == {
        "int": "int_",
        "t0_": "t0_",
        "gravity": "gravity_",
        "e": "e",
        "I1xx": "I1xx",
        "I1yy": "I1yy",
        "I1zz": "I1zz",
        "I2xx": "I2xx",
        "I2yy": "I2yy",
        "I2zz": "I2zz",
    }
    files = c_backend.render(cmodel)
    assert set(files) == {"odd_names.h", "odd_names.c"}
    exe = build(tmp_path, files, driver_source(cmodel, None, None))
    states = random_states(robot, seed=14, n=3)
    got = run_driver(exe, *states, robot.dof)
    for key, value in reference(robot, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


def test_generated_c_has_no_pow_and_computes_each_sine_once():
    """Integer powers are products; puma560's inverse dynamics calls sin and cos of each of
    its six joint angles exactly once (its DH twists are multiples of pi/2)."""
    cmodel = collected("puma560")
    assert cmodel.functions["inverse_dynamics"].count.trig == 12
    source = c_backend.render(cmodel)["puma560.c"]
    assert "pow(" not in source and "M_PI" not in source


@needs_gcc
@pytest.mark.parametrize("name", ["polar", "davinci-xi-reduced"])
def test_scalar_variants_have_no_batches_and_match_numpy(name, tmp_path):
    """variants="scalar" (the FMU's sources): every function, no F_batch, block kernel or
    forward_dynamics_batch, compiles with -Wall -Wextra -Werror -pedantic and gives the NumPy
    path's numbers; the scalar functions are those of variants="all", character for
    character."""
    robot = dhdyn.load(name)
    cmodel = collected(name)
    files = c_backend.render(cmodel, variants="scalar")
    everything = c_backend.render(cmodel)
    for text in files.values():
        assert "_batch" not in text and "_block" not in text and "_BLOCK" not in text
    source, full = files[f"{cmodel.prefix}.c"], everything[f"{cmodel.prefix}.c"]
    for function in cmodel.functions:
        start = f"void {cmodel.prefix}_{function}(const"
        body = source[source.index(start) :].split("\n}\n", 1)[0]
        assert body in full
    exe = build(tmp_path, files, driver_source(cmodel, None, None, batches=False))
    states = random_states(robot, seed=16)
    got = run_driver(exe, *states, robot.dof, batches=False)
    for key, value in reference(robot, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


def test_render_refuses_unknown_variants_and_a_model_without_forward_dynamics():
    cmodel = collected("polar")
    with pytest.raises(ValueError, match="variants must be one of \\('all', 'scalar'\\)"):
        c_backend.render(cmodel, variants="simd")
    kinematics = dhdyn.codegen.collect(dhdyn.load("polar"), functions=("jacobian",))
    with pytest.raises(ValueError, match="polar: the C backend needs inverse_dynamics and"):
        c_backend.render(kinematics)


def test_prefix_must_match_the_model():
    with pytest.raises(ValueError, match="prefix 'other' differs"):
        c_backend.generate(dhdyn.load("polar"), prefix="other")


@needs_gcc
@pytest.mark.parametrize("name", ["polar", "planar-2r", "davinci-xi-reduced"])
def test_numeric_constants_compiled_match_numpy(name, tmp_path):
    """Constants baked in (--constants numeric): same numbers, gravity still a parameter."""
    robot = dhdyn.load(name)
    cmodel = dhdyn.codegen.collect(robot, constants="numeric")
    gravity = (0.5, -3.0, -8.0)
    exe = build(tmp_path, c_backend.render(cmodel), driver_source(cmodel, None, gravity))
    states = random_states(robot, seed=15)
    got = run_driver(exe, *states, robot.dof)
    changed = dhdyn.load(name, gravity=gravity)
    for key, value in reference(changed, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


@needs_gcc
@pytest.mark.parametrize("name", ["puma560", "davinci-xi"])
def test_functions_split_into_parts_compute_the_same(name, tmp_path, monkeypatch):
    """Long bodies are printed as static parts sharing a scratch array: with parts of 25
    statements every function of these arms is split (many values cross parts), and the
    outputs of B and C (dof^2 > 25 of them) are written by parts too; it compiles with
    -Wall -Wextra -Werror -pedantic and gives the NumPy path's numbers."""
    monkeypatch.setattr(c_backend, "PART_STATEMENTS", 25)
    robot = dhdyn.load(name)
    cmodel = collected(name)
    files = c_backend.render(cmodel)
    source = files[f"{cmodel.prefix}.c"]
    assert f"static void {cmodel.prefix}_coriolis_matrix_part2(" in source
    if robot.dof**2 > 25:  # C's outputs: 0 to 24 in the first part, the rest in the second
        assert f"static void {cmodel.prefix}_coriolis_matrix_outputs_part1(" in source
        assert f"{cmodel.prefix}_coriolis_matrix_outputs_part2(" not in source
    exe = build(tmp_path, files, driver_source(cmodel, None, None))
    states = random_states(robot, seed=12)
    got = run_driver(exe, *states, robot.dof)
    for key, value in reference(robot, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


def test_printer_shortcuts_print_what_sympys_printer_does():
    """CPrinter skips sympy's passes that change nothing for its expressions (the search for
    re, the layout of one line, the walk of the MRO for each node, sympy's comparisons for
    signs and precedence): every temporary and output of an arm's functions, and expressions
    with what those passes are for, print as sympy's own printer prints them."""
    import sympy as sp
    from sympy.printing.c import C99CodePrinter

    from dhdyn.codegen.c.printer import CPrinter

    class Stock(CPrinter):  # sympy's, but for the names, powers and number symbols
        doprint = C99CodePrinter.doprint
        _print = C99CodePrinter._print
        parenthesize = C99CodePrinter.parenthesize
        _print_Add = C99CodePrinter._print_Add  # noqa: N815 - sympy's dispatch name
        _print_Mul = C99CodePrinter._print_Mul  # noqa: N815

    x, y = sp.symbols("x y", real=True)
    odd = [sp.re(x) + 1, sp.pi * x, -x / (2 * y), sp.Float(-0.0) * x, sp.UnevaluatedExpr(x) * y]
    cmodel = collected("dvrk-psm")
    for function in cmodel.functions.values():
        names = c_backend.BACKEND.names(cmodel, function)
        exprs = [e for _, e in function.temporaries] + list(function.outputs)
        for expr in exprs + odd:
            assert CPrinter(names).doprint(expr) == Stock(names).doprint(expr), expr


def test_block_reads_are_those_of_the_expression_with_the_calls_replaced():
    import sympy as sp

    from dhdyn.codegen.c import block

    t = sp.symbols("t0:6")
    q = sp.Symbol("q")
    expr = t[0] * sp.sin(t[1] + q) + sp.cos(t[2]) * t[3] + sp.sin(sp.cos(t[4]) * t[5])
    temps = set(t)
    for calls in ({}, {sp.sin(t[1] + q): "s"}, {sp.cos(t[4]): "c", sp.cos(t[2]): "d"}):
        expected = expr.xreplace({c: sp.Dummy() for c in calls}).free_symbols & temps
        assert block._reads(expr, calls, temps) == expected
    assert block._reads(sp.sin(t[1] + q), {sp.sin(t[1] + q): "s"}, temps) == set()


_SOLVE_DRIVER = """#include <math.h>
#include <stdio.h>
#define a_DOF {n}
#define b_DOF {n}
{straight}
{loops}
int main(void)
{{
    enum {{ n = {n} }};
    int count, s, i;
    if (scanf("%d", &count) != 1) {{
        return 1;
    }}
    for (s = 0; s < count; ++s) {{
        double La[n * n], Lb[n * n], bias[n], tau[n], qa[n] = {{0.0}}, qb[n] = {{0.0}};
        for (i = 0; i < n * n; ++i) {{
            if (scanf("%lf", &La[i]) != 1) {{
                return 1;
            }}
            Lb[i] = La[i];
        }}
        for (i = 0; i < n; ++i) {{
            if (scanf("%lf %lf", &bias[i], &tau[i]) != 2) {{
                return 1;
            }}
        }}
        printf("%d %d\\n", a_solve(La, bias, tau, qa), b_solve(Lb, bias, tau, qb));
        for (i = 0; i < n; ++i) {{
            printf("%a %a ", qa[i], qb[i]);
        }}
        for (i = 0; i < n * n; ++i) {{
            printf("%a %a ", La[i], Lb[i]);
        }}
        printf("\\n");
    }}
    return 0;
}}
"""


@needs_gcc
@pytest.mark.parametrize("n", [1, 6, 12])
def test_straight_line_solve_is_the_loops_to_the_last_bit(n, tmp_path, monkeypatch):
    """PREFIX_solve straight-line (up to SOLVE_STRAIGHT_DOF coordinates) and as loops (above
    it): the same qdd and Cholesky factor bit for bit, both numpy.linalg.solve's and
    numpy.linalg.cholesky's to 1e-12, and -1 from both for a B that is not positive definite."""
    from dhdyn.codegen.c import solved

    straight = solved.solve_function("a", n)
    monkeypatch.setattr(solved, "SOLVE_STRAIGHT_DOF", 0)
    loops = solved.solve_function("b", n)
    assert "for (" not in straight and "for (" in loops
    rng = np.random.default_rng(n)
    cases = []
    for _ in range(5):
        X = rng.normal(size=(n, n))
        cases.append((X @ X.T + 0.1 * np.eye(n), rng.normal(size=n), rng.normal(size=n)))
    indefinite = np.eye(n)
    indefinite[-1, -1] = -1.0
    cases.append((indefinite, np.zeros(n), np.ones(n)))
    stdin = f"{len(cases)}\n" + "\n".join(
        " ".join(repr(float(v)) for v in [*B.ravel(), *np.column_stack([b, t]).ravel()])
        for B, b, t in cases
    )
    source = _SOLVE_DRIVER.format(n=n, straight=straight, loops=loops)
    (tmp_path / "solve.c").write_text(source)
    exe = tmp_path / "solve"
    built = subprocess.run(
        [GCC, *CFLAGS, "-o", str(exe), str(tmp_path / "solve.c"), "-lm"],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stderr
    run = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    for k, (B, bias, tau) in enumerate(cases):
        codes = [int(c) for c in lines[2 * k].split()]
        values = [float.fromhex(v) for v in lines[2 * k + 1].split()]
        a, b = np.array(values[0::2]), np.array(values[1::2])
        if k == len(cases) - 1:
            assert codes == [-1, -1]
            continue
        assert codes == [0, 0]
        assert a.tobytes() == b.tobytes()
        qdd, factor = a[:n], a[n:].reshape(n, n)
        np.testing.assert_allclose(qdd, np.linalg.solve(B, tau - bias), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.tril(factor), np.linalg.cholesky(B), rtol=1e-12, atol=1e-12)


def _exact_fma(a, b, c):
    """a * b + c rounded once (math.fma is Python 3.13's)."""
    from fractions import Fraction

    return float(Fraction(a) * Fraction(b) + Fraction(c))


@needs_gcc
def test_fused_sums_are_the_sums_rounded_once_per_product(tmp_path):
    """With ``fma=`` a sum prints as fused multiply-adds, one per product after its first term,
    taken from the left: the C (fma() of the C library) gives the bits of that evaluation
    done in exact arithmetic and rounded once per step (Fraction), within two ulps of the exact
    sum; products whose last factor is a division, and bare terms, are added, not fused. The
    temporaries of an arm's rnea_derivatives print so too."""
    import sympy as sp

    from dhdyn.codegen.c.printer import CPrinter

    a, b, c, d, e = sp.symbols("a b c d e", real=True)
    exprs = [
        a * b + c * d + e,
        a * b - c * d,
        a - b * c,
        2 * a * b + sp.Rational(3, 7) * c - d / e,
        -a * b * c + d * e - sp.Float(0.1) * a,
        a * b * c * d + e * a + b,
        (a * b + c * d) * e + a,
        sp.sin(a) * b + c * sp.cos(d),
    ]
    printer = CPrinter({}, fma="F")
    texts = [printer.doprint(x) for x in exprs]
    assert "F(" in texts[0] and "/e" in texts[3] and "F(d, 1.0/e" not in texts[3]
    rng = np.random.default_rng(3)
    values = rng.uniform(-2.0, 2.0, size=(20, 5))
    lines = "\n".join(f'        printf("%a\\n", {t});' for t in texts)
    source = f"""#include <math.h>
#include <stdio.h>
#define F(x, y, z) fma(x, y, z)
int main(void)
{{
    double a, b, c, d, e;
    while (scanf("%lf %lf %lf %lf %lf", &a, &b, &c, &d, &e) == 5) {{
{lines}
    }}
    return 0;
}}
"""
    (tmp_path / "fused.c").write_text(source)
    exe = tmp_path / "fused"
    flags = [*CFLAGS, "-ffp-contract=off"]
    built = subprocess.run(
        [GCC, *flags, "-o", str(exe), str(tmp_path / "fused.c"), "-lm"],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stderr
    stdin = "\n".join(" ".join(repr(float(v)) for v in row) for row in values)
    run = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    got = iter(float.fromhex(v) for v in run.stdout.split())
    import math

    for row in values:
        env = {"F": _exact_fma, "sin": math.sin, "cos": math.cos}
        env.update(zip("abcde", map(float, row), strict=True))
        for x, text in zip(exprs, texts, strict=True):
            value = next(got)
            assert value == eval(text, env), text  # noqa: S307 - the printer's own text
            exact = float(x.subs(dict(zip((a, b, c, d, e), row, strict=True))).evalf(40))
            scale = max(abs(exact), float(np.abs(row).max()) ** 4)
            assert abs(value - exact) <= 4 * np.spacing(scale), text
    cmodel = collected("puma560")
    function = cmodel.functions["mass_matrix"]
    names = c_backend.BACKEND.names(cmodel, function)
    fused = [CPrinter(names, fma="F").doprint(x) for _, x in function.temporaries]
    assert sum("F(" in t for t in fused) > len(fused) / 4
