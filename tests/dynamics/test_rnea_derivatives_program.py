"""The analytical derivatives' program (dhdyn.dynamics.rnea_derivatives_program) against the
forward-mode tangents of tau's own program, evaluated at random states: every shipped model,
the test models (a nonlinear coupling, trees, fixed rows) and random trees of both DH
conventions. The two share nothing but the model's rows and bodies: one is the recursion of
Carpentier and Mansard in frame 0, the other the chain rule through each temporary of tau.
B (d tau / dqdd) is checked against the generated mass matrix's program.

Its velocity part, C = (1/2) d tau / d qd (``coriolis_from_derivatives``), is checked against
the other recording of C (one forward-mode tangent pass of the Newton-Euler recursion per
coordinate, in DH frames), the NumPy path's C (dual numbers) and, independently of dhdyn,
the Christoffel symbols of the Lagrangian oracle's mass matrix and its velocity terms."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from oracles.lagrange import LagrangeOracle
from sympy.printing.pycode import PythonCodePrinter

import dhdyn
from dhdyn.dynamics.inputs import GRAVITY_SYMBOLS, rate_symbols
from dhdyn.dynamics.rnea_derivatives_program import (
    coriolis_from_derivatives,
    rnea_derivatives_program,
)
from dhdyn.dynamics.straightline import (
    coriolis_program,
    forward_mode_derivatives,
    programs,
    setup_for,
)
from dhdyn.io.model_files import shipped_models

RTOL = 1e-10
DATA = Path(__file__).resolve().parents[1] / "data"
TEST_MODELS = ("nonlinear-coupling", "tree-two-branches", "fixed-hub-tree", "scara")


def _function(program, outputs, inputs):
    """``outputs`` of ``program`` as a Python function of ``inputs`` (floats)."""
    printer = PythonCodePrinter({"fully_qualified_modules": True})
    names = {s: sp.Symbol(f"x{k}") for k, s in enumerate(inputs)}
    names |= {s: sp.Symbol(f"w{k}") for k, s in enumerate(program.assignments)}
    lines = [
        f"    {names[s]} = {printer.doprint(sp.sympify(e).xreplace(names))}"
        for s, e in program.needed(outputs)
    ]
    text = ", ".join(printer.doprint(sp.sympify(e).xreplace(names)) for e in outputs)
    args = ", ".join(f"x{k}" for k in range(len(inputs)))
    env = {"math": math}
    exec("\n".join([f"def f({args}):", *lines, f"    return [{text}]"]), env)  # noqa: S102
    return lambda values: np.array(env["f"](*(float(values[s]) for s in inputs)), dtype=float)


def _inputs(model, constants: str, rng) -> dict:
    qd_symbols, qdd_symbols = rate_symbols(model)
    q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, model.dof))
    values = dict(zip(model.q, q, strict=True))
    values |= dict(zip(qd_symbols, qd, strict=True)) | dict(zip(qdd_symbols, qdd, strict=True))
    values |= dict(zip(GRAVITY_SYMBOLS, model.gravity, strict=True))
    if constants == "symbolic":
        values |= {model.constant_symbols[k]: v for k, v in model.constants.items()}
    return values


def _check(model, constants: str, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    dof = model.dof
    program, dq, dqd, B = rnea_derivatives_program(setup_for(model, constants, "symbolic"))
    reference, rdq, rdqd = forward_mode_derivatives(model, constants, "symbolic")
    mass, rB = programs(model, constants, "symbolic", ("mass_matrix",))["mass_matrix"]
    inputs = list(_inputs(model, constants, rng))
    analytical = _function(program, dq + dqd + B, inputs)
    forward = _function(reference, rdq + rdqd, inputs)
    mass_matrix = _function(mass, rB, inputs)
    for _ in range(3):
        values = _inputs(model, constants, rng)
        got = analytical(values)
        expected = np.concatenate([forward(values), mass_matrix(values)])
        scale = max(1.0, np.abs(expected).max())
        worst = np.abs(got - expected).max() / scale
        assert worst <= RTOL, f"{model.name} ({constants}): {worst:.2e} of {3 * dof * dof}"


@pytest.mark.parametrize("name", shipped_models())
def test_shipped_models(name):
    _check(dhdyn.load(name).model, "symbolic")


@pytest.mark.parametrize("name", ["puma560-drives", "dvrk-psm-si-gc", "davinci-xi"])
def test_numeric_constants(name):
    """Constants folded in, as the compiled path builds them; drives, modified DH, coupling."""
    _check(dhdyn.load(name).model, "numeric")


@pytest.mark.parametrize("name", TEST_MODELS)
def test_test_models(name):
    _check(dhdyn.load(str(DATA / f"{name}.toml")).model, "symbolic")


def _random_tree_toml(n: int, convention: str, seed: int, parents: str = "tree") -> str:
    """Rows of random type (revolute, prismatic, fixed), parent and geometry; with
    ``parents="chain"`` every row's parent is the row before."""
    rng = np.random.default_rng(seed)
    kinds = [str(k) for k in rng.choice(["revolute", "revolute", "prismatic", "fixed"], size=n)]
    kinds[0] = "revolute"
    coordinates = [f"q{i + 1}" for i, k in enumerate(kinds) if k != "fixed"]
    quoted = ", ".join(f'"{c}"' for c in coordinates)
    lines = [
        f'name = "random-tree-{n}-{convention}"',
        f'convention = "{convention}"',
        f"coordinates = [{quoted}]",
        "gravity = [0.3, -0.2, -9.81]",
    ]
    names = []
    for i, kind in enumerate(kinds):
        a, d, offset = (float(x) for x in rng.uniform(-0.4, 0.4, 3))
        alpha = float(rng.uniform(-math.pi, math.pi))
        theta, dd = f"{offset!r}", f"{d!r}"
        if kind == "revolute":
            theta = f"q{i + 1} + {offset!r}"
        elif kind == "prismatic":
            dd = f"q{i + 1} + {d!r}"
        if i == 0:
            parent = "base"
        elif parents == "chain":
            parent = names[-1]
        else:  # mostly the row before: deep branches
            parent = names[-1] if rng.uniform() < 0.7 else str(rng.choice(["base", *names]))
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertia = 0.01 * Q @ np.diag(rng.uniform(1.0, 1.5, 3)) @ Q.T
        entries = (inertia[0, 0], inertia[1, 1], inertia[2, 2])
        entries += (inertia[0, 1], inertia[0, 2], inertia[1, 2])
        com = ", ".join(f'"{float(c)!r}"' for c in rng.uniform(-0.1, 0.1, 3))
        names.append(f"row{i + 1}")
        lines += [
            "",
            "[[joints]]",
            f'name = "row{i + 1}"',
            f'type = "{kind}"',
            f'parent = "{parent}"',
            f'd = "{dd}"',
            f'theta = "{theta}"',
            f'a = "{a!r}"',
            f'alpha = "{alpha!r}"',
            f'mass = "{float(rng.uniform(0.5, 3.0))!r}"',
            f"com = [{com}]",
            f"inertia = [{', '.join(f'{chr(34)}{float(e)!r}{chr(34)}' for e in entries)}]",
        ]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("convention", ["standard", "modified"])
