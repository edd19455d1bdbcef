"""URDF import against Pinocchio reading the same URDF (Pinocchio is the peer, not the parser:
dhdyn reads the files with defusedxml + urdf_parser_py).

Test data: URDFs of example-robot-data 6.0.0, vendored without meshes in ``tests/data/urdf``
(every file of the set round-trips in ``test_urdf_roundtrip.py``): Panda (with its mimic
finger), UR5, the TALOS humanoid's left arm (with its gripper's mimic joints).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import RobotFileError
from dhdyn.io.urdf_import import UrdfError, import_urdf

pin = pytest.importorskip("pinocchio")

TOL = 1e-9


DATA = Path(__file__).parent / "data" / "urdf"  # example-robot-data 6.0.0, see its README
URDFS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "talos-left-arm": "talos_data/robots/talos_left_arm.urdf",
}


# Every kind of joint the import takes, in a tree: continuous and prismatic joints on odd axes,
# two moving branches from one link, fixed links carrying mass (one between two moving joints),
# an inertial with its own rpy, and a mimic with multiplier and offset.
SYNTHETIC = """<?xml version="1.0"?>
<robot name="synthetic">
  <link name="root"/>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.1" rpy="0.3 -0.2 0.5"/><mass value="1.5"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.0015" izz="0.025"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.1 0 0.02" rpy="0 0 0"/><mass value="0.9"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.008"/></inertial>
  </link>
  <link name="bracket">
    <inertial><origin xyz="0 0.03 0" rpy="0.1 0 0"/><mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0015"/></inertial>
  </link>
  <link name="l3">
    <inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="l4">
    <inertial><origin xyz="0.02 0.01 0" rpy="0 0.4 0"/><mass value="0.3"/>
      <inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" iyz="0" izz="0.0025"/></inertial>
  </link>
  <link name="l5">
    <inertial><origin xyz="0 0 0.01" rpy="0 0 0"/><mass value="0.1"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0002"/></inertial>
  </link>
  <joint name="a" type="continuous">
    <parent link="root"/><child link="l1"/>
    <origin xyz="0.1 -0.05 0.3" rpy="0.2 0.1 -0.4"/><axis xyz="0 0.6 0.8"/>
  </joint>
  <joint name="b" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0.02 0.25" rpy="-0.5 0.3 0.2"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="20" velocity="3"/>
  </joint>
  <joint name="fix" type="fixed">
    <parent link="l2"/><child link="bracket"/><origin xyz="0.3 0.01 0" rpy="0 0.7 0"/>
  </joint>
  <joint name="c" type="prismatic">
    <parent link="bracket"/><child link="l3"/>
    <origin xyz="0.02 0 0.05" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="0.2" effort="50" velocity="0.5"/>
  </joint>
  <joint name="d" type="revolute">
    <parent link="l2"/><child link="l4"/>
    <origin xyz="0.1 0.2 -0.05" rpy="1.0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/>
  </joint>
  <joint name="e" type="revolute">
    <parent link="l4"/><child link="l5"/>
    <origin xyz="0.05 0 0.02" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="5" velocity="2"/>
    <mimic joint="d" multiplier="2.0" offset="0.3"/>
  </joint>
