"""The robot model: what a robot file says, checked, with its constants resolved.

A :class:`RobotModel` is immutable. It keeps every Denavit-Hartenberg entry, mass, centre of mass
and inertia as a sympy expression in the coordinate symbols and the constant symbols, plus the
numeric value of every constant. Algorithms (kinematics, dynamics, code generation) read it and
never change it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np
import sympy as sp

from dhdyn.model.drives import DriveModel
from dhdyn.model.transforms import Transform


@dataclass(frozen=True)
class JointKind:
    """What a joint type is, for the algorithms to ask instead of branching on the type
    (:data:`JOINT_KINDS`, ``joint.type.kind``).

    Attributes
    ----------
    variable : str or None
        The DH entry that holds the joint variable (``"theta"``, ``"d"``), None for a row
        that does not move.
    rotates, slides : bool
        Whether the joint variable turns the row about its axis (angular velocity qd z) and
        whether it moves it along the axis (linear velocity qd z); the recursions, the
        Jacobians and the projections of wrenches on the axis read these.
    coordinate_kind : str or None
        What a coordinate driving such a row measures: ``"revolute"`` (rad, rad/s, N m) or
        ``"prismatic"`` (m, m/s, N) (:attr:`RobotModel.coordinate_kinds`,
        :data:`DEFAULT_RANGES`, :data:`UNITS`); None for a fixed row.
    urdf : str
        The URDF joint type it is written as, and read from.
    urdf_unlimited : str or None
        The URDF joint type of such a joint without position limits, written as that and read
        without limits (``continuous`` for a revolute joint); None where URDF has none (such
        a joint is written as ``urdf`` with no limits).
    """

    variable: str | None
    rotates: bool
    slides: bool
    coordinate_kind: str | None
    urdf: str
    urdf_unlimited: str | None = None

    @property
    def moves(self) -> bool:
        """Whether the row has a joint variable at all."""
        return self.variable is not None


class JointType(enum.StrEnum):
    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"
    FIXED = "fixed"

    @property
    def kind(self) -> JointKind:
        """This type's row of :data:`JOINT_KINDS`."""
        return JOINT_KINDS[self]


JOINT_KINDS = {
    JointType.REVOLUTE: JointKind("theta", True, False, "revolute", "revolute", "continuous"),
    JointType.PRISMATIC: JointKind("d", False, True, "prismatic", "prismatic"),
    JointType.FIXED: JointKind(None, False, False, None, "fixed"),
}
"""Every joint type and what it is: a new kind of joint is a row here, its reading
(``io/robot_file_joints.py``) and its transform (``kinematics/dh.py``) (ARCHITECTURE.md)."""

UNITS = {
    "revolute": {
        "position": "rad",
        "velocity": "rad/s",
        "acceleration": "rad/s^2",
        "effort": "N m",
    },
    "prismatic": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "effort": "N"},
}
"""The units of a coordinate of each kind (:attr:`RobotModel.coordinate_kinds`), as people
read them (plots, reports, tables)."""


DEFAULT_RANGES = {"revolute": (-math.pi, math.pi), "prismatic": (-0.3, 0.3)}
"""Where a coordinate without position limits is sampled (random configurations, IK restarts,
RCM and equivalence checks, sweeps), by its kind (:attr:`RobotModel.coordinate_kinds`): a
turn for an angle (rad), 0.3 m either way for a length."""


