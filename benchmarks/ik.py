"""Inverse kinematics: dhdyn's batched solver against the Robotics Toolbox's ``ikine_LM``.

    python benchmarks/ik.py [--targets N] [--toolbox-targets M] [--out benchmarks/]

Targets are the tool poses of random configurations inside the joint limits (reachable), the
same for both solvers; each starts from the middle of the limits (a neutral start) with joint
limits enforced. dhdyn solves all N targets in one batched call (NumPy kinematics; for the
``--compiled`` arms also the compiled path's, ``kinematics=dhdyn.compile(robot)``); the
toolbox (its own
``models.DH`` model of the same arm, whose kinematics equal dhdyn's, see
tests/test_common_arms.py) solves the first M one by one. Per-solve time is total time over the
number of targets; success is "converged inside the limits to the tolerance". The closed forms
(da Vinci Xi position, dVRK PSM pose) are timed on N targets too. Writes ``IK_RESULTS.md``.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import time
from pathlib import Path

import numpy as np

import dhdyn
from dhdyn.kinematics.ik import Bounds, IKStatus, psm_branches, psm_forward

ARMS = {"panda": "Panda", "puma560": "Puma560"}


def targets(robot, n, rng):
    b = Bounds.of(robot)
    q = rng.uniform(b.sample_lower, b.sample_upper, (n, robot.dof))
    return q, robot.forward_kinematics(q), 0.5 * (b.sample_lower + b.sample_upper)


def dhdyn_row(robot, T, kinematics=None):
    t = time.perf_counter()
    q, status = robot.inverse_kinematics(T, kinematics=kinematics)
    dt = time.perf_counter() - t
    ok = status == IKStatus.CONVERGED
    err = np.abs(robot.forward_kinematics(q[ok]) - T[ok]).max()
    return dt / len(T), ok.mean(), err


def toolbox_row(name, T, q0, m):
    import roboticstoolbox as rtb

    arm = getattr(rtb.models.DH, ARMS[name])()
    t = time.perf_counter()
    sols = [arm.ikine_LM(T[k], q0=q0, joint_limits=True) for k in range(m)]
    dt = time.perf_counter() - t
    return dt / m, np.mean([s.success for s in sols])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=10_000)
    parser.add_argument("--toolbox-targets", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument(
        "--compiled",
        nargs="*",
        default=["puma560"],
        help="arms also solved through dhdyn.compile's kinematics (default: puma560)",
    )
    args = parser.parse_args(argv)
    rng = np.random.default_rng(2024)
    lines = [
        "# Inverse kinematics benchmark",
        "",
        f"{datetime.date.today()}, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}; `python benchmarks/ik.py --targets {args.targets} "
        f"--toolbox-targets {args.toolbox_targets}`. One run; times are total / targets.",
        "",
        "| arm | dhdyn per solve | dhdyn converged | max FK error | toolbox ikine_LM per solve "
        "| toolbox success | speed-up |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in ARMS:
        robot = dhdyn.load(name)
        _, T, q0 = targets(robot, args.targets, rng)
        per, ok, err = dhdyn_row(robot, T)
        tb_per, tb_ok = toolbox_row(name, T, q0, args.toolbox_targets)
        lines.append(
            f"| {name} | {per * 1e6:.0f} us | {ok:.2%} | {err:.1e} | {tb_per * 1e6:.0f} us | "
            f"{tb_ok:.0%} (first {args.toolbox_targets}) | {tb_per / per:.1f}x |"
        )
        print(lines[-1])
        if name in args.compiled:
            fast = dhdyn.compile(robot)  # built (or found in the cache) before timing
            per, ok, err = dhdyn_row(robot, T, kinematics=fast)
            lines.append(
                f"| {name}, compiled kinematics | {per * 1e6:.0f} us | {ok:.2%} | {err:.1e} | "
                f"{tb_per * 1e6:.0f} us | | {tb_per / per:.1f}x |"
            )
            print(lines[-1])
    xi = dhdyn.load("davinci-xi")
    _, T, _ = targets(xi, args.targets, rng)
    t = time.perf_counter()
    xi.inverse_kinematics(T, all_solutions=True)
    xi_per = (time.perf_counter() - t) / len(T)
    q = rng.uniform(-0.8, 0.8, (args.targets, 6))
    q[:, 2] = rng.uniform(0.05, 0.24, args.targets)
    T = psm_forward(q)
    t = time.perf_counter()
    psm_branches(T)
    psm_per = (time.perf_counter() - t) / len(T)
    lines += [
        "",
        f"Closed forms, every branch, {args.targets} targets: davinci-xi {xi_per * 1e6:.1f} us "
        f"per target (4 branches, each checked by forward kinematics), dVRK PSM "
        f"{psm_per * 1e6:.1f} us per target (8 branches).",
        "",
    ]
    (args.out / "IK_RESULTS.md").write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines[-3:]))


if __name__ == "__main__":
    main()
