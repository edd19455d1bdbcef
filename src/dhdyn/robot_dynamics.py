"""The dynamics methods of :class:`dhdyn.Robot` (the facade, split by what it computes).

``DynamicsMethods`` is one of the bases of :class:`dhdyn.robot.Robot`; it is not used on its
own. Its methods check their arrays and call the build in use (``self._fast``: compiled or
straight-line Python, chosen by :mod:`dhdyn.codegen.choice`) or the NumPy path
(``self._dynamics``), both made by ``Robot``: inverse and forward dynamics, the partition
B, C, phi, g, drives and friction, energies, derivatives and linearisation, the regressor and
the base parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dhdyn.lazy import lazy_module
from dhdyn.states import check_batch as _check_batch
from dhdyn.states import check_states
from dhdyn.states import check_vector3 as _check_vector3

# Imported on first use, not by `import dhdyn` (ARCHITECTURE.md, "Imports"):
derivatives = lazy_module("dhdyn.dynamics.derivatives")  # start-up: the dual-number passes
regressor = lazy_module("dhdyn.dynamics.regressor")  # start-up: the regressor, for identification
base_parameters = lazy_module("dhdyn.dynamics.base_parameters")  # start-up: SciPy


@dataclass(frozen=True)
class BaseMotion:
    """Motion of the base frame 0, in frame 0 (the notes' omega_0, omegadot_0, pdd_0).

    Each field is a vector of shape (3,) or a batch of shape (N, 3). Gravity is added to the
    linear acceleration by the dynamics (pdd_0 - g).
    """

    angular_velocity: object = (0.0, 0.0, 0.0)
    angular_acceleration: object = (0.0, 0.0, 0.0)
    linear_acceleration: object = (0.0, 0.0, 0.0)


class DynamicsMethods:
    """The dynamics of a :class:`dhdyn.Robot`; every array argument takes one state, shape
    (dof,), or a batch, shape (N, dof), and the result has the matching shape."""

    def _states(self, **named):
        checked = {k: check_states(k, v, self.dof) for k, v in named.items()}
        return _check_batch(checked)

    def _with_base(self, base: BaseMotion | None, states: dict):
        """Checked states and base motion; a batch of base motions broadcasts single states."""
        arrays, batched = self._states(**states)
        if base is None:
            return arrays, (None, None, None), batched
        if not isinstance(base, BaseMotion):
            raise ValueError("base must be a dhdyn.BaseMotion")
        fields = ("angular_velocity", "angular_acceleration", "linear_acceleration")
        n = arrays[0].shape[0]
        if not batched:
            sizes = {
                np.shape(getattr(base, f))[0] for f in fields if np.ndim(getattr(base, f)) == 2
            }
            if sizes:  # several sizes: the check below names the one that does not fit
                n = max(sizes)
                arrays = [np.broadcast_to(a, (n, a.shape[1])) for a in arrays]
                batched = True
        vectors = tuple(_check_vector3(f"base.{f}", getattr(base, f), n) for f in fields)
        return arrays, vectors, batched

    @staticmethod
    def _out(arr, batched):
        return arr if batched else arr[0]

    def inverse_dynamics(self, q, qd, qdd, base: BaseMotion | None = None):
        """Generalized forces tau-bar = J^T tau on the coordinates, plus what the file's
        drives add (rotor inertia, friction with sign Coulomb terms, springs;
        docs/robot-file-drives.md).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional
            Motion of frame 0; gravity is added to it. A batch of base motions, shape (N, 3),
            with a single state gives N results.

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
        """
        if base is None and self._fast is not None:  # it checks its arguments as below
            return self._fast.inverse_dynamics(q, qd, qdd)
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        return self._out(self._dynamics.inverse_dynamics(q, qd, qdd, w0, wd0, a0), batched)

    def joint_torques(self, q, qd, qdd, base: BaseMotion | None = None):
        """Torque (or force) of every DH row, before the coupling projection.

        Returns
        -------
        ndarray, shape (joints,) or (N, joints)
            Fixed rows give zero.
        """
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        return self._out(self._dynamics.joint_torques(q, qd, qdd, w0, wd0, a0), batched)

    def mass_matrix(self, q):
        """B(q), full and symmetric, shape (dof, dof) or (N, dof, dof); with drives it
        includes the reflected rotor inertia A^-T diag(rotor_inertia) A^-1."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.mass_matrix(q)
        (q,), batched = self._states(q=q)
        return self._out(self._dynamics.mass_matrix(q), batched)

    def coriolis_matrix(self, q, qd):
        """C(q, qd) from the Christoffel symbols (Bdot - 2C is skew-symmetric).

        Returns
        -------
        ndarray, shape (dof, dof) or (N, dof, dof)
        """
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.coriolis_matrix(q, qd)
        (q, qd), batched = self._states(q=q, qd=qd)
        return self._out(self._dynamics.coriolis_matrix(q, qd), batched)

    def velocity_torques(self, q, qd):
        """phi(q, qd) = C(q, qd) qd, shape (dof,) or (N, dof)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.velocity_torques(q, qd)
        (q, qd), batched = self._states(q=q, qd=qd)
        return self._out(self._dynamics.velocity_torques(q, qd), batched)

    def gravity_torques(self, q):
        """g(q), shape (dof,) or (N, dof): gravity, and the springs' stiffness * (q - rest)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.gravity_torques(q)
        (q,), batched = self._states(q=q)
        return self._out(self._dynamics.gravity_torques(q), batched)

    def forward_dynamics(self, q, qd, tau):
        """Accelerations qdd = B^-1 (tau - phi - g - friction), shape (dof,) or (N, dof).

        The exact inverse of ``inverse_dynamics`` (Coulomb friction with ``sign``; the
        simulation smooths it, see docs/robot-file-drives.md)."""
        if self._fast is not None:  # it checks its arguments as below
            return self._fast.forward_dynamics(q, qd, tau)
        (q, qd, tau), batched = self._states(q=q, qd=qd, tau=tau)
        return self._out(self._dynamics.forward_dynamics(q, qd, tau), batched)

    def friction_torques(self, qd):
        """Friction on the coordinates, A^-T (Fv md + Fc sign(md) + Fo) with md = A^-1 qd.

        The effort that overcomes friction (it enters ``inverse_dynamics`` with a plus sign;
        the Robotics Toolbox's ``friction`` is its negative). Zero without ``[drives]``.

        Parameters
        ----------
        qd : array_like, shape (dof,) or (N, dof)

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
        """
        (qd,), batched = self._states(qd=qd)
        return self._out(self._dynamics.friction_torques(qd), batched)

    def actuator_torques(self, q, qd, qdd, base: BaseMotion | None = None):
        """Actuator efforts tau_m = A^T tau, tau the full ``inverse_dynamics``.

        With q = A m (``[transmission]``), this is A^T tau_rigid plus the actuator-side rotor
        inertia, friction and A^T of the springs; without a transmission it equals
        ``inverse_dynamics``.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional

        Returns
        -------
        ndarray, shape (dof,) or (N, dof)
            In the order of ``robot.actuators``.
        """
        tau = self.inverse_dynamics(q, qd, qdd, base=base)
        drives = self._dynamics.drives
        return tau if drives is None else drives.actuator_efforts(tau)

    @property
    def actuators(self) -> tuple[str, ...]:
        """Actuator names: the ``[transmission]``'s, else the coordinates'."""
        spec = self.model.drives
        return spec.actuators if spec is not None else self.coordinates

    @property
    def coordinates_from_actuators(self) -> np.ndarray:
        """A with q = A m, shape (dof, dof) (the identity without ``[transmission]``)."""
        drives = self._dynamics.drives
        return np.eye(self.dof) if drives is None else drives.A.copy()

    def kinetic_energy(self, q, qd):
        """0.5 qd^T B(q) qd, shape () or (N,)."""
        (q, qd), batched = self._states(q=q, qd=qd)
        B = self._dynamics.mass_matrix(q)
        return self._out(0.5 * np.einsum("ni,nij,nj->n", qd, B, qd), batched)

    def potential_energy(self, q):
        """-sum m_i g . p_Ci + 1/2 sum K (q - rest)^2: gravity (zero at the base origin) and
        springs; shape () or (N,)."""
        (q,), batched = self._states(q=q)
        world = self._kinematics.world(q)
        g = np.asarray(self.gravity)
        total = np.zeros(q.shape[0])
        for (R, p), row in zip(world, self._kinematics.params, strict=True):
            if row.mass:
                com = p + np.einsum("nij,j->ni", R, row.com)
                total -= row.mass * com @ g
        if self._dynamics.drives is not None:
            total += self._dynamics.drives.spring_energy(q)
        return self._out(total, batched)

    # --- derivatives and linearisation (dhdyn.dynamics.derivatives) --------------------------
    @cached_property
    def _derivatives(self):
        return derivatives.DynamicsDerivatives(self._dynamics)

    def inverse_dynamics_derivatives(
        self, q, qd, qdd, base: BaseMotion | None = None, coulomb: str = "sign", space="coordinates"
    ):
        """d tau / dq, d tau / dqd and d tau / dqdd (= B) of ``inverse_dynamics``, analytical
        (forward mode through the Newton-Euler recursion, docs/derivatives.md).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional
        coulomb : {"sign", "smooth"}
            Coulomb friction as in ``inverse_dynamics`` (``sign``, whose derivative is taken
            as 0) or as the simulation smooths it (tanh(md / coulomb_width)).
        space : {"coordinates", "actuators"}
            ``actuators``: the derivatives of ``actuator_torques`` (tau_m = A^T tau) with
            respect to the actuator positions, rates and accelerations m = A^-1 q (the state
            is still given in coordinates): A^T (d tau / dq) A, and so on.

        Returns
        -------
        dtau_dq, dtau_dqd, dtau_dqdd : ndarray, shape (dof, dof) or (N, dof, dof)
            Entry (i, j) is d tau_i / d q_j (the layout of Pinocchio's
            ``computeRNEADerivatives``).

        Notes
        -----
        After ``robot.compile(functions=("rnea_derivatives",))`` the compiled C computes it
        where it computes the same (no ``base``, sign Coulomb friction); docs/derivatives.md.
        """
        fast = self._compiled_derivatives("rnea_derivatives", base, coulomb)
        if fast is not None:  # it checks its arguments as below; shaped as they were given
            return self._in_space(space, fast(q, qd, qdd), forward=False)
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        _, *out = self._derivatives.inverse_dynamics(q, qd, qdd, w0, wd0, a0, coulomb)
        return tuple(self._out(d, batched) for d in self._in_space(space, out, forward=False))

    def forward_dynamics_derivatives(
        self, q, qd, tau, base: BaseMotion | None = None, coulomb: str = "sign", space="coordinates"
    ):
        """d qdd / dq, d qdd / dqd and d qdd / dtau (= B^-1) of ``forward_dynamics``.

        From the inverse dynamics' derivatives at qdd = forward_dynamics(q, qd, tau):
        d qdd / dq = -B^-1 d tau / dq, d qdd / dqd = -B^-1 d tau / dqd.

        Parameters
        ----------
        q, qd, tau : array_like, shape (dof,) or (N, dof)
        base, coulomb : as for :meth:`inverse_dynamics_derivatives`
        space : {"coordinates", "actuators"}
            ``actuators``: d mdd / dm, d mdd / dmd, d mdd / dtau_m with m = A^-1 q,
            tau = A^-T tau_m (inputs still in coordinates).

        Returns
        -------
        dqdd_dq, dqdd_dqd, dqdd_dtau : ndarray, shape (dof, dof) or (N, dof, dof)

        Notes
        -----
        Compiled where :meth:`inverse_dynamics_derivatives` is.
        """
        fast = self._compiled_derivatives("forward_dynamics_derivatives", base, coulomb)
        if fast is not None:  # it checks its arguments as below; shaped as they were given
            return self._in_space(space, fast(q, qd, tau), forward=True)
        (q, qd, tau), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, tau=tau))
        _, *out = self._derivatives.forward_dynamics(q, qd, tau, w0, wd0, a0, coulomb)
        return tuple(self._out(d, batched) for d in self._in_space(space, out, forward=True))

    def _in_space(self, space: str, out, forward: bool) -> tuple:
        """The three derivatives ``out`` in ``space``: as they are in coordinates; in actuator
        space (q = A m) A^T D A of tau's (``forward`` False), A^-1 D A, A^-1 D A and
        A^-1 D A^-T of qdd's."""
        A = self._space(space)
        if A is None:
            return tuple(out)
        if not forward:
            return tuple(A.T @ d @ A for d in out)
        A_inv = np.linalg.inv(A)
        return (A_inv @ out[0] @ A, A_inv @ out[1] @ A, A_inv @ out[2] @ A_inv.T)

    def _compiled_derivatives(self, name: str, base, coulomb: str):
        """The build's ``name`` (``rnea_derivatives`` or ``forward_dynamics_derivatives``)
        where the robot's methods use a build that has it (``robot.compile(functions=
        ("rnea_derivatives",))``) and it computes what the NumPy path would here: no base
        motion, sign Coulomb friction (or ``smooth`` on a model without Coulomb friction,
        where the two agree); else None. It starts no build."""
        in_use = self.__dict__.get("_in_use")
        fast = None if in_use is None else in_use.fast
        if fast is None or base is not None:
            return None
        if coulomb != "sign" and not (coulomb == "smooth" and not self._has_coulomb):
            return None
        return getattr(fast, name, None)

    @cached_property
    def _has_coulomb(self) -> bool:
        drives = self._dynamics.drives
        return drives is not None and bool(
            np.any(drives.coulomb != 0) or np.any(drives.along_coulomb != 0)
        )

    def _space(self, space: str):
        """A of q = A m for ``space="actuators"`` (None for coordinates)."""
        if space == "coordinates":
            return None
        if space == "actuators":
            return self.coordinates_from_actuators
        raise ValueError(f"space must be 'coordinates' or 'actuators', not {space!r}")

    def linearize(self, q, qd, tau, dt: float | None = None, coulomb: str = "smooth"):
        """The state-space linearisation of the forward dynamics at an operating point.

        With x = [q; qd] and xdot = [qd; forward_dynamics(q, qd, tau)]:
        d xdot = A dx + B dtau, A = [[0, 1], [d qdd / dq, d qdd / dqd]], B = [[0], [B^-1]].
        With ``dt``, the discrete pair of a zero-order hold over ``dt``:
        x_{k+1} = Ad x_k + Bd u_k, [[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt).

        Parameters
        ----------
        q, qd, tau : array_like, shape (dof,) or (N, dof)
            The operating point (tau = inverse_dynamics(q, qd, 0) gives an equilibrium at
            qd = 0).
        dt : float, optional
            Sample time in seconds (> 0) for the discrete pair.
        coulomb : {"smooth", "sign"}
            ``smooth`` (default): the friction ``dhdyn.simulate`` integrates.

        Returns
        -------
        A : ndarray, shape (2 dof, 2 dof) or (N, 2 dof, 2 dof)
        B : ndarray, shape (2 dof, dof) or (N, 2 dof, dof)

        Notes
        -----
        Compiled where :meth:`forward_dynamics_derivatives` is (``coulomb="sign"``, or a model
        without Coulomb friction).
        """
        dq, dqd, dtau = self.forward_dynamics_derivatives(q, qd, tau, coulomb=coulomb)
        A, B = derivatives.state_space(dq, dqd, dtau)
        return (A, B) if dt is None else derivatives.discretize(A, B, dt)

    # --- identification: the regressor --------------------------------------------------------
    @cached_property
    def _regressor(self):
        return regressor.NumericRegressor(self.model)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Names of the standard parameters pi, in order: ``<row>.m``, ``<row>.mx``, ... (10 per
        DH row; see docs/identification.md)."""
        return regressor.parameter_names(self.model)

    def parameter_vector(self):
        """The robot file's standard parameters pi, shape (p,), in the order of ``parameters``."""
        return regressor.parameter_values(self.model)

    def regressor(self, q, qd, qdd, base: BaseMotion | None = None):
        """The regressor Y with ``inverse_dynamics(q, qd, qdd) = Y @ parameter_vector()``.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (dof,) or (N, dof)
        base : BaseMotion, optional

        Returns
        -------
        ndarray, shape (dof, p) or (N * dof, p)
            A batch is stacked state by state: rows ``k * dof .. k * dof + dof - 1`` are
            state k's coordinates, so ``Y @ pi`` reshaped to (N, dof) is the batch of tau.
        """
        (q, qd, qdd), (w0, wd0, a0), batched = self._with_base(base, dict(q=q, qd=qd, qdd=qdd))
        Y = self._regressor.regressor(q, qd, qdd, w0, wd0, a0)
        return Y.reshape(-1, Y.shape[-1]) if batched else Y[0]

    def base_parameters(self, n_states: int | None = None, seed: int = 0):
        """The base parameters: the combinations of ``parameters`` the torques determine.

        Returns
        -------
        dhdyn.dynamics.base_parameters.BaseParameters
            ``.names``, ``.expressions`` (sympy, in the standard parameters), ``.combination``
            (K, shape (b, p): pi_b = K pi), ``.values()`` and ``.regressor(q, qd, qdd)`` (Y_b,
            shape (dof, b) or (N * dof, b)).
        """
        return base_parameters.base_parameters(self, n_states=n_states, seed=seed)
