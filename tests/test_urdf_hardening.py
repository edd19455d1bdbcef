"""URDF import: limits as values, elements without kinematics ignored, negligible non-physical
bodies projected, every number checked, names escaped and cut, nothing written before it loads;
and the exporter's mimic drivers and unique names (issues 21 and 22)."""

from __future__ import annotations

import math
import re
import tomllib
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import RobotFileError, RobotFileWarning
from dhdyn.io.robot_file_write import toml_string
from dhdyn.io.urdf_import import UrdfError, import_urdf, write_robot_file
from dhdyn.io.urdf_write import urdf_from_robot

DATA = Path(__file__).parent / "data" / "urdf"

ARM = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="root"/>
  <link name="l1">
    <inertial><origin xyz="0.01 0 0.1"/><mass value="1.5"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="{izz}"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.1 0 0.02"/><mass value="0.9"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.008"/></inertial>
  </link>
  <joint name="{j1}" type="revolute">
    <parent link="root"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="3"/>{extra}
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0.05 0 0.25" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="2"/>
  </joint>
</robot>
"""


def arm(tmp_path, name="arm", j1="j1", extra="", izz="0.025", file="arm.urdf"):
    path = tmp_path / file
    path.write_text(ARM.format(name=name, j1=j1, extra=extra, izz=izz), encoding="utf-8")
    return path


# --- limits are values -------------------------------------------------------------------------
LIMITED = """
name = "degrees"
coordinates = ["q1"]

[constants]
stop = 170

[limits.q1]
position = ["-stop*pi/180", "170*pi/180"]
velocity = "pi/2"
effort = 12

[[joints]]
name = "j1"
type = "revolute"
theta = "q1"
d = 0
a = 0.5
alpha = 0
mass = 1.0
com = [0.2, 0, 0]
inertia = [0.01, 0.01, 0.01, 0, 0, 0]
"""


def test_limits_in_degrees_are_expressions(tmp_path):
    path = tmp_path / "degrees.toml"
    path.write_text(LIMITED, encoding="utf-8")
    lim = dhdyn.load(path).model.limits["q1"]
    assert lim.lower == pytest.approx(-math.radians(170), abs=1e-15)
    assert lim.upper == pytest.approx(math.radians(170), abs=1e-15)
    assert lim.velocity == pytest.approx(math.pi / 2, abs=1e-15)
    assert lim.effort == 12.0


@pytest.mark.parametrize(
    ("position", "message"),
    [
        (
            '["-170*pi/180", "-180*pi/180"]',
            r"lower < upper; read \['-170\*pi/180', '-180\*pi/180'\]",
        ),
        ('["q1", 1]', r"unknown name 'q1'.*read 'q1'"),
        ('["1e400", 1]', r"read '1e400'"),
        ('["9**9**9", 1]', r"outside the limits.*read '9\*\*9\*\*9'"),
        ("[1, 2, 3]", r"position must be \[lower, upper\].*read \[1, 2, 3\]"),
    ],
)
def test_bad_limits_say_what_they_read(tmp_path, position, message):
    path = tmp_path / "degrees.toml"
    text = LIMITED.replace('position = ["-stop*pi/180", "170*pi/180"]', f"position = {position}")
    path.write_text(text, encoding="utf-8")
    with pytest.raises(RobotFileError, match=message) as info:
        dhdyn.load(path)
    assert "degrees.toml: field 'limits.q1'" in str(info.value)


@pytest.mark.parametrize(
    "name", ["xarm_description/urdf/xarm7.urdf", "z1_description/urdf/z1.urdf"]
)
def test_import_writes_the_urdf_limits_as_plain_numbers(name, tmp_path):
    from dhdyn.cli.main import main

    source = DATA / name
    out = tmp_path / "arm.toml"
    assert main(["import-urdf", str(source), "-o", str(out)]) == 0
    data = tomllib.loads(out.read_text(encoding="utf-8"))
    robot = dhdyn.load(out)
    compared = 0
    for joint in ET.parse(source).getroot().findall("joint"):
        limit = joint.find("limit")
        if joint.get("type") != "revolute" or limit is None or joint.find("mimic") is not None:
            continue
        table = data["limits"][joint.get("name")]
        assert table["position"] == [float(limit.get("lower")), float(limit.get("upper"))]
        assert all(isinstance(v, float) for v in table["position"])  # numbers, not expressions
        assert robot.model.limits[joint.get("name")].lower == float(limit.get("lower"))
        compared += 1
    assert compared >= 6


def test_huge_limits_are_numbers_not_pi_multiples(tmp_path):
    text = import_urdf(DATA / "iris_description/robots/iris.urdf").text
    assert not [line for line in text.splitlines() if line.startswith("position") and "pi" in line]
    assert "position = [-1e+16, 1e+16]" in text


# --- nothing written before it loads ------------------------------------------------------------
def test_import_urdf_leaves_no_unloadable_file(tmp_path, capsys):
    from dhdyn.cli.main import main

    out = tmp_path / "romeo.toml"
    source = DATA / "romeo_description/urdf/romeo_laas_small.urdf"
    assert main(["import-urdf", str(source), "-o", str(out)]) != 0
    err = capsys.readouterr().err
    assert "romeo_laas_small.urdf" in err and "'waist'" in err and "romeo.toml" not in err
    assert list(tmp_path.iterdir()) == []  # neither the output nor a temporary file


def test_a_failed_import_keeps_the_existing_output(tmp_path):
    out = tmp_path / "keep.toml"
    out.write_text("old", encoding="utf-8")
    with pytest.raises(UrdfError, match="romeo_laas_small.urdf: .*not positive semi-definite"):
        write_robot_file(DATA / "romeo_description/urdf/romeo_laas_small.urdf", out)
    assert out.read_text(encoding="utf-8") == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.toml"]


# --- elements without kinematics are ignored ----------------------------------------------------
NOISE = """
  <material name="m"><texture/></material>
  <transmission name="t"><joint name="nowhere"/></transmission>
  <gazebo reference="l1"><sensor type="camera" name="c"><weird a="b"/></sensor></gazebo>
  <sensor name="s" update_rate="fast"><parent link="l1"/></sensor>
