"""Reference trajectories in joint (coordinate) space: q_r(t), qd_r(t), qdd_r(t).

A reference is any object with a ``name`` and ``evaluate(t) -> (q, qd, qdd)``; ``t`` is a
scalar (arrays of shape (dof,)) or an array of shape (T,) (arrays of shape (T, dof)).
"""

from __future__ import annotations

import numpy as np


def _vector(name: str, value, dof: int | None = None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (dof is not None and arr.shape[0] != dof):
        want = f"({dof},)" if dof is not None else "(dof,)"
        raise ValueError(f"{name} must have shape {want}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


class Reference:
    """Base class: ``evaluate`` does the work, ``__call__`` is an alias."""

    name = "reference"

    def evaluate(self, t):
        raise NotImplementedError

    def __call__(self, t):
        return self.evaluate(t)

    @staticmethod
    def _times(t):
        t = np.asarray(t, dtype=float)
        return t.reshape(-1), t.ndim == 0


class Quintic(Reference):
    """Point-to-point move with zero velocity and acceleration at both ends.

    q_r(t) = q_start + (q_goal - q_start) s(tau), tau = (t - t_start) / duration clipped to
    [0, 1], s = 10 tau^3 - 15 tau^4 + 6 tau^5 (the quintic with s(0) = 0, s(1) = 1 and
    s' = s'' = 0 at both ends; Siciliano et al., Robotics, sec. 4.2.1). Before ``t_start`` the
    reference holds ``q_start``, after ``t_start + duration`` it holds ``q_goal``.

    Parameters
    ----------
    q_start, q_goal : array_like, shape (dof,)
    duration : float
        Seconds, positive.
    t_start : float, optional
    """

    name = "quintic"

    def __init__(self, q_start, q_goal, duration: float, t_start: float = 0.0):
        self.q_start = _vector("q_start", q_start)
        self.q_goal = _vector("q_goal", q_goal, self.q_start.shape[0])
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(
                f"quintic duration must be a positive number of seconds, got {duration}"
            )
        self.duration = float(duration)
        self.t_start = float(t_start)
        self.dof = self.q_start.shape[0]

    def evaluate(self, t):
        """q, qd, qdd at ``t``: shape (dof,) each for a scalar t, (T, dof) for t of shape (T,)."""
        t, scalar = self._times(t)
        T = self.duration
        tau = np.clip((t - self.t_start) / T, 0.0, 1.0)
        inside = ((t - self.t_start) > 0) & ((t - self.t_start) < T)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = np.where(inside, 30 * tau**2 * (1 - tau) ** 2 / T, 0.0)
        dds = np.where(inside, 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2, 0.0)
        delta = self.q_goal - self.q_start
        q = self.q_start + s[:, None] * delta
        qd = ds[:, None] * delta
        qdd = dds[:, None] * delta
        return (q[0], qd[0], qdd[0]) if scalar else (q, qd, qdd)


class Sinusoid(Reference):
    """q_r(t) = center + amplitude sin(2 pi frequency t + phase), per coordinate.

    Parameters
    ----------
    center, amplitude : array_like, shape (dof,)
    frequency : float or array_like, shape (dof,)
        Hz.
    phase : float or array_like, shape (dof,), optional
        rad.
    """

    name = "sine"

    def __init__(self, center, amplitude, frequency, phase=0.0):
        self.center = _vector("center", center)
        self.dof = self.center.shape[0]
        self.amplitude = _vector("amplitude", amplitude, self.dof)
        self.frequency = _vector("frequency", np.broadcast_to(frequency, (self.dof,)), self.dof)
        self.phase = _vector("phase", np.broadcast_to(phase, (self.dof,)), self.dof)

    def evaluate(self, t):
        """q, qd, qdd at ``t``: shape (dof,) each for a scalar t, (T, dof) for t of shape (T,)."""
        t, scalar = self._times(t)
        w = 2 * np.pi * self.frequency
        arg = w * t[:, None] + self.phase
        q = self.center + self.amplitude * np.sin(arg)
        qd = self.amplitude * w * np.cos(arg)
        qdd = -self.amplitude * w**2 * np.sin(arg)
        return (q[0], qd[0], qdd[0]) if scalar else (q, qd, qdd)


class Hold(Reference):
    """A constant set point: q_r = q, qd_r = qdd_r = 0."""

    name = "hold"

    def __init__(self, q):
        self.q = _vector("q", q)
        self.dof = self.q.shape[0]

    def evaluate(self, t):
        t, scalar = self._times(t)
        q = np.broadcast_to(self.q, (t.shape[0], self.dof)).copy()
        zeros = np.zeros_like(q)
        return (q[0], zeros[0], zeros[0]) if scalar else (q, zeros, zeros.copy())