@pytest.mark.parametrize("seed", [1, 2])
def test_random_trees(convention, seed, tmp_path):
    """Trees of revolute, prismatic and fixed rows (a chain where every parent is the row
    before is one of them)."""
    path = tmp_path / "tree.toml"
    path.write_text(_random_tree_toml(9, convention, seed))
    model = dhdyn.load(str(path)).model
    parents = [j.parent for j in model.joints]
    assert len(set(parents)) < len(parents), "a tree: some row has a sibling"
    _check(model, "numeric", seed)


def test_constant_angles_are_numbers(tmp_path):
    """With the constants substituted, no sin or cos of a number is left in the program (a
    random tree's twists alpha are not special angles: sympy keeps sin(0.31...) unevaluated),
    while the joints' own sin and cos stay; the values are checked by test_random_trees."""
    path = tmp_path / "tree.toml"
    path.write_text(_random_tree_toml(6, "standard", 3))
    model = dhdyn.load(str(path)).model
    program, dq, dqd, B = rnea_derivatives_program(setup_for(model, "numeric", "symbolic"))
    calls = set()
    for _, expr in program.needed(dq + dqd + B):
        calls |= sp.sympify(expr).atoms(sp.sin, sp.cos)
    assert calls, "the joints' angles"
    assert all(not c.args[0].is_number for c in calls), sorted(map(str, calls))


