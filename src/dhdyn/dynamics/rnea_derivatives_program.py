"""d tau / dq, d tau / dqd and B as a straight-line program of the analytical recursion.

Carpentier and Mansard, "Analytical Derivatives of Rigid Body Dynamics Algorithms" (RSS 2018),
Algorithm 1, as Pinocchio's ``computeRNEADerivatives``: every quantity in frame 0 and at its
origin, in Plücker coordinates (a motion is (w, v), angular velocity and the velocity of the
point at origin 0; a force (n, f), the moment about origin 0 and the force). Row j's joint
motion S_j is (z, o x z) for a revolute joint about axis z through point o, (0, z) for a
prismatic one; body k's inertia Y_k is (m, h, I): mass, first moment and rotational inertia
about origin 0.

Forward, base to tip: v_k = v_p + S_k qd_k, a_k = a_p + S_k qdd_k + (v_k x S_k) qd_k (v_0 = 0
and a_0 = (0, -g): a fixed base, as in tau's program), the body's wrench f_k = Y_k a_k + v_k
x* Y_k v_k. Moving q_j moves the subtree of j rigidly by S_j: every quantity fixed in it
turns with it, and S_i . F_i is unchanged for i in the subtree; what does not turn is the
parent's motion v_p, a_p. The response to that is, with dV_j = v_p x S_j and
c_j = a_p x S_j + v_p x dV_j,

    d f_k / d q_j = Y_k c_j + BY_k dV_j,    d f_k / d qd_j = BY_k S_j + 2 Y_k dV_j   (k >= j)

where BY_k x = v_k x* Y_k x - Y_k (v_k x x) + x x* Y_k v_k (Pinocchio's ``doYcrb``) reads only
x's angular part w: BY_k x = (A_k w, 2 w x P_k), A_k = [W]I - I[W] - [I W] - 2 [h][V] for
v_k = (W, V), P_k the body's linear momentum. These are linear in the body, so the subtree's
sums (composite Yc_i, Ac_i, Pc_i and the wrench F_i) carry them. With u_i = Yc_i S_i and
w_i = Ac_i^T S_i.w + 2 Pc_i x S_i.v (so that S_i . BYc_i x = w_i . x.w), each entry is one
or two dot products:

    i in the subtree of j:  d tau_i / d q_j  = u_i . c_j + w_i . dV_j.w
                            d tau_i / d qd_j = w_i . S_j.w + 2 u_i . dV_j
    i an ancestor of j:     d tau_i / d q_j  = S_i . (S_j x* F_j + Yc_j c_j + BYc_j dV_j)
                            d tau_i / d qd_j = S_i . (BYc_j S_j + 2 Yc_j dV_j)

and zero elsewhere; d tau_i / d qdd_j = u_i . S_j is the joints' mass matrix. Fixed rows are
bodies without a column. The coupling tau = J(q)^T tau_joint(q_joint(q), J qd, J qdd + Jdot
qd) is applied by the chain rule, its own derivatives taken by sympy on its small expressions;
so are the drive terms of ``[drives]``, ``[transmission]`` and ``[springs]`` (per coordinate:
rotor inertia, friction, springs; the derivative of sign is 0 away from 0, as in
:mod:`dhdyn.dynamics.program_derivatives`).

The d / d qd entries alone give the Coriolis matrix of the Christoffel symbols
(:func:`coriolis_from_derivatives`): phi = C qd is quadratic in qd with symbols symmetric in
their last two indices, so C = (1/2) d phi / d qd of the rigid bodies, qdd and gravity out
(they do not enter d tau / d qd), and that is linear in qd: the pass runs at the rates qd / 2.
It records S, dV, v, Y, P, A, the composites Yc, Pc, Ac and u, w, psi, not a, f, F, c or
d / dq; a coupling that is not affine adds M d (Jdot qd) / d qd in the chain rule.

The model has no part this path does not handle (DH rows of both conventions, revolute,
prismatic and fixed rows, trees, couplings, drives);
:func:`dhdyn.dynamics.straightline.forward_mode_derivatives`, the forward-mode tangents of
tau's program, stays as the reference it is tested against (and the per-coordinate tangents
of :func:`dhdyn.dynamics.straightline.coriolis_program` for C). The program grows as the
number of ancestor pairs (dof^2 / 2 entries of a few products each) plus some 400 to 650
operations per row (benchmarks/DERIVATIVES.md), where the forward-mode tangents grow as dof
times tau's program; C's, about 400 per row and 15 to 20 per entry.
Each entry of a spatial vector is one temporary, a sum of products of earlier ones (not one
temporary per operation): a generated function's statements, which decide whether the C
backend gives it a SIMD block kernel, stay few.
"""

