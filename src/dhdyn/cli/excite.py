"""``dhdyn excite MODEL``: an optimised excitation trajectory for identification."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dhdyn.cli.common import (
    add_constants_option,
    add_model_argument,
    default_output,
    parse_constants,
    progress,
    table,
    write_raw,
)
from dhdyn.robot import load
from dhdyn.text import terminal_text

DESCRIPTION = """\
Find a periodic excitation trajectory (a finite Fourier series per coordinate, Swevers et
al. 1997) that keeps the position, velocity and acceleration limits and minimises the
condition number of the stacked base regressor. Writes into DIR
(default ./dhdyn-out/MODEL/excite/):
  excitation.csv   t, q_<c>, qd_<c>, qdd_<c> at --rate Hz over --periods periods,
                   for a robot controller to play (the trajectory starts and ends at rest)
  excitation.toml  the Fourier coefficients (dhdyn simulate --reference reads it)
  excitation.png   q, qd, qdd per coordinate with the limits
Limits come from the robot file's [limits.COORD] (position, velocity); where it gives none:
revolute +-pi/2 rad, 1 rad/s, 2 rad/s^2; prismatic +-0.05 m, 0.1 m/s, 0.5 m/s^2 (accelerations
always from these defaults unless --limit sets them).

examples:
  dhdyn excite puma560
  dhdyn excite puma560 --period 8 --harmonics 4 --seed 2 -o exc2/      another trajectory
  dhdyn excite puma560 --limit q2:velocity=0.5 --limit q3:acceleration=1.0
