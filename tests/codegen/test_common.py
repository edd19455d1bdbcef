"""Expression collection, operation counts, names and backend discovery."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import sympy as sp
from codegen_support import collected

import dhdyn
from dhdyn.codegen import backend, collect, count_operations, generate, languages
from dhdyn.codegen.common import EXPRESSION_FUNCTIONS, field_names, prefix_from_name
from dhdyn.text import short_hash

x, y, z = sp.symbols("x y z")


@pytest.mark.parametrize(
    ("expr", "expected"),
    [
        (x + y + z, dict(adds=2)),
        (x - y, dict(adds=1)),
        (-x, {}),  # a sign folds into the enclosing add
        (2 * x * y, dict(mults=2)),
        (x / y, dict(divs=1)),
        (x / (y * z), dict(mults=1, divs=1)),
        (x**3, dict(mults=2)),
        (1 / x**2, dict(mults=1, divs=1)),
        (sp.Rational(1, 2) * x, dict(mults=1)),
        (sp.sin(x) * sp.cos(y), dict(mults=1, trig=2)),
        (sp.sqrt(x + y), dict(adds=1, other=1)),
    ],
)
def test_count_operations_by_hand(expr, expected):
    counted = count_operations([], [expr]).as_dict()
    full = {**dict(adds=0, mults=0, divs=0, trig=0, other=0), **expected}
    full["total"] = sum(full.values())
    assert counted == full


def test_count_operations_adds_temporaries_and_outputs():
    t0 = sp.Symbol("t0_")
    count = count_operations([(t0, sp.sin(x) + y)], [t0 * x, t0 * y])
    assert (count.adds, count.mults, count.trig) == (1, 2, 1)


def test_cse_shares_work_across_all_outputs_of_a_function():
    """B's symmetric pair is one expression; sin/cos of the polar joint angle appear once."""
    cmodel = collected("davinci-xi")
    B = cmodel.functions["mass_matrix"]
    dof = cmodel.dof
    for i in range(dof):
        for j in range(i):
            assert B.outputs[i * dof + j] == B.outputs[j * dof + i]
    tau = collected("polar").functions["inverse_dynamics"]
    assert tau.count.trig == 2  # sin(theta1), cos(theta1)


def test_generated_cost_is_below_a_general_rnea():
    """puma560 with symbolic parameters: below the 852 mults + 738 adds of a general
    recursive Newton-Euler for six joints (Luh, Walker and Paul)."""
    count = collected("puma560").functions["inverse_dynamics"].count
    assert count.mults < 852 and count.adds < 738


def test_numeric_constants_substitute_and_fold():
    robot = dhdyn.load("polar")
    numeric = collect(robot, constants="numeric", functions=("inverse_dynamics",))
    f = numeric.functions["inverse_dynamics"]
    constants = set(numeric.constant_symbols.values())
    assert not constants & f.free_symbols()
    assert f.count.total <= collected("polar").functions["inverse_dynamics"].count.total


def test_operation_counts_api():
    counts = dhdyn.codegen.operation_counts(dhdyn.load("polar"), functions=["mass_matrix"])
    assert list(counts) == ["mass_matrix"]
    assert counts["mass_matrix"] == collected("polar").functions["mass_matrix"].count.as_dict()


def test_collect_rejects_bad_arguments():
    robot = dhdyn.load("polar")
    with pytest.raises(ValueError, match="constants must be one of"):
        collect(robot, constants="exact")
    with pytest.raises(ValueError, match=r"unknown function\(s\) \['energy'\]"):
        collect(robot, functions=["energy"])


def test_names():
    assert prefix_from_name("davinci-xi") == "davinci_xi"
    # a name that is not a plain identifier is cleaned, starts with a letter (MATLAB needs
    # one) and carries a hash of the original, so two names never share a prefix
    assert prefix_from_name("6dof arm") == "m_6dof_arm_" + short_hash("6dof arm")
    assert prefix_from_name("6dof_arm") != prefix_from_name("6dof arm")
    assert field_names(["e", "b", "int", "gravity", "end", "_x", "derived"]) == {
        "e": "e",
        "b": "b",
        "int": "int_",
        "gravity": "gravity_",
        "end": "end_",
        "_x": "k_x",
        "derived": "derived_",  # the struct's array of derived constants
    }
    with pytest.raises(ValueError, match="constants 'int' and 'int_' would both be called 'int_'"):
        field_names(["int", "int_"])