# --- C = (1/2) d tau / d qd --------------------------------------------------------------------
C_RTOL = 1e-12  # two recordings of one C: rounding only
EXACT_TOL = 1e-9  # identities that hold exactly up to rounding (the oracle's own sums)
FD_STEP = 1e-5  # central differences of B: truncation ~ h^2 |B'''| ~ 1e-10, rounding ~ eps / h
FD_TOL = 1e-7
C_MODELS = (
    "dvrk-psm",  # the parallelogram's coupling, modified DH, fixed rows, drives (C has none)
    "davinci-xi",  # coupled, standard DH
    "panda",  # modified DH: where the derivatives give fewer operations
    "puma560",
)


def _state(model, values):
    qd_symbols, _ = rate_symbols(model)
    return [values[s] for s in model.q], [values[s] for s in qd_symbols]


def _check_coriolis(robot, constants: str, seed: int = 0) -> None:
    """C of the derivatives against C of the tangents and the NumPy path's C."""
    model = robot.model
    rng = np.random.default_rng(seed)
    program, C = coriolis_from_derivatives(setup_for(model, constants, "symbolic"))
    reference, rC = coriolis_program(setup_for(model, constants, "symbolic"), "tangents")
    inputs = list(_inputs(model, constants, rng))
    derivatives, tangents = _function(program, C, inputs), _function(reference, rC, inputs)
    for _ in range(3):
        values = _inputs(model, constants, rng)
        got = derivatives(values)
        numpy_C = robot.coriolis_matrix(*_state(model, values)).ravel()
        scale = max(1.0, np.abs(numpy_C).max())
        for expected in (tangents(values), numpy_C):
            worst = np.abs(got - expected).max() / scale
            assert worst <= C_RTOL, f"{model.name} ({constants}): {worst:.2e}"


@pytest.mark.parametrize("constants", ["numeric", "symbolic"])
@pytest.mark.parametrize("name", C_MODELS)
def test_coriolis_shipped_models(name, constants):
    _check_coriolis(dhdyn.load(name), constants)


@pytest.mark.parametrize("name", [*TEST_MODELS, "spatial-rpr-modified"])
def test_coriolis_test_models(name):
    """A nonlinear coupling (the chain rule's M d (Jdot qd) / d qd), trees, fixed rows,
    modified DH with a prismatic row."""
    _check_coriolis(dhdyn.load(str(DATA / f"{name}.toml")), "symbolic")


@pytest.mark.parametrize("parents", ["chain", "tree"])
@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_coriolis_random_rows(parents, convention, tmp_path):
    """Random revolute, prismatic and fixed rows, as a chain and as a tree."""
    path = tmp_path / "rows.toml"
    path.write_text(_random_tree_toml(8, convention, 4, parents))
    robot = dhdyn.load(str(path))
    kinds = {j.type.kind.coordinate_kind for j in robot.model.joints}
    assert {"revolute", "prismatic", None} <= kinds, kinds
    _check_coriolis(robot, "numeric", 4)


