"""The Dask path: the same parameters as in memory, on a dataset split into many chunks."""

from __future__ import annotations

import numpy as np
import pytest
from identification_support import simulated_run, trajectory

import dhdyn
from dhdyn.identification import identify
from dhdyn.identification.distributed import (
    client_for,
    identify_dask,
    runs_as_dask,
    runs_rate,
)

pytest.importorskip("dask.distributed")
SAME = 1e-9  # relative agreement of the least-squares parameters
# The consistent fit is an interior-point solve on the same factors: equal to the solver's
# tolerance (rounding differences of the QR move its iterates), not to rounding.
SAME_CONSISTENT = 1e-6


@pytest.fixture(scope="module")
def data():
    robot = dhdyn.load("puma560")
    runs = [simulated_run(robot, trajectory(robot, seed=s), 250, seed=s)[0] for s in (11, 12)]
    return robot, runs


@pytest.fixture(scope="module")
def client():
    with client_for() as c:  # a local cluster, threads in this process
        yield c


@pytest.mark.parametrize("method", ["ols", "wls", "consistent"])
def test_dask_gives_the_in_memory_parameters(data, client, method):
    robot, runs = data
    q, qd, qdd, tau = (
        np.concatenate([getattr(r, k) for r in runs]) for k in ("q", "qd", "qdd", "tau")
    )
    prior = "file" if method == "consistent" else None
    memory = identify(robot, runs, method=method, prior=prior)
    dask_fit = identify_dask(robot, q, qd, qdd, tau, method, prior, chunk=37, client=client)
    assert len(q) / 37 > 12  # many chunks
    scale = np.abs(memory.values).max()
    tol = SAME_CONSISTENT if method == "consistent" else SAME
    np.testing.assert_allclose(dask_fit.values, memory.values, rtol=0, atol=tol * scale)
    np.testing.assert_allclose(dask_fit.std, memory.std, rtol=1e-7)
    assert dask_fit.equations == memory.equations


def test_dask_keeps_the_robot_files_bounds(client):
    """The consistent fit on Dask uses the robot file's [identification.bounds] by default, as
    the in-memory one: the same bounds, the same parameters; bounds=False drops them."""
    robot = dhdyn.load("dvrk-psm")
    run, _ = simulated_run(robot, trajectory(robot, seed=3), 200, seed=9)
    memory = identify(robot, run, method="consistent")
    dask_fit = identify_dask(robot, run.q, run.qd, run.qdd, run.tau, "consistent", client=client)
    assert dask_fit.info["bounds"] == memory.info["bounds"] is not None
    assert dask_fit.info["bounds_broken"] == []
    from dhdyn.identification.fit import parameter_structure

    bodies = [k for _, k in parameter_structure(robot).bodies]  # each body's mass
    masses = memory.parameters[bodies]
    # the consistent fit is an interior-point solve: equal to its tolerance (as above)
    tol = SAME_CONSISTENT * np.abs(memory.values).max()
    np.testing.assert_allclose(dask_fit.values, memory.values, rtol=0, atol=tol)
    np.testing.assert_allclose(dask_fit.parameters[bodies], masses, rtol=1e-3, atol=1e-6)
    free = identify_dask(
        robot, run.q, run.qd, run.qdd, run.tau, "consistent", client=client, bounds=False
    )
    assert free.info["bounds"] is None


def test_npz_runs_are_read_lazily(data, tmp_path, client):
    robot, runs = data
    paths = [r.save(tmp_path / f"r{k}.npz", robot.coordinates) for k, r in enumerate(runs)]
    arrays = runs_as_dask(paths, robot.coordinates, chunk=64)
    assert arrays[0].shape == (500, 6) and arrays[0].numblocks[0] == 8
    fit = identify_dask(robot, *arrays, "ols", client=client)
    memory = identify(robot, paths, method="ols")
    np.testing.assert_allclose(
        fit.values, memory.values, rtol=0, atol=SAME * np.abs(memory.values).max()
    )


def test_an_effort_lag_is_applied_run_by_run(data, tmp_path, client):
    """Lags given in seconds (a whole and a fractional number of samples) pair each NPZ run's
    efforts with its own earlier states, as in memory: the same parameters and equations
    (shifting the stacked arrays as one would pair the first run's last states with the
    second run's efforts, and fit other numbers)."""
    robot, runs = data
    rate = runs[0].rate
    lag = {"q2": 2 / rate, "q3": 1.5 / rate}
    paths = [r.save(tmp_path / f"r{k}.npz", robot.coordinates) for k, r in enumerate(runs)]
    arrays = runs_as_dask(paths, robot.coordinates, chunk=64)
    fit = identify_dask(robot, *arrays, "wls", client=client, effort_lag=lag, rate=rate)
    memory = identify(robot, paths, method="wls", effort_lag=lag)
    scale = np.abs(memory.values).max()
    np.testing.assert_allclose(fit.values, memory.values, rtol=0, atol=SAME * scale)
    assert fit.equations == memory.equations
    assert fit.samples == memory.samples == sum(len(r.t) - 2 for r in runs)  # 2: ceil(1.5)
    assert fit.effort_lag == pytest.approx({**dict.fromkeys(robot.coordinates, 0.0), **lag})
    assert fit.info["effort_lag"]["source"] == "effort_lag"
    plain = identify_dask(robot, *arrays, "wls", client=client)
    assert plain.effort_lag is None
    assert np.abs(plain.values - fit.values).max() > 1e3 * SAME * scale
    # a validation run is paired the same way
    predicted = fit.predict(runs[0])
    assert predicted.shape == (len(runs[0].t) - 2, robot.dof)


