"""URDF export: a robot file as links, joints and inertials for Pinocchio and ROS tools.

How a DH row becomes URDF. URDF moves a child link about (or along) an axis of the *joint
frame*, which sits at a fixed ``origin`` in the parent link's frame; the child link's frame is
the joint frame after the motion. Each DH row ``<row>`` gives:

- a joint ``<row>`` (revolute, prismatic or fixed) from the parent row's frame link (``base``
  for a row on the base) to the moving body link ``<row>_link``;
- a fixed joint ``<row>_frame_joint`` from ``<row>_link`` to a massless link ``<row>_frame``,
  whose frame is the row's DH frame i (children attach to it, and ``robot.frames(q)[i + 1]``
  is its pose).

Standard DH (row i is Rz(theta) Tz(d) Tx(a) Rx(alpha)) moves about z_{i-1}: the joint frame is
frame i-1 turned by the constant part of theta (revolute) or shifted by the constant part of d
(prismatic), the axis is z, and the rest of the row (Tz(d) Tx(a) Rx(alpha), or
Rz(theta) Tx(a) Rx(alpha)) is the origin of ``<row>_frame_joint``. Modified DH (Craig) moves
about z_i: the whole row's constant part is the joint origin and the DH frame is the body
frame itself. The link's inertial is written in the body link's frame: centre of mass and the
inertia tensor about it, rotated into that frame (``rpy = 0``).

Joint values. A URDF joint that *drives* a coordinate has the coordinate itself as its value
(the constant offset of the DH variable is built into the origin; a variable ``-q + c`` turns
the axis to ``-z``), so a Pinocchio configuration is dhdyn's ``q`` in the order of
:attr:`Urdf.coordinate_joints`. Every other row whose variable is affine in one coordinate
(the da Vinci parallelogram: ``theta3 = -theta2 - gamma + sigma - pi/2``) becomes a
``<mimic joint=driver multiplier=m offset=c>``, and its URDF value is then its DH variable
(URDF: value = multiplier * driver + offset). A row that depends on two coordinates, or on one
nonlinearly, cannot be written as URDF and is an error naming the row.

Defaults URDF requires but a robot file may not give (:attr:`Urdf.notes` lists those used):
``effort`` :data:`DEFAULT_EFFORT` and ``velocity`` :data:`DEFAULT_VELOCITY` for every moving
joint; a revolute coordinate without position limits becomes a ``continuous`` joint; a
prismatic one without them keeps URDF's default ``lower = upper = 0`` (a tool that enforces
limits will hold it still). URDF has no gravity: the file's gravity is written in a comment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.etree import ElementTree as ET

import numpy as np
import sympy as sp

from dhdyn.model.parameters import numeric_base_tool, numeric_parameters
from dhdyn.model.robot_model import Convention, RobotModel
from dhdyn.model.transforms import rpy_from_matrix
from dhdyn.text import xml_comment, xml_text

DEFAULT_EFFORT = 1000.0
"""Effort limit (N m or N) written where the robot file gives none: large, so not binding."""
DEFAULT_VELOCITY = 10.0
"""Velocity limit (rad/s or m/s) written where the robot file gives none."""

_ZERO = 1e-14
"""Numbers smaller than this in magnitude are written as 0 (cos(pi/2) is 6e-17)."""
_UNIT_SLOPE_TOL = 1e-12


@dataclass(frozen=True)
class JointMotion:
    """How one DH row's variable depends on the coordinates: ``slope * q[coordinate] + offset``."""

    coordinate: int
    slope: float
    offset: float


