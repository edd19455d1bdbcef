"""``dhdyn simulate MODEL``: run a controller, write plots, an animation and the run data."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

from dhdyn.cli.common import (
    ProgressBar,
    add_constants_option,
    add_model_argument,
    default_output,
    note_replacing,
    parse_constants,
    progress,
    real_number,
    table,
    whole_number,
)
from dhdyn.codegen.choice import backend_from
from dhdyn.robot import load
from dhdyn.text import terminal_text

DESCRIPTION = """\
Simulate a model under one of the built-in controllers: integrate the forward dynamics,
then write the plots (positions, velocities, torques, tracking error, RCM error, energy
balance), an animation of the arm and the run data (run.npz, run.csv) into DIR, and print
a summary. The reference (for pd and computed-torque) starts at the initial pose.

examples:
  dhdyn simulate davinci-xi
  dhdyn simulate davinci-xi --controller pd --reference sine --t-final 4
  dhdyn simulate puma560 --controller gravity --no-animation -o /tmp/puma
  dhdyn simulate puma560 --reference dhdyn-out/puma560/excite/excitation.toml \\
      --t-final 10 --torque-noise 0.05 --no-animation     a run to identify from
  dhdyn simulate puma560 --controller pd --kp 1e6 --kd 2e4  stiff: auto hands over to Radau

