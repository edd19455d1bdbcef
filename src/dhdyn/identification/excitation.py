"""Excitation trajectories: periodic finite Fourier series optimised for identification.

Each coordinate follows the finite Fourier series of Swevers, Ganseman, Tukel, De Schutter and
Van Brussel, "Optimal robot excitation and identification", IEEE T-RA 13(5), 1997, eq. (9):

    q_i(t)   = q0_i + sum_l  a_il / (w_f l) sin(w_f l t) - b_il / (w_f l) cos(w_f l t)
    qd_i(t)  =        sum_l  a_il cos(w_f l t) + b_il sin(w_f l t)
    qdd_i(t) =        sum_l -a_il w_f l sin(w_f l t) + b_il w_f l cos(w_f l t)

with l = 1..L and w_f = 2 pi / period. The trajectory is periodic, so a run can repeat it and
average, and it is linear in its coefficients x_i = (q0_i, a_i1..a_iL, b_i1..b_iL): the
position, velocity and acceleration limits, sampled densely over one period, are linear
inequalities A x <= c, and the start at rest (qd(0) = qdd(0) = 0) is two linear equalities per
coordinate. The cost is log cond(W), W the base regressor stacked over samples of one period;
it is minimised by SLSQP (scipy) from the best of several random feasible starts.
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from dhdyn.identification.blas import with_one_blas_thread
from dhdyn.identification.fit import base_regressor_for
from dhdyn.simulation.trajectories import Reference

# Limits used where the robot file gives none (per coordinate kind), and the share of each
# position range kept clear of the limits.
DEFAULT_POSITION = {"revolute": (-math.pi / 2, math.pi / 2), "prismatic": (-0.05, 0.05)}
DEFAULT_VELOCITY = {"revolute": 1.0, "prismatic": 0.1}  # rad/s, m/s
DEFAULT_ACCELERATION = {"revolute": 2.0, "prismatic": 0.5}  # rad/s^2, m/s^2
POSITION_MARGIN = 0.05
# SLSQP budget; cost evaluations are one base-regressor batch each
MAX_ITERATIONS = 60
MAX_HARMONICS = 20
MAX_SAMPLES = 2000


@dataclass(frozen=True)
class CoordinateLimits:
    """Limits one excitation keeps to, with where each number came from."""

    lower: float
    upper: float
    velocity: float
    acceleration: float
    source: str  # e.g. "file: position, velocity; default: acceleration"


class FourierTrajectory(Reference):
    """A periodic finite-Fourier-series trajectory (Swevers et al. 1997, eq. 9).

    Parameters
    ----------
    period : float
        Seconds, positive (w_f = 2 pi / period).
    offset : array_like, shape (dof,)
        q0, the mean position.
    a, b : array_like, shape (dof, L)
        Sine and cosine coefficients of the velocity (rad/s or m/s).
    coordinates : sequence of str, optional

    Examples
    --------
    >>> traj = FourierTrajectory(2.0, [0.0], [[0.5]], [[0.0]])
    >>> q, qd, qdd = traj.evaluate(0.0)
    >>> float(qd[0])
    0.5
    """

    name = "excitation"

    def __init__(self, period: float, offset, a, b, coordinates=None):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"excitation period must be a positive number of seconds: {period}")
        self.period = float(period)
        self.offset = np.atleast_1d(np.asarray(offset, dtype=float))
        self.a = np.atleast_2d(np.asarray(a, dtype=float))
        self.b = np.atleast_2d(np.asarray(b, dtype=float))
        self.dof = self.offset.shape[0]
        if self.a.shape != self.b.shape or self.a.shape[0] != self.dof:
            raise ValueError(
                f"excitation coefficients a {self.a.shape} and b {self.b.shape} must both have "
                f"shape ({self.dof}, harmonics)"
            )
        for name, arr in (("offset", self.offset), ("a", self.a), ("b", self.b)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"excitation {name} contains NaN or inf")
        self.coordinates = tuple(coordinates) if coordinates is not None else None

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def frequency(self) -> float:
        """The fundamental w_f, rad/s."""
        return 2 * math.pi / self.period

    def evaluate(self, t):
        """q, qd, qdd at ``t``: shape (dof,) each for a scalar t, (T, dof) for t of shape (T,)."""
        t, scalar = self._times(t)
        Pq, Pv, Pa = basis(t, self.period, self.harmonics)
        x = coefficients(self.offset, self.a, self.b)  # (dof, 1 + 2L)
        q, qd, qdd = Pq @ x.T, Pv @ x.T, Pa @ x.T
        return (q[0], qd[0], qdd[0]) if scalar else (q, qd, qdd)

    def sample(self, rate: float, periods: int = 1):
        """Times and states at ``rate`` Hz over whole periods: t (T,), q, qd, qdd (T, dof)."""
        n = max(int(round(self.period * periods * rate)), 2)
        t = np.arange(n) / rate
        return (t, *self.evaluate(t))

    # --- files ----------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the coefficients as TOML (reload with :meth:`load`)."""
        path = Path(path)
        lines = [
            "# dhdyn excitation trajectory (Swevers et al. 1997 finite Fourier series)",
            f"period = {self.period!r}",
        ]
        if self.coordinates is not None:
            lines.append("coordinates = [" + ", ".join(f'"{c}"' for c in self.coordinates) + "]")
        lines.append("offset = " + _toml_list(self.offset))
        lines.append("a = [" + ", ".join(_toml_list(r) for r in self.a) + "]")
        lines.append("b = [" + ", ".join(_toml_list(r) for r in self.b) + "]")
        path.write_text("\n".join(lines) + "\n")
        return path

    @classmethod
    def load(cls, path) -> FourierTrajectory:
        """Read a trajectory written by :meth:`save`."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
            return cls(
                data["period"], data["offset"], data["a"], data["b"], data.get("coordinates")
            )
        except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not an excitation trajectory file ({exc})") from None


def _toml_list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def coefficients(offset, a, b) -> np.ndarray:
    """Per coordinate x_i = (q0_i, a_i1..a_iL, b_i1..b_iL), shape (dof, 1 + 2L)."""
    return np.column_stack([np.asarray(offset)[:, None], a, b])


def basis(t, period: float, harmonics: int):
    """Matrices P with q = P x_i, qd, qdd likewise; each of shape (T, 1 + 2L)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    wf = 2 * math.pi / period
    ell = np.arange(1, harmonics + 1)
    arg = wf * t[:, None] * ell
    s, c = np.sin(arg), np.cos(arg)
    ones, zeros = np.ones((t.shape[0], 1)), np.zeros((t.shape[0], 1))
    Pq = np.hstack([ones, s / (wf * ell), -c / (wf * ell)])
    Pv = np.hstack([zeros, c, s])
    Pa = np.hstack([zeros, -s * wf * ell, c * wf * ell])
    return Pq, Pv, Pa


