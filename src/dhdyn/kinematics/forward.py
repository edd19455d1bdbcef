"""Forward kinematics and the geometric Jacobian, for chains and trees, both backends.

The free functions here are written against :mod:`dhdyn.ops` (NumPy and sympy alike);
:class:`NumericKinematics` runs them on NumPy batches for one model, and is what
:class:`dhdyn.Robot`'s kinematics methods, the inverse kinematics, the RCM checks and the
drawings of an arm call.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from dhdyn.kinematics.dh import row_transform
from dhdyn.model.parameters import NumericCoupling, numeric_base_tool, numeric_parameters
from dhdyn.model.robot_model import Convention, RobotModel
from dhdyn.model.transforms import compose_base_tool, shift_jacobian_columns
from dhdyn.ops import NUMPY


def local_transforms(model: RobotModel, params, joint_values, ops):
    """(R, p) of every row in its parent's frame.

    Parameters
    ----------
    params : sequence of RowParameters
    joint_values : sequence of scalars, one per row (ignored for fixed rows)
    """
    return [
        row_transform(row, value, model.convention, ops)
        for row, value in zip(params, joint_values, strict=True)
    ]


def base_transforms(model: RobotModel, local, ops):
    """(R, p) of every row's frame in the base frame 0, composed along the parents."""
    world = []
    for joint, (R, p) in zip(model.joints, local, strict=True):
        if joint.parent < 0:
            world.append((R, p))
        else:
            Rp, pp = world[joint.parent]
            world.append((ops.compose(Rp, R), pp + ops.rotate(Rp, p)))
    return world


def joint_axes_in_base(model: RobotModel, world, ops):
    """Axis direction and a point on it, in the base frame, for every row's joint.

    Standard DH moves row i about z_{i-1} through origin i-1 (frame 0 for a row on the base);
    modified DH about z_i through origin i.
    """
    axes = []
    for i, joint in enumerate(model.joints):
        if model.convention is Convention.MODIFIED:
            R, p = world[i]
        elif joint.parent >= 0:
            R, p = world[joint.parent]
        else:
            R, p = None, None
        if R is None:
            axes.append((ops.vector(0, 0, 1), ops.vector(0, 0, 0)))
        else:
            axes.append((ops.column(R, 2), p))
    return axes


def geometric_jacobian_joints(model: RobotModel, world, target: int, ops):
    """Columns [v; w] of the geometric Jacobian of frame ``target`` per row (joint space).

    Returns a list with one (v, w) pair per row; rows that do not move the target give zeros.
    """
    axes = joint_axes_in_base(model, world, ops)
    p_target = world[target][1]
    on_path = set(model.ancestors(target))
    columns = []
    for i, joint in enumerate(model.joints):
        z, point = axes[i]
        kind = joint.type.kind
        if i not in on_path or not kind.moves:
            columns.append((ops.zeros(), ops.zeros()))
            continue
        # a turn about the axis through `point` moves the target by z x (p - point) and turns
        # it by z (Siciliano eq. 3.30); a slide along the axis moves it by z
        v = ops.cross(z, p_target - point) if kind.rotates else None
        if kind.slides:
            v = z if v is None else v + z
        columns.append((v, z if kind.rotates else ops.zeros()))
    return columns


def tool_kinematics(model: RobotModel, world, base, tool, ops, jacobian: bool = True):
    """Pose and Jacobian columns of the tool point in the world, for both backends.

    Parameters
    ----------
    world : list of (R, p)
        :func:`base_transforms` of the rows (frame 0).
    base, tool : (R, p) or None
        The model's ``[base]`` and ``[tool]`` in the backend's form
        (:func:`~dhdyn.model.parameters.numeric_base_tool` or ``symbolic_base_tool``).
    jacobian : bool
        Also return the columns (v, w) of the geometric Jacobian per row (joint space).

    Returns
    -------
    (R, p), columns or None
    """
    R_n, p_n = world[-1]
    pose = compose_base_tool(base, tool, R_n, p_n, ops)
    if not jacobian:
        return pose, None
    columns = geometric_jacobian_joints(model, world, model.n_joints - 1, ops)
    offset = None if tool is None else ops.rotate(R_n, tool[1])
    return pose, shift_jacobian_columns(columns, offset, base, ops)


