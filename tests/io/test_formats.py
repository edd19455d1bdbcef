"""dhdyn.load dispatches on the file's suffix in one place (dhdyn.io.formats): a shipped
model's name, a .toml robot file and a .urdf file each reach their reader; any other suffix is
one error naming the file and the suffixes read."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import RobotFileError
from dhdyn.io import READERS, load_model
from dhdyn.io.urdf_import import load_urdf
from dhdyn.io.urdf_write import urdf_from_robot

SAME = 1e-12


def _same_dynamics(a: dhdyn.Robot, b: dhdyn.Robot, rng) -> None:
    q = rng.uniform(-1, 1, (5, a.dof))
    qd = rng.uniform(-1, 1, (5, a.dof))
    assert a.coordinates == b.coordinates
    np.testing.assert_allclose(a.forward_kinematics(q), b.forward_kinematics(q), atol=SAME)
    np.testing.assert_allclose(
        a.inverse_dynamics(q, qd, qd), b.inverse_dynamics(q, qd, qd), atol=SAME
    )


@pytest.mark.parametrize("suffix", [".urdf", ".URDF"])
def test_a_urdf_path_loads_as_the_urdf_import_does(tmp_path, rng, suffix):
    path = tmp_path / f"arm{suffix}"
    urdf_from_robot(dhdyn.load("planar-2r")).write(path)
    robot = dhdyn.load(path)
    assert robot.model.path == str(path)
    _same_dynamics(robot, dhdyn.Robot(load_urdf(path)), rng)
    assert robot.dof == 2 and robot.name == "planar-2r"


def test_a_name_and_a_toml_path_load_the_robot_file(tmp_path, rng):
    path = tmp_path / "polar.TOML"
    shutil.copy(Path(dhdyn.load("polar").model.path), path)
    by_name = dhdyn.load("polar")
    assert by_name.model.path == load_model("polar").path
    _same_dynamics(dhdyn.load(path), by_name, rng)


@pytest.mark.parametrize(
    ("name", "said"),
    [
        ("arm.xacro", "the suffix '.xacro'"),
        ("arm.toml.bak", "the suffix '.bak'"),
        ("arm", "no suffix"),
    ],
)
def test_a_suffix_no_reader_reads_is_one_clear_error(tmp_path, name, said):
    path = tmp_path / name
    shutil.copy(Path(dhdyn.load("polar").model.path), path)  # a good robot file inside
    with pytest.raises(RobotFileError) as err:
        dhdyn.load(path)
    assert str(err.value) == (
        f"{name}: a file with {said} is no format dhdyn reads; dhdyn.load reads "
        ".toml, .urdf files and the shipped models by name"
    )
    assert tuple(READERS) == (".toml", ".urdf")
