"""``dhdyn check MODEL``: generic checks of any robot file, and its remote-centre-of-motion and
kinematic-equivalence claims."""

from __future__ import annotations

import argparse
import sys

import numpy as np
import sympy as sp

from dhdyn.cli.common import (
    add_constants_option,
    add_model_argument,
    parse_constants,
    progress,
    table,
    whole_number,
)
from dhdyn.io.robot_file_read import resolve_equivalent
from dhdyn.kinematics.ik import closed_form_for
from dhdyn.kinematics.rcm import (
    pose_difference,
    rcm_error,
    symbolic_pose_difference,
    symbolic_rcm_residual,
)
from dhdyn.robot import load
from dhdyn.text import terminal_text

# Numeric checks pass below this (metres / rotation-matrix entries): 1000 x machine epsilon x 1 m.
TOLERANCE = 1e-12


MAX_SAMPLES = 1_000_000  # random configurations: 10^6 x dof states fit in memory


def register(subparsers):
    parser = subparsers.add_parser(
        "check",
        help="check a model: mass matrix, dynamics, inertias, poses, RCM and equivalence",
        description=(
            "Check a model. Every file gets the generic checks: the mass matrix B symmetric\n"
            "positive definite over random states within the limits, forward dynamics undoing\n"
            "inverse dynamics, the principal moments of every body within the triangle\n"
            "inequality, and the [poses] within the position limits. Then its kinematic claims:\n"
            "  (a) the RCM error: distance of the RCM joint's axis from the RCM point over a\n"
            "      sweep of the joint space;\n"
            "  (b) the largest tool-pose difference from its equivalent model (e.g.\n"
            "      davinci-xi-reduced) over random configurations;\n"
            "  (c) the symbolic proof: both residuals simplify to zero for symbolic geometry.\n\n"
            "examples:\n  dhdyn check davinci-xi\n"
            "  dhdyn check davinci-xi --samples 100000 --no-symbolic"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    add_constants_option(parser)
    parser.add_argument(
        "--against",
        metavar="MODEL",
        help="model to compare tool poses with (default: the file's equivalent_to)",
    )
    parser.add_argument(
        "--samples",
        type=whole_number(1, MAX_SAMPLES),
        default=10000,
        help=f"random configurations, 1 to {MAX_SAMPLES} (default 10000)",
    )
    parser.add_argument(
        "--seed", type=whole_number(0, 2**63 - 1), default=0, help="random seed (default 0)"
    )
    parser.add_argument("--no-symbolic", action="store_true", help="skip the symbolic proofs")
    parser.set_defaults(func=run)


def run(args) -> int:
    if args.samples < 1:
        raise ValueError("--samples must be at least 1")
    robot = load(args.model, constants=parse_constants(args.set))
    model = robot.model
    rng = np.random.default_rng(args.seed)
    rows, failed = [], False
    # --against is the user's own choice; the file's equivalent_to is confined (shipped models
    # or files beside the robot file), so that a file cannot make check open any path
    if args.against:
        other_name = args.against
    elif model.equivalent_to is not None:
        other_name = resolve_equivalent(model)
    else:
        other_name = None
    print(f"checks of {terminal_text(model.name)} (tolerance {TOLERANCE:g})", file=sys.stderr)

    if model.rcm is not None:
        with progress(f"RCM error over a grid sweep and {args.samples} random configurations"):
            grid = _grid(robot, 9)
            q = np.vstack([grid, robot.random_configuration(args.samples, seed=rng)])
            err = rcm_error(robot, q)
        ok = err.max() < TOLERANCE
        failed |= not ok
        rows.append(
            (
                "RCM error |(P0 - p) x z| (m)",
                f"{len(q)} configurations",
                f"{err.max():.2e}",
                _mark(ok),
            )
        )
    if other_name:
        other = load(other_name)
        with progress(
            f"tool pose vs {terminal_text(other.name)} over {args.samples} random configurations"
        ):
            eq = pose_difference(robot, other, robot.random_configuration(args.samples, seed=rng))
        ok = max(eq.max_position_error, eq.max_rotation_error) < TOLERANCE
        failed |= not ok
        rows.append(
            (
                f"tool position vs {terminal_text(other.name)} (m)",
                f"{eq.samples} configurations",
                f"{eq.max_position_error:.2e}",
                _mark(ok),
            )
        )
        rows.append(
            (
                f"tool orientation vs {terminal_text(other.name)}",
                f"{eq.samples} configurations",
                f"{eq.max_rotation_error:.2e}",
                _mark(ok),
            )
        )
    if not args.no_symbolic:
        consts = ", ".join(str(s) for s in _geometry_symbols(model)) or "none"
        if model.rcm is not None:
            with progress("symbolic RCM residual"):
                res = symbolic_rcm_residual(model)
            ok = all(e == 0 for e in res)
            failed |= not ok
            rows.append(
                (
                    "symbolic RCM residual",
                    f"symbolic {consts}",
                    "0" if ok else _short(res),
                    _mark(ok, "proved"),
                )
            )
        if other_name:
            with progress(f"symbolic tool pose difference vs {terminal_text(other.name)}"):
                diff = symbolic_pose_difference(model, load(other_name).model)
            ok = all(e == 0 for e in diff)
            failed |= not ok
            rows.append(
                (
                    f"symbolic T - T({terminal_text(other.name)})",
                    f"symbolic {consts}",
                    "0" if ok else _short(diff),
                    _mark(ok, "proved"),
                )
            )
    generic, generic_failed, notes = generic_checks(robot, min(args.samples, GENERIC_SAMPLES), rng)
    rows = generic + rows
    failed |= generic_failed
    if model.rcm is None and other_name is None:
        print(
            f"{terminal_text(model.name)} declares no [rcm] and no equivalent_to model: "
            "the generic checks of any robot file only",
            file=sys.stderr,
        )
    print(table(["check", "over", "largest", "result"], rows, "lllr"))
    for note in notes:
        print(note)
    return 1 if failed else 0


GENERIC_SAMPLES = 2000
"""Random states of the generic checks (mass matrices and solves: quick for any arm)."""

# forward of inverse dynamics: qdd back to this, relative to max(1, |qdd|) and to cond(B)
SOLVE_TOLERANCE = 1e-12


def generic_checks(robot, n: int, rng) -> tuple[list[tuple], bool, list[str]]:
    """The checks any robot file gets: the mass matrix symmetric positive definite over random
    states within the limits, forward dynamics undoing inverse dynamics, the bodies' principal
    moments within the triangle inequality, a declared ``[ik]`` closed form reproducing the
    forward kinematics, the ``[poses]`` within the position limits.

    Returns the table rows, whether one failed, and notes to print below the table."""
    rows, failed, notes = [], False, []
    with progress(f"mass matrix, inverse and forward dynamics over {n} random states"):
        q = robot.random_configuration(n, seed=rng)
        qd = rng.uniform(-1.0, 1.0, q.shape)
        qdd = rng.uniform(-1.0, 1.0, q.shape)
        B = robot.mass_matrix(q)
        scale = max(float(np.abs(B).max()), 1e-300)
        asym = float(np.abs(B - np.swapaxes(B, 1, 2)).max()) / scale
        eig = np.linalg.eigvalsh(0.5 * (B + np.swapaxes(B, 1, 2)))
        cond = eig[:, -1] / np.maximum(eig[:, 0], 1e-300)
        tau = robot.inverse_dynamics(q, qd, qdd)
        try:
            back = robot.forward_dynamics(q, qd, tau)
        except ValueError:  # a singular B (a coordinate that moves no mass): reported below
            back = np.full_like(qdd, np.nan)
        solve = np.abs(back - qdd).max(axis=1) / np.maximum(1.0, np.abs(qdd).max(axis=1))
    ok = asym <= 1e-12
    failed |= not ok
    rows.append(("mass matrix B symmetric: |B - B^T| / max|B|", f"{n} states", f"{asym:.2e}",
                 _mark(ok)))  # fmt: skip
    ok = bool(eig[:, 0].min() > 0)
    failed |= not ok
    rows.append(("B positive definite: smallest eigenvalue", f"{n} states",
                 f"{eig[:, 0].min():.3g}", _mark(ok)))  # fmt: skip
    solved = bool(np.all(np.isfinite(back)))
    worst = float((solve / np.maximum(cond, 1.0)).max()) if solved else np.nan
    ok = solved and bool(worst <= SOLVE_TOLERANCE)
    failed |= not ok
    rows.append(("forward(inverse(qdd)) - qdd, relative / cond(B)", f"{n} states",
                 f"{worst:.2e}" if solved else "B singular", _mark(ok)))  # fmt: skip

    broken = []
    bodies = 0
    values = robot.model.constant_values
    for joint in robot.joints:
        if not joint.body:
            continue
        I = [float(sp.sympify(e).xreplace(values)) for e in joint.inertia]
        tensor = np.array([[I[0], I[3], I[4]], [I[3], I[1], I[5]], [I[4], I[5], I[2]]])
        moments = np.linalg.eigvalsh(tensor)
        if moments.min() <= 1e-12:  # a point mass or an inertia given in part: not checked
            continue
        bodies += 1
        excess = float(2 * moments.max() - moments.sum())  # largest minus the other two
        if excess > 1e-9 * moments.sum():
            broken.append((joint.name, excess))
    if bodies:
        worst_excess = max((e for _, e in broken), default=0.0)
        rows.append(("triangle inequality of the principal moments", f"{bodies} bodies",
                     f"{worst_excess:.3g} kg m^2" if broken else "0",
                     "warning" if broken else "ok"))  # fmt: skip
        if broken:
            names = ", ".join(terminal_text(b) for b, _ in broken)
            notes.append(
                f"\nwarning: the inertia of {names} breaks the triangle inequality (its largest "
                "principal moment exceeds the sum of the other two by the amount shown): no "
                "rigid body has it. Published or identified parameter sets can (PUMA 560 link "
                "3, Corke's table); the mass matrix stays positive definite, as checked above."
            )
    declared = robot.model.ik_closed_form
    if declared is not None:  # the fit checks the form's branches at random configurations
        ok = closed_form_for(robot) is not None
        failed |= not ok
        rows.append((f"[ik] closed form {declared} reproduces the kinematics",
                     "4 configurations", "yes" if ok else "no", _mark(ok)))  # fmt: skip
    limits = robot.limits
    if robot.poses:
        outside = [
            name for name, pose in robot.poses.items()
            if np.any(np.asarray(pose) < limits.lower - 1e-12)
            or np.any(np.asarray(pose) > limits.upper + 1e-12)
        ]  # fmt: skip
        ok = not outside
        failed |= not ok
        rows.append(("[poses] within the position limits", f"{len(robot.poses)} poses",
                     ", ".join(terminal_text(o) for o in outside) or "-", _mark(ok)))  # fmt: skip
    return rows, failed, notes


# The sweep has per_axis**dof points: fewer per axis for many coordinates (9 for 3, 4 for 7).
_GRID_MAX = 50_000


def _grid(robot, per_axis: int) -> np.ndarray:
    while per_axis > 1 and per_axis**robot.dof > _GRID_MAX:
        per_axis -= 1
    lows, highs = robot.model.sampling_range
    axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(lows, highs, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, robot.dof)


def _geometry_symbols(model):
    used = set()
    for j in model.joints:
        for e in (j.d, j.theta, j.a, j.alpha):
            used |= e.free_symbols
    return sorted(used - set(model.q), key=str)


def _mark(ok: bool, word: str = "ok") -> str:
    return word if ok else "FAILED"


def _short(m: sp.Matrix) -> str:
    text = str([e for e in m if e != 0][0])
    return text if len(text) < 40 else text[:37] + "..."
