"""Controllers: callables ``(t, q, qd) -> tau`` on the generalized coordinates.

Any plain function with that signature is a controller (``tau`` of shape (dof,), in N m for
revolute and N for prismatic coordinates). The built-in ones are small classes with a ``name``
(shown in results and plots), an optional ``reference`` (recorded by the simulation) and a
``batch(t, q, qd)`` method that evaluates many samples at once (used to rebuild the torques at
the output times). Control laws from Siciliano et al., Robotics, sec. 8.5 (PD with gravity
compensation, eq. 8.51) and sec. 8.5.2 (inverse dynamics control, eqs. 8.57-8.58).
"""

from __future__ import annotations

import numpy as np

from dhdyn.simulation.trajectories import Hold, Reference


def _gains(name: str, value, dof: int) -> np.ndarray:
    arr = np.asarray(np.broadcast_to(np.asarray(value, dtype=float), (dof,)), dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return arr.copy()


def _reference(reference, q_desired, dof: int) -> Reference:
    if reference is not None and q_desired is not None:
        raise ValueError("give either a reference or q_desired, not both")
    if reference is None:
        return Hold(np.zeros(dof) if q_desired is None else q_desired)
    if not hasattr(reference, "evaluate"):
        raise ValueError("reference must have evaluate(t) -> (q, qd, qdd), e.g. a Quintic")
    return reference


class Controller:
    """Base class of the built-in controllers."""

    name = "controller"
    reference: Reference | None = None

    def __call__(self, t, q, qd):
        out = self.batch(np.asarray([t], dtype=float), np.asarray(q)[None], np.asarray(qd)[None])
        return out[0]

    def batch(self, t, q, qd):
        """Torques for samples: t (T,), q and qd (T, dof) -> (T, dof)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} '{self.name}'>"


class FreeMotion(Controller):
    """tau = 0: the arm moves under gravity and its own inertia."""

    name = "free"

    def __init__(self, robot):
        self.dof = robot.dof

    def batch(self, t, q, qd):
        return np.zeros((np.shape(q)[0], self.dof))


class GravityCompensation(Controller):
    """tau = g(q): an arm at rest stays at rest; a moving one keeps its kinetic energy."""

    name = "gravity"

    def __init__(self, robot):
        self.robot = robot

    def batch(self, t, q, qd):
        return self.robot.gravity_torques(q)


class _Tracking(Controller):
    """A controller that follows a reference with gains kp, kd (one per coordinate)."""

    def __init__(self, robot, reference=None, kp=100.0, kd=20.0, q_desired=None):
        self.robot = robot
        self.reference = _reference(reference, q_desired, robot.dof)
        self.kp = _gains("kp", kp, robot.dof)
        self.kd = _gains("kd", kd, robot.dof)


class PDGravity(_Tracking):
    """tau = Kp (q_r - q) + Kd (qd_r - qd) + g(q) (Siciliano eq. 8.51, with a moving reference).

    Parameters
    ----------
    robot : Robot
    reference : Reference, optional
        Default: hold ``q_desired`` (zeros if that is not given either).
    kp, kd : float or array_like, shape (dof,), optional
        N m/rad (N/m) and N m s/rad (N s/m). Default: scaled to the arm, Kp_i = wn^2 B_ii and
        Kd_i = 2 wn B_ii with B the mass matrix at the reference's start, so that each
        coordinate alone is critically damped at ``natural_frequency``. Gains of one size for
        all coordinates make a light wrist's loop a thousand times faster than the arm's, and
        the equations stiff.
    q_desired : array_like, shape (dof,), optional
    natural_frequency : float
        wn of the default gains, rad/s.
    """

    name = "pd"

    def __init__(
        self, robot, reference=None, kp=None, kd=None, q_desired=None, natural_frequency=10.0
    ):
        if kp is None or kd is None:
            wn = float(natural_frequency)
            if not (np.isfinite(wn) and wn > 0):
                raise ValueError(f"natural_frequency must be positive, got {natural_frequency!r}")
            ref = _reference(reference, q_desired, robot.dof)
            inertia = np.diagonal(robot.mass_matrix(ref.evaluate(0.0)[0])).copy()
            kp = wn**2 * inertia if kp is None else kp
            kd = 2.0 * wn * inertia if kd is None else kd
        super().__init__(robot, reference, kp, kd, q_desired)

    def batch(self, t, q, qd):
        q_r, qd_r, _ = self.reference.evaluate(np.asarray(t, dtype=float))
        return self.kp * (q_r - q) + self.kd * (qd_r - qd) + self.robot.gravity_torques(q)


class ComputedTorque(_Tracking):
    """Inverse dynamics control: tau = B(q) v + C(q, qd) qd + g(q) (Siciliano eqs. 8.57-8.58).

    v = qdd_r + Kd (qd_r - qd) + Kp (q_r - q), so the error obeys e'' + Kd e' + Kp e = 0
    when the model is exact; the defaults (Kp = wn^2, Kd = 2 wn, wn = 10 rad/s) damp it
    critically.

    Parameters
    ----------
    robot : Robot
    reference : Reference, optional
        Default: hold ``q_desired`` (zeros if that is not given either).
    kp, kd : float or array_like, shape (dof,)
        1/s^2 and 1/s.
    q_desired : array_like, shape (dof,), optional
    """

    name = "computed-torque"

    def batch(self, t, q, qd):
        q_r, qd_r, qdd_r = self.reference.evaluate(np.asarray(t, dtype=float))
        v = qdd_r + self.kd * (qd_r - qd) + self.kp * (q_r - q)
        return self.robot.inverse_dynamics(q, qd, v)


CONTROLLERS = {
    "free": FreeMotion,
    "gravity": GravityCompensation,
    "pd": PDGravity,
    "computed-torque": ComputedTorque,
}


def make_controller(name: str, robot, reference=None, **gains) -> Controller:
    """A built-in controller by name: ``free``, ``gravity``, ``pd``, ``computed-torque``.

    ``gains`` are the controller's keywords (``kp``, ``kd``, ``q_desired``, and
    ``natural_frequency`` for ``pd``). :func:`dhdyn.simulate` also takes these names as its
    ``controller`` argument.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    cls = CONTROLLERS[name]
    if cls in (FreeMotion, GravityCompensation):
        return cls(robot)
    return cls(robot, reference=reference, **gains)