@dataclass(frozen=True)
class Mimic:
    """A URDF mimic joint: value = ``multiplier`` * value of ``joint`` + ``offset``."""

    joint: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Urdf:
    """An exported URDF document.

    Attributes
    ----------
    text : str
        The XML document.
    coordinate_joints : tuple of str
        The URDF joint whose value is each coordinate, in ``robot.coordinates`` order.
    mimics : dict of str to Mimic
        The mimic joints, by name.
    notes : tuple of str
        The defaults written where the robot file gives none, one ``"<joint>: <what>"`` each.
    armature : tuple of float or None
        The reflected rotor inertia of each coordinate (``robot.coordinates`` order) for
        Pinocchio's ``model.armature``, which URDF cannot carry; None without drives or with
        a coupled transmission (see :func:`drive_terms`).
    frame_links : dict of str to str
        For each DH row (and ``"base"``, frame 0), the URDF link whose frame is its DH frame:
        ``<row>_frame`` unless that name was taken (then a suffix makes it unique).
    """

    text: str
    coordinate_joints: tuple[str, ...]
    mimics: dict[str, Mimic]
    notes: tuple[str, ...]
    armature: tuple[float, ...] | None = None
    frame_links: dict[str, str] | None = None

    def write(self, path) -> None:
        """Write the document to ``path`` (UTF-8)."""
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(self.text)


def joint_motions(model: RobotModel) -> list[JointMotion | None]:
    """Each row's variable as an affine function of one coordinate (``None`` for fixed rows).

    Raises
    ------
    ValueError
        Naming the row, when its variable depends on two or more coordinates or on one
        nonlinearly: URDF's mimic joints are affine in one other joint.
    """
    out: list[JointMotion | None] = []
    subs = model.constant_values
    for joint in model.joints:
        if joint.variable is None:
            out.append(None)
            continue
        expr = sp.expand(joint.variable.subs(subs))
        used = [k for k, s in enumerate(model.q) if s in expr.free_symbols]
        if len(used) != 1:
            names = ", ".join(model.coordinates[k] for k in used)
            raise ValueError(
                f"{model.name}: joint '{joint.name}' depends on {len(used)} coordinates ({names}); "
                "a URDF mimic joint follows exactly one other joint"
            )
        k = used[0]
        slope = sp.diff(expr, model.q[k])
        if slope.free_symbols:
            raise ValueError(
                f"{model.name}: joint '{joint.name}' is not affine in '{model.coordinates[k]}' "
                f"(variable {joint.variable}); a URDF mimic joint is multiplier * other + offset"
            )
        offset = expr.subs(model.q[k], 0)
        out.append(JointMotion(k, float(slope), float(offset)))
    return out


def urdf_from_robot(robot) -> Urdf:
    """The URDF of a robot: links with inertials, joints from the DH rows, limits, mimics.

    Parameters
    ----------
    robot : dhdyn.Robot

    Returns
    -------
    Urdf

    Raises
    ------
    ValueError
        For a coupling URDF cannot express (see :func:`joint_motions`), or a coordinate that no
        row carries with slope +1 or -1.

    Examples
    --------
    >>> import dhdyn
    >>> doc = urdf_from_robot(dhdyn.load("davinci-xi"))
    >>> doc.coordinate_joints
    ('joint1', 'joint2', 'joint5')
    >>> doc.mimics["joint3"].joint, doc.mimics["joint3"].multiplier
    ('joint2', -1.0)
    """
    model = robot.model
    motions = joint_motions(model)
    drivers = _drivers(model, motions)
    params = numeric_parameters(model)
    notes: list[str] = []
    root = _root_element(model)
    base, tool = numeric_base_tool(model)
    unique = _Names(model.joint_names)
    base_link = unique("base")
    if base is not None:
        world = unique("world")
        _element(root, "link", name=world)
        _fixed_link(root, world, base_link, _homogeneous(*base), unique("world_base_joint"))
    else:
        _element(root, "link", name=base_link)
    body_links = [unique(f"{j.name}_link") for j in model.joints]
    frame_links = [unique(f"{j.name}_frame") for j in model.joints]
    frame_joints = [unique(f"{j.name}_frame_joint") for j in model.joints]
    mimics: dict[str, Mimic] = {}
    drive_info = drive_terms(robot)
    if drive_info is not None and drive_info["coupled"]:
        root.append(_comment_element(_coupled_text(robot, drive_info)))
        notes.append(f"transmission: {_coupled_text(robot, drive_info)}")
    for i, (joint, row, motion) in enumerate(zip(model.joints, params, motions, strict=True)):
        parent = base_link if joint.parent < 0 else frame_links[joint.parent]
        before, after, axis_sign = _split_row(model.convention, row, joint.type, motion, drivers, i)
        link = body_links[i]
        body = _element(root, "link", name=link)
        _inertial(body, row, after)
        _element(root, "link", name=frame_links[i])
        mimic = None
        if motion is not None and drivers[motion.coordinate] != i:
            driver = drivers[motion.coordinate]
            # The driver's URDF value is q_k itself (its slope's sign is in its axis), so this
            # row's variable slope * q_k + offset is a mimic of it with multiplier = slope.
            mimic = Mimic(model.joints[driver].name, motion.slope, motion.offset)
            mimics[joint.name] = mimic
        urdf_type, limit = _limits(model, joint, motion, mimic, notes)
        element = _joint_element(
            root, joint, urdf_type, parent, link, before, axis_sign, limit, mimic
        )
        if drive_info is not None and motion is not None and drivers[motion.coordinate] == i:
            _drive_elements(element, drive_info, motion.coordinate)
        frame = _element(root, "joint", name=frame_joints[i], type="fixed")
        _element(frame, "parent", link=link)
        _element(frame, "child", link=frame_links[i])
        _origin(frame, after)
    if tool is not None:
        _fixed_link(
            root, frame_links[-1], unique("tool"), _homogeneous(*tool), unique("tool_joint")
        )
    ET.indent(root, space="  ")
    text = '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode")
    coordinate_joints = tuple(model.joints[d].name for d in drivers)
    armature = None
    if drive_info is not None and not drive_info["coupled"]:
        armature = tuple(float(x) for x in drive_info["armature"])
    frames = {"base": base_link, **dict(zip(model.joint_names, frame_links, strict=True))}
    return Urdf(text + "\n", coordinate_joints, mimics, tuple(notes), armature, frames)


