"""The recursive Newton-Euler algorithm of the course notes (Siciliano et al., section 7.5).

Written once against an ops table (:mod:`dhdyn.ops`) so that the same lines run on sympy
expressions and on batched NumPy arrays. Every quantity of link i is expressed in frame i:

forward recursion, base to tip (revolute / prismatic)
    omega_i     = R^T omega_p + qd_i z_i                                     (eq. 7.107)
    omegadot_i  = R^T omegadot_p + qdd_i z_i + qd_i (R^T omega_p) x z_i        (eq. 7.108)
    pdd_i       = R^T pdd_p + omegadot_i x r_i + omega_i x (omega_i x r_i)     (eq. 7.109, revolute)
                  (+ qdd_i z_i + 2 qd_i omega_i x z_i for a prismatic row)
    pdd_Ci      = pdd_i + omegadot_i x r_Ci + omega_i x (omega_i x r_Ci)       (eq. 7.110)
backward recursion, tip to base
    f_i  = m_i pdd_Ci + sum_c R_c f_c                                        (eq. 7.111)
    mu_i = I_i omegadot_i + omega_i x (I_i omega_i) + sum_c R_c mu_c
           - r_Ci x (sum_c R_c f_c) + (r_i + r_Ci) x f_i                     (eq. 7.112)
         (computed as ... + sum_c r_i x R_c f_c + (r_i + r_Ci) x m_i pdd_Ci, the same sum)
projection
    tau_i = z_i . mu_i (revolute), z_i . f_i (prismatic)                     (eq. 7.114)

Here R = R_i^p is the rotation of frame i in its parent p, z_i the joint axis in frame i
(R^T k for standard DH), r_i the vector from origin p to origin i in frame i, r_Ci from origin i
to the centre of mass. For standard DH mu_i is the moment about origin p, which lies on the
joint axis. For modified (Craig) DH the joint moves about z_i through origin i, so origin i is
carried by the parent link (pdd_i = R^T (pdd_p + omegadot_p x r + omega_p x (omega_p x r))) and
mu_i is taken about origin i. Trees: the backward pass sums the wrenches of all children c.
Gravity enters as a base acceleration pdd_0 = -g (ERRATA.md, point 4).
"""

from __future__ import annotations

from dataclasses import dataclass

from dhdyn.kinematics.dh import joint_axis, row_origin_in_own_frame, row_transform
from dhdyn.model.robot_model import Convention, JointType, RobotModel


@dataclass
class NewtonEulerTrace:
    """Every intermediate of one pass, per row (index i is row i, in frame i).

    ``tau`` has one entry per row; fixed rows get zero (they carry no coordinate).
    """

    omega: list
    omegadot: list
    pdd: list
    pdd_com: list
    f: list
    mu: list
    tau: list
    R: list
    r: list


@dataclass
class Kinematics:
    """The forward recursion's result, per row (index i is row i, in frame i).

    ``R`` and ``p`` are row i's rotation and origin in its parent's frame, ``r`` the vector from
    the parent's origin to origin i in frame i (R^T p), ``axis`` the joint axis in frame i;
    ``pdd`` is the acceleration of origin i, gravity included as a base acceleration.
    """

    omega: list
    omegadot: list
    pdd: list
    R: list
    p: list
    r: list
    axis: list


