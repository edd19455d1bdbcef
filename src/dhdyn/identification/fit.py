"""Least-squares and physically consistent fits of the base parameters to measured torques.

The data enter through sufficient statistics: per coordinate j, the triangular factor R_j of
the QR decomposition of [W_j | tau_j], W_j the base regressor's rows of coordinate j over all
kept samples. They are built chunk by chunk (R = qr([R; chunk])), so memory does not grow with
the run, and the Dask path (:mod:`dhdyn.identification.distributed`) computes the same factors
by tall-skinny QR. From them:

- ``ols``: beta = argmin ||W beta - tau||^2; sigma^2 = ||r||^2 / (n - b) and
  cov(beta) = sigma^2 (W^T W)^-1.
- ``wls``: each coordinate's equations weighted by 1 / sigma_j, sigma_j^2 = ||r_j||^2 /
  (n_j - b n_j / n) from the OLS residuals (Gautier and Poignet 2001), then twice more from the
  weighted fit's residuals (a quiet coordinate's residual is otherwise swamped by the errors
  the noisy ones leave in the shared parameters); cov(beta) = (W^T Sigma^-1 W)^-1.
- ``consistent``: the standard parameters pi themselves, minimising the weighted residual
  ||Sigma^-1/2 (W K pi - tau)||^2 (beta = K pi) plus, with a prior pi_0, the regularisation
  lambda ||pi - pi_0||^2, subject to every body's pseudo-inertia matrix being positive
  semidefinite (Wensing, Kim and Slotine, "Linear matrix inequalities for physically
  consistent inertial parameter identification", IEEE RA-L 3(1), 2018) and friction, rotor
  inertia and spring stiffness non-negative. A convex semidefinite program, solved by cvxpy
  with Clarabel. lambda is ``prior_weight`` times the smallest eigenvalue of the weighted
  W^T W, so the identifiable combinations move by a small part of their uncertainty while the
  unidentifiable ones follow the prior.

The reported standard deviations of a consistent fit are those of the WLS problem (exact
where no constraint is active).

The statistics and the estimates are :mod:`dhdyn.identification.estimation`, the plausibility
bounds :mod:`dhdyn.identification.bounds`; this module runs them and re-exports their names.
"""

from __future__ import annotations

import math
import time
import warnings
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from dhdyn.codegen.choice import backend_from, choose
from dhdyn.identification.blas import with_one_blas_thread
from dhdyn.identification.bounds import (  # noqa: F401 - re-exported
    ROBOT_FILE_BOUNDS,
    Bounds,
    resolve_bounds,
)
from dhdyn.identification.data import DEFAULT_MIN_VELOCITY, prepare
from dhdyn.identification.data import stack_runs as _stack
from dhdyn.identification.estimation import (  # noqa: F401 - re-exported
    CHUNK_SAMPLES,
    DEFAULT_PRIOR_WEIGHT,
    MAX_CONDITION,
    WLS_ITERATIONS,
    ConsistentProblem,
    Estimate,
    Statistics,
    chunk_rows,
    consistent_parameters,
    least_squares,
    statistics,
)
from dhdyn.identification.lag import (
    EFFORT_LAG_AUTO,
    choose_lags,
    lag_record,
    own_lags,
    resolve_effort_lag,
    shift_efforts,
)
from dhdyn.identification.loading import load_run
from dhdyn.identification.methods import (  # noqa: F401 - METHODS re-exported
    DEFAULT_METHOD,
    METHODS,
    method_named,
)
from dhdyn.identification.robot_file import identified_robot_data
from dhdyn.identification.run import Run
from dhdyn.identification.structure import (  # noqa: F401 - re-exported
    NONNEGATIVE_SUFFIXES,
    ParameterStructure,
    parameter_structure,
)
from dhdyn.io.robot_file_read import model_from_dict
from dhdyn.io.robot_file_write import write_toml
from dhdyn.model.inertial import inertial_from_parameters, pseudo_inertia
from dhdyn.robot import Robot

