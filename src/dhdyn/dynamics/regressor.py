"""The dynamic regressor: tau = Y(q, qd, qdd) pi, linear in the standard parameters.

Each body (the link a DH row carries; a row may carry none, ``Joint.body``) has 10 standard
parameters in its row's own frame i
(:mod:`dhdyn.model.inertial`): pi_i = (m, m c_x, m c_y, m c_z, Ixx, Iyy, Izz, Ixy, Ixz, Iyz),
the inertia about origin i. With the velocities and accelerations of the forward recursion
(:func:`~dhdyn.dynamics.newton_euler.forward_recursion`, the same lines as Newton-Euler), the
wrench a body needs about origin i, in frame i, is linear in pi_i (Atkeson, An and Hollerbach
1986; Khalil and Dombre, section 9.3):

    f_i = m a_i + omegadot_i x (m c) + omega_i x (omega_i x (m c))
    n_i = I_O omegadot_i + omega_i x (I_O omega_i) + (m c) x a_i

(a_i the acceleration of origin i with -gravity, I_O the inertia about origin i).

Row i's torque is the projection of the wrench of every body k it moves, carried to the
row's joint (f_p = R_k f, n_p = R_k n + p_k x R_k f, about origin p in frame p) and projected
on the axis as Newton-Euler does (eq. 7.114: standard DH about origin i-1, z . (n + r_i x f);
modified DH about origin i, z . n; prismatic z . f). Written as a screw (v, w) with
tau = v . f + w . n, the projection is carried the other way, from the joint up to each body
(v_c = R^T (v + w x p), w_c = R^T w): one transfer per (row, body) pair instead of one per
column, and each of the body's 10 columns is then a few products (:func:`body_columns`).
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
from dhdyn.dynamics.inputs import GRAVITY_SYMBOLS, rate_symbols, symbolic_inputs
from dhdyn.dynamics.newton_euler import forward_recursion
from dhdyn.model.inertial import BODY_FIELDS, body_parameters
from dhdyn.model.parameters import NumericCoupling, numeric_parameters
from dhdyn.model.robot_model import Convention, RobotModel
from dhdyn.ops import NUMPY, SympyOps

N_BODY = len(BODY_FIELDS)


def body_rows(model: RobotModel) -> tuple[int, ...]:
    """Indices of the rows that carry a body (``Joint.body``), in row order: the bodies whose
    10 standard parameters are columns of the regressor."""
    return tuple(k for k, joint in enumerate(model.joints) if joint.body)


def body_parameter_names(model: RobotModel) -> tuple[str, ...]:
    """``<row>.<field>`` for the 10 standard parameters of every body, in row order."""
    return tuple(f"{model.joints[k].name}.{f}" for k in body_rows(model) for f in BODY_FIELDS)


def body_parameter_expressions(model: RobotModel) -> tuple[sp.Expr, ...]:
    """The standard parameters of every body as sympy expressions in the model's constants."""
    return tuple(e for k in body_rows(model) for e in body_parameters(model.joints[k]))


def parameter_names(model: RobotModel) -> tuple[str, ...]:
    """Names of the standard parameters, in the order of pi (see :mod:`dhdyn.model.inertial`);
    the drives' after the bodies' (:func:`dhdyn.dynamics.drives.drive_parameter_names`)."""
    return body_parameter_names(model) + drive_parameter_names(model)


def parameter_values(model: RobotModel) -> np.ndarray:
    """The robot file's value of every standard parameter, shape (p,)."""
    subs = model.constant_values
    exprs = body_parameter_expressions(model) + drive_parameter_expressions(model)
    return np.array([float(e.xreplace(subs)) for e in exprs])


def _joint_screw(model: RobotModel, kin, i: int, ops):
    """Row i's joint as a screw (v, w) in frame i about origin i: tau_i = v . f + w . n for a
    wrench (f, n) about origin i in frame i (eq. 7.114 with the moment taken on the axis)."""
    joint = model.joints[i]
    z = kin.axis[i]
    if not joint.type.kind.rotates:  # a slide: the force along the axis
        return z, None
    if model.convention is Convention.STANDARD:
        # about origin i-1, on the axis: z . (n + r_i x f) = (z x r_i) . f + z . n
        return ops.cross(z, kin.r[i]), z
    return None, z


def _screw_in_child(kin, c: int, v, w, ops):
    """A screw (v, w) of frame p (about origin p) in child frame c (about origin c): from
    f_p = R f_c, n_p = R n_c + p x R f_c, v_c = R^T (v + w x p), w_c = R^T w."""
    R, p = kin.R[c], kin.p[c]
    if w is not None:
        v = ops.cross(w, p) if v is None else v + ops.cross(w, p)
        w = ops.rotate_back(R, w)
    v = None if v is None else ops.rotate_back(R, v)
    return v, w