def excitation_limits(robot, overrides=None) -> list[CoordinateLimits]:
    """The limits an excitation keeps to: the file's ``[limits.COORD]``, defaults elsewhere.

    Parameters
    ----------
    robot : dhdyn.Robot
    overrides : mapping of str to mapping, optional
        Per coordinate ``{"position": (lo, hi), "velocity": v, "acceleration": a}``.

    Returns
    -------
    list of CoordinateLimits, one per coordinate
    """
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(robot.coordinates)
    if unknown:
        raise ValueError(f"limits given for unknown coordinates: {', '.join(sorted(unknown))}")
    out = []
    for name, kind in zip(robot.coordinates, robot.model.coordinate_kinds, strict=True):
        spec = robot.model.limits.get(name)
        given = overrides.get(name, {})
        bad = set(given) - {"position", "velocity", "acceleration"}
        if bad:
            raise ValueError(f"limits of {name}: unknown keys {', '.join(sorted(bad))}")
        source = {"file": [], "default": [], "given": []}
        if "position" in given:
            lo, hi = (float(v) for v in given["position"])
            source["given"].append("position")
        elif spec is not None and spec.lower is not None and spec.upper is not None:
            lo, hi = spec.lower, spec.upper
            source["file"].append("position")
        else:
            lo, hi = DEFAULT_POSITION[kind]
            source["default"].append("position")
        if "velocity" in given:
            v = float(given["velocity"])
            source["given"].append("velocity")
        elif spec is not None and spec.velocity is not None:
            v = spec.velocity
            source["file"].append("velocity")
        else:
            v = DEFAULT_VELOCITY[kind]
            source["default"].append("velocity")
        if "acceleration" in given:
            acc = float(given["acceleration"])
            source["given"].append("acceleration")
        else:
            acc = DEFAULT_ACCELERATION[kind]
            source["default"].append("acceleration")
        if not (np.isfinite([lo, hi, v, acc]).all() and hi > lo and v > 0 and acc > 0):
            raise ValueError(
                f"limits of {name}: need lower < upper and positive velocity and acceleration, "
                f"got position ({lo}, {hi}), velocity {v}, acceleration {acc}"
            )
        text = "; ".join(f"{k}: {', '.join(v)}" for k, v in source.items() if v)
        out.append(CoordinateLimits(float(lo), float(hi), float(v), float(acc), text))
    return out


