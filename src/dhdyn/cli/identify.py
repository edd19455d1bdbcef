"""``dhdyn identify MODEL RUN...``: fit the base parameters to measured runs; write the report."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dhdyn.cli.common import (
    add_constants_option,
    add_model_argument,
    default_output,
    parse_constants,
    progress,
    table,
)
from dhdyn.identification.fit import DEFAULT_FILTER_ORDER, DEFAULT_PRIOR_WEIGHT
from dhdyn.identification.methods import DEFAULT_METHOD, METHODS
from dhdyn.robot import load
from dhdyn.text import terminal_text

DESCRIPTION = """\
Identify a model's base parameters from measured runs (NPZ or CSV with t, q, tau and
optionally qd, qdd: what `dhdyn simulate` writes, or the same columns from a logger).
Writes into DIR (default ./dhdyn-out/MODEL/identify/):
  identification.md  condition number, base parameters with standard deviations (the poorly
                     determined flagged), noise per coordinate, physical checks, with
                     --validate the torque errors beside the noise floor, and the next step
  identification.json the same for programs (validation.relative_error per coordinate and,
                     with a transmission, per actuator)
  validation.png     measured vs predicted torque per coordinate on the validation run
  parameters.png     per base parameter: its distance from the file's value in standard
                     deviations, and its relative standard deviation
  identified.toml    the identified robot file (dhdyn.load reads it), where the fit is a
                     physical body (always for --method consistent)
Methods: ols, wls (weighted per coordinate by its noise), consistent (every body's
pseudo-inertia positive semidefinite; --prior file pulls the directions the data cannot
see towards the robot file's values; the robot file's [identification.bounds], where it
has them, keep the arm plausible: --bounds FILE replaces them, --no-bounds drops them).
The validation run is read, filtered (--cutoff, --filter-order), differentiated,
lagged (--effort-lag) and trimmed (--trim) exactly as the fit's runs.
--effort-lag pairs each measured effort (a column as logged: an actuator's where the log
gives actuators) with the state that long before it: auto chooses each effort's lag in
0-100 ms on the fit's runs; SECONDS lags every effort; NAME=SECONDS,... lags those named
(others 0); 0 none, whatever the robot file's [identification] effort_lag says (its
default).

