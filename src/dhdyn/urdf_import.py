"""URDF import: a URDF file as a dhdyn robot file (modified DH), for ``dhdyn.load("arm.urdf")``
and ``dhdyn import-urdf``.

How a URDF becomes DH rows. URDF places each joint at an ``origin`` in its parent link's frame
and moves the child link about (or along) ``axis``. dhdyn gives every moving link a DH frame:
its URDF frame turned so that z is the joint axis, turned about that axis and shifted along it
so that x points along the common normal to the next joint's axis (the classical DH
construction, Craig's modified convention). A joint whose placement from its parent's DH frame
then is ``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` becomes one DH row; any other (a second branch of a
tree, a child of a link with several moving children) becomes a fixed row with the exact
``origin`` transform followed by a plain row. ``[base]`` carries the root link to frame 0.

- revolute, continuous (no position limits), prismatic: a row with coordinate ``<joint>``;
- mimic: a coupled row, ``multiplier * <driver> + offset`` (URDF's value);
- fixed: a fixed row with the exact ``origin`` from its moving ancestor's DH frame, carrying
  the fixed link's inertial (children attach to the moving ancestor, so the chain stays DH);
- inertials: centre of mass and the tensor turned into the row's frame (the inertial's own
  ``rpy`` included); joint limits become ``[limits.<joint>]``;
- ``[tool]`` places the URDF frame of the deepest link (the chain's end) on the last row, so
  ``robot.forward_kinematics(q)`` is that link's URDF pose.

Numbers are written as the shortest float text (``repr``), except that values within 1e-15 of
0 or of a multiple k pi / 12 are written exactly (``0``, ``"pi/2"``): the trigonometry of the
construction leaves rounding noise there.

URDF is untrusted input: the XML is parsed by ``defusedxml`` (no DTD, no entities, no external
references) before ``urdf_parser_py`` reads the model; files over :data:`MAX_BYTES` or with more
than :data:`MAX_JOINTS` joints are refused; every problem is one :class:`UrdfError` naming the
file and the joint.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.errors import RobotFileError
from dhdyn.model.transforms import rpy_matrix_numeric

MAX_BYTES = 20_000_000
MAX_JOINTS = 1000
MAX_MAGNITUDE = 1e9
"""Largest mass (kg), inertia entry (kg m^2) or length (m) read: past it the products of the
conversion (m c, m |c|^2) overflow floats, and no arm is that size."""
_EXACT = 1e-15
_PARALLEL = 1e-12


class UrdfError(RobotFileError):
    """A URDF file that cannot be imported; the message names the file and the joint."""


@dataclass
class _Joint:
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


@dataclass
class _Link:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about com, link frame


def _homogeneous(R, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _inv(T) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return _homogeneous(R.T, -R.T @ p)


def _rz(t) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return _homogeneous(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.zeros(3))


def _tz(d) -> np.ndarray:
    return _homogeneous(np.eye(3), [0, 0, d])


def _align(axis) -> np.ndarray:
    """A rotation whose z column is ``axis`` (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# --- reading ------------------------------------------------------------------------------------
def read_urdf(path) -> tuple[str, dict[str, _Link], list[_Joint]]:
    """(robot name, links, joints) of a URDF file, parsed safely."""
    path = Path(path)
    source = path.name
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise UrdfError(f"cannot read the file: {exc}", source=source) from None
    if size > MAX_BYTES:
        raise UrdfError(f"the file is {size} bytes; at most {MAX_BYTES} are read", source=source)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise UrdfError(f"cannot read the file: {exc}", source=source) from None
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
        raise UrdfError(f"the root element is <{node.tag}>, not <robot>", source=source)
    if len(node.findall("joint")) > MAX_JOINTS:
        raise UrdfError(f"more than {MAX_JOINTS} joints", source=source)
    messages: list[str] = []
    old = reflection.on_error
    reflection.on_error = messages.append  # unknown tags (gazebo, transmission) are not errors
    try:
        import xml.etree.ElementTree as ET

        model = urdf_model.URDF.from_xml(
            node, reflection.Path(urdf_model.URDF.XML_REFL.tag, tree=ET.ElementTree(node))
        )
    except Exception as exc:
        raise UrdfError(f"not a valid URDF: {exc}", source=source) from None
    finally:
        reflection.on_error = old
    links = {}
    for link in model.links:
        entry = _Link(link.name)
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
            entry.inertia = R @ tensor @ R.T
            if not _bounded(entry.mass, tensor, p) or entry.mass < 0:
                raise UrdfError(
                    f"mass, inertia and origin must be finite and at most {MAX_MAGNITUDE:g}, "
                    "mass >= 0",
                    source=source,
                    joint=link.name,
                    field="inertial",
                )
        links[link.name] = entry
    joints = []
    for j in model.joints:
        if j.type not in ("revolute", "continuous", "prismatic", "fixed"):
            raise UrdfError(
                f"joint type {j.type!r} is not supported (revolute, continuous, prismatic, fixed)",
                source=source,
                joint=j.name,
            )
        R, p = _pose(j.origin)
        axis = np.array(j.axis if j.axis is not None else [1.0, 0.0, 0.0], dtype=float)
        if j.type != "fixed" and (not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9):
            raise UrdfError("the axis is zero or not finite", source=source, joint=j.name)
        entry = _Joint(j.name, j.type, j.parent, j.child, _homogeneous(R, p), axis)
        if j.limit is not None and j.type != "fixed":
            lim = j.limit
            if j.type != "continuous" and lim.lower is not None and lim.upper is not None:
                if float(lim.lower) < float(lim.upper):
                    entry.lower, entry.upper = float(lim.lower), float(lim.upper)
            if lim.effort:
                entry.effort = float(lim.effort)
            if lim.velocity:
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
                joint=j.name,
            )
        joints.append(entry)
    return model.name, links, joints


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
    return rpy_matrix_numeric(rpy), xyz


