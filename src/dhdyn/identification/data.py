"""Measured runs: zero-phase filtering, differentiation, and stacking for a fit.

A run is what :meth:`dhdyn.simulation.SimulationResult.save` writes, or the same columns from
any logger: an NPZ with ``t`` (T,), ``q``, ``tau`` (T, dof) and optionally ``qd``, ``qdd``; or a
CSV whose header names the columns ``t``, ``q_<name>``, ``tau_<name>`` (and ``qd_<name>``,
``qdd_<name>``), a name being a coordinate or an actuator, in any order, other columns
ignored (the header may be a ``# `` comment line, as dhdyn writes it, or a plain first line);
or any CSV or ROS bag of ``sensor_msgs/JointState`` with a layout
(:mod:`dhdyn.identification.layouts`). Columns in actuator space are mapped to coordinates
through the robot's ``[transmission]`` (q = A m, tau_m = A^T tau) exactly.

Filtering is a Butterworth low-pass run forwards and backwards (``scipy.signal.sosfiltfilt``,
the second-order-sections form of ``filtfilt``: zero phase, so torques and positions stay
aligned in time); velocities and accelerations are central
differences of the filtered positions (``numpy.gradient``, second order) where the run has none.

The :class:`Run` is :mod:`dhdyn.identification.run`; reading one (:func:`load_run`) is
:mod:`dhdyn.identification.loading`; both are re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

# Run and reading live in their own modules; their names are re-exported here, where callers
# have always imported them from.
from dhdyn.identification.checks import check_masked
from dhdyn.identification.loading import (  # noqa: F401 - re-exported
    PREFIXES,
    Columns,
    Spaces,
    check_run,
    load_run,
    run_from_columns,
    transmission_system,
)
from dhdyn.identification.readers import MAX_RUN_SAMPLES  # noqa: F401 - the bound, re-exported
from dhdyn.identification.run import Run, save_run  # noqa: F401 - re-exported

# Samples whose rate is below this (rad/s or m/s) are left out of a fit, per coordinate:
# there the Coulomb friction's sign is unknown. Zero keeps everything.
DEFAULT_MIN_VELOCITY = 1e-3


def lowpass(x, rate: float, cutoff: float, order: int = 4):
    """Zero-phase Butterworth low-pass of ``x`` along its first axis.

    Parameters
    ----------
    x : ndarray, shape (T,) or (T, k)
    rate, cutoff : float
        Sample rate and cutoff, Hz (cutoff below rate / 2).
    order : int
        Of the filter; filtfilt doubles it in effect.

    Returns
    -------
    ndarray, the shape of ``x``
    """
    from scipy.signal import butter, sosfiltfilt

    if not 0 < cutoff < rate / 2:
        raise ValueError(
            f"cutoff {cutoff} Hz must lie between 0 and half the sample rate {rate / 2:g} Hz"
        )
    if x.shape[0] < 3 * (order + 1):
        raise ValueError(f"{x.shape[0]} samples are too few to filter with order {order}")
    sos = butter(order, cutoff / (rate / 2), output="sos")
    # odd extension over ten cutoff periods: the filter's transient dies out before the data
    padlen = min(x.shape[0] - 1, int(10 * rate / cutoff))
    return sosfiltfilt(sos, x, axis=0, padlen=padlen)


def prepare(
    run: Run, cutoff: float | None = None, *, order: int = 4, differentiate: str = "missing"
) -> Run:
    """Filter a run and fill in its rates and accelerations.

    Parameters
    ----------
    run : Run
    cutoff : float, optional
        Low-pass cutoff, Hz, applied to q and tau (and to given qd, qdd). None: no filtering
        (a simulated run, or one filtered by its logger).
    order : int, optional
    differentiate : {"missing", "always"}
        Differentiate q where the run gives no qd (qdd), or always (ignoring those given).

    Returns
    -------
    Run
        With qd and qdd set. Samples must be evenly spaced to differentiate and filter.
    """
    if differentiate not in ("missing", "always"):
        raise ValueError(f"differentiate must be 'missing' or 'always', got {differentiate!r}")
    dt = np.diff(run.t)
    even = np.allclose(dt, dt.mean(), rtol=1e-3, atol=0)
    needs = differentiate == "always" or run.qd is None or run.qdd is None
    if (cutoff is not None or needs) and not even:
        raise ValueError(f"{run.name}: samples are not evenly spaced; resample before filtering")
    f = (lambda x: lowpass(x, run.rate, cutoff, order)) if cutoff is not None else (lambda x: x)
    q, tau = f(run.q), f(run.tau)
    qd = run.qd if differentiate == "missing" else None
    qdd = run.qdd if differentiate == "missing" else None
    qd = f(qd) if qd is not None else np.gradient(q, run.t, axis=0, edge_order=2)
    qdd = f(qdd) if qdd is not None else np.gradient(qd, run.t, axis=0, edge_order=2)
    return replace(run, q=q, tau=tau, qd=qd, qdd=qdd)


@dataclass(frozen=True)
class Samples:
    """Several runs stacked for a fit.

    Attributes
    ----------
    q, qd, qdd, tau : ndarray, shape (N, dof)
    keep : ndarray of bool, shape (N, dof)
        Which (sample, coordinate) equations enter the fit (False: near-zero velocity, or the
        filter's edge).
    runs : tuple of str
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    keep: np.ndarray
    runs: tuple


def stack_runs(runs, *, min_velocity: float = DEFAULT_MIN_VELOCITY, trim: int = 0) -> Samples:
    """Stack prepared runs; mark the equations of near-zero velocity to be left out.

    Parameters
    ----------
    runs : sequence of Run
        With qd and qdd (see :func:`prepare`).
    min_velocity : float, optional
        Equations (sample k, coordinate j) with |qd_kj| below this are left out.
    trim : int, optional
        Samples dropped at each end of every run (filter and differentiation edges).

    Returns
    -------
    Samples
    """
    runs = list(runs)
    if not runs:
        raise ValueError("no runs to identify from")
    dofs = {r.dof for r in runs}
    if len(dofs) != 1:
        raise ValueError(f"runs have different numbers of coordinates: {sorted(dofs)}")
    parts = {k: [] for k in ("q", "qd", "qdd", "tau")}
    for r in runs:
        if r.qd is None or r.qdd is None:
            raise ValueError(f"{r.name}: no qd / qdd; call prepare(run) first")
        sl = slice(trim, len(r) - trim if trim else None)
        for k in parts:
            parts[k].append(getattr(r, k)[sl])
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    if arrays["q"].shape[0] == 0:
        raise ValueError("no samples left after trimming the runs")
    keep = np.abs(arrays["qd"]) >= float(min_velocity)
    if min_velocity > 0:
        check_masked(runs, [np.abs(qd) >= float(min_velocity) for qd in parts["qd"]], min_velocity)
    return Samples(keep=keep, runs=tuple(r.name for r in runs), **arrays)
