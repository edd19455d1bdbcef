"""The estimates of a fit from its sufficient statistics: least squares and the consistent fit.

The statistics are, per coordinate j, the triangular factor R_j of the QR decomposition of
[W_j | tau_j], accumulated chunk by chunk (:func:`statistics`); :func:`least_squares` gives the
OLS or WLS base parameters with their covariance, :func:`consistent_parameters` the physically
consistent (and, with :class:`dhdyn.identification.bounds.Bounds`, plausible) standard
parameters by a semidefinite program. The methods are described in
:mod:`dhdyn.identification.fit`, which runs them and re-exports these names.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from dhdyn.model.inertial import pseudo_inertia

if TYPE_CHECKING:
    from dhdyn.identification.bounds import Bounds
    from dhdyn.identification.data import Samples
    from dhdyn.identification.structure import ParameterStructure

CHUNK_SAMPLES = 4096
# The data must excite every base parameter: beyond this cond(W) the fit is refused.
MAX_CONDITION = 1e10
DEFAULT_PRIOR_WEIGHT = 1e-3
# WLS: the noise per coordinate from the OLS residual, then re-estimated from the weighted one
WLS_ITERATIONS = 3


# --- sufficient statistics ----------------------------------------------------------------
@dataclass
class Statistics:
    """Per coordinate, the R factor of [W_j | tau_j] and the number of equations n_j."""

    R: np.ndarray  # (dof, b + 1, b + 1)
    counts: np.ndarray  # (dof,)

    @property
    def n_params(self) -> int:
        return self.R.shape[1] - 1


def triangular(stack: np.ndarray, width: int) -> np.ndarray:
    """The (width, width) R factor of a stack of rows (zero-padded when there are few)."""
    R = scipy.linalg.qr(stack, mode="r", check_finite=False)[0]
    out = np.zeros((width, width))
    out[: R.shape[0]] = R[:width]
    return out


def chunk_rows(base_regressor, q, qd, qdd, tau, keep) -> np.ndarray:
    """[W_j | tau_j] for one chunk, shape (dof, n, b + 1); left-out equations are zero rows."""
    n, dof = q.shape
    W = base_regressor(q, qd, qdd).reshape(n, dof, -1)
    Z = np.concatenate([W, tau[:, :, None]], axis=2) * keep[:, :, None]
    return Z.transpose(1, 0, 2)


def statistics(base, samples: Samples, chunk: int = CHUNK_SAMPLES) -> Statistics:
    """Accumulate the per-coordinate R factors over ``samples``, ``chunk`` samples at a time."""
    n, dof = samples.q.shape
    R = None
    for start in range(0, n, chunk):
        sl = slice(start, start + chunk)
        Z = chunk_rows(
            base.regressor,
            samples.q[sl],
            samples.qd[sl],
            samples.qdd[sl],
            samples.tau[sl],
            samples.keep[sl],
        )
        width = Z.shape[2]
        if R is None:
            R = np.zeros((dof, width, width))
        for j in range(dof):
            R[j] = triangular(np.vstack([R[j], Z[j]]), width)
    return Statistics(R, samples.keep.sum(axis=0))


# --- the estimates ------------------------------------------------------------------------
@dataclass
class Estimate:
    values: np.ndarray
    covariance: np.ndarray
    sigma: np.ndarray  # (dof,) noise estimate per coordinate
    condition_number: float
    weights: np.ndarray  # (dof,) the weights 1 / sigma_j the estimate used (1 for ols)


def _solve(Rs: np.ndarray, weights: np.ndarray):
    """Least squares from per-coordinate factors with row weights: beta, R11, r12, rss."""
    b = Rs.shape[1] - 1
    R = triangular(np.vstack([w * Rj for w, Rj in zip(weights, Rs, strict=True)]), b + 1)
    R11, r12 = R[:b, :b], R[:b, b]
    d = np.abs(np.diag(R11))
    if d.min() <= 0:
        cond = math.inf
    else:
        s = np.linalg.svd(R11, compute_uv=False)
        cond = s[0] / s[-1]
    if not cond < MAX_CONDITION:
        raise ValueError(
            f"the runs do not excite every base parameter (condition number {cond:.3g}); "
            "use an excitation trajectory (dhdyn excite) or more runs"
        )
    beta = scipy.linalg.solve_triangular(R11, r12)
    return beta, R11, cond


def _residual_sq(Rj: np.ndarray, beta: np.ndarray) -> float:
    """||W_j beta - tau_j||^2 from the factor of [W_j | tau_j]."""
    return float(np.sum((Rj @ np.append(beta, -1.0)) ** 2))


def least_squares(stats: Statistics, method: str = "ols") -> Estimate:
    """OLS or WLS base parameters with their covariance."""
    dof = stats.R.shape[0]
    b = stats.n_params
    n = int(stats.counts.sum())
    if n <= b:
        raise ValueError(f"{n} equations for {b} base parameters: more samples are needed")
    ones = np.ones(dof)
    beta, R11, cond = _solve(stats.R, ones)
    rss = np.array([_residual_sq(Rj, beta) for Rj in stats.R])
    inv_R = scipy.linalg.solve_triangular(R11, np.eye(b))
    # per coordinate, the equations' share of the b degrees of freedom (Gautier)
    dof_j = np.maximum(stats.counts - b * stats.counts / n, 1.0)
    sigma_j = np.sqrt(rss / dof_j)
    if method == "ols":
        sigma2 = rss.sum() / (n - b)
        cov = sigma2 * inv_R @ inv_R.T
        # the covariance uses the pooled sigma (OLS's model); the noise reported is each
        # coordinate's own residual standard deviation
        return Estimate(beta, cov, sigma_j, cond, ones)
    beta_w = beta
    for _ in range(WLS_ITERATIONS):  # re-estimate each coordinate's noise from the WLS residual
        rss = np.array([_residual_sq(Rj, beta_w) for Rj in stats.R])
        sigma_j = np.sqrt(rss / dof_j)
        if np.any(sigma_j <= 0):
            raise ValueError("a coordinate's residual is exactly zero: WLS weights are undefined")
        weights = 1.0 / sigma_j
        beta_w, R11w, _ = _solve(stats.R, weights)
    inv_Rw = scipy.linalg.solve_triangular(R11w, np.eye(b))
    return Estimate(beta_w, inv_Rw @ inv_Rw.T, sigma_j, cond, weights)


def nearest_consistent(pi: np.ndarray) -> np.ndarray:
    """A body's ten parameters with the negative eigenvalues of its pseudo-inertia set to 0
    (the nearest positive semidefinite J in the Frobenius norm); ``pi`` itself, shape (10,),
    when J is positive semidefinite already."""
    w, V = np.linalg.eigh(pseudo_inertia(pi))
    if w.min() >= 0:
        return pi
    J = (V * np.maximum(w, 0.0)) @ V.T
    sigma = J[:3, :3]
    I = np.trace(sigma) * np.eye(3) - sigma  # Sigma = tr(I)/2 E - I, inverted
    return np.array([J[3, 3], *J[:3, 3], I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])


def consistency_constraints(x, structure: ParameterStructure, bounds) -> list:
    """The cvxpy constraints of the consistent fit on the standard parameters ``x``: every
    body's pseudo-inertia positive semidefinite, the non-negative terms, the bounds."""
    import cvxpy as cp

    constraints = []
    for _, k in structure.bodies:
        m, hx, hy, hz, xx, yy, zz, xy, xz, yz = (x[k + i] for i in range(10))
        half = (xx + yy + zz) / 2
        J = cp.bmat(
            [
                [half - xx, -xy, -xz, hx],
                [-xy, half - yy, -yz, hy],
                [-xz, -yz, half - zz, hz],
                [hx, hy, hz, m],
            ]
        )
        constraints.append(J >> 0)
    if structure.nonnegative:
        constraints.append(x[list(structure.nonnegative)] >= 0)
    if bounds is not None:
        constraints += bounds.constraints(x, structure)
    return constraints


