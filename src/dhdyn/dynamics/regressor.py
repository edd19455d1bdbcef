"""The dynamic regressor: tau = Y(q, qd, qdd) pi, linear in the standard parameters.

Each body (the link a DH row carries) has 10 standard parameters in its row's own frame i
(:mod:`dhdyn.model.inertial`): pi_i = (m, m c_x, m c_y, m c_z, Ixx, Iyy, Izz, Ixy, Ixz, Iyz),
the inertia about origin i. With the velocities and accelerations of the forward recursion
(:func:`~dhdyn.dynamics.newton_euler.forward_recursion`, the same lines as Newton-Euler), the
wrench a body needs about origin i, in frame i, is linear in pi_i (Atkeson, An and Hollerbach
1986; Khalil and Dombre, section 9.3):

    f_i = m a_i + omegadot_i x (m c) + omega_i x (omega_i x (m c))
    n_i = I_O omegadot_i + omega_i x (I_O omega_i) + (m c) x a_i

(a_i the acceleration of origin i with -gravity, I_O the inertia about origin i). Column by
column of pi_i, that wrench is carried down to every ancestor row, which is linear too:

    f_p = R_i f,    n_p = R_i n + p_i x (R_i f)      (about origin p, in frame p)

and projected on each row's joint axis as Newton-Euler does (eq. 7.114): for standard DH about
origin i-1, z . (n + r_i x f); for modified DH about origin i, z . n; a prismatic row z . f.
That gives Y_rows (joints x p); the generalized forces are Y = J^T Y_rows, J the coupling
Jacobian dq_joint/dq.

The recursion runs on NumPy arrays (batches) and on sympy expressions through the ops table.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from dhdyn.dynamics.drives import (
    NumericDrives,
    drive_parameter_expressions,
    drive_parameter_names,
    drive_regressor,
    symbolic_drive_regressor,
)
from dhdyn.dynamics.newton_euler import forward_recursion
from dhdyn.model.inertial import BODY_FIELDS, body_parameters
from dhdyn.model.parameters import NumericCoupling, numeric_parameters
from dhdyn.model.robot_model import Convention, JointType, RobotModel
from dhdyn.ops import NUMPY, SympyOps

N_BODY = len(BODY_FIELDS)

# Unit inertia tensors of Ixx, Iyy, Izz, Ixy, Ixz, Iyz (tensor entries, symmetric).
_UNIT_INERTIA = (
    ((1, 0, 0), (0, 0, 0), (0, 0, 0)),
    ((0, 0, 0), (0, 1, 0), (0, 0, 0)),
    ((0, 0, 0), (0, 0, 0), (0, 0, 1)),
    ((0, 1, 0), (1, 0, 0), (0, 0, 0)),
    ((0, 0, 1), (0, 0, 0), (1, 0, 0)),
    ((0, 0, 0), (0, 0, 1), (0, 1, 0)),
)


def body_parameter_names(model: RobotModel) -> tuple[str, ...]:
    """``<row>.<field>`` for the 10 standard parameters of every row, in row order."""
    return tuple(f"{joint.name}.{f}" for joint in model.joints for f in BODY_FIELDS)


def body_parameter_expressions(model: RobotModel) -> tuple[sp.Expr, ...]:
    """The standard parameters of every row as sympy expressions in the model's constants."""
    return tuple(e for joint in model.joints for e in body_parameters(joint))


def parameter_names(model: RobotModel) -> tuple[str, ...]:
    """Names of the standard parameters, in the order of pi (see :mod:`dhdyn.model.inertial`);
    the drives' after the bodies' (:func:`dhdyn.dynamics.drives.drive_parameter_names`)."""
    return body_parameter_names(model) + drive_parameter_names(model)


def parameter_values(model: RobotModel) -> np.ndarray:
    """The robot file's value of every standard parameter, shape (p,)."""
    subs = model.constant_values
    exprs = body_parameter_expressions(model) + drive_parameter_expressions(model)
    return np.array([float(e.xreplace(subs)) for e in exprs])


