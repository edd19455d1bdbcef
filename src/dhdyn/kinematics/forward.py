"""Forward kinematics and the geometric Jacobian, for chains and trees, both backends."""

from __future__ import annotations

from dhdyn.kinematics.dh import row_transform
from dhdyn.model.robot_model import Convention, JointType, RobotModel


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
        if i not in on_path or joint.type is JointType.FIXED:
            columns.append((ops.zeros(), ops.zeros()))
        elif joint.type is JointType.REVOLUTE:
            columns.append((ops.cross(z, p_target - point), z))  # Siciliano eq. 3.30
        else:
            columns.append((z, ops.zeros()))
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
    from dhdyn.model.transforms import compose_base_tool, shift_jacobian_columns

    R_n, p_n = world[-1]
    pose = compose_base_tool(base, tool, R_n, p_n, ops)
    if not jacobian:
        return pose, None
    columns = geometric_jacobian_joints(model, world, model.n_joints - 1, ops)
    offset = None if tool is None else ops.rotate(R_n, tool[1])
    return pose, shift_jacobian_columns(columns, offset, base, ops)