def body_columns(v, w, omega, omegadot, acc, ops):
    """v . f + w . n of a joint screw (v, w) and the body wrench of each standard parameter.

    With the wrench of pi = e_k (module text), per parameter:
    m: v . a; m c: the components of v x omegadot + (v x omega) x omega + a x w;
    an inertia entry E: w . E omegadot + (E omega) . u with u = w x omega.
    Returns 10 scalars (or 0 where structurally zero).
    """
    c = ops.component
    times = getattr(ops, "times", _plain_times)
    add = getattr(ops, "add", _plain_add)
    out = [0] * N_BODY
    g = None
    if v is not None:
        out[0] = ops.dot(v, acc)
        g = ops.cross(v, omegadot) + ops.cross(ops.cross(v, omega), omega)
    if w is not None:
        h = ops.cross(acc, w)
        g = h if g is None else g + h
        u = ops.cross(w, omega)
        wx, wy, wz = c(w, 0), c(w, 1), c(w, 2)
        ux, uy, uz = c(u, 0), c(u, 1), c(u, 2)
        ax, ay, az = c(omegadot, 0), c(omegadot, 1), c(omegadot, 2)
        ox, oy, oz = c(omega, 0), c(omega, 1), c(omega, 2)
        out[4] = add([times(wx, ax), times(ux, ox)])
        out[5] = add([times(wy, ay), times(uy, oy)])
        out[6] = add([times(wz, az), times(uz, oz)])
        out[7] = add([times(wx, ay), times(wy, ax), times(ux, oy), times(uy, ox)])
        out[8] = add([times(wx, az), times(wz, ax), times(ux, oz), times(uz, ox)])
        out[9] = add([times(wy, az), times(wz, ay), times(uy, oz), times(uz, oy)])
    if g is not None:
        out[1], out[2], out[3] = c(g, 0), c(g, 1), c(g, 2)
    return out


def _plain_times(a, b):
    return a * b


def _plain_add(terms):
    return sum(terms[1:], terms[0])


def regressor_rows(
    model: RobotModel, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
):
    """Y_rows: the torque of every DH row per standard parameter of every body.

    Arguments as for :func:`~dhdyn.dynamics.newton_euler.newton_euler` (the inertial entries of
    ``params`` are not read). Each row's joint screw is carried up to every body it moves
    (:func:`_screw_in_child`), where it meets the body's wrench columns (:func:`body_columns`):
    the same projection as carrying each of the 10 wrench columns down to the joint, with one
    transfer per (joint, body) pair instead of ten.

    Returns
    -------
    list of list
        ``Y[i][10 b + j]`` is row i's torque (force) per unit of parameter j of the b-th body
        (:func:`body_rows`: rows without a body have no columns): a scalar, an array of shape
        (N,) or an expression; the integer 0 where it is structurally zero (row i is not an
        ancestor of the body's row, or a fixed row).
    """
    kin = forward_recursion(
        model, params, q_joint, qd_joint, qdd_joint, omega0, omegadot0, pdd0, ops
    )
    n = model.n_joints
    column = {k: b for b, k in enumerate(body_rows(model))}
    Y = [[0] * (N_BODY * len(column)) for _ in range(n)]
    for i, joint in enumerate(model.joints):
        if not joint.type.kind.moves:
            continue
        # body i itself, then its descendants (rows after i whose ancestors include i)
        screws = {i: _joint_screw(model, kin, i, ops)}
        for k in range(i, n):
            if k != i:
                parent = model.joints[k].parent
                if parent not in screws:
                    continue
                screws[k] = _screw_in_child(kin, k, *screws[parent], ops)
            if k not in column:
                continue
            v, w = screws[k]
            b = column[k]
            Y[i][N_BODY * b : N_BODY * (b + 1)] = body_columns(
                v, w, kin.omega[k], kin.omegadot[k], kin.pdd[k], ops
            )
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
        """Y_rows, shape (N, joints, 10 bodies), for q, qd, qdd of shape (N, dof)."""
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
        out = np.zeros((n, self.model.n_joints, N_BODY * len(body_rows(self.model))))
        for i, row in enumerate(rows):
            for c, value in enumerate(row):
                if not (type(value) is int and value == 0):
                    out[:, i, c] = value
        return out

    def regressor(self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None):
        """Y = J^T Y_rows, shape (N, dof, 10 bodies + drive parameters)."""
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


def _sum_of(terms):
    return _sum([sp.sympify(t) for t in terms])


class SparseSympyOps(SympyOps):
    """The sympy ops with products by literal zeros and ones skipped.

    The regressor multiplies by unit vectors, unit inertia tensors and rotations with zero
    entries (alpha = pi/2) many times over; written out entry by entry, that costs nothing,
    while sympy's matrix products and 0 * x each query the assumptions of large expressions.
    """

    name = "sympy-sparse"
    times = staticmethod(lambda a, b: _times(sp.sympify(a), sp.sympify(b)))
    add = staticmethod(_sum_of)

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
    Y : sympy.Matrix, shape (dof, 10 bodies + drive parameters)
    Y_rows : sympy.Matrix, shape (joints, 10 bodies)
    """
    substitute = constants == "numeric"
    g_in = sp.Matrix(GRAVITY_SYMBOLS) if gravity == "symbolic" else True
    qd, qdd = rate_symbols(model)
    *inputs, _ = symbolic_inputs(model, qd, qdd, gravity=g_in, substitute=substitute)
    rows = regressor_rows(model, *inputs, SPARSE_SYMPY)
    rows = [[sp.sympify(e) for e in row] for row in rows]
    J = model.coupling.J.xreplace(model.constant_values) if substitute else model.coupling.J
    # Y = J^T Y_rows, entry by entry: J is mostly zeros and ones
    n_cols = len(rows[0]) if rows else 0
    Y = sp.Matrix(
        model.dof,
        n_cols,
        lambda j, c: _sum([_times(J[i, j], rows[i][c]) for i in range(len(rows))]),
    )
    drive_columns = symbolic_drive_regressor(model, model.q, qd, qdd, substitute)
    if drive_columns is not None:
        Y = Y.row_join(drive_columns)
    return Y, sp.Matrix(len(rows), n_cols, lambda i, c: rows[i][c])
