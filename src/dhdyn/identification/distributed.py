"""Identification from datasets larger than memory: Dask arrays, a local or remote cluster.

The samples are Dask arrays q, qd, qdd, tau of shape (N, dof), chunked along the samples (one
chunk must fit a worker's memory; the whole need not fit anywhere). Each chunk's base regressor
is evaluated where the chunk lives (``map_blocks``), giving per coordinate j the tall, skinny
array [W_j | tau_j] of shape (N, b + 1); its R factor comes from Dask's tall-skinny QR
(``dask.array.linalg.tsqr``, Benson, Gleich and Demmel 2013): QR per chunk, then QR of the
stacked small factors. Only those (b + 1) x (b + 1) factors come back to the client, and the
fit itself (OLS, WLS or consistent) is :func:`dhdyn.identification.fit.fit_from_statistics`,
the same code as in memory.

Without a scheduler address a local cluster is started for the call (threads in this process,
``LocalCluster(processes=False)``) and closed afterwards; with one
(``"tcp://host:8786"``) the work goes to that ``dask.distributed`` scheduler, whose workers
must have dhdyn installed.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dhdyn.identification.blas import with_one_blas_thread
from dhdyn.identification.data import DEFAULT_MIN_VELOCITY
from dhdyn.identification.fit import (
    DEFAULT_PRIOR_WEIGHT,
    Processing,
    Statistics,
    base_of,
    base_regressor_for,
    fit_from_statistics,
    resolve_bounds,
    resolve_prior,
)
from dhdyn.identification.lag import (
    EFFORT_LAG_AUTO,
    EVEN_SAMPLING,
    even_rate,
    resolve_effort_lag,
    samples_of,
    shifted_column,
)
from dhdyn.identification.methods import DEFAULT_METHOD, method_named
from dhdyn.identification.readers import npy_header, read_npz, shown_path
from dhdyn.robot import load

DEFAULT_CHUNK = 20_000  # samples per chunk when the arrays are given as NumPy
# Fewer samples per chunk make one task per handful of samples: the scheduler's cost per task
# (about a millisecond) then outweighs the regressor's. The tall-skinny QR also needs every
# chunk at least as tall as its factor is wide (b + 1): checked per robot.
MIN_CHUNK = 16


def check_chunk(chunk) -> int:
    """``chunk`` as a whole number of samples per chunk, at least ``MIN_CHUNK``."""
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)):
        raise ValueError(
            f"chunk must be a whole number of samples (at least {MIN_CHUNK}), got {chunk!r}"
        )
    if chunk < MIN_CHUNK:
        raise ValueError(
            f"chunk must be at least {MIN_CHUNK} samples (one Dask task per chunk), got {chunk}"
        )
    return int(chunk)


def _where(sources, start: int, k: int) -> str:
    """Sample ``start + k`` of the stacked arrays, named by its run and its sample there."""
    n = start + k
    for name, first, stop in sources:
        if first <= n < stop:
            return f"{name}: sample {n - first}"
    return f"sample {n}"


def _blocks(
    q,
    qd,
    qdd,
    tau,
    *,
    robot_file,
    constants,
    gravity,
    min_velocity,
    backend,
    sources,
    block_info=None,
):
    """One chunk's [W_j | tau_j] for every coordinate, shape (n, dof * (b + 1))."""
    start = block_info[0]["array-location"][0][0] if block_info else 0
    for key, arr in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            k, j = (int(v) for v in bad[0])
            raise ValueError(
                f"{_where(sources, start, k)}, {key} column {j + 1}: "
                f"{'NaN' if np.isnan(arr[k, j]) else 'inf'}"
            )
    robot, base = _robot_cache(robot_file, constants, gravity, backend)
    keep = np.abs(qd) >= min_velocity
    n, dof = q.shape
    W = base.regressor(q, qd, qdd).reshape(n, dof, -1)
    Z = np.concatenate([W, tau[:, :, None]], axis=2) * keep[:, :, None]
    return Z.reshape(n, -1)


