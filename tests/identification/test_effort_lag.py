"""The effort lag: measured efforts that trail the state, paired back and chosen on the fit run.

The runs are simulated: planar-2r with a coupled transmission (q2 = 0.5 m1 + 0.8 m2) and
actuator friction, its exact inverse dynamics on an analytic trajectory; each logged effort
column i (an actuator's, or a coordinate's in the mixed log) is the torque of the state d_i
earlier (the trajectory evaluated at t - d_i), plus a torque sensor's noise. The truth is
known independently of dhdyn's lag code: the lags simulated and the robot file's parameters.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from identification_support import FALSE_ALARM, TORQUE_NOISE, coupled_robot_text, trajectory
from scipy.stats import chi2, norm

import dhdyn
from dhdyn.errors import RobotFileError
from dhdyn.identification import identify, load_run
from dhdyn.identification.fit import base_of
from dhdyn.identification.lag import AUTO_MAX_LAG, MAX_CANDIDATES, shift_efforts
from dhdyn.identification.report import md, validation_errors

SAMPLES = 600  # over a 6 s period: 100 Hz, so a lag is a whole number of 10 ms samples
RATE = SAMPLES / 6.0


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    path = tmp_path_factory.mktemp("robots") / "coupled.toml"
    path.write_text(coupled_robot_text())
    return dhdyn.load(path)


def lagged_log(
    robot, path, lags: dict, seed: int, efforts=("m1", "m2"), noise=TORQUE_NOISE, rate=RATE
):
    """A CSV in dhdyn's columns whose effort column ``name`` is the torque of the state
    ``lags[name]`` seconds before its row (actuator efforts A^T tau, coordinate efforts tau),
    plus noise; returns the path and the noise-free efforts of the state of each row."""
    traj = trajectory(robot, seed=seed)
    t = np.arange(round(6.0 * rate)) / rate
    q, qd, qdd = traj.evaluate(t)
    A = robot.coordinates_from_actuators
    cols = {"t": t}
    cols.update({f"q_{c}": q[:, j] for j, c in enumerate(robot.coordinates)})
    cols.update({f"qd_{c}": qd[:, j] for j, c in enumerate(robot.coordinates)})
    cols.update({f"qdd_{c}": qdd[:, j] for j, c in enumerate(robot.coordinates)})
    rng = np.random.default_rng(seed)
    for name in efforts:
        earlier = traj.evaluate(t - lags.get(name, 0.0))
        tau = robot.inverse_dynamics(*earlier)
        if name in robot.coordinates:
            column = tau[:, robot.coordinates.index(name)]
        else:
            column = (tau @ A)[:, robot.actuators.index(name)]
        cols[f"tau_{name}"] = column + rng.normal(0.0, noise, len(t))
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    return path


def within_uncertainty(fit, truth) -> bool:
    """The chi-square of the whole vector and each estimate's z (Bonferroni) within bands."""
    d = fit.values - truth
    b = len(truth)
    whole = float(d @ np.linalg.solve(fit.covariance, d)) < chi2.ppf(1 - FALSE_ALARM, b)
    each = np.all(np.abs(d) < norm.isf(FALSE_ALARM / (2 * b)) * fit.std)
    return bool(whole and each)


LAGS = {"m1": 0.03, "m2": 0.07}  # 3 and 7 samples