class NumericKinematics:
    """Batched numeric kinematics of one model (its constants substituted).

    The NumPy path behind :meth:`dhdyn.Robot.frames`, ``forward_kinematics`` and ``jacobian``
    (``robot.numeric_kinematics``). Its methods take coordinates of shape (N, dof) as they
    are: no checks of shape or finiteness (the robot's methods make them), a leading batch
    axis always.

    Parameters
    ----------
    model : RobotModel
    params : sequence of RowParameters, optional
        :func:`~dhdyn.model.parameters.numeric_parameters` of ``model`` (given to share them
        with the dynamics; default: computed here).
    coupling : NumericCoupling, optional
        The model's coupling q_joint(q) (given to share it; default: built here).

    Attributes
    ----------
    model : RobotModel
    params : tuple of RowParameters
        One per DH row, numbers.
    coupling : dhdyn.model.parameters.NumericCoupling
        q_joint(q) and its Jacobian dq_joint/dq.
    """

    def __init__(self, model: RobotModel, params=None, coupling=None):
        self.model = model
        self.params = numeric_parameters(model) if params is None else params
        self.coupling = NumericCoupling(model) if coupling is None else coupling

    @cached_property
    def base_tool(self):
        """(base, tool): the ``[base]`` (world -> frame 0) and ``[tool]`` (last frame -> tool
        point) transforms as (R (3, 3), p (3,)) float pairs, ``None`` where the file has none."""
        return numeric_base_tool(self.model)

    def world(self, q: np.ndarray) -> list:
        """(R, p) of every row's frame in frame 0 (without the ``[base]``).

        Parameters
        ----------
        q : ndarray, shape (N, dof)

        Returns
        -------
        list of (R, p)
            One pair per DH row: R of shape (N, 3, 3) and p of shape (N, 3) (a row that does
            not move may give a single (3, 3) and (3,) pair, which broadcasts).
        """
        qj = self.coupling.values(q)
        local = local_transforms(
            self.model, self.params, [qj[:, i] for i in range(self.model.n_joints)], NUMPY
        )
        return base_transforms(self.model, local, NUMPY)

    def coordinate_jacobian(self, q: np.ndarray, cols) -> np.ndarray:
        """The rows' twist columns stacked and mapped to the coordinates by dq_joint/dq.

        Parameters
        ----------
        q : ndarray, shape (N, dof)
        cols : sequence of (v, w)
            One pair per DH row, each of shape (N, 3) or (3,) (:func:`tool_kinematics`,
            :func:`geometric_jacobian_joints`).

        Returns
        -------
        ndarray, shape (N, 6, dof)
        """
        Jg = np.zeros((q.shape[0], 6, self.model.n_joints))
        for i, (v, w) in enumerate(cols):
            Jg[:, :3, i] = v
            Jg[:, 3:, i] = w
        Jc = self.coupling.jacobian(q)
        return Jg @ Jc if Jc.ndim == 2 else np.einsum("nij,njk->nik", Jg, Jc)

    def pose_jacobian(self, q: np.ndarray):
        """Tool pose in the world and its geometric Jacobian [v; w], from one pass.

        Parameters
        ----------
        q : ndarray, shape (N, dof)

        Returns
        -------
        R : ndarray, shape (N, 3, 3)
        p : ndarray, shape (N, 3)
        J : ndarray, shape (N, 6, dof)
        """
        world = self.world(q)
        base, tool = self.base_tool
        (R, p), cols = tool_kinematics(self.model, world, base, tool, NUMPY)
        n = q.shape[0]
        J = self.coordinate_jacobian(q, cols)
        return np.broadcast_to(R, (n, 3, 3)), np.broadcast_to(p, (n, 3)), J