def test_backends_are_discovered_by_folder():
    assert languages() == ["c", "matlab", "python"]
    assert backend("c").LANGUAGE == "c"
    with pytest.raises(ValueError, match="unknown code generation language 'fortran'"):
        backend("fortran")


DIGEST = """
import hashlib, sys
import dhdyn
from dhdyn.codegen import generate
for language in ("c", "matlab", "python"):
    for name, text in sorted(generate(dhdyn.load(sys.argv[1]), language).items()):
        print(language, name, hashlib.sha256(text.encode()).hexdigest())
"""


@pytest.mark.parametrize("name", ["planar-2r", "davinci-xi-reduced"])
def test_generation_is_deterministic(name):
    """Two fresh processes with different string hashing give byte-identical files."""
    runs = []
    for seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        result = subprocess.run(
            [sys.executable, "-c", DIGEST, name],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert result.returncode == 0, result.stderr
        runs.append(result.stdout)
    assert runs[0] == runs[1]
    assert len(runs[0].splitlines()) == 2 + 10 + 1  # .c/.h, ten .m files, one .py
    for language in ("c", "matlab", "python"):
        for text in generate(dhdyn.load(name), language).values():
            assert "do not edit" in text and f"{name}.toml" in text


def test_expression_functions_cover_the_c_api():
    assert EXPRESSION_FUNCTIONS == (
        "inverse_dynamics",
        "mass_matrix",
        "coriolis_matrix",
        "velocity_torques",
        "gravity_torques",
        "forward_kinematics",
        "jacobian",
    )


def test_puma560_symbolic_inverse_dynamics_is_under_700_operations_per_state():
    """Issue 14's target (SymPyBotics: 845 with symbolic inertials): what reads only the
    constants is hoisted into the derived constants, paid once per parameter set."""
    robot = dhdyn.load("puma560")
    counts = dhdyn.codegen.operation_counts(robot, constants="symbolic")
    assert counts["inverse_dynamics"]["total"] < 700
    cmodel = collect(robot, constants="symbolic")
    assert 0 < cmodel.derived_count.total < counts["inverse_dynamics"]["total"]


def test_derived_constants_read_only_constants_and_are_hoisted_completely():
    cmodel = collected("davinci-xi")
    constants = set(cmodel.constant_symbols.values())
    derived = [s for s, _ in cmodel.derived]
    assert derived == [sp.Symbol(f"d{k}_") for k in range(len(derived))]
    seen: set = set()
    for sym, expr in cmodel.derived:  # each reads constants and earlier derived constants
        assert expr.free_symbols <= constants | seen, sym
        seen.add(sym)
    assert len({e for _, e in cmodel.derived}) == len(derived)  # shared, never repeated
    for f in cmodel.functions.values():  # no code is left that reads only parameters
        for sym, expr in f.temporaries:  # (by induction: earlier temporaries read the state)
            assert expr.free_symbols - constants - seen, (f.name, sym)
        for expr in f.outputs:  # a constant output is one symbol, possibly negated
            assert expr.is_Atom or (-expr).is_Atom or expr.free_symbols - constants - seen
    numeric = collect(dhdyn.load("davinci-xi"), constants="numeric")
    assert numeric.derived == () and numeric.derived_count.total == 0


def test_the_derivatives_are_their_own_program(monkeypatch):
    """The derivatives of tau are the analytical recursion's program, not tangents of tau's:
    collect records tau's program for inverse_dynamics alone, and the derivatives' code is
    the same whether or not inverse_dynamics is collected beside them."""
    from dhdyn.codegen import common
    from dhdyn.dynamics import straightline

    robot = dhdyn.load("planar-2r")
    derivatives = ("dtau_dq", "dtau_dqd", "rnea_derivatives")
    recorded = []
    program = straightline.inverse_dynamics_program

    def counted(*args, **kwargs):
        recorded.append(args)
        return program(*args, **kwargs)

    monkeypatch.setattr(straightline, "inverse_dynamics_program", counted)
    # numeric constants: no derived constants, whose names depend on what else is collected
    shared = common._collect(robot, "numeric", ("inverse_dynamics", "mass_matrix", *derivatives))
    assert len(recorded) == 1
    alone = common._collect(robot, "numeric", derivatives)
    assert len(recorded) == 1
    for name in derivatives:
        assert shared.functions[name] == alone.functions[name]
    stacked = alone.functions["rnea_derivatives"]
    assert stacked.shape == (3 * robot.dof, robot.dof)
    assert stacked.outputs[: robot.dof**2] == alone.functions["dtau_dq"].outputs