@dataclass
class Excitation:
    """An optimised excitation: the trajectory and how it was found.

    Attributes
    ----------
    trajectory : FourierTrajectory
    limits : list of CoordinateLimits
    condition_number : float
        cond(W) of the stacked base regressor over ``samples`` states of one period.
    initial_condition_number : float
        The same for the best random start, before the optimisation.
    samples : int
    history : list of float
        cond(W) after each SLSQP iteration.
    wall_time : float
        Seconds.
    message : str
        The optimiser's.
    """

    trajectory: FourierTrajectory
    limits: list
    condition_number: float
    initial_condition_number: float
    samples: int
    history: list = field(default_factory=list)
    wall_time: float = 0.0
    message: str = ""

    def evaluate(self, t):
        return self.trajectory.evaluate(t)


@with_one_blas_thread
def excitation(
    robot,
    *,
    period: float = 10.0,
    harmonics: int = 5,
    samples: int = 100,
    limits=None,
    starts: int = 8,
    max_iterations: int = MAX_ITERATIONS,
    seed: int = 0,
    backend: str | None = None,
    progress=None,
) -> Excitation:
    """An excitation trajectory minimising the condition number of the base regressor.

    Parameters
    ----------
    robot : dhdyn.Robot
    period : float, optional
        Seconds of one period (w_f = 2 pi / period); default 10 s.
    harmonics : int, optional
        L, terms of the series (Swevers et al. use 5).
    samples : int, optional
        States of one period at which the regressor is stacked for the cost.
    limits : mapping, optional
        Overrides per coordinate, see :func:`excitation_limits`; where neither these nor the
        file give a limit, the defaults of this module hold (revolute: position +-pi/2 rad,
        velocity 1 rad/s, acceleration 2 rad/s^2; prismatic: +-0.05 m, 0.1 m/s, 0.5 m/s^2).
        Positions keep 5 % of their range clear of each end.
    starts : int, optional
        Random feasible starts; the best one is optimised.
    max_iterations : int, optional
        SLSQP iterations.
    seed : int, optional
        Seed of the random starts (another seed, another trajectory: use one for a
        validation run).
    backend : {"auto", "numpy", "compiled"}, optional
        The regressor's, as for :func:`dhdyn.identify` (compiled: ~10x faster iterations).
    progress : callable, optional
        Called as ``progress(iteration, condition_number)``.

    Returns
    -------
    Excitation
        Its trajectory is inside the limits on a grid 4x finer than the one optimised on.
    """
    _check_arguments(harmonics, samples, period, starts)
    started = time.perf_counter()
    lims = excitation_limits(robot, limits)
    dof, L = robot.dof, harmonics
    nx = 1 + 2 * L
    base = base_regressor_for(robot, backend)
    t_cost = np.arange(samples) * period / samples
    Cq, Cv, Ca = basis(t_cost, period, L)
    # constraint grid: enough points per period of the highest harmonic
    n_grid = max(8 * L * 4, 64)
    Gq, Gv, Ga = basis(np.arange(n_grid) * period / n_grid, period, L)

    A_ub, c_ub = _limit_constraints(lims, Gq, Gv, Ga, dof, nx)
    A_eq = _rest_constraints(L, dof, nx)

    cost, gradient = _cost_and_gradient(base, Cq, Cv, Ca, dof, nx, samples)
    rng = np.random.default_rng(seed)
    best_x, best_cost = _best_start(rng, starts, cost, lims, L, Gq, Gv, Ga, A_eq)
    initial = math.exp(best_cost)
    history = []

    def callback(x):
        history.append(math.exp(cost(x)))
        if progress is not None:
            progress(len(history), history[-1])

    res = _optimise(cost, gradient, best_x, A_ub, c_ub, A_eq, max_iterations, callback)
    x = res.x if np.all(np.isfinite(res.x)) and cost(res.x) <= best_cost else best_x
    x = _feasible(x, lims, L, period, dof, nx)
    X = x.reshape(dof, nx)
    traj = FourierTrajectory(period, X[:, 0], X[:, 1 : 1 + L], X[:, 1 + L :], robot.coordinates)
    return Excitation(
        trajectory=traj,
        limits=lims,
        condition_number=math.exp(cost(x)),
        initial_condition_number=initial,
        samples=samples,
        history=history,
        wall_time=time.perf_counter() - started,
        message=str(res.message),
    )