"""


def test_elements_without_kinematics_are_ignored(tmp_path):
    plain = arm(tmp_path)
    noisy = tmp_path / "noisy.urdf"
    text = plain.read_text(encoding="utf-8").replace(
        '<link name="root"/>', '<link name="root"/>' + NOISE
    )
    text = text.replace(
        '<inertial><origin xyz="0.01 0 0.1"/>',
        '<visual><geometry><mesh/></geometry><material name="x"><texture/></material></visual>'
        "<collision><geometry><box/></geometry></collision>"
        '<inertial><origin xyz="0.01 0 0.1"/>',
    )
    noisy.write_text(text, encoding="utf-8")
    first = import_urdf(plain).text
    assert import_urdf(noisy).text == first.replace("arm.urdf", "noisy.urdf")


@pytest.mark.parametrize(
    "name",
    [
        "icub_description/robots/icub.urdf",  # <texture> without a filename
        "romeo_description/urdf/romeo.urdf",
        "pr2_description/urdf/pr2.urdf",  # <transmission> without <type>
    ],
)
def test_files_refused_over_visuals_before_now_load(name):
    robot = dhdyn.load(DATA / name)
    assert robot.dof > 10


# --- negligible non-physical bodies ---------------------------------------------------------------
def test_a_negligibly_non_psd_body_is_projected_with_a_warning(tmp_path):
    # l1 has principal moments 0.02, 0.03, izz: a slightly negative izz is far below 1e-6 of 0.03
    path = arm(tmp_path, izz="-1e-9")
    with pytest.warns(RobotFileWarning, match=r"link 'l1', field 'inertia': not positive semi"):
        robot = dhdyn.load(path)
    assert robot.dof == 2
    row = tomllib.loads(import_urdf(path).text)["joints"][0]
    assert row["inertia"][2] == 0.0  # the nearest PSD tensor: the negative moment set to 0


def test_a_clearly_non_psd_body_is_refused(tmp_path):
    path = arm(tmp_path, izz="-1e-3")
    with pytest.raises(UrdfError, match="arm.urdf: .*not positive semi-definite"):
        dhdyn.load(path)


def test_tiago_antennas_are_projected():
    with pytest.warns(RobotFileWarning, match="base_antenna_right_link"):
        robot = dhdyn.load(DATA / "tiago_description/robots/tiago_no_hand.urdf")
    assert robot.dof == 12  # Pinocchio's nq = 14: the two wheels are continuous (cos, sin)


# --- every number checked -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('<limit lower="-1" upper="1" effort="1" velocity="nan"/>', r'<limit velocity="nan">'),
        ('<limit lower="-1e308" upper="1" effort="1" velocity="1"/>', r'<limit lower="-1e308">'),
        ('<mimic joint="j2" multiplier="nan"/>', r'<mimic multiplier="nan">'),
        ('<mimic joint="j2" offset="inf"/>', r'<mimic offset="inf">'),
        ('<dynamics damping="nan" friction="0"/>', r'<dynamics damping="nan">'),
        ('<dynamics damping="0" friction="abc"/>', r'<dynamics friction="abc">'),
        ('<calibration rising="1e400"/>', r'<calibration rising="1e400">'),
        ('<safety_controller k_velocity="nan" k_position="1"/>', r"<safety_controller k_velocity"),
        ('<safety_controller soft_lower_limit="-inf" k_velocity="1"/>', r"soft_lower_limit"),
    ],
)
def test_every_joint_number_is_checked(tmp_path, extra, message):
    path = arm(tmp_path, extra=extra)
    with pytest.raises(UrdfError, match=message) as info:
        dhdyn.load(path)
    text = str(info.value)
    assert text.startswith("arm.urdf: joint 'j1': ") and "\n" not in text and len(text) < 200


def test_a_link_defined_twice_is_refused(tmp_path):
    path = arm(tmp_path)
    text = path.read_text(encoding="utf-8").replace(
        '<link name="root"/>', '<link name="root"/><link name="l2"/>'
    )
    path.write_text(text, encoding="utf-8")
    with pytest.raises(UrdfError, match=r"arm.urdf: link names given twice: 'l2'"):
        dhdyn.load(path)


def test_a_joint_defined_twice_is_refused(tmp_path):
    path = arm(tmp_path, j1="j2")
    with pytest.raises(UrdfError, match=r"joint names given twice: 'j2'"):
        dhdyn.load(path)


# --- names: escaped in the file, cut in messages --------------------------------------------------
@pytest.mark.parametrize(
    "name", ["line&#10;break", "quote &quot; and \\ back", "tab&#9;cr&#13;bidi\u202e"]
)
def test_any_robot_name_round_trips_through_the_file(tmp_path, name):
    path = arm(tmp_path, name=name)
    expected = ET.parse(path).getroot().get("name")
    out = tmp_path / "named.toml"
    model = write_robot_file(path, out)
    assert model.name == expected
    assert tomllib.loads(out.read_text(encoding="utf-8"))["name"] == expected
    assert dhdyn.load(out).name == expected


def test_toml_string_reads_back_every_character():
    text = "".join(chr(c) for c in range(0, 0x250)) + "\u202e\U0001f600"
    assert tomllib.loads(f"x = {toml_string(text)}")["x"] == text


def test_long_names_are_cut_in_messages(tmp_path):
    long = "n" * 100_000
    path = arm(tmp_path, j1=long, extra='<limit lower="0" upper="1" effort="1" velocity="nan"/>')
    with pytest.raises(UrdfError) as info:
        dhdyn.load(path)
    assert len(str(info.value)) < 250 and "n" * 77 + "..." in str(info.value)


def test_a_forest_is_named_by_its_first_roots(tmp_path):
    links = "".join(f'<link name="island{k}"/>' for k in range(20_000))
    path = arm(tmp_path)
    path.write_text(
        path.read_text(encoding="utf-8").replace(
            '<link name="root"/>', links + '<link name="root"/>'
        ),
        encoding="utf-8",
    )
    with pytest.raises(
        UrdfError, match=r"20001 trees \(roots 'island0', .* and 19996 more\)"
    ) as info:
        dhdyn.load(path)
    assert len(str(info.value)) < 300


# --- export: mimic drivers and unique names -----------------------------------------------------
GRIPPER = """<?xml version="1.0"?>
<robot name="gripper">
  <link name="palm"/>
  <link name="left"><inertial><origin xyz="0 0.01 0.02"/><mass value="0.1"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="5e-5"/></inertial></link>
  <link name="right"><inertial><origin xyz="0 -0.01 0.02"/><mass value="0.1"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="5e-5"/></inertial></link>
  <joint name="right_finger" type="prismatic">
    <parent link="palm"/><child link="right"/><origin xyz="0 -0.02 0.05"/><axis xyz="0 1 0"/>
    <limit lower="-0.02" upper="0" effort="10" velocity="0.1"/>
    <mimic joint="left_finger" multiplier="-1" offset="0.001"/>
  </joint>
  <joint name="left_finger" type="prismatic">
    <parent link="palm"/><child link="left"/><origin xyz="0 0.02 0.05"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.02" effort="10" velocity="0.1"/>
  </joint>
