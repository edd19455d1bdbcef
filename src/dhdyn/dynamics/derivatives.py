"""Analytical derivatives of the dynamics: forward mode through the Newton-Euler recursion.

The recursion of :mod:`dhdyn.dynamics.newton_euler` is written once against an ops table
(:class:`dhdyn.ops.Ops`): the barycentric pass :func:`~dhdyn.dynamics.newton_euler.rnea`,
the same lines the NumPy path and the generated code run. Here it runs on :class:`DualOps`,
whose scalars, vectors and rotations are :class:`Dual` arrays: a value (the batched NumPy
array of :data:`dhdyn.ops.NUMPY`) and its tangents along K directions at once,
``tangent[k]`` = d value / d x_k, with the direction axis first (shape (K,) + the value's
shape). One pass with the 2 dof directions (q_1..q_dof, qd_1..qd_dof)
gives d tau / dq and d tau / dqd exactly (to rounding): every operation applies its own
derivative rule (product rule, d sin = cos, ...), so there is no step size and no truncation
error. d tau / dqdd is the mass matrix B (tau is affine in qdd).

Around the rigid-body recursion:

- the coupling q_joint(q), qd_joint = J(q) qd, qdd_joint = J qdd + (dJ/dt) qd and the
  projection tau = J(q)^T tau_joint are differentiated through their sympy expressions
  (:class:`CouplingDerivatives`; constant matrices for the usual affine coupling);
- the drives add d/dq = K (springs), d/dqd = A^-T diag(Fv + Fc s'(md)) A^-1 (friction, with
  s = sign, whose derivative is taken as 0, or s = tanh(md / width)) plus
  S^T diag(Fv + Fc s'(v)) S for the ``[friction.NAME]`` terms along v = S qd, d/dqdd = the
  reflected rotor inertia, which B already holds.

Forward dynamics qdd = B^-1 (tau - h(q, qd)) is the implicit function of tau = ID(q, qd, qdd):
d qdd / dq = -B^-1 d ID / dq, d qdd / dqd = -B^-1 d ID / dqd at qdd = FD(q, qd, tau), and
d qdd / dtau = B^-1 (Carpentier and Mansard, RSS 2018, section III).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from dhdyn.dynamics.drives import COULOMB_MODES
from dhdyn.dynamics.newton_euler import rnea
from dhdyn.model.parameters import _vectorized
from dhdyn.ops import NUMPY


class Dual:
    """A batched NumPy value with tangents along K directions (``tangent`` None: all zero).

    ``value`` has the shape of the plain ops (a scalar (N,), a vector (N, 3), a rotation
    (N, 3, 3), or unbatched); ``tangent`` has shape (K,) + a shape that broadcasts against it.
    """

    __slots__ = ("value", "tangent")
    __array_ufunc__ = None  # ndarray + Dual defers to Dual.__radd__

    def __init__(self, value, tangent=None):
        self.value = value
        self.tangent = tangent

    def __add__(self, other):
        v, t = _parts(other)
        return Dual(self.value + v, _add(self.tangent, t))

    __radd__ = __add__

    def __sub__(self, other):
        v, t = _parts(other)
        return Dual(self.value - v, _add(self.tangent, None if t is None else -t))

    def __rsub__(self, other):
        v, t = _parts(other)
        return Dual(v - self.value, _add(t, None if self.tangent is None else -self.tangent))

    def __neg__(self):
        return Dual(-self.value, None if self.tangent is None else -self.tangent)

    def __mul__(self, other):
        v, t = _parts(other)
        tangent = None if self.tangent is None else self.tangent * v
        if t is not None:
            tangent = _add(tangent, self.value * t)
        return Dual(self.value * v, tangent)

    __rmul__ = __mul__


def _parts(x):
    return (x.value, x.tangent) if isinstance(x, Dual) else (x, None)


def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _make(value, tangent):
    return value if tangent is None else Dual(value, tangent)


def _bilinear(f, a, b):
    """f(a, b) for f linear in each argument: f(a, b) + eps (f(a', b) + f(a, b'))."""
    av, at = _parts(a)
    bv, bt = _parts(b)
    tangent = None if at is None else f(at, bv)
    if bt is not None:
        tangent = _add(tangent, f(av, bt))
    return _make(f(av, bv), tangent)


def _stacked(entries):
    """(tangents or None when none has one, values) of ``entries``, zeros for no tangent."""
    values = [_parts(e)[0] for e in entries]
    tangents = [_parts(e)[1] for e in entries]
    if all(t is None for t in tangents):
        return None, values
    return [0.0 if t is None else t for t in tangents], values


class DualOps:
    """The ops table of :mod:`dhdyn.ops` (:class:`~dhdyn.ops.Ops`) on :class:`Dual` arrays
    (plain arrays are constants): the shapes of :data:`~dhdyn.ops.NUMPY` for the values, a
    leading axis of K directions for the tangents."""

    name = "numpy-dual"

    @staticmethod
    def sin(x):
        v, t = _parts(x)
        return _make(np.sin(v), None if t is None else np.cos(v) * t)

    @staticmethod
    def cos(x):
        v, t = _parts(x)
        return _make(np.cos(v), None if t is None else -np.sin(v) * t)

    @staticmethod
    def vector(x, y, z):
        tangents, values = _stacked((x, y, z))
        value = NUMPY.vector(*values)
        return _make(value, None if tangents is None else NUMPY.vector(*tangents))

    @staticmethod
    def matrix(rows):
        flat = [e for row in rows for e in row]
        tangents, values = _stacked(flat)
        value = NUMPY.matrix([values[0:3], values[3:6], values[6:9]])
        if tangents is None:
            return value
        return Dual(value, NUMPY.matrix([tangents[0:3], tangents[3:6], tangents[6:9]]))

    @staticmethod
    def zeros():
        return np.zeros(3)

    @staticmethod
    def scale(s, v):
        return _bilinear(NUMPY.scale, s, v)

    @staticmethod
    def cross(a, b):
        return _bilinear(NUMPY.cross, a, b)

    @staticmethod
    def dot(a, b):
        return _bilinear(NUMPY.dot, a, b)

    @staticmethod
    def rotate(R, v):
        return _bilinear(lambda M, u: np.matmul(M, u[..., None])[..., 0], R, v)

    @staticmethod
    def rotate_back(R, v):
        return _bilinear(lambda M, u: np.matmul(u[..., None, :], M)[..., 0, :], R, v)

    @staticmethod
    def compose(R1, R2):
        return _bilinear(np.matmul, R1, R2)

    @staticmethod
    def spin(wd, w, v):
        """wd x v + w x (w x v), by the product rule of each cross product."""
        return DualOps.cross(wd, v) + DualOps.cross(w, DualOps.cross(w, v))

    @staticmethod
    def gyroscopic(inertia, w):
        """w x (I w) (the inertia is a constant: no tangent)."""
        return DualOps.cross(w, DualOps.rotate(inertia, w))

    @staticmethod
    def column(R, k):
        v, t = _parts(R)
        return _make(v[..., :, k], None if t is None else t[..., :, k])

    @staticmethod
    def component(v, k):
        x, t = _parts(v)
        return _make(x[..., k], None if t is None else t[..., k])

    @staticmethod
    def row(R, k):
        v, t = _parts(R)
        return _make(v[..., k, :], None if t is None else t[..., k, :])


DUAL = DualOps()


class CouplingDerivatives:
    """The coupling and its derivatives on batches, from the model's sympy expressions.

    For q, qd, qdd of shape (N, dof): joint values, rates and accelerations with their
    derivatives in q and qd (:meth:`joint_states`), and the projection J(q)^T tau_joint with
    its derivative in q (:meth:`project`). Affine couplings (every shipped model) are constant
    matrices; others are lambdified derivatives of the loader's expressions (built by the safe
    parser: nothing of the file is executed).
    """

    def __init__(self, model):
        coupling = model.coupling
        subs = model.constant_values
        self.dof, self.n_joints = model.dof, model.n_joints
        self.is_affine = coupling.is_affine
        q = sp.Matrix(model.q)
        if self.is_affine:
            self.J = np.array(coupling.J.xreplace(subs), dtype=float).reshape(
                self.n_joints, self.dof
            )
            self.offset = np.array(coupling.offset.xreplace(subs), dtype=float).reshape(-1)
            return
        qd = sp.Matrix(coupling.qd)
        qdd = sp.Matrix([sp.Symbol(f"{c}_dd", real=True) for c in model.coordinates])
        J = coupling.J.xreplace(subs)
        rates = J * qd
        accelerations = J * qdd + coupling.Jdot_qd.xreplace(subs)
        args = list(q) + list(qd) + list(qdd)
        self._values = _vectorized(coupling.values.xreplace(subs), list(q))
        self._J = _vectorized(J, list(q))
        self._rates = _vectorized(rates, args)
        self._rates_dq = _vectorized(rates.jacobian(q), args)
        self._acc = _vectorized(accelerations, args)
        self._acc_dq = _vectorized(accelerations.jacobian(q), args)
        self._acc_dqd = _vectorized(accelerations.jacobian(qd), args)
        # d J / d q_k, stacked along the last axis: entry (i, j, k) = d J_ij / d q_k
        self._dJ = [_vectorized(J.diff(q[k]), list(q)) for k in range(self.dof)]

    def joint_states(self, q, qd, qdd):
        """Joint values, rates and accelerations as :class:`Dual` (N, joints) arrays with the
        2 dof tangents d/dq_1..d/dq_dof, d/dqd_1..d/dqd_dof; also J, (N, joints, dof)."""
        n, dof, nj = q.shape[0], self.dof, self.n_joints
        zero = np.zeros((dof, n, nj))
        if self.is_affine:
            J = np.broadcast_to(self.J, (n, nj, dof))
            dJ = np.broadcast_to(self.J.T[:, None, :], (dof, n, nj))
            values = Dual(q @ self.J.T + self.offset, np.concatenate([dJ, zero]))
            rates = Dual(qd @ self.J.T, np.concatenate([zero, dJ]))
            acc = Dual(qdd @ self.J.T, None)
            return values, rates, acc, J
        x = np.hstack([q, qd, qdd])
        J = self._J(q)
        dJ = J.transpose(2, 0, 1)  # (dof, N, joints)
        values = Dual(self._values(q), np.concatenate([dJ, zero]))
        rates = Dual(self._rates(x), np.concatenate([self._rates_dq(x).transpose(2, 0, 1), dJ]))
        acc = Dual(
            self._acc(x),
            np.concatenate(
                [self._acc_dq(x).transpose(2, 0, 1), self._acc_dqd(x).transpose(2, 0, 1)]
            ),
        )
        return values, rates, acc, J

    def project(self, q, J, tau_joint: Dual):
        """J^T tau_joint, (N, dof), and its 2 dof tangents (2 dof, N, dof)."""
        value = np.einsum("nij,ni->nj", J, tau_joint.value)
        tangent = np.einsum("nij,kni->knj", J, tau_joint.tangent)
        if not self.is_affine:
            dJ = np.stack([f(q) for f in self._dJ], axis=0)  # (dof, N, joints, dof)
            tangent[: self.dof] += np.einsum("knij,ni->knj", dJ, tau_joint.value)
        return value, tangent


def _coulomb_slope(drives, md, coulomb: str, width=None):
    """d s / d md of the Coulomb shape s: 0 for ``sign`` (away from md = 0, where it has no
    derivative), (1 - tanh^2) / width for ``smooth`` (``width``: the drives' coulomb_width)."""
    if coulomb == "sign":
        return np.zeros_like(md)
    if coulomb == "smooth":
        width = drives.coulomb_width if width is None else width
        return (1.0 - np.tanh(md / width) ** 2) / width
    raise ValueError(f"coulomb must be one of {COULOMB_MODES}, not {coulomb!r}")


class DynamicsDerivatives:
    """Derivatives of the numeric dynamics of one model (:class:`NumericDynamics`), batched.

    Every method takes states of shape (N, dof) and returns arrays (N, dof, dof) whose entry
    (n, i, j) is d out_i / d in_j at state n (the layout of Pinocchio's
    ``computeRNEADerivatives``).
    """

    def __init__(self, dynamics):
        self.dynamics = dynamics
        self.model = dynamics.model
        self.coupling = CouplingDerivatives(self.model)

    def inverse_dynamics(
        self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None, coulomb: str = "sign"
    ):
        """(tau, d tau / dq, d tau / dqd, d tau / dqdd) of ``NumericDynamics.inverse_dynamics``.

        Parameters
        ----------
        q, qd, qdd : ndarray, shape (N, dof)
        omega0, omegadot0, pdd0 : ndarray, shape (3,) or (N, 3), optional
            Base motion (gravity is added to ``pdd0``).
        coulomb : {"sign", "smooth"}
            The Coulomb friction shape (``sign``: that of ``inverse_dynamics``).

        Returns
        -------
        tau : ndarray, shape (N, dof)
        dtau_dq, dtau_dqd, dtau_dqdd : ndarray, shape (N, dof, dof)
        """
        dyn, model = self.dynamics, self.model
        n, dof = q.shape
        if coulomb not in COULOMB_MODES:
            raise ValueError(f"coulomb must be one of {COULOMB_MODES}, not {coulomb!r}")
        qj, qdj, qddj, J = self.coupling.joint_states(q, qd, qdd)
        zeros = np.zeros(3)
        omega0 = zeros if omega0 is None else omega0
        omegadot0 = zeros if omegadot0 is None else omegadot0
        pdd0 = (zeros if pdd0 is None else pdd0) - dyn.gravity
        cols = range(model.n_joints)

        def column(d, i):
            return Dual(d.value[:, i], None if d.tangent is None else d.tangent[:, :, i])

        tau_rows = rnea(
            model,
            dyn.bodies,
            [column(qj, i) for i in cols],
            [column(qdj, i) for i in cols],
            [column(qddj, i) for i in cols],
            np.broadcast_to(omega0, (n, 3)),
            omegadot0,
            pdd0,
            DUAL,
        )
        K = 2 * dof
        values, tangents = [], []
        for t in tau_rows:
            v, dt = _parts(t)
            values.append(np.broadcast_to(v, (n,)))
            tangents.append(np.zeros((K, n)) if dt is None else np.broadcast_to(dt, (K, n)))
        tau_joint = Dual(np.stack(values, axis=-1), np.stack(tangents, axis=-1))
        tau, dtau = self.coupling.project(q, J, tau_joint)
        B = dyn.mass_matrix(q)
        if dyn.drives is not None:
            drives = dyn.drives
            tau = tau + drives.torques(q, qd, qdd, coulomb)
            md = drives.actuator_rates(qd)
            slope = drives.viscous + drives.coulomb * _coulomb_slope(drives, md, coulomb)
            # A^-T diag(slope) A^-1 per state; springs K on the diagonal
            dfric = np.einsum("ai,na,aj->nij", drives.A_inv, slope, drives.A_inv)
            S = getattr(drives, "S", None)
            if S is not None and S.shape[0]:  # [friction.NAME] terms along v = S qd
                v = drives.along_rates(qd)
                along = drives.along_viscous + drives.along_coulomb * _coulomb_slope(
                    drives, v, coulomb, drives.along_width
                )
                dfric = dfric + np.einsum("ti,nt,tj->nij", S, along, S)
            dtau[dof:] += dfric.transpose(2, 0, 1)
            dtau[:dof] += np.diag(drives.stiffness)[:, None, :]
        # tangent (k, n, i) -> (n, i, k)
        dtau_dq = dtau[:dof].transpose(1, 2, 0)
        dtau_dqd = dtau[dof:].transpose(1, 2, 0)
        return tau, np.ascontiguousarray(dtau_dq), np.ascontiguousarray(dtau_dqd), B

    def forward_dynamics(self, q, qd, tau, omega0=None, omegadot0=None, pdd0=None, coulomb="sign"):
        """(qdd, d qdd / dq, d qdd / dqd, d qdd / dtau = B^-1), shapes (N, dof), (N, dof, dof).

        qdd is the forward dynamics with the same Coulomb shape; the derivatives are those of
        the implicit function tau = ID(q, qd, qdd).
        """
        qdd = self.forward_accelerations(q, qd, tau, omega0, omegadot0, pdd0, coulomb)
        _, dq, dqd, B = self.inverse_dynamics(q, qd, qdd, omega0, omegadot0, pdd0, coulomb)
        B_inv = np.linalg.inv(B)
        B_inv = 0.5 * (B_inv + B_inv.transpose(0, 2, 1))
        return qdd, -B_inv @ dq, -B_inv @ dqd, B_inv

    def forward_accelerations(
        self, q, qd, tau, omega0=None, omegadot0=None, pdd0=None, coulomb="sign"
    ):
        """qdd = B^-1 (tau - ID(q, qd, 0)), shape (N, dof), with the base motion and Coulomb
        shape given (one batched pass for the bias, B from the unit accelerations)."""
        dyn = self.dynamics
        bias = dyn.rigid_inverse_dynamics(q, qd, np.zeros_like(q), omega0, omegadot0, pdd0)
        if dyn.drives is not None:
            bias = bias + dyn.drives.friction(qd, coulomb) + dyn.drives.springs(q)
        B = dyn.mass_matrix(q)
        return np.linalg.solve(B, (tau - bias)[..., None])[..., 0]


def state_space(dqdd_dq, dqdd_dqd, dqdd_dtau):
    """(A, B) of x = [q; qd] from the forward dynamics' derivatives, (..., dof, dof) each.

    Returns
    -------
    A : ndarray, shape (..., 2 dof, 2 dof)
    B : ndarray, shape (..., 2 dof, dof)
    """
    dof = dqdd_dq.shape[-1]
    lead = dqdd_dq.shape[:-2]
    A = np.zeros(lead + (2 * dof, 2 * dof))
    A[..., :dof, dof:] = np.eye(dof)
    A[..., dof:, :dof] = dqdd_dq
    A[..., dof:, dof:] = dqdd_dqd
    B = np.zeros(lead + (2 * dof, dof))
    B[..., dof:, :] = dqdd_dtau
    return A, B


def discretize(A, B, dt: float):
    """The zero-order-hold discretisation of xdot = A x + B u over a step ``dt``.

    [[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt) (exact for an input held over the step).

    Parameters
    ----------
    A : ndarray, shape (..., n, n)
    B : ndarray, shape (..., n, m)
    dt : float
        Seconds, finite and > 0.

    Returns
    -------
    Ad : ndarray, shape (..., n, n)
    Bd : ndarray, shape (..., n, m)
    """
    from scipy.linalg import expm

    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a number of seconds, got {dt!r}") from None
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be finite and > 0, got {dt}")
    n, m = A.shape[-1], B.shape[-1]
    lead = A.shape[:-2]
    M = np.zeros(lead + (n + m, n + m))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    flat = M.reshape(-1, n + m, n + m)
    E = np.stack([expm(dt * block) for block in flat]).reshape(M.shape)
    return E[..., :n, :n], E[..., :n, n:]
