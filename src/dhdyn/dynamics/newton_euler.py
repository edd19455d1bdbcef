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

Two backward passes share the forward recursion:

- :func:`rnea`, the barycentric form, is the one every path computes torques with: the NumPy
  path (:class:`~dhdyn.dynamics.numeric.NumericDynamics`), its dual-number derivatives
  (:mod:`dhdyn.dynamics.derivatives`), and the straight-line programs behind the generated
  code, the compiled build and ``robot.symbolic()`` (:mod:`dhdyn.dynamics.straightline`).
  Each link's inertia is taken about a point Q on its joint axis (:class:`BodyParameters`,
  built once per model: :func:`numeric_bodies`, or bound into a program by
  :func:`dhdyn.dynamics.program_setup.body_parameters`), so no centre-of-mass acceleration
  and no moment arm to the centre of mass is computed per call.
- :func:`newton_euler`, the centre-of-mass form above (eqs. 7.111-7.112), keeps every
  intermediate of the notes (:class:`NewtonEulerTrace`) for the worked solution of the
  derivation report (:mod:`dhdyn.report.derivation`); ``tests/dynamics/test_newton_euler.py``
  checks the two forms against each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dhdyn.kinematics.dh import joint_axis, row_origin_in_own_frame, row_transform
from dhdyn.model.inertial import parameters_from_inertial
from dhdyn.model.robot_model import Convention, RobotModel
from dhdyn.ops import NUMPY, Ops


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
    ``pdd`` is the acceleration of origin i, gravity included as a base acceleration;
    ``pdd_parent`` that of the parent's origin in frame i (R^T pdd_p) for standard DH, where
    the recursion forms it (None for modified DH).
    """

    omega: list
    omegadot: list
    pdd: list
    R: list
    p: list
    r: list
    axis: list
    pdd_parent: list


def forward_recursion(
    model: RobotModel, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
) -> Kinematics:
    """Velocities and accelerations of every row's frame, base to tip (eqs. 7.107-7.109).

    Arguments as for :func:`newton_euler`; the inertial parameters of ``params`` are not read.
    Shared by the Newton-Euler pass and the regressor (:mod:`dhdyn.dynamics.regressor`).
    """
    n = model.n_joints
    modified = model.convention is Convention.MODIFIED
    omega, omegadot, pdd, pdd_parent = [None] * n, [None] * n, [None] * n, [None] * n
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
        if joint.type.kind.rotates:  # the joint turns the link about z
            w = w_in + ops.scale(qd_joint[i], z)
            wd = (
                ops.rotate_back(R, wd_p)
                + ops.scale(qdd_joint[i], z)
                + ops.scale(qd_joint[i], ops.cross(w_in, z))
            )
        else:
            w, wd = w_in, ops.rotate_back(R, wd_p)
        # spin(wd, w, r) = wd x r + w x (w x r)
        if modified:  # origin p -> origin i, in frame p: carried by the parent link
            a = ops.rotate_back(R, a_p + ops.spin(wd_p, w_p, p))
        else:  # origin p -> origin i, in frame i: carried by link i
            pdd_parent[i] = ops.rotate_back(R, a_p)
            a = pdd_parent[i] + ops.spin(wd, w, r_i)
        if joint.type.kind.slides:  # the joint moves the link along z
            a = a + ops.scale(qdd_joint[i], z) + ops.scale(2 * qd_joint[i], ops.cross(w, z))
        omega[i], omegadot[i], pdd[i] = w, wd, a
        R_all[i], p_all[i], r_all[i], axes[i] = R, p, r_i, z
    return Kinematics(omega, omegadot, pdd, R_all, p_all, r_all, axes, pdd_parent)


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
        if joint.type.kind.rotates:
            tau[i] = ops.dot(axes[i], mu[i])
        elif joint.type.kind.slides:
            tau[i] = ops.dot(axes[i], f[i])
        else:
            tau[i] = 0 * ops.dot(axes[i], f[i])
    return NewtonEulerTrace(omega, omegadot, pdd, pdd_com, f, mu, tau, R_all, r_all)


@dataclass(frozen=True)
class BodyParameters:
    """The inertia of one row's link about its reference point Q, in its own frame i.

    Q is origin i-1 (on the joint axis) for a revolute or fixed row of standard DH, whose
    vector r_i from origin i-1 to origin i is constant in frame i; else origin i (on the joint
    axis of a modified-DH row; a prismatic row of standard DH projects the force, for which
    any point does).

    Attributes
    ----------
    mass : scalar
        m (a float, or a sympy expression / program temporary).
    first_moment : vector, shape (3,)
        m (c - Q), c the centre of mass.
    inertia : rotation-shaped, shape (3, 3)
        The (symmetric) rotational inertia about Q.
    at_parent_origin : bool
        Whether Q is origin i-1.
    """

    mass: Any
    first_moment: Any
    inertia: Any
    at_parent_origin: bool


def reference_at_parent_origin(model: RobotModel, joint) -> bool:
    """Whether a row's reference point Q is origin i-1 (:class:`BodyParameters`)."""
    return model.convention is Convention.STANDARD and not joint.type.kind.slides


