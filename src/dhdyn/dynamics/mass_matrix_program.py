"""The mass matrix as a straight-line program: the composite-rigid-body algorithm in DH frames.

:func:`mass_matrix_program` records B(q) = J^T B_joint J (quadratic in the joints) with
:class:`~dhdyn.dynamics.recording.RecordingOps`; the wrenches and composite inertias are
carried from frame to frame through each DH row's two elementary rotations and its shift
instead of full 3x3 rotations.
"""

from __future__ import annotations

import sympy as sp

from dhdyn.dynamics.program import Program
from dhdyn.dynamics.program_setup import Setup, is_identity, joint_coupling, report
from dhdyn.dynamics.recording import RecordingOps, Vec, inertia_matrix
from dhdyn.kinematics.dh import joint_axis, row_origin_in_own_frame, row_transform
from dhdyn.model.inertial import parameters_from_inertial
from dhdyn.model.parameters import symbolic_parameters
from dhdyn.model.robot_model import Convention


def _row_axis(row, R, convention, ops):
    return ops.vector(0, 0, 1) if row.origin is not None else joint_axis(R, convention, ops)


def mass_matrix_program(setup: Setup) -> tuple[Program, list[sp.Expr]]:
    """B(q) = J^T B_joint J by the composite-rigid-body algorithm, row-major.

    Every link's inertia is carried as (mass m, first moment h = m c, rotational inertia I)
    about its frame's origin, in its own frame. Backward pass: the composite inertia of the
    subtree of row i, the children's rotated into frame i and shifted to origin i (for a body
    seen from a point B at d from point A: h_B = h_A + m d, I_B = I_A + (2 h_A.d + m d.d) 1
    - (h_A d^T + d h_A^T) - m d d^T). Then for each moving row j the force and moment its
    subtree needs for a unit joint acceleration from rest, carried to the base row by row;
    entry (i, j) is its projection on joint i (Featherstone's CRBA, written in DH frames).
    """
    model = setup.model
    program = Program()
    ops = RecordingOps(program)
    bind = program.bind_matrix
    n = model.n_joints
    modified = model.convention is Convention.MODIFIED
    values, J, _ = joint_coupling(setup, program)
    params = symbolic_parameters(model, substitute=setup.substitute)
    R_all, p_all, r_all, z_all = [None] * n, [None] * n, [None] * n, [None] * n
    for i, row in enumerate(params):
        R, p = row_transform(row, values[i], model.convention, ops)
        R_all[i], p_all[i], z_all[i] = R, p, _row_axis(row, R, model.convention, ops)
        r_all[i] = row_origin_in_own_frame(row, values[i], R, p, model.convention, ops)
    # composite inertia of each subtree about origin i, in frame i
    comp: list = [None] * n
    bind = program.bind
    for i in reversed(range(n)):
        row = params[i]
        pi = parameters_from_inertial(row.mass, tuple(row.com), _inertia_entries(row.inertia))
        m = bind(pi[0])
        h = ops.vector(*pi[1:4])
        I_o = [bind(v) for v in pi[4:]]  # xx, yy, zz, xy, xz, yz
        for k in model.children[i]:
            mk, hk, Ik = comp[k]
            hr, Ir = _composite_to_parent(
                ops, params[k], values[k], R_all[k], p_all[k], mk, hk, Ik, model.convention
            )
            I_o = [bind(I_o[e] + Ir[e]) for e in range(6)]
            h = ops._vec(h + hr)
            m = bind(m + mk)
        comp[i] = (m, h, I_o)
    B = sp.zeros(n, n)
    for j in range(n):
        joint = model.joints[j]
        if not joint.type.kind.moves:
            continue
        m, h, I_o = comp[j]
        z = z_all[j]
        Im = inertia_matrix(I_o)
        if joint.type.kind.rotates:
            # unit angular acceleration about the axis through point A (origin j for modified
            # DH, origin j-1 = origin j - r_j for standard): origin j accelerates by z x (o - A)
            if modified:
                f, mu = ops.cross(z, h), ops.rotate(Im, z)
            else:
                a = ops.cross(z, r_all[j])
                f = ops.scale(m, a) + ops.cross(z, h)
                mu = ops.rotate(Im, z) + ops.cross(h, a)
        else:  # a slide: unit linear acceleration along the axis
            f, mu = ops.scale(m, z), ops.cross(h, z)
        i = j
        while True:
            # (f, mu): force and moment about origin i, in frame i
            ji = model.joints[i]
            f, mu, entry = _to_parent(
                ops,
                params[i],
                values[i],
                R_all[i],
                p_all[i],
                f,
                mu,
                ji,
                model.convention,
                ji.parent < 0,
            )
            if entry is not None:
                B[i, j] = entry
            if ji.parent < 0:
                break
            i = ji.parent
        report(setup, f"B column {j + 1}/{n}", len(program.assignments))
    for j in range(n):  # rows i <= j are filled (i on the path from j to the base)
        for i in range(j):
            B[j, i] = B[i, j]
    Bq = J.T * B * J if not is_identity(J) else B
    Bq = program.bind_matrix(Bq)
    for i in range(model.dof):  # exactly symmetric
        for j in range(i):
            Bq[j, i] = Bq[i, j]
    return program, list(Bq)


