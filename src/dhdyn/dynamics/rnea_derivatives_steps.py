"""The steps of the analytical recursion of d tau / dq, d tau / dqd and B, each a function of
its inputs (:mod:`dhdyn.dynamics.rnea_derivatives_program` has the algorithm and its text).

The straight-line program calls them row by row with the model's numbers; the C of a long
chain calls the recording of one generic row, joint and column instead
(:func:`dhdyn.dynamics.rnea_derivatives_looped.looped_program`). Spatial algebra on pairs
(angular, linear) of 3-tuples of recorded entries; every quantity in frame 0 and at its
origin.
"""

from __future__ import annotations

import sympy as sp

from dhdyn.dynamics import recording
from dhdyn.dynamics.program import Program
from dhdyn.dynamics.recording import ZERO, Mat, RecordingOps, Vec


def dot(a, b):
    """sum a_k b_k, by the recording's canonical sums and products
    (:func:`dhdyn.dynamics.recording._add`; they are sympy's)."""
    return recording._add(*(recording._mul(x, y) for x, y in zip(a, b, strict=True)))


def cross(a, b) -> tuple:
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (dot((a1, -a2), (b2, b1)), dot((a2, -a0), (b0, b2)), dot((a0, -a1), (b1, b0)))


def plus(*vectors) -> tuple:
    return tuple(recording._add(*parts) for parts in zip(*vectors, strict=True))


class Spatial:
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
        return (plus(*(t[0] for t in terms)), plus(*(t[1] for t in terms)))

    @staticmethod
    def scale(s, a):
        return (tuple(s * e for e in a[0]), tuple(s * e for e in a[1]))

    @staticmethod
    def cross(a, b):
        """Motion x motion: (a.w x b.w, a.w x b.v + a.v x b.w)."""
        return (cross(a[0], b[0]), plus(cross(a[0], b[1]), cross(a[1], b[0])))

    @staticmethod
    def cross_force(m, f):
        """Motion x* force: (m.w x f.n + m.v x f.f, m.w x f.f)."""
        return (plus(cross(m[0], f[0]), cross(m[1], f[1])), cross(m[0], f[1]))

    def pair(self, m, f):
        """The power of force f along motion m, named (zero parts dropped)."""
        return self.bind(self.power(m, f))

    @staticmethod
    def power(m, f):
        return dot((*m[0], *m[1]), (*f[0], *f[1]))

    @staticmethod
    def inertia(Y, x, Iw=None):
        """Y x for Y = (m, h, I): (I x.w + h x x.v, m x.v - h x x.w); ``Iw``, when given, is
        I x.w already named."""
        m, h, inertia = Y
        w, v = x
        if Iw is None:
            Iw = tuple(sp.Add(*(inertia[r, k] * w[k] for k in range(3))) for r in range(3))
        return (plus(Iw, cross(h, v)), plus(tuple(m * e for e in v), cross(w, h)))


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
    h = ops._vec(plus(h_q, tuple(m * e for e in q)))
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


def add_mat(bind, A: Mat, B: Mat) -> Mat:
    return Mat(bind(a + b) for a, b in zip(A.entries, B.entries, strict=True))


def rotate(R: Mat, v) -> tuple:
    return tuple(dot((R[r, 0], R[r, 1], R[r, 2]), v) for r in range(3))


def _number(value):
    """A number that is not rational (sin of a constant twist alpha, sqrt(2) / 2) as a Float
    of 20 digits, else ``value``: left as sin(0.31...), a constant angle stays a library
    call per use in a block kernel, and its products cannot fold with their neighbours'."""
    if isinstance(value, sp.Basic) and value.is_number and not value.is_Rational:
        return sp.Float(value.evalf(25), 20)
    return value


class NumericOps(RecordingOps):
    """RecordingOps whose sin and cos of a number are that number (:func:`_number`)."""

    def _trig(self, f, x):
        return _number(f(x)) if x.is_number else super()._trig(f, x)


def fold(expr):
    """``expr`` with its sin and cos of numbers evaluated (:func:`_number`)."""
    expr = sp.sympify(expr)
    if expr.is_number:
        return _number(expr)
    return expr.replace(lambda e: isinstance(e, (sp.sin, sp.cos)) and e.args[0].is_number, _number)