DEFAULT_FILTER_ORDER = 4
# Drive parameters (by name suffix) that physics keeps non-negative; offsets are free.
# A pseudo-inertia eigenvalue counts as non-negative down to -tol * (its largest + 1e-9).
CHECK_TOL = 1e-6


_BASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def base_of(robot):
    """``robot.base_parameters()``, computed once per robot object."""
    try:
        return _BASES[robot]
    except (KeyError, TypeError):
        base = robot.base_parameters()
        try:
            _BASES[robot] = base
        except TypeError:
            pass
        return base


class CompiledBase:
    """Y_b from the compiled regressor (generated C): ``Y[:, base.independent]``."""

    def __init__(self, base, fast):
        self._base = base
        self._fast = fast
        self.names = base.names
        self.combination = base.combination
        self.independent = list(base.independent)

    def regressor(self, q, qd, qdd):
        return self._fast.regressor(q, qd, qdd)[:, self.independent]

    def values(self, pi=None):
        return self._base.values(pi)


def base_regressor_for(robot, backend: str | None = None):
    """The base parameters with the fastest regressor the backend allows.

    The choice is :func:`dhdyn.codegen.choice.choose` (default ``$DHDYN_BACKEND``, else
    ``"auto"``): the compiled regressor (generated C, cached; built once if needed, a minute for
    a large arm), checked against NumPy first; NumPy when it cannot be had (``"auto"``) or when
    asked for (``"numpy"``); ``"compiled"`` raises when it cannot be had.
    """
    backend = backend_from(backend)
    base = base_of(robot)
    if backend == "numpy" or not hasattr(base, "independent"):
        return base
    fast, _ = choose(robot, backend, functions=("regressor",), methods=("regressor",))
    return base if fast is None else CompiledBase(base, fast)


def base_map(robot, base, n_states: int = 40, seed: int = 7) -> np.ndarray:
    """K with beta = K pi, shape (b, p): least squares of W_b K = Y over random states."""
    rng = np.random.default_rng(seed)
    dof = robot.dof
    q = rng.uniform(-math.pi, math.pi, (n_states, dof))
    qd = rng.normal(size=(n_states, dof))
    qdd = rng.normal(size=(n_states, dof))
    Y = robot.regressor(q, qd, qdd)
    Wb = base.regressor(q, qd, qdd)
    K, *_ = np.linalg.lstsq(Wb, Y, rcond=None)
    K[np.abs(K) < 1e-10 * max(1.0, np.abs(K).max())] = 0.0
    return K


# --- physical checks ----------------------------------------------------------------------
@dataclass(frozen=True)
class Check:
    """One physical check of a parameter set: ``ok`` and the number it rests on."""

    what: str
    ok: bool
    value: float
    detail: str


def physical_checks(pi: np.ndarray, structure: ParameterStructure) -> list[Check]:
    """Mass >= 0 and pseudo-inertia positive semidefinite per body; drive signs.

    Returns
    -------
    list of Check
    """
    out = []
    for name, k in structure.bodies:
        body = pi[k : k + 10]
        eig = np.linalg.eigvalsh(pseudo_inertia(body))
        tol = CHECK_TOL * (abs(eig).max() + 1e-9)
        out.append(Check(f"{name}: mass >= 0", body[0] >= -tol, float(body[0]), "kg"))
        out.append(
            Check(
                f"{name}: pseudo-inertia PSD",
                bool(eig.min() >= -tol),
                float(eig.min()),
                "smallest eigenvalue, kg m^2",
            )
        )
    for k in structure.nonnegative:
        out.append(Check(f"{structure.names[k]} >= 0", pi[k] >= -1e-9, float(pi[k]), ""))
    return out