from __future__ import annotations

import sympy as sp
from sympy.core.parameters import distribute

from dhdyn.dynamics import recording
from dhdyn.dynamics.drives import symbolic_drive_terms
from dhdyn.dynamics.program import Program
from dhdyn.dynamics.program_derivatives import expression_derivative
from dhdyn.dynamics.program_setup import (
    Setup,
    body_parameters,
    is_identity,
    joint_coupling,
    report,
    setup_for,
    timed,
)
from dhdyn.dynamics.recording import ZERO, Mat, RecordingOps, Vec
from dhdyn.kinematics.dh import row_transform
from dhdyn.model.robot_model import Convention, RobotModel

__all__ = ["coriolis_from_derivatives", "derivative_programs", "rnea_derivatives_program"]


def _dot(a, b):
    """sum a_k b_k, by the recording's canonical sums and products
    (:func:`dhdyn.dynamics.recording._add`; they are sympy's)."""
    return recording._add(*(recording._mul(x, y) for x, y in zip(a, b, strict=True)))


def _cross(a, b) -> tuple:
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (_dot((a1, -a2), (b2, b1)), _dot((a2, -a0), (b0, b2)), _dot((a0, -a1), (b1, b0)))


def _plus(*vectors) -> tuple:
    return tuple(recording._add(*parts) for parts in zip(*vectors, strict=True))


class _Spatial:
    """Spatial algebra on pairs (angular, linear) of 3-tuples. The operations return their
    entries unnamed (sums of products of named entries); :meth:`named` names a result, one
    temporary per entry: an expression of a few operations is one statement of the
    generated code, not one per operation."""

    def __init__(self, program: Program):
        self.bind = program.bind

    def named(self, a):
        return (Vec(self.bind(e) for e in a[0]), Vec(self.bind(e) for e in a[1]))

    @staticmethod
    def add(*terms):
        return (_plus(*(t[0] for t in terms)), _plus(*(t[1] for t in terms)))

    @staticmethod
    def scale(s, a):
        return (tuple(s * e for e in a[0]), tuple(s * e for e in a[1]))

    @staticmethod
    def cross(a, b):
        """Motion x motion: (a.w x b.w, a.w x b.v + a.v x b.w)."""
        return (_cross(a[0], b[0]), _plus(_cross(a[0], b[1]), _cross(a[1], b[0])))

    @staticmethod
    def cross_force(m, f):
        """Motion x* force: (m.w x f.n + m.v x f.f, m.w x f.f)."""
        return (_plus(_cross(m[0], f[0]), _cross(m[1], f[1])), _cross(m[0], f[1]))

    def pair(self, m, f):
        """The power of force f along motion m, named (zero parts dropped)."""
        return self.bind(self.power(m, f))

    @staticmethod
    def power(m, f):
        return _dot((*m[0], *m[1]), (*f[0], *f[1]))

    @staticmethod
    def inertia(Y, x, Iw=None):
        """Y x for Y = (m, h, I): (I x.w + h x x.v, m x.v - h x x.w); ``Iw``, when given, is
        I x.w already named."""
        m, h, inertia = Y
        w, v = x
        if Iw is None:
            Iw = tuple(sp.Add(*(inertia[r, k] * w[k] for k in range(3))) for r in range(3))
        return (_plus(Iw, _cross(h, v)), _plus(tuple(m * e for e in v), _cross(w, h)))


def _is_zero(v) -> bool:
    return all(e == 0 for e in v)


def _matmul(bind, A: Mat, B: Mat, transpose_b: bool = False) -> Mat:
    """A B (or A B^T), each entry named."""

    def b(k, j):
        return B[j, k] if transpose_b else B[k, j]

    return Mat(
        bind(sp.Add(*(A[i, k] * b(k, j) for k in range(3)))) for i in range(3) for j in range(3)
    )