def parameters_about_reference(model: RobotModel, params, ops: Ops, zero=0) -> list[tuple]:
    """Per row: (whether Q is origin i-1, the 10 standard parameters of its link about Q).

    The parameters are those of :func:`dhdyn.model.inertial.parameters_from_inertial`
    (m, m (c - Q), the inertia about Q: xx, yy, zz, xy, xz, yz), from a row's mass, centre of
    mass and inertia about it in ``params`` (numbers, or sympy expressions with ``ops`` the
    sympy table). ``zero`` is the joint value at which r_i is read (it does not depend on the
    joint value where Q is origin i-1).
    """
    out = []
    for joint, row in zip(model.joints, params, strict=True):
        at_parent = reference_at_parent_origin(model, joint)
        s = row.com
        if at_parent:  # the centre of mass seen from origin i-1: r_i + c
            R, p = row_transform(row, zero, model.convention, ops)
            s = row.com + row_origin_in_own_frame(row, zero, R, p, model.convention, ops)
        Ic = row.inertia
        pi = parameters_from_inertial(
            row.mass, tuple(s), (Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2])
        )
        out.append((at_parent, tuple(pi)))
    return out


def inertia_entries_matrix(xx, yy, zz, xy, xz, yz) -> np.ndarray:
    """The symmetric 3x3 array of six inertia entries."""
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)


def numeric_bodies(model: RobotModel, params) -> list[tuple]:
    """Per row: (its numeric parameters, its :class:`BodyParameters` of floats and arrays).

    Parameters
    ----------
    model : RobotModel
    params : sequence of RowParameters
        Numbers (:func:`~dhdyn.model.parameters.numeric_parameters`).

    Returns
    -------
    list of (RowParameters, BodyParameters)
        ``mass`` a float, ``first_moment`` shape (3,), ``inertia`` shape (3, 3): what
        :func:`rnea` takes with the NumPy ops (and the dual-number ops of
        :mod:`dhdyn.dynamics.derivatives`). Computed once per model.
    """
    out = []
    about = parameters_about_reference(model, params, NUMPY, 0.0)
    for row, (at_parent, pi) in zip(params, about, strict=True):
        m, hx, hy, hz, *inertia = (float(v) for v in pi)
        body = BodyParameters(
            m, np.array([hx, hy, hz]), inertia_entries_matrix(*inertia), at_parent
        )
        out.append((row, body))
    return out


def rnea(model: RobotModel, bodies, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops):
    """Joint torques of one recursive Newton-Euler pass in barycentric form.

    The forward recursion is :func:`forward_recursion`; the backward one is that of
    :func:`newton_euler` (and checked against it) with each link's inertia about a point Q of
    its own frame (:class:`BodyParameters`): force f = m a_Q + omegadot x h + omega x
    (omega x h) and moment about Q n = I_Q omegadot + omega x (I_Q omega) + h x a_Q, plus the
    children's wrenches carried to Q. With Q on the joint axis, tau_i = z_i . n_i: no
    centre-of-mass acceleration and no moment arm is computed per call.

    Parameters
    ----------
    model : RobotModel
    bodies : sequence of (RowParameters, BodyParameters)
        One per row: :func:`numeric_bodies`, or
        :func:`dhdyn.dynamics.program_setup.body_parameters` (bound into a program).
    q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
        As for :func:`newton_euler`; ``ops`` any table of :class:`dhdyn.ops.Ops`.

    Returns
    -------
    list
        One torque (force) per row: a scalar of ``ops`` (shape (N,) batched), the integer 0
        for a fixed row.
    """
    n = model.n_joints
    rows = [row for row, _ in bodies]
    kin = forward_recursion(model, rows, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops)
    # a_Q: origin i-1 (fixed in the parent link) or origin i
    acc_q = [
        kin.pdd_parent[i] if body.at_parent_origin else kin.pdd[i]
        for i, (_, body) in enumerate(bodies)
    ]
    f, mu, tau = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        joint = model.joints[i]
        _, body = bodies[i]
        w, wd, a_q = kin.omega[i], kin.omegadot[i], acc_q[i]
        h, inertia = body.first_moment, body.inertia
        force = ops.scale(body.mass, a_q) + ops.spin(wd, w, h)
        moment = ops.rotate(inertia, wd) + ops.gyroscopic(inertia, w) + ops.cross(h, a_q)
        for k in model.children[i]:
            fk = ops.rotate(kin.R[k], f[k])
            force = force + fk
            moment = moment + ops.rotate(kin.R[k], mu[k])
            # arm from Q_i to Q_k, in frame i (origin i-1 is at -r_i from origin i)
            arm = None if bodies[k][1].at_parent_origin else kin.p[k]
            if body.at_parent_origin:
                arm = kin.r[i] if arm is None else arm + kin.r[i]
            if arm is not None:
                moment = moment + ops.cross(arm, fk)
        f[i], mu[i] = force, moment
        if joint.type.kind.rotates:  # the moment about the axis
            tau[i] = ops.dot(kin.axis[i], moment)
        elif joint.type.kind.slides:  # the force along it
            tau[i] = ops.dot(kin.axis[i], force)
        else:
            tau[i] = 0
    return tau
