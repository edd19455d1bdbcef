"""URDF import, reading: a URDF file parsed safely into its links and joints.

URDF is untrusted input: the XML is parsed by ``defusedxml`` (no DTD, no entities, no external
references) and cut down to the elements that carry kinematics and dynamics before
``urdf_parser_py`` reads the model; files over :data:`MAX_BYTES` or with more than
:data:`MAX_JOINTS` joints are refused, and so is every number that is not finite or too large;
every problem is one :class:`UrdfError` naming the file and the joint. The DH construction
from what :func:`read_urdf` returns is :mod:`dhdyn.io.urdf_import`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.errors import RobotFileError, RobotFileWarning
from dhdyn.model.robot_model import JOINT_KINDS, JointType
from dhdyn.model.transforms import rpy_matrix_numeric

MAX_BYTES = 20_000_000
MAX_JOINTS = 1000
MAX_MAGNITUDE = 1e9
"""Largest mass (kg), inertia entry (kg m^2) or length (m) read: past it the products of the
conversion (m c, m |c|^2) overflow floats, and no arm is that size."""


class UrdfError(RobotFileError):
    """A URDF file that cannot be imported; the message names the file and the joint."""


@dataclass
class UrdfJoint:
    """A joint as the URDF gives it (origin: parent link frame -> joint frame)."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link frame -> joint frame
    axis: np.ndarray
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    mimic: tuple[str, float, float] | None = None

    @property
    def joint_type(self) -> JointType:
        """The robot file's type of this joint (:func:`urdf_joint_types`)."""
        return urdf_joint_types()[self.type]

    @property
    def moves(self) -> bool:
        """Whether the joint has a variable (its kind's ``moves``): not a fixed joint."""
        return self.joint_type.kind.moves


def urdf_joint_types() -> dict[str, JointType]:
    """The URDF joint types that are read, each with its joint type: the ``urdf`` and
    ``urdf_unlimited`` spellings of :data:`dhdyn.model.robot_model.JOINT_KINDS`
    (``continuous`` is a revolute joint without position limits)."""
    return {
        spelling: joint_type
        for joint_type, kind in JOINT_KINDS.items()
        for spelling in (kind.urdf, kind.urdf_unlimited)
        if spelling is not None
    }


@dataclass
class UrdfLink:
    """A link's inertial as the URDF gives it (inertia about the centre of mass)."""

    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about com, link frame


def homogeneous(R, p) -> np.ndarray:
    """The 4x4 transform of rotation ``R`` and translation ``p``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def read_urdf(path) -> tuple[str, dict[str, UrdfLink], list[UrdfJoint]]:
    """(robot name, links, joints) of a URDF file, parsed safely."""
    source = Path(path).name
    model = _parse(_read_bytes(Path(path), source), source)
    links = _links(model, source)
    _project_negligible(links, source)
    return model.name, links, _joints(model, source)


def _read_bytes(path: Path, source: str) -> bytes:
    """The file's bytes, if it is at most :data:`MAX_BYTES` long."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise UrdfError(f"cannot read the file: {exc}", source=source) from None
    if size > MAX_BYTES:
        raise UrdfError(f"the file is {size} bytes; at most {MAX_BYTES} are read", source=source)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise UrdfError(f"cannot read the file: {exc}", source=source) from None


def _parse(text: bytes, source: str):
    """The ``urdf_parser_py`` model of the XML ``text``: parsed by ``defusedxml``, its names and
    joint numbers checked, cut down to the kinematic tree (:data:`_KINEMATIC`)."""
    try:
        import defusedxml.ElementTree as SafeElementTree
        from defusedxml import DefusedXmlException
        from urdf_parser_py import urdf as urdf_model
        from urdf_parser_py.xml_reflection import core as reflection
    except ImportError as exc:
        raise UrdfError(
            f"URDF import needs the 'urdf' extra (pip install 'dhdyn[urdf]'): {exc}",
            source=source,
        ) from None
    try:
        node = SafeElementTree.fromstring(text, forbid_dtd=True, forbid_entities=True)
    except DefusedXmlException as exc:
        raise UrdfError(f"refused XML construct ({type(exc).__name__})", source=source) from None
    except Exception as exc:  # ParseError and friends: the XML is malformed
        raise UrdfError(f"not valid XML: {exc}", source=source) from None
    if node.tag != "robot":
        raise UrdfError(f"the root element is <{cut(str(node.tag))}>, not <robot>", source=source)
    if len(node.findall("joint")) > MAX_JOINTS:
        raise UrdfError(f"more than {MAX_JOINTS} joints", source=source)
    _check_names(node, source)
    _check_numbers(node, source)
    node = _kinematic_tree(node)
    messages: list[str] = []
    old = reflection.on_error
    reflection.on_error = messages.append  # unknown tags (gazebo, transmission) are not errors
    try:
        import xml.etree.ElementTree as ET

        return urdf_model.URDF.from_xml(
            node, reflection.Path(urdf_model.URDF.XML_REFL.tag, tree=ET.ElementTree(node))
        )
    except Exception as exc:
        raise UrdfError(f"not a valid URDF: {cut(str(exc), 300)}", source=source) from None
    finally:
        reflection.on_error = old