def body_wrench_columns(omega, omegadot, acc, ops):
    """The wrench (f, n) about a body's origin, in its frame, per standard parameter.

    Parameters
    ----------
    omega, omegadot, acc : vector
        Angular velocity and acceleration of the frame and the acceleration of its origin
        (gravity included), in that frame.
    ops : NumpyOps or SympyOps

    Returns
    -------
    list of 10 (f, n)
        Column k is the wrench of pi = e_k; ``None`` marks a part that is zero.
    """
    columns = [(acc, None)]
    for k in range(3):
        e = ops.vector(*(1 if j == k else 0 for j in range(3)))
        f = ops.cross(omegadot, e) + ops.cross(omega, ops.cross(omega, e))
        columns.append((f, ops.cross(e, acc)))
    for unit in _UNIT_INERTIA:
        E = ops.matrix(unit)
        columns.append((None, ops.rotate(E, omegadot) + ops.cross(omega, ops.rotate(E, omega))))
    return columns


def regressor_rows(
    model: RobotModel, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
):
    """Y_rows: the torque of every DH row per standard parameter of every body.

    Arguments as for :func:`~dhdyn.dynamics.newton_euler.newton_euler` (the inertial entries of
    ``params`` are not read).

    Returns
    -------
    list of list
        ``Y[i][10 k + j]`` is row i's torque (force) per unit of parameter j of body k: a scalar,
        an array of shape (N,) or an expression; the integer 0 where it is structurally zero
        (row i is not an ancestor of k, or a fixed row).
    """
    kin = forward_recursion(
        model, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
    )
    n = model.n_joints
    standard = model.convention is Convention.STANDARD
    Y = [[0] * (N_BODY * n) for _ in range(n)]

    def project(i, f, moment):
        joint = model.joints[i]
        if joint.type is JointType.PRISMATIC:
            return 0 if f is None else ops.dot(kin.axis[i], f)
        if joint.type is JointType.FIXED:
            return 0
        if standard and f is not None:  # moment about origin i-1, on the joint axis
            arm = ops.cross(kin.r[i], f)
            moment = arm if moment is None else moment + arm
        return 0 if moment is None else ops.dot(kin.axis[i], moment)

    for k in range(n):
        columns = body_wrench_columns(kin.omega[k], kin.omegadot[k], kin.pdd[k], ops)
        for j, (f, moment) in enumerate(columns):
            i = k
            while True:
                Y[i][N_BODY * k + j] = project(i, f, moment)
                parent = model.joints[i].parent
                if parent < 0:
                    break
                # about origin i in frame i -> about origin p in frame p
                R, p = kin.R[i], kin.p[i]
                f = None if f is None else ops.rotate(R, f)
                moment = None if moment is None else ops.rotate(R, moment)
                if f is not None:
                    arm = ops.cross(p, f)
                    moment = arm if moment is None else moment + arm
                i = parent
    return Y


class NumericRegressor:
    """Batched numeric regressor of one model (its constants substituted)."""

    def __init__(self, model: RobotModel):
        self.model = model
        self.params = numeric_parameters(model)
        self.coupling = NumericCoupling(model)
        self.gravity = np.asarray(model.gravity, dtype=float)
        self.drives = NumericDrives(model) if model.drives is not None else None

    def joint_regressor(self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None):
        """Y_rows, shape (N, joints, 10 joints), for q, qd, qdd of shape (N, dof)."""
        n = q.shape[0]
        qj = self.coupling.values(q)
        qdj = self.coupling.rates(q, qd)
        qddj = self.coupling.accelerations(q, qd, qdd)
        zeros = np.zeros(3)
        omega0 = zeros if omega0 is None else omega0
        omegadot0 = zeros if omegadot0 is None else omegadot0
        pdd0 = (zeros if pdd0 is None else pdd0) - self.gravity
        cols = range(self.model.n_joints)
        rows = regressor_rows(
            self.model,
            self.params,
            [qj[:, i] for i in cols],
            [qdj[:, i] for i in cols],
            [qddj[:, i] for i in cols],
            np.broadcast_to(omega0, (n, 3)),
            np.broadcast_to(omegadot0, (n, 3)),
            np.broadcast_to(pdd0, (n, 3)),
            NUMPY,
        )
        out = np.zeros((n, self.model.n_joints, N_BODY * self.model.n_joints))
        for i, row in enumerate(rows):
            for c, value in enumerate(row):
                if not (type(value) is int and value == 0):
                    out[:, i, c] = value
        return out

    def regressor(self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None):
        """Y = J^T Y_rows, shape (N, dof, 10 joints)."""
        Yj = self.joint_regressor(q, qd, qdd, omega0, omegadot0, pdd0)
        J = self.coupling.jacobian(q)
        if J.ndim == 2:
            Y = np.einsum("ij,nip->njp", J, Yj)
        else:
            Y = np.einsum("nij,nip->njp", J, Yj)
        if self.drives is not None:
            Y = np.concatenate([Y, drive_regressor(self.drives, self.model, q, qd, qdd)], axis=-1)
        return Y


