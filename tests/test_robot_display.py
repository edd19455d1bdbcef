"""What people see: print(robot), the notebook displays, and bounded symbolic displays."""

import html

import numpy as np
import pytest
import sympy as sp

import dhdyn
from dhdyn.dynamics.summary import MAX_ENTRIES, SIMPLIFY_BUDGET, _entries
from dhdyn.io.robot_file_read import model_from_dict
from dhdyn.robot import Robot
from dhdyn.simplify import NodeBudget
from dhdyn.tables import expression_text

HOSTILE = 'arm <script>alert(1)</script> | *x* "q"'


def _hostile_robot():
    return Robot(
        model_from_dict(
            {
                "name": "evil",
                "description": HOSTILE,
                "coordinates": ["q1"],
                "joints": [
                    {
                        "name": "j<b>1</b>",
                        "type": "revolute",
                        "d": 0,
                        "theta": "q1",
                        "a": 0.103,
                        "alpha": 0,
                        "mass": 1,
                        "com": [0.1, 0, 0],
                    }
                ],
            }
        )
    )


def test_print_robot_is_the_dh_table():
    robot = dhdyn.load("puma560")
    text = str(robot)
    lines = text.splitlines()
    assert lines[0].startswith("puma560: 6 coordinates (q1, q2, q3, q4, q5, q6), 6 DH rows")
    header = next(i for i, line in enumerate(lines) if line.startswith("#"))
    rows = lines[header + 2 :]
    assert len(rows) == robot.model.n_joints
    for row, joint in zip(rows, robot.joints, strict=True):
        cells = row.split()
        assert cells[1] == joint.name and cells[2] == joint.type.value
        assert cells[5] == str(joint.theta)


def test_decimals_not_fractions():
    robot = _hostile_robot()
    assert "0.103" in str(robot) and "103/1000" not in str(robot)
    assert expression_text(sp.Rational(-4318, 10000) * sp.Symbol("x")) == "-0.4318*x"
    assert expression_text(sp.pi / 2 - sp.Symbol("q")) in ("pi/2 - q", "-q + pi/2")


def test_html_and_markdown_escape_the_file_text():
    robot = _hostile_robot()
    page = robot._repr_html_()
    assert "<script>" not in page and "<b>" not in page
    assert html.escape("<script>") in page
    md = robot._repr_markdown_()
    assert "<script>" not in md and "<b>" not in md
    table_rows = [line for line in md.splitlines() if line.startswith("| 1 ")]
    assert len(table_rows) == 1 and table_rows[0].count(" | ") == 7  # no extra cells from '|'


def test_symbolic_display_is_bounded_and_correct():
    robot = dhdyn.load("polar")
    sym = robot.symbolic()
    assert len(repr(sym)) < 200 and "polar" in repr(sym)
    md = sym._repr_markdown_()
    assert len(md) < 10_000
    assert 0 < md.count("\n- $") <= MAX_ENTRIES
    # every printed entry equals the derived one, at random values of all its symbols
    shown, _ = _entries(sym, NodeBudget(SIMPLIFY_BUDGET))
    rng = np.random.default_rng(3)
    for name, where, entry in shown:
        index = tuple(int(i) for i in where.strip("[]").split(","))
        original = getattr(sym, name)[index if len(index) == 2 else (index[0], 0)]
        assert sp.latex(entry) in md
        values = {s: rng.uniform(0.2, 1.5) for s in original.free_symbols | entry.free_symbols}
        assert float(entry.xreplace(values)) == pytest.approx(float(original.xreplace(values)))


def test_symbolic_display_of_a_large_model_stays_small():
    sym = dhdyn.load("davinci-xi").symbolic()
    md = sym._repr_markdown_()
    assert len(md) < 10_000
    assert "larger entries not shown" in md
