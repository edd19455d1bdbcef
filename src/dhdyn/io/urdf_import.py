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

URDF is untrusted input: reading it (``defusedxml``, the limits on size, joints and numbers)
is :mod:`dhdyn.io.urdf_read`; the robot file's tables are :mod:`dhdyn.io.urdf_tables`, their
text dhdyn's one robot-file writer (:mod:`dhdyn.io.robot_file_write`); every
problem is one :class:`UrdfError` naming the file and the joint. Their names are importable
from here too.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.errors import RobotFileError
from dhdyn.io.robot_file_read import model_from_dict
from dhdyn.io.robot_file_write import dumps, write_text
from dhdyn.io.urdf_read import (
    MAX_BYTES,
    MAX_JOINTS,
    MAX_LIMIT,
    MAX_MAGNITUDE,
    MAX_NAME,
    MAX_NAMES,
    PSD_TOLERANCE,
    UrdfError,
    UrdfJoint,
    cut,
    homogeneous,
    listed,
    read_urdf,
)
from dhdyn.io.urdf_tables import _num, robot_file_tables  # noqa: F401  (_num: tests)
from dhdyn.model.expressions import BUILTIN_NAMES, FUNCTIONS

__all__ = [
    "MAX_BYTES",
    "MAX_JOINTS",
    "MAX_LIMIT",
    "MAX_MAGNITUDE",
    "MAX_NAME",
    "MAX_NAMES",
    "PSD_TOLERANCE",
    "Imported",
    "UrdfError",
    "import_urdf",
    "load_urdf",
    "read_urdf",
    "robot_file_text",
    "write_robot_file",
]

_PARALLEL = 1e-12


def _inv(T) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return homogeneous(R.T, -R.T @ p)


def _rz(t) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return homogeneous(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.zeros(3))


def _tz(d) -> np.ndarray:
    return homogeneous(np.eye(3), [0, 0, d])


