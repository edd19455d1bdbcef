"""A stand-in regressor, used only until ``Robot.regressor`` lands on main.

Newton-Euler is linear in each body's (m, m c, I about the frame origin): a column of the
regressor is the torque of a robot whose only nonzero parameter is that one. Built from
dataclasses.replace on the numeric row parameters, independent of any regressor code.
"""

from __future__ import annotations

import dataclasses

import numpy as np

NAMES = ("m", "mx", "my", "mz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")


def _skew_sq(c):
    return c @ c * np.eye(3) - np.outer(c, c)


def _unit_rows(row, k):
    """(mass, com, inertia about COM) whose standard parameters are e_k (k in 0..9)."""
    if k == 0:
        return 1.0, np.zeros(3), np.zeros((3, 3)), None
    if k <= 3:
        c = np.eye(3)[k - 1]
        # m = 1, c = e: Y_m + Y_mc_e; subtract Y_m afterwards; I_O = 0
        return 1.0, c, -_skew_sq(c), 0
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    i, j = pairs[k - 4]
    E = np.zeros((3, 3))
    E[i, j] = E[j, i] = 1.0
    return 0.0, np.zeros(3), E, None


def standin_regressor(robot, q, qd, qdd):
    """(N * dof, 10 * bodies) with rows sample-major; columns body by body, NAMES order."""
    dyn = robot._dynamics
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    n = q.shape[0]
    saved = dyn.params
    zero = [
        dataclasses.replace(p, mass=0.0, com=np.zeros(3), inertia=np.zeros((3, 3))) for p in saved
    ]
    cols = []
    try:
        for b in range(len(saved)):
            base_col = None
            for k in range(10):
                m, c, I, sub = _unit_rows(saved[b], k)
                params = list(zero)
                params[b] = dataclasses.replace(saved[b], mass=m, com=c, inertia=I)
                dyn.params = tuple(params)
                tau = dyn.inverse_dynamics(q, qd, qdd)
                if k == 0:
                    base_col = tau
                if sub is not None:
                    tau = tau - base_col
                cols.append(tau.reshape(-1))
    finally:
        dyn.params = saved
    return np.stack(cols, axis=1).reshape(n * robot.dof, -1)


def standin_parameters(robot):
    return tuple(f"{j.name}.{k}" for j in robot.joints for k in NAMES)


def standin_vector(robot):
    out = []
    for p in robot._params:
        c = np.asarray(p.com)
        I_o = np.asarray(p.inertia) + p.mass * _skew_sq(c)
        out += [
            p.mass,
            *(p.mass * c),
            I_o[0, 0],
            I_o[1, 1],
            I_o[2, 2],
            I_o[0, 1],
            I_o[0, 2],
            I_o[1, 2],
        ]
    return np.array(out)


class StandinBase:
    def __init__(self, robot, rng=None):
        rng = rng or np.random.default_rng(1)
        n = 60
        q = rng.uniform(-np.pi, np.pi, (n, robot.dof))
        qd = rng.uniform(-2, 2, (n, robot.dof))
        qdd = rng.uniform(-4, 4, (n, robot.dof))
        Y = _regressor(robot, q, qd, qdd)
        import scipy.linalg

        _, R, P = scipy.linalg.qr(Y, mode="economic", pivoting=True)
        d = np.abs(np.diag(R))
        r = int(np.sum(d > 1e-8 * d[0]))
        self.columns = np.sort(P[:r])
        self._robot = robot
        names = standin_parameters(robot)
        self.names = tuple(names[i] for i in self.columns)
        K, *_ = np.linalg.lstsq(Y[:, self.columns], Y, rcond=None)
        K[np.abs(K) < 1e-9] = 0.0
        self.K = K
        self.expressions = None

    def regressor(self, q, qd, qdd):
        return _regressor(self._robot, q, qd, qdd)[:, self.columns]


def _regressor(robot, q, qd, qdd):
    if hasattr(type(robot), "regressor") and not _patched:
        return robot.regressor(q, qd, qdd)
    return standin_regressor(robot, q, qd, qdd)


_patched = False


def install(monkeypatch):
    """Give Robot the regressor API if main does not have it yet."""
    import dhdyn

    global _patched
    if hasattr(dhdyn.Robot, "base_parameters"):
        return False
    if hasattr(dhdyn.Robot, "regressor"):
        monkeypatch.setattr(
            dhdyn.Robot, "base_parameters", lambda self: StandinBase(self), raising=False
        )
        return True
    _patched = True
    monkeypatch.setattr(dhdyn.Robot, "parameters", property(standin_parameters), raising=False)
    monkeypatch.setattr(dhdyn.Robot, "parameter_vector", standin_vector, raising=False)
    monkeypatch.setattr(dhdyn.Robot, "regressor", standin_regressor, raising=False)
    monkeypatch.setattr(
        dhdyn.Robot, "base_parameters", lambda self: StandinBase(self), raising=False
    )
    return True