def _skew(v) -> Mat:
    x, y, z = v
    return Mat((0, -z, y, z, 0, -x, -y, x, 0))


def _world_inertia(program, R: Mat, q_point, body):
    """(m, h, I) of a body about origin 0 in frame 0, from its inertia about Q (at
    ``q_point``) in its own frame (rotation ``R`` in frame 0)."""
    bind = program.bind
    ops = RecordingOps(program)
    m = body.mass
    h_q = ops.rotate(R, body.first_moment)
    RI = _matmul(bind, R, body.inertia)
    q = ops._vec(q_point)
    # about origin 0: I_O = R I_Q R^T + m (|q|^2 1 - q q^T) + 2 (q . h_Q) 1 - q h_Q^T - h_Q q^T
    # with h = h_Q + m q (about origin 0): m q q^T + q h_Q^T + h_Q q^T = q h^T + h_Q q^T and
    # m |q|^2 + 2 q . h_Q = q . h + q . h_Q
    h = ops._vec(_plus(h_q, tuple(m * e for e in q)))
    diagonal = 0
    if not _is_zero(q):
        diagonal = bind(sp.Add(*(a * (b + c) for a, b, c in zip(q, h, h_q, strict=True))))
    entries = []
    for a in range(3):
        for b in range(3):
            if b < a:  # symmetric
                entries.append(entries[3 * b + a])
                continue
            e = sp.Add(*(RI[a, k] * R[b, k] for k in range(3)))
            e = e - q[a] * h[b] - h_q[a] * q[b]
            entries.append(bind(e + diagonal if a == b else e))
    return m, h, Mat(entries)


def _gyro_matrix(bind, Y, v, momentum_angular_part):
    """A = [W]I - I[W] - [I W] - 2 [h][V] of a body moving with v = (W, V) (see module text):
    [h][V] = V h^T - (h . V) 1."""
    _, h, inertia = Y
    W, V = v
    IW = momentum_angular_part
    Wx = _skew(W)

    def wi(a, b):  # ([W] I)[a, b]
        return sp.Add(*(Wx[a, k] * inertia[k, b] for k in range(3)))

    skew_iw = _skew(IW)
    V2 = tuple(bind(2 * e) for e in V)  # 2 V, named: read nine times
    hv = bind(sp.Add(*(a * b for a, b in zip(h, V2, strict=True))))  # 2 (h . V)
    # [W]I - I[W] = [W]I + ([W]I)^T (I symmetric, [W] skew): symmetric, named once per pair
    symmetric = {}
    for a in range(3):
        for b in range(a, 3):
            symmetric[a, b] = symmetric[b, a] = bind(wi(a, b) + wi(b, a))
    entries = []
    for a in range(3):
        for b in range(3):
            e = symmetric[a, b] - skew_iw[a, b] - V2[a] * h[b]
            entries.append(bind(e + hv if a == b else e))
    return Mat(entries)


def _add_mat(bind, A: Mat, B: Mat) -> Mat:
    return Mat(bind(a + b) for a, b in zip(A.entries, B.entries, strict=True))


def _rotate(R: Mat, v) -> tuple:
    return tuple(_dot((R[r, 0], R[r, 1], R[r, 2]), v) for r in range(3))


def _number(value):
    """A number that is not rational (sin of a constant twist alpha, sqrt(2) / 2) as a Float
    of 20 digits, else ``value``: left as sin(0.31...), a constant angle stays a library
    call per use in a block kernel, and its products cannot fold with their neighbours'."""
    if isinstance(value, sp.Basic) and value.is_number and not value.is_Rational:
        return sp.Float(value.evalf(25), 20)
    return value


class _NumericOps(RecordingOps):
    """RecordingOps whose sin and cos of a number are that number (:func:`_number`)."""

    def _trig(self, f, x):
        return _number(f(x)) if x.is_number else super()._trig(f, x)


def _fold(expr):
    """``expr`` with its sin and cos of numbers evaluated (:func:`_number`)."""
    expr = sp.sympify(expr)
    if expr.is_number:
        return _number(expr)
    return expr.replace(lambda e: isinstance(e, (sp.sin, sp.cos)) and e.args[0].is_number, _number)