def _check_arguments(harmonics, samples, period, starts) -> None:
    """Refuse harmonics, samples, period or starts out of their ranges."""
    if not (isinstance(harmonics, int) and 1 <= harmonics <= MAX_HARMONICS):
        raise ValueError(f"harmonics must be an integer in 1..{MAX_HARMONICS}, got {harmonics}")
    if not (isinstance(samples, int) and 10 <= samples <= MAX_SAMPLES):
        raise ValueError(f"samples must be an integer in 10..{MAX_SAMPLES}, got {samples}")
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period must be a positive number of seconds, got {period}")
    if not (isinstance(starts, int) and starts >= 1):
        raise ValueError(f"starts must be a positive integer, got {starts}")


def _log_cond(W):
    """log cond(W) for W of shape (..., rows, b), from the eigenvalues of W^T W."""
    G = np.swapaxes(W, -1, -2) @ W
    eig = np.linalg.eigvalsh(G)
    lo = np.maximum(eig[..., 0], eig[..., -1] * 1e-30)
    return 0.5 * np.log(eig[..., -1] / lo)


def _cost_and_gradient(base, Cq, Cv, Ca, dof, nx, samples):
    """The cost, log cond of the base regressor stacked on the cost grid (bases Cq, Cv, Ca),
    of the coefficients x, and its forward-difference gradient."""

    def states(x):
        X = x.reshape(dof, nx)
        return Cq @ X.T, Cv @ X.T, Ca @ X.T

    def cost(x):
        return float(_log_cond(base.regressor(*states(x))))

    def gradient(x):
        # forward differences, every perturbed trajectory in one batched regressor call
        h = 1e-6 * max(1.0, float(np.abs(x).max()))
        X = np.vstack([x[None, :], x[None, :] + h * np.eye(x.size)])
        qs = [np.concatenate([states(xk)[j] for xk in X]) for j in range(3)]
        W = base.regressor(*qs).reshape(X.shape[0], samples * dof, -1)
        costs = _log_cond(W)
        return (costs[1:] - costs[0]) / h

    return cost, gradient


def _best_start(rng, starts, cost, lims, L, Gq, Gv, Ga, A_eq):
    """The cheapest of ``starts`` random feasible starts, and its cost."""
    best_x, best_cost = None, np.inf
    for _ in range(starts):
        x = _random_start(rng, lims, L, Gq, Gv, Ga, A_eq)
        c = cost(x)
        if c < best_cost:
            best_x, best_cost = x, c
    return best_x, best_cost


def _optimise(cost, gradient, x0, A_ub, c_ub, A_eq, max_iterations, callback):
    """SLSQP from x0 under A_ub x <= c_ub and A_eq x = 0: scipy's result."""
    return minimize(
        cost,
        x0,
        jac=gradient,
        method="SLSQP",
        constraints=[
            {"type": "ineq", "fun": lambda x: c_ub - A_ub @ x, "jac": lambda x: -A_ub},
            {"type": "eq", "fun": lambda x: A_eq @ x, "jac": lambda x: A_eq},
        ],
        options={"maxiter": int(max_iterations), "ftol": 1e-6},
        callback=callback,
    )