</robot>
"""


def test_a_mimic_first_in_the_tree_keeps_its_true_driver_sign_and_offset(tmp_path):
    """Baxter's and TALOS's grippers: the first row using the coordinate is the -1 mimic."""
    pin = pytest.importorskip("pinocchio")
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER, encoding="utf-8")
    robot = dhdyn.load(path)
    doc = urdf_from_robot(robot)
    assert doc.coordinate_joints == ("left_finger",)
    mimic = doc.mimics["right_finger"]
    assert (mimic.joint, mimic.multiplier) == ("left_finger", -1.0)
    out = tmp_path / "out.urdf"
    doc.write(out)
    model_in, model_out = (pin.buildModelFromUrdf(str(p)) for p in (path, out))
    data_in, data_out = model_in.createData(), model_out.createData()
    frames = import_urdf(path).link_frames
    for q in (0.0, 0.013):
        u_in = np.array([-q + 0.001 if n == "right_finger" else q for n in model_in.names[1:]])
        u_out = np.array(
            [-q + mimic.offset if n == "right_finger" else q for n in model_out.names[1:]]
        )
        pin.framesForwardKinematics(model_in, data_in, u_in)
        pin.framesForwardKinematics(model_out, data_out, u_out)
        for link, (row, T) in frames.items():
            ours = data_out.oMf[model_out.getFrameId(doc.frame_links[row])].homogeneous @ T
            theirs = data_in.oMf[model_in.getFrameId(link)].homogeneous
            assert np.abs(ours - theirs).max() < 1e-12, (link, q)


def test_export_names_are_unique_whatever_the_joints_are_called(tmp_path):
    pin = pytest.importorskip("pinocchio")
    path = arm(tmp_path, j1="j2_frame_joint")  # so101 has a '<row>_frame_joint'
    robot = dhdyn.load(path)
    doc = urdf_from_robot(robot)
    root = ET.fromstring(doc.text)
    joints = [j.get("name") for j in root.findall("joint")]
    links = [k.get("name") for k in root.findall("link")]
    assert len(joints) == len(set(joints)) and len(links) == len(set(links))
    assert "j2_frame_joint" in doc.coordinate_joints
    out = tmp_path / "out.urdf"
    doc.write(out)
    model = pin.buildModelFromUrdf(str(out))
    assert [n for n in model.names[1:]] == list(doc.coordinate_joints)
    assert re.search(r'name="j2_frame_joint_2"', doc.text)


def test_so101_exports_to_a_file_pinocchio_reads(tmp_path):
    pin = pytest.importorskip("pinocchio")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        robot = dhdyn.load(DATA / "so_arm_description/urdf/so101.urdf")
    out = tmp_path / "so101.urdf"
    urdf_from_robot(robot).write(out)
    assert pin.buildModelFromUrdf(str(out)).nq == 6


def test_only_computed_angles_near_pi_multiples_become_expressions():
    from dhdyn.io.urdf_import import _num

    assert _num(math.pi / 2, "angle") == "pi/2"
    assert _num(-3 * math.pi / 4 * (1 + 2e-16), "angle") == "-3*pi/4"  # rounding noise
    assert _num(math.pi / 2 + 1e-13, "angle") == math.pi / 2 + 1e-13  # a real offset stays
    assert _num(3e15 * math.pi, "angle") == 3e15 * math.pi  # no pi multiple at that size
    assert _num(-2 * math.pi, "exact") == -2 * math.pi  # a number read from the URDF
    assert _num(math.pi, "length") == math.pi
    assert _num(4e-16, "angle") == 0.0 and _num(4e-16, "length") == 0.0