def _align(axis) -> np.ndarray:
    """A rotation whose z column is ``axis`` (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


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
    """Import a URDF file: the text of its dhdyn robot file (modified DH) and its link frames.

    Parameters
    ----------
    path : str or Path
        The URDF file (untrusted: read by :func:`dhdyn.io.urdf_read.read_urdf`).

    Returns
    -------
    Imported
        ``text``, the robot file (TOML, written by :func:`dhdyn.io.robot_file_write.dumps`),
        and ``link_frames``, for each URDF link the row whose frame it moves with and the
        transform from that frame to the link's.

    Raises
    ------
    UrdfError
        Naming the file and the joint, for any problem of the URDF.
    """
    name, links, joints = read_urdf(path)
    source = Path(path).name
    tree = _Tree.of(links, joints, source)
    names = _joint_names(joints, tree.moving, source)
    X = _dh_frames(tree)
    # frame 0: the first moving joint's aligned frame, so that its row is pure motion
    first = tree.moving[0]
    base = tree.world[first.child] @ X[first.child]

    def frame_of(link: str):
        """(dhdyn row name or 'base', transform from that row's frame to the URDF link frame)."""
        j, T = tree.moving_ancestor(link)
        if j is None:
            return "base", _inv(base) @ T
        return names[j.name], _inv(X[j.child]) @ T

    rows, coordinates, limits = _rows(tree, names, X, frame_of)
    # the tool: the URDF frame of the last row's link (a fixed row's frame already is it)
    last = tree.order[-1]
    tool = _inv(X[last.child]) if last.moves else None
    link_frames = {tree.root: frame_of(tree.root)}
    for j in tree.order:
        if j.moves:
            link_frames[j.child] = (names[j.name], _inv(X[j.child]))
        else:
            link_frames[j.child] = (names[j.name], np.eye(4))
    tables = robot_file_tables(name, source, base, tool, rows, coordinates, limits)
    try:
        text = dumps(tables)
    except ValueError as exc:  # a bug in the construction, said as such
        raise UrdfError(f"cannot write the imported robot file: {exc}", source=source) from None
    return Imported(text, link_frames)


@dataclass
class _Tree:
    """The links and joints as one tree: its root, the links, each link's parent joint and child
    joints, the joints in tree order (parents first), the moving ones, each link's pose at
    q = 0."""

    root: str
    links: dict
    by_child: dict
    children: dict
    order: list
    moving: list
    world: dict

    @classmethod
    def of(cls, links: dict, joints: list, source: str) -> _Tree:
        """The tree of ``joints``: one UrdfError if they do not form one tree over ``links``
        with a moving joint."""
        by_child = {}
        for j in joints:
            if j.child in by_child:
                raise UrdfError(
                    f"link '{cut(j.child)}' has two parent joints", source=source, joint=cut(j.name)
                )
            if j.parent not in links or j.child not in links:
                missing = j.parent if j.parent not in links else j.child
                raise UrdfError(
                    f"link '{cut(missing)}' is not defined", source=source, joint=cut(j.name)
                )
            by_child[j.child] = j
        roots = [n for n in links if n not in by_child]
        if len(roots) != 1:
            raise UrdfError(
                f"the links form {len(roots)} trees (roots {listed(roots)}); one is needed",
                source=source,
            )
        root = roots[0]
        children: dict[str, list[UrdfJoint]] = {n: [] for n in links}
        for j in joints:
            children[j.parent].append(j)
        # joints in tree order (parents first); a cycle leaves joints unvisited
        order: list[UrdfJoint] = []
        stack = [root]
        while stack:
            link = stack.pop()
            for j in reversed(children[link]):
                order.append(j)
                stack.append(j.child)
        if len(order) != len(joints):
            raise UrdfError("the joints form a cycle", source=source)
        moving = [j for j in order if j.moves]
        if not moving:
            raise UrdfError("no revolute, continuous or prismatic joint", source=source)
        # world (root link) pose of every link at q = 0
        world = {root: np.eye(4)}
        for j in order:
            world[j.child] = world[j.parent] @ j.origin
        return cls(root, links, by_child, children, order, moving, world)

    def moving_ancestor(self, link: str):
        """The nearest moving joint above ``link`` (None: the root) and link -> its frame."""
        T = np.eye(4)
        while link != self.root:
            j = self.by_child[link]
            if j.moves:
                return j, T
            T = j.origin @ T
            link = j.parent
        return None, T

    def next_moving(self, j: UrdfJoint):
        """The first moving joint below j's child on a path of fixed joints (depth first)."""
        stack = list(self.children[j.child])
        while stack:
            k = stack.pop(0)
            if k.moves:
                return k
            stack.extend(self.children[k.child])
        return None


def _joint_names(joints: list, moving: list, source: str) -> dict[str, str]:
    """Each joint's name in the robot file (an identifier); UrdfError if two become the same or
    a mimic follows no independent moving joint."""
    names = {j.name: _identifier(j.name) for j in joints}
    if len(set(names.values())) != len(names):
        from collections import Counter

        twice = [n for n, c in Counter(names.values()).items() if c > 1]
        clash = [j for j, n in names.items() if n in twice]
        raise UrdfError(
            f"joint names {listed(clash)} are the same once made identifiers", source=source
        )
    drivers = {j.name for j in moving if j.mimic is None}
    for j in moving:
        if j.mimic is not None and j.mimic[0] not in drivers:
            raise UrdfError(
                f"mimics '{cut(j.mimic[0])}', which is no independent moving joint",
                source=source,
                joint=cut(j.name),
            )
    return names


def _dh_frames(tree: _Tree) -> dict[str, np.ndarray]:
    """The DH frame of each moving joint's child link: X (URDF link frame -> DH frame), z along
    the joint's axis and x along the common normal to the next moving joint's axis."""
    world = tree.world
    X: dict[str, np.ndarray] = {tree.root: np.eye(4)}
    axis_world = {}  # each joint's axis line at q = 0
    for j in tree.moving:
        Tj = world[j.parent] @ j.origin
        A = _align(j.axis)
        axis_world[j.name] = (Tj[:3, :3] @ A[:, 2], Tj[:3, 3])
    for j in tree.moving:
        A = homogeneous(_align(j.axis), np.zeros(3))
        k = tree.next_moving(j)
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
        X[j.child] = Xj
    return X


def _rows(tree: _Tree, names: dict, X: dict, frame_of):
    """The robot file's rows in tree order, its coordinates and their limits."""
    rows: list[_Row] = []
    coordinates = []
    limits = {}
    for j in tree.order:
        link = tree.links[j.child]
        if not j.moves:
            parent_row, T_parent = frame_of(j.parent)
            row = _Row(names[j.name], str(j.joint_type), parent_row, origin=T_parent @ j.origin)
            row.mass, row.com, row.inertia = link.mass, link.com, link.inertia
            rows.append(row)
            continue
        parent_row, T_parent = frame_of(j.parent)
        C = T_parent @ j.origin @ X[j.child]  # parent row frame -> this DH frame at q = 0
        kind = str(j.joint_type)  # the robot file's type: continuous is revolute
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
        Xi = _inv(X[j.child])
        R = Xi[:3, :3]
        row = _Row(names[j.name], kind, parent_row, dh=dh, variable=variable)
        row.mass = link.mass
        row.com = R @ link.com + Xi[:3, 3]
        row.inertia = R @ link.inertia @ R.T
        rows.append(row)
    return rows, coordinates, limits


def _variable(j: UrdfJoint, names) -> str:
    if j.mimic is None:
        return names[j.name]
    driver, m, c = j.mimic
    return f"{m!r}*{names[driver]} + {c!r}" if c else f"{m!r}*{names[driver]}"


_IDENT = re.compile(r"[^0-9A-Za-z_]")


def _identifier(name: str) -> str:
    text = _IDENT.sub("_", name)
    if not text or text[0].isdigit():
        text = "j_" + text
    if text in FUNCTIONS or text in BUILTIN_NAMES or text == "base":
        text += "_"
    return text


def robot_file_text(path) -> str:
    """The dhdyn robot file (TOML text, modified DH) of a URDF file."""
    return import_urdf(path).text


def write_robot_file(path, output):
    """Import a URDF and write its robot file to ``output``, only once the text loads.

    The text is loaded first (any problem is a :class:`UrdfError` naming the URDF), then written
    to a temporary file beside ``output`` and renamed over it: no unloadable or partial file is
    ever left at ``output``.

    Parameters
    ----------
    path : str or Path
        The URDF file.
    output : str or Path
        The robot file to write.

    Returns
    -------
    RobotModel
        The model the written file loads to.
    """
    text = robot_file_text(path)
    model = _model_of_text(text, path)
    write_text(text, output)
    return model


def _model_of_text(text, path, constants=None, gravity=None):
    """The model of an imported robot file's text; a load error is a UrdfError on the URDF."""
    import dataclasses
    import tomllib

    source = Path(path).name
    try:
        model = model_from_dict(
            tomllib.loads(text), source=source, constants=constants, gravity=gravity
        )
    except RobotFileError as exc:
        if isinstance(exc, UrdfError):
            raise
        message = str(exc)
        message = message[len(source) + 2 :] if message.startswith(source + ": ") else message
        raise UrdfError(
            f"the imported robot file does not load: {message}", source=source
        ) from None
    except tomllib.TOMLDecodeError as exc:  # a bug in the writer, said as such
        raise UrdfError(
            f"the imported robot file is not valid TOML: {exc}", source=source
        ) from None
    return dataclasses.replace(model, path=str(path))


def load_urdf(path, constants=None, gravity=None):
    """The :class:`~dhdyn.model.RobotModel` of a URDF file (read through its robot file); the
    reader of ``.urdf`` in :data:`dhdyn.io.formats.READERS`.

    Parameters
    ----------
    path : str or Path
        The URDF file.
    constants : mapping of str to float, optional
        Values overriding the imported file's constants.
    gravity : sequence of 3 float, optional
        Gravity (m/s^2); the import's default is (0, 0, -9.81).

    Returns
    -------
    RobotModel

    Raises
    ------
    UrdfError
        Naming the file and the joint, for any problem of the URDF.
    """
    return _model_of_text(robot_file_text(path), path, constants, gravity)