# --- the DH construction ------------------------------------------------------------------------
@dataclass
class _Row:
    name: str
    type: str
    parent: str
    dh: dict | None = None  # alpha, a, theta0, d0
    origin: np.ndarray | None = None
    variable: str = ""
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


def _mdh_of(C) -> dict | None:
    """(alpha, a, theta, d) with C = Rx(alpha) Tx(a) Rz(theta) Tz(d), or None if C is not."""
    R, p = C[:3, :3], C[:3, 3]
    z = R[:, 2]
    scale = max(1.0, float(np.abs(p).max()))
    if abs(z[0]) > 1e-12:
        return None
    alpha = math.atan2(-z[1], z[2])
    d = float(p[1] * -math.sin(alpha) + p[2] * math.cos(alpha))
    if abs(p[1] + math.sin(alpha) * d) > 1e-12 * scale or abs(p[2] - math.cos(alpha) * d) > (
        1e-12 * scale
    ):
        return None
    ca, sa = math.cos(alpha), math.sin(alpha)
    Rx_inv = np.array([[1, 0, 0], [0, ca, sa], [0, -sa, ca]])
    M = Rx_inv @ R
    theta = math.atan2(M[1, 0], M[0, 0])
    return {"alpha": alpha, "a": float(p[0]), "theta": theta, "d": d}


def _common_normal(z1, o1, z2, o2):
    """(direction x, parameter t on line 1 of the normal's foot) for lines o + t z."""
    n = np.cross(z1, z2)
    w = o2 - o1
    if np.linalg.norm(n) < _PARALLEL:
        perp = w - np.dot(w, z1) * z1
        if np.linalg.norm(perp) < 1e-12:
            return None, 0.0
        return perp / np.linalg.norm(perp), 0.0
    n /= np.linalg.norm(n)
    # foot on line 1: minimise |o1 + t1 z1 - o2 - t2 z2|
    A = np.array([[1.0, -np.dot(z1, z2)], [np.dot(z1, z2), -1.0]])
    b = np.array([np.dot(w, z1), np.dot(w, z2)])
    t1, _ = np.linalg.solve(A, b)
    x = n if np.dot(n, w) >= 0 else -n
    return x, float(t1)


