"""The lag of measured efforts behind the measured state, and its choice on the fit's runs.

A drive's measured effort often trails its encoders: the dVRK's currents are read (and
filtered) later than its positions, so the torque logged at t belongs to the state at t - d.
A fit that pairs them as logged sees, to first order, tau(qd(t - d)) ~ tau(qd) - d tau'(qd)
qdd: viscous friction Fv plus a negative inertia -d Fv, which a consistent fit (rotor inertia
>= 0) cannot give, so the lagged coordinates' errors stay large.

The lag applies to the run's effort columns **as logged** (:attr:`Run.efforts`): a coordinate's
own effort, or an actuator's where the layout gives actuators (tau_m = A^T tau), before the
transmission maps them to coordinates; a run without names (an NPZ, a simulation) logs the
coordinates. Each effort i with lag d_i is paired with the state d_i earlier: the state at
sample k with the effort at k + n_i, n_i = d_i * rate samples (the run must be evenly
sampled): the effort's own sample where n_i is whole, else the cubic spline through its
samples at k + n_i (:func:`shifted_column`). The run loses its last ceil(max(n_i)) samples
(its states have no effort measured that late); a fit's ``trim`` then applies to the
shortened run. A common lag of every effort is the same in any space.

``"auto"`` chooses each effort's lag on the fit's runs alone: for every whole-sample lag n = 0
.. N = floor(:data:`AUTO_MAX_LAG` * rate) (on a grid of ceil(N / 20) samples where N > 20,
:data:`MAX_CANDIDATES`) the fit with every effort lagged by n, on the same
states (each run shortened by the longest lag tried), and per effort the n whose fit leaves
the smallest relative residual ||tau_i - tau_i,pred|| / ||tau_i|| of that effort, over every
kept state (near-zero velocities included; ties: the smaller lag), where that lag lowers the
effort's residual sum of squares by more than :data:`LAG_SIGNIFICANCE` sqrt(2 / n) of it
against no lag (n states: noise alone moves it by about sqrt(2 / n)); else 0. The regressor
is evaluated once: the sufficient statistics of [W | tau(n = 0) | ... | tau(n = N)] give each
candidate's statistics exactly (the R factor of a column subset is the R factor of the same
columns of R). Each effort's choice is then refined between the lags tried: its own residual
at its choice and the two lags tried beside it, every other effort at its choice (2 more
fits per effort, one more statistics pass), and the vertex of the parabola through them,
within half a grid step (:func:`_refined`: a choice of 0 moves only where the lag is
resolved, :data:`SUBSAMPLE_SIGNIFICANCE`). The fit that is returned is then the ordinary fit
with the chosen lags (the same as giving them as numbers). The Dask path
(:func:`dhdyn.identification.distributed.identify_dask`) applies lags given in seconds to
each of its runs, not ``"auto"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline

from dhdyn.identification.estimation import CHUNK_SAMPLES, Statistics, triangular
from dhdyn.identification.run import Run
from dhdyn.model.bounds import EFFORT_LAG_AUTO, check_effort_lag

AUTO_MAX_LAG = 0.1
"""The longest lag ``"auto"`` tries, seconds (100 ms: 20 samples at 200 Hz)."""
MAX_CANDIDATES = 21
"""``"auto"`` tries at most this many lags: every sample up to :data:`AUTO_MAX_LAG` at 200 Hz and
below, a grid of ceil(N / 20) samples above (5 ms at 1 kHz), so the choice costs the same few
fits at any rate."""
LAG_SIGNIFICANCE = 2.0
"""``"auto"`` keeps an effort's lag at 0 unless the best lag lowers its residual sum of squares
by more than this many times sqrt(2 / n) of it (n states): the spread that noise alone gives
it, so that an effort whose torque is at its noise (a lightly loaded wrist) gets no lag that
the noise happened to favour."""
SUBSAMPLE_SIGNIFICANCE = 3.0
"""``"auto"`` moves an effort's lag off 0 by less than a grid step only where the lag's estimate
lies more than this many of its standard deviations from 0 (:func:`_refined`)."""
WHOLE_SAMPLE = 1e-6
"""A lag within this many samples of a whole number of samples is that whole number (0.065 s
at 200 Hz is 13.000000000000002 samples in floating point)."""
EVEN_SAMPLING = 1e-3
"""Relative spread of the sample period a lagged run may have (as :func:`prepare`'s)."""


def effort_names(robot) -> tuple:
    """The names an effort may have: the robot's coordinates, then its other actuators."""
    coords = tuple(robot.coordinates)
    actuators = tuple(getattr(robot, "actuators", coords))
    return coords + tuple(a for a in actuators if a not in coords)


def resolve_effort_lag(robot, effort_lag):
    """The lag a fit applies: None, ``"auto"``, a float (s) or {effort name: s}.

    Parameters
    ----------
    robot : dhdyn.Robot
    effort_lag : None, 0, number, mapping or "auto"
        None: the robot file's ``[identification] effort_lag`` where it declares one, else no
        lag; 0 (or False): no lag, whatever the file says.

    Raises
    ------
    ValueError
        Naming what is wrong (a negative, NaN or unknown string, an unknown effort name).
    """
    if effort_lag is None:
        return getattr(robot.model, "identification_effort_lag", None)
    if effort_lag is False:
        return None

    def error(message: str, field: str) -> ValueError:
        return ValueError(f"effort_lag{'[' + repr(field) + ']' if field else ''}: {message}")

    return check_effort_lag(effort_lag, effort_names(robot), error)


def run_efforts(run: Run, robot) -> tuple[tuple, np.ndarray]:
    """The run's effort columns as logged: their names and M with ``tau @ M.T`` = them."""
    names = run.efforts if run.efforts is not None else tuple(robot.coordinates)
    M = run.effort_rows if run.effort_rows is not None else np.eye(run.dof)
    return names, M


def lag_samples(run: Run, robot, lags) -> np.ndarray:
    """Per logged effort of ``run``, its lag in samples, shape (dof,) of float.

    ``lags`` is a float (every effort) or {name: s} (an effort not named: 0). A lag within
    :data:`WHOLE_SAMPLE` of a whole number of samples is that whole number.

    Raises
    ------
    ValueError
        A run not evenly sampled, a named effort with a lag that the run does not log, or a
        lag as long as the run.
    """
    names, _ = run_efforts(run, robot)
    if isinstance(lags, Mapping):
        missing = [n for n, d in lags.items() if d > 0 and n not in names]
        if missing:
            raise ValueError(
                f"{run.name}: effort_lag names {', '.join(missing)}, but the run logs the "
                f"efforts of {', '.join(names)} (a lag applies to the efforts as logged: read "
                "the run with the layout that logs them)"
            )
        seconds = np.array([float(lags.get(n, 0.0)) for n in names])
    else:
        seconds = np.full(len(names), float(lags))
    rate = _even_rate(run)
    n = samples_of(seconds, rate)
    if math.ceil(n.max(initial=0)) >= len(run) - 1:
        k = int(np.argmax(n))
        raise ValueError(
            f"{run.name}: the lag of {names[k]} ({seconds[k]:g} s, {n[k]:g} samples) is as long "
            f"as the run ({len(run)} samples at {rate:g} Hz)"
        )
    return n


def samples_of(seconds: np.ndarray, rate: float) -> np.ndarray:
    """Lags in seconds as samples at ``rate`` (Hz), each within :data:`WHOLE_SAMPLE` of a whole
    number of samples made that whole number; same shape."""
    n = np.asarray(seconds, dtype=float) * float(rate)
    whole = np.rint(n)
    return np.where(np.abs(n - whole) < WHOLE_SAMPLE, whole, n)


def even_rate(t: np.ndarray, name: str) -> float:
    """The sample rate (Hz) of the times ``t`` (increasing), which must be evenly spaced
    within :data:`EVEN_SAMPLING`; else a ValueError naming ``name``."""
    dt = np.diff(t)
    if not np.allclose(dt, dt.mean(), rtol=EVEN_SAMPLING, atol=0):
        raise ValueError(
            f"{name}: samples are not evenly spaced; an effort lag needs one sample rate "
            "(resample the run first)"
        )
    return (len(t) - 1) / float(t[-1] - t[0])


def _even_rate(run: Run) -> float:
    return even_rate(run.t, run.name)


def shift_efforts(run: Run, robot, lags) -> Run:
    """The run with each logged effort paired with the state its lag earlier.

    Parameters
    ----------
    run : Run
        Prepared (qd, qdd set) or not.
    robot : dhdyn.Robot
    lags : float or mapping {effort name: s}, or ndarray (samples per logged effort)

    Returns
    -------
    Run
        ``t``, ``q``, ``qd``, ``qdd`` of samples 0 .. T - ceil(max(n)) - 1; ``tau`` in
        coordinates from the logged effort i at sample k + n_i: the sample itself where n_i is
        whole, else the cubic spline through the effort's samples (scipy's ``CubicSpline``,
        not-a-knot) at k + n_i (the run itself where every lag is 0).
    """
    if isinstance(lags, np.ndarray):
        n = lags.astype(float)
    else:
        n = lag_samples(run, robot, lags)
    if not n.any():
        return run
    _, M = run_efforts(run, robot)
    size = len(run) - math.ceil(n.max())
    logged = run.tau @ M.T
    shifted = np.stack([shifted_column(logged[:, i], d, size) for i, d in enumerate(n)], axis=1)
    tau = np.linalg.solve(M, shifted.T).T if run.effort_rows is not None else shifted

    def cut(a):
        return None if a is None else a[:size]

    return replace(run, t=run.t[:size], q=run.q[:size], qd=cut(run.qd), qdd=cut(run.qdd), tau=tau)


def shifted_column(column: np.ndarray, lag: float, size: int) -> np.ndarray:
    """Samples k + ``lag`` of ``column`` for k = 0 .. ``size`` - 1: the samples themselves
    where ``lag`` is whole, else the cubic spline through ``column`` (scipy's
    ``CubicSpline``, not-a-knot) there; shape (size,). ``size`` + ceil(lag) <= len(column)."""
    if lag == int(lag):
        return column[int(lag) : int(lag) + size]
    return CubicSpline(np.arange(len(column)), column)(np.arange(size) + lag)


def own_lags(run: Run, robot, lags):
    """``lags`` restricted to the efforts ``run`` logs (a float as it is): auto chooses lags
    for the efforts of every run, and each run takes its own."""
    if not isinstance(lags, Mapping):
        return lags
    names, _ = run_efforts(run, robot)
    return {n: d for n, d in lags.items() if n in names}


def lag_record(runs, robot, lags) -> dict:
    """{effort name: s} of every logged effort of ``runs``, each run with its own entry of
    ``lags`` (a sequence, one per run)."""
    out = {}
    for r, own in zip(runs, lags, strict=True):
        names, _ = run_efforts(r, robot)
        n = lag_samples(r, robot, own)
        for name, k in zip(names, n, strict=True):
            out.setdefault(name, float(k) / float(r.rate))
    return out


def _lag_statistics(robot, base, runs, candidates, trim, min_velocity, max_lag):
    """The R factors of every candidate at once. ``candidates`` is {effort name: (C,) int}:
    candidate c lags effort ``name`` by ``candidates[name][c]`` samples (an effort not named:
    0). Per coordinate [W_j | tau_j(c = 0 .. C - 1)] (masked as the fit), per logged effort
    [M_i W | e_i(c)] (every state); the counts per coordinate and the states per effort."""
    top = max(int(np.max(v)) for v in candidates.values())
    count = len(next(iter(candidates.values())))
    dof = runs[0].dof
    width = None
    Rc = None  # per coordinate: [W_j | tau_j(candidates)], masked as the fit
    Re: dict = {}  # per logged effort: [M_i W | e_i(candidates)], every state
    counts = np.zeros(dof, dtype=int)
    states_of: dict = {}  # per logged effort, the states its residual is over
    for r in runs:
        states = len(r) - top - 2 * trim
        if states <= 0:
            raise ValueError(
                f"{r.name}: {len(r)} samples are too few to try lags up to {max_lag:g} s "
                f"({top} samples) with trim {trim} at each end"
            )
        names, M = run_efforts(r, robot)
        logged = r.tau @ M.T
        shifts = np.stack([candidates.get(n, np.zeros(count, dtype=int)) for n in names], 1)
        to_coordinates = np.linalg.inv(M).T if r.effort_rows is not None else None
        for name in names:
            states_of[name] = states_of.get(name, 0) + states
        for start in range(trim, trim + states, CHUNK_SAMPLES):
            stop = min(start + CHUNK_SAMPLES, trim + states)
            sl = slice(start, stop)
            k = np.arange(start, stop)[:, None, None] + shifts[None]  # (n, C, efforts)
            efforts = logged[k, np.arange(dof)]  # (n, C, efforts): effort i at k + shift
            tau = efforts if to_coordinates is None else efforts @ to_coordinates
            W = base.regressor(r.q[sl], r.qd[sl], r.qdd[sl]).reshape(stop - start, dof, -1)
            b = W.shape[2]
            if Rc is None:
                width = b + count
                Rc = np.zeros((dof, width, width))
            keep = np.abs(r.qd[sl]) >= float(min_velocity)
            counts += keep.sum(axis=0)
            for j in range(dof):
                Z = np.concatenate([W[:, j, :], tau[:, :, j]], axis=1) * keep[:, j, None]
                Rc[j] = triangular(np.vstack([Rc[j], Z]), width)
            MW = np.einsum("ij,njb->nib", M, W)
            for i, name in enumerate(names):
                Z = np.concatenate([MW[:, i, :], efforts[:, :, i]], axis=1)
                prev = Re.get(name, np.zeros((width, width)))
                Re[name] = triangular(np.vstack([prev, Z]), width)
    return Rc, Re, counts, states_of


def _residuals(estimate, Rc, Re, counts, count, *, tolerant=False):
    """Per logged effort, its relative residual under each candidate's fit, (C,) each;
    ``tolerant``: NaN for a candidate whose fit fails in the solver (else it raises)."""
    width = Rc.shape[1]
    b = width - count
    residual = {name: [] for name in Re}
    for d in range(count):
        cols = list(range(b)) + [b + d]
        stats = Statistics(np.stack([triangular(Rj[:, cols], b + 1) for Rj in Rc]), counts)
        try:
            beta = estimate(stats)
        except RuntimeError:
            if not tolerant:
                raise
            for name in Re:
                residual[name].append(math.nan)
            continue
        x = np.append(beta, -1.0)
        for name, R in Re.items():
            scale = float(np.sum(R[:, b + d] ** 2))
            rss = float(np.sum((R[:, cols] @ x) ** 2))
            residual[name].append(math.sqrt(rss / scale) if scale > 0 else 0.0)
    return {name: np.asarray(v) for name, v in residual.items()}


def choose_lags(
    robot,
    base,
    runs,
    estimate: Callable[[Statistics], np.ndarray],
    *,
    trim: int = 0,
    min_velocity: float = 0.0,
    max_lag: float = AUTO_MAX_LAG,
) -> tuple[dict, dict]:
    """Per logged effort, the lag in [0, ``max_lag``] whose fit leaves it the smallest residual.

    Parameters
    ----------
    robot : dhdyn.Robot
    base : base regressor (``base.regressor(q, qd, qdd)``, rows (T * dof, b))
    runs : sequence of Run
        Prepared (qd, qdd set), one sample rate.
    estimate : callable Statistics -> ndarray (b,)
        The fit's base parameters from its statistics (the method's own: the consistent fit
        for ``"consistent"``).
    trim, min_velocity : as :func:`dhdyn.identify`'s.
    max_lag : float
        Seconds.

    Returns
    -------
    lags : dict
        {effort name: s}: the best of the lags tried, then refined between them (each
        effort's own residual at its lag tried and the two beside it, the others at theirs:
        :func:`_refined`).
    info : dict
        ``candidates`` (s), ``relative_residual`` {name: [per candidate]}, ``refinement``
        {name: {"lags": [3 s], "relative_residual": [3]}}, ``max_lag``, ``significance``
        (:data:`LAG_SIGNIFICANCE`), ``subsample_significance``
        (:data:`SUBSAMPLE_SIGNIFICANCE`), ``choice_time`` (s).
    """
    started = time.perf_counter()
    rates = [_even_rate(r) for r in runs]
    if max(rates) - min(rates) > EVEN_SAMPLING * max(rates):
        raise ValueError(
            "effort_lag='auto' needs runs of one sample rate (read "
            f"{', '.join(f'{x:g}' for x in rates)} Hz); give the lags in seconds instead"
        )
    rate = rates[0]
    top = int(math.floor(max_lag * rate + 1e-9))
    step = max(1, math.ceil(top / (MAX_CANDIDATES - 1)))
    grid = np.arange(0, top + 1, step)  # the lags tried, samples
    names = list(dict.fromkeys(n for r in runs for n in run_efforts(r, robot)[0]))
    shared = dict.fromkeys(names, grid)  # candidate d: every effort lagged by grid[d]
    stats = _lag_statistics(robot, base, runs, shared, trim, min_velocity, max_lag)
    states_of = stats[3]
    residual = _residuals(estimate, *stats[:3], len(grid))
    chosen = {}
    for name, v in residual.items():
        best = int(np.argmin(v))
        # a lag is adopted only where it lowers the residual by more than noise could: the
        # sum of squares of n residuals of noise alone varies by sqrt(2 / n) of itself
        if v[0] ** 2 <= v[best] ** 2 * (1 + LAG_SIGNIFICANCE * math.sqrt(2 / states_of[name])):
            best = 0
        chosen[name] = best
    lags = {name: float(grid[best]) for name, best in chosen.items()}
    refinement = {}
    if len(grid) >= 3:
        options = (trim, min_velocity, max_lag)
        refinement = _refine(robot, base, runs, estimate, grid, chosen, states_of, lags, options)
    info = {
        "candidates": [int(d) / float(rate) for d in grid],
        "relative_residual": {name: [float(e) for e in v] for name, v in residual.items()},
        "refinement": refinement,
        "max_lag": float(max_lag),
        "significance": LAG_SIGNIFICANCE,
        "subsample_significance": SUBSAMPLE_SIGNIFICANCE,
        "choice_time": time.perf_counter() - started,
    }
    return {name: d / float(rate) for name, d in lags.items()}, info


def _refine(robot, base, runs, estimate, grid, chosen, states_of, lags, options) -> dict:
    """Each effort's lag refined between the lags tried, in ``lags`` (samples, in place):
    each effort's own residual at its choice ``grid[chosen[name]]`` and the two lags tried
    beside it (at an end of the grid, the next two), every other effort at its choice
    (candidate 0 is the choice itself, then two per effort), and :func:`_refined` of them.
    Returns {name: {"lags": [3 s], "relative_residual": [3]}}."""
    trim, min_velocity, max_lag = options
    rate = float(runs[0].rate)
    names = list(chosen)
    refinement = {}
    step = int(grid[1] - grid[0])
    around = {n: min(max(best - 1, 0), len(grid) - 3) for n, best in chosen.items()}
    columns = {n: [0] for n in names}
    vectors = [[int(grid[chosen[n]]) for n in names]]
    for i, name in enumerate(names):
        columns[name] = []
        for g in range(around[name], around[name] + 3):
            if g == chosen[name]:
                columns[name].append(0)
                continue
            vector = list(vectors[0])
            vector[i] = int(grid[g])
            columns[name].append(len(vectors))
            vectors.append(vector)
    matrix = np.array(vectors)
    own = {n: matrix[:, i] for i, n in enumerate(names)}
    stats = _lag_statistics(robot, base, runs, own, trim, min_velocity, max_lag)
    # a refinement whose fit fails in the solver keeps the choice (NaN: no parabola)
    profile = _residuals(estimate, *stats[:3], len(vectors), tolerant=True)
    for name in names:
        x = grid[around[name] : around[name] + 3]
        v = profile[name][columns[name]]
        refinement[name] = {
            "lags": [int(d) / float(rate) for d in x],
            "relative_residual": [float(e) for e in v],
        }
        lags[name] = _refined(x, v**2, float(grid[chosen[name]]), step / 2, states_of[name])
    return refinement


def _refined(x: np.ndarray, rss: np.ndarray, chosen: float, half: float, states: int) -> float:
    """The lag (samples) at the minimum of the parabola through an effort's relative residual
    sums of squares ``rss`` at the three lags ``x`` (its lag tried ``chosen`` and the two
    beside it, the other efforts at their choices), kept within ``half`` (half a grid step) of
    ``chosen`` and at 0 or above.

    Near its minimum a fit's residual sum of squares is quadratic in the lag (the effort of
    the state at t - d is, to first order, linear in d), so the vertex estimates the lag
    between the lags tried (sub-sample: on WPI's PSM runs, yaw's effort trails its state by
    about 2 ms, 0.4 of a sample). The choice 0 moves only where the lag's estimate d lies
    more than :data:`SUBSAMPLE_SIGNIFICANCE` of its standard deviation from 0: with rss(d) =
    a (d - d*)^2 + r over n states, var(d*) = (r / n) / a (Gauss-Newton), so an effort that
    the noise leaves flat in the lag keeps 0. A curve that is not convex there keeps
    ``chosen``, as does one with a fit that failed (NaN).
    """
    if not np.all(np.isfinite(rss)):
        return chosen
    a, b, c = np.polyfit(np.asarray(x, dtype=float), rss, 2)
    if not a > 0:
        return chosen
    d = float(np.clip(-b / (2 * a), max(chosen - half, 0.0), chosen + half))
    if chosen == 0:
        floor = max(float(np.polyval([a, b, c], d)), 0.0)
        if floor == 0 or d * math.sqrt(a * states / floor) <= SUBSAMPLE_SIGNIFICANCE:
            return 0.0
    return d


__all__ = [
    "AUTO_MAX_LAG",
    "EFFORT_LAG_AUTO",
    "LAG_SIGNIFICANCE",
    "MAX_CANDIDATES",
    "SUBSAMPLE_SIGNIFICANCE",
    "choose_lags",
    "lag_record",
    "lag_samples",
    "own_lags",
    "resolve_effort_lag",
    "shift_efforts",
    "shifted_column",
]