"""


def register(subparsers):
    parser = subparsers.add_parser(
        "excite",
        help="optimise a periodic excitation trajectory for parameter identification",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    add_constants_option(parser)
    parser.add_argument("-o", "--output", metavar="DIR", help="output folder")
    parser.add_argument("--period", type=float, default=10.0, help="seconds (default 10)")
    parser.add_argument("--harmonics", type=int, default=5, help="terms per coordinate (default 5)")
    parser.add_argument(
        "--samples", type=int, default=100, help="states per period in the cost (default 100)"
    )
    parser.add_argument(
        "--iterations", type=int, default=40, help="optimiser iterations (default 40)"
    )
    parser.add_argument("--starts", type=int, default=8, help="random starts (default 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the starts (default 0)")
    parser.add_argument(
        "--backend",
        choices=("auto", "numpy", "compiled"),
        default=None,
        help="regressor: auto (the compiled build, made once and cached, else NumPy), "
        "numpy, or compiled (default: $DHDYN_BACKEND, else auto)",
    )
    parser.add_argument("--rate", type=float, default=200.0, help="CSV sample rate, Hz (200)")
    parser.add_argument("--periods", type=int, default=1, help="periods in the CSV (default 1)")
    parser.add_argument(
        "--limit",
        action="append",
        metavar="COORD:KEY=VALUE",
        help="override a limit: KEY is velocity, acceleration, lower or upper (repeatable)",
    )
    parser.set_defaults(func=run)


def parse_limits(items, robot) -> dict:
    out: dict = {}
    for item in items or []:
        coord, sep, rest = item.partition(":")
        key, sep2, value = rest.partition("=")
        if not sep or not sep2:
            raise ValueError(f"--limit takes COORD:KEY=VALUE, got {item!r}")
        if coord not in robot.coordinates:
            raise ValueError(
                f"--limit {item}: {coord!r} is not a coordinate of {terminal_text(robot.name)}"
            )
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"--limit {item}: {value!r} is not a number") from None
        entry = out.setdefault(coord, {})
        if key in ("velocity", "acceleration"):
            entry[key] = number
        elif key in ("lower", "upper"):
            spec = robot.model.limits.get(coord)
            lo, hi = entry.get(
                "position", (getattr(spec, "lower", None), getattr(spec, "upper", None))
            )
            lo, hi = (number, hi) if key == "lower" else (lo, number)
            if lo is None or hi is None:
                raise ValueError(f"--limit {item}: give both lower and upper for {coord}")
            entry["position"] = (lo, hi)
        else:
            raise ValueError(f"--limit {item}: KEY is velocity, acceleration, lower or upper")
    return out


def plot_excitation(exc, robot, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traj = exc.trajectory
    t = np.linspace(0, traj.period, 800)
    q, qd, qdd = traj.evaluate(t)
    n = robot.dof
    fig, axes = plt.subplots(n, 3, figsize=(11, 1.0 + 1.6 * n), dpi=110, sharex=True, squeeze=False)
    kinds = robot.model.coordinate_kinds
    for k in range(n):
        lim = exc.limits[k]
        u = "m" if kinds[k] == "prismatic" else "rad"
        for col, (y, lo, hi, unit) in enumerate(
            (
                (q[:, k], lim.lower, lim.upper, u),
                (qd[:, k], -lim.velocity, lim.velocity, f"{u}/s"),
                (qdd[:, k], -lim.acceleration, lim.acceleration, f"{u}/s^2"),
            )
        ):
            ax = axes[k, col]
            ax.plot(t, y, color=f"C{k % 10}", lw=1.3)
            for v in (lo, hi):
                ax.axhline(v, color="#9e9e9e", ls=":", lw=1.2)
            ax.set_ylabel(f"{robot.coordinates[k]} ({unit})", fontsize=8)
            ax.grid(True, alpha=0.3)
    for col, name in enumerate(("position q", "velocity qd", "acceleration qdd")):
        axes[0, col].set_title(f"{name} (dotted: limits)", fontsize=9)
        axes[-1, col].set_xlabel("time t (s)")
    from dhdyn.identification.report import plain

    fig.suptitle(
        f"{plain(robot.name)}: excitation, {traj.harmonics} harmonics, period {traj.period:g} s, "
        f"cond(W) = {exc.condition_number:.3g}"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def run(args) -> int:
    from dhdyn.identification.data import Run, save_run
    from dhdyn.identification.excitation import excitation
    from dhdyn.identification.fit import base_of

    robot = load(args.model, constants=parse_constants(args.set))
    if not (np.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f"--rate must be a positive number of Hz, got {args.rate}")
    if not 1 <= args.periods <= 1000:
        raise ValueError(f"--periods must be between 1 and 1000, got {args.periods}")
    if args.rate * args.period * args.periods > 10_000_000:
        raise ValueError("--rate x --period x --periods exceeds 10 million samples")
    if args.iterations < 0:
        raise ValueError(f"--iterations must be non-negative, got {args.iterations}")
    limits = parse_limits(args.limit, robot)
    out = Path(args.output) if args.output else default_output(robot.name, "excite")
    print(
        f"{terminal_text(robot.name)}: excitation with {args.harmonics} harmonics over "
        f"{args.period:g} s, "
        f"{args.samples} states per period, up to {args.iterations} iterations"
    )

    tty = sys.stderr.isatty()

    def report(i, cond):
        if tty:  # one line, rewritten; in a log every 10th iteration on a line of its own
            write_raw(sys.stderr, "\r")
            print(f"  iteration {i:3d}: cond(W) = {cond:10.4g}", end="", file=sys.stderr)
        elif i % 10 == 0:
            print(f"  iteration {i:3d}: cond(W) = {cond:10.4g}", file=sys.stderr)
        sys.stderr.flush()

    with progress("base parameters"):
        base_of(robot)
    exc = excitation(
        robot,
        period=args.period,
        harmonics=args.harmonics,
        samples=args.samples,
        limits=limits,
        starts=args.starts,
        max_iterations=args.iterations,
        seed=args.seed,
        backend=args.backend,
        progress=report,
    )
    if exc.history and tty:
        print("", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    with progress("writing excitation.csv, excitation.toml, excitation.png"):
        t, q, qd, qdd = exc.trajectory.sample(args.rate, args.periods)
        csv = out / "excitation.csv"
        run_ = Run(t=t, q=q, tau=np.zeros_like(q), qd=qd, qdd=qdd, name="excitation")
        save_run(csv, run_, robot.coordinates, fields=("q", "qd", "qdd"))
        exc.trajectory.save(out / "excitation.toml")
        plot_excitation(exc, robot, out / "excitation.png")
    print()
    rows = [
        ("condition number cond(W)", f"{exc.condition_number:.4g}"),
        ("  best random start", f"{exc.initial_condition_number:.4g}"),
        ("base parameters", str(len(base_of(robot).names))),
        ("iterations", f"{len(exc.history)} ({exc.message})"),
        ("wall time (s)", f"{exc.wall_time:.1f}"),
    ]
    print(table(["quantity", "value"], rows, "lr"))
    print()
    lim_rows = [
        (
            c,
            f"[{lim.lower:.4g}, {lim.upper:.4g}]",
            f"{lim.velocity:.4g}",
            f"{lim.acceleration:.4g}",
            lim.source,
        )
        for c, lim in zip(robot.coordinates, exc.limits, strict=True)
    ]
    print(table(["coordinate", "position", "velocity", "acceleration", "from"], lim_rows, "lrrrl"))
    print(f"\nwritten to {terminal_text(out)}/: excitation.csv, excitation.toml, excitation.png")
    return 0
