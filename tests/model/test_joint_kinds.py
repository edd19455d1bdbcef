"""The algorithms ask a joint's kind (``joint.type.kind``, the rows of ``JOINT_KINDS``), never
which ``JointType`` it is: with the revolute and prismatic rows of the table swapped, a file
whose row types are swapped too is the same robot to every algorithm, to the generated code
and to the URDF export. A branch on the member anywhere would tell the two apart."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import generate
from dhdyn.io.urdf_read import urdf_joint_types
from dhdyn.io.urdf_write import urdf_from_robot
from dhdyn.model.robot_model import JOINT_KINDS, JointType

ROOT = Path(__file__).resolve().parents[2]
FILES = [
    ROOT / "src" / "dhdyn" / "models" / "polar.toml",
    ROOT / "src" / "dhdyn" / "models" / "stanford.toml",
    ROOT / "tests" / "data" / "spatial-rpr-modified.toml",
]


def _swapped_types(text: str) -> str:
    return (
        text.replace('type = "revolute"', 'type = "@R@"')
        .replace('type = "prismatic"', 'type = "revolute"')
        .replace('type = "@R@"', 'type = "prismatic"')
    )


def _everything(robot, rng):
    q = robot.random_configuration(5, seed=rng)
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    out = {
        "pose": robot.forward_kinematics(q),
        "jacobian": robot.jacobian(q),
        "tau": robot.inverse_dynamics(q, qd, qdd),
        "B": robot.mass_matrix(q),
        "C": robot.coriolis_matrix(q, qd),
        "regressor": robot.regressor(q, qd, qdd),
        "dtau": robot.inverse_dynamics_derivatives(q, qd, qdd),
        "kinds": robot.model.coordinate_kinds,
        "ranges": robot.model.sampling_range,
    }
    sym = robot.symbolic(constants="numeric")
    out["sym_tau"] = [str(e) for e in sym.tau]
    out["python"] = generate(robot, "python", constants="numeric")
    out["urdf"] = urdf_from_robot(robot)
    return out


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_swapped_kinds_and_swapped_types_are_the_same_robot(path, tmp_path, monkeypatch):
    text = path.read_text(encoding="utf-8")
    assert 'type = "prismatic"' in text and 'type = "revolute"' in text
    plain = _everything(dhdyn.load(path), np.random.default_rng(3))
    swapped = tmp_path / path.name
    swapped.write_text(_swapped_types(text), encoding="utf-8")
    revolute, prismatic = JOINT_KINDS[JointType.REVOLUTE], JOINT_KINDS[JointType.PRISMATIC]
    monkeypatch.setitem(JOINT_KINDS, JointType.REVOLUTE, prismatic)
    monkeypatch.setitem(JOINT_KINDS, JointType.PRISMATIC, revolute)
    other = _everything(dhdyn.load(swapped), np.random.default_rng(3))
    for key, value in plain.items():
        if isinstance(value, dict):  # generated files and their texts
            assert value == other[key], key
        elif isinstance(value, str | tuple | list) and not isinstance(value, np.ndarray):
            np.testing.assert_equal(other[key], value, err_msg=key)
        else:
            np.testing.assert_array_equal(other[key], value, err_msg=key)


def test_no_module_names_a_joint_type_but_the_table():
    """Outside the table (and the payload row the model edits build as a fixed row), no code
    of src/ names REVOLUTE, PRISMATIC or FIXED: it asks the kind."""
    allowed = {"dhdyn/model/robot_model.py", "dhdyn/model/edits.py"}
    found = []
    for path in sorted((ROOT / "src" / "dhdyn").rglob("*.py")):
        rel = path.relative_to(ROOT / "src").as_posix()
        if rel in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id == "JointType"
                and node.attr in ("REVOLUTE", "PRISMATIC", "FIXED")
            ):
                found.append(f"{rel}:{node.lineno} JointType.{node.attr}")
    assert not found, found


SPELLINGS = {"revolute", "continuous", "prismatic", "fixed"}


def _type_comparisons(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, spelling) of each comparison of anything with a joint type's spelling (or a
    tuple, list or set of them)."""
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Compare):
            continue
        for side in (node.left, *node.comparators):
            items = side.elts if isinstance(side, ast.Tuple | ast.List | ast.Set) else [side]
            for item in items:
                if isinstance(item, ast.Constant) and item.value in SPELLINGS:
                    found.append((node.lineno, item.value))
    return found


def test_the_finder_of_comparisons_with_a_spelling_finds_them():
    tree = ast.parse(
        'a = j.type == "fixed"\n'
        'b = j.type in ("revolute", "continuous")\n'
        'c = "prismatic" != kind\n'
        'd = row(type="fixed")\n'  # a spelling written, not compared
        'e = j.type == "spherical"\n'
    )
    assert _type_comparisons(tree) == [
        (1, "fixed"),
        (2, "revolute"),
        (2, "continuous"),
        (3, "prismatic"),
    ]


def test_no_io_module_compares_a_joint_type_with_its_spelling():
    """The readers and writers of io/ (URDF in and out) branch on a joint's kind and read the
    URDF spellings from the table (``urdf``, ``urdf_unlimited``), never a spelling of their
    own: a URDF type is told apart by ``urdf_read.urdf_joint_types``."""
    found = []
    for path in sorted((ROOT / "src" / "dhdyn" / "io").rglob("*.py")):
        rel = path.relative_to(ROOT / "src").as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        found += [f"{rel}:{line} {value!r}" for line, value in _type_comparisons(tree)]
    assert not found, found


def test_the_urdf_types_read_are_the_tables_spellings():
    """Every row's ``urdf`` spelling, and ``continuous`` as a revolute joint (its kind's
    ``urdf_unlimited``), in the table's order (the order of the error message)."""
    types = urdf_joint_types()
    assert list(types) == ["revolute", "continuous", "prismatic", "fixed"]
    assert {t: str(j) for t, j in types.items()} == {
        "revolute": "revolute",
        "continuous": "revolute",
        "prismatic": "prismatic",
        "fixed": "fixed",
    }
    for kind in JOINT_KINDS.values():
        assert types[kind.urdf].kind is kind