def _rot_x(ops, c, s, v):
    """Rx(alpha) v for c = cos(alpha), s = sin(alpha)."""
    return ops._vec((v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]))


def _rot_z(ops, c, s, v):
    """Rz(theta) v for c = cos(theta), s = sin(theta)."""
    return ops._vec((c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]))


def _row_factors(ops, row, value):
    """(d, a, cos theta, sin theta, cos alpha, sin alpha) of a DH row, named in the program."""
    d, theta, a, alpha = row.entries(value)
    bind = ops.program.bind
    return bind(d), bind(a), ops.cos(theta), ops.sin(theta), ops.cos(alpha), ops.sin(alpha)


def _to_parent(ops, row, value, R, p, f, mu, joint, convention, last):
    """A force f and a moment mu about origin i, both in frame i, carried to origin i-1 in
    frame i-1, and the entry of joint i (its axis's component of that wrench).

    A DH transform is two elementary rotations and a shift along them: standard
    Rz(theta) [Tz(d) Tx(a)] Rx(alpha), modified Rx(alpha) [Tx(a) Tz(d)] Rz(theta). Applied
    one at a time, each rotation costs 4 multiplications and 2 additions per vector instead of
    the 9 and 6 of a full 3x3 rotation, and the shift, along (a, 0, d) in the frame between
    the rotations, 4 and 1 plus the moment's 3. Joint i's axis (z_{i-1} for standard DH, z_i
    for modified) is a z axis at one end, so the entry needs no projection, and the last
    rotation before the base is skipped for everything but what the entry reads. Returns
    (f, mu, entry): ``entry`` is None for a fixed joint; ``f, mu`` are None when ``last``.
    """
    revolute, prismatic = joint.type.kind.rotates, joint.type.kind.slides
    if row.origin is not None:  # a fixed row given by its transform (only fixed rows are)
        if last:
            return None, None, None
        f_up = ops.rotate(R, f)
        return f_up, ops._vec(ops.rotate(R, mu) + ops.cross(p, f_up)), None
    d, a, ct, st, ca, sa = _row_factors(ops, row, value)

    def shift(u, v):  # v + (a, 0, d) x u
        return ops._vec((v[0] - d * u[1], v[1] + d * u[0] - a * u[2], v[2] + a * u[1]))

    if convention is Convention.STANDARD:
        u, v = _rot_x(ops, ca, sa, f), _rot_x(ops, ca, sa, mu)
        w = shift(u, v)
        entry = w[2] if revolute else u[2] if prismatic else None
        if last:  # only the axis's component: Rz leaves z alone
            return None, None, entry
        return _rot_z(ops, ct, st, u), _rot_z(ops, ct, st, w), entry
    entry = mu[2] if revolute else f[2] if prismatic else None
    if last:
        return None, None, entry
    u, v = _rot_z(ops, ct, st, f), _rot_z(ops, ct, st, mu)
    return _rot_x(ops, ca, sa, u), _rot_x(ops, ca, sa, shift(u, v)), entry