def _links(model, source: str) -> dict[str, UrdfLink]:
    """Each link's mass, centre of mass and inertia (about the centre, in the link frame)."""
    links = {}
    for link in model.links:
        entry = UrdfLink(link.name)
        inertial = link.inertial
        if inertial is not None:
            R, p = _pose(inertial.origin)
            i = inertial.inertia
            tensor = (
                np.zeros((3, 3))
                if i is None
                else np.array(
                    [[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]],
                    dtype=float,
                )
            )
            entry.mass = float(inertial.mass or 0.0)
            entry.com = p
            with np.errstate(invalid="ignore", over="ignore"):  # inf is refused just below
                entry.inertia = R @ tensor @ R.T
            # the rotated tensor too: an rpy of inf or nan is NaN only after the rotation
            if not _bounded(entry.mass, tensor, p, entry.inertia) or entry.mass < 0:
                raise UrdfError(
                    f"mass, inertia and origin must be finite and at most {MAX_MAGNITUDE:g}, "
                    "mass >= 0",
                    source=source,
                    joint=cut(link.name),
                    field="inertial",
                )
        links[link.name] = entry
    return links


def _joints(model, source: str) -> list[UrdfJoint]:
    """Each joint's type, links, origin, axis, limits and mimic, checked."""
    joints = []
    types = urdf_joint_types()
    for j in model.joints:
        if j.type not in types:
            raise UrdfError(
                f"joint type {j.type!r} is not supported ({', '.join(types)})",
                source=source,
                joint=cut(j.name),
            )
        kind = types[j.type].kind
        R, p = _pose(j.origin)
        axis = np.array(j.axis if j.axis is not None else [1.0, 0.0, 0.0], dtype=float)
        if kind.moves and (not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9):
            raise UrdfError("the axis is zero or not finite", source=source, joint=cut(j.name))
        entry = UrdfJoint(j.name, j.type, j.parent, j.child, homogeneous(R, p), axis)
        if j.limit is not None and kind.moves:
            lim = j.limit
            # URDF: lower = upper (both 0 by default) and effort/velocity 0 mean "none"; the
            # unlimited spelling (continuous) has no position limits whatever it gives
            unlimited = j.type == kind.urdf_unlimited
            if not unlimited and lim.lower is not None and lim.upper is not None:
                if float(lim.lower) < float(lim.upper):
                    entry.lower, entry.upper = float(lim.lower), float(lim.upper)
            if lim.effort and float(lim.effort) > 0:
                entry.effort = float(lim.effort)
            if lim.velocity and float(lim.velocity) > 0:
                entry.velocity = float(lim.velocity)
        if j.mimic is not None:
            entry.mimic = (
                j.mimic.joint,
                float(1.0 if j.mimic.multiplier is None else j.mimic.multiplier),
                float(j.mimic.offset or 0.0),
            )
        if not _bounded(entry.origin):
            raise UrdfError(
                f"the origin is not finite, or a length is over {MAX_MAGNITUDE:g} m",
                source=source,
                joint=cut(j.name),
            )
        joints.append(entry)
    return joints


_KINEMATIC = {
    "link": {"inertial"},
    "joint": {
        "parent",
        "child",
        "origin",
        "axis",
        "limit",
        "mimic",
        "dynamics",
        "calibration",
        "safety_controller",
    },
}
"""The elements read: everything else (visual, collision, material, texture, transmission,
gazebo, sensors, ...) carries no kinematics or dynamics and is dropped unread."""

_NUMBERS = {
    "limit": ("lower", "upper", "effort", "velocity"),
    "mimic": ("multiplier", "offset"),
    "dynamics": ("damping", "friction"),
    "calibration": ("rising", "falling", "reference_position"),
    "safety_controller": ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"),
}
MAX_LIMIT = 1e18
"""Largest magnitude of a joint's limit, mimic, dynamics, calibration or safety number: past it
no joint moves (iris's rotors say +-1e16 for "unlimited"), and range arithmetic nears
overflow."""
MAX_NAME = 80
"""Characters of a name echoed in a message (the rest is cut to "...")."""
MAX_NAMES = 5
"""Names listed in a message about several."""
PSD_TOLERANCE = 1e-6
"""A link's inertia whose most negative eigenvalue is at most this times the largest principal
moment of any link in the file is rounding in a negligible body: projected to the nearest
positive semi-definite tensor (negative eigenvalues set to zero) with a RobotFileWarning.
Anything larger is refused by the loader as before."""


