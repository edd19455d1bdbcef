"""The user-facing :class:`Robot`: an immutable model plus the algorithms run on it.

``Robot`` holds a :class:`~dhdyn.model.RobotModel` (the description, never changed) and offers
the numeric methods of the public contract. Every array argument accepts one state, shape
(dof,), or a batch, shape (N, dof); the result has the matching shape.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from functools import cached_property

import numpy as np

from dhdyn.io.formats import read_model
from dhdyn.kinematics.forward import NumericKinematics
from dhdyn.lazy import lazy_module
from dhdyn.model.drives import payload_fields
from dhdyn.model.edits import carry_drives, with_payload_row, without_drives
from dhdyn.model.robot_model import CoordinateLimits, RobotModel  # noqa: F401 - re-exported
from dhdyn.robot_dynamics import BaseMotion, DynamicsMethods  # noqa: F401 - re-exported
from dhdyn.robot_kinematics import KinematicsMethods
from dhdyn.states import _shown, check_states, real_array  # noqa: F401 - re-exported

# Imported on first use, not by `import dhdyn` (ARCHITECTURE.md, "Imports"):
describe = lazy_module("dhdyn.model.describe")  # start-up: the tables of print(robot)
numeric = lazy_module("dhdyn.dynamics.numeric")  # start-up: the dynamics, on their first call
choice = lazy_module("dhdyn.codegen.choice")  # start-up: codegen, on the first dynamics call
compiled = lazy_module("dhdyn.codegen.compiled")  # start-up: the C build, for robot.compile()
symbolic = lazy_module("dhdyn.dynamics.symbolic")  # start-up: the symbolic derivation


class Robot(KinematicsMethods, DynamicsMethods):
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
        if (
            fast is not None
            and kwargs.keys() <= _INSTALLED
            and choice.backend_from(None) != "numpy"
        ):
            # a build of the robot's own numbers: the methods use it now (the derivatives too,
            # where it has them)
            problem = choice.spot_check(self, fast) or choice.spot_check_derivatives(self, fast)
            if problem is None:
                chosen = choice.Choice("compiled", choice.EXPLICIT, fast.build)
                in_use = self.__dict__.setdefault("_in_use", choice.InUse())  # one atomic step
                in_use.use(fast, chosen, explicit=True)  # a background build leaves it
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
                "dhdyn.io.model_from_dict(data, constants=...)"
            )
        merged = {**self.model.constants, **values}
        fresh = load(self.model.path, constants=merged, gravity=self.world_gravity).model
        return Robot(carry_drives(self.model, fresh))


_CHOICE_LOCK = threading.RLock()

_INSTALLED = frozenset(("functions", "cache", "compiler", "constants"))
"""The options of ``robot.compile`` after which the robot's methods use the build: those that
change what is built or where, not what it computes (not ``sources`` or ``build``)."""


def load(name_or_path, constants: Mapping[str, float] | None = None, gravity=None) -> Robot:
    """Load a shipped model by name, or a robot file by path.

    Parameters
    ----------
    name_or_path : str or path
        ``"davinci-xi"``, ``"puma560"``, ... (see ``dhdyn models``), a ``.toml`` file, or a
        ``.urdf`` file (imported, see :mod:`dhdyn.io.urdf_import`); the suffix picks the
        reader (:data:`dhdyn.io.formats.READERS`).
    constants : mapping of str to float, optional
        Overrides of the file's constants; unknown names are an error.
    gravity : sequence of 3 float, optional
        Gravity in the world frame (m/s^2); the world is frame 0 unless the file has
        ``[base]``.

    Returns
    -------
    Robot

    Raises
    ------
    RobotFileError
        For a name that is no shipped model or file, a suffix dhdyn reads no format of (the
        message names the file and the suffixes read), or any problem of the file.
    """
    return Robot(read_model(name_or_path, constants=constants, gravity=gravity))