@pytest.fixture(scope="module")
def logs(coupled, tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    fit = lagged_log(coupled, folder / "fit.csv", LAGS, seed=3)
    val = lagged_log(coupled, folder / "val.csv", LAGS, seed=5)
    return fit, val


def test_auto_recovers_each_efforts_lag_and_the_parameters(coupled, logs):
    fit_path, val_path = logs
    fit = identify(coupled, [fit_path], method="wls", effort_lag="auto")
    assert fit.effort_lag.keys() == LAGS.keys()
    for name, seconds in LAGS.items():
        assert abs(fit.effort_lag[name] - seconds) < 0.5 / RATE, fit.effort_lag
    truth = base_of(coupled).values()
    assert within_uncertainty(fit, truth)
    # what was chosen and how it is recorded
    info = fit.info["effort_lag"]
    assert info["given"] == "auto" and info["source"] == "effort_lag"
    assert info["max_lag"] == AUTO_MAX_LAG
    assert len(info["candidates"]) == round(AUTO_MAX_LAG * RATE) + 1
    # the fit is the fit with those lags given as numbers
    again = identify(coupled, [fit_path], method="wls", effort_lag=fit.effort_lag)
    np.testing.assert_array_equal(again.values, fit.values)
    # paired as logged, the same data give parameters far outside their uncertainty
    plain = identify(coupled, [fit_path], method="wls", effort_lag=0)
    assert plain.effort_lag is None and not within_uncertainty(plain, truth)
    # the validation run is paired the same way: its actuator-space error is the noise
    errors = validation_errors(fit, val_path)
    measured = load_run(val_path, coupled)
    # the run ends the longest lag earlier: whole samples, rounded up where it lies between
    assert len(errors["t"]) == len(measured.t) - math.ceil(max(fit.effort_lag.values()) * RATE)
    A = coupled.coordinates_from_actuators
    rms = np.sqrt(np.mean(((errors["predicted"] - errors["measured"]) @ A) ** 2, axis=0))
    assert np.all(rms < 1.3 * TORQUE_NOISE), rms
    unlagged = validation_errors(plain, val_path)
    assert np.all(unlagged["relative_actuators"] > 2 * errors["relative_actuators"])


def test_consistent_auto_finds_the_same_lags(coupled, logs):
    fit = identify(coupled, [logs[0]], method="consistent", prior="file", effort_lag="auto")
    assert fit.effort_lag == pytest.approx(LAGS, abs=0.5 / RATE)
    assert fit.consistent


def test_a_lag_between_samples_is_paired_by_interpolation(coupled, tmp_path):
    """Noise-free, m1's effort logged 3.4 samples after its state: the shifted run's m1 effort
    at row k is the torque of row k's state (the analytic trajectory's), to the spline's
    accuracy; whole samples would leave it 0.4 of a sample (4 ms) off."""
    path = lagged_log(coupled, tmp_path / "frac.csv", {"m1": 0.034}, seed=23, noise=0.0)
    run = load_run(path, coupled)
    shifted = shift_efforts(run, coupled, {"m1": 0.034})
    assert len(shifted.t) == SAMPLES - 4
    A = coupled.coordinates_from_actuators
    truth = coupled.inverse_dynamics(shifted.q, shifted.qd, shifted.qdd) @ A
    # away from m1's reversals, where its Coulomb friction jumps between two samples
    md = np.linalg.solve(A, shifted.qd.T).T[:, 0]
    smooth = np.array([len(set(np.sign(md[max(k - 4, 0) : k + 5]))) == 1 for k in range(len(md))])
    assert smooth.mean() > 0.9
    scale = np.abs(truth[:, 0]).max()
    error = np.abs((shifted.tau @ A)[:, 0] - truth[:, 0])[smooth]
    assert error.max() < 1e-4 * scale, error.max() / scale
    rounded = shift_efforts(run, coupled, {"m1": 0.03})
    off = np.abs((rounded.tau @ A)[: len(truth), 0] - truth[:, 0])[smooth]
    assert off.max() > 10 * error.max()


@pytest.mark.parametrize("lag", [0.0345, 0.004])
def test_auto_finds_lags_between_samples(tmp_path, lag):
    """m1 3.45 or 0.4 of a sample late (as the dVRK's yaw), m2 not: auto refines its
    whole-sample choice between the lags tried (within 0.1 of a sample; rounding would leave
    0.45 and 0.4), keeps m2 at 0, and the parameters are the truth's within their
    uncertainty. The drives have no Coulomb friction here: its jump at each reversal makes an
    unfiltered effort's residual V-shaped within a sample, not the parabola the refinement
    fits (a filtered run, as the dVRK's, is smooth)."""
    path = tmp_path / "smooth.toml"
    path.write_text(re.sub(r'coulomb = "[0-9.]+"', 'coulomb = "0"', coupled_robot_text()))
    smooth = dhdyn.load(path)
    lags = {"m1": lag, "m2": 0.0}
    log = lagged_log(smooth, tmp_path / "frac.csv", lags, seed=29)
    fit = identify(smooth, [log], method="wls", effort_lag="auto")
    assert fit.effort_lag["m1"] == pytest.approx(lag, abs=0.1 / RATE)
    assert fit.effort_lag["m2"] == 0.0
    assert within_uncertainty(fit, base_of(smooth).values())
    refined = fit.info["effort_lag"]["refinement"]["m1"]
    assert refined["lags"][0] <= fit.effort_lag["m1"] <= refined["lags"][-1]


def test_no_lag_gives_auto_zero(coupled, tmp_path):
    path = lagged_log(coupled, tmp_path / "plain.csv", {}, seed=7)
    fit = identify(coupled, [path], method="wls", effort_lag="auto")
    assert fit.effort_lag == {"m1": 0.0, "m2": 0.0}
    assert within_uncertainty(fit, base_of(coupled).values())


def test_at_a_high_rate_auto_tries_a_grid_of_lags(coupled, tmp_path):
    """At 1 kHz the 101 whole-sample lags up to 0.1 s are tried on a grid of 5 samples
    (MAX_CANDIDATES = 21 lags): the simulated 30 and 70 ms lie on it and are found."""
    path = lagged_log(coupled, tmp_path / "fast.csv", LAGS, seed=17, rate=1000.0)
    fit = identify(coupled, [path], method="wls", effort_lag="auto")
    candidates = fit.info["effort_lag"]["candidates"]
    assert len(candidates) == MAX_CANDIDATES
    np.testing.assert_allclose(np.diff(candidates), 0.005, rtol=1e-12)
    assert fit.effort_lag == pytest.approx(LAGS, abs=0.5e-3)


def test_efforts_at_their_noise_get_no_lag(coupled, tmp_path):
    """Torques no larger than their noise: no lag can be told from another (the residual is
    the noise's at every lag, and some lag is lowest by chance), so auto keeps 0."""
    clean = load_run(lagged_log(coupled, tmp_path / "clean.csv", {}, seed=13, noise=0.0), coupled)
    noise = float(np.std(clean.tau @ coupled.coordinates_from_actuators))
    path = lagged_log(coupled, tmp_path / "noisy.csv", {}, seed=13, noise=noise)
    fit = identify(coupled, [path], method="wls", effort_lag="auto")
    residual = fit.info["effort_lag"]["relative_residual"]
    assert all(np.ptp(v) < 0.05 for v in residual.values())  # flat: the lag is not seen
    assert fit.effort_lag == {"m1": 0.0, "m2": 0.0}


def test_a_mixed_log_lags_its_columns_as_logged(coupled, tmp_path):
    """q1's effort logged as the coordinate's, the other as actuator m2's: the lags are those
    columns' (q1 and m2), and a lag of m1, which the log does not give, is refused."""
    lags = {"q1": 0.02, "m2": 0.05}
    path = lagged_log(coupled, tmp_path / "mixed.csv", lags, seed=11, efforts=("q1", "m2"))
    run = load_run(path, coupled)
    assert run.efforts == ("q1", "m2")
    fit = identify(coupled, [run], method="wls", effort_lag="auto")
    assert fit.effort_lag == pytest.approx(lags, abs=0.5 / RATE)
    assert within_uncertainty(fit, base_of(coupled).values())
    # shifting by hand: row k of the shifted run carries column m2 of row k + 5 of the file
    raw = np.genfromtxt(path, delimiter=",", names=True)
    shifted = shift_efforts(run, coupled, {"m2": 0.05})
    assert len(shifted.t) == SAMPLES - 5
    A = coupled.coordinates_from_actuators
    np.testing.assert_allclose((shifted.tau @ A)[:, 1], raw["tau_m2"][5:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(shifted.tau[:, 0], raw["tau_q1"][:-5], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(shifted.q, run.q[:-5])
    with pytest.raises(ValueError, match=r"names m1, but the run logs the efforts of q1, m2"):
        identify(coupled, [run], method="wls", effort_lag={"m1": 0.02})


def test_auto_over_runs_logged_in_different_spaces(coupled, logs, tmp_path):
    """One run logs both actuators, the other q1 and m2: m2's lag is chosen over both runs,
    each run is shifted by the lags of its own columns."""
    mixed = {"q1": 0.03, "m2": 0.07}
    path = lagged_log(coupled, tmp_path / "mixed.csv", mixed, seed=19, efforts=("q1", "m2"))
    fit = identify(coupled, [logs[0], path], method="wls", effort_lag="auto")
    assert fit.effort_lag == pytest.approx({**LAGS, **mixed}, abs=0.5 / RATE)
    assert within_uncertainty(fit, base_of(coupled).values())


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (-0.01, r"must lie in \[0, 10\] s .*got -0.01"),
        (float("nan"), "must be a finite number of seconds"),
        ("fast", "is 'auto', a number of seconds or a table"),
        ({"m9": 0.01}, "'m9' is no coordinate or actuator"),
        ({"m1": -1}, r"effort_lag\['m1'\]: the lag of m1 must lie in"),
        (True, "must be a finite number of seconds, not bool"),
        (7.0, r"the lag of m1 \(7 s, 700 samples\) is as long as the run \(600 samples"),
    ],
)
def test_bad_lags_are_one_clear_error(coupled, logs, value, message):
    with pytest.raises(ValueError, match=message):
        identify(coupled, [logs[0]], method="wls", effort_lag=value)


@pytest.mark.parametrize(
    ("entry", "field", "message"),
    [
        ("effort_lag = -0.5", "identification.effort_lag", "must lie in"),
        ('effort_lag = "fast"', "identification.effort_lag", "'auto', a number"),
        ("effort_lag = true", "identification.effort_lag", "not bool"),
        ("effort_lag = { m9 = 0.01 }", "identification.effort_lag.m9", "no coordinate"),
        ('effort_lag = { m1 = "x" }', "identification.effort_lag.m1", "finite number"),
        ("effort_lags = 0.1", "identification", r"takes \[identification.bounds\] and effort_lag"),
    ],
)
def test_robot_file_key_is_checked(tmp_path, entry, field, message):
    path = tmp_path / "bad.toml"
    path.write_text(coupled_robot_text(f"\n[identification]\n{entry}\n"))
    with pytest.raises(RobotFileError, match=message) as info:
        dhdyn.load(path)
    assert info.value.field == field


def test_robot_file_lag_is_the_default(tmp_path, logs):
    path = tmp_path / "lagged.toml"
    path.write_text(
        coupled_robot_text("\n[identification]\neffort_lag = { m1 = 0.03, m2 = 0.07 }\n")
    )
    robot = dhdyn.load(path)
    assert robot.model.identification_effort_lag == LAGS
    fit = identify(robot, [logs[0]], method="wls")
    assert fit.effort_lag == pytest.approx(LAGS)
    assert fit.info["effort_lag"]["source"] == "robot file"
    assert identify(robot, [logs[0]], method="wls", effort_lag=0).effort_lag is None


def test_cli_effort_lag_round_trips_into_the_report(coupled, logs, tmp_path, capsys):
    from dhdyn.cli.main import main

    fit_path, val_path = (str(p) for p in logs)
    model = str(coupled.model.path)
    out = tmp_path / "given"
    argv = ["identify", model, fit_path, "--validate", val_path, "--method", "wls"]
    assert main([*argv, "--effort-lag", "m1=0.03,m2=0.07", "-o", str(out)]) == 0
    assert "effort lag (ms)" in capsys.readouterr().out
    data = json.loads((out / "identification.json").read_text())
    assert data["effort_lag"]["lags"] == LAGS
    assert data["effort_lag"]["given"] == LAGS
    shown = md("effort lag (as given): m1 30 ms, m2 70 ms")  # as the report escapes Markdown
    assert shown in (out / "identification.md").read_text()
    out = tmp_path / "auto"
    assert main([*argv, "--effort-lag", "auto", "-o", str(out)]) == 0
    data = json.loads((out / "identification.json").read_text())
    assert data["effort_lag"]["given"] == "auto"
    assert data["effort_lag"]["lags"] == pytest.approx(LAGS, abs=0.5 / RATE)
    assert set(data["effort_lag"]["relative_residual"]) == {"m1", "m2"}
    out = tmp_path / "none"
    assert main([*argv, "-o", str(out)]) == 0
    assert json.loads((out / "identification.json").read_text())["effort_lag"] is None
    capsys.readouterr()
    assert main([*argv, "--effort-lag", "m1=soon", "-o", str(out)]) == 1
    assert "--effort-lag m1: 'soon' is not a number of seconds" in capsys.readouterr().err


def test_the_dask_path_lags_the_coordinates_efforts(coupled, tmp_path):
    """The Dask path's arrays log the coordinates' efforts: a lag named for an actuator is
    refused; the robot file's "auto" is not applied there, and it says so."""
    pytest.importorskip("dask")
    from dhdyn.identification.distributed import identify_dask

    q = np.zeros((10, 2))
    with pytest.raises(ValueError, match="the Dask path's efforts are the coordinates'"):
        identify_dask(coupled, q, q, q, q, effort_lag={"m1": 0.01}, rate=RATE)
    path = tmp_path / "auto.toml"
    path.write_text(coupled_robot_text('\n[identification]\neffort_lag = "auto"\n'))
    run = load_run(lagged_log(coupled, tmp_path / "log.csv", {}, seed=31), coupled)
    fit = identify_dask(dhdyn.load(path), run.q, run.qd, run.qdd, run.tau, "ols")
    assert fit.effort_lag is None
    assert "does not choose lags" in fit.info["effort_lag_not_applied"]