@dataclass(frozen=True)
class Imported:
    """An imported URDF: the robot file's text and where each URDF link frame is.

    ``link_frames[link] = (row, T)``: the link's URDF frame is the frame of dhdyn row ``row``
    (``"base"``: frame 0) times ``T`` (4, 4).
    """

    text: str
    link_frames: dict


def import_urdf(path) -> Imported:
    """Import a URDF file: the construction of the module text."""
    name, links, joints = read_urdf(path)
    source = Path(path).name
    by_child = {}
    for j in joints:
        if j.child in by_child:
            raise UrdfError(f"link '{j.child}' has two parent joints", source=source, joint=j.name)
        if j.parent not in links or j.child not in links:
            raise UrdfError("parent or child link is not defined", source=source, joint=j.name)
        by_child[j.child] = j
    roots = [n for n in links if n not in by_child]
    if len(roots) != 1:
        raise UrdfError(
            f"the links form {len(roots)} trees (roots {roots}); one is needed", source=source
        )
    root = roots[0]
    children: dict[str, list[_Joint]] = {n: [] for n in links}
    for j in joints:
        children[j.parent].append(j)
    # joints in tree order (parents first); a cycle leaves joints unvisited
    order: list[_Joint] = []
    stack = [root]
    while stack:
        link = stack.pop()
        for j in reversed(children[link]):
            order.append(j)
            stack.append(j.child)
    if len(order) != len(joints):
        raise UrdfError("the joints form a cycle", source=source)
    moving = [j for j in order if j.type != "fixed"]
    if not moving:
        raise UrdfError("no revolute, continuous or prismatic joint", source=source)
    names = {j.name: _identifier(j.name) for j in joints}
    if len(set(names.values())) != len(names):
        raise UrdfError("joint names collide once made identifiers", source=source)
    drivers = {j.name for j in moving if j.mimic is None}
    for j in moving:
        if j.mimic is not None and j.mimic[0] not in drivers:
            raise UrdfError(
                f"mimics '{j.mimic[0]}', which is no independent moving joint",
                source=source,
                joint=j.name,
            )

    # world (root link) pose of every link at q = 0 and each joint's axis line there
    world = {root: np.eye(4)}
    for j in order:
        world[j.child] = world[j.parent] @ j.origin

    def moving_ancestor(link: str):
        """The nearest moving joint above ``link`` (None: the root) and link -> its frame."""
        T = np.eye(4)
        while link != root:
            j = by_child[link]
            if j.type != "fixed":
                return j, T
            T = j.origin @ T
            link = j.parent
        return None, T

    def next_moving(j: _Joint):
        """The first moving joint below j's child on a path of fixed joints (depth first)."""
        stack = list(children[j.child])
        while stack:
            k = stack.pop(0)
            if k.type != "fixed":
                return k
            stack.extend(children[k.child])
        return None

    # DH frame of each moving joint's child link: X (URDF link frame -> DH frame)
    X: dict[str, np.ndarray] = {root: np.eye(4)}
    axis_world = {}
    for j in moving:
        Tj = world[j.parent] @ j.origin
        A = _align(j.axis)
        axis_world[j.name] = (Tj[:3, :3] @ A[:, 2], Tj[:3, 3])
    fitted_child: dict[str, str] = {}
    for j in moving:
        A = _homogeneous(_align(j.axis), np.zeros(3))
        k = next_moving(j)
        Xj = A
        if k is not None:
            z1, o1 = axis_world[j.name]
            z2, o2 = axis_world[k.name]
            x, t = _common_normal(z1, o1, z2, o2)
            Tj = world[j.child] @ A  # DH frame candidate in the root frame (before turning)
            if x is not None:
                x_local = Tj[:3, :3].T @ x
                phi = math.atan2(x_local[1], x_local[0])
                if abs(phi) > math.pi / 2 + 1e-9:  # -x is as good a normal: turn the least
                    phi -= math.copysign(math.pi, phi)
            else:
                phi = 0.0
            shift = float(np.dot(o1 + t * z1 - Tj[:3, 3], z1))
            Xj = A @ _rz(phi) @ _tz(shift)
            fitted_child[j.name] = k.name
        X[j.child] = Xj

    # frame 0: the first moving joint's aligned frame, so that its row is pure motion
    first = moving[0]
    base = world[first.child] @ X[first.child]
    rows: list[_Row] = []

    def frame_of(link: str):
        """(dhdyn row name or 'base', transform from that row's frame to the URDF link frame)."""
        j, T = moving_ancestor(link)
        if j is None:
            return "base", _inv(base) @ T
        return names[j.name], _inv(X[j.child]) @ T

    coordinates = []
    limits = {}
    for j in order:
        if j.type == "fixed":
            parent_row, T_parent = frame_of(j.parent)
            link = links[j.child]
            row = _Row(names[j.name], "fixed", parent_row, origin=T_parent @ j.origin)
            row.mass, row.com, row.inertia = link.mass, link.com, link.inertia
            rows.append(row)
            continue
        parent_row, T_parent = frame_of(j.parent)
        C = T_parent @ j.origin @ X[j.child]  # parent row frame -> this DH frame at q = 0
        kind = "revolute" if j.type in ("revolute", "continuous") else "prismatic"
        variable = _variable(j, names)
        if j.mimic is None:
            coordinates.append(names[j.name])
            lim = {}
            if j.lower is not None:
                lim["position"] = [j.lower, j.upper]
            if j.effort:
                lim["effort"] = j.effort
            if j.velocity:
                lim["velocity"] = j.velocity
            if lim:
                limits[names[j.name]] = lim
        # URDF moves the child by q about `axis`; the DH frame turns about z = axis: same q.
        dh = _mdh_of(C)
        if dh is None:
            origin_name = names[j.name] + "_origin"
            rows.append(_Row(origin_name, "fixed", parent_row, origin=C))
            parent_row = origin_name
            dh = {"alpha": 0.0, "a": 0.0, "theta": 0.0, "d": 0.0}
        link = links[j.child]
        Xi = _inv(X[j.child])
        R = Xi[:3, :3]
        row = _Row(names[j.name], kind, parent_row, dh=dh, variable=variable)
        row.mass = link.mass
        row.com = R @ link.com + Xi[:3, 3]
        row.inertia = R @ link.inertia @ R.T
        rows.append(row)
    # the tool: the URDF frame of the last row's link (a fixed row's frame already is it)
    last = order[-1]
    tool = None if last.type == "fixed" else _inv(X[last.child])
    link_frames = {root: frame_of(root)}
    for j in order:
        if j.type == "fixed":
            link_frames[j.child] = (names[j.name], np.eye(4))
        else:
            link_frames[j.child] = (names[j.name], _inv(X[j.child]))
    return Imported(_text(name, source, base, tool, rows, coordinates, limits), link_frames)