def _root_element(model):
    """The ``<robot>`` element with the comments naming the source model, its convention,
    coordinates and gravity."""
    # ElementTree escapes every name in attributes (a joint name cannot add markup);
    # comments and forbidden characters go through dhdyn.text.
    root = ET.Element("robot", name=xml_text(model.name))
    root.append(
        ET.Comment(
            " Generated by dhdyn (dhdyn export-urdf) from the robot model "
            f"{xml_comment(model.name)}: do not edit. "
        )
    )
    root.append(
        ET.Comment(
            f" {model.convention.value} DH; coordinates: "
            f"{xml_comment(', '.join(model.coordinates))}. URDF has no gravity: this model's is "
            f"{_vec(model.world_gravity or model.gravity)} m/s^2 in the "
            f"{'world' if model.base is not None else 'base'} frame. "
        )
    )
    return root


def _joint_element(root, joint, urdf_type, parent, link, before, axis_sign, limit, mimic):
    """A row's ``<joint>``: parent and child links, origin, axis, limit and mimic."""
    element = _element(root, "joint", name=joint.name, type=urdf_type)
    _element(element, "parent", link=parent)
    _element(element, "child", link=link)
    _origin(element, before)
    if joint.type.kind.moves:
        _element(element, "axis", xyz=f"0 0 {_num(axis_sign)}")
    if limit:
        _element(element, "limit", **limit)
    if mimic is not None:
        _element(
            element,
            "mimic",
            joint=mimic.joint,
            multiplier=_num(mimic.multiplier),
            offset=_num(mimic.offset),
        )
    return element


class _Names:
    """Names made unique: a name already taken (a row's own, or one given before) gets the
    first free suffix ``_2``, ``_3``, ... (so101 has a joint ``<row>_frame_joint``)."""

    def __init__(self, taken):
        self.taken = set(taken)

    def __call__(self, name: str) -> str:
        out, k = name, 2
        while out in self.taken:
            out, k = f"{name}_{k}", k + 1
        self.taken.add(out)
        return out


def _element(parent, tag: str, **attributes) -> ET.Element:
    """A child element; attribute values are cleaned of characters XML forbids."""
    return ET.SubElement(parent, tag, {k: xml_text(v) for k, v in attributes.items()})


