"""The straight-line programs (dhdyn.dynamics.straightline) against the NumPy path.

Every generated function comes from these programs; here they are compiled (the C backend)
for models that exercise what the shipped golden models do not: trees, modified DH with a
prismatic row, a nonlinear coupling, fixed rows given by an origin, base and tool, drives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import dhdyn
from dhdyn.codegen import common
from dhdyn.codegen.compiled import compile_robot
from dhdyn.dynamics import straightline as sl
from dhdyn.dynamics.rnea_derivatives_program import coriolis_from_derivatives
from dhdyn.errors import DhdynError

DATA = Path(__file__).resolve().parents[1] / "data"
RTOL = 1e-10
MODELS = (
    "puma560-drives",
    str(DATA / "tree-two-branches.toml"),
    str(DATA / "spatial-rpr-modified.toml"),
    str(DATA / "nonlinear-coupling.toml"),
    str(DATA / "fixed-hub-tree.toml"),
)
METHODS = (
    ("inverse_dynamics", 3),
    ("mass_matrix", 1),
    ("coriolis_matrix", 2),
    ("velocity_torques", 2),
    ("gravity_torques", 1),
    ("forward_kinematics", 1),
    ("jacobian", 1),
    ("forward_dynamics", 3),
)


@pytest.mark.parametrize("name", MODELS, ids=lambda n: Path(n).stem)
def test_generated_functions_match_numpy(name, tmp_path):
    robot = dhdyn.load(name)
    fast = compile_robot(robot, cache=tmp_path)
    rng = np.random.default_rng(7)
    states = rng.uniform(-1.0, 1.0, (3, 4, robot.dof))
    for method, n_args in METHODS:
        got = getattr(fast, method)(*states[:n_args])
        want = getattr(robot, method)(*states[:n_args])
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale, err_msg=method)


def test_equal_definitions_share_one_temporary_and_signs_are_free():
    x, y = sp.symbols("x y")
    program = sl.Program()
    a = program.bind(x * y + 1)
    assert program.bind(x * y + 1) is a
    assert program.bind(-x * y - 1) == -a
    assert program.bind(x) == x and program.bind(-y) == -y
    assert len(program.assignments) == 1
    assert program.expand([a * 2]) == [2 * (x * y + 1)]


def test_a_derivation_past_the_limit_says_so():
    program = sl.Program(limit=3)
    x = sp.Symbol("x")
    for k in range(3):
        program.bind(x + k + 1)
    with pytest.raises(DhdynError, match="more than 3 temporaries"):
        program.bind(x + 10)


def test_progress_is_reported_per_column():
    lines = []
    robot = dhdyn.load("planar-2r")
    setup = sl.setup_for(robot.model, "numeric", progress=lines.append)
    sl.mass_matrix_program(setup)
    sl.coriolis_program(setup)
    assert [ln.split(": ")[1].split(" (")[0] for ln in lines] == [
        "B column 1/2",
        "B column 2/2",
        "C from d tau / d qd",  # a small model's C is recorded both ways
        "C column 1/2",
        "C column 2/2",
    ]


@pytest.mark.parametrize("constants", ["numeric", "symbolic"])
def test_coriolis_program_keeps_the_recording_of_fewer_operations(constants):
    """puma560's kind geometry folds in the DH frames of the tangents; panda's (modified DH)
    gives the derivatives in frame 0 fewer operations: each keeps its smaller count."""
    kept = {}
    for name in ("puma560", "panda"):
        model = dhdyn.load(name).model
        counts = {}
        for method in ("tangents", "derivatives"):
            program, C = sl.coriolis_program(sl.setup_for(model, constants), method)
            counts[method] = program.operations(C).total
        program, C = sl.coriolis_program(sl.setup_for(model, constants))
        assert program.operations(C).total == min(counts.values()), (name, counts)
        kept[name] = min(counts, key=counts.get)
    assert kept == {"puma560": "tangents", "panda": "derivatives"}


def test_coriolis_program_above_the_threshold_records_the_derivatives_alone(monkeypatch):
    def refused(setup):
        raise AssertionError("the tangents were recorded")

    monkeypatch.setattr(sl, "TANGENTS_MAX_DOF", 1)
    monkeypatch.setattr(sl, "_tangents_coriolis", refused)
    model = dhdyn.load("planar-2r").model
    program, C = sl.coriolis_program(sl.setup_for(model, "numeric"))
    reference, rC = coriolis_from_derivatives(sl.setup_for(model, "numeric"))
    assert program.operations(C) == reference.operations(rC)


def test_coriolis_program_names_its_methods():
    setup = sl.setup_for(dhdyn.load("planar-2r").model, "numeric")
    with pytest.raises(ValueError, match="method must be one of fewer, tangents, derivatives"):
        sl.coriolis_program(setup, "reverse")


@pytest.mark.parametrize("name", ["nonlinear-coupling", "tree-two-branches"])
def test_generated_coriolis_of_the_derivatives_matches_numpy(name, tmp_path, monkeypatch):
    """The compiled C of C = (1/2) d tau / d qd (chosen for every model here) against the
    NumPy path; test_generated_functions_match_numpy's models all keep the tangents."""
    monkeypatch.setattr(sl, "TANGENTS_MAX_DOF", 0)
    monkeypatch.setattr(common, "_CACHE", {})  # a model collected with the tangents
    robot = dhdyn.load(str(DATA / f"{name}.toml"))
    collected = common.collect(robot, "numeric", ("coriolis_matrix",))
    count = collected.functions["coriolis_matrix"].count.total
    program, C = coriolis_from_derivatives(sl.setup_for(robot.model, "numeric", "symbolic"))
    assert count == program.operations(C).total
    fast = compile_robot(robot, cache=tmp_path)
    states = np.random.default_rng(8).uniform(-1.0, 1.0, (2, 4, robot.dof))
    want = robot.coriolis_matrix(*states)
    np.testing.assert_allclose(fast.coriolis_matrix(*states), want, rtol=RTOL, atol=RTOL)


def test_operations_of_parts_sum_to_the_whole():
    x, y = sp.symbols("x y")
    program = sl.Program()
    a = program.bind(x * y + 1)  # 1 multiplication, 1 addition
    b = program.bind(a * x + y)  # the same
    outputs = [2 * a, b + a, b * y]  # one operation each
    assert program.operations(outputs).total == 7
    counted = set()
    assert program.operations(outputs[:1], counted).total == 3  # a, 2 a
    assert program.operations(outputs[1:], counted).total == 4  # b, b + a, b y; a counted


def test_the_tangents_stop_where_they_pass_the_derivatives():
    """panda's C takes fewer operations by the derivatives: the tangents' recording stops
    before its last column."""
    lines = []
    model = dhdyn.load("panda").model
    sl.coriolis_program(sl.setup_for(model, "numeric", progress=lines.append))
    columns = [ln for ln in lines if ": C column " in ln]
    assert lines[0].split(": ")[1].startswith("C from d tau / d qd")
    assert 1 <= len(columns) < model.dof, columns
