"""The dVRK PSM identified from WPI's public measured runs, beside WPI's published errors.

Usage::

    python benchmarks/wpi_psm.py DIR [--model dvrk-psm] [--method consistent] [--write FILE]
        [--bounds FILE | --no-bounds] [--no-lag]

DIR holds ``one_results.csv`` (the fit) and ``two_results.csv`` (the test) of WPI's
dvrk_dynamics_identification (``data/psm/measured_trajectory/``; the package states no
license, so its data never enters this repository: download it and give its folder here).

The processing is WPI's (``identification/data_processing.py``, ``main_psm.ipynb``): a
6th-order Butterworth filtfilt of q, qd, qdd and tau at 16.96 Hz (WPI passes 2 pi fc h with
fc = 5.4 Hz, h = 1/200 s as scipy's normalised Wn = f / (fs / 2): that is 16.96 Hz), 200
samples cut at each end; the metric is WPI's, ||tau - tau_pred|| / ||tau|| per joint on the
first period (1111 samples) of the filtered test run, in WPI's coordinates: yaw, pitch,
insertion, roll as joints and the wrist pitch, wrist yaw and jaw as the instrument's disks
(actuator space, m5..m7). Prints both rows, the identified arm's masses and largest principal
inertia, and the fit time (wall and the process's CPU time). The consistent fit is dhdyn's
default: with the model's own ``[identification.bounds]`` (the shipped dvrk-psm has them);
``--bounds FILE`` replaces them, ``--no-bounds`` drops them.

The default fit is dhdyn's default for the model: the shipped dvrk-psm declares
``[identification] effort_lag = "auto"``, so each of WPI's seven efforts (its layout's
columns: yaw, pitch, insertion, roll, m5..m7) is paired with the state its lag earlier, the
lag per effort chosen by the library on the fit run alone (:mod:`dhdyn.identification.lag`,
0-100 ms). The test run is predicted the same way: each effort from the state its lag
earlier, on the same measured window (the first period). ``--no-lag`` pairs the efforts as
logged (``effort_lag=0``). On WPI's runs the wrist disks' efforts lag by 40-65 ms: WPI's own
fit absorbs that lag as negative rotor inertias (params.json: links 11, 14, 15; a torque
f(qd(t - d)) ~ f(qd) - d f'(qd) qdd), which a consistent fit (rotor inertia >= 0) cannot.
The fit time printed includes the choice of the lags.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

import dhdyn
from dhdyn.identification import identify
from dhdyn.identification.data import prepare
from dhdyn.identification.fit import parameter_structure
from dhdyn.model.inertial import inertial_from_parameters

# main_psm.ipynb, its printed SDP test-run errors (WPI's coordinates), as printed there (the
# issue quotes them to three digits: 0.093 0.178 0.191 0.134 0.239 0.213 0.264)
WPI_SDP = (0.09289571, 0.17829876, 0.1907355, 0.13445973, 0.2393902, 0.21251855, 0.26420205)
JOINTS = ("yaw", "pitch", "insertion", "roll", "m5 (wrist pitch disk)", "m6", "m7")
RATE = 200.0
CUTOFF = 5.4 * 2 * np.pi / RATE * RATE / 2  # WPI's Wn = 2 pi fc h, read as scipy reads it
ORDER = 6
TRIM = 200
PERIOD = int(1 / 0.18 * RATE)  # 1111 samples: one period of WPI's 0.18 Hz trajectory
WPI_EFFORTS = ("yaw", "pitch", "insertion", "roll", "m5", "m6", "m7")  # the layout's columns


def wpi_matrix(robot):
    """M with tau_wpi = tau @ M: the first four coordinates, then actuators 5-7 (A^T tau)."""
    A = robot.model.drives.coordinates_from_actuators.xreplace(robot.model.constant_values)
    M = np.array(A, dtype=float)
    M[:, :4] = np.eye(M.shape[0])[:, :4]
    return M


def wpi_space(robot, tau):
    """Efforts in WPI's coordinates: the first four coordinates, then actuators 5-7."""
    return tau @ wpi_matrix(robot)


def lag_samples(fit):
    """The fit's effort lag per WPI effort, samples (a fraction of one where the library's
    choice lies between samples; 0 without a lag)."""
    lags = fit.effort_lag or {}
    return tuple(lags.get(name, 0.0) * RATE for name in WPI_EFFORTS)


def relative_errors(robot, fit, run):
    """WPI's metric on the first period of the filtered ``run``; with the fit's effort lag,
    effort j is predicted from the state lags[j] samples before it (the measured window stays
    the same): the prediction of every sample's state, at sample m - lags[j] (between samples:
    the cubic spline through the predictions, as the library shifts a measured effort)."""
    lags = lag_samples(fit)
    test = prepare(run, CUTOFF, order=ORDER)
    predicted = wpi_space(robot, fit.predict((test.q, test.qd, test.qdd)))
    meas = wpi_space(robot, test.tau[TRIM : TRIM + PERIOD])
    window = np.arange(TRIM, TRIM + PERIOD)
    samples = np.arange(len(test.t))
    pred = np.stack(
        [
            predicted[window - int(d), j]
            if d == int(d)
            else CubicSpline(samples, predicted[:, j])(window - d)
            for j, d in enumerate(lags)
        ],
        axis=1,
    )
    return np.linalg.norm(meas - pred, axis=0) / np.linalg.norm(meas, axis=0)