def test_the_dask_path_takes_lags_in_seconds_only(data):
    robot, runs = data
    r = runs[0]
    with pytest.raises(ValueError, match="'auto' is not available on the Dask path"):
        identify_dask(robot, r.q, r.qd, r.qdd, r.tau, effort_lag="auto")
    with pytest.raises(ValueError, match=r"needs the arrays' sample rate \(rate=, Hz\)"):
        identify_dask(robot, r.q, r.qd, r.qdd, r.tau, effort_lag=0.01)


def test_the_runs_rate_comes_from_their_t(data, tmp_path):
    """runs_rate reads each NPZ run's t: the rate the in-memory Run has, None without t, and
    one message naming the run for uneven, mixed or missing sampling."""
    robot, runs = data
    paths = [r.save(tmp_path / f"r{k}.npz", robot.coordinates) for k, r in enumerate(runs)]
    assert runs_rate(paths) == pytest.approx(runs[0].rate, rel=1e-12)
    r = runs[0]
    arrays = {"q": r.q, "qd": r.qd, "qdd": r.qdd, "tau": r.tau}
    np.savez(tmp_path / "no_t.npz", **arrays)
    assert runs_rate([tmp_path / "no_t.npz"]) is None
    with pytest.raises(ValueError, match=r"no_t.npz: no t, so no sample rate"):
        runs_rate([paths[0], tmp_path / "no_t.npz"])
    uneven = r.t.copy()
    uneven[5:] += 0.5 / r.rate
    np.savez(tmp_path / "uneven.npz", t=uneven, **arrays)
    with pytest.raises(ValueError, match=r"uneven.npz: samples are not evenly spaced"):
        runs_rate([tmp_path / "uneven.npz"])
    np.savez(tmp_path / "slow.npz", t=2 * r.t, **arrays)
    with pytest.raises(ValueError, match=r"slow.npz: sampled at .* Hz, .*r0.npz at"):
        runs_rate([paths[0], tmp_path / "slow.npz"])


def test_a_local_cluster_is_started_when_no_client_is_given(data):
    robot, runs = data
    r = runs[0]
    fit = identify_dask(robot, r.q, r.qd, r.qdd, r.tau, "ols", chunk=100)
    np.testing.assert_allclose(fit.values, identify(robot, r, "ols").values, rtol=1e-9, atol=1e-12)


def test_errors(data, tmp_path):
    robot, runs = data
    r = runs[0]
    with pytest.raises(ValueError, match="same number of samples"):
        identify_dask(robot, r.q, r.qd, r.qdd, r.tau[:-1], "ols")
    np.savez(tmp_path / "x.npz", t=r.t, q=r.q, tau=r.tau)
    with pytest.raises(ValueError, match="needs qd and qdd"):
        runs_as_dask([tmp_path / "x.npz"], robot.coordinates)


def test_a_scheduler_address(data):
    """The path for a remote ``dask.distributed`` scheduler, here a local one's address."""
    from dask.distributed import LocalCluster

    robot, runs = data
    r = runs[0]
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as c:
        fit = identify_dask(
            robot, r.q, r.qd, r.qdd, r.tau, "ols", chunk=64, address=c.scheduler_address
        )
    np.testing.assert_allclose(fit.values, identify(robot, r, "ols").values, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    ("chunk", "message"),
    [
        (0, "chunk must be at least 16 samples"),
        (1, "chunk must be at least 16 samples"),
        (2.5, "chunk must be a whole number of samples"),
        (True, "chunk must be a whole number of samples"),
        (20, r"chunk must be at least \d+ samples for puma560"),
    ],
)
def test_chunk_is_checked(data, chunk, message):
    robot, runs = data
    r = runs[0]
    with pytest.raises(ValueError, match=message):
        identify_dask(robot, r.q, r.qd, r.qdd, r.tau, "ols", chunk=chunk)


def test_nan_is_named_by_run_and_sample(data, tmp_path, client):
    robot, runs = data
    r = runs[0]
    tau = r.tau.copy()
    tau[123, 1] = np.nan
    with pytest.raises(ValueError, match=r"the samples: sample 123, tau column 2: NaN"):
        identify_dask(robot, r.q, r.qd, r.qdd, tau, "ols", chunk=64, client=client)
    good = r.save(tmp_path / "good.npz", robot.coordinates)
    np.savez(tmp_path / "nan.npz", t=r.t, q=r.q, qd=r.qd, qdd=r.qdd, tau=tau)
    arrays = runs_as_dask([good, tmp_path / "nan.npz"], robot.coordinates, chunk=64)
    with pytest.raises(ValueError, match=r"nan.npz: tau\[123, 1\] \(sample 123, column 2\): NaN"):
        identify_dask(robot, *arrays, "ols", client=client)
    np.savez(tmp_path / "c.npz", t=r.t, q=r.q + 0j, qd=r.qd, qdd=r.qdd, tau=r.tau)
    with pytest.raises(ValueError, match="c.npz: array q is complex"):
        runs_as_dask([tmp_path / "c.npz"], robot.coordinates)