</robot>
"""


@pytest.fixture(params=sorted(URDFS) + ["synthetic"])
def urdf(request, tmp_path):
    if request.param == "synthetic":
        path = tmp_path / "synthetic.urdf"
        path.write_text(SYNTHETIC, encoding="utf-8")
        return path
    return DATA / URDFS[request.param]


def _pin_full(path, gravity):
    model = pin.buildModelFromUrdf(str(path))  # every joint its own, mimic tags ignored
    model.gravity.linear = np.asarray(gravity, dtype=float)
    return model, model.createData()


def _configuration(model, u):
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = [math.cos(u[joint.idx_v]), math.sin(u[joint.idx_v])]
        elif joint.nq == 1:
            q[joint.idx_q] = u[joint.idx_v]
    return q


def _urdf_values(robot, model, imported, q):
    """Pinocchio joint values u (nv,) for dhdyn coordinates q: the coordinate for a driver,
    multiplier * driver + offset for a mimic (as URDF defines it)."""
    import xml.etree.ElementTree as ET

    u = np.zeros(model.nv)
    values = dict(zip(robot.coordinates, q, strict=True))
    root = ET.parse(imported).getroot()
    mimic = {}
    for j in root.findall("joint"):
        m = j.find("mimic")
        if m is not None:
            mimic[j.get("name")] = (
                m.get("joint"),
                float(m.get("multiplier", 1.0)),
                float(m.get("offset", 0.0)),
            )
    for jid in range(1, model.njoints):
        name = model.names[jid]
        if name in mimic:
            driver, mult, off = mimic[name]
            u[model.joints[jid].idx_v] = mult * values[driver] + off
        else:
            u[model.joints[jid].idx_v] = values[name]
    return u


def _jacobian_u(robot, model, path):
    """du/dq (nv, dof), by differences of the exact affine map (mimics are affine)."""
    u0 = _urdf_values(robot, model, path, np.zeros(robot.dof))
    return np.column_stack(
        [_urdf_values(robot, model, path, np.eye(robot.dof)[k]) - u0 for k in range(robot.dof)]
    )


def test_frames_and_dynamics_equal_pinocchio(urdf, rng):
    robot = dhdyn.load(urdf)
    imported = import_urdf(urdf)
    model, data = _pin_full(urdf, robot.world_gravity)
    U = _jacobian_u(robot, model, urdf)
    index = {name: k for k, name in enumerate(robot.model.joint_names)}
    for q, qd, qdd in rng.uniform(-1, 1, (4, 3, robot.dof)):
        u = _urdf_values(robot, model, urdf, q)
        qp = _configuration(model, u)
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        frames = robot.frames(q)
        compared = 0
        for link, (row, T) in imported.link_frames.items():
            if not model.existFrame(link):
                continue
            ours = frames[0 if row == "base" else index[row] + 1] @ T
            theirs = data.oMf[model.getFrameId(link)].homogeneous
            assert np.abs(ours - theirs).max() < 1e-12, link
            compared += 1
        assert compared == len(imported.link_frames)  # every URDF link
        tau = pin.rnea(model, data, qp, U @ qd, U @ qdd)
        assert np.abs(U.T @ tau - robot.inverse_dynamics(q, qd, qdd)).max() < TOL
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.abs(U.T @ M @ U - robot.mass_matrix(q)).max() < TOL
        g = pin.computeGeneralizedGravity(model, data, qp)
        assert np.abs(U.T @ g - robot.gravity_torques(q)).max() < TOL


def test_mimic_joints_are_coupled_rows():
    robot = dhdyn.load(DATA / URDFS["panda"])
    assert "panda_finger_joint2" not in robot.coordinates
    row = robot.model.joint_index("panda_finger_joint2")
    assert row in robot.model.coupled_joints


def test_reexport_reads_to_the_same_numbers(urdf, rng, tmp_path):
    """import-urdf, then export-urdf of the robot file: Pinocchio on the export gives the
    imported robot's dynamics."""
    from dhdyn.io.urdf_write import urdf_from_robot

    robot = dhdyn.load(urdf)
    text = import_urdf(urdf).text
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    again = dhdyn.load(path)
    doc = urdf_from_robot(again)
    out = tmp_path / "arm.urdf"
    doc.write(out)
    model = pin.buildModelFromUrdf(str(out))
    model.gravity.linear = np.asarray(again.world_gravity)
    data = model.createData()
    U = np.zeros((model.nv, robot.dof))
    for k, name in enumerate(doc.coordinate_joints):
        U[model.joints[model.getJointId(name)].idx_v, k] = 1.0
    offsets = np.zeros(model.nv)
    for name, m in doc.mimics.items():
        v = model.joints[model.getJointId(name)].idx_v
        U[v] = m.multiplier * U[model.joints[model.getJointId(m.joint)].idx_v]
        offsets[v] = m.offset
    for q, qd, qdd in rng.uniform(-1, 1, (3, 3, robot.dof)):
        expected = robot.inverse_dynamics(q, qd, qdd)
        assert np.abs(again.inverse_dynamics(q, qd, qdd) - expected).max() < 1e-12
        qp = _configuration(model, U @ q + offsets)
        tau = pin.rnea(model, data, qp, U @ qd, U @ qdd)
        assert np.abs(U.T @ tau - expected).max() < TOL


def test_cli_import_urdf(urdf, tmp_path, capsys):
    from dhdyn.cli.main import main

    out = tmp_path / "arm.toml"
    assert main(["import-urdf", str(urdf), "-o", str(out)]) == 0
    robot = dhdyn.load(out)
    assert robot.dof == dhdyn.load(urdf).dof


BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>
<robot name="x"><link name="&lol2;"/></robot>
"""


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (BOMB, "refused XML"),
        ("<robot name='x'><link name='a'/>", "not valid XML"),
        ("<robots/>", "not <robot>"),
        (
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
            "not supported",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
            "no revolute",
        ),
    ],
)
def test_untrusted_urdf_is_one_clear_error(tmp_path, text, message):
    path = tmp_path / "bad.urdf"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(UrdfError, match=message) as info:
        dhdyn.load(path)
    assert isinstance(info.value, RobotFileError)
    assert "bad.urdf" in str(info.value)