def forward_recursion(
    model: RobotModel, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
) -> Kinematics:
    """Velocities and accelerations of every row's frame, base to tip (eqs. 7.107-7.109).

    Arguments as for :func:`newton_euler`; the inertial parameters of ``params`` are not read.
    Shared by the Newton-Euler pass and the regressor (:mod:`dhdyn.dynamics.regressor`).
    """
    n = model.n_joints
    modified = model.convention is Convention.MODIFIED
    # wd x v + w x (w x v) in one call where the ops table offers it (the straight-line
    # recording forms the matrix wd^ + w^ w^ once per link and shares it with the force)
    spin = getattr(ops, "spin", None)
    omega, omegadot, pdd = [None] * n, [None] * n, [None] * n
    R_all, p_all, r_all, axes = [None] * n, [None] * n, [None] * n, [None] * n
    for i, (joint, row) in enumerate(zip(model.joints, params, strict=True)):
        R, p = row_transform(row, q_joint[i], model.convention, ops)
        r_i = row_origin_in_own_frame(row, q_joint[i], R, p, model.convention, ops)  # R^T p
        z = ops.vector(0, 0, 1) if row.origin is not None else joint_axis(R, model.convention, ops)
        if joint.parent >= 0:
            w_p, wd_p, a_p = omega[joint.parent], omegadot[joint.parent], pdd[joint.parent]
        else:
            w_p, wd_p, a_p = omega0, omegadot0, pdd0
        w_in = ops.rotate_back(R, w_p)
        if joint.type is JointType.REVOLUTE:
            w = w_in + ops.scale(qd_joint[i], z)
            wd = (
                ops.rotate_back(R, wd_p)
                + ops.scale(qdd_joint[i], z)
                + ops.scale(qd_joint[i], ops.cross(w_in, z))
            )
        else:
            w, wd = w_in, ops.rotate_back(R, wd_p)
        if modified:
            r = p  # origin p -> origin i, in frame p: carried by the parent link
            if spin is not None:
                a = ops.rotate_back(R, a_p + spin(wd_p, w_p, r))
            else:
                a = ops.rotate_back(R, a_p + ops.cross(wd_p, r) + ops.cross(w_p, ops.cross(w_p, r)))
        else:
            # origin p -> origin i, in frame i: carried by link i
            if spin is not None:
                a = ops.rotate_back(R, a_p) + spin(wd, w, r_i)
            else:
                a = ops.rotate_back(R, a_p) + ops.cross(wd, r_i) + ops.cross(w, ops.cross(w, r_i))
        if joint.type is JointType.PRISMATIC:
            a = a + ops.scale(qdd_joint[i], z) + ops.scale(2 * qd_joint[i], ops.cross(w, z))
        omega[i], omegadot[i], pdd[i] = w, wd, a
        R_all[i], p_all[i], r_all[i], axes[i] = R, p, r_i, z
    return Kinematics(omega, omegadot, pdd, R_all, p_all, r_all, axes)


def newton_euler(
    model: RobotModel,
    params,
    q_joint,
    qd_joint,
    qdd_joint,
    omega0,
    omegadot0,
    pdd0,
    ops,
) -> NewtonEulerTrace:
    """One Newton-Euler pass over the DH rows.

    Parameters
    ----------
    model : RobotModel
    params : sequence of RowParameters
        Numeric (:func:`~dhdyn.model.parameters.numeric_parameters`) or symbolic.
    q_joint, qd_joint, qdd_joint : sequence of scalars, one per row
        Joint values, rates and accelerations (scalars, arrays of shape (N,), or expressions).
    omega0, omegadot0, pdd0 : vector, shape (3,) or (N, 3)
        Motion of the base frame 0 in frame 0; ``pdd0`` includes -gravity.
    ops : NumpyOps or SympyOps

    Returns
    -------
    NewtonEulerTrace
    """
    n = model.n_joints
    modified = model.convention is Convention.MODIFIED
    kin = forward_recursion(
        model, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
    )
    omega, omegadot, pdd = kin.omega, kin.omegadot, kin.pdd
    R_all, r_all, axes = kin.R, kin.r, kin.axis
    pdd_com = [
        a + ops.cross(wd, row.com) + ops.cross(w, ops.cross(w, row.com))
        for w, wd, a, row in zip(omega, omegadot, pdd, params, strict=True)
    ]

    f, mu, tau = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        joint, row = model.joints[i], params[i]
        c = row.com
        f_children, mu_children = ops.zeros(), ops.zeros()
        moment_arm_children = ops.zeros()
        for k in model.children[i]:
            fk = ops.rotate(R_all[k], f[k])
            f_children = f_children + fk
            mu_children = mu_children + ops.rotate(R_all[k], mu[k])
            # Moment of child k's force about this link's reference point (see module text).
            arm = ops.rotate(R_all[k], r_all[k]) if modified else r_all[i]
            moment_arm_children = moment_arm_children + ops.cross(arm, fk)
        inertial_force = ops.scale(row.mass, pdd_com[i])
        f[i] = inertial_force + f_children
        Iw = ops.rotate(row.inertia, omega[i])
        s = c if modified else r_all[i] + c  # reference point -> centre of mass
        # eq. 7.112 with f_i = m pdd_C + sum R f_c: s x f_i - s x sum R f_c = s x m pdd_C
        mu[i] = (
            ops.rotate(row.inertia, omegadot[i])
            + ops.cross(omega[i], Iw)
            + mu_children
            + moment_arm_children
            + ops.cross(s, inertial_force)
        )
        if joint.type is JointType.REVOLUTE:
            tau[i] = ops.dot(axes[i], mu[i])
        elif joint.type is JointType.PRISMATIC:
            tau[i] = ops.dot(axes[i], f[i])
        else:
            tau[i] = 0 * ops.dot(axes[i], f[i])
    return NewtonEulerTrace(omega, omegadot, pdd, pdd_com, f, mu, tau, R_all, r_all)
