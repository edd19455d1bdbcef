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
