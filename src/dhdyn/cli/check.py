"""``dhdyn check MODEL``: remote-centre-of-motion and kinematic-equivalence checks."""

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
from dhdyn.kinematics.rcm import (
    pose_difference,
    rcm_error,
    sample_configurations,
    symbolic_pose_difference,
    symbolic_rcm_residual,
)
from dhdyn.model.loader import resolve_equivalent
from dhdyn.robot import load

# Numeric checks pass below this (metres / rotation-matrix entries): 1000 x machine epsilon x 1 m.
TOLERANCE = 1e-12


MAX_SAMPLES = 1_000_000  # random configurations: 10^6 x dof states fit in memory


def register(subparsers):
    parser = subparsers.add_parser(
        "check",
        help="check the remote centre of motion and the equivalence with a reduced model",
        description=(
            "Check a model's kinematic claims:\n"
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
    print(f"checks of {model.name} (tolerance {TOLERANCE:g})", file=sys.stderr)

    if model.rcm is not None:
        with progress(f"RCM error over a grid sweep and {args.samples} random configurations"):
            grid = _grid(robot, 9)
            q = np.vstack([grid, sample_configurations(robot, args.samples, rng)])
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
        with progress(f"tool pose vs {other.name} over {args.samples} random configurations"):
            eq = pose_difference(robot, other, sample_configurations(robot, args.samples, rng))
        ok = max(eq.max_position_error, eq.max_rotation_error) < TOLERANCE
        failed |= not ok
        rows.append(
            (
                f"tool position vs {other.name} (m)",
                f"{eq.samples} configurations",
                f"{eq.max_position_error:.2e}",
                _mark(ok),
            )
        )
        rows.append(
            (
                f"tool orientation vs {other.name}",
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
            with progress(f"symbolic tool pose difference vs {other.name}"):
                diff = symbolic_pose_difference(model, load(other_name).model)
            ok = all(e == 0 for e in diff)
            failed |= not ok
            rows.append(
                (
                    f"symbolic T - T({other.name})",
                    f"symbolic {consts}",
                    "0" if ok else _short(diff),
                    _mark(ok, "proved"),
                )
            )
    if not rows:
        print(
            f"{model.name} declares no [rcm] and no equivalent_to model: nothing to check",
            file=sys.stderr,
        )
        return 0
    print(table(["check", "over", "largest", "result"], rows, "lllr"))
    return 1 if failed else 0


# The sweep has per_axis**dof points: fewer per axis for many coordinates (9 for 3, 4 for 7).
_GRID_MAX = 50_000


def _grid(robot, per_axis: int) -> np.ndarray:
    while per_axis > 1 and per_axis**robot.dof > _GRID_MAX:
        per_axis -= 1
    lows, highs = [], []
    for name in robot.coordinates:
        lim = robot.model.limits.get(name)
        lo, hi = (lim.lower, lim.upper) if lim and lim.lower is not None else (-np.pi, np.pi)
        lows.append(lo)
        highs.append(hi)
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
