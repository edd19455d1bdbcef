"""Simulated measurements with known parameters, shared by the identification tests.

Torques are the model's own inverse dynamics on an analytic trajectory (exact q, qd, qdd) plus
Gaussian noise of a joint torque sensor: TORQUE_NOISE (N m), about 0.1 % of the PUMA's
shoulder torques, the order of a strain-gauge joint torque sensor's resolution.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from dhdyn.identification import FourierTrajectory, Run
from dhdyn.identification.excitation import _random_start, basis, excitation_limits

TORQUE_NOISE = 0.02

COUPLED = """
[transmission]
actuators = ["m1", "m2"]
coordinates_from_actuators = [[1, 0], [0.5, 0.8]]

[drives.m1]
viscous = "0.2"
coulomb = "0.1"

[drives.m2]
viscous = "0.1"
coulomb = "0.05"
"""


def coupled_robot_text(extra: str = "") -> str:
    """planar-2r with a coupled transmission (q2 = 0.5 m1 + 0.8 m2) and actuator friction,
    named ``coupled``, with ``extra`` TOML after it."""
    from importlib.resources import files

    text = (files("dhdyn") / "models" / "planar-2r.toml").read_text()
    return text.replace('name = "planar-2r"', 'name = "coupled"') + COUPLED + extra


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


# --- statistical bands ----------------------------------------------------------------------
# Every band below follows from the statistic's distribution under the model the tests simulate
# (Gaussian torque noise of known sigma, a linear model in the base parameters). FALSE_ALARM is
# the chance that a correct implementation fails one assertion on an unlucky seed; an assertion
# over k quantities at once uses FALSE_ALARM / k for each (Bonferroni).
FALSE_ALARM = 1e-3


def chi2_interval(dof: float, false_alarm: float = FALSE_ALARM) -> tuple[float, float]:
    """Two-sided interval that a chi-square variable with ``dof`` degrees of freedom leaves with
    probability ``false_alarm``."""
    return chi2.ppf(false_alarm / 2, dof), chi2.ppf(1 - false_alarm / 2, dof)


def noise_ratio_band(dof, false_alarm: float = FALSE_ALARM) -> tuple[np.ndarray, np.ndarray]:
    """Band of sigma_hat / sigma for residual standard deviations with ``dof`` residual degrees
    of freedom each (sigma_hat^2 dof / sigma^2 ~ chi2(dof)), Bonferroni over the entries."""
    dof = np.atleast_1d(np.asarray(dof, dtype=float))
    lo, hi = chi2_interval(dof, false_alarm / dof.size)
    return np.sqrt(lo / dof), np.sqrt(hi / dof)


def residual_dof(fit) -> np.ndarray:
    """Residual degrees of freedom behind ``fit.sigma``, per coordinate n_j - b n_j / n under
    every method (each coordinate's share of the b parameters, as the fit uses; OLS reports
    each coordinate's noise too, its covariance uses the pooled one)."""
    b, n, dof = len(fit.names), fit.equations, len(fit.sigma)
    return np.full(dof, (n - b) / dof)


def validation_statistics(fit, run, noise) -> np.ndarray:
    """Per coordinate j, e_j^T (sigma_j^2 I + W_j C W_j^T)^-1 e_j for the prediction error
    e = fit.predict(run) - run.tau on a run independent of the fit.

    The error is the validation run's own noise plus the fit's parameter error seen through that
    run's regressor, W_j (beta_hat - beta): Gaussian with that covariance, so each statistic is
    chi2(T) for T samples. A poorly excited direction makes W_j C W_j^T large and the RMS error
    exceed the noise, correctly; a wrong prediction or a covariance that understates the
    uncertainty makes the statistic too large, and one that overstates it too small.
    """
    from dhdyn.identification.fit import base_of

    base = base_of(fit.source)
    W = base.regressor(run.q, run.qd, run.qdd)
    T, dof = run.q.shape
    W = W.reshape(T, dof, -1)
    e = fit.predict(run) - run.tau
    noise = np.broadcast_to(np.asarray(noise, dtype=float), (dof,))
    out = np.empty(dof)
    for j in range(dof):
        S = noise[j] ** 2 * np.eye(T) + W[:, j] @ fit.covariance @ W[:, j].T
        out[j] = e[:, j] @ np.linalg.solve(S, e[:, j])
    return out


def model_error_bound(fit, run, false_alarm: float = FALSE_ALARM, draws: int = 4000) -> float:
    """Upper (1 - false_alarm) quantile of the RMS of W (beta_hat - beta) on ``run`` when the
    parameter error is N(0, fit.covariance): how far the prediction may be from the noise-free
    torques. A generalised chi-square, so its quantile is drawn by Monte Carlo (seeded)."""
    from dhdyn.identification.fit import base_of

    W = base_of(fit.source).regressor(run.q, run.qd, run.qdd)
    L = np.linalg.cholesky(fit.covariance + 1e-300 * np.eye(len(fit.names)))
    deltas = L @ np.random.default_rng(12345).normal(size=(len(fit.names), draws))
    rms = np.sqrt(np.mean((W @ deltas) ** 2, axis=0))
    return float(np.quantile(rms, 1 - false_alarm))