def _shift_inertia(ops, m, h, inertia, d):
    """First moment and rotational inertia (six entries) of a body about a point B, from those
    about a point A at ``d`` from B (h_B = h_A + m d; I_B = I_A + (2 h_A.d + m d.d) 1
    - (h_A d^T + d h_A^T) - m d d^T): zero entries of ``d`` drop their terms."""
    bind = ops.program.bind
    diagonal = 2 * ops.dot(h, d) + m * ops.dot(d, d)
    shifted = []
    for e, (a, b) in enumerate(_PAIRS):
        extra = -(h[a] * d[b] + d[a] * h[b]) - m * d[a] * d[b]
        if a == b:
            extra += diagonal
        shifted.append(bind(inertia[e] + extra))
    return ops._vec(h + Vec(m * e for e in d)), shifted


def _rotate_inertia_about(ops, axis: str, c, s, inertia) -> list:
    """The six entries of R I R^T for an elementary rotation R about x or z (cosine ``c``,
    sine ``s``): the entries off the rotation's plane turn like vectors, and the trace of the
    plane's 2x2 block stays (about 20 operations instead of the 75 of a full rotation)."""
    bind = ops.program.bind
    xx, yy, zz, xy, xz, yz = inertia
    cc, ss, cs = bind(c * c), bind(s * s), bind(c * s)
    if axis == "z":  # plane (x, y)
        p, q, pq, r1, r2, keep = xx, yy, xy, xz, yz, zz
    else:  # plane (y, z)
        p, q, pq, r1, r2, keep = yy, zz, yz, xy, xz, xx
    p2 = bind(cc * p - 2 * cs * pq + ss * q)
    q2 = bind(p + q - p2)
    pq2 = bind(cs * (p - q) + (cc - ss) * pq)
    r1n, r2n = bind(c * r1 - s * r2), bind(s * r1 + c * r2)
    if axis == "z":
        return [p2, q2, keep, pq2, r1n, r2n]
    return [keep, p2, q2, r1n, r2n, pq2]


def _composite_to_parent(ops, row, value, R, p, m, h, inertia, convention):
    """First moment and inertia of a child's composite body (about origin k, in frame k)
    about its parent's origin, in the parent's frame: through the DH row's two elementary
    rotations and its shift (a, 0, d) between them, as :func:`_to_parent` carries wrenches."""
    if row.origin is not None:
        hr = ops.rotate(R, h)
        return _shift_inertia(ops, m, hr, _rotate_inertia(ops.program, R, inertia), Vec(p))
    d, a, ct, st, ca, sa = _row_factors(ops, row, value)
    arm = Vec((a, sp.Integer(0), d))
    if convention is Convention.STANDARD:  # Rz(theta) [shift] Rx(alpha)
        h1 = _rot_x(ops, ca, sa, h)
        h2, I2 = _shift_inertia(ops, m, h1, _rotate_inertia_about(ops, "x", ca, sa, inertia), arm)
        return _rot_z(ops, ct, st, h2), _rotate_inertia_about(ops, "z", ct, st, I2)
    h1 = _rot_z(ops, ct, st, h)  # Rx(alpha) [shift] Rz(theta)
    h2, I2 = _shift_inertia(ops, m, h1, _rotate_inertia_about(ops, "z", ct, st, inertia), arm)
    return _rot_x(ops, ca, sa, h2), _rotate_inertia_about(ops, "x", ca, sa, I2)


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _inertia_entries(I) -> tuple:
    return (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])


def _rotate_inertia(program: Program, R, I) -> list:
    """The six entries (xx, yy, zz, xy, xz, yz) of R I R^T for I given by its six entries:
    R I once, then the upper triangle."""
    Im = inertia_matrix(I)
    M = [
        program.bind(sp.Add(*(sp.Mul(R[i, k], Im[k, j]) for k in range(3))))
        for i in range(3)
        for j in range(3)
    ]
    return [
        program.bind(sp.Add(*(sp.Mul(M[3 * a + k], R[b, k]) for k in range(3)))) for a, b in _PAIRS
    ]
