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
sample k with the effort at sample k + n_i, n_i = round(d_i * rate) (whole samples: a lag is
rounded to the run's sample period; the run must be evenly sampled). The run loses its last
max(n_i) samples (its states have no effort measured that late); a fit's ``trim`` then applies
to the shortened run. A common lag of every effort is the same in any space.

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
columns of R). The fit that is returned is then the ordinary fit with the chosen lags (the
same as giving them as numbers). The Dask path takes no lag (its arrays are runs stacked end
to end).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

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
    """Per logged effort of ``run``, its lag in whole samples, shape (dof,) of int.

    ``lags`` is a float (every effort) or {name: s} (an effort not named: 0).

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
    n = np.rint(seconds * rate).astype(int)
    if n.max(initial=0) >= len(run) - 1:
        k = int(np.argmax(n))
        raise ValueError(
            f"{run.name}: the lag of {names[k]} ({seconds[k]:g} s, {n[k]} samples) is as long as "
            f"the run ({len(run)} samples at {rate:g} Hz)"
        )
    return n


def _even_rate(run: Run) -> float:
    dt = np.diff(run.t)
    if not np.allclose(dt, dt.mean(), rtol=EVEN_SAMPLING, atol=0):
        raise ValueError(
            f"{run.name}: samples are not evenly spaced; an effort lag shifts whole samples "
            "(resample the run first)"
        )
    return run.rate


def shift_efforts(run: Run, robot, lags) -> Run:
    """The run with each logged effort paired with the state its lag earlier.

    Parameters
    ----------
    run : Run
        Prepared (qd, qdd set) or not.
    robot : dhdyn.Robot
    lags : float or mapping {effort name: s}, or ndarray of int (samples per logged effort)

    Returns
    -------
    Run
        ``t``, ``q``, ``qd``, ``qdd`` of samples 0 .. T - max(n) - 1; ``tau`` in coordinates
        from the logged effort i at sample k + n_i (the run itself where every lag is 0).
    """
    if isinstance(lags, np.ndarray) and lags.dtype.kind == "i":
        n = lags
    else:
        n = lag_samples(run, robot, lags)
    if not n.any():
        return run
    _, M = run_efforts(run, robot)
    size = len(run) - int(n.max())
    logged = run.tau @ M.T
    shifted = np.stack([logged[d : d + size, i] for i, d in enumerate(n)], axis=1)
    tau = np.linalg.solve(M, shifted.T).T if run.effort_rows is not None else shifted

    def cut(a):
        return None if a is None else a[:size]

    return replace(run, t=run.t[:size], q=run.q[:size], qd=cut(run.qd), qdd=cut(run.qdd), tau=tau)


def own_lags(run: Run, robot, lags):
    """``lags`` restricted to the efforts ``run`` logs (a float as it is): auto chooses lags
    for the efforts of every run, and each run takes its own."""
    if not isinstance(lags, Mapping):
        return lags
    names, _ = run_efforts(run, robot)
    return {n: d for n, d in lags.items() if n in names}


def lag_record(runs, robot, lags) -> dict:
    """{effort name: s} of every logged effort of ``runs``, each run with its own entry of
    ``lags`` (a sequence, one per run; lags rounded to whole samples)."""
    out = {}
    for r, own in zip(runs, lags, strict=True):
        names, _ = run_efforts(r, robot)
        n = lag_samples(r, robot, own)
        for name, k in zip(names, n, strict=True):
            out.setdefault(name, float(k) / float(r.rate))
    return out


def _lag_statistics(robot, base, runs, grid, trim, min_velocity, max_lag):
    """The R factors of every lag in ``grid`` at once: per coordinate [W_j | tau_j(grid)]
    (masked as the fit), per logged effort [M_i W | e_i(grid)] (every state); the counts per
    coordinate and the states per effort."""
    top = int(grid[-1])
    dof = runs[0].dof
    width = None
    Rc = None  # per coordinate: [W_j | tau_j(grid)], masked as the fit
    Re: dict = {}  # per logged effort: [M_i W | e_i(grid)], every state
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
        for name in names:
            states_of[name] = states_of.get(name, 0) + states
        for start in range(trim, trim + states, CHUNK_SAMPLES):
            stop = min(start + CHUNK_SAMPLES, trim + states)
            sl = slice(start, stop)
            k = np.arange(start, stop)[:, None] + grid[None, :]  # (n, lags tried)
            W = base.regressor(r.q[sl], r.qd[sl], r.qdd[sl]).reshape(stop - start, dof, -1)
            b = W.shape[2]
            if Rc is None:
                width = b + len(grid)
                Rc = np.zeros((dof, width, width))
            keep = np.abs(r.qd[sl]) >= float(min_velocity)
            counts += keep.sum(axis=0)
            for j in range(dof):
                Z = np.concatenate([W[:, j, :], r.tau[k, j]], axis=1) * keep[:, j, None]
                Rc[j] = triangular(np.vstack([Rc[j], Z]), width)
            MW = np.einsum("ij,njb->nib", M, W)
            for i, name in enumerate(names):
                Z = np.concatenate([MW[:, i, :], logged[k, i]], axis=1)
                prev = Re.get(name, np.zeros((width, width)))
                Re[name] = triangular(np.vstack([prev, Z]), width)
    return Rc, Re, counts, states_of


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
        {effort name: s}, whole samples.
    info : dict
        ``candidates`` (s), ``relative_residual`` {name: [per candidate]}, ``max_lag``,
        ``significance`` (:data:`LAG_SIGNIFICANCE`), ``choice_time`` (s).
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
    Rc, Re, counts, states_of = _lag_statistics(
        robot, base, runs, grid, trim, min_velocity, max_lag
    )
    width = Rc.shape[1]
    b = width - len(grid)
    residual = {name: [] for name in Re}
    for d in range(len(grid)):
        cols = list(range(b)) + [b + d]
        stats = Statistics(np.stack([triangular(Rj[:, cols], b + 1) for Rj in Rc]), counts)
        beta = estimate(stats)
        x = np.append(beta, -1.0)
        for name, R in Re.items():
            scale = float(np.sum(R[:, b + d] ** 2))
            rss = float(np.sum((R[:, cols] @ x) ** 2))
            residual[name].append(math.sqrt(rss / scale) if scale > 0 else 0.0)
    lags = {}
    for name, v in residual.items():
        v = np.asarray(v)
        best = int(np.argmin(v))
        # a lag is adopted only where it lowers the residual by more than noise could: the
        # sum of squares of n residuals of noise alone varies by sqrt(2 / n) of itself
        if v[0] ** 2 <= v[best] ** 2 * (1 + LAG_SIGNIFICANCE * math.sqrt(2 / states_of[name])):
            best = 0
        lags[name] = int(grid[best]) / float(rate)
    info = {
        "candidates": [int(d) / float(rate) for d in grid],
        "relative_residual": residual,
        "max_lag": float(max_lag),
        "significance": LAG_SIGNIFICANCE,
        "choice_time": time.perf_counter() - started,
    }
    return lags, info


__all__ = [
    "AUTO_MAX_LAG",
    "EFFORT_LAG_AUTO",
    "LAG_SIGNIFICANCE",
    "MAX_CANDIDATES",
    "choose_lags",
    "lag_record",
    "lag_samples",
    "own_lags",
    "resolve_effort_lag",
    "shift_efforts",
]