def _forward_pass(setup: Setup, program: Program, values, qd_joint, qdd_joint, base):
    """Base to tip, per row in frame 0: the joint motion S and dV = v_p x S (None for a fixed
    row), velocity v, acceleration a, inertia Y about origin 0, the body's wrench f, linear
    momentum P and the matrix A of BY (module text); ``base`` is (v_0, a_0). Without
    accelerations (``qdd_joint`` and a_0 None) the velocity part alone: a and f are None."""
    model = setup.model
    ops = _NumericOps(program) if setup.substitute else RecordingOps(program)
    sv = _Spatial(program)
    named = sv.named
    n = model.n_joints
    # with the constants substituted, their trig evaluated (:func:`_number`)
    bodies = body_parameters(model, program, setup.substitute, _fold if setup.substitute else None)
    standard = model.convention is Convention.STANDARD
    R0, o0, S, dV, v, a, Y, f, P, A = ([None] * n for _ in range(10))
    for i, (joint, (row, body)) in enumerate(zip(model.joints, bodies, strict=True)):
        R, p = row_transform(row, values[i], model.convention, ops)
        parent = joint.parent
        if parent >= 0:
            Rp, op = R0[parent], o0[parent]
            R0[i] = ops.compose(Rp, R)
            o0[i] = ops._vec(_plus(op, _rotate(Rp, ops._vec(p))))
            v_p, a_p = v[parent], a[parent]
        else:
            Rp, op = None, ZERO
            R0[i], o0[i] = R, ops._vec(p)
            v_p, a_p = base
        if joint.type.kind.moves:
            if standard:  # about z_{i-1} through origin i-1
                z = ops.column(Rp, 2) if Rp is not None else Vec((0, 0, 1))
                o = op
            else:  # about z_i through origin i
                z, o = ops.column(R0[i], 2), o0[i]
            z = ops._vec(z)
            S[i] = (z, ops._vec(_cross(o, z))) if joint.type.kind.rotates else (ZERO, z)
            v[i] = named(sv.add(v_p, sv.scale(qd_joint[i], S[i])))
            # v_i x S_i = v_p x S_i (S_i x S_i = 0): dV_i of the derivatives, named once
            dV[i] = named(sv.cross(v_p, S[i]))
            if qdd_joint is not None:
                acc = (a_p, sv.scale(qdd_joint[i], S[i]), sv.scale(qd_joint[i], dV[i]))
                a[i] = named(sv.add(*acc))
        else:
            v[i], a[i] = v_p, a_p
        Y[i] = _world_inertia(program, R0[i], op if body.at_parent_origin else o0[i], body)
        Iw = ops._vec(_rotate(Y[i][2], v[i][0]))  # read by the momentum and by A
        momentum = sv.inertia(Y[i], v[i], Iw)
        if qdd_joint is None:  # BY reads the linear momentum alone
            P[i] = ops._vec(momentum[1])
        else:
            momentum = named(momentum)
            P[i] = momentum[1]
            f[i] = named(sv.add(sv.inertia(Y[i], a[i]), sv.cross_force(v[i], momentum)))
        A[i] = _gyro_matrix(program.bind, Y[i], v[i], Iw)
    return S, dV, v, a, Y, f, P, A


def _composites(model, program: Program, Y, f, P, A):
    """Tip to base: each subtree's inertia Yc, wrench F (None without the bodies' wrenches
    f), momentum Pc and Ac (sums)."""
    ops = RecordingOps(program)
    sv = _Spatial(program)
    bind = program.bind
    Yc, F, Pc, Ac = list(Y), list(f), list(P), list(A)
    wrenches = f[0] is not None
    for i in reversed(range(model.n_joints)):
        parent = model.joints[i].parent
        if parent >= 0:
            m1, h1, I1 = Yc[parent]
            m2, h2, I2 = Yc[i]
            Yc[parent] = (bind(m1 + m2), ops._vec(_plus(h1, h2)), _add_mat(bind, I1, I2))
            if wrenches:
                F[parent] = sv.named(sv.add(F[parent], F[i]))
            Pc[parent] = ops._vec(_plus(Pc[parent], Pc[i]))
            Ac[parent] = _add_mat(bind, Ac[parent], Ac[i])
    return Yc, F, Pc, Ac