def _variable(j: _Joint, names) -> str:
    if j.mimic is None:
        return names[j.name]
    driver, m, c = j.mimic
    return f"{_num(m)}*{names[driver]} + {_num(c)}" if c else f"{_num(m)}*{names[driver]}"


_IDENT = re.compile(r"[^0-9A-Za-z_]")


def _identifier(name: str) -> str:
    from dhdyn.model.expressions import BUILTIN_NAMES, FUNCTIONS

    text = _IDENT.sub("_", name)
    if not text or text[0].isdigit():
        text = "j_" + text
    if text in FUNCTIONS or text in BUILTIN_NAMES or text == "base":
        text += "_"
    return text


# --- writing --------------------------------------------------------------------------------------
def _num(v: float):
    """A TOML value: a float, 0, or an exact multiple of pi as an expression string."""
    v = float(v)
    if abs(v) < _EXACT:
        return 0.0
    k = v / (math.pi / 12)
    if abs(k - round(k)) * (math.pi / 12) < _EXACT and round(k) != 0:
        from fractions import Fraction

        f = Fraction(int(round(k)), 12)
        num = "" if abs(f.numerator) == 1 else f"{abs(f.numerator)}*"
        sign = "-" if f < 0 else ""
        den = "" if f.denominator == 1 else f"/{f.denominator}"
        return f"{sign}{num}pi{den}"
    return v


