"""The user-facing :class:`Robot`: an immutable model plus the algorithms run on it.

``Robot`` holds a :class:`~dhdyn.model.RobotModel` (the description, never changed) and offers
the numeric methods of the public contract. Every array argument accepts one state, shape
(dof,), or a batch, shape (N, dof); the result has the matching shape.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dhdyn.kinematics import ik
from dhdyn.kinematics.forward import NumericKinematics, geometric_jacobian_joints
from dhdyn.lazy import lazy_module
from dhdyn.model.drives import payload_fields
from dhdyn.model.edits import carry_drives, with_payload_row, without_drives
from dhdyn.model.loader import load_model, resolve_model_path
from dhdyn.model.robot_model import CoordinateLimits, RobotModel  # noqa: F401 - re-exported
from dhdyn.model.transforms import compose_base_tool, shift_jacobian_columns
from dhdyn.ops import NUMPY
from dhdyn.states import _shown, check_states, real_array  # noqa: F401 - re-exported
from dhdyn.states import check_batch as _check_batch
from dhdyn.states import check_vector3 as _check_vector3

# Imported on first use, not by `import dhdyn` (ARCHITECTURE.md, "Imports"):
describe = lazy_module("dhdyn.model.describe")  # start-up: the tables of print(robot)
numeric = lazy_module("dhdyn.dynamics.numeric")  # start-up: the dynamics, on their first call
choice = lazy_module("dhdyn.codegen.choice")  # start-up: codegen, on the first dynamics call
compiled = lazy_module("dhdyn.codegen.compiled")  # start-up: the C build, for robot.compile()
derivatives = lazy_module("dhdyn.dynamics.derivatives")  # start-up: the dual-number passes
regressor = lazy_module("dhdyn.dynamics.regressor")  # start-up: the regressor, for identification
base_parameters = lazy_module("dhdyn.dynamics.base_parameters")  # start-up: SciPy
symbolic = lazy_module("dhdyn.dynamics.symbolic")  # start-up: the symbolic derivation
urdf_import = lazy_module("dhdyn.urdf_import")  # start-up: defusedxml and the URDF checks


@dataclass(frozen=True)
class BaseMotion:
    """Motion of the base frame 0, in frame 0 (the notes' omega_0, omegadot_0, pdd_0).

    Each field is a vector of shape (3,) or a batch of shape (N, 3). Gravity is added to the
    linear acceleration by the dynamics (pdd_0 - g).
    """

    angular_velocity: object = (0.0, 0.0, 0.0)
    angular_acceleration: object = (0.0, 0.0, 0.0)
    linear_acceleration: object = (0.0, 0.0, 0.0)


class Robot:
    """A robot arm described by a DH table: kinematics and dynamics.

    Build one with :func:`dhdyn.load`. The model (``robot.model``) is immutable; numeric
    helpers are created on first use and cached.

    Examples
    --------
    >>> import dhdyn
    >>> robot = dhdyn.load("polar")
    >>> robot.coordinates
    ('theta1', 'd2')
    >>> robot.forward_kinematics([0.0, 0.5]).round(3)[:3, 3]
    array([ 0. , -0.5,  0. ])
    """

    def __init__(self, model: RobotModel):
        self.model = model

    def __repr__(self) -> str:
        rows = self.model.n_joints
        return f"<Robot '{self.name}': {self.dof} coordinates {self.coordinates}, {rows} DH rows>"

    def __str__(self) -> str:
        """The DH table as text, as ``print(robot)`` shows it."""
        return describe.text(self.model)

    def _repr_markdown_(self) -> str:
        return describe.markdown(self.model)

    def _repr_html_(self) -> str:
        return describe.html(self.model)

    # --- description --------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.model.name

    @property
    def coordinates(self) -> tuple[str, ...]:
        return self.model.coordinates

    @property
    def dof(self) -> int:
        return self.model.dof

    @property
    def joints(self):
        return self.model.joints

    @property
    def constants(self) -> Mapping[str, float]:
        return dict(self.model.constants)

    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity in frame 0 (m/s^2), what the dynamics uses: the file's world gravity
        turned by the ``[base]`` rotation."""
        return self.model.gravity

    @property
    def world_gravity(self) -> tuple[float, float, float]:
        """Gravity in the world frame (m/s^2), as the file or ``load(gravity=...)`` gives it."""
        return self.model.world_gravity or self.model.gravity

    @property
    def poses(self) -> dict[str, tuple[float, ...]]:
        """The named configurations of the file's ``[poses]``."""
        return dict(self.model.poses)

    def pose(self, name: str) -> np.ndarray:
        """The named configuration ``name`` of ``[poses]``, shape (dof,).

        Raises
        ------
        ValueError
            For a name the file does not define (the message lists those it does).
        """
        if name not in self.model.poses:
            known = ", ".join(sorted(self.model.poses)) or "none"
            raise ValueError(f"{self.name}: no pose named {name!r} (poses: {known})")
        return np.array(self.model.poses[name], dtype=float)

    @property
    def limits(self) -> CoordinateLimits:
        """Position, velocity and effort limits per coordinate, arrays of shape (dof,), with
        ``inf`` (``-inf`` for ``lower``) where the file gives none (read-only)."""
        return self.model.limit_arrays

    def random_configuration(self, n: int, seed=None) -> np.ndarray:
        """``n`` configurations drawn uniformly within the position limits, shape (n, dof).

        A coordinate without position limits is drawn in [-pi, pi] (revolute) or
        [-0.3, 0.3] m (prismatic).

        Parameters
        ----------
        n : int
            Number of configurations (0 gives shape (0, dof)).
        seed : int, numpy.random.Generator or None
            Seed of :func:`numpy.random.default_rng` (None: fresh entropy).

        Returns
        -------
        ndarray, shape (n, dof)
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"n must be a whole number >= 0, got {n!r}")
        lower, upper = self.model.sampling_range
        return np.random.default_rng(seed).uniform(lower, upper, size=(int(n), self.dof))

    @cached_property
    def _dynamics(self):
        return numeric.NumericDynamics(self.model)

    @property
    def numeric_dynamics(self):
        """The NumPy path of the dynamics, for code that works on batches itself.

        What the dynamics methods compute with when no build is in use (``robot.backend``),
        made on first use and kept: its methods take arrays of shape (N, dof) as they are
        (no checks, a leading batch axis always) and ``.drives`` holds the numeric drives,
        friction and springs (``None`` without ``[drives]``).

        Returns
        -------
        dhdyn.dynamics.numeric.NumericDynamics
        """
        return self._dynamics

    @cached_property
    def _kinematics(self):
        dynamics = self._dynamics  # one coupling and one set of row numbers for both
        return NumericKinematics(self.model, dynamics.params, dynamics.coupling)

    @property
    def numeric_kinematics(self):
        """The NumPy path of the kinematics, for code that works on batches itself.

        What ``frames``, ``forward_kinematics`` and ``jacobian`` compute with, made on first
        use and kept: the frames of the rows in frame 0 (``.world(q)``), the tool pose and
        Jacobian in one pass (``.pose_jacobian(q)``), the ``[base]`` and ``[tool]``
        (``.base_tool``), for q of shape (N, dof) as it is (no checks).

        Returns
        -------
        dhdyn.kinematics.forward.NumericKinematics
        """
        return self._kinematics

    @property
    def _fast(self):
        """The build the dynamics methods use now (compiled or straight-line Python), or None
        for the NumPy path: chosen on first use by :func:`dhdyn.codegen.choice.for_robot`
        (a build in the cache, else one made in the background; ``DHDYN_BACKEND``)."""
        in_use = self.__dict__.get("_in_use")
        if in_use is None:
            with _CHOICE_LOCK:
                in_use = self.__dict__.get("_in_use")
                if in_use is None:
                    in_use = self.__dict__["_in_use"] = choice.for_robot(self)
        return in_use.fast

    @property
    def backend(self):
        """Which path computes the dynamics methods now, and why.

        Returns
        -------
        dhdyn.codegen.choice.Choice
            ``.name`` (``"compiled"``, ``"python"`` or ``"numpy"``), ``.reason``, ``.build``
            (the cache entry of a compiled build), ``.pending`` (a background build is
            running) and ``.wait(timeout)``. See docs/performance.md.
        """
        self._fast  # noqa: B018 -- makes the choice on first use
        return self.__dict__["_in_use"].choice

    def __getstate__(self):
        # a build and its thread stay in their process: a copy chooses again on first use
        return {k: v for k, v in self.__dict__.items() if k != "_in_use"}

    # --- kinematics ----------------------------------------------------------------------
    def frames(self, q):
        """Poses of frames 0..n in the world (frame 0 is the ``[base]`` pose; without one the
        world is frame 0).

        Parameters
        ----------
        q : array_like, shape (dof,) or (N, dof)

        Returns
        -------
        ndarray, shape (joints + 1, 4, 4) or (N, joints + 1, 4, 4)
        """
        q, batched = check_states("q", q, self.dof)
        world = self._kinematics.world(q)
        base, _ = self._kinematics.base_tool
        out = np.zeros((q.shape[0], self.model.n_joints + 1, 4, 4))
        out[:, :, 3, 3] = 1.0
        out[:, 0, :3, :3] = np.eye(3) if base is None else base[0]
        out[:, 0, :3, 3] = 0.0 if base is None else base[1]
        for i, (R, p) in enumerate(world, start=1):
            R, p = compose_base_tool(base, None, R, p, NUMPY)
            out[:, i, :3, :3] = R
            out[:, i, :3, 3] = p
        return out if batched else out[0]

    def forward_kinematics(self, q, frame: str | int | None = None):
        """Pose of the tool (or of row ``frame``, a name or index) in the world.

        Without ``[base]`` and ``[tool]`` this is the last frame in frame 0; with them, the
        tool point ``T_base T_0n T_tool`` (row frames get the base, not the tool).

        Parameters
        ----------
        q : array_like, shape (dof,) or (N, dof)
        frame : str or int, optional

        Returns
        -------
        ndarray, shape (4, 4) or (N, 4, 4)
        """
        index = self._frame_index(frame)
        q, batched = check_states("q", q, self.dof)
        base, tool = self._kinematics.base_tool
        R, p = self._kinematics.world(q)[index]
        R, p = compose_base_tool(base, tool if frame is None else None, R, p, NUMPY)
        out = np.zeros((q.shape[0], 4, 4))
        out[:, :3, :3] = R
        out[:, :3, 3] = p
        out[:, 3, 3] = 1.0
        return out if batched else out[0]

    def jacobian(self, q, frame: str | int | None = None):
        """Geometric Jacobian [v; w] of the tool point (or of row ``frame``'s origin), in the
        world frame.

        Parameters
        ----------
        q : array_like, shape (dof,) or (N, dof)
        frame : str or int, optional
            A row name or index (default: the tool, or the last row without ``[tool]``).

        Returns
        -------
        ndarray, shape (6, dof) or (N, 6, dof)
            Maps coordinate rates qd to the twist; coupled rows enter through J = dq_joint/dq.
        """
        index = self._frame_index(frame)
        q, batched = check_states("q", q, self.dof)
        world = self._kinematics.world(q)
        cols = geometric_jacobian_joints(self.model, world, index, NUMPY)
        base, tool = self._kinematics.base_tool
        offset = None
        if frame is None and tool is not None:
            offset = NUMPY.rotate(world[index][0], tool[1])
        cols = shift_jacobian_columns(cols, offset, base, NUMPY)
        out = self._kinematics.coordinate_jacobian(q, cols)
        return out if batched else out[0]

    def inverse_kinematics(
        self,
        T,
        q0=None,
        *,
        position_only: bool | None = None,
        method: str = "auto",
        all_solutions: bool = False,
        tol: float = 1e-10,
        max_iter: int = 30,
        restarts: int = 50,
        seed: int = 0,
        kinematics=None,
    ):
        """Coordinates that place the tool at ``T``, and how that went.

        Parameters
        ----------
        T : array_like, shape (4, 4) or (N, 4, 4); or a position (3,) or (N, 3)
            Tool pose(s) in the world (the frame of :meth:`forward_kinematics`).
        q0 : array_like, shape (dof,) or (N, dof), optional
            Start of the numeric solver (default: the middle of the limits); for a closed
            form, the branch nearest to it is returned.
        position_only : bool, optional
            Match the position alone (default for positions and for position closed forms).
        method : {"auto", "numeric", "closed-form"}
            ``auto`` uses the closed form the robot file declares (``[ik] closed_form``:
            ``davinci-xi`` or ``dvrk-psm``) when it reproduces the robot's kinematics, else
            the numeric solver (damped least squares with joint limits).
        all_solutions : bool
            With a closed form: every branch, q of shape (branches, dof) or
            (N, branches, dof), a status per branch.
        tol : float
            Error norm to reach (metres and radians).
        max_iter : int
            Iterations per start of the numeric solver.
        restarts : int
            Random restarts inside the limits per target.
        seed : int
            Seed of the restarts.
        kinematics : object, optional
            Whose ``forward_kinematics`` and ``jacobian`` the solver calls (e.g.
            ``dhdyn.compile(robot)``); default this robot's NumPy path.

        Returns
        -------
        q : ndarray, shape (dof,) or (N, dof)
        status : IKStatus, or ndarray of IKStatus of shape (N,)
            ``converged``, ``limits`` (reached only outside the joint limits),
            ``not_converged`` (the numeric solver's restarts found no solution; the best try
            is returned) or, from a closed form only, ``unreachable``. Neither is an error.

        Raises
        ------
        DhdynError
            For a closed-form arm's target at the remote centre of motion.
        """
        return ik.inverse_kinematics(
            self,
            T,
            q0,
            position_only=position_only,
            method=method,
            all_solutions=all_solutions,
            tol=tol,
            max_iter=max_iter,
            restarts=restarts,
            seed=seed,
            kinematics=kinematics,
        )

    def manipulability(self, q, axes: str = "all"):
        """Yoshikawa's manipulability sqrt(det(J J^T)) of the tool Jacobian.

        Parameters
        ----------
        q : array_like, shape (dof,) or (N, dof)
        axes : {"all", "trans", "rot"}
            All six rows of J, the translational or the rotational ones.

        Returns
        -------
        float or ndarray of shape (N,)
        """
        q, batched = check_states("q", q, self.dof)
        out = ik.manipulability(self._kinematics.pose_jacobian(q)[2], axes)
        return out if batched else float(out[0])

    def _frame_index(self, frame) -> int:
        if frame is None:
            return self.model.n_joints - 1
        if isinstance(frame, str):
            return self.model.joint_index(frame)
        if not -self.model.n_joints <= int(frame) < self.model.n_joints:
            raise ValueError(f"frame index {frame} out of range for {self.model.n_joints} rows")
        return int(frame) % self.model.n_joints

    def joint_values(self, q):
        """The DH rows' joint variables q_joint(q), shape (joints,) or (N, joints)."""
        q, batched = check_states("q", q, self.dof)
        out = self._dynamics.coupling.values(q)
        return out if batched else out[0]

    def coupling_jacobian(self, q=None):
        """J = dq_joint/dq, shape (joints, dof) (or (N, joints, dof) for a batch q)."""
        if q is None:
            q = np.zeros(self.dof)
        q, batched = check_states("q", q, self.dof)
        J = np.asarray(self._dynamics.coupling.jacobian(q))
        if J.ndim == 2:
            return np.broadcast_to(J, (q.shape[0],) + J.shape).copy() if batched else J.copy()
        return J if batched else J[0]

    # --- dynamics ------------------------------------------------------------------------
    def _states(self, **named):
        checked = {k: check_states(k, v, self.dof) for k, v in named.items()}
        return _check_batch(checked)

    def _with_base(self, base: BaseMotion | None, states: dict):
        """Checked states and base motion; a batch of base motions broadcasts single states."""
        arrays, batched = self._states(**states)
        if base is None:
            return arrays, (None, None, None), batched
        if not isinstance(base, BaseMotion):
            raise ValueError("base must be a dhdyn.BaseMotion")
        fields = ("angular_velocity", "angular_acceleration", "linear_acceleration")
        n = arrays[0].shape[0]
        if not batched:
            sizes = {
                np.shape(getattr(base, f))[0] for f in fields if np.ndim(getattr(base, f)) == 2
            }
            if sizes:  # several sizes: the check below names the one that does not fit
                n = max(sizes)
                arrays = [np.broadcast_to(a, (n, a.shape[1])) for a in arrays]
                batched = True
        vectors = tuple(_check_vector3(f"base.{f}", getattr(base, f), n) for f in fields)
        return arrays, vectors, batched

    @staticmethod
    def _out(arr, batched):
        return arr if batched else arr[0]

    def inverse_dynamics(self, q, qd, qdd, base: BaseMotion | None = None):
        """Generalized forces tau-bar = J^T tau on the coordinates, plus what the file's
        drives add (rotor inertia, friction with sign Coulomb terms, springs;
        docs/robot-file-drives.md).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional
            Motion of frame 0; gravity is added to it. A batch of base motions, shape (N, 3),
            with a single state gives N results.

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
        """
        if base is None and self._fast is not None:  # it checks its arguments as below
            return self._fast.inverse_dynamics(q, qd, qdd)
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        return self._out(self._dynamics.inverse_dynamics(q, qd, qdd, w0, wd0, a0), batched)

    def joint_torques(self, q, qd, qdd, base: BaseMotion | None = None):
        """Torque (or force) of every DH row, before the coupling projection.

        Returns
        -------
        ndarray, shape (joints,) or (N, joints)
            Fixed rows give zero.
        """
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        return self._out(self._dynamics.joint_torques(q, qd, qdd, w0, wd0, a0), batched)

    def mass_matrix(self, q):
        """B(q), full and symmetric, shape (dof, dof) or (N, dof, dof); with drives it
        includes the reflected rotor inertia A^-T diag(rotor_inertia) A^-1."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.mass_matrix(q)
        (q,), batched = self._states(q=q)
        return self._out(self._dynamics.mass_matrix(q), batched)

    def coriolis_matrix(self, q, qd):
        """C(q, qd) from the Christoffel symbols (Bdot - 2C is skew-symmetric).

        Returns
        -------
        ndarray, shape (dof, dof) or (N, dof, dof)
        """
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.coriolis_matrix(q, qd)
        (q, qd), batched = self._states(q=q, qd=qd)
        return self._out(self._dynamics.coriolis_matrix(q, qd), batched)

    def velocity_torques(self, q, qd):
        """phi(q, qd) = C(q, qd) qd, shape (dof,) or (N, dof)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.velocity_torques(q, qd)
        (q, qd), batched = self._states(q=q, qd=qd)
        return self._out(self._dynamics.velocity_torques(q, qd), batched)

    def gravity_torques(self, q):
        """g(q), shape (dof,) or (N, dof): gravity, and the springs' stiffness * (q - rest)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.gravity_torques(q)
        (q,), batched = self._states(q=q)
        return self._out(self._dynamics.gravity_torques(q), batched)

    def forward_dynamics(self, q, qd, tau):
        """Accelerations qdd = B^-1 (tau - phi - g - friction), shape (dof,) or (N, dof).

        The exact inverse of ``inverse_dynamics`` (Coulomb friction with ``sign``; the
        simulation smooths it, see docs/robot-file-drives.md)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.forward_dynamics(q, qd, tau)
        (q, qd, tau), batched = self._states(q=q, qd=qd, tau=tau)
        return self._out(self._dynamics.forward_dynamics(q, qd, tau), batched)

    def friction_torques(self, qd):
        """Friction on the coordinates, A^-T (Fv md + Fc sign(md) + Fo) with md = A^-1 qd.

        The effort that overcomes friction (it enters ``inverse_dynamics`` with a plus sign;
        the Robotics Toolbox's ``friction`` is its negative). Zero without ``[drives]``.

        Parameters
        ----------
        qd : array_like, shape (dof,) or (N, dof)

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
        """
        (qd,), batched = self._states(qd=qd)
        return self._out(self._dynamics.friction_torques(qd), batched)

    def actuator_torques(self, q, qd, qdd, base: BaseMotion | None = None):
        """Actuator efforts tau_m = A^T tau, tau the full ``inverse_dynamics``.

        With q = A m (``[transmission]``), this is A^T tau_rigid plus the actuator-side rotor
        inertia, friction and A^T of the springs; without a transmission it equals
        ``inverse_dynamics``.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
            In the order of ``robot.actuators``.
        """
        tau = self.inverse_dynamics(q, qd, qdd, base=base)
        drives = self._dynamics.drives
        return tau if drives is None else drives.actuator_efforts(tau)

    @property
    def actuators(self) -> tuple[str, ...]:
        """Actuator names: the ``[transmission]``'s, else the coordinates'."""
        spec = self.model.drives
        return spec.actuators if spec is not None else self.coordinates

    @property
    def coordinates_from_actuators(self) -> np.ndarray:
        """A with q = A m, shape (dof, dof) (the identity without ``[transmission]``)."""
        drives = self._dynamics.drives
        return np.eye(self.dof) if drives is None else drives.A.copy()

    def rigid_body(self) -> Robot:
        """The same robot without drives, friction and springs (a payload stays)."""
        return Robot(without_drives(self.model))

    def with_payload(self, mass=0.0, com=(0.0, 0.0, 0.0), inertia=(0.0,) * 6) -> Robot:
        """A copy with another payload on the last frame (replacing the file's ``[payload]``).

        Parameters
        ----------
        mass : float
            kg, non-negative.
        com : array_like, shape (3,)
            Centre of mass in the last frame.
        inertia : array_like, shape (6,) or (3, 3)
            (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, in the last frame.

        Returns
        -------
        Robot
        """
        return Robot(with_payload_row(self.model, payload_fields(mass, com, inertia)))

    def kinetic_energy(self, q, qd):
        """0.5 qd^T B(q) qd, shape () or (N,)."""
        (q, qd), batched = self._states(q=q, qd=qd)
        B = self._dynamics.mass_matrix(q)
        return self._out(0.5 * np.einsum("ni,nij,nj->n", qd, B, qd), batched)

    def potential_energy(self, q):
        """-sum m_i g . p_Ci + 1/2 sum K (q - rest)^2: gravity (zero at the base origin) and
        springs; shape () or (N,)."""
        (q,), batched = self._states(q=q)
        world = self._kinematics.world(q)
        g = np.asarray(self.gravity)
        total = np.zeros(q.shape[0])
        for (R, p), row in zip(world, self._kinematics.params, strict=True):
            if row.mass:
                com = p + np.einsum("nij,j->ni", R, row.com)
                total -= row.mass * com @ g
        if self._dynamics.drives is not None:
            total += self._dynamics.drives.spring_energy(q)
        return self._out(total, batched)

    # --- derivatives and linearisation (dhdyn.dynamics.derivatives) --------------------------
    @cached_property
    def _derivatives(self):
        return derivatives.DynamicsDerivatives(self._dynamics)

    def inverse_dynamics_derivatives(
        self, q, qd, qdd, base: BaseMotion | None = None, coulomb: str = "sign", space="coordinates"
    ):
        """d tau / dq, d tau / dqd and d tau / dqdd (= B) of ``inverse_dynamics``, analytical
        (forward mode through the Newton-Euler recursion, docs/derivatives.md).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional
        coulomb : {"sign", "smooth"}
            Coulomb friction as in ``inverse_dynamics`` (``sign``, whose derivative is taken
            as 0) or as the simulation smooths it (tanh(md / coulomb_width)).
        space : {"coordinates", "actuators"}
            ``actuators``: the derivatives of ``actuator_torques`` (tau_m = A^T tau) with
            respect to the actuator positions, rates and accelerations m = A^-1 q (the state
            is still given in coordinates): A^T (d tau / dq) A, and so on.

        Returns
        -------
        dtau_dq, dtau_dqd, dtau_dqdd : ndarray, shape (dof, dof) or (N, dof, dof)
            Entry (i, j) is d tau_i / d q_j (the layout of Pinocchio's
            ``computeRNEADerivatives``).
        """
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        _, *out = self._derivatives.inverse_dynamics(q, qd, qdd, w0, wd0, a0, coulomb)
        A = self._space(space)
        if A is not None:
            out = [A.T @ d @ A for d in out]
        return tuple(self._out(d, batched) for d in out)

    def forward_dynamics_derivatives(
        self, q, qd, tau, base: BaseMotion | None = None, coulomb: str = "sign", space="coordinates"
    ):
        """d qdd / dq, d qdd / dqd and d qdd / dtau (= B^-1) of ``forward_dynamics``.

        From the inverse dynamics' derivatives at qdd = forward_dynamics(q, qd, tau):
        d qdd / dq = -B^-1 d tau / dq, d qdd / dqd = -B^-1 d tau / dqd.

        Parameters
        ----------
        q, qd, tau : array_like, shape (dof,) or (N, dof)
        base, coulomb : as for :meth:`inverse_dynamics_derivatives`
        space : {"coordinates", "actuators"}
            ``actuators``: d mdd / dm, d mdd / dmd, d mdd / dtau_m with m = A^-1 q,
            tau = A^-T tau_m (inputs still in coordinates).

        Returns
        -------
        dqdd_dq, dqdd_dqd, dqdd_dtau : ndarray, shape (dof, dof) or (N, dof, dof)
        """
        (q, qd, tau), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, tau=tau))
        _, *out = self._derivatives.forward_dynamics(q, qd, tau, w0, wd0, a0, coulomb)
        A = self._space(space)
        if A is not None:
            A_inv = np.linalg.inv(A)
            out = [A_inv @ out[0] @ A, A_inv @ out[1] @ A, A_inv @ out[2] @ A_inv.T]
        return tuple(self._out(d, batched) for d in out)

    def _space(self, space: str):
        """A of q = A m for ``space="actuators"`` (None for coordinates)."""
        if space == "coordinates":
            return None
        if space == "actuators":
            return self.coordinates_from_actuators
        raise ValueError(f"space must be 'coordinates' or 'actuators', not {space!r}")

    def linearize(self, q, qd, tau, dt: float | None = None, coulomb: str = "smooth"):
        """The state-space linearisation of the forward dynamics at an operating point.

        With x = [q; qd] and xdot = [qd; forward_dynamics(q, qd, tau)]:
        d xdot = A dx + B dtau, A = [[0, 1], [d qdd / dq, d qdd / dqd]], B = [[0], [B^-1]].
        With ``dt``, the discrete pair of a zero-order hold over ``dt``:
        x_{k+1} = Ad x_k + Bd u_k, [[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt).

        Parameters
        ----------
        q, qd, tau : array_like, shape (dof,) or (N, dof)
            The operating point (tau = inverse_dynamics(q, qd, 0) gives an equilibrium at
            qd = 0).
        dt : float, optional
            Sample time in seconds (> 0) for the discrete pair.
        coulomb : {"smooth", "sign"}
            ``smooth`` (default): the friction ``dhdyn.simulate`` integrates.

        Returns
        -------
        A : ndarray, shape (2 dof, 2 dof) or (N, 2 dof, 2 dof)
        B : ndarray, shape (2 dof, dof) or (N, 2 dof, dof)
        """
        dq, dqd, dtau = self.forward_dynamics_derivatives(q, qd, tau, coulomb=coulomb)
        A, B = derivatives.state_space(dq, dqd, dtau)
        return (A, B) if dt is None else derivatives.discretize(A, B, dt)

    # --- identification: the regressor --------------------------------------------------------
    @cached_property
    def _regressor(self):
        return regressor.NumericRegressor(self.model)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Names of the standard parameters pi, in order: ``<row>.m``, ``<row>.mx``, ... (10 per
        DH row; see docs/identification.md)."""
        return regressor.parameter_names(self.model)

    def parameter_vector(self):
        """The robot file's standard parameters pi, shape (p,), in the order of ``parameters``."""
        return regressor.parameter_values(self.model)

    def regressor(self, q, qd, qdd, base: BaseMotion | None = None):
        """The regressor Y with ``inverse_dynamics(q, qd, qdd) = Y @ parameter_vector()``.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional

        Returns
        -------
        ndarray, shape (dof, p) or (N * dof, p)
            A batch is stacked state by state: rows ``k * dof .. k * dof + dof - 1`` are
            state k's coordinates, so ``Y @ pi`` reshaped to (N, dof) is the batch of tau.
        """
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        Y = self._regressor.regressor(q, qd, qdd, w0, wd0, a0)
        return Y.reshape(-1, Y.shape[-1]) if batched else Y[0]

    def base_parameters(self, n_states: int | None = None, seed: int = 0):
        """The base parameters: the combinations of ``parameters`` the torques determine.

        Returns
        -------
        dhdyn.dynamics.base_parameters.BaseParameters
            ``.names``, ``.expressions`` (sympy, in the standard parameters), ``.combination``
            (K, shape (b, p): pi_b = K pi), ``.values()`` and ``.regressor(q, qd, qdd)`` (Y_b,
            shape (dof, b) or (N * dof, b)).
        """
        return base_parameters.base_parameters(self, n_states=n_states, seed=seed)

    # --- symbolic and compiled paths -------------------------------------------------------
    def symbolic(self, constants: str = "symbolic", gravity: str = "numeric"):
        """The symbolic model: tau, B, C, phi, g as sympy matrices.

        Parameters
        ----------
        constants : {"symbolic", "numeric"}
            Keep the model's constants as symbols, or substitute their values.
        gravity : {"numeric", "symbolic"}
            The model's gravity, or symbols ``gravity_x, gravity_y, gravity_z``.

        Returns
        -------
        dhdyn.dynamics.symbolic.SymbolicDynamics
        """
        return symbolic.symbolic_dynamics(self.model, constants=constants, gravity=gravity)

    def compile(self, **kwargs):
        """The compiled fast path (generated C); see :func:`dhdyn.compile`."""
        fast = compiled.compile_robot(self, **kwargs)
        if fast is not None and not kwargs and choice.backend_from(None) != "numpy":
            problem = choice.spot_check(self, fast)  # the default build: the methods use it now
            if problem is None:
                chosen = choice.Choice("compiled", "dhdyn.compile(robot) was called", fast.build)
                in_use = self.__dict__.setdefault("_in_use", choice.InUse())  # one atomic step
                in_use.use(fast, chosen)  # a background build's record too: it may update it
        return fast

    def with_constants(self, **values) -> Robot:
        """A new robot with some constants changed (the robot file is read again).

        Raises
        ------
        ValueError
            For an unknown constant, or a robot not read from a file.
        """
        if not self.model.path:
            raise ValueError(
                f"{self.name} was not read from a file; build it again with "
                "dhdyn.model.model_from_dict(data, constants=...)"
            )
        merged = {**self.model.constants, **values}
        fresh = load(self.model.path, constants=merged, gravity=self.world_gravity).model
        return Robot(carry_drives(self.model, fresh))


_CHOICE_LOCK = threading.RLock()


def load(name_or_path, constants: Mapping[str, float] | None = None, gravity=None) -> Robot:
    """Load a shipped model by name, or a robot file by path.

    Parameters
    ----------
    name_or_path : str or path
        ``"davinci-xi"``, ``"puma560"``, ... (see ``dhdyn models``), a ``.toml`` file, or a
        ``.urdf`` file (imported, see :mod:`dhdyn.urdf_import`).
    constants : mapping of str to float, optional
        Overrides of the file's constants; unknown names are an error.
    gravity : sequence of 3 float, optional
        Gravity in the world frame (m/s^2); the world is frame 0 unless the file has
        ``[base]``.

    Returns
    -------
    Robot
    """
    path = resolve_model_path(name_or_path)
    if path.suffix.lower() == ".urdf":
        return Robot(urdf_import.load_urdf(path, constants=constants, gravity=gravity))
    return Robot(load_model(path, constants=constants, gravity=gravity))