# --- the result ---------------------------------------------------------------------------
@dataclass
class Fit:
    """An identification result.

    Attributes
    ----------
    method : str
        ``"ols"``, ``"wls"`` or ``"consistent"``.
    names : tuple of str
        The base parameters (``robot.base_parameters().names``).
    values, std : ndarray, shape (b,)
        Base-parameter estimates and their standard deviations.
    covariance : ndarray, shape (b, b)
    parameters : ndarray, shape (p,)
        Standard parameters pi (``source.parameters`` names): the consistent fit's own, or for
        least squares the prior (the file's values when none is given) moved along the base
        combinations only, pi_0 + K^+ (beta - K pi_0).
    K : ndarray, shape (b, p)
        beta = K pi.
    sigma : ndarray, shape (dof,)
        Noise estimate per coordinate (residual standard deviation), N m or N.
    condition_number : float
        cond(W) of the stacked base regressor of the fit's data.
    equations, samples : int
        Equations (sample, coordinate) used, and samples.
    checks : list of Check
    source : dhdyn.Robot
        The robot identified.
    info : dict
        Solver details, timings.
    """

    method: str
    names: tuple
    values: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    parameters: np.ndarray
    K: np.ndarray
    sigma: np.ndarray
    condition_number: float
    equations: int
    samples: int
    checks: list
    source: object
    runs: tuple = ()
    info: dict = field(default_factory=dict)
    processing: Processing | None = None
    """The filter, trim, layout and effort lag of the fit's runs (:class:`Processing`):
    ``predict`` and the validation apply the same to a run read from a file or given as a
    Run."""
    effort_lag: dict | None = None
    """{effort name: s}: the lag of each logged effort behind the state the fit applied
    (:mod:`dhdyn.identification.lag`; chosen on the fit's runs with ``effort_lag="auto"``);
    None: no lag."""

    @property
    def consistent(self) -> bool:
        """Whether every physical check passes."""
        return all(c.ok for c in self.checks)

    def prepare(self, run) -> Run:
        """A run processed exactly as the fit's runs were: read with the fit's layout, low-pass
        filtered with its cutoff and order, rates differentiated from the filtered q where the
        run has none, and with the fit's :attr:`effort_lag` each logged effort paired with the
        state its lag earlier (the run then ends max(lag) earlier: see
        :func:`dhdyn.identification.lag.shift_efforts`). The trim is not applied: see
        :func:`~dhdyn.identification.report.validation_errors`."""
        p = self.processing or Processing()
        r = as_run(run, self.source, p.cutoff, p.layout, order=p.order)
        if p.effort_lag is not None:
            r = shift_efforts(r, self.source, p.effort_lag)
        return r

    @with_one_blas_thread
    def predict(self, run) -> np.ndarray:
        """Torques the identified base parameters give on a run.

        Parameters
        ----------
        run : Run, SimulationResult, path, or tuple (q, qd, qdd) of arrays of shape (T, dof)
            A run is processed as the fit's runs were (:meth:`prepare`: filter, derivatives,
            the effort lag); a tuple is taken as given.

        Returns
        -------
        ndarray, shape (T, dof)
            The torque of the state at each sample. With an :attr:`effort_lag`, effort i of it
            is the one measured lag_i later: a run's rows pair with ``fit.prepare(run).tau``
            (T is then the run's length less the largest lag); for a tuple, compare row k of
            logged effort i with the effort logged lag_i after state k.
        """
        if isinstance(run, tuple):
            q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in run)
        else:
            r = self.prepare(run)
            q, qd, qdd = r.q, r.qd, r.qdd
        base = base_of(self.source)
        out = np.empty_like(q)
        for start in range(0, q.shape[0], CHUNK_SAMPLES):
            sl = slice(start, start + CHUNK_SAMPLES)
            W = base.regressor(q[sl], qd[sl], qdd[sl])
            out[sl] = (W @ self.values).reshape(-1, q.shape[1])
        return out

    def robot_data(self) -> dict:
        """The identified robot file as TOML tables (see :func:`write_robot_file`)."""
        return identified_robot_data(self)

    def write_robot(self, path) -> Path:
        """Write the identified robot file (TOML; ``dhdyn.load(path)`` reads it)."""
        return write_toml(self.robot_data(), path)

    @property
    def robot(self):
        """The identified robot (from :meth:`robot_data`).

        Raises
        ------
        ValueError
            Where the parameters are not a physical body (negative mass or inertia): a
            least-squares fit on poor data; ``method="consistent"`` always gives one.
        """
        return Robot(model_from_dict(self.robot_data(), source=f"{self.source.name} identified"))

    def report(self, out_dir, validate=None) -> Path:
        """Write the identification report (Markdown and plots) into ``out_dir``.

        Parameters
        ----------
        out_dir : str or Path
        validate : Run, path or SimulationResult, optional
            A run not used in the fit: measured against predicted torques.

        Returns
        -------
        pathlib.Path
            The report, ``out_dir/identification.md``.
        """
        # start-up: the report draws with matplotlib (about 0.8 s to import), only for this
        from dhdyn.identification.report import write_report

        return write_report(self, out_dir, validate=validate)


