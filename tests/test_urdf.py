"""URDF export, checked against Pinocchio loading the exported file.

Pinocchio's RNEA, CRBA and frame kinematics on the URDF are an independent implementation of
the same physics: they must give dhdyn's joint torques, tau-bar, B and frames.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import dhdyn
from dhdyn.cli.main import main
from dhdyn.io.urdf_write import DEFAULT_EFFORT, urdf_from_robot

pin = pytest.importorskip("pinocchio")

TOL = 1e-9
N_STATES = 5
MODELS = ["puma560", "polar", "planar-2r", "davinci-xi"]

# A tree with every kind of row: a driver whose variable is -q + c (axis -z), a prismatic row
# with a theta offset, a fixed row carrying mass, two branches, and a mimic with multiplier 2.
TREE = """
name = "tree-{convention}"
convention = "{convention}"
coordinates = ["q1", "q2", "q3"]
gravity = [0.3, -2.0, -9.0]

[limits.q3]
position = [-1.0, 0.5]
effort = 12.0
velocity = 2.0

[[joints]]
name = "j1"
type = "revolute"
d = "0.1"
theta = "-q1 + 0.3"
a = "0.05"
alpha = "0.4"
mass = "1.2"
com = ["0.02", "-0.01", "0.03"]
inertia = ["0.03", "0.04", "0.05", "0.001", "-0.002", "0.0015"]

[[joints]]
name = "j2"
type = "prismatic"
parent = "j1"
d = "q2 + 0.2"
theta = "0.5"
a = "0.1"
alpha = "-0.7"
mass = "0.8"
com = ["-0.03", "0.02", "0.01"]
inertia = ["0.02", "0.025", "0.03", "-0.001", "0.0005", "0.002"]

[[joints]]
name = "j3"
type = "fixed"
parent = "j1"
d = "0.05"
theta = "0.2"
a = "0.1"
alpha = "1.2"
mass = "0.5"
com = ["0.01", "0.0", "-0.02"]
inertia = ["0.01", "0.012", "0.014", "0.0", "0.001", "0.0"]

[[joints]]
name = "j4"
type = "revolute"
parent = "j3"
d = "0.07"
theta = "q3"
a = "0.12"
alpha = "-0.3"
mass = "0.6"
com = ["0.04", "0.01", "0.0"]
inertia = ["0.006", "0.007", "0.008", "0.0002", "0.0", "-0.0003"]

[[joints]]
name = "j5"
type = "revolute"
parent = "j3"
d = "-0.04"
theta = "2*q3 - 0.1"
a = "0.09"
alpha = "0.8"
mass = "0.4"
com = ["0.0", "0.03", "0.02"]
inertia = ["0.004", "0.005", "0.006", "0.0", "0.0001", "0.0"]
"""

BAD_ROW = """
name = "bad"
coordinates = ["q1", "q2"]

[[joints]]
name = "joint1"
type = "revolute"
d = "0"
theta = "q1"
a = "0.3"
alpha = "0"

