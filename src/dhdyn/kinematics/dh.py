"""One Denavit-Hartenberg row as a rigid transform, for both conventions and both backends."""

from __future__ import annotations

from dhdyn.model.robot_model import Convention


def transform_from_dh(d, theta, a, alpha, convention: Convention, ops):
    """Rotation and translation of frame i in frame i-1 from one DH row.

    Parameters
    ----------
    d, theta, a, alpha : scalar
        The row's entries (floats, arrays of shape (N,), or sympy expressions).
    convention : Convention
        ``standard``: Rz(theta) Tz(d) Tx(a) Rx(alpha) (Siciliano eq. 2.52);
        ``modified``: Rx(alpha) Tx(a) Rz(theta) Tz(d) (Craig eq. 3.6).
    ops : NumpyOps or SympyOps

    Returns
    -------
    R : rotation, shape (3, 3) or (N, 3, 3)
        Columns are the axes of frame i in frame i-1.
    p : vector, shape (3,) or (N, 3)
        Origin of frame i in frame i-1.
    """
    ct, st = ops.cos(theta), ops.sin(theta)
    ca, sa = ops.cos(alpha), ops.sin(alpha)
    if convention is Convention.STANDARD:
        R = ops.matrix([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0, sa, ca]])
        p = ops.vector(a * ct, a * st, d)
    else:
        R = ops.matrix([[ct, -st, 0], [st * ca, ct * ca, -sa], [st * sa, ct * sa, ca]])
        p = ops.vector(a, -sa * d, ca * d)
    return R, p


def origin_in_own_frame(d, theta, a, alpha, convention: Convention, ops):
    """The vector from origin i-1 to origin i, expressed in frame i: R^T p in closed form.

    Standard DH: (a, d sin(alpha), d cos(alpha)) (Siciliano eq. 7.112); modified DH:
    (a cos(theta), -a sin(theta), d). Written out, it carries no cos^2 + sin^2 left for a
    simplifier to find.
    """
    if convention is Convention.STANDARD:
        return ops.vector(a, d * ops.sin(alpha), d * ops.cos(alpha))
    return ops.vector(a * ops.cos(theta), -a * ops.sin(theta), d)


def joint_axis(R, convention: Convention, ops):
    """The axis of a row's joint, expressed in the row's own frame i.

    Standard DH moves about z_{i-1}: in frame i that is R^T e_z, the last row of R.
    Modified DH moves about z_i itself.
    """
    if convention is Convention.STANDARD:
        return ops.row(R, 2)
    return ops.vector(0, 0, 1)


def row_transform(row, joint_value, convention: Convention, ops):
    """(R, p) of one row (:class:`~dhdyn.model.parameters.RowParameters`) in its parent's
    frame: its DH transform, or the fixed transform of a row given by ``origin``."""
    if row.origin is not None:
        return row.origin
    return transform_from_dh(*row.entries(joint_value), convention, ops)


def row_origin_in_own_frame(row, joint_value, R, p, convention: Convention, ops):
    """R^T p of one row: :func:`origin_in_own_frame`, or R^T p of an ``origin`` row."""
    if row.origin is not None:
        return ops.rotate_back(R, p)
    return origin_in_own_frame(*row.entries(joint_value), convention, ops)
