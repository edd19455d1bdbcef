"""Measured runs: reading, zero-phase filtering, differentiation, and stacking for a fit.

A run is what :meth:`dhdyn.simulation.SimulationResult.save` writes, or the same columns from
any logger: an NPZ with ``t`` (T,), ``q``, ``tau`` (T, dof) and optionally ``qd``, ``qdd``; or a
CSV whose header names the columns ``t``, ``q_<coordinate>``, ``tau_<coordinate>`` (and
``qd_<coordinate>``, ``qdd_<coordinate>``), in any order, other columns ignored. The header
may be a ``# `` comment line, as dhdyn writes it, or a plain first line.

Filtering is a Butterworth low-pass run forwards and backwards (``scipy.signal.sosfiltfilt``,
the second-order-sections form of ``filtfilt``: zero phase, so torques and positions stay
aligned in time); velocities and accelerations are central
differences of the filtered positions (``numpy.gradient``, second order) where the run has none.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

# Samples whose rate is below this (rad/s or m/s) are left out of a fit, per coordinate:
# there the Coulomb friction's sign is unknown. Zero keeps everything.
DEFAULT_MIN_VELOCITY = 1e-3
MAX_RUN_SAMPLES = 50_000_000  # a bound on what one file may make us allocate


@dataclass(frozen=True)
class Run:
    """One run of a robot: samples of positions, rates, accelerations and torques.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Seconds, increasing.
    q, tau : ndarray, shape (T, dof)
    qd, qdd : ndarray, shape (T, dof), or None
        None where the run gives none (see :func:`prepare`).
    name : str
        Where it came from (a file name).
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    name: str = "run"

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float).reshape(-1)
        object.__setattr__(self, "t", t)
        for key in ("q", "tau", "qd", "qdd"):
            value = getattr(self, key)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim == 1:
                arr = arr[:, None]
            if arr.ndim != 2 or arr.shape[0] != t.shape[0]:
                raise ValueError(
                    f"{self.name}: {key} must have shape ({t.shape[0]}, dof), got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{self.name}: {key} contains NaN or inf")
            object.__setattr__(self, key, arr)
        dofs = {
            getattr(self, k).shape[1]
            for k in ("q", "tau", "qd", "qdd")
            if getattr(self, k) is not None
        }
        if len(dofs) != 1:
            raise ValueError(f"{self.name}: q, tau, qd, qdd have different numbers of columns")
        if t.shape[0] < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError(f"{self.name}: t must be at least 2 increasing finite times")

    @property
    def dof(self) -> int:
        return self.q.shape[1]

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def rate(self) -> float:
        """Mean sample rate, Hz."""
        return (len(self.t) - 1) / (self.t[-1] - self.t[0])

    def save(self, path, coordinates) -> Path:
        """Write the run as NPZ or CSV (columns t, q_c, qd_c, qdd_c, tau_c per coordinate c)."""
        return save_run(path, self, coordinates)


def save_run(path, run: Run, coordinates, fields=("q", "qd", "qdd", "tau")) -> Path:
    """Write ``run`` as ``.npz`` or ``.csv``, naming the columns after ``coordinates``."""
    path = Path(path)
    fields = [(k, getattr(run, k)) for k in fields if getattr(run, k) is not None]
    if path.suffix.lower() == ".npz":
        np.savez(path, t=run.t, **dict(fields))
    elif path.suffix.lower() == ".csv":
        names = ["t"] + [f"{k}_{c}" for k, _ in fields for c in coordinates]
        data = np.column_stack([run.t] + [a for _, a in fields])
        np.savetxt(path, data, delimiter=",", header=",".join(names), fmt="%.17g", comments="")
    else:
        raise ValueError(f"{path}: a run is saved as .csv or .npz")
    return path


def load_run(path, coordinates) -> Run:
    """Read a run from NPZ or CSV.

    Parameters
    ----------
    path : str or Path
    coordinates : sequence of str
        The robot's coordinates, naming the CSV columns ``q_<coordinate>`` and so on.

    Returns
    -------
    Run

    Raises
    ------
    ValueError
        For a missing column or array, a wrong shape, NaN, or an unknown suffix, naming the
        file.
    """
    path = Path(path)
    coordinates = list(coordinates)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ValueError(f"{path}: no such run file")
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in ("t", "q", "tau") if k not in data.files]
                if missing:
                    raise ValueError(f"{path}: no array {', '.join(missing)} in the NPZ")
                arrays = {
                    k: np.array(data[k], dtype=float)
                    for k in ("t", "q", "tau", "qd", "qdd")
                    if k in data.files
                }
        except (OSError, ValueError) as exc:
            if str(exc).startswith(str(path)):
                raise
            raise ValueError(f"{path}: not a readable NPZ ({exc})") from None
    elif suffix == ".csv":
        arrays = _read_csv(path, coordinates)
    else:
        raise ValueError(
            f"{path}: a run is a .csv or .npz file, not {path.suffix or 'no suffix'!r}"
        )
    if arrays["t"].size > MAX_RUN_SAMPLES:
        raise ValueError(f"{path}: more than {MAX_RUN_SAMPLES} samples; use the Dask path")
    dof = len(coordinates)
    for key in ("q", "tau", "qd", "qdd"):
        if key in arrays and (arrays[key].ndim != 2 or arrays[key].shape[1] != dof):
            raise ValueError(
                f"{path}: {key} must have {dof} columns ({', '.join(coordinates)}), "
                f"got shape {arrays[key].shape}"
            )
    try:
        return Run(name=path.name, **arrays)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}".replace(f"{path.name}: ", "")) from None


def _read_csv(path: Path, coordinates) -> dict:
    header, skip = None, 0
    with path.open() as fh:
        for skip, line in enumerate(fh, start=1):
            text = line.lstrip("#").strip()
            if "t" in [n.strip() for n in text.split(",")]:
                header = text
                break
            if not line.startswith("#") or skip > 100:
                break
    if header is None:
        raise ValueError(f"{path}: no header line naming the columns (t, q_..., tau_...)")
    names = [n.strip() for n in header.split(",")]
    try:
        values = np.loadtxt(
            path, delimiter=",", comments="#", skiprows=skip, ndmin=2, max_rows=MAX_RUN_SAMPLES
        )
    except ValueError as exc:
        raise ValueError(f"{path}: not a CSV of numbers below the header ({exc})") from None
    if values.shape[1] != len(names):
        raise ValueError(f"{path}: {values.shape[1]} columns but {len(names)} names in the header")
    col = {n: values[:, i] for i, n in enumerate(names)}
    out = {"t": col["t"]}
    for key in ("q", "tau", "qd", "qdd"):
        keys = [f"{key}_{c}" for c in coordinates]
        present = [k in col for k in keys]
        if all(present):
            out[key] = np.column_stack([col[k] for k in keys])
        elif key in ("q", "tau"):
            missing = [k for k, p in zip(keys, present, strict=True) if not p]
            raise ValueError(f"{path}: no column {', '.join(missing)}")
    return out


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
    return Samples(keep=keep, runs=tuple(r.name for r in runs), **arrays)