def as_run(run, robot, cutoff=None, layout=None, *, order: int = DEFAULT_FILTER_ORDER) -> Run:
    """A prepared :class:`Run` from a Run, a SimulationResult or a file path (read with
    ``layout``, see :func:`dhdyn.load_run`)."""
    if isinstance(run, (str, Path)):
        run = load_run(run, robot, layout=layout)
    elif not isinstance(run, Run) and hasattr(run, "tau") and hasattr(run, "q"):
        run = Run(
            t=run.t, q=run.q, tau=run.tau, qd=run.qd, qdd=run.qdd, name=getattr(run, "model", "run")
        )
    elif not isinstance(run, Run):
        raise ValueError(
            f"a run is a Run, a SimulationResult or a file path, not {type(run).__name__}"
        )
    if run.dof != robot.dof:
        raise ValueError(f"{run.name}: {run.dof} coordinates, but {robot.name} has {robot.dof}")
    if cutoff is not None or run.qd is None or run.qdd is None:
        run = prepare(run, cutoff, order=order)
    return run


def resolve_prior(robot, prior):
    """The prior as a vector of standard parameters, or None."""
    if prior is None:
        return None
    if isinstance(prior, str):
        if prior != "file":
            raise ValueError(f"prior must be None, 'file', a robot or a vector; got {prior!r}")
        return robot.parameter_vector()
    if hasattr(prior, "parameter_vector"):
        if tuple(prior.parameters) != tuple(robot.parameters):
            raise ValueError("the prior robot has other parameters than the robot identified")
        return prior.parameter_vector()
    vec = np.asarray(prior, dtype=float).reshape(-1)
    p = len(robot.parameters)
    if vec.shape != (p,) or not np.all(np.isfinite(vec)):
        raise ValueError(f"a prior vector must have {p} finite entries (robot.parameters)")
    return vec