_CACHE: dict = {}
_LOCK = threading.Lock()  # the threads of a worker share the cache: compute it once


def _robot_cache(robot_file, constants, gravity, backend):
    """One Robot per worker and model (its base parameters are computed once)."""
    key = (robot_file, tuple(sorted(constants.items())), tuple(gravity), backend)
    with _LOCK:
        if key not in _CACHE:
            _CACHE.clear()
            robot = load(robot_file, constants=constants, gravity=gravity)
            _CACHE[key] = (robot, base_regressor_for(robot, backend))
        return _CACHE[key]


@contextlib.contextmanager
def client_for(address: str | None = None, workers: int = 1, threads: int = 2):
    """A ``dask.distributed`` client: of the scheduler at ``address``, or of a local cluster."""
    from dask.distributed import Client, LocalCluster

    if address:
        with Client(address) as client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=threads,
            processes=False,
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _as_dask(name, value, dof, chunk):
    import dask.array as da

    arr = (
        value
        if isinstance(value, da.Array)
        else da.from_array(np.asarray(value), chunks=(chunk, dof))
    )
    if arr.ndim != 2 or arr.shape[1] != dof:
        raise ValueError(f"{name} must have shape (N, {dof}); got {arr.shape}")
    return arr.rechunk({1: dof})


def dask_statistics(
    robot,
    q,
    qd,
    qdd,
    tau,
    *,
    min_velocity=DEFAULT_MIN_VELOCITY,
    chunk=DEFAULT_CHUNK,
    backend=None,
    lags=None,
):
    """The per-coordinate R factors of [W_j | tau_j] as a lazy Dask computation.

    ``lags`` (samples per coordinate's effort, shape (dof,), or None) pairs each run's
    effort j with its state lags[j] earlier, run by run (:func:`lagged`).

    Returns
    -------
    list of dask arrays, shape (b + 1, b + 1) each, the count of kept equations per
    coordinate (a dask array of shape (dof,)), and the number of samples fitted
    """
    import dask.array as da

    chunk = check_chunk(chunk)
    if not robot.model.path:
        raise ValueError(f"{robot.name} was not read from a file: Dask workers load it by path")
    dof = robot.dof
    sources = getattr(q, "_dhdyn_sources", None)  # set by runs_as_dask: which run is where
    q, qd, qdd, tau = (
        _as_dask(n, v, dof, chunk) for n, v in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau))
    )
    if len({a.shape[0] for a in (q, qd, qdd, tau)}) != 1:
        raise ValueError("q, qd, qdd and tau must have the same number of samples")
    qd, qdd, tau = (a.rechunk(q.chunks) for a in (qd, qdd, tau))
    sources = tuple(sources or (("the samples", 0, q.shape[0]),))
    if lags is not None and np.any(lags):
        q, qd, qdd, tau, sources = lagged(q, qd, qdd, tau, sources, lags, chunk)
    width = len(base_of(robot).names) + 1
    if len(q.chunks[0]) > 1 and min(q.chunks[0][:-1]) < width:
        raise ValueError(
            f"chunk must be at least {width} samples for {robot.name} (the tall-skinny QR "
            f"needs chunks as tall as its {width} columns), got chunks of {min(q.chunks[0][:-1])}"
        )
    Z = da.map_blocks(
        _blocks,
        q,
        qd,
        qdd,
        tau,
        robot_file=str(robot.model.path),
        constants=dict(robot.constants),
        gravity=tuple(robot.gravity),
        min_velocity=float(min_velocity),
        backend=backend,
        sources=sources,
        chunks=(q.chunks[0], (dof * width,)),
        dtype=float,
        meta=np.empty((0, 0)),
    )
    factors = []
    for j in range(dof):
        Zj = Z[:, j * width : (j + 1) * width]
        factors.append(da.linalg.tsqr(Zj)[1])
    counts = (da.absolute(qd) >= min_velocity).sum(axis=0)
    return factors, counts, int(q.shape[0])


