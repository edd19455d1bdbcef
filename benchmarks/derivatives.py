"""Derivatives of the dynamics: dhdyn's compiled and NumPy paths against Pinocchio's.

Run:  python benchmarks/derivatives.py [--out benchmarks/DERIVATIVES.md] [--batch 1000]

Per model (puma560, panda: a 7-joint arm with inertias, a 12-joint random chain of
benchmarks/chains.py):

- per call, one state: dhdyn's compiled ``inverse_dynamics_derivatives`` (one C call of
  ``rnea_derivatives``: dtau_dq, dtau_dqd and B, all of computeRNEADerivatives' outputs, from one
  pass of the analytical recursion) against ``pin.computeRNEADerivatives``; the NumPy
  dual-number path (``robot.inverse_dynamics_derivatives``) beside it; and the compiled call
  with ``out=`` (three preallocated arrays, as Pinocchio writes its ``data``: no allocation);
- per state in a batch of N: the compiled batches against Pinocchio's per-call time (it has no
  batched derivatives);
- forward dynamics: ``pin.computeABADerivatives`` against the compiled
  ``forward_dynamics_derivatives`` (one C call: the forward dynamics, one ``rnea_derivatives``
  pass at its qdd and the solves with the one Cholesky factor of B; for a long chain the
  recursion's steps in loops, :mod:`dhdyn.codegen.c.looped`) per call (with and without
  ``out=``) and per state in batches, timed in turn as the first table is, and the NumPy path
  per call;
- CasADi: ``dhdyn.casadi(robot).inverse_dynamics_derivatives`` (dhdyn's forward-mode graph)
  against CasADi's AD of dhdyn's own tau (``casadi.jacobian``), both as SX functions evaluated
  by CasADi's virtual machine (pinocchio.casadi is not installed here).

Timings are medians of repeated timeit runs (Pinocchio's call, the compiled call, the compiled
call with ``out=`` and the compiled batch in turn, 2 * repeats + 1 runs each, for each of the two
tables); the Pinocchio
model is built from dhdyn's URDF export, and the script checks that both give the same
derivatives before timing them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from chains import random_chain  # noqa: E402

import dhdyn  # noqa: E402
from dhdyn.io.urdf_write import urdf_from_robot  # noqa: E402

DERIVATIVES = ("dtau_dq", "dtau_dqd")


def median_time(fn, repeats: int = 7, target_s: float = 0.2) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` runs of about ``target_s / 10``."""
    number = 1
    while timeit.timeit(fn, number=number) < target_s / 10:
        number *= 4
    return statistics.median(timeit.timeit(fn, number=number) / number for _ in range(repeats))


def interleaved_times(fns: dict, repeats: int, target_s: float = 0.2) -> dict:
    """Median seconds per call of each of ``fns`` (name -> callable), their timeit runs
    taken in turn (A B C A B C ...): on a shared machine whose load changes within seconds,
    timing one function's repeats and then the other's gave ratios off by up to 2 x."""
    numbers = {}
    for name, fn in fns.items():
        number = 1
        while timeit.timeit(fn, number=number) < target_s / 10:
            number *= 4
        numbers[name] = number
    runs = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            runs[name].append(timeit.timeit(fn, number=numbers[name]) / numbers[name])
    return {name: statistics.median(values) for name, values in runs.items()}


def pinocchio_model(robot, folder: Path):
    import pinocchio as pin

    path = folder / f"{robot.name}.urdf"
    urdf_from_robot(robot).write(str(path))
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.asarray(robot.gravity)
    return pin, model, model.createData()