@with_one_blas_thread
def identify(
    robot,
    runs,
    method: str = DEFAULT_METHOD,
    prior=None,
    *,
    cutoff: float | None = None,
    filter_order: int = DEFAULT_FILTER_ORDER,
    min_velocity: float = DEFAULT_MIN_VELOCITY,
    trim: int = 0,
    prior_weight: float = DEFAULT_PRIOR_WEIGHT,
    backend: str | None = None,
    layout=None,
    bounds=None,
    effort_lag=None,
    statistics_=None,
) -> Fit:
    """Identify a robot's base parameters from measured runs.

    Parameters
    ----------
    robot : dhdyn.Robot
    runs : sequence of Run, SimulationResult or paths (.npz / .csv), or one of them
        Each with t, q, tau (T, dof); qd and qdd are differentiated from q where absent.
    method : {"wls", "ols", "consistent"}
        Weighted (default, as the CLI's) or ordinary least squares, or the physically
        consistent fit (see the module); the registry is
        :data:`dhdyn.identification.methods.METHODS`.
    prior : None, "file", dhdyn.Robot or array_like of shape (p,), optional
        Standard parameters the consistent fit is pulled towards in the directions the data
        cannot see ("file": the robot file's values); for least squares, where the standard
        parameters are placed along those directions (default: the file's values).
    cutoff : float, optional
        Low-pass cutoff (Hz) of q and tau before differentiating; None: no filter.
    filter_order : int, optional
        Order of the Butterworth low-pass (zero phase: the response is that of twice the
        order); WPI's dVRK identification uses 6.
    min_velocity : float, optional
        Equations with |qd_j| below this are left out (Coulomb friction's sign).
    trim : int, optional
        Samples dropped at both ends of every run.
    prior_weight : float, optional
        Weight of the prior, relative to the smallest eigenvalue of the weighted W^T W.
    backend : {"auto", "numpy", "compiled"}, optional
        The regressor's: a cached compiled build when there is one (auto), the NumPy path, or
        the compiled one, built if needed (about 10x faster on long runs).
    bounds : None, False, Bounds, mapping or path to a TOML file, optional
        Plausibility bounds of the consistent fit (:class:`Bounds`: per-body mass range,
        centre-of-mass box, bounding ellipsoid; total mass). None (default): the robot file's
        ``[identification.bounds]`` where it has them; False: none; otherwise these, in place
        of the file's (only with ``method="consistent"``). ``fit.info["bounds"]`` says which
        were used and where they come from.
    layout : str, path or Mapping, optional
        How run files given as paths are read (:func:`dhdyn.load_run`): ``"wpi-psm"``, a
        layout file or table.
    effort_lag : None, 0, float, mapping or "auto", optional
        How long the measured efforts lag the state (:mod:`dhdyn.identification.lag`): s for
        every effort, {effort column as logged: s}, or "auto" (each in [0, 0.1 s], chosen on
        these runs). None: the robot file's ``[identification] effort_lag``; 0: none.
        Recorded in ``fit.effort_lag``, applied to validation runs the same way.

    Returns
    -------
    Fit
    """
    method_named(method)  # a ValueError naming the choices
    if not (np.isfinite(prior_weight) and prior_weight >= 0):
        raise ValueError(f"prior_weight must be a non-negative number, got {prior_weight}")
    if isinstance(filter_order, bool) or not isinstance(filter_order, int) or filter_order < 1:
        raise ValueError(f"filter_order must be a positive integer, got {filter_order!r}")
    bounds = resolve_bounds(robot, bounds, method)
    lag = resolve_effort_lag(robot, effort_lag)
    started = time.perf_counter()
    base = base_regressor_for(robot, backend)
    prior_vec = resolve_prior(robot, prior)
    lag_info = None
    if statistics_ is None:
        if isinstance(runs, (str, Path, Run)) or hasattr(runs, "tau"):
            runs = [runs]
        prepared = [as_run(r, robot, cutoff, layout, order=filter_order) for r in runs]
        if lag is not None:
            estimate = estimator(robot, base, method, prior_vec, prior_weight, bounds)
            options = {"trim": trim, "min_velocity": min_velocity}
            prepared, lag, lag_info = _lagged(robot, base, prepared, lag, estimate, options)
            lag_info["source"] = "robot file" if effort_lag is None else "effort_lag"
        samples = _stack(prepared, min_velocity=min_velocity, trim=trim)
        stats = statistics(base, samples)
        n_samples, names = samples.q.shape[0], samples.runs
    else:  # given statistics: the file's lag cannot apply, and a lag asked for is refused
        if lag is not None and effort_lag is not None:
            raise ValueError("effort_lag needs the runs: it cannot apply to given statistics")
        lag, (stats, n_samples, names) = None, statistics_
    t_stats = time.perf_counter() - started
    fit = fit_from_statistics(
        robot, base, stats, method, prior_vec, prior_weight, n_samples, names, t_stats, bounds
    )
    fit.processing = Processing(cutoff, filter_order, trim, min_velocity, layout, lag)
    fit.effort_lag = None if lag_info is None else dict(lag_info["lags"])
    fit.info["effort_lag"] = lag_info  # its choice_time is within statistics_time
    return fit


