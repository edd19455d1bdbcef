"""Numeric rigid-body dynamics on batches of states, built on the Newton-Euler recursion.

The torques are those of :func:`dhdyn.dynamics.newton_euler.rnea`, the barycentric pass that
the generated code and the compiled build run too, with each link's inertia about its
reference point computed once per model (:func:`~dhdyn.dynamics.newton_euler.numeric_bodies`).

The partition of the course notes is done by zeroing inputs of the same recursion:
B(q) qdd with qd = 0 and no gravity, phi(q, qd) with qdd = 0 and no gravity, g(q) with
qd = qdd = 0. The mass matrix takes one pass per column (unit accelerations, all columns of all
states in one batched pass). The Coriolis matrix is the one of the Christoffel symbols: since
phi_i = sum_jk Gamma_ijk qd_j qd_k with Gamma symmetric in j, k, C = (1/2) d phi / d qd, and
because phi is exactly quadratic in qd, C e_j = (phi(qd + h e_j) - phi(qd - h e_j)) / (4 h)
holds for any h with no truncation error.
"""

from __future__ import annotations

import numpy as np

from dhdyn.dynamics.drives import NumericDrives
from dhdyn.dynamics.newton_euler import numeric_bodies, rnea
from dhdyn.errors import DhdynError
from dhdyn.model.parameters import NumericCoupling, numeric_parameters
from dhdyn.model.robot_model import RobotModel
from dhdyn.ops import NUMPY