def row(robot, folder: Path, batch: int, repeats: int) -> dict:
    import casadi as ca

    pin, model, data = pinocchio_model(robot, folder)
    fast = dhdyn.compile(robot, cache=folder / "cache", functions=DERIVATIVES)
    rng = np.random.default_rng(0)
    dof = robot.dof
    Q, QD, QDD = rng.uniform(-1.0, 1.0, size=(3, batch, dof))
    q, qd, qdd = Q[0], QD[0], QDD[0]
    tau = robot.inverse_dynamics(q, qd, qdd)

    # the same numbers first
    mine = fast.inverse_dynamics_derivatives(q, qd, qdd)
    theirs = pin.computeRNEADerivatives(model, data, q, qd, qdd)
    agree = max(
        float(np.abs(np.asarray(a) - np.asarray(b)).max())
        for a, b in zip(mine[:2], theirs[:2], strict=True)
    )
    numpy_path = robot.inverse_dynamics_derivatives(q, qd, qdd)
    agree_numpy = max(float(np.abs(a - b).max()) for a, b in zip(mine, numpy_path, strict=True))
    mine_fd = fast.forward_dynamics_derivatives(q, qd, tau)
    theirs_fd = [np.asarray(m) for m in pin.computeABADerivatives(model, data, q, qd, tau)]
    theirs_fd[2] = np.triu(theirs_fd[2]) + np.triu(theirs_fd[2], 1).T  # its upper triangle
    agree_fd = max(
        float(np.abs(a - b).max()) / max(1.0, float(np.abs(b).max()))
        for a, b in zip(mine_fd, theirs_fd, strict=True)
    )
    TAU = robot.inverse_dynamics(Q, QD, QDD)
    # out=: three preallocated (dof, dof) arrays, written by the C call (the same bits)
    parts = tuple(np.empty((dof, dof)) for _ in range(3))
    parts_fd = tuple(np.empty((dof, dof)) for _ in range(3))
    fast.inverse_dynamics_derivatives(q, qd, qdd, out=parts)
    fast.forward_dynamics_derivatives(q, qd, tau, out=parts_fd)
    for got, want in zip((*parts, *parts_fd), (*mine, *mine_fd), strict=True):
        np.testing.assert_array_equal(got, want)

    def compiled_call():
        fast.inverse_dynamics_derivatives(q, qd, qdd)

    def compiled_out():
        fast.inverse_dynamics_derivatives(q, qd, qdd, out=parts)

    def compiled_batch():
        fast.inverse_dynamics_derivatives(Q, QD, QDD)

    def compiled_fd_call():
        fast.forward_dynamics_derivatives(q, qd, tau)

    def compiled_fd_out():
        fast.forward_dynamics_derivatives(q, qd, tau, out=parts_fd)

    def compiled_fd_batch():
        fast.forward_dynamics_derivatives(Q, QD, TAU)

    out = {"name": robot.name, "dof": dof, "agree_pin": agree, "agree_numpy": agree_numpy}
    out["agree_pin_fd"] = agree_fd
    out["build_s"] = fast.build.seconds  # a fresh cache folder: always built here
    counts = dhdyn.codegen.operation_counts(robot, "numeric", ["rnea_derivatives"])
    out["operations"] = counts["rnea_derivatives"]["total"]
    out.update(
        interleaved_times(
            {
                "pin_rnea_d": lambda: pin.computeRNEADerivatives(model, data, q, qd, qdd),
                "compiled_call": compiled_call,
                "compiled_out": compiled_out,
                "compiled_batch": compiled_batch,
            },
            2 * repeats + 1,
        )
    )
    out["compiled_state"] = out.pop("compiled_batch") / batch
    out.update(
        interleaved_times(
            {
                "pin_aba_d": lambda: pin.computeABADerivatives(model, data, q, qd, tau),
                "compiled_fd_call": compiled_fd_call,
                "compiled_fd_out": compiled_fd_out,
                "compiled_fd_batch": compiled_fd_batch,
            },
            2 * repeats + 1,
        )
    )
    out["compiled_fd_state"] = out.pop("compiled_fd_batch") / batch
    small = 16  # the NumPy path is slow: a short batch
    out["numpy_call"] = median_time(lambda: robot.inverse_dynamics_derivatives(q, qd, qdd), 3, 0.05)
    out["numpy_state"] = (
        median_time(
            lambda: robot.inverse_dynamics_derivatives(Q[:small], QD[:small], QDD[:small]), 3, 0.05
        )
        / small
    )
    out["numpy_fd_call"] = median_time(
        lambda: robot.forward_dynamics_derivatives(q, qd, tau), 3, 0.05
    )
    f = dhdyn.casadi(robot)
    mine_ca = f.inverse_dynamics_derivatives
    tau_sx = f.inverse_dynamics(f.q, f.qd, f.qdd)
    ad = ca.Function(
        "ad",
        [f.q, f.qd, f.qdd],
        [ca.jacobian(tau_sx, f.q), ca.jacobian(tau_sx, f.qd), ca.jacobian(tau_sx, f.qdd)],
    )
    out["casadi_dhdyn"] = median_time(lambda: mine_ca(q, qd, qdd), repeats)
    out["casadi_ad"] = median_time(lambda: ad(q, qd, qdd), repeats)
    out["casadi_nodes"] = (mine_ca.n_nodes(), ad.n_nodes())
    return out


def us(seconds: float) -> str:
    return f"{1e6 * seconds:.2f}"


