"""The kinematics methods of :class:`dhdyn.Robot` (the facade, split by what it computes).

``KinematicsMethods`` is one of the bases of :class:`dhdyn.robot.Robot`; it is not used on its
own. Its methods check their arrays (:func:`dhdyn.states.check_states`) and call the
kinematics layer with the robot's NumPy path (``self._kinematics``, made by ``Robot``).
"""

from __future__ import annotations

import numpy as np

from dhdyn.kinematics import ik
from dhdyn.kinematics.forward import geometric_jacobian_joints
from dhdyn.model.transforms import compose_base_tool, shift_jacobian_columns
from dhdyn.ops import NUMPY
from dhdyn.states import check_states


class KinematicsMethods:
    """Frames, forward kinematics, Jacobians, inverse kinematics, manipulability and the
    joint coupling of a :class:`dhdyn.Robot`."""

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