def _joint_derivatives(setup: Setup, program: Program, values, qd_joint, qdd_joint, gravity):
    """Per row (joints x joints lists, zero rows and columns for fixed rows): d tau_joint /
    d q_joint, d tau_joint / d qd_joint, the joints' mass matrix and tau_joint itself.
    Without accelerations (``qdd_joint`` and ``gravity`` None: tau_joint is then the
    velocity terms phi_joint) d tau_joint / d qd_joint and the mass matrix alone, the
    others None: the pass records no acceleration, wrench or d / d q_joint."""
    model = setup.model
    ops = RecordingOps(program)
    sv = _Spatial(program)
    named = sv.named
    n = model.n_joints
    full = qdd_joint is not None
    base = ((ZERO, ZERO), (ZERO, ops._vec(-Vec(gravity))) if full else None)  # v_0, a_0
    S, dVs, v, a, Y, f, P, A = _forward_pass(setup, program, values, qd_joint, qdd_joint, base)
    Yc, F, Pc, Ac = _composites(model, program, Y, f, P, A)

    Pc2 = [ops._vec(2 * e for e in p) for p in Pc]  # 2 Pc_i, named: read by each BYc_i

    def by(i, x):  # BYc_i x, unnamed
        return (_rotate(Ac[i], x[0]), _cross(x[0], Pc2[i]))

    zero = sp.Integer(0)
    Dq, Dqd, M = ([[zero] * n for _ in range(n)] for _ in range(3))
    tau = [zero] * n
    moving = [i for i in range(n) if S[i] is not None]
    u, w = [None] * n, [None] * n
    for i in moving:
        u[i] = named(sv.inertia(Yc[i], S[i]))
        Ac_t = Mat(Ac[i][c, r] for r in range(3) for c in range(3))
        twice = _cross(Pc2[i], S[i][1])
        w[i] = ops._vec(_plus(_rotate(Ac_t, S[i][0]), twice))
        if full:
            tau[i] = sv.pair(S[i], F[i])
    ancestors = [[] for _ in range(n)]
    for i, joint in enumerate(model.joints):
        if joint.parent >= 0:
            ancestors[i] = [joint.parent, *ancestors[joint.parent]]
    for j in moving:
        parent = model.joints[j].parent
        v_p, a_p = (v[parent], a[parent]) if parent >= 0 else base
        dV = dVs[j]
        dV2 = named(sv.scale(2, dV))
        if full:
            c = named(sv.add(sv.cross(a_p, S[j]), sv.cross(v_p, dV)))
        for i in (i for i in moving if i == j or j in ancestors[i]):  # the subtree of j
            # unnamed: an entry is read once, by the output (or the coupling's products)
            w_s = _dot(w[i], S[j][0])
            if full:
                w_dv = _dot(w[i], dV[0])
                Dq[i][j] = sv.power(c, u[i]) + w_dv
            Dqd[i][j] = w_s + sv.power(dV2, u[i])
            M[i][j] = M[j][i] = sv.pair(S[j], u[i])  # named: read twice
        above = [i for i in ancestors[j] if S[i] is not None]
        if above:
            if full:
                phi = named(sv.add(sv.cross_force(S[j], F[j]), sv.inertia(Yc[j], c), by(j, dV)))
            psi = named(sv.add(by(j, S[j]), sv.inertia(Yc[j], dV2)))
            for i in above:
                if full:
                    Dq[i][j] = sv.power(S[i], phi)
                Dqd[i][j] = sv.power(S[i], psi)
    return (Dq, Dqd, M, tau) if full else (None, Dqd, M, None)


def _product(bind, A, B) -> list[list]:
    """A B of lists of lists, zero entries skipped, each entry named."""
    rows, inner, cols = len(A), len(B), len(B[0]) if B else 0

    def entry(i, j):
        return sp.Add(*(A[i][k] * B[k][j] for k in range(inner) if A[i][k] != 0 != B[k][j]))

    return [[bind(entry(i, j)) for j in range(cols)] for i in range(rows)]


def _transpose(A) -> list[list]:
    return [list(col) for col in zip(*A, strict=True)]