def _comment_element(text: str) -> ET.Element:
    return ET.Comment(f" {xml_comment(text)} ")


def _drivers(model: RobotModel, motions) -> list[int]:
    """For each coordinate, the row whose URDF value it is: the first that carries it with
    slope +1, else the first with slope -1. The first, because Pinocchio refuses a mimic joint
    whose driver comes after it in the tree (dvrk-psm's pitch_back drives the bars below it);
    a driver's offset goes into its origin."""
    drivers = []
    for k, name in enumerate(model.coordinates):
        carried = [(i, m) for i, m in enumerate(motions) if m is not None and m.coordinate == k]

        def rank(item):
            i, m = item
            return (abs(m.slope - 1) >= _UNIT_SLOPE_TOL, m.slope < 0, i)

        rows = [i for i, m in sorted(carried, key=rank) if abs(abs(m.slope) - 1) < _UNIT_SLOPE_TOL]
        if not rows:
            raise ValueError(
                f"{model.name}: no joint has coordinate '{name}' (times 1 or -1) as its variable; "
                "URDF needs one joint whose value is the coordinate"
            )
        drivers.append(rows[0])
    return drivers


def _split_row(convention, row, jtype, motion, drivers, i):
    """(origin of the joint, transform from the body link to DH frame i, axis sign)."""
    # The constant part of the variable goes into the origin for a driver; a mimic keeps it in
    # its URDF value (the mimic offset), so its origin has none.
    is_driver = motion is not None and drivers[motion.coordinate] == i
    const = motion.offset if is_driver else 0.0
    sign = float(np.sign(motion.slope)) if is_driver else 1.0
    if row.origin is not None:
        return _homogeneous(*row.origin), np.eye(4), sign
    d, theta, a, alpha = row.entries(const)
    if convention is Convention.STANDARD:
        # the factor that holds the joint variable moves; the rest is the fixed origin after it
        if jtype.kind.variable == "theta":
            return _rz(theta), _tz(d) @ _tx(a) @ _rx(alpha), sign
        if jtype.kind.variable == "d":
            return _tz(d), _rz(theta) @ _tx(a) @ _rx(alpha), sign
        return _rz(theta) @ _tz(d) @ _tx(a) @ _rx(alpha), np.eye(4), sign
    # Craig eq. 3.6: the motion Rz or Tz is the last factor, about z_i of the row's own frame.
    return _rx(alpha) @ _tx(a) @ _rz(theta) @ _tz(d), np.eye(4), sign