The run starts at --q0, or at the file's `home` pose, or at zeros moved inside the position
limits (mid-range where zero is a limit, as the dVRK's insertion).
"""

CONTROLLER_NAMES = ("free", "gravity", "pd", "computed-torque")


# ranges of the options: past them a run is a mistake (or hours and gigabytes)
MAX_T_FINAL = 1e6
MAX_DT = 1e3
MAX_FRAMES = 2000
MAX_STEPS = 100_000_000
MAX_GAIN = 1e12  # N m/rad: far past any servo (the stiff run uses 1e6)
MAX_Q0 = 1e6  # rad or m: no arm's coordinate; past it sin and cos lose every digit
METHODS = ("auto", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA", "rk4")
"""``dhdyn.simulation.METHODS`` (not imported here: scipy would load for every command)."""


def register(subparsers):
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a controller and write plots, an animation and the run data",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    add_constants_option(parser)
    _add_controller_options(parser)
    _add_integration_options(parser)
    _add_gain_options(parser)
    _add_output_options(parser)
    parser.set_defaults(func=run)


def _add_controller_options(parser):
    """--controller, --reference and the torque noise written with the run."""
    parser.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default="computed-torque",
        help="control law (default: computed-torque)",
    )
    parser.add_argument(
        "--reference",
        default="quintic",
        metavar="REF",
        help="reference for pd and computed-torque: quintic (default), sine, or an excitation "
        "trajectory written by `dhdyn excite` (its .toml; the run starts on it)",
    )
    parser.add_argument(
        "--torque-noise",
        type=real_number(0, 1e6),
        default=0.0,
        metavar="STD",
        help="add Gaussian noise of this standard deviation (N m, N) to the torques written, "
        "as a torque sensor measures them (default: 0)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the torque noise (default: 0)")


def _add_integration_options(parser):
    """The simulated time, the sampling and the integrator."""
    parser.add_argument(
        "--t-final",
        type=real_number(0, MAX_T_FINAL, positive=True),
        default=2.0,
        metavar="T",
        help="simulated time in s (default: 2)",
    )
    parser.add_argument(
        "--dt",
        type=real_number(0, MAX_DT, positive=True),
        default=0.01,
        help="sampling interval in s (default: 0.01)",
    )
    parser.add_argument(
        "--method",
        default="auto",
        choices=METHODS,
        help="auto (default: RK45, handing over to the implicit Radau when the dynamics turn "
        "out stiff), RK45, RK23, DOP853, Radau, BDF, LSODA or rk4 (fixed step dt)",
    )
    parser.add_argument(
        "--max-steps",
        type=whole_number(1, MAX_STEPS),
        metavar="N",
        help="most steps of an adaptive integrator (default: 10 per sample, at least 1000; "
        "auto gives its implicit method a budget of its own, scaled to the stiffness)",
    )


def _add_gain_options(parser):
    """The controller's gains, the backend of its model terms and the initial pose."""
    parser.add_argument(
        "--kp",
        nargs="+",
        type=real_number(0, MAX_GAIN),
        metavar="KP",
        help="proportional gain, one value or one per coordinate (pd: N m/rad or N/m, default "
        "wn^2 B_ii with wn = 10 rad/s; computed-torque: 1/s^2, default 100)",
    )
    parser.add_argument(
        "--kd",
        nargs="+",
        type=real_number(0, MAX_GAIN),
        metavar="KD",
        help="derivative gain, one value or one per coordinate (pd default 2 wn B_ii; "
        "computed-torque: 1/s, default 20)",
    )
    parser.add_argument(
        "--backend",
        choices=("auto", "numpy", "compiled"),
        default=None,
        help="forward dynamics: auto (the compiled build, made once and cached, else NumPy), "
        "numpy, or compiled (default: $DHDYN_BACKEND, else auto)",
    )
    parser.add_argument(
        "--q0",
        nargs="+",
        type=real_number(-MAX_Q0, MAX_Q0),
        metavar="Q",
        help="initial configuration (default: the home pose, or zeros inside the limits)",
    )


def _add_output_options(parser):
    """The output folder, the joint-limit policy and what is written besides the run data."""
    parser.add_argument(
        "-o", "--output", metavar="DIR", help="output folder (default: ./dhdyn-out/MODEL/sim/)"
    )
    parser.add_argument(
        "--on-joint-limit",
        choices=("record", "stop"),
        default="record",
        help="at a position limit of the file: carry on and note it in the summary (record, "
        "default, as dhdyn.simulate), or end the run there, as a hard stop would (stop)",
    )
    parser.add_argument(
        "--html", action="store_true", help="also write an interactive page run.html"
    )
    parser.add_argument("--no-animation", action="store_true", help="skip the GIF animation")
    parser.add_argument(
        "--frames",
        type=whole_number(1, MAX_FRAMES),
        default=40,
        help=f"frames of the animation, 1 to {MAX_FRAMES} (default: 40)",
    )


def default_goal(robot, q0: np.ndarray) -> np.ndarray:
    """A point-to-point goal inside the position limits: 70 % of the way to the upper limit,
    or +0.5 rad / +0.1 m where the file gives no limits."""
    goal = q0.copy()
    for k, (c, kind) in enumerate(
        zip(robot.coordinates, robot.model.coordinate_kinds, strict=True)
    ):
        spec = robot.model.limits.get(c)
        if spec is not None and spec.upper is not None:
            goal[k] = q0[k] + 0.7 * (spec.upper - q0[k])
        else:
            goal[k] = q0[k] + (0.1 if kind == "prismatic" else 0.5)
    return goal


def make_reference(kind: str, robot, q0: np.ndarray, t_final: float):
    from dhdyn.simulation import Quintic, Sinusoid

    if kind not in ("quintic", "sine"):
        return load_reference_file(kind, robot)
    goal = default_goal(robot, q0)
    if kind == "quintic":
        return Quintic(q0, goal, duration=0.75 * t_final)
    # a sine through q0 with half the quintic's amplitude, one period per 2 s
    return Sinusoid(q0, 0.5 * (goal - q0), frequency=0.5)


def _controller_dynamics(robot, backend: str | None):
    """The robot itself, or its compiled fast path for the controllers' model terms (the one
    chooser, :mod:`dhdyn.codegen.choice`: a fallback to NumPy is logged with its reason)."""
    from dhdyn.codegen.choice import choose

    if backend_from(backend) == "numpy":
        return robot
    with progress("building the compiled dynamics (cached after the first run)"):
        fast, _ = choose(robot, backend)
    return robot if fast is None else fast


def load_reference_file(path: str, robot):
    """An excitation trajectory (``dhdyn excite``'s .toml) as the reference."""
    from dhdyn.identification.excitation import FourierTrajectory

    if not Path(path).is_file():
        raise ValueError(
            f"--reference: {terminal_text(path)} is neither quintic, sine nor a trajectory file"
        )
    traj = FourierTrajectory.load(path)
    if traj.dof != robot.dof or (traj.coordinates and traj.coordinates != robot.coordinates):
        raise ValueError(
            f"--reference: {terminal_text(path)} is a trajectory of "
            f"{traj.coordinates or traj.dof} coordinates, "
            f"not of {terminal_text(robot.name)}'s {robot.coordinates}"
        )
    return traj


class _Bar(ProgressBar):
    """The integration's progress: fraction of the simulated time, and t."""

    def __init__(self, stream=None):
        super().__init__("integrating", stream)

    def __call__(self, fraction: float, t: float) -> None:
        super().__call__(fraction, f"t = {t:6.3f} s")


def run(args) -> int:
    robot = load(args.model, constants=parse_constants(args.set))
    q0, reference = _start_and_reference(args, robot)
    if not (np.isfinite(args.torque_noise) and args.torque_noise >= 0):
        raise ValueError(f"--torque-noise must be a non-negative number, got {args.torque_noise}")
    controller = _make_controller(args, robot, reference)
    out = Path(args.output) if args.output else default_output(robot.name, "sim")
    note_replacing(out)
    out.mkdir(parents=True, exist_ok=True)

    print(
        f"{terminal_text(robot.name)}: {args.controller} control for {args.t_final:g} s "
        f"({args.method}, backend {args.backend or backend_from(None)})"
    )
    started = time.perf_counter()
    result = _integrate(args, robot, controller, q0, out)
    sim_time = time.perf_counter() - started
    notes = [result.message] if result.message else []
    _add_torque_noise(args, result, notes)
    written = _write_run(args, result, robot, out)
    total = time.perf_counter() - started
    _print_summary(result, notes, sim_time, total, out, written)
    return 0


def _start_and_reference(args, robot):
    """The initial pose and the reference of pd and computed-torque (None for the others);
    an excitation trajectory given as the reference moves the start onto it."""
    from dhdyn.simulation import default_start

    if args.t_final is None or not args.t_final > 0:
        raise ValueError(f"--t-final must be positive, got {args.t_final}")
    q0 = default_start(robot) if args.q0 is None else np.asarray(args.q0, dtype=float)
    if q0.shape != (robot.dof,):
        raise ValueError(
            f"--q0 takes {robot.dof} numbers ({', '.join(robot.coordinates)}), got {q0.size}"
        )
    reference = None
    if args.controller in ("pd", "computed-torque"):
        reference = make_reference(args.reference, robot, q0, args.t_final)
        if args.q0 is None and args.reference not in ("quintic", "sine"):
            q0 = reference.evaluate(0.0)[0]
    return q0, reference


def _make_controller(args, robot, reference):
    """The controller of --controller with the gains of --kp and --kd, checked against it."""
    from dhdyn.simulation import make_controller

    gains = {}
    for key in ("kp", "kd"):
        value = getattr(args, key)
        if value is None:
            continue
        if args.controller not in ("pd", "computed-torque"):
            raise ValueError(f"--{key} is for the pd and computed-torque controllers")
        if len(value) not in (1, robot.dof):
            raise ValueError(
                f"--{key} takes one value or {robot.dof} ({', '.join(robot.coordinates)}), "
                f"got {len(value)}"
            )
        gains[key] = value[0] if len(value) == 1 else np.asarray(value)
    return make_controller(
        args.controller, _controller_dynamics(robot, args.backend), reference=reference, **gains
    )


def _integrate(args, robot, controller, q0, out):
    """The simulated run, with a progress bar; a failed run's partial data is written to
    run.npz and named in the error."""
    from dhdyn.errors import SimulationError
    from dhdyn.simulation import simulate

    bar = _Bar()
    try:
        result = simulate(
            robot,
            args.t_final,
            controller,
            q0=q0,
            method=args.method,
            dt=args.dt,
            backend=args.backend,
            on_joint_limit=args.on_joint_limit,
            progress=bar,
            max_steps=args.max_steps,
        )
    except SimulationError as exc:
        bar.close()
        message = cli_terms(str(exc))
        if exc.result is not None and len(exc.result.t):
            exc.result.save(out / "run.npz")
            message += (
                f"\nthe partial run ({len(exc.result.t)} samples, t = 0 to "
                f"{exc.result.t[-1]:.4g} s) was written to {terminal_text(out / 'run.npz')}"
            )
        raise SimulationError(message, exc.result) from None
    bar.close()
    return result


def _add_torque_noise(args, result, notes: list[str]) -> None:
    """Add --torque-noise to the run's torques, as a torque sensor measures them, and say so."""
    if args.torque_noise > 0:
        rng = np.random.default_rng(args.seed)
        result.tau = result.tau + rng.normal(0.0, args.torque_noise, result.tau.shape)
        notes.append(f"torques with Gaussian noise of std {args.torque_noise:g} added")
        result.message = "; ".join(notes)


def _write_run(args, result, robot, out: Path) -> list[Path]:
    """Write the run data, the plots and, unless turned off, the animation and the page;
    the files written besides run.npz and run.csv."""
    from dhdyn.viz.plots import plot_run

    with progress("writing run data"):
        result.save(out / "run.npz")
        result.save(out / "run.csv")
    with progress("drawing plots"):
        written = plot_run(result, robot, out)
    if not args.no_animation:
        from dhdyn.viz.animate import animate_run

        with progress(f"animating ({args.frames} frames)"):
            written.append(animate_run(result, robot, out / "animation.gif", frames=args.frames))
    if args.html:
        from dhdyn.viz.html import write_html

        with progress("writing the interactive page"):
            written.append(write_html(result, robot, out / "run.html"))
    return written


def _print_summary(result, notes: list[str], sim_time: float, total: float, out: Path, written):
    """The summary table, the run's notes (one sentence a line) and the files written."""
    print()
    print(table(["quantity", "value"], summary_rows(result, sim_time, total), "lr"))
    notes = [n for n in notes if n and n != "integration finished"]
    if result.status != "success" and notes:
        notes[0] = f"{result.status}: {notes[0]}"
    if notes:
        print()
    for note in notes:  # one sentence a line
        print(terminal_text(cli_terms(note)))
    print(
        f"\nwritten to {terminal_text(out)}/: "
        + ", ".join(p.name for p in written)
        + ", run.npz, run.csv"
    )


def cli_terms(message: str) -> str:
    """A library message in the command line's terms (``method='Radau'`` -> ``--method
    Radau``, ``max_steps`` -> ``--max-steps``)."""
    message = re.sub(r"method='(\w+)'", r"--method \1", message)
    return message.replace("max_steps", "--max-steps").replace("on_joint_limit", "--on-joint-limit")


def summary_rows(result, sim_time: float, total: float) -> list[tuple[str, str]]:
    rows = [
        ("status", result.status),
        ("samples", str(len(result.t))),
        ("integrator", result.method),
        ("backend", result.backend),
        ("dynamics evaluations", str(result.nfev)),
    ]
    if result.tracking_error is not None:
        final = np.abs(result.tracking_error[-1])
        rows.append(("final tracking error (max over coordinates)", f"{final.max():.3e}"))
        rows.append(("max tracking error", f"{np.abs(result.tracking_error).max():.3e}"))
    if result.rcm_error is not None:
        rows.append(("max RCM error (m)", f"{np.max(result.rcm_error):.3e}"))
    scale = max(float(np.max(np.abs(result.energy))), float(np.max(np.abs(result.work))), 1e-12)
    drift = float(np.max(np.abs(result.energy_balance_error)))
    if result.dissipated is not None:
        # friction only dissipates (D never decreases): a D below zero by less than the
        # energy balance's error is the integration's rounding, shown as 0
        dissipated = float(result.dissipated[-1])
        if -max(drift, 1e-12) <= dissipated < 0:
            dissipated = 0.0
        rows.append(("work dissipated by friction D (J)", f"{dissipated:.6g}"))
        rows.append(("energy balance |E - E0 - W + D| max (J)", f"{drift:.3e}"))
    else:
        rows.append(("energy balance |E - E0 - W| max (J)", f"{drift:.3e}"))
    rows.append(("  relative to max(|E|, |W|)", f"{drift / scale:.3e}"))
    for t, c, side in result.limit_events:
        rows.append((f"past the {side} position limit of {c} from", f"t = {t:.3f} s"))
    rows.append(("simulation wall time (s)", f"{sim_time:.2f}"))
    rows.append(("total wall time (s)", f"{total:.2f}"))
    return rows
