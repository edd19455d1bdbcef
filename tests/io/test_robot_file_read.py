"""Robot files: every shipped model loads; every malformed file gets one clear message."""

import re

import numpy as np
import pytest
import sympy as sp

import dhdyn
from dhdyn.errors import RobotFileError

GOOD = """
name = "test-rp"
coordinates = ["q1", "q2"]

[constants]
l1 = 0.2
m1 = 2.0
I1 = "m1*l1**2/12"

[[joints]]
name = "joint1"
type = "revolute"
d = "0"
theta = "q1"
a = "l1"
alpha = "pi/2"
mass = "m1"
com = ["-l1/2", "0", "0"]
inertia = ["0", "I1", "I1", "0", "0", "0"]

[[joints]]
name = "joint2"
type = "prismatic"
d = "q2"
theta = "0"
a = "0"
alpha = "0"
mass = "1.0"
"""


def write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_shipped_model_loads(shipped_robot):
    model = shipped_robot.model
    assert model.dof == len(model.coordinates) >= 1
    assert model.reference, f"{model.name} must say where its numbers come from"
    T = shipped_robot.forward_kinematics(np.zeros(model.dof))
    assert T.shape == (4, 4)


def test_davinci_has_the_constants_of_the_design():
    robot = dhdyn.load("davinci-xi")
    expected = {"e", "b", "sigma", "gamma"}
    for i in range(1, 6):
        expected |= {f"m{i}", f"c{i}x", f"c{i}y", f"c{i}z"}
        expected |= {f"I{i}{k}" for k in ("xx", "yy", "zz", "xy", "xz", "yz")}
    assert set(robot.constants) == expected
    assert len(expected) == 54
    assert robot.coordinates == ("theta1", "theta2", "d5")


def test_good_file_and_constant_expressions(tmp_path):
    robot = dhdyn.load(write(tmp_path, GOOD))
    assert robot.constants["I1"] == pytest.approx(2.0 * 0.2**2 / 12)
    # A default written in terms of other constants follows their overrides.
    robot = dhdyn.load(write(tmp_path, GOOD), constants={"m1": 4.0})
    assert robot.constants["I1"] == pytest.approx(4.0 * 0.2**2 / 12)


def test_constant_and_gravity_overrides():
    robot = dhdyn.load("davinci-xi", constants={"b": 0.35, "m2": 1.2}, gravity=(0, 0, -1.62))
    assert robot.constants["b"] == 0.35
    assert robot.constants["m2"] == 1.2
    assert robot.gravity == (0.0, 0.0, -1.62)


def test_unknown_override_is_an_error():
    with pytest.raises(RobotFileError, match=r"unknown constant\(s\) \['bogus'\]"):
        dhdyn.load("davinci-xi", constants={"bogus": 1.0})


def test_unknown_model_name():
    with pytest.raises(RobotFileError, match="no shipped model or file named 'nope'.*davinci-xi"):
        dhdyn.load("nope")


def _replace(text, old, new, count=1):
    assert old in text, old
    return text.replace(old, new, count)


