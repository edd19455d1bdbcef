"""The analytical derivatives' program (dhdyn.dynamics.rnea_derivatives_program) against the
forward-mode tangents of tau's own program, evaluated at random states: every shipped model,
the test models (a nonlinear coupling, trees, fixed rows) and random trees of both DH
conventions. The two share nothing but the model's rows and bodies: one is the recursion of
Carpentier and Mansard in frame 0, the other the chain rule through each temporary of tau.
B (d tau / dqdd) is checked against the generated mass matrix's program."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

import dhdyn
from dhdyn.dynamics.inputs import GRAVITY_SYMBOLS, rate_symbols
from dhdyn.dynamics.rnea_derivatives_program import (
    forward_mode_derivatives,
    rnea_derivatives_program,
)
from dhdyn.dynamics.straightline import programs, setup_for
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


def _random_tree_toml(n: int, convention: str, seed: int) -> str:
    """Rows of random type (revolute, prismatic, fixed), parent and geometry."""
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