class CoordinateLimits(NamedTuple):
    """The limits of the robot file's ``[limits.COORD]`` tables, one entry per coordinate.

    Attributes
    ----------
    lower, upper : ndarray, shape (dof,)
        Position limits (rad or m); ``-inf`` and ``inf`` where the file gives none.
    velocity : ndarray, shape (dof,)
        Largest speed (rad/s or m/s); ``inf`` where none.
    effort : ndarray, shape (dof,)
        Largest torque or force (N m or N); ``inf`` where none.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _read_only(values) -> np.ndarray:
    out = np.array(values, dtype=float)
    out.flags.writeable = False  # shared by every caller of a cached property
    return out


class Convention(enum.StrEnum):
    STANDARD = "standard"
    """Denavit-Hartenberg: row i is Rz(theta) Tz(d) Tx(a) Rx(alpha); joint i moves about z_{i-1}."""
    MODIFIED = "modified"
    """Craig: row i is Rx(alpha) Tx(a) Rz(theta) Tz(d); joint i moves about z_i."""


@dataclass(frozen=True)
class Limits:
    """Limits of one coordinate; ``None`` where the robot file gives none."""

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None


@dataclass(frozen=True)
class Joint:
    """One Denavit-Hartenberg row and the link it carries.

    Attributes
    ----------
    name : str
    type : JointType
    parent : int
        Index of the parent row in ``RobotModel.joints``; ``-1`` for the base (frame 0).
    d, theta, a, alpha : sympy.Expr
        The DH entries, in the coordinate and constant symbols.
    mass : sympy.Expr
    com : tuple of 3 sympy.Expr
        Centre of mass in the row's frame.
    inertia : tuple of 6 sympy.Expr
        ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the centre of mass, in the row's frame.
    """

    name: str
    type: JointType
    parent: int
    d: sp.Expr
    theta: sp.Expr
    a: sp.Expr
    alpha: sp.Expr
    mass: sp.Expr = sp.Integer(0)
    com: tuple[sp.Expr, sp.Expr, sp.Expr] = (sp.Integer(0),) * 3
    inertia: tuple[sp.Expr, ...] = (sp.Integer(0),) * 6
    origin: Transform | None = None
    """A fixed row given by a transform (``origin = {xyz, rpy}``) instead of DH entries, which
    are then zero; the frame of the row in its parent's frame, in either convention."""
    body: bool = True
    """Whether the row carries a body with inertial parameters (``body = false`` in the file,
    or a fixed row the file gives no mass, com nor inertia): without one, the row's mass, com
    and inertia are zero and it adds no standard parameters to the regressor, the base
    parameters, an identification or generated code."""

    @property
    def variable(self) -> sp.Expr | None:
        """The joint variable: ``theta`` of a revolute row, ``d`` of a prismatic one (the
        entry :attr:`JointKind.variable` names); None for a fixed row."""
        field = self.type.kind.variable
        return None if field is None else getattr(self, field)

    @property
    def inertia_matrix(self) -> sp.Matrix:
        """The inertia tensor about the centre of mass, shape (3, 3), symmetric."""
        xx, yy, zz, xy, xz, yz = self.inertia
        return sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@dataclass(frozen=True)
class RcmSpec:
    """A remote centre of motion: the axis of ``joint`` passes through ``point`` (base frame)."""

    joint: int
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


IK_CLOSED_FORMS = ("davinci-xi", "dvrk-psm")
"""The closed-form inverse kinematics a robot file may declare (``[ik] closed_form``): the
da Vinci Xi's tip position to its three coordinates, and the dVRK PSM's tool pose to its six
joints. The solvers are in :mod:`dhdyn.kinematics.ik_closed_form`; one is used only when it
reproduces the robot's own forward kinematics (checked on first use)."""