BAD_CASES = [
    # (description, transformation of GOOD, expected message)
    (
        "syntax error",
        lambda t: _replace(t, 'a = "l1"', 'a = "l1 +"'),
        r"joint 'joint1', field 'a': syntax error",
    ),
    (
        "unknown name",
        lambda t: _replace(t, 'a = "l1"', 'a = "l9"'),
        r"joint 'joint1', field 'a': unknown name 'l9'",
    ),
    (
        "coordinate in a",
        lambda t: _replace(t, 'a = "l1"', 'a = "l1*q1"'),
        r"joint 'joint1', field 'a': a revolute row's coordinates belong in 'theta'",
    ),
    (
        "revolute coordinate in d",
        lambda t: _replace(t, 'd = "0"\ntheta = "q1"', 'd = "q1"\ntheta = "q1"'),
        r"joint 'joint1', field 'd': a revolute row's coordinates belong in 'theta' only",
    ),
    (
        "prismatic coordinate in theta",
        lambda t: _replace(t, 'd = "q2"\ntheta = "0"', 'd = "q2"\ntheta = "q2"'),
        r"joint 'joint2', field 'theta': a prismatic row's coordinates belong in 'd' only",
    ),
    (
        "fixed row with coordinate",
        lambda t: _replace(t, 'type = "prismatic"', 'type = "fixed"'),
        r"joint 'joint2', field 'd': a fixed row has no coordinate",
    ),
    (
        "revolute row without coordinate",
        lambda t: _replace(t, 'theta = "q1"', 'theta = "0"'),
        r"joint 'joint1', field 'theta': a revolute row needs a coordinate",
    ),
    (
        "duplicate joint name",
        lambda t: _replace(t, 'name = "joint2"', 'name = "joint1"'),
        r"joint 'joint1', field 'name': duplicate joint name",
    ),
    (
        "unknown parent",
        lambda t: _replace(t, 'type = "prismatic"', 'type = "prismatic"\nparent = "joint7"'),
        r"joint 'joint2', field 'parent': unknown parent 'joint7'",
    ),
    (
        "cycle",
        lambda t: _replace(
            _replace(t, 'type = "revolute"', 'type = "revolute"\nparent = "joint2"'),
            'type = "prismatic"',
            'type = "prismatic"\nparent = "joint1"',
        ),
        r"field 'parent': the parents form a cycle",
    ),
    (
        "own parent",
        lambda t: _replace(t, 'type = "prismatic"', 'type = "prismatic"\nparent = "joint2"'),
        r"joint 'joint2', field 'parent': a joint cannot be its own parent",
    ),
    (
        "missing field",
        lambda t: _replace(t, 'alpha = "pi/2"\n', ""),
        r"joint 'joint1', field 'alpha': missing field 'alpha'",
    ),
    (
        "missing type",
        lambda t: _replace(t, 'type = "revolute"\n', ""),
        r"joint 'joint1', field 'type': missing field 'type'",
    ),
    (
        "bad type",
        lambda t: _replace(t, 'type = "revolute"', 'type = "spherical"'),
        r"field 'type': type must be revolute, prismatic or fixed",
    ),
    (
        "non-numeric constant",
        lambda t: _replace(t, "l1 = 0.2", 'l1 = "abc"'),
        r"field 'constants.l1': unknown name 'abc'",
    ),
    (
        "boolean constant",
        lambda t: _replace(t, "l1 = 0.2", "l1 = true"),
        r"field 'constants.l1': a constant must be a number",
    ),
    (
        "array constant",
        lambda t: _replace(t, "l1 = 0.2", "l1 = [1, 2]"),
        r"field 'constants.l1': a constant must be a number",
    ),
    (
        "constant cycle",
        lambda t: _replace(t, "l1 = 0.2", 'l1 = "I1"'),
        r"constants refer to each other in a cycle",
    ),
    (
        "negative mass",
        lambda t: _replace(t, 'mass = "m1"', 'mass = "-m1"'),
        r"joint 'joint1', field 'mass': mass must be finite and non-negative",
    ),
    (
        "coordinate in mass",
        lambda t: _replace(t, 'mass = "m1"', 'mass = "m1*q1"'),
        r"joint 'joint1', field 'mass': may use constants but not coordinates",
    ),
    (
        "non-symmetric inertia",
        lambda t: _replace(
            t,
            'inertia = ["0", "I1", "I1", "0", "0", "0"]',
            'inertia = [["1", "0.5", "0"], ["0", "1", "0"], ["0", "0", "1"]]',
        ),
        r"joint 'joint1', field 'inertia': the inertia matrix is not symmetric",
    ),
    (
        "non-positive inertia",
        lambda t: _replace(
            t,
            'inertia = ["0", "I1", "I1", "0", "0", "0"]',
            'inertia = ["1", "1", "-1", "0", "0", "0"]',
        ),
        r"joint 'joint1', field 'inertia': the inertia is not positive semi-definite",
    ),
    (
        "inertia wrong length",
        lambda t: _replace(t, 'inertia = ["0", "I1", "I1", "0", "0", "0"]', 'inertia = ["1", "1"]'),
        r"field 'inertia': must be \[Ixx, Iyy, Izz, Ixy, Ixz, Iyz\]",
    ),
    (
        "com wrong length",
        lambda t: _replace(t, 'com = ["-l1/2", "0", "0"]', 'com = ["0"]'),
        r"field 'com': must be a list of 3 values",
    ),
    (
        "code in expression",
        lambda t: _replace(t, 'a = "l1"', "a = \"__import__('os').getcwd()\""),
        r"joint 'joint1', field 'a': .*is not allowed",
    ),
    (
        "attribute access",
        lambda t: _replace(t, 'a = "l1"', 'a = "l1.real"'),
        r"joint 'joint1', field 'a': 'l1.real' \(Attribute\) is not allowed",
    ),
    (
        "unused coordinate",
        lambda t: _replace(t, 'coordinates = ["q1", "q2"]', 'coordinates = ["q1", "q2", "q3"]'),
        r"field 'coordinates': coordinate 'q3' is used by no joint",
    ),
    (
        "bad convention",
        lambda t: _replace(t, 'name = "test-rp"', 'name = "test-rp"\nconvention = "craig"'),
        r"field 'convention': convention must be 'standard' or 'modified'",
    ),
    (
        "unknown top key",
        lambda t: _replace(t, 'name = "test-rp"', 'name = "test-rp"\ncolour = "red"'),
        r"unknown top-level key\(s\) \['colour'\]",
    ),
    (
        "unknown joint field",
        lambda t: _replace(t, 'alpha = "pi/2"', 'alpha = "pi/2"\nlength = 2'),
        r"joint 'joint1', field 'length': unknown field",
    ),
    ("no joints", lambda t: t[: t.index("[[joints]]")], r"field 'joints': missing \[\[joints\]\]"),
    (
        "bad gravity",
        lambda t: _replace(
            t, 'coordinates = ["q1", "q2"]', 'coordinates = ["q1", "q2"]\ngravity = [0, 0]'
        ),
        r"field 'gravity': gravity must be a list of 3 numbers",
    ),
    (
        "bad limits",
        lambda t: t.replace("[constants]", "[limits.q1]\nposition = [1, -1]\n\n[constants]"),
        r"field 'limits.q1': position must be \[lower, upper\] with lower < upper",
    ),
    (
        "limits of unknown coordinate",
        lambda t: t.replace("[constants]", "[limits.q7]\neffort = 1\n\n[constants]"),
        r"field 'limits.q7': 'q7' is not a coordinate",
    ),
]