@pytest.mark.parametrize("name", ["puma560", "dvrk-psm"])
def test_coriolis_symbolic_constants_at_other_values(name):
    """Symbolic constants are the programs' inputs: the two recordings agree at values
    other than the file's too."""
    model = dhdyn.load(name).model
    rng = np.random.default_rng(5)
    program, C = coriolis_from_derivatives(setup_for(model, "symbolic", "symbolic"))
    reference, rC = coriolis_program(setup_for(model, "symbolic", "symbolic"), "tangents")
    inputs = list(_inputs(model, "symbolic", rng))
    derivatives, tangents = _function(program, C, inputs), _function(reference, rC, inputs)
    for _ in range(3):
        values = _inputs(model, "symbolic", rng)
        for symbol in model.constant_symbols.values():
            values[symbol] *= rng.uniform(0.5, 1.5)
        got, expected = derivatives(values), tangents(values)
        worst = np.abs(got - expected).max() / max(1.0, np.abs(expected).max())
        assert worst <= C_RTOL, f"{name}: {worst:.2e}"


def _mass_matrix_derivatives(oracle, q):
    """dB/dq_k of the oracle by central differences, shape (dof, dof, dof), k last."""
    dof = len(q)
    out = np.empty((dof, dof, dof))
    for k, e in enumerate(np.eye(dof)):
        plus, minus = oracle.mass_matrix(q + FD_STEP * e), oracle.mass_matrix(q - FD_STEP * e)
        out[:, :, k] = (plus - minus) / (2 * FD_STEP)
    return out


@pytest.mark.parametrize(
    "name", ["dvrk-psm", "tree-two-branches.toml", "spatial-rpr-modified.toml", "random"]
)
def test_coriolis_from_derivatives_is_christoffel(name, tmp_path):
    """Against the Lagrangian oracle (tests/oracles/lagrange.py, no dhdyn code): C_ij =
    sum_k Gamma_ijk qd_k of its B, C qd = its velocity terms, and Bdot - 2C skew-symmetric
    with Bdot of the generated mass matrix's program."""
    if name == "random":
        path = tmp_path / "rows.toml"
        path.write_text(_random_tree_toml(6, "standard", 6, "chain"))
        name = str(path)
    elif name.endswith(".toml"):
        name = str(DATA / name)
    model = dhdyn.load(name).rigid_body().model
    dof = model.dof
    oracle = LagrangeOracle(model)
    rng = np.random.default_rng(6)
    program, C = coriolis_from_derivatives(setup_for(model, "numeric", "symbolic"))
    mass, B = programs(model, "numeric", "symbolic", ("mass_matrix",))["mass_matrix"]
    inputs = list(_inputs(model, "numeric", rng))
    coriolis, mass_matrix = _function(program, C, inputs), _function(mass, B, inputs)
    for _ in range(2):
        values = _inputs(model, "numeric", rng)
        q, qd = (np.array(x) for x in _state(model, values))
        got = coriolis(values).reshape(dof, dof)
        dB = _mass_matrix_derivatives(oracle, q)
        gamma = 0.5 * (dB + np.einsum("ikj->ijk", dB) - np.einsum("jki->ijk", dB))
        np.testing.assert_allclose(got, np.einsum("ijk,k->ij", gamma, qd), atol=FD_TOL)
        phi = oracle.inverse_dynamics(q, qd, np.zeros(dof))
        phi -= oracle.inverse_dynamics(q, np.zeros(dof), np.zeros(dof))
        np.testing.assert_allclose(got @ qd, phi, atol=EXACT_TOL)
        moved = [dict(values) for _ in range(2)]
        for sign, state in zip((1, -1), moved, strict=True):
            state |= {s: values[s] + sign * FD_STEP * v for s, v in zip(model.q, qd, strict=True)}
        Bdot = (mass_matrix(moved[0]) - mass_matrix(moved[1])).reshape(dof, dof) / (2 * FD_STEP)
        N = Bdot - 2 * got
        np.testing.assert_allclose(N, -N.T, atol=FD_TOL)