@dataclass(frozen=True, eq=False)
class RobotModel:
    """An immutable, checked robot description.

    Attributes
    ----------
    name, description : str
    convention : Convention
    coordinates : tuple of str
        The independent generalized coordinates, in order (``dof`` of them).
    q : tuple of sympy.Symbol
        One symbol per coordinate.
    constants : mapping of str to float
        The value of every constant (defaults of the file, overrides applied).
    constant_symbols : mapping of str to sympy.Symbol
    exact_constants : mapping of str to sympy.Expr
        The same values as exact sympy numbers (``pi/2`` stays ``pi/2``).
    gravity : tuple of 3 float
        Gravity in frame 0, m/s^2: what the dynamics uses (``world_gravity`` turned into frame
        0 by the base rotation).
    world_gravity : tuple of 3 float
        Gravity in the world frame, as the file (or the override) gives it.
    base, tool : Transform or None
        World -> frame 0 and last frame -> tool point (``[base]``, ``[tool]``); ``None`` when
        the file gives none.
    poses : mapping of str to tuple of float
        Named configurations (``[poses]``), one value per coordinate.
    joints : tuple of Joint
        The DH rows, parents before children.
    limits : mapping of str to Limits
        Per coordinate, where the file gives them.
    rcm : RcmSpec or None
    equivalent_to : str or None
        A model whose tool pose must equal this one's (checked by ``dhdyn check``).
    drives : DriveModel or None
        Transmission, drives and springs (:mod:`dhdyn.model.drives`); None when the file
        has none. A ``[payload]`` is a fixed row named ``payload`` after the last row.
    ik_closed_form : str or None
        The closed-form inverse kinematics the file declares (``[ik] closed_form``), one of
        :data:`IK_CLOSED_FORMS`; None when it declares none (the numeric solver only).
    identification_bounds : mapping or None
        The file's ``[identification.bounds]``, checked (:func:`dhdyn.model.bounds.
        check_bounds`): the plausibility bounds a consistent fit uses by default; None when
        the file gives none.
    identification_effort_lag : None, "auto", float or mapping
        The file's ``[identification] effort_lag``, checked (:func:`dhdyn.model.bounds.
        check_effort_lag`): the lag of the measured efforts behind the state that
        :func:`dhdyn.identify` applies by default; None when the file gives none.
    source : str
        Where the model was read from.
    reference : str
        Where the file's numbers come from (its ``source`` key).
    """

    name: str
    description: str
    convention: Convention
    coordinates: tuple[str, ...]
    q: tuple[sp.Symbol, ...]
    constants: Mapping[str, float]
    constant_symbols: Mapping[str, sp.Symbol]
    exact_constants: Mapping[str, sp.Expr]
    gravity: tuple[float, float, float]
    joints: tuple[Joint, ...]
    limits: Mapping[str, Limits] = field(default_factory=dict)
    rcm: RcmSpec | None = None
    equivalent_to: str | None = None
    source: str = ""
    reference: str = ""
    path: str = ""
    world_gravity: tuple[float, float, float] | None = None
    base: Transform | None = None
    tool: Transform | None = None
    poses: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    drives: DriveModel | None = None
    identification_bounds: Mapping | None = None
    identification_effort_lag: object = None
    ik_closed_form: str | None = None

    @property
    def dof(self) -> int:
        return len(self.coordinates)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @cached_property
    def is_chain(self) -> bool:
        """True when every row's parent is the row before it."""
        return all(j.parent == i - 1 for i, j in enumerate(self.joints))

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        kids: list[list[int]] = [[] for _ in self.joints]
        for i, joint in enumerate(self.joints):
            if joint.parent >= 0:
                kids[joint.parent].append(i)
        return tuple(tuple(k) for k in kids)

    def ancestors(self, index: int) -> tuple[int, ...]:
        """Rows from the base to ``index`` (inclusive), base first."""
        chain = []
        while index >= 0:
            chain.append(index)
            index = self.joints[index].parent
        return tuple(reversed(chain))

    def joint_index(self, name: str) -> int:
        for i, joint in enumerate(self.joints):
            if joint.name == name:
                return i
        raise ValueError(f"{self.name}: no joint named '{name}' (joints: {self.joint_names})")

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @cached_property
    def constant_values(self) -> dict[sp.Symbol, sp.Expr]:
        """Substitution dictionary: constant symbol -> exact value."""
        return {self.constant_symbols[k]: v for k, v in self.exact_constants.items()}

    @cached_property
    def coupled_joints(self) -> tuple[int, ...]:
        """Rows whose joint variable is not simply one coordinate of its own plus a constant:
        it shares a coordinate with another row, or depends on it nonlinearly."""
        # read from the variables' symbols, without the symbolic Jacobian (which a 3000-row
        # file made take minutes): a row is plain when its variable is q_k + constant and no
        # other row uses q_k
        coordinates = set(self.q)
        uses = [
            (j.variable.free_symbols & coordinates) if j.variable is not None else set()
            for j in self.joints
        ]
        count: dict[sp.Symbol, int] = {}
        for used in uses:
            for s in used:
                count[s] = count.get(s, 0) + 1
        out = []
        for i, (joint, used) in enumerate(zip(self.joints, uses, strict=True)):
            if not used:
                continue
            (s,) = used if len(used) == 1 else (None,)
            plain = (
                s is not None
                and count[s] == 1
                and (joint.variable - s).free_symbols.isdisjoint(coordinates)
            )
            if not plain:
                out.append(i)
        return tuple(out)

    @cached_property
    def coordinate_kinds(self) -> tuple[str, ...]:
        """``"prismatic"`` for a coordinate that drives a prismatic row, else ``"revolute"``
        (which says its units: m, m/s, N or rad, rad/s, N m)."""
        J = self.coupling.J
        return tuple(
            "prismatic"
            if any(
                J[i, k] != 0 and j.type.kind.coordinate_kind == "prismatic"
                for i, j in enumerate(self.joints)
            )
            else "revolute"
            for k in range(self.dof)
        )

    @cached_property
    def limit_arrays(self) -> CoordinateLimits:
        """The ``[limits.COORD]`` tables as arrays of shape (dof,), ``inf`` (``-inf`` for
        ``lower``) where the file gives none (read-only; ``robot.limits``)."""
        rows = [self.limits.get(c) for c in self.coordinates]

        def column(name: str, missing: float) -> np.ndarray:
            values = [getattr(r, name, None) if r is not None else None for r in rows]
            return _read_only([missing if v is None else float(v) for v in values])

        return CoordinateLimits(
            column("lower", -np.inf),
            column("upper", np.inf),
            column("velocity", np.inf),
            column("effort", np.inf),
        )

    @cached_property
    def sampling_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), shape (dof,) each: the position limits where the file gives them,
        else :data:`DEFAULT_RANGES` of the coordinate's kind. Every random configuration,
        restart and sweep of dhdyn draws from here (read-only)."""
        limits = self.limit_arrays
        default = np.array([DEFAULT_RANGES[k] for k in self.coordinate_kinds]).reshape(-1, 2)
        lower = np.where(np.isfinite(limits.lower), limits.lower, default[:, 0])
        upper = np.where(np.isfinite(limits.upper), limits.upper, default[:, 1])
        return _read_only(lower), _read_only(upper)

    @cached_property
    def coupling(self) -> Coupling:
        return Coupling.from_model(self)


@dataclass(frozen=True, eq=False)
class Coupling:
    """How the DH rows' joint variables depend on the independent coordinates.

    Attributes
    ----------
    values : sympy.Matrix, shape (joints, 1)
        q_joint(q): each row's variable (zero for fixed rows).
    J : sympy.Matrix, shape (joints, dof)
        dq_joint/dq.
    Jdot_qd : sympy.Matrix, shape (joints, 1)
        (dJ/dt) qd, the acceleration term: qdd_joint = J qdd + Jdot_qd.
    qd : tuple of sympy.Symbol
        The rate symbols ``Jdot_qd`` is written in.
    is_affine : bool
        True when J is constant (q_joint = J q + offset).
    offset : sympy.Matrix, shape (joints, 1)
        q_joint(0); meaningful when ``is_affine``.
    """

    values: sp.Matrix
    J: sp.Matrix
    Jdot_qd: sp.Matrix
    qd: tuple[sp.Symbol, ...]
    is_affine: bool
    offset: sp.Matrix

    @classmethod
    def from_model(cls, model: RobotModel) -> Coupling:
        qd = tuple(sp.Symbol(f"{name}_d", real=True) for name in model.coordinates)
        values = sp.Matrix(
            [j.variable if j.variable is not None else sp.Integer(0) for j in model.joints]
        )
        # entry by entry over the coordinates each row uses: the dense values.jacobian(q) and
        # (J qd).jacobian(q) qd differentiate every row by every coordinate (n^2 derivatives,
        # 49 s for a 300-row chain); this is one derivative per coordinate a row holds
        index = {s: k for k, s in enumerate(model.q)}
        n = len(values)
        J = sp.zeros(n, model.dof)
        Jdot_qd = sp.zeros(n, 1)
        is_affine = True
        for i, value in enumerate(values):
            terms = []
            for s in sorted(value.free_symbols & index.keys(), key=index.get):
                k = index[s]
                J[i, k] = entry = sp.diff(value, s)
                for r in sorted(entry.free_symbols & index.keys(), key=index.get):
                    is_affine = False
                    terms.append(sp.diff(entry, r) * qd[k] * qd[index[r]])
            Jdot_qd[i] = sp.Add(*terms)
        offset = values.xreplace({s: sp.Integer(0) for s in model.q})
        return cls(values, J, Jdot_qd, qd, is_affine, offset)