@pytest.mark.parametrize(("case", "edit", "message"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_files_name_file_joint_and_field(tmp_path, case, edit, message):
    path = write(tmp_path, edit(GOOD), name="bad.toml")
    with pytest.raises(
        RobotFileError,
        match=r"^bad\.toml: .*" + message if not message.startswith("^") else message,
    ) as info:
        dhdyn.load(path)
    assert "\n" not in str(info.value), "one line"


def test_not_toml(tmp_path):
    with pytest.raises(RobotFileError, match=r"bad\.toml: not valid TOML"):
        dhdyn.load(write(tmp_path, "name = \n", name="bad.toml"))


def test_override_with_negative_mass_is_caught():
    with pytest.raises(
        RobotFileError, match=r"joint 'joint2', field 'mass': mass must be finite and non-negative"
    ):
        dhdyn.load("davinci-xi", constants={"m2": -1.0})


def test_a_file_cannot_run_code(tmp_path):
    marker = tmp_path / "pwned"
    text = _replace(
        GOOD, 'a = "l1"', f"a = \"__import__('pathlib').Path({str(marker)!r}).touch() or 1\""
    )
    with pytest.raises(RobotFileError, match="is not allowed"):
        dhdyn.load(write(tmp_path, text))
    assert not marker.exists()


def test_trees_are_reordered_parents_first(tmp_path):
    text = GOOD.replace('type = "revolute"', 'type = "revolute"\nparent = "base"')
    text = text.replace('name = "joint1"', 'name = "joint1"').replace(
        '[[joints]]\nname = "joint2"', '[[joints]]\nname = "joint2"', 1
    )
    # Put the child first in the file: the loader sorts parents before children.
    head, first, second = re.split(r"(?=\[\[joints\]\])", text)
    second = second.replace('type = "prismatic"', 'type = "prismatic"\nparent = "joint1"')
    robot = dhdyn.load(write(tmp_path, head + second + first))
    assert robot.model.joint_names == ("joint1", "joint2")
    assert robot.model.joints[1].parent == 0


def test_coupling_of_the_davinci_chain():
    robot = dhdyn.load("davinci-xi")
    J = robot.coupling_jacobian()
    expected = np.array([[1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    np.testing.assert_array_equal(J, expected)
    model = robot.model
    assert model.coupling.is_affine
    assert model.coupled_joints == (1, 2, 3)
    # The notes' constraints: theta3 = -theta2 + sigma + pi/2, theta4 = theta2 - sigma - gamma - pi
    # in the un-offset joint angles (theta_i of the 5-row table).
    th = model.coupling.values
    theta2 = th[1]
    sigma, gamma = (model.constant_symbols[k] for k in ("sigma", "gamma"))
    assert sp.simplify(th[2] - (-theta2 + sigma + sp.pi / 2)) == 0
    assert sp.simplify(th[3] - (theta2 - sigma - gamma - sp.pi)) == 0


def test_nonlinear_coupling_rates(tmp_path):
    text = GOOD.replace('d = "q2"', 'd = "0.1*sin(q1) + q2**2"')
    robot = dhdyn.load(write(tmp_path, text))
    assert not robot.model.coupling.is_affine
    q = np.array([0.3, 0.2])
    J = robot.coupling_jacobian(q)
    np.testing.assert_allclose(J, [[1, 0], [0.1 * np.cos(0.3), 0.4]], atol=1e-15)


def test_with_constants_reloads_the_file():
    robot = dhdyn.load("puma560")
    heavier = robot.with_constants(m2=20.0)
    assert heavier.constants["m2"] == 20.0
    assert robot.constants["m2"] == 17.4  # the original is immutable
    with pytest.raises(RobotFileError, match=r"unknown constant\(s\) \['mass2'\]"):
        robot.with_constants(mass2=1.0)


def test_with_constants_needs_a_file():
    import tomllib

    from dhdyn.io.robot_file_read import model_from_dict, resolve_model_path
    from dhdyn.robot import Robot

    data = tomllib.loads(resolve_model_path("polar").read_text())
    with pytest.raises(ValueError, match="polar was not read from a file"):
        Robot(model_from_dict(data)).with_constants(m1=1.0)


def test_a_urdf_is_imported_by_load_not_read_as_a_robot_file(tmp_path):
    from dhdyn.io.robot_file_read import load_model
    from dhdyn.io.urdf_write import urdf_from_robot

    path = tmp_path / "planar.urdf"
    urdf_from_robot(dhdyn.load("planar-2r")).write(path)
    robot = dhdyn.load(path)  # the facade dispatches on the suffix
    q = np.array([0.3, -0.7])
    # a URDF carries no gravity, so compare what does not depend on it
    np.testing.assert_allclose(robot.mass_matrix(q), dhdyn.load("planar-2r").mass_matrix(q))
    with pytest.raises(RobotFileError, match=r"planar\.urdf: a URDF is imported by dhdyn\.load"):
        load_model(path)