class ConsistentProblem:
    """The consistent fit's semidefinite program for one model (``K``, ``structure``,
    ``bounds``, ``b`` base parameters), its data as cvxpy parameters: min ||D x - d||^2 over
    the constraints, D = [R11 K; sqrt(lambda) I], d = [r12; sqrt(lambda) pi_0]. cvxpy
    canonicalises it once (its parameters are DPP) and each solve only sets D and d: the lag
    choice solves it once per lag tried, where rebuilding it each time cost 1.3 s of the
    1.4 s of a solve."""

    def __init__(self, K: np.ndarray, structure: ParameterStructure, bounds, b: int):
        import cvxpy as cp

        p = K.shape[1]
        self.key = (K.shape, b)
        self.x = x = cp.Variable(p)
        self.D = cp.Parameter((b + p, p))
        self.d = cp.Parameter(b + p)
        constraints = consistency_constraints(x, structure, bounds)
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.D @ x - self.d)), constraints)


def consistent_parameters(
    stats: Statistics,
    weights: np.ndarray,
    K: np.ndarray,
    structure: ParameterStructure,
    prior: np.ndarray | None,
    prior_weight: float = DEFAULT_PRIOR_WEIGHT,
    bounds: Bounds | None = None,
    problem: ConsistentProblem | None = None,
) -> tuple[np.ndarray, dict]:
    """The physically consistent standard parameters, a semidefinite program (cvxpy, Clarabel).

    With ``bounds`` (:class:`Bounds`), also plausible: per body a mass range, the centre of
    mass in a box (lo m <= m c <= hi m), the mass inside a bounding ellipsoid (tr(J Q) >= 0,
    the density realisability condition of Wensing, Kim and Slotine 2017, linear in J), the
    total mass at most a limit: all linear in the parameters, so the problem stays convex.
    ``problem``: a :class:`ConsistentProblem` of the same K, structure and bounds to solve
    (the lag choice's repeated fits); None builds the program with the data as constants.

    Returns
    -------
    pi : ndarray, shape (p,)
    info : dict
        ``status``, ``solve_time`` (s), ``objective``, ``lambda``.
    """
    import cvxpy as cp

    b = stats.n_params
    p = K.shape[1]
    R = triangular(np.vstack([w * Rj for w, Rj in zip(weights, stats.R, strict=True)]), b + 1)
    R11, r12 = R[:b, :b], R[:b, b]
    A = R11 @ K
    # the data term in the units of the noise (the weights are 1 / sigma_j: a change of the
    # fit by one standard deviation changes it by 1), so that the solver's absolute tolerances
    # (1e-8) lie far below what the data resolve. Scaled to ||R11|| = 1 instead, the optimum's
    # excess residual is ~1e-8 itself on a long run, and the solver stops a few per cent of it
    # short of the optimum (a 5599-sample PSM run: 2 % above its minimum).
    eig_min = float(np.linalg.svd(R11, compute_uv=False)[-1] ** 2)
    lam = prior_weight * eig_min
    if problem is None:  # one solve: the data as constants (cvxpy's direct path is faster)
        x = cp.Variable(p)
        objective = cp.sum_squares(A @ x - r12)
        if prior is not None:
            objective = objective + lam * cp.sum_squares(x - prior)
        else:  # a tiny pull towards zero only makes the null-space directions unique
            objective = objective + 1e-6 * lam * cp.sum_squares(x)
        constraints = consistency_constraints(x, structure, bounds)
        problem = cp.Problem(cp.Minimize(objective), constraints)
    else:  # the same objective, lambda ||x - prior||^2 as rows of D and d
        if problem.key != (K.shape, b):
            raise ValueError(f"the problem is of {problem.key}, the statistics of {(K.shape, b)}")
        x = problem.x
        if prior is not None:
            pull, target = math.sqrt(lam), math.sqrt(lam) * np.asarray(prior, dtype=float)
        else:
            pull, target = math.sqrt(1e-6 * lam), np.zeros(p)
        problem.D.value = np.vstack([A, pull * np.eye(p)])
        problem.d.value = np.concatenate([r12, target])
        problem = problem.problem
    started = time.perf_counter()
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise RuntimeError(f"the consistent fit failed in the solver: {exc}") from None
    solve_time = time.perf_counter() - started
    if problem.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise RuntimeError(f"the consistent fit did not converge (solver status {problem.status})")
    pi = np.asarray(x.value, dtype=float)
    # an interior-point solution meets x >= 0 to the solver's tolerance (-1e-14, say): a rotor
    # inertia or friction of that size is zero, and the robot file's loader refuses negatives
    nonnegative = list(structure.nonnegative)
    pi[nonnegative] = np.maximum(pi[nonnegative], 0.0)
    # and a pseudo-inertia J >= 0 to it (a thin-rod body's smallest eigenvalue -1e-7, say,
    # whose inertia about the centre of mass the robot-file writer would refuse)
    for _, k in structure.bodies:
        pi[k : k + 10] = nearest_consistent(pi[k : k + 10])
    if bounds is not None:  # and a drive range's end the same way
        bounds.clip_drives(pi, structure)
    return pi, {
        "status": problem.status,
        "solve_time": solve_time,
        "objective": float(problem.value),
        "lambda": lam,
    }