def lagged(q, qd, qdd, tau, sources, lags, chunk):
    """Each run (``sources``: name, first, stop) with effort j paired with the state lags[j]
    samples earlier, as :func:`dhdyn.identification.lag.shift_efforts` pairs a run in memory
    (the same :func:`~dhdyn.identification.lag.shifted_column`): the run's states lose their
    last ceil(max(lags)) samples; the runs stacked again, and their new ``sources``."""
    import dask
    import dask.array as da

    cut = math.ceil(float(np.max(lags)))
    parts = {k: [] for k in ("q", "qd", "qdd", "tau")}
    out_sources, start = [], 0
    for name, first, stop in sources:
        size = stop - first - cut
        if size <= 0:
            raise ValueError(
                f"{name}: its {stop - first} samples are too few for an effort lag of {cut} samples"
            )
        for key, arr in (("q", q), ("qd", qd), ("qdd", qdd)):
            parts[key].append(arr[first : first + size])
        columns = [
            da.from_delayed(
                dask.delayed(shifted_column)(tau[first:stop, j], float(d), size),
                (size,),
                dtype=float,
            )
            for j, d in enumerate(lags)
        ]
        parts["tau"].append(da.stack(columns, axis=1))
        out_sources.append((name, start, start + size))
        start += size
    dof = q.shape[1]
    arrays = [da.concatenate(parts[k]).rechunk((chunk, dof)) for k in ("q", "qd", "qdd", "tau")]
    return (*arrays, tuple(out_sources))


@with_one_blas_thread
def identify_dask(
    robot,
    q,
    qd,
    qdd,
    tau,
    method: str = DEFAULT_METHOD,
    prior=None,
    *,
    address: str | None = None,
    min_velocity: float = DEFAULT_MIN_VELOCITY,
    chunk: int = DEFAULT_CHUNK,
    prior_weight: float | None = None,
    backend: str | None = None,
    client=None,
    bounds=None,
    effort_lag=None,
    rate: float | None = None,
):
    """:func:`dhdyn.identify` on Dask arrays, on a local cluster or a scheduler's.

    Parameters
    ----------
    robot : dhdyn.Robot
        Read from a file (workers load it by path: shipped models work everywhere).
    q, qd, qdd, tau : dask.array.Array or ndarray, shape (N, dof)
        Chunked along the samples (NumPy input is split into ``chunk`` samples).
    method, prior, bounds : see :func:`dhdyn.identify` (the robot file's bounds by default)
    address : str, optional
        A ``dask.distributed`` scheduler ("tcp://host:8786"); default: a local cluster for
        this call.
    client : dask.distributed.Client, optional
        Use this client instead (``address`` is then ignored).
    backend : {"auto", "numpy", "compiled"}, optional
        The workers' regressor (see :func:`dhdyn.identify`; a compiled build is per machine,
        in its cache).
    effort_lag : None, 0, float or mapping {coordinate: s}
        The lag of the measured efforts behind the state (:mod:`dhdyn.identification.lag`),
        applied to each run of the arrays (those of :func:`runs_as_dask`; arrays given
        otherwise are one run): its effort j paired with the state lag_j earlier, the run's
        last ceil(max lag * rate) states dropped, as :func:`dhdyn.identify` does in memory.
        The arrays' efforts are the coordinates', so a mapping names coordinates. None: the
        robot file's ``[identification] effort_lag`` where it gives seconds; its ``"auto"``
        is not applied (the choice fits every lag tried on the runs: choose the lags in
        memory, on one run, and give them here), ``fit.info["effort_lag_not_applied"]``
        says so; ``"auto"`` given here is refused. 0: none.
    rate : float, optional
        Samples per second of the arrays: needed with a lag.

    Returns
    -------
    Fit
    """
    import dask

    method_named(method)  # a ValueError naming the choices
    lags, not_applied = _dask_lags(robot, effort_lag, rate)
    file_lag = getattr(robot.model, "identification_effort_lag", None)
    bounds = resolve_bounds(robot, bounds, method)
    started = time.perf_counter()
    factors, counts, n = dask_statistics(
        robot,
        q,
        qd,
        qdd,
        tau,
        min_velocity=min_velocity,
        chunk=chunk,
        backend=backend,
        lags=lags,
    )
    ctx = contextlib.nullcontext(client) if client is not None else client_for(address)
    with ctx as c:
        computed = (
            c.compute([*factors, counts], sync=True)
            if c is not None
            else dask.compute(*factors, counts)
        )
    *Rs, counts_np = computed
    width = Rs[0].shape[1]
    R = np.zeros((len(Rs), width, width))
    for j, Rj in enumerate(Rs):
        R[j, : Rj.shape[0]] = Rj[:width]
    stats = Statistics(R, np.asarray(counts_np))
    t_stats = time.perf_counter() - started
    fit = fit_from_statistics(
        robot,
        base_of(robot),
        stats,
        method,
        resolve_prior(robot, prior),
        DEFAULT_PRIOR_WEIGHT if prior_weight is None else prior_weight,
        n,
        ("dask",),
        t_stats,
        bounds,
    )
    _record_lag(fit, robot, effort_lag, file_lag, lags, rate, not_applied, min_velocity)
    return fit