def _limit_constraints(lims, Gq, Gv, Ga, dof, nx):
    """A x <= c for the sampled position, velocity and acceleration limits."""
    blocks, rhs = [], []
    for i, lim in enumerate(lims):
        margin = POSITION_MARGIN * (lim.upper - lim.lower)
        for P, lo, hi in (
            (Gq, lim.lower + margin, lim.upper - margin),
            (Gv, -lim.velocity, lim.velocity),
            (Ga, -lim.acceleration, lim.acceleration),
        ):
            block = np.zeros((2 * P.shape[0], dof * nx))
            block[: P.shape[0], i * nx : (i + 1) * nx] = P
            block[P.shape[0] :, i * nx : (i + 1) * nx] = -P
            blocks.append(block)
            rhs.append(np.concatenate([np.full(P.shape[0], hi), np.full(P.shape[0], -lo)]))
    return np.vstack(blocks), np.concatenate(rhs)


def _rest_constraints(L, dof, nx):
    """qd(0) = sum_l a_il = 0 and qdd(0) = w_f sum_l l b_il = 0 for every coordinate."""
    A = np.zeros((2 * dof, dof * nx))
    ell = np.arange(1, L + 1)
    for i in range(dof):
        A[2 * i, i * nx + 1 : i * nx + 1 + L] = 1.0
        A[2 * i + 1, i * nx + 1 + L : (i + 1) * nx] = ell
    return A


def _random_start(rng, lims, L, Gq, Gv, Ga, A_eq):
    """Random coefficients at rest at t = 0, scaled to fill ~80 % of the tightest limit."""
    dof, nx = len(lims), 1 + 2 * L
    X = np.zeros((dof, nx))
    ell = np.arange(1, L + 1)
    for i, lim in enumerate(lims):
        a = rng.normal(size=L) / ell
        b = rng.normal(size=L) / ell
        a -= a.mean()  # sum a = 0
        b -= ell * (ell @ b) / (ell @ ell)  # sum l b = 0
        X[i, 1:] = np.concatenate([a, b])
        q_osc, v, acc = Gq @ X[i], Gv @ X[i], Ga @ X[i]
        half = (1 - 2 * POSITION_MARGIN) * (lim.upper - lim.lower) / 2
        scale = min(
            half / max(np.ptp(q_osc) / 2, 1e-12),
            lim.velocity / max(np.abs(v).max(), 1e-12),
            lim.acceleration / max(np.abs(acc).max(), 1e-12),
        )
        X[i, 1:] *= 0.8 * scale
        q_osc = Gq @ X[i]
        X[i, 0] = 0.5 * (lim.upper + lim.lower) - 0.5 * (q_osc.max() + q_osc.min())
    return X.reshape(-1)


def _feasible(x, lims, L, period, dof, nx, refine: int = 4):
    """Shrink each coordinate's oscillation until it keeps the limits on a finer grid."""
    n = max(8 * L * 4, 64) * refine
    Fq, Fv, Fa = basis(np.arange(n) * period / n, period, L)
    X = x.reshape(dof, nx).copy()
    for i, lim in enumerate(lims):
        margin = 0.5 * POSITION_MARGIN * (lim.upper - lim.lower)  # half the margin: slack
        for _ in range(50):
            q, v, acc = Fq @ X[i], Fv @ X[i], Fa @ X[i]
            ok = (
                q.min() >= lim.lower + margin
                and q.max() <= lim.upper - margin
                and np.abs(v).max() <= lim.velocity
                and np.abs(acc).max() <= lim.acceleration
            )
            if ok:
                break
            centre = 0.5 * (q.max() + q.min())
            X[i, 1:] *= 0.98
            X[i, 0] += (
                0.5 * (lim.upper + lim.lower) - centre
                if not (lim.lower + margin <= centre <= lim.upper - margin)
                else 0.0
            )
    return X.reshape(-1)