examples:
  dhdyn identify puma560 run1/run.npz --validate run2/run.npz
  dhdyn identify puma560 a.csv b.csv --method consistent --prior file --cutoff 20
  dhdyn identify dvrk-psm one_results.csv --layout wpi-psm --validate two_results.csv \\
      --cutoff 16.96 --filter-order 6 --trim 200 --method consistent --prior file
  dhdyn identify dvrk-psm one_results.csv --layout wpi-psm --validate two_results.csv \\
      --cutoff 16.96 --filter-order 6 --trim 200 --method consistent --prior file \\
      --effort-lag m5=0.065,m6=0.045,m7=0.04
  dhdyn identify puma560 big/*.npz --dask                 tall-skinny QR on a local Dask cluster
  dhdyn identify puma560 big/*.npz --dask tcp://10.0.0.5:8786
"""


def register(subparsers):
    parser = subparsers.add_parser(
        "identify",
        help="identify the base parameters from measured runs and write a report",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    parser.add_argument(
        "runs", nargs="+", metavar="RUN", help="measured runs (.npz, .csv, a ROS bag; --layout)"
    )
    parser.add_argument("--validate", metavar="RUN", help="a run kept out of the fit, to compare")
    parser.add_argument(
        "--layout",
        metavar="NAME|FILE",
        help="how the runs' columns are laid out: a built-in layout (wpi-psm), a layout .toml "
        "or inline TOML ('rate = 200, position = {q1 = 1}, effort = {q1 = 2}'); "
        "docs/identification.md, Log files",
    )
    parser.add_argument(
        "--method",
        choices=tuple(METHODS),
        default=DEFAULT_METHOD,
        help="; ".join(f"{m.name}: {m.summary}" for m in METHODS.values())
        + f" (default: {DEFAULT_METHOD}, as dhdyn.identify)",
    )
    parser.add_argument(
        "--prior",
        choices=("none", "file"),
        default="none",
        help="for consistent: pull unidentifiable directions towards the file's values",
    )
    parser.add_argument(
        "--prior-weight",
        type=float,
        default=DEFAULT_PRIOR_WEIGHT,
        metavar="W",
        help=f"for consistent: weight of the prior (default {DEFAULT_PRIOR_WEIGHT}), relative "
        "to the data's least-determined direction",
    )
    bounds = parser.add_mutually_exclusive_group()
    bounds.add_argument(
        "--bounds",
        metavar="FILE",
        help="for consistent: plausibility bounds, a TOML file (total_mass, [bodies.NAME] mass, "
        "com box, bounding ellipsoid; [drives.NAME] ranges) in place of the robot file's "
        "[identification.bounds] (used by default); docs/identification.md, Plausible fits",
    )
    bounds.add_argument(
        "--no-bounds",
        action="store_true",
        help="for consistent: no plausibility bounds, not even the robot file's",
    )
    parser.add_argument(
        "--cutoff",
        type=float,
        metavar="HZ",
        help="low-pass q and tau (zero phase) before use; the validation run gets the same",
    )
    parser.add_argument(
        "--filter-order",
        type=int,
        default=DEFAULT_FILTER_ORDER,
        metavar="N",
        help=f"Butterworth order of --cutoff's filter (default {DEFAULT_FILTER_ORDER}; WPI uses 6)",
    )
    parser.add_argument(
        "--min-velocity",
        type=float,
        default=1e-3,
        help="leave out equations with |qd| below this (default 1e-3)",
    )
    parser.add_argument(
        "--trim",
        type=int,
        default=0,
        help="samples dropped at both ends of every run (the validation run's too)",
    )
    _add_effort_lag_option(parser)
    parser.add_argument(
        "--dask",
        nargs="?",
        const="local",
        metavar="ADDRESS",
        help="tall-skinny QR with Dask: a local cluster, or a scheduler's address",
    )
    parser.add_argument(
        "--backend",
        choices=("auto", "numpy", "compiled"),
        default=None,
        help="regressor: auto (the compiled build, made once and cached, else NumPy), "
        "numpy, or compiled (default: $DHDYN_BACKEND, else auto)",
    )
    parser.add_argument("-o", "--output", metavar="DIR", help="output folder")
    add_constants_option(parser)
    parser.set_defaults(func=run)


def _add_effort_lag_option(parser) -> None:
    parser.add_argument(
        "--effort-lag",
        metavar="auto|SECONDS|NAME=SECONDS,...",
        help="the measured efforts lag the state by this (each effort paired with the state "
        "that long before it): auto (chosen per effort on the fit's runs, 0-0.1 s), a number "
        "of seconds for every effort, or per logged effort column NAME=SECONDS,...; 0: none "
        "(default: the robot file's [identification] effort_lag, else none)",
    )


def run(args) -> int:
    from dhdyn.identification.fit import base_of
    from dhdyn.identification.report import next_step

    robot = load(args.model, constants=parse_constants(args.set))
    out = Path(args.output) if args.output else default_output(robot.name, "identify")
    prior = "file" if args.prior == "file" else None
    bounds = False if args.no_bounds else args.bounds
    _check_options(args)
    effort_lag = parse_effort_lag(args.effort_lag)
    print(f"{terminal_text(robot.name)}: {args.method} fit from {len(args.runs)} run(s)")
    with progress("base parameters"):
        base = base_of(robot)
    fit = (
        _fit_dask(args, robot, prior, bounds, effort_lag)
        if args.dask
        else _fit(args, robot, prior, bounds, effort_lag)
    )
    report, written, robot_note = _write_results(args, fit, out)
    print()
    rows, errors = _summary(args, fit, base, report)
    print(table(["quantity", "value"], rows, "lr"))
    if errors is not None:
        _print_validation(robot, errors)
    if robot_note:
        print(f"\n{robot_note}")
    print(f"\n{next_step(fit, errors)}")
    print(f"\nwritten to {terminal_text(out)}/: " + ", ".join(written))
    return 0


def _check_options(args) -> None:
    """Refuse a negative --min-velocity or --trim and a run file that is not there."""
    if args.min_velocity < 0 or not np.isfinite(args.min_velocity):
        raise ValueError(f"--min-velocity must be a non-negative number, got {args.min_velocity}")
    if args.trim < 0:
        raise ValueError(f"--trim must be non-negative, got {args.trim}")
    for path in [*args.runs, *([args.validate] if args.validate else [])]:
        if not Path(path).exists():
            raise ValueError(f"{terminal_text(path)}: no such run file")


def parse_effort_lag(text: str | None):
    """--effort-lag's value: None (not given), "auto", seconds, or {name: seconds}.

    Raises
    ------
    ValueError
        Naming the option and the part that is not a number or not NAME=SECONDS.
    """
    if text is None:
        return None
    text = text.strip()
    if text in ("auto", "none"):
        return "auto" if text == "auto" else 0.0
    if "=" not in text:
        return _seconds(text, "--effort-lag")
    out = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(
                f"--effort-lag: {terminal_text(part.strip())!r} is not NAME=SECONDS "
                "(give auto, SECONDS or NAME=SECONDS,...)"
            )
        if name in out:
            raise ValueError(f"--effort-lag: {terminal_text(name)} is given twice")
        out[name] = _seconds(value, f"--effort-lag {terminal_text(name)}")
    return out


def _seconds(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(
            f"{what}: {terminal_text(text.strip())!r} is not a number of seconds "
            "(give auto, SECONDS or NAME=SECONDS,...)"
        ) from None


def _fit_dask(args, robot, prior, bounds, effort_lag):
    """The fit on a Dask cluster (--dask): NPZ runs, no filter, no layout."""
    from dhdyn.identification.distributed import identify_dask, runs_as_dask, runs_rate
    from dhdyn.identification.lag import EFFORT_LAG_AUTO, resolve_effort_lag

    if args.cutoff is not None:
        raise ValueError("--cutoff is not applied on the Dask path: filter the runs first")
    if args.layout is not None:
        raise ValueError("--layout is not read on the Dask path: it reads NPZ runs")
    address = None if args.dask == "local" else args.dask
    where = "a local Dask cluster" if address is None else address
    with progress(f"regressor and tall-skinny QR on {where}"):
        arrays = runs_as_dask(args.runs, robot.coordinates)
        lag = resolve_effort_lag(robot, effort_lag)  # a lag in seconds needs the runs' rate
        rate = runs_rate(args.runs) if lag not in (None, 0, EFFORT_LAG_AUTO) else None
        return identify_dask(
            robot,
            *arrays,
            args.method,
            prior,
            address=address,
            min_velocity=args.min_velocity,
            backend=args.backend,
            bounds=bounds,
            effort_lag=effort_lag,
            rate=rate,
        )


def _fit(args, robot, prior, bounds, effort_lag):
    """The fit in this process: read and process the runs, build the regressor, solve."""
    from dhdyn.identification import identify

    with progress(f"reading {len(args.runs)} run(s), regressor, {args.method} fit"):
        return identify(
            robot,
            args.runs,
            method=args.method,
            prior=prior,
            cutoff=args.cutoff,
            min_velocity=args.min_velocity,
            trim=args.trim,
            backend=args.backend,
            layout=args.layout,
            filter_order=args.filter_order,
            prior_weight=args.prior_weight,
            bounds=bounds,
            effort_lag=effort_lag,
        )


def _write_results(args, fit, out: Path):
    """Write the report and the identified robot file: the report's path, the names of the
    files written, and why identified.toml was not written ("" when it was)."""
    with progress("writing the report"):
        report = fit.report(out, validate=args.validate)
    written = [report.name, "identification.json", "parameters.png"] + (
        ["validation.png"] if args.validate else []
    )
    try:
        fit.write_robot(out / "identified.toml")
        written.append("identified.toml")
        robot_note = ""
    except ValueError as exc:
        robot_note = f"no identified.toml: {exc}"
    return report, written, robot_note


def _summary(args, fit, base, report):
    """The summary table's rows, and the validation errors (None without --validate)."""
    rows = [
        ("samples / equations", f"{fit.samples} / {fit.equations}"),
        ("condition number cond(W)", f"{fit.condition_number:.4g}"),
        ("base parameters", f"{len(base.names)}"),
        ("noise estimate per coordinate", " ".join(f"{s:.3g}" for s in fit.sigma)),
        (
            "physical checks",
            "all pass"
            if fit.consistent
            else f"{sum(not c.ok for c in fit.checks)} of {len(fit.checks)} fail",
        ),
    ]
    from dhdyn.identification.report import (
        bounds_summary,
        poorly_determined,
        validation_errors,
    )

    if METHODS[args.method].consistent:
        rows.append(("plausibility bounds", bounds_summary(fit, short=True)))
    if fit.effort_lag:
        lags = " ".join(f"{n} {1000 * d:.4g}" for n, d in fit.effort_lag.items())
        rows.append(("effort lag (ms)", lags))

    errors = validation_errors(fit, args.validate) if args.validate else None
    poor = poorly_determined(fit)
    rows.append(
        (
            "poorly determined (std > value)",
            f"{len(poor)} of {len(fit.names)}" + (f": {', '.join(poor[:6])}" if poor else ""),
        )
    )
    if len(poor) > 6:
        rows[-1] = (rows[-1][0], rows[-1][1] + f", ... (all in {report.name})")
    return rows, errors


def _print_validation(robot, errors) -> None:
    """The validation run's torque errors per coordinate beside the noise floor."""
    print(f"\nvalidation on {errors['name']} (processed as the fit's runs):")
    vrows = [
        (c, f"{e:.3g}", f"{s:.3g}", f"{ratio:.2f}", f"{100 * r:.2f}%")
        for c, e, s, ratio, r in zip(
            robot.coordinates,
            errors["rms"],
            errors["sigma"],
            errors["noise_ratio"],
            errors["relative"],
            strict=True,
        )
    ]
    print(
        table(
            ["coordinate", "RMS error", "noise", "RMS / noise", "relative error"],
            vrows,
            "lrrrr",
        )
    )