def plausibility(fit):
    structure = parameter_structure(fit.source)
    masses, moments = {}, {}
    for name, k in structure.bodies:
        try:
            m, _, inertia = inertial_from_parameters(fit.parameters[k : k + 10])
        except ValueError:  # least squares: a body with m <= 0 and m c != 0
            masses[name], moments[name] = float(fit.parameters[k]), float("nan")
            continue
        xx, yy, zz, xy, xz, yz = inertia
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        masses[name] = float(m)
        moments[name] = float(np.linalg.eigvalsh(tensor).max())
    return masses, moments


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="folder with one_results.csv, two_results.csv")
    parser.add_argument("--model", default="dvrk-psm")
    parser.add_argument("--method", default="consistent")
    parser.add_argument("--prior-weight", type=float, default=None)
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument(
        "--bounds", type=Path, help="plausibility bounds (TOML) in place of the model's own"
    )
    choice.add_argument(
        "--no-bounds", action="store_true", help="no plausibility bounds, not even the model's"
    )
    parser.add_argument("--write", type=Path, help="also write the identified robot file here")
    parser.add_argument(
        "--no-lag",
        action="store_true",
        help="pair the efforts with the state as logged (effort_lag=0), not the model's lag",
    )
    args = parser.parse_args(argv)
    robot = dhdyn.load(args.model)
    fit_file, test_file = args.folder / "one_results.csv", args.folder / "two_results.csv"
    for f in (fit_file, test_file):
        if not f.is_file():
            parser.error(f"{f} not found: download WPI's data/psm/measured_trajectory/ there")
    train = dhdyn.load_run(fit_file, robot, layout="wpi-psm")
    test = dhdyn.load_run(test_file, robot, layout="wpi-psm")
    extra = {} if args.prior_weight is None else {"prior_weight": args.prior_weight}
    if args.bounds is not None:
        extra["bounds"] = args.bounds
    elif args.no_bounds:
        extra["bounds"] = False
    if args.no_lag:
        extra["effort_lag"] = 0

    def fit_one(run):
        return identify(
            robot,
            [run],
            method=args.method,
            prior="file" if args.method == "consistent" else None,
            trim=TRIM,
            **extra,
        )

    prepared = prepare(train, CUTOFF, order=ORDER)
    started, cpu = time.perf_counter(), time.process_time()
    fit = fit_one(prepared)
    elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
    errors = relative_errors(robot, fit, test)
    masses, moments = plausibility(fit)
    print(f"dVRK PSM, WPI's runs, model {args.model}, method {args.method}")
    lag = fit.info.get("effort_lag")
    if lag is None:
        print("effort lag: none (efforts paired with the state as logged)")
    else:
        how = "chosen on the fit run" if lag["given"] == "auto" else "as given"
        print(
            f"effort lag ({how}, {lag['source']}): "
            + ", ".join(f"{name} {1000 * d:.1f} ms" for name, d in fit.effort_lag.items())
        )
    if args.method == "consistent":
        used = fit.info.get("bounds")
        print(f"plausibility bounds: {'none' if used is None else used['source']}")
        if fit.info.get("bounds_broken"):
            print("bounds broken: " + "; ".join(fit.info["bounds_broken"]))
    print(f"{'joint':<24}{'lag (ms)':>9}{'dhdyn':>8}{'WPI SDP':>10}")
    for name, d, ours, theirs in zip(JOINTS, lag_samples(fit), errors, WPI_SDP, strict=True):
        mark = "" if ours <= theirs else "  (above)"
        print(f"{name:<24}{1000 * d / RATE:9.1f}{ours:8.4f}{theirs:10.4f}{mark}")
    print(f"at or below WPI on {int(np.sum(errors <= np.array(WPI_SDP)))} of 7 joints")
    heaviest = max(masses, key=masses.get)
    print(
        f"total mass {sum(masses.values()):.2f} kg; heaviest body {heaviest} "
        f"{masses[heaviest]:.2f} kg; largest principal inertia {max(moments.values()):.3g} "
        f"kg m^2; checks {'pass' if fit.consistent else 'FAIL'}"
    )
    chosen = (lag or {}).get("choice_time")
    print(
        f"fit time {elapsed:.1f} s ({fit.samples} samples, {len(fit.names)} base parameters"
        + (f"; {chosen:.1f} s of it choosing the lags" if chosen is not None else "")
        + f"); the process's CPU time in it {cpu:.1f} s (on a shared machine the wall time "
        "grows with the load, the CPU time much less)"
    )
    if args.write:
        fit.write_robot(args.write)
        print(f"identified robot file: {args.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