def _value(v) -> str:
    v = _num(v)
    return f'"{v}"' if isinstance(v, str) else repr(v)


def _vec(values) -> str:
    return "[" + ", ".join(_value(v) for v in values) + "]"


def _rpy(R) -> tuple[float, float, float]:
    from dhdyn.urdf import rpy_from_matrix

    return rpy_from_matrix(R)


def _transform_text(T) -> str:
    return f"{{ xyz = {_vec(T[:3, 3])}, rpy = {_vec(_rpy(T[:3, :3]))} }}"


def _plus(variable: str, value) -> str:
    value = _num(value)
    if not value:
        return variable
    if isinstance(value, str):
        return f"{variable} - {value[1:]}" if value.startswith("-") else f"{variable} + {value}"
    return f"{variable} - {-value!r}" if value < 0 else f"{variable} + {value!r}"


def _text(name, source, base, tool, rows, coordinates, limits) -> str:
    """The robot file as TOML text."""
    q = lambda s: '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'  # noqa: E731
    lines = [
        f"name = {q(name)}",
        f"description = {q('imported from the URDF ' + source)}",
        f"source = {q('URDF ' + source + ' (dhdyn import-urdf)')}",
        'convention = "modified"',
        f"coordinates = [{', '.join(q(c) for c in coordinates)}]",
        "gravity = [0.0, 0.0, -9.81]",
        "",
    ]
    for key, T in (("base", base), ("tool", tool)):
        if T is not None and not np.allclose(T, np.eye(4), rtol=0, atol=_EXACT):
            lines += [f"[{key}]", f"xyz = {_vec(T[:3, 3])}", f"rpy = {_vec(_rpy(T[:3, :3]))}", ""]
    for coord, lim in limits.items():
        lines.append(f"[limits.{coord}]")
        for k, v in lim.items():
            lines.append(f"{k} = {_vec(v) if isinstance(v, list) else repr(float(v))}")
        lines.append("")
    for row in rows:
        lines += [
            "[[joints]]",
            f"name = {q(row.name)}",
            f'type = "{row.type}"',
            f"parent = {q(row.parent)}",
        ]
        if row.origin is not None:
            lines.append(f"origin = {_transform_text(row.origin)}")
        else:
            dh = row.dh
            variable = f"({row.variable})" if "*" in row.variable else row.variable
            lines += [f"alpha = {_value(dh['alpha'])}", f"a = {_value(dh['a'])}"]
            if row.type == "revolute":
                lines += [f"theta = {q(_plus(variable, dh['theta']))}", f"d = {_value(dh['d'])}"]
            else:
                lines += [f"theta = {_value(dh['theta'])}", f"d = {q(_plus(variable, dh['d']))}"]
        if row.mass or np.any(row.inertia):
            I = row.inertia
            lines += [
                f"mass = {_value(row.mass)}",
                f"com = {_vec(row.com)}",
                f"inertia = {_vec([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}",
            ]
        lines.append("")
    return "\n".join(lines)


def robot_file_text(path) -> str:
    """The dhdyn robot file (TOML text, modified DH) of a URDF file."""
    return import_urdf(path).text


def load_urdf(path, constants=None, gravity=None):
    """The :class:`~dhdyn.model.RobotModel` of a URDF file (read through its robot file)."""
    import dataclasses
    import tomllib

    from dhdyn.model.loader import model_from_dict

    text = robot_file_text(path)
    model = model_from_dict(
        tomllib.loads(text), source=Path(path).name, constants=constants, gravity=gravity
    )
    return dataclasses.replace(model, path=str(path))