def forward_row(ops, program: Program, kind, R, p, body, parent, rates):
    """One row of the forward pass (:func:`_forward_pass`), in frame 0.

    ``kind`` is (the joint moves, it rotates, standard DH); (R, p) the row's transform in its
    parent's frame; ``body`` its :class:`BodyParameters`; ``parent`` the parent's (R0, o0, v,
    a), R0 None at the base (o0 is then 0); ``rates`` the joint's (qd, qdd), qdd None for the
    velocity part alone. Returns the row's (R0, o0, S, dV, v, a, Y, f, P, A), S and dV None
    for a fixed row, a and f None without accelerations. The C of a long chain calls the
    recording of one generic row per row (:mod:`dhdyn.dynamics.rnea_derivatives_steps`)."""
    moves, rotates, standard = kind
    Rp, op, v_p, a_p = parent
    qd, qdd = rates
    sv = Spatial(program)
    named = sv.named
    if Rp is not None:
        R0 = ops.compose(Rp, R)
        o0 = ops._vec(plus(op, rotate(Rp, ops._vec(p))))
    else:
        R0, o0 = R, ops._vec(p)
    S = dV = None
    v, a = v_p, a_p
    if moves:
        if standard:  # about z_{i-1} through origin i-1
            z = ops.column(Rp, 2) if Rp is not None else Vec((0, 0, 1))
            o = op
        else:  # about z_i through origin i
            z, o = ops.column(R0, 2), o0
        z = ops._vec(z)
        S = (z, ops._vec(cross(o, z))) if rotates else (ZERO, z)
        v = named(sv.add(v_p, sv.scale(qd, S)))
        # v_i x S_i = v_p x S_i (S_i x S_i = 0): dV_i of the derivatives, named once
        dV = named(sv.cross(v_p, S))
        if qdd is not None:
            a = named(sv.add(a_p, sv.scale(qdd, S), sv.scale(qd, dV)))
    Y = _world_inertia(program, R0, op if body.at_parent_origin else o0, body)
    Iw = ops._vec(rotate(Y[2], v[0]))  # read by the momentum and by A
    momentum = sv.inertia(Y, v, Iw)
    f = None
    if qdd is None:  # BY reads the linear momentum alone
        P = ops._vec(momentum[1])
    else:
        momentum = named(momentum)
        P = momentum[1]
        f = named(sv.add(sv.inertia(Y, a), sv.cross_force(v, momentum)))
    A = _gyro_matrix(program.bind, Y, v, Iw)
    return R0, o0, S, dV, v, a, Y, f, P, A


def joint_vectors(ops, program: Program, Yc, Ac, Pc2, S, F):
    """Row i's u_i = Yc_i S_i (named), w_i = Ac_i^T S_i.w + 2 Pc_i x S_i.v and tau_i = S_i .
    F_i (module text; tau None without the wrench F); ``Pc2`` is 2 Pc_i."""
    u = Spatial(program).named(Spatial.inertia(Yc, S))
    Ac_t = Mat(Ac[c, r] for r in range(3) for c in range(3))
    w = ops._vec(plus(rotate(Ac_t, S[0]), cross(Pc2, S[1])))
    tau = None if F is None else Spatial(program).pair(S, F)
    return u, w, tau


def column_motions(program: Program, v_p, a_p, S, dV):
    """Column j's 2 dV_j and c_j = a_p x S_j + v_p x dV_j, both named (c None without the
    parent's acceleration ``a_p``)."""
    sv = Spatial(program)
    dV2 = sv.named(sv.scale(2, dV))
    c = None if a_p is None else sv.named(sv.add(sv.cross(a_p, S), sv.cross(v_p, dV)))
    return dV2, c


def entries_below(u, w, S, dV, dV2, c):
    """d tau_i / d q_j (None without c), d tau_i / d qd_j and B_ij for row i in the subtree
    of column j (module text), unnamed."""
    dq = None if c is None else Spatial.power(c, u) + dot(w, dV[0])
    return dq, dot(w, S[0]) + Spatial.power(dV2, u), Spatial.power(S, u)


def column_forces(program: Program, composite, S, F, dV, dV2, c):
    """Column j's phi_j = S_j x* F_j + Yc_j c_j + BYc_j dV_j (None without the wrench ``F``)
    and psi_j = BYc_j S_j + 2 Yc_j dV_j, named, whose powers along S_i are the entries of
    its ancestors i (module text); ``composite`` is (Yc_j, Ac_j, 2 Pc_j)."""
    sv = Spatial(program)
    Yc, Ac, Pc2 = composite

    def by(x):  # BYc_j x, unnamed
        return (rotate(Ac, x[0]), cross(x[0], Pc2))

    phi = None
    if F is not None:
        phi = sv.named(sv.add(sv.cross_force(S, F), sv.inertia(Yc, c), by(dV)))
    psi = sv.named(sv.add(by(S), sv.inertia(Yc, dV2)))
    return phi, psi


def accelerated(program: Program, S, a0, F0, Yc, abar_p, qdd):
    """Row i of a serial chain at accelerations qdd from its state at qdd = 0 (a0_i, F0_i):
    abar_i = abar_p + S_i qdd_i, the part of a_i that qdd makes (abar_p its parent's, 0 at the
    base), a_i = a0_i + abar_i and Yc_i abar_p + F0_i, named. The wrench of the subtree of i
    is then that plus sum_{l >= i} qdd_l u_l: with abar_k = sum_{l <= k} S_l qdd_l, the
    bodies' Y_k abar_k summed over k >= i are Yc_i abar_p + sum_{l >= i} qdd_l Yc_l S_l."""
    sv = Spatial(program)
    abar = sv.named(sv.add(abar_p, sv.scale(qdd, S)))
    a = sv.named(sv.add(a0, abar))
    F = sv.named(sv.add(F0, sv.inertia(Yc, abar_p)))
    return abar, a, F