def _times(a, b):
    """a * b, with the product skipped when either is a literal 0 (sympy's 0 * x asks whether x
    is finite, a walk over the whole expression) or 1."""
    if a.is_Number:
        return sp.S.Zero if a.is_zero else (b if a == 1 else a * b)
    if b.is_Number:
        return sp.S.Zero if b.is_zero else (a if b == 1 else a * b)
    return a * b


def _sum(terms):
    terms = [t for t in terms if not (t.is_Number and t.is_zero)]
    return sp.Add(*terms) if terms else sp.S.Zero


class SparseSympyOps(SympyOps):
    """The sympy ops with products by literal zeros and ones skipped.

    The regressor multiplies by unit vectors, unit inertia tensors and rotations with zero
    entries (alpha = pi/2) many times over; written out entry by entry, that costs nothing,
    while sympy's matrix products and 0 * x each query the assumptions of large expressions.
    """

    name = "sympy-sparse"

    @staticmethod
    def scale(s, v):
        s = sp.sympify(s)
        return sp.Matrix([_times(s, x) for x in v])

    @staticmethod
    def cross(a, b):
        return sp.Matrix(
            [
                _sum([_times(a[1], b[2]), -_times(a[2], b[1])]),
                _sum([_times(a[2], b[0]), -_times(a[0], b[2])]),
                _sum([_times(a[0], b[1]), -_times(a[1], b[0])]),
            ]
        )

    @staticmethod
    def dot(a, b):
        return _sum([_times(a[k], b[k]) for k in range(3)])

    @staticmethod
    def rotate(R, v):
        return sp.Matrix([_sum([_times(R[i, k], v[k]) for k in range(3)]) for i in range(3)])

    @staticmethod
    def rotate_back(R, v):
        return sp.Matrix([_sum([_times(R[k, i], v[k]) for k in range(3)]) for i in range(3)])


SPARSE_SYMPY = SparseSympyOps()


def symbolic_regressor(
    model: RobotModel, constants: str = "symbolic", gravity: str = "numeric"
) -> tuple[sp.Matrix, sp.Matrix]:
    """Y and Y_rows as sympy matrices, in the symbols of
    :func:`~dhdyn.dynamics.symbolic.rate_symbols`.

    Parameters
    ----------
    model : RobotModel
    constants : {"symbolic", "numeric"}
        Keep the constants (the geometry: Y holds no inertial parameter) as symbols, or
        substitute their values.
    gravity : {"numeric", "symbolic"}
        The model's gravity or the symbols ``gravity_x, gravity_y, gravity_z``.

    Returns
    -------
    Y : sympy.Matrix, shape (dof, 10 joints + drive parameters)
    Y_rows : sympy.Matrix, shape (joints, 10 joints)
    """
    from dhdyn.dynamics.symbolic import GRAVITY_SYMBOLS, rate_symbols, symbolic_inputs

    substitute = constants == "numeric"
    g_in = sp.Matrix(GRAVITY_SYMBOLS) if gravity == "symbolic" else True
    qd, qdd = rate_symbols(model)
    *inputs, _ = symbolic_inputs(model, qd, qdd, gravity=g_in, substitute=substitute)
    rows = regressor_rows(model, *inputs, SPARSE_SYMPY)
    rows = [[sp.sympify(e) for e in row] for row in rows]
    J = model.coupling.J.xreplace(model.constant_values) if substitute else model.coupling.J
    # Y = J^T Y_rows, entry by entry: J is mostly zeros and ones
    Y = sp.Matrix(
        [
            [
                _sum([_times(J[i, j], rows[i][c]) for i in range(len(rows))])
                for c in range(len(rows[0]))
            ]
            for j in range(model.dof)
        ]
    )
    drive_columns = symbolic_drive_regressor(model, model.q, qd, qdd, substitute)
    if drive_columns is not None:
        Y = Y.row_join(drive_columns)
    return Y, sp.Matrix(rows)
