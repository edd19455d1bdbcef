"""Simulated measurements with known parameters, shared by the identification tests.

Torques are the model's own inverse dynamics on an analytic trajectory (exact q, qd, qdd) plus
Gaussian noise of a joint torque sensor: TORQUE_NOISE (N m), about 0.1 % of the PUMA's
shoulder torques, the order of a strain-gauge joint torque sensor's resolution.
"""

from __future__ import annotations

import numpy as np

from dhdyn.identification import FourierTrajectory, Run
from dhdyn.identification.excitation import _random_start, basis, excitation_limits

TORQUE_NOISE = 0.02


def trajectory(robot, seed: int, period: float = 6.0, harmonics: int = 4, shrink: float = 1.0):
    """A random feasible Fourier trajectory inside the robot's (default) limits."""
    lims = excitation_limits(robot)
    n = 64
    G = basis(np.arange(n) * period / n, period, harmonics)
    x = _random_start(np.random.default_rng(seed), lims, harmonics, *G, None)
    X = x.reshape(robot.dof, -1)
    X[:, 1:] *= shrink
    L = harmonics
    return FourierTrajectory(period, X[:, 0], X[:, 1 : 1 + L], X[:, 1 + L :], robot.coordinates)


def simulated_run(robot, traj, samples: int, noise=TORQUE_NOISE, seed: int = 0, name="sim"):
    t = np.arange(samples) * traj.period / samples
    q, qd, qdd = traj.evaluate(t)
    tau = robot.inverse_dynamics(q, qd, qdd)
    rng = np.random.default_rng(seed)
    noisy = tau + rng.normal(0.0, 1.0, tau.shape) * np.asarray(noise)
    return Run(t=t, q=q, tau=noisy, qd=qd, qdd=qdd, name=name), tau