def report(rows, batch: int, load) -> str:
    lines = [
        "# Derivatives of the dynamics: dhdyn against Pinocchio",
        "",
        f"`python benchmarks/derivatives.py --batch {batch}` on {platform.machine()}, "
        f"Python {platform.python_version()}, one run, medians of timeit repeats, microseconds.",
        "The machine is shared (two cores): ratios within a row are the meaningful numbers. "
        f"Load average (1 minute) {load[0]:.1f} at the start, {load[1]:.1f} at the end.",
        "",
        "## Inverse dynamics derivatives (d tau / dq, d tau / dqd, B)",
        "",
        "| model | dof | pin.computeRNEADerivatives per call | compiled per call | ratio "
        "| compiled per call, out= | ratio "
        "| compiled per state, batch | pin / per state | NumPy per call | NumPy per state (16) "
        "| max diff vs pin |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} | {r['dof']} | {us(r['pin_rnea_d'])} | {us(r['compiled_call'])} | "
            f"{r['compiled_call'] / r['pin_rnea_d']:.2f}x | {us(r['compiled_out'])} | "
            f"{r['compiled_out'] / r['pin_rnea_d']:.2f}x | {us(r['compiled_state'])} | "
            f"{r['pin_rnea_d'] / r['compiled_state']:.1f}x | {us(r['numpy_call'])} | "
            f"{us(r['numpy_state'])} | {r['agree_pin']:.1e} |"
        )
    lines += [
        "",
        "Targets of issue 24: at most 0.3 x Pinocchio per call (ratio columns), at least 5 x "
        "faster per state in batches (pin / per state column). The `out=` column writes the "
        "three into preallocated arrays, as Pinocchio writes its `data`: no allocation.",
        "",
        "| model | operations of rnea_derivatives (numeric constants) | build of the compiled "
        "model, s (all functions, the derivatives included) |",
        "| --- | --- | --- |",
        *(f"| {r['name']} | {r['operations']} | {r['build_s']:.0f} |" for r in rows),
        "",
        "## Forward dynamics derivatives (d qdd / dq, d qdd / dqd, B^-1)",
        "",
        "| model | dof | pin.computeABADerivatives per call | compiled per call | ratio "
        "| compiled per call, out= | ratio "
        "| compiled per state, batch | pin / per state | NumPy path per call "
        "| max diff vs pin (relative) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} | {r['dof']} | {us(r['pin_aba_d'])} | {us(r['compiled_fd_call'])} | "
            f"{r['compiled_fd_call'] / r['pin_aba_d']:.2f}x | {us(r['compiled_fd_out'])} | "
            f"{r['compiled_fd_out'] / r['pin_aba_d']:.2f}x | {us(r['compiled_fd_state'])} | "
            f"{r['pin_aba_d'] / r['compiled_fd_state']:.1f}x | {us(r['numpy_fd_call'])} | "
            f"{r['agree_pin_fd']:.1e} |"
        )
    lines += [
        "",
        "The compiled `forward_dynamics_derivatives`, in one C call: B and the bias, a Cholesky "
        "solve for qdd, one `rnea_derivatives` pass at that qdd, then B^-1 from the same factor "
        "and the two products (the batch through the block kernels); for the panda and the "
        "chain the single call runs the recursion's steps in loops, once at qdd = 0 for B, the "
        "bias and d tau / dqd and then, after the solve, for d tau / dq "
        "(`dhdyn.codegen.c.looped`).",
    ]
    lines += [
        "",
        "## CasADi: dhdyn's derivative graph against CasADi's AD of dhdyn's tau",
        "",
        "| model | dhdyn.casadi(robot).inverse_dynamics_derivatives | casadi.jacobian of tau "
        "| ratio | SX nodes (dhdyn, AD) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        n1, n2 = r["casadi_nodes"]
        lines.append(
            f"| {r['name']} | {us(r['casadi_dhdyn'])} | {us(r['casadi_ad'])} | "
            f"{r['casadi_dhdyn'] / r['casadi_ad']:.2f}x | {n1}, {n2} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", type=Path, default=None, help="write the Markdown table here")
    parser.add_argument("--models", nargs="+", default=["puma560", "panda", "chain-12"])
    args = parser.parse_args(argv)
    # the robot's own methods are the NumPy path the NumPy columns name (dhdyn.compile would
    # hand them the build, docs/derivatives.md), and no background build runs beside the timing
    os.environ["DHDYN_BACKEND"] = "numpy"
    folder = Path(tempfile.mkdtemp(prefix="dhdyn-derivatives-"))
    start = os.getloadavg()[0]
    rows = []
    for name in args.models:
        robot = random_chain(12, seed=12, folder=folder) if name == "chain-12" else None
        robot = robot or dhdyn.load(name)
        print(f"{robot.name} ...", file=sys.stderr, flush=True)
        rows.append(row(robot, folder, args.batch, args.repeats))
    text = report(rows, args.batch, (start, os.getloadavg()[0]))
    print(text)
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