def _homogeneous(R, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _fixed_link(root, parent: str, child: str, T, joint: str) -> None:
    """A massless link ``child`` fixed to the existing link ``parent`` at ``T``."""
    _element(root, "link", name=child)
    element = _element(root, "joint", name=joint, type="fixed")
    _element(element, "parent", link=parent)
    _element(element, "child", link=child)
    _origin(element, T)


def _limits(model, joint, motion, mimic, notes):
    """(URDF joint type, the attributes of its <limit/> or None)."""
    if motion is None:
        return "fixed", None
    coord = model.coordinates[motion.coordinate]
    lim = model.limits.get(coord)
    scale = abs(mimic.multiplier) if mimic else 1.0
    effort = lim.effort if lim and lim.effort is not None else None
    velocity = lim.velocity if lim and lim.velocity is not None else None
    if effort is None:
        notes.append(f"{joint.name}: effort = {DEFAULT_EFFORT:g}")
    if velocity is None:
        notes.append(f"{joint.name}: velocity = {DEFAULT_VELOCITY:g}")
    # A mimic's torque and rate are its driver's divided / multiplied by |multiplier|.
    effort = DEFAULT_EFFORT if effort is None else effort / scale
    velocity = DEFAULT_VELOCITY * scale if velocity is None else velocity * scale
    attrs = {"effort": _num(effort), "velocity": _num(velocity)}
    if lim is None or lim.lower is None:
        unlimited = joint.type.kind.urdf_unlimited
        if unlimited is not None:
            notes.append(f"{joint.name}: a {unlimited} joint (no position limits)")
            return unlimited, attrs
        notes.append(f"{joint.name}: lower = upper = 0, URDF's default (no position limits)")
        return joint.type.kind.urdf, attrs
    lower, upper = lim.lower, lim.upper
    if mimic:
        ends = sorted(mimic.multiplier * v + mimic.offset for v in (lower, upper))
        lower, upper = ends
    return joint.type.kind.urdf, {"lower": _num(lower), "upper": _num(upper), **attrs}


def _inertial(link, row, after) -> None:
    """The <inertial> of a row's link, in the body link's frame (DH frame i is ``after``)."""
    if row.mass == 0 and not np.any(row.inertia):
        return
    R, p = after[:3, :3], after[:3, 3]
    com = p + R @ row.com
    inertia = R @ row.inertia @ R.T
    element = _element(link, "inertial")
    _element(element, "origin", xyz=_vec(com), rpy="0 0 0")
    _element(element, "mass", value=_num(row.mass))
    _element(
        element,
        "inertia",
        ixx=_num(inertia[0, 0]),
        ixy=_num(inertia[0, 1]),
        ixz=_num(inertia[0, 2]),
        iyy=_num(inertia[1, 1]),
        iyz=_num(inertia[1, 2]),
        izz=_num(inertia[2, 2]),
    )


def _origin(parent, T) -> None:
    _element(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(rpy_from_matrix(T[:3, :3])))


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _tz(d):
    T = np.eye(4)
    T[2, 3] = d
    return T


def _tx(a):
    T = np.eye(4)
    T[0, 3] = a
    return T


def _num(value: float) -> str:
    """Shortest round-trip text of a float; tiny values and -0 as 0 (deterministic output)."""
    value = float(value)
    if abs(value) < _ZERO:
        return "0"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def _vec(values) -> str:
    return " ".join(_num(v) for v in values)


# --- drives (docs/robot-file-drives.md, "URDF") -------------------------------------------------
def drive_terms(robot) -> dict | None:
    """The drives on the coordinate side, as URDF can say them, or None without drives.

    With a diagonal transmission A (always so without ``[transmission]``), each coordinate k
    has its own armature Jm/a^2, damping Fv/a^2, Coulomb friction Fc/|a| and offset Fo/a
    (a = A[k, k]); otherwise ``coupled`` is True and only the matrices exist.
    """
    if robot.model.drives is None:  # without drives, no need to set up the dynamics
        return None
    drives = robot.numeric_dynamics.drives
    if drives is None:
        return None
    A = drives.A
    coupled = bool(np.any(np.abs(A - np.diag(np.diag(A))) > 0))
    a = np.diag(A)
    return {
        "coupled": coupled,
        "armature": drives.rotor_inertia / a**2,
        "damping": drives.viscous / a**2,
        "friction": drives.coulomb / np.abs(a),
        "offset": drives.offset / a,
        "A": A,
        "rotor_matrix": drives.rotor_matrix,
    }


def _drive_elements(joint, drive: dict, k: int) -> None:
    """URDF's <dynamics> (viscous damping, Coulomb friction) and a comment for the rest."""
    if drive["coupled"]:
        return
    _element(
        joint, "dynamics", damping=_num(drive["damping"][k]), friction=_num(drive["friction"][k])
    )
    extra = []
    if drive["armature"][k]:
        extra.append(f"armature {_num(drive['armature'][k])} (reflected rotor inertia)")
    if drive["offset"][k]:
        extra.append(f"friction offset {_num(drive['offset'][k])}")
    if extra:
        text = "dhdyn drive: " + ", ".join(extra) + "; URDF has no tag for these"
        joint.append(_comment_element(text))


def _coupled_text(robot, drive: dict) -> str:
    rows = "; ".join(" ".join(_num(x) for x in row) for row in drive["A"])
    rotor = "; ".join(" ".join(_num(x) for x in row) for row in drive["rotor_matrix"])
    return (
        f"coupled transmission q = A m, A = [{rows}] (rows {', '.join(robot.coordinates)}): "
        "URDF cannot write it, so no armature, damping or friction is written; the reflected "
        f"rotor inertia on the coordinates is [{rotor}]"
    )