def cut(name: str, limit: int = MAX_NAME) -> str:
    """A name for a message: at most ``limit`` characters."""
    name = str(name)
    return name if len(name) <= limit else name[: limit - 3] + "..."


def listed(names) -> str:
    """The first few names, cut, and how many more."""
    names = list(names)
    shown = ", ".join(repr(cut(n)) for n in names[:MAX_NAMES])
    return shown + (f" and {len(names) - MAX_NAMES} more" if len(names) > MAX_NAMES else "")


def _check_names(node, source: str) -> None:
    """Every link and joint named, and no name given twice (urdfdom refuses it too)."""
    from collections import Counter

    for tag in ("link", "joint"):
        names = [el.get("name") for el in node.findall(tag)]
        if None in names:
            raise UrdfError(f"a <{tag}> without a name", source=source)
        twice = [n for n, c in Counter(names).items() if c > 1]
        if twice:
            raise UrdfError(f"{tag} names given twice: {listed(twice)}", source=source)


def _check_numbers(node, source: str) -> None:
    """Every number of a joint's limit, mimic, dynamics, calibration and safety elements finite
    and at most :data:`MAX_LIMIT` in magnitude; one UrdfError naming the joint otherwise."""
    for joint in node.findall("joint"):
        name = cut(joint.get("name", ""))
        for tag, attributes in _NUMBERS.items():
            for element in joint.findall(tag):
                for key in attributes:
                    text = element.get(key)
                    if text is None:
                        continue
                    try:
                        value = float(text)
                    except ValueError:
                        value = math.nan
                    if not (math.isfinite(value) and abs(value) <= MAX_LIMIT):
                        raise UrdfError(
                            f'<{tag} {key}="{cut(text, 40)}">: a finite number of magnitude '
                            f"at most {MAX_LIMIT:g} is needed",
                            source=source,
                            joint=name,
                        )


def _kinematic_tree(node):
    """A copy of the <robot> element with only the links' inertials and the joints' kinematic
    elements (see :data:`_KINEMATIC`)."""
    import xml.etree.ElementTree as ET

    robot = ET.Element("robot", dict(node.attrib))
    for child in node:
        keep = _KINEMATIC.get(child.tag) if isinstance(child.tag, str) else None
        if keep is None:
            continue
        copy = ET.SubElement(robot, child.tag, dict(child.attrib))
        copy.extend(sub for sub in child if sub.tag in keep)
    return robot


def _project_negligible(links: dict, source: str) -> None:
    """Slightly non-PSD inertias of negligible bodies to the nearest PSD tensor, with a warning
    (see :data:`PSD_TOLERANCE`)."""
    import warnings

    scale = max((float(np.linalg.eigvalsh(k.inertia).max()) for k in links.values()), default=0)
    for link in links.values():
        w, V = np.linalg.eigh(link.inertia)
        if w.min() >= 0 or -w.min() > PSD_TOLERANCE * scale:
            continue
        link.inertia = (V * np.maximum(w, 0.0)) @ V.T
        warnings.warn(
            f"{source}: link '{cut(link.name)}', field 'inertia': not positive semi-definite by "
            f"{-w.min():.3g} kg m^2 (at most {PSD_TOLERANCE:g} of the largest principal moment, "
            f"{scale:.3g}): projected to the nearest physical inertia",
            RobotFileWarning,
            stacklevel=3,
        )


def _bounded(*values) -> bool:
    """Every number finite and of magnitude at most MAX_MAGNITUDE."""
    for v in values:
        a = np.asarray(v, dtype=float)
        if not (np.all(np.isfinite(a)) and np.all(np.abs(a) <= MAX_MAGNITUDE)):
            return False
    return True


def _pose(origin) -> tuple[np.ndarray, np.ndarray]:
    if origin is None:
        return np.eye(3), np.zeros(3)
    xyz = np.array(origin.xyz if origin.xyz is not None else [0, 0, 0], dtype=float)
    rpy = origin.rpy if origin.rpy is not None else [0, 0, 0]
    with np.errstate(invalid="ignore", over="ignore"):  # NaN is refused by the callers' checks
        return rpy_matrix_numeric(rpy), xyz
