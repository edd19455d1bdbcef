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
backend gives it a SIMD block kernel, stay few. The steps (a row of the forward pass, a
row's and a column's vectors, a pair's entries) are functions of their inputs in
:mod:`dhdyn.dynamics.rnea_derivatives_steps`; this module runs them over the model's rows.
"""

from __future__ import annotations

import sympy as sp
from sympy.core.parameters import distribute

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
from dhdyn.dynamics.recording import ZERO, RecordingOps, Vec
from dhdyn.dynamics.rnea_derivatives_steps import (
    NumericOps,
    Spatial,
    add_mat,
    column_forces,
    column_motions,
    entries_below,
    fold,
    forward_row,
    joint_vectors,
    plus,
)
from dhdyn.kinematics.dh import row_transform
from dhdyn.model.robot_model import Convention, RobotModel

__all__ = ["coriolis_from_derivatives", "derivative_programs", "rnea_derivatives_program"]


def _forward_pass(setup: Setup, program: Program, values, qd_joint, qdd_joint, base):
    """Base to tip, per row in frame 0: the joint motion S and dV = v_p x S (None for a fixed
    row), velocity v, acceleration a, inertia Y about origin 0, the body's wrench f, linear
    momentum P and the matrix A of BY (module text); ``base`` is (v_0, a_0). Without
    accelerations (``qdd_joint`` and a_0 None) the velocity part alone: a and f are None."""
    model = setup.model
    ops = NumericOps(program) if setup.substitute else RecordingOps(program)
    n = model.n_joints
    # with the constants substituted, their trig evaluated (:func:`_number`)
    bodies = body_parameters(model, program, setup.substitute, fold if setup.substitute else None)
    standard = model.convention is Convention.STANDARD
    rows = [None] * n
    for i, (joint, (row, body)) in enumerate(zip(model.joints, bodies, strict=True)):
        R, p = row_transform(row, values[i], model.convention, ops)
        parent = joint.parent
        if parent >= 0:
            R0, o0, _, _, v, a, *_ = rows[parent]
            above = (R0, o0, v, a)
        else:
            above = (None, ZERO, *base)
        kind = joint.type.kind
        rates = (qd_joint[i], None if qdd_joint is None else qdd_joint[i])
        rows[i] = forward_row(
            ops, program, (kind.moves, kind.rotates, standard), R, p, body, above, rates
        )
    return tuple(list(part) for part in zip(*rows, strict=True))[2:]


def _composites(model, program: Program, Y, f, P, A):
    """Tip to base: each subtree's inertia Yc, wrench F (None without the bodies' wrenches
    f), momentum Pc and Ac (sums)."""
    ops = RecordingOps(program)
    sv = Spatial(program)
    bind = program.bind
    Yc, F, Pc, Ac = list(Y), list(f), list(P), list(A)
    wrenches = f[0] is not None
    for i in reversed(range(model.n_joints)):
        parent = model.joints[i].parent
        if parent >= 0:
            m1, h1, I1 = Yc[parent]
            m2, h2, I2 = Yc[i]
            Yc[parent] = (bind(m1 + m2), ops._vec(plus(h1, h2)), add_mat(bind, I1, I2))
            if wrenches:
                F[parent] = sv.named(sv.add(F[parent], F[i]))
            Pc[parent] = ops._vec(plus(Pc[parent], Pc[i]))
            Ac[parent] = add_mat(bind, Ac[parent], Ac[i])
    return Yc, F, Pc, Ac


def _joint_derivatives(setup: Setup, program: Program, values, qd_joint, qdd_joint, gravity):
    """Per row (joints x joints lists, zero rows and columns for fixed rows): d tau_joint /
    d q_joint, d tau_joint / d qd_joint, the joints' mass matrix and tau_joint itself.
    Without accelerations (``qdd_joint`` and ``gravity`` None: tau_joint is then the
    velocity terms phi_joint) d tau_joint / d qd_joint and the mass matrix alone, the
    others None: the pass records no acceleration, wrench or d / d q_joint."""
    model = setup.model
    ops = RecordingOps(program)
    n = model.n_joints
    full = qdd_joint is not None
    base = ((ZERO, ZERO), (ZERO, ops._vec(-Vec(gravity))) if full else None)  # v_0, a_0
    S, dVs, v, a, Y, f, P, A = _forward_pass(setup, program, values, qd_joint, qdd_joint, base)
    Yc, F, Pc, Ac = _composites(model, program, Y, f, P, A)

    zero = sp.Integer(0)
    Dq, Dqd, M = ([[zero] * n for _ in range(n)] for _ in range(3))
    tau = [zero] * n
    moving = [i for i in range(n) if S[i] is not None]
    u, w, Pc2 = [None] * n, [None] * n, [None] * n
    for i in range(n):
        Pc2[i] = ops._vec(2 * e for e in Pc[i])  # 2 Pc_i, named: read by each BYc_i
    for i in moving:
        u[i], w[i], t = joint_vectors(ops, program, Yc[i], Ac[i], Pc2[i], S[i], F[i])
        if full:
            tau[i] = t
    ancestors = [[] for _ in range(n)]
    for i, joint in enumerate(model.joints):
        if joint.parent >= 0:
            ancestors[i] = [joint.parent, *ancestors[joint.parent]]
    for j in moving:
        parent = model.joints[j].parent
        v_p, a_p = (v[parent], a[parent]) if parent >= 0 else base
        dV = dVs[j]
        dV2, c = column_motions(program, v_p, a_p if full else None, S[j], dV)
        for i in (i for i in moving if i == j or j in ancestors[i]):  # the subtree of j
            # unnamed: an entry is read once, by the output (or the coupling's products)
            dq, Dqd[i][j], m = entries_below(u[i], w[i], S[j], dV, dV2, c)
            if full:
                Dq[i][j] = dq
            M[i][j] = M[j][i] = program.bind(m)  # named: read twice
        above = [i for i in ancestors[j] if S[i] is not None]
        if above:
            Yc_j = (Yc[j], Ac[j], Pc2[j])
            phi, psi = column_forces(program, Yc_j, S[j], F[j] if full else None, dV, dV2, c)
            for i in above:
                if full:
                    Dq[i][j] = Spatial.power(S[i], phi)
                Dqd[i][j] = Spatial.power(S[i], psi)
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
