"""Which models the recording of one generic row takes (dhdyn.dynamics.rnea_derivatives_looped):
serial chains of moving rows, every coordinate a joint, no drive terms, numeric constants;
the others keep the straight-line program alone (tests/codegen/test_looped.py checks the
derivatives of those it takes)."""

from __future__ import annotations

import pytest
from oracles.models import robot_file, robot_from_dict

import dhdyn
from dhdyn.dynamics.program_setup import setup_for
from dhdyn.dynamics.rnea_derivatives_looped import CONSTANTS, looped_program


def _steps(robot, constants="numeric"):
    return looped_program(setup_for(robot.model, constants, "symbolic"))


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("davinci-xi", "coupled joints"),
        ("puma560-drives", "drive terms"),
        ("fixed-hub-tree.toml", "a tree with a fixed row"),
    ],
)
def test_models_it_does_not_take(name, why):
    robot = robot_from_dict(robot_file(name)) if name.endswith(".toml") else dhdyn.load(name)
    assert _steps(robot) is None, why


def test_symbolic_constants_are_not_taken():
    assert _steps(dhdyn.load("puma560"), "symbolic") is None


def test_one_step_per_kind_of_row():
    """stanford: five revolute rows and a prismatic one, two row steps; each row's table
    holds the numbers of its DH entries and body."""
    robot = dhdyn.load("stanford")
    steps = _steps(robot)
    kinds = [kind for kind, _ in steps.rows]
    assert len(steps.row_steps) == 2 == len(set(kinds))
    slides = [j.type.kind.slides for j in robot.model.joints]
    assert [kinds[i] != kinds[0] for i in range(robot.dof)] == [s != slides[0] for s in slides]
    assert all(len(numbers) == CONSTANTS for _, numbers in steps.rows)