[[joints]]
name = "elbow"
type = "revolute"
d = "0"
theta = "{theta}"
a = "0.2"
alpha = "0"
"""


def _robot_from(tmp_path, text: str, name: str) -> dhdyn.Robot:
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return dhdyn.load(path)


@pytest.fixture(params=MODELS + ["tree-standard", "tree-modified"])
def exported(request, tmp_path):
    """(robot, Urdf, path of the written file) for a shipped model or a test tree."""
    if request.param.startswith("tree-"):
        convention = request.param.removeprefix("tree-")
        robot = _robot_from(tmp_path, TREE.format(convention=convention), request.param)
    else:
        robot = dhdyn.load(request.param)
    doc = urdf_from_robot(robot)
    path = tmp_path / f"{robot.name}.urdf"
    doc.write(path)
    return robot, doc, path


def _pin_model(robot, path, *, mimic: bool):
    model = pin.buildModelFromUrdf(str(path), mimic=mimic)
    model.gravity.linear = np.asarray(robot.gravity)
    return model, model.createData()


def _configuration(model, values: dict[str, float]) -> np.ndarray:
    """A Pinocchio configuration with the given joint values (continuous joints: cos, sin)."""
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        name = model.names[j]
        if name not in values or joint.nq == 0:
            continue
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = [math.cos(values[name]), math.sin(values[name])]
        else:
            q[joint.idx_q] = values[name]
    return q


def _tangent(model, values: dict[str, float]) -> np.ndarray:
    v = np.zeros(model.nv)
    for name, value in values.items():
        v[model.joints[model.getJointId(name)].idx_v] = value
    return v


def _urdf_joint_maps(robot, doc):
    """Per moving row: its URDF value u_i = sign_i * (variable_i - c_i) ... as du/dq and u(q).

    A driver's URDF value is its coordinate; a mimic's is its DH variable (see dhdyn.io.urdf_write).
    Returned: names of the moving rows, U = du/dq (rows x dof), and a function q -> u.
    """
    J = robot.coupling_jacobian()
    drivers = dict(zip(doc.coordinate_joints, range(robot.dof), strict=True))
    names, rows = [], []
    for i, joint in enumerate(robot.joints):
        if joint.variable is None:
            continue
        names.append(joint.name)
        if joint.name in drivers:
            unit = np.zeros(robot.dof)
            unit[drivers[joint.name]] = 1.0
            rows.append(unit)
        else:
            rows.append(J[i])
    U = np.array(rows)

    def values(q):
        joint_values = robot.joint_values(q)
        out = U @ q
        for k, name in enumerate(names):
            if name not in drivers:
                out[k] = joint_values[robot.model.joint_index(name)]
        return dict(zip(names, out, strict=True))

    return names, U, values


def test_independent_joints_match_joint_torques_and_frames(exported, rng):
    """Without mimics every moving row is a Pinocchio joint: tau per row, frames, J^T projection."""
    robot, doc, path = exported
    model, data = _pin_model(robot, path, mimic=False)
    names, U, values = _urdf_joint_maps(robot, doc)
    moving = [robot.model.joint_index(n) for n in names]
    idx_v = [model.joints[model.getJointId(n)].idx_v for n in names]
    # a row's torque on its URDF value u = sign * var: d var / d u = U[k] . (dq/du) = +-1 or 1
    J = robot.coupling_jacobian()[moving]
    sign = np.array([J[k] @ U[k] / (U[k] @ U[k]) for k in range(len(names))])
    for _ in range(N_STATES):
        q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, robot.dof))
        pq = _configuration(model, values(q))
        tau = pin.rnea(
            model,
            data,
            pq,
            _tangent(model, dict(zip(names, U @ qd, strict=True))),
            _tangent(model, dict(zip(names, U @ qdd, strict=True))),
        )[idx_v]
        np.testing.assert_allclose(tau, sign * robot.joint_torques(q, qd, qdd)[moving], atol=TOL)
        np.testing.assert_allclose(U.T @ tau, robot.inverse_dynamics(q, qd, qdd), atol=TOL)
        B = pin.crba(model, data, pq)
        B = np.triu(B) + np.triu(B, 1).T
        B = B[np.ix_(idx_v, idx_v)]
        np.testing.assert_allclose(U.T @ B @ U, robot.mass_matrix(q), atol=TOL)
        pin.framesForwardKinematics(model, data, pq)
        frames = robot.frames(q)
        for i, joint in enumerate(robot.joints):
            pose = data.oMf[model.getFrameId(f"{joint.name}_frame")].homogeneous
            np.testing.assert_allclose(pose, frames[i + 1], atol=TOL)


def test_mimic_model_matches_inverse_dynamics_and_mass_matrix(exported, rng):
    """With mimic=True Pinocchio's configuration is dhdyn's q: rnea is tau-bar, crba is B."""
    robot, doc, path = exported
    model, data = _pin_model(robot, path, mimic=True)
    idx_v = [model.joints[model.getJointId(n)].idx_v for n in doc.coordinate_joints]
    assert model.nv == robot.dof
    _, _, values = _urdf_joint_maps(robot, doc)
    for _ in range(N_STATES):
        q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, robot.dof))
        pq = _configuration(model, values(q))
        names = doc.coordinate_joints
        v = _tangent(model, dict(zip(names, qd, strict=True)))
        a = _tangent(model, dict(zip(names, qdd, strict=True)))
        tau = pin.rnea(model, data, pq, v, a)[idx_v]
        np.testing.assert_allclose(tau, robot.inverse_dynamics(q, qd, qdd), atol=TOL)
        # Fresh Data: Pinocchio 4.1's crba with two mimics of one joint is right on a new Data
        # only (a second call on the same Data gets wrong B[theta2, d5]; stack-of-tasks/pinocchio
        # issue 2710 is of this kind).
        B = pin.crba(model, model.createData(), pq)
        B = np.triu(B) + np.triu(B, 1).T
        np.testing.assert_allclose(B[np.ix_(idx_v, idx_v)], robot.mass_matrix(q), atol=TOL)


def test_davinci_parallelogram_becomes_mimic_joints():
    robot = dhdyn.load("davinci-xi")
    doc = urdf_from_robot(robot)
    c = robot.constants
    assert doc.coordinate_joints == ("joint1", "joint2", "joint5")
    # theta3 = -theta2 - gamma + sigma - pi/2 and theta4 = theta2 - sigma (the notes' table)
    assert doc.mimics["joint3"].joint == "joint2"
    assert doc.mimics["joint3"].multiplier == -1.0
    assert doc.mimics["joint3"].offset == pytest.approx(-c["gamma"] + c["sigma"] - math.pi / 2)
    assert doc.mimics["joint4"].multiplier == 1.0
    assert doc.mimics["joint4"].offset == pytest.approx(-c["sigma"])
    root = ET.fromstring(doc.text)
    joint3 = root.find("joint[@name='joint3']")
    limit = joint3.find("limit")
    # theta2 in [-1, 1] maps onto theta3 = -theta2 + offset, both ends swapped
    offset = doc.mimics["joint3"].offset
    assert float(limit.get("lower")) == pytest.approx(-1.0 + offset)
    assert float(limit.get("upper")) == pytest.approx(1.0 + offset)
    assert joint3.find("mimic").get("joint") == "joint2"


def test_defaults_are_written_and_reported():
    doc = urdf_from_robot(dhdyn.load("polar"))
    root = ET.fromstring(doc.text)
    joint1, joint2 = root.find("joint[@name='joint1']"), root.find("joint[@name='joint2']")
    assert joint1.get("type") == "continuous"
    assert joint2.get("type") == "prismatic"
    assert float(joint1.find("limit").get("effort")) == DEFAULT_EFFORT
    assert "joint1: a continuous joint (no position limits)" in doc.notes
    assert f"joint2: effort = {DEFAULT_EFFORT:g}" in doc.notes


def test_export_is_deterministic_and_names_no_path():
    first = urdf_from_robot(dhdyn.load("puma560")).text
    assert first == urdf_from_robot(dhdyn.load("puma560")).text
    assert "do not edit" in first
    assert "/" not in first.split("\n")[1].replace("-->", "")


@pytest.mark.parametrize(
    ("theta", "match"),
    [
        ("q1 + q2", r"joint 'elbow' depends on 2 coordinates \(q1, q2\)"),
        ("sin(q2)", r"joint 'elbow' is not affine in 'q2'"),
        ("2*q2", r"no joint has coordinate 'q2' \(times 1 or -1\)"),
    ],
)
def test_couplings_urdf_cannot_express_are_errors(tmp_path, theta, match):
    robot = _robot_from(tmp_path, BAD_ROW.format(theta=theta), "bad")
    with pytest.raises(ValueError, match=match):
        urdf_from_robot(robot)


def test_cli_writes_a_file_pinocchio_loads(tmp_path, capsys):
    out = tmp_path / "dv.urdf"
    assert main(["export-urdf", "davinci-xi", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "joint3  joint2" in printed
    assert pin.buildModelFromUrdf(str(out), mimic=True).nv == 3


def test_cli_error_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_ROW.format(theta="q1 + q2"), encoding="utf-8")
    assert main(["export-urdf", str(path), "-o", str(tmp_path / "bad.urdf")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "joint 'elbow' depends on 2 coordinates" in err


def test_export_urdf_from_python_reloads_to_the_same_dynamics(tmp_path, rng):
    """dhdyn.export_urdf (DESIGN.md's Python name) writes the CLI's document; dhdyn.load of it
    (the URDF import, which shares no code with the writer) gives the same dynamics."""
    robot = dhdyn.load("puma560")
    path = tmp_path / "nested" / "puma560.urdf"
    doc = dhdyn.export_urdf(robot, path)
    assert path.read_text(encoding="utf-8") == doc.text == urdf_from_robot(robot).text
    with pytest.warns(dhdyn.RobotFileWarning):  # link 3's published inertia (docs/any-arm.md)
        back = dhdyn.load(str(path))
    q, qd, qdd = (rng.uniform(-1, 1, (4, robot.dof)) for _ in range(3))
    np.testing.assert_allclose(
        back.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd), atol=1e-9
    )
    with pytest.raises(ValueError, match="dhdyn.export_urdf takes a dhdyn.Robot, got str"):
        dhdyn.export_urdf("puma560", path)