def _dask_lags(robot, effort_lag, rate):
    """The lag the Dask path applies, samples per coordinate's effort (None: none), and
    whether the robot file's ``"auto"`` goes unapplied."""
    if effort_lag == EFFORT_LAG_AUTO:
        raise ValueError(
            "effort_lag='auto' is not available on the Dask path (it fits every lag tried): "
            "choose the lags with dhdyn.identify on a run and give them in seconds"
        )
    lag = resolve_effort_lag(robot, effort_lag)
    if lag == EFFORT_LAG_AUTO:
        return None, True
    lags = None if lag is None else _coordinate_lags(robot, lag, rate)
    return (lags if lags is not None and np.any(lags) else None), False


def _record_lag(fit, robot, effort_lag, file_lag, lags, rate, not_applied, min_velocity):
    """``fit.effort_lag``, its processing and ``fit.info``'s record of the lag applied (or of
    the robot file's ``"auto"``, not applied)."""
    if not_applied:
        fit.info["effort_lag_not_applied"] = (
            f"the robot file's [identification] effort_lag ({file_lag!r}): the Dask path "
            "does not choose lags (give them in seconds)"
        )
    if lags is None:
        return
    coords = robot.coordinates
    fit.effort_lag = {c: float(d) / float(rate) for c, d in zip(coords, lags, strict=True)}
    fit.processing = Processing(min_velocity=min_velocity, effort_lag=fit.effort_lag)
    fit.info["effort_lag"] = {
        "given": effort_lag if effort_lag is not None else file_lag,
        "source": "effort_lag" if effort_lag is not None else "robot file",
        "lags": dict(fit.effort_lag),
    }


def _coordinate_lags(robot, lag, rate) -> np.ndarray:
    """A resolved lag (s, or {name: s}) as samples per coordinate's effort, shape (dof,)."""
    if rate is None or not (math.isfinite(rate) and rate > 0):
        raise ValueError(
            f"an effort lag on the Dask path needs the arrays' sample rate (rate=, Hz), got "
            f"{rate!r}"
        )
    coords = tuple(robot.coordinates)
    if isinstance(lag, Mapping):
        other = [n for n, d in lag.items() if d > 0 and n not in coords]
        if other:
            raise ValueError(
                f"effort_lag names {', '.join(other)}, but the Dask path's efforts are the "
                f"coordinates' ({', '.join(coords)}): give the lag of each coordinate's effort"
            )
        seconds = np.array([float(lag.get(c, 0.0)) for c in coords])
    else:
        seconds = np.full(len(coords), float(lag))
    return samples_of(seconds, rate)