class NumericDynamics:
    """Batched numeric dynamics of one model (its constants substituted).

    All methods take arrays with a leading batch axis: q, qd, qdd of shape (N, dof); the base
    motion vectors of shape (3,) or (N, 3). They return arrays with the same leading axis.
    A robot's is ``robot.numeric_dynamics``; its methods check their arguments, these do not.

    Attributes
    ----------
    model : RobotModel
    params : tuple of RowParameters
        One per DH row, numbers.
    bodies : list of (RowParameters, BodyParameters)
        Each row's link about its reference point Q (mass, first moment, inertia about Q),
        what :func:`~dhdyn.dynamics.newton_euler.rnea` takes.
    coupling : dhdyn.model.parameters.NumericCoupling
        q_joint(q) and its Jacobian dq_joint/dq.
    gravity : ndarray, shape (3,)
        In frame 0, m/s^2.
    drives : dhdyn.dynamics.drives.NumericDrives or None
        Rotor inertia, friction, springs and the transmission A; None without ``[drives]``.
    """

    def __init__(self, model: RobotModel):
        self.model = model
        self.params = numeric_parameters(model)
        self.bodies = numeric_bodies(model, self.params)
        self.coupling = NumericCoupling(model)
        self.gravity = np.asarray(model.gravity, dtype=float)
        self.drives = NumericDrives(model) if model.drives is not None else None

    # --- the recursion -----------------------------------------------------------------------
    def joint_torques(self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None, gravity=True):
        """Torque (force) of every DH row, shape (N, joints)."""
        qj = self.coupling.values(q)
        qdj = self.coupling.rates(q, qd)
        qddj = self.coupling.accelerations(q, qd, qdd)
        zeros = np.zeros(3)
        omega0 = zeros if omega0 is None else omega0
        omegadot0 = zeros if omegadot0 is None else omegadot0
        pdd0 = zeros if pdd0 is None else pdd0
        if gravity:
            pdd0 = pdd0 - self.gravity
        cols = range(self.model.n_joints)
        tau = rnea(
            self.model,
            self.bodies,
            [qj[:, i] for i in cols],
            [qdj[:, i] for i in cols],
            [qddj[:, i] for i in cols],
            np.broadcast_to(omega0, (q.shape[0], 3)),
            omegadot0,
            pdd0,
            NUMPY,
        )
        return np.stack([np.broadcast_to(t, (q.shape[0],)) for t in tau], axis=-1)

    def project(self, q, tau_joint):
        """Generalized forces J(q)^T tau_joint, shape (N, dof)."""
        J = self.coupling.jacobian(q)
        if J.ndim == 2:
            return tau_joint @ J
        return np.einsum("ni,nij->nj", tau_joint, J)

    def rigid_inverse_dynamics(
        self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None, gravity=True
    ):
        """J^T tau_joint of the rigid bodies alone, shape (N, dof)."""
        tau = self.joint_torques(q, qd, qdd, omega0, omegadot0, pdd0, gravity)
        return self.project(q, tau)

    def inverse_dynamics(self, q, qd, qdd, omega0=None, omegadot0=None, pdd0=None, gravity=True):
        """Everything the model holds: rigid bodies plus drives, friction and springs."""
        tau = self.rigid_inverse_dynamics(q, qd, qdd, omega0, omegadot0, pdd0, gravity)
        if self.drives is not None:
            tau = tau + self.drives.torques(q, qd, qdd)
        return tau

    def friction_torques(self, qd, coulomb: str = "sign"):
        """Friction on the coordinates, shape (N, dof) (zero without drives)."""
        if self.drives is None:
            return np.zeros_like(qd)
        return self.drives.friction(qd, coulomb)

    # --- the partition -----------------------------------------------------------------------
    def _unit_accelerations(self, q, qd=None, coulomb: str = "sign"):
        """B(q), and with ``qd`` also the bias phi + g, from one batched Newton-Euler pass.

        Per state: dof rows with qdd = e_j (no rate, no gravity), the columns of B; with ``qd``
        one more row with the state's rates, qdd = 0 and gravity as the base acceleration
        pdd_0 = -g. The drives add the reflected rotor inertia to B and friction and springs
        to the bias. Returns (B of shape (N, dof, dof), bias of shape (N, dof) or None).
        """
        n, dof = q.shape
        rows = dof + (qd is not None)
        q_all = np.repeat(q, rows, axis=0)
        qd_all = np.zeros_like(q_all)
        qdd_all = np.tile(np.eye(rows, dof), (n, 1))
        pdd0 = np.zeros((n * rows, 3))
        if qd is not None:
            qd_all[dof::rows] = qd
            pdd0[dof::rows] = -self.gravity
        out = self.rigid_inverse_dynamics(q_all, qd_all, qdd_all, None, None, pdd0, gravity=False)
        out = out.reshape(n, rows, dof)
        B = out[:, :dof, :].transpose(0, 2, 1)
        B = 0.5 * (B + B.transpose(0, 2, 1))
        bias = out[:, dof, :] if qd is not None else None
        if self.drives is not None:
            B = B + self.drives.rotor_matrix
            if qd is not None:
                bias = bias + self.drives.friction(qd, coulomb) + self.drives.springs(q)
        return B, bias

    def mass_matrix(self, q):
        """B(q), shape (N, dof, dof): column j is the torque of a unit acceleration of q_j."""
        return self._unit_accelerations(q)[0]

    def velocity_torques(self, q, qd):
        """phi(q, qd) = C(q, qd) qd, shape (N, dof)."""
        return self.rigid_inverse_dynamics(q, qd, np.zeros_like(q), gravity=False)

    def gravity_torques(self, q):
        """g(q), shape (N, dof): gravity and springs (the gradient of the potential energy)."""
        zeros = np.zeros_like(q)
        g = self.rigid_inverse_dynamics(q, zeros, zeros, gravity=True)
        if self.drives is not None:
            g = g + self.drives.springs(q)
        return g

    def coriolis_matrix(self, q, qd):
        """C(q, qd) of the Christoffel symbols, shape (N, dof, dof)."""
        n, dof = q.shape
        h = np.maximum(1.0, np.linalg.norm(qd, axis=1))  # scale of qd keeps rounding relative
        step = np.einsum("n,jk->njk", h, np.eye(dof))  # (N, dof, dof): row j is h e_j
        qd_plus = (qd[:, None, :] + step).reshape(n * dof, dof)
        qd_minus = (qd[:, None, :] - step).reshape(n * dof, dof)
        q_rep = np.repeat(q, dof, axis=0)
        phi = self.velocity_torques(np.vstack([q_rep, q_rep]), np.vstack([qd_plus, qd_minus]))
        diff = (phi[: n * dof] - phi[n * dof :]).reshape(n, dof, dof) / (4 * h[:, None, None])
        return diff.transpose(0, 2, 1)

    def forward_dynamics(self, q, qd, tau, coulomb: str = "sign"):
        """qdd = B^-1 (tau - phi - g - friction), by Cholesky factorisation; shape (N, dof).

        B and the bias come from one batched pass (:meth:`_unit_accelerations`). ``coulomb``:
        ``"sign"`` (the exact inverse of :meth:`inverse_dynamics`) or ``"smooth"`` (the
        simulation's tanh(md / coulomb_width)).
        """
        if q.shape[0] == 0:  # an empty batch (scipy's solve_triangular refuses it)
            return np.zeros((0, self.model.dof))
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
            B, bias = self._unit_accelerations(q, qd, coulomb)
        try:
            L = np.linalg.cholesky(B)
        except np.linalg.LinAlgError:
            raise DhdynError(
                f"{self.model.name}: the mass matrix is not positive definite at this state "
                "(a coordinate moves no mass?)"
            ) from None
        rhs = (tau - bias)[..., None]
        if not np.all(np.isfinite(rhs)):  # finite inputs whose velocity terms overflow
            raise DhdynError(
                f"{self.model.name}: the forward dynamics overflow at this state "
                "(velocities or torques too large for floats)"
            )
        # NumPy's batched solves on the two triangles (no scipy: importing it would add ~0.4 s
        # to the first call of a process)
        y = np.linalg.solve(L, rhs)
        return np.linalg.solve(L.transpose(0, 2, 1), y)[..., 0]