def rnea_derivatives_program(
    setup: Setup,
) -> tuple[Program, list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """d tau / dq, d tau / dqd and d tau / dqdd = B of one model, by the analytical recursion
    (module text).

    Parameters
    ----------
    setup : Setup
        The model, its constants mode, gravity and rate symbols
        (:func:`dhdyn.dynamics.straightline.setup_for`).

    Returns
    -------
    program : Program
    dtau_dq, dtau_dqd, dtau_dqdd : list of sympy.Expr, length dof * dof
        Row-major: entry ``i * dof + k`` is d tau_i / d q_k (d qd_k, d qdd_k); dtau_dqdd is
        the mass matrix B, drives' reflected rotor inertia included.
    """
    numeric = setup.substitute
    program = Program()
    with distribute(not numeric):
        bind = program.bind
        values, J, Jdot_qd = joint_coupling(setup, program)
        qd_joint = program.bind_matrix(J * sp.Matrix(setup.qd))
        qdd_joint = program.bind_matrix(J * sp.Matrix(setup.qdd) + Jdot_qd)
        Dq, Dqd, M, tau = _joint_derivatives(
            setup, program, list(values), list(qd_joint), list(qdd_joint), setup.gravity
        )
        outputs = _chain_rule(setup, program, J, setup.qd, Dq, Dqd, M, tau)
        drives = _drive_derivatives(setup)
        if drives is not None:
            for out, terms in zip(outputs, drives, strict=True):
                for k, e in enumerate(terms):
                    if e != 0:
                        out[k] = bind(out[k] + e)
    return program, *outputs


def coriolis_from_derivatives(setup: Setup) -> tuple[Program, list[sp.Expr]]:
    """C(q, qd) of the Christoffel symbols as (1/2) d phi / d qd, by the analytical recursion
    (module text).

    phi = C qd is quadratic in qd with Christoffel symbols symmetric in their last two
    indices, so d phi_i / d qd_j = 2 C_ij; and d phi / d qd is linear in qd, so the recursion
    runs at the rates qd / 2 and its d tau / d qd is C. It runs the velocity part alone (no
    acceleration, gravity, wrench or d / d q_joint) for the rigid bodies alone (C has no
    drive terms); a coupling's chain rule adds M d (Jdot qd) / d qd (:func:`_chain_rule`).

    Parameters
    ----------
    setup : Setup
        The model, its constants mode and rate symbols
        (:func:`dhdyn.dynamics.straightline.setup_for`).

    Returns
    -------
    program : Program
    C : list of sympy.Expr, length dof * dof
        Row-major: entry ``i * dof + j`` is C_ij, as
        :func:`dhdyn.dynamics.straightline.coriolis_program` returns it.
    """
    program = Program()
    with distribute(not setup.substitute):
        half = [program.bind(e / 2) for e in setup.qd]
        values, J, _ = joint_coupling(setup, program, half)
        qd_joint = list(program.bind_matrix(J * sp.Matrix(half)))
        _, Dqd, M, _ = _joint_derivatives(setup, program, list(values), qd_joint, None, None)
        _, C, _ = _chain_rule(setup, program, J, half, None, Dqd, M, None)
    report(setup, "C from d tau / d qd", len(program.assignments))
    return program, C


def _chain_rule(setup, program, J, qd, Dq, Dqd, M, tau):
    """d tau / dq, d tau / dqd and d tau / dqdd (each row-major) of tau = J^T tau_joint from
    the rows' own, the recursion run at coordinate rates ``qd``; without d tau_joint /
    d q_joint (``Dq`` None) d tau / dqd alone, the others None."""
    model = setup.model
    bind = program.bind
    dof, n = model.dof, model.n_joints
    coupling = model.coupling
    full = Dq is not None
    q = list(model.q)
    subs = model.constant_values if setup.substitute else {}
    rates = dict(zip(coupling.qd, qd, strict=True))

    def named(expr):
        expr = expr.xreplace(subs) if subs else expr
        return bind(expr)

    Jl = [[J[i, k] for k in range(dof)] for i in range(n)]
    JT = _transpose(Jl)
    if is_identity(J):
        dq, dqd, dqdd = Dq, Dqd, M
    elif coupling.is_affine:
        dq = _product(bind, JT, _product(bind, Dq, Jl)) if full else None
        dqd = _product(bind, JT, _product(bind, Dqd, Jl))
        dqdd = _product(bind, JT, _product(bind, M, Jl)) if full else None
    else:
        # d q_joint / dq = J; d (J qd) / dq and d (J qdd + Jdot qd) / dq, d (Jdot qd) / dqd
        # from the coupling's sympy expressions (a few terms per row)
        if full:
            Jqd = coupling.J * sp.Matrix(coupling.qd)
            acc = coupling.J * sp.Matrix(setup.qdd) + coupling.Jdot_qd
            dqd_joint_dq = [[named(Jqd[i].diff(s).xreplace(rates)) for s in q] for i in range(n)]
            dqdd_joint_dq = [[named(acc[i].diff(s).xreplace(rates)) for s in q] for i in range(n)]
        dqdd_joint_dqd = [
            [named(coupling.Jdot_qd[i].diff(s).xreplace(rates)) for s in coupling.qd]
            for i in range(n)
        ]
        if full:
            inner_q = [
                [bind(a + b + c) for a, b, c in zip(*rows, strict=True)]
                for rows in zip(
                    _product(bind, Dq, Jl),
                    _product(bind, Dqd, dqd_joint_dq),
                    _product(bind, M, dqdd_joint_dq),
                    strict=True,
                )
            ]
        inner_qd = [
            [bind(a + b) for a, b in zip(*rows, strict=True)]
            for rows in zip(_product(bind, Dqd, Jl), _product(bind, M, dqdd_joint_dqd), strict=True)
        ]
        dq = _product(bind, JT, inner_q) if full else None
        dqd = _product(bind, JT, inner_qd)
        dqdd = _product(bind, JT, _product(bind, M, Jl)) if full else None
        # (d J^T / dq_l) tau_joint
        for k in range(dof if full else 0):
            for l_, s in enumerate(q):
                terms = [
                    named(coupling.J[i, k].diff(s)) * tau[i]
                    for i in range(n)
                    if tau[i] != 0 and coupling.J[i, k].has(s)
                ]
                if terms:
                    dq[k][l_] = bind(dq[k][l_] + sp.Add(*terms))
    return [None if d is None else [e for r in d for e in r] for d in (dq, dqd, dqdd)]


def _drive_derivatives(setup: Setup):
    """d/dq, d/dqd and d/dqdd (row-major) of what the drive terms add to tau, or None."""
    model = setup.model
    full = symbolic_drive_terms(model, model.q, setup.qd, setup.qdd, setup.substitute)
    if full is None:
        return None
    rotor, friction, springs = full
    total = rotor + friction + springs
    dq = [expression_derivative(total[i], s) for i in range(model.dof) for s in model.q]
    dqd = [expression_derivative(total[i], s) for i in range(model.dof) for s in setup.qd]
    dqdd = [expression_derivative(total[i], s) for i in range(model.dof) for s in setup.qdd]
    return dq, dqd, dqdd


def derivative_programs(model: RobotModel, constants: str = "symbolic", progress=None) -> dict:
    """The program of d tau / dq, d tau / dqd and B by the analytical recursion of Carpentier
    and Mansard (:func:`rnea_derivatives_program`,
    one program for all), and the outputs of ``dtau_dq`` and ``dtau_dqd``, row-major (dof *
    dof each), and of ``rnea_derivatives``, the three stacked (3 dof * dof). Its size grows
    as dof^2 dot products plus a few hundred operations per row, where the forward-mode
    tangents of tau's program
    (:func:`forward_mode_derivatives`, its
    reference in the tests) grow as dof times tau's program. The recursion shares nothing
    with the other functions' programs."""
    setup = setup_for(model, constants, "symbolic", progress)
    program, dq, dqd, B = timed(setup, "dtau", lambda: rnea_derivatives_program(setup))
    if progress is not None:
        progress(f"{model.name}: derivatives of tau ({len(program.assignments)} temporaries)")
    return {
        "dtau_dq": (program, dq),
        "dtau_dqd": (program, dqd),
        "rnea_derivatives": (program, dq + dqd + B),
    }