def runs_rate(paths) -> float | None:
    """The one sample rate of NPZ runs, from their ``t`` (what ``rate=`` of
    :func:`identify_dask` needs with an effort lag).

    Parameters
    ----------
    paths : sequence of str or Path
        The runs of :func:`runs_as_dask`.

    Returns
    -------
    float or None
        Samples per second; None when no run holds ``t``.

    Raises
    ------
    ValueError
        When only some runs hold ``t``, a run's samples are not evenly spaced, or the runs'
        rates differ (the message names the run).
    """
    rates = {}
    for path in paths:
        shown = shown_path(path)
        t = read_npz(Path(path), shown, (), ("t",))[0].get("t")
        if t is None:
            rates[shown] = None
            continue
        t = np.ravel(t)
        if len(t) < 2 or not np.all(np.diff(t) > 0):
            raise ValueError(f"{shown}: t must increase, with at least 2 samples")
        rates[shown] = even_rate(t, shown)
    known = {k: r for k, r in rates.items() if r is not None}
    if not known:
        return None
    if len(known) < len(rates):
        missing = ", ".join(k for k, r in rates.items() if r is None)
        raise ValueError(f"{missing}: no t, so no sample rate (the other runs hold t)")
    first, rate = next(iter(known.items()))
    for shown, other in known.items():
        if not math.isclose(other, rate, rel_tol=EVEN_SAMPLING):
            raise ValueError(
                f"{shown}: sampled at {other:g} Hz, {first} at {rate:g} Hz: an effort lag on "
                "the Dask path needs runs of one sample rate"
            )
    return rate


def runs_as_dask(paths, coordinates, chunk: int = DEFAULT_CHUNK):
    """Lazy Dask arrays q, qd, qdd, tau from NPZ runs that hold qd and qdd.

    Each file is read only when a worker needs it; its shape comes from the NPZ headers,
    which are checked first (real dtype, shape (N, dof), the same N in every array).

    Returns
    -------
    tuple of 4 dask.array.Array, shape (N, dof)
    """
    import zipfile

    import dask
    import dask.array as da

    chunk = check_chunk(chunk)
    dof = len(coordinates)
    parts = {k: [] for k in ("q", "qd", "qdd", "tau")}
    sources = []
    start = 0
    for path in paths:
        shown = shown_path(path)
        path = Path(path)
        if path.suffix.lower() != ".npz":
            raise ValueError(f"{shown}: the Dask path reads .npz runs (with qd and qdd)")
        try:
            zf = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, OSError) as exc:
            raise ValueError(f"{shown}: not an NPZ (a zip of .npy arrays): {exc}") from None
        with zf:
            shapes = {}
            for key in parts:
                if f"{key}.npy" not in zf.namelist():
                    raise ValueError(f"{shown}: no array {key} (the Dask path needs qd and qdd)")
                shape = npy_header(zf, f"{key}.npy", shown).shape
                if len(shape) != 2 or shape[1] != dof:
                    raise ValueError(f"{shown}: {key} has shape {shape}, expected (N, {dof})")
                shapes[key] = shape
        if len({s[0] for s in shapes.values()}) != 1:
            raise ValueError(
                f"{shown}: q, qd, qdd, tau have different numbers of samples "
                f"({', '.join(f'{k} {v[0]}' for k, v in shapes.items())})"
            )
        n = shapes["q"][0]
        sources.append((shown, start, start + n))
        start += n
        for key in parts:
            arr = da.from_delayed(
                dask.delayed(_load_key)(str(path), key, shown), shapes[key], dtype=float
            )
            parts[key].append(arr)
    if not sources:
        raise ValueError("no runs for the Dask path")
    out = [da.concatenate(parts[k]).rechunk((chunk, dof)) for k in ("q", "qd", "qdd", "tau")]
    out[0]._dhdyn_sources = tuple(sources)
    return tuple(out)


def _load_key(path: str, key: str, shown: str) -> np.ndarray:
    arr = read_npz(Path(path), shown, (key,))[0][key]
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        k, j = (int(v) for v in bad[0])
        raise ValueError(
            f"{shown}: {key}[{k}, {j}] (sample {k}, column {j + 1}): "
            f"{'NaN' if np.isnan(arr[k, j]) else 'inf'}"
        )
    return arr