def _lagged(robot, base, prepared, lag, estimate, options):
    """The runs with their efforts lagged (``lag`` resolved; "auto": chosen by ``estimate``'s
    fits), the lag applied (s or {effort: s}) and ``fit.info["effort_lag"]``."""
    auto = lag == EFFORT_LAG_AUTO
    info = {"given": lag}
    if auto:
        lag, chosen = choose_lags(robot, base, prepared, estimate, **options)
        info.update(chosen)
        statuses = getattr(estimate, "statuses", [])
        info["inaccurate_fits"] = sum(s != "optimal" for s in statuses)
    # auto chose for the efforts of every run: each run takes its own
    per_run = [own_lags(r, robot, lag) if auto else lag for r in prepared]
    info["lags"] = lag_record(prepared, robot, per_run)
    shifted = [shift_efforts(r, robot, d) for r, d in zip(prepared, per_run, strict=True)]
    return shifted, lag, info


def estimator(robot, base, method, prior_vec, prior_weight, bounds):
    """The base parameters ``method`` gives from statistics, as a function (the lag choice
    fits once per lag tried)."""
    structure = parameter_structure(robot)
    K = getattr(base, "combination", None)
    K = base_map(robot, base) if K is None else np.asarray(K, dtype=float)
    chosen = method_named(method)

    statuses: list = []
    problem: list = []  # the semidefinite program, built at the first lag tried, then reused

    def estimate(stats) -> np.ndarray:
        est = least_squares(stats, chosen.weighting)
        if not chosen.consistent:
            return est.values
        if not problem:
            problem.append(ConsistentProblem(K, structure, bounds, stats.n_params))
        with warnings.catch_warnings():  # a lag tried, not the fit: counted, not warned
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            pi, solver = consistent_parameters(
                stats, est.weights, K, structure, prior_vec, prior_weight, bounds, problem[0]
            )
        statuses.append(solver["status"])
        return K @ pi

    estimate.statuses = statuses
    return estimate


@dataclass(frozen=True)
class Processing:
    """How a fit's runs were processed, applied the same way to a validation run."""

    cutoff: float | None = None
    order: int = DEFAULT_FILTER_ORDER
    trim: int = 0
    min_velocity: float = DEFAULT_MIN_VELOCITY
    layout: object = None
    effort_lag: object = None
    """None, a float (s, every effort) or {effort name: s}: the lags applied (auto's chosen)."""


def fit_from_statistics(
    robot,
    base,
    stats,
    method,
    prior_vec,
    prior_weight,
    n_samples,
    run_names,
    t_stats=0.0,
    bounds=None,
) -> Fit:
    """Shared by the in-memory and the Dask paths: estimates from the R factors."""
    started = time.perf_counter()
    structure = parameter_structure(robot)
    K = getattr(base, "combination", None)
    K = base_map(robot, base) if K is None else np.asarray(K, dtype=float)
    chosen = method_named(method)
    est = least_squares(stats, chosen.weighting)
    info = {"statistics_time": t_stats}
    if chosen.consistent:
        pi, solver = consistent_parameters(
            stats, est.weights, K, structure, prior_vec, prior_weight, bounds
        )
        solver["bounds"] = None if bounds is None else bounds.as_dict()
        if bounds is not None:
            solver["bounds_broken"] = bounds.check(pi, structure)
        info.update(solver)
        values = K @ pi
    else:
        ref = prior_vec if prior_vec is not None else robot.parameter_vector()
        # the smallest change of the reference that gives beta: K^+ = K^T (K K^T)^-1
        pi = ref + K.T @ scipy.linalg.solve(K @ K.T, est.values - K @ ref, assume_a="pos")
        values = est.values
    info["fit_time"] = time.perf_counter() - started
    return Fit(
        method=method,
        names=tuple(base.names),
        values=values,
        std=np.sqrt(np.diag(est.covariance)),
        covariance=est.covariance,
        parameters=pi,
        K=K,
        sigma=est.sigma,
        condition_number=est.condition_number,
        equations=int(stats.counts.sum()),
        samples=int(n_samples),
        checks=physical_checks(pi, structure),
        source=robot,
        runs=tuple(run_names),
        info=info,
    )


__all__ = ["Fit", "identify", "physical_checks", "parameter_structure", "inertial_from_parameters"]
