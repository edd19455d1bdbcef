"""Benchmarks of the identification fits (issue: dynamic parameter identification).

    python benchmarks/identification.py [--quick] [--repeats N]
        [--samples N] [--no-dask] [--out benchmarks/]

The consistent fit (every body's pseudo-inertia positive semidefinite, friction and rotor
inertia non-negative, the file's values as prior) on 40,000 samples of a simulated run with a
torque sensor's noise: target < 30 s; the WPI dVRK identification package stops its consistent
fit at its iteration cap after 869 s (RA-L 2019). Also OLS and WLS on the same data, and the Dask
path (local cluster, tall-skinny QR) for comparison. Each time is end to end from the samples in
memory: the base regressor of every sample, the QR factors, the solve. The model is ``dvrk-psm``
when it ships, else ``puma560-drives`` (58 base parameters of 84: links, rotor inertias, viscous
and Coulomb friction, offsets).

Writes its section of ``RESULTS.md`` in ``--out`` (between the markers below).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as bench  # noqa: E402 - the shared machine description of benchmarks/run.py

import dhdyn  # noqa: E402
from dhdyn.identification import FourierTrajectory, Run, identify  # noqa: E402
from dhdyn.identification.excitation import _random_start, basis, excitation_limits  # noqa: E402
from dhdyn.identification.fit import base_of, base_regressor_for  # noqa: E402

BEGIN, END = "<!-- section:identification -->", "<!-- /section:identification -->"
TARGET_S = 30.0
WPI_CONSISTENT_S = 869.0
N_SAMPLES = 40_000
TORQUE_NOISE = 0.02  # N m


def model_name() -> str:
    return "dvrk-psm" if "dvrk-psm" in dhdyn.shipped_models() else "puma560-drives"


def simulated(robot, n: int, seed: int = 0) -> Run:
    """n samples over 4 periods of a random feasible Fourier trajectory (1 kHz for 40,000),
    noisy torques."""
    period, L = 10.0, 5
    lims = excitation_limits(robot)
    G = basis(np.arange(64) * period / 64, period, L)
    x = _random_start(np.random.default_rng(seed), lims, L, *G, None).reshape(robot.dof, -1)
    traj = FourierTrajectory(period, x[:, 0], x[:, 1 : 1 + L], x[:, 1 + L :])
    t = np.arange(n) * 4 * period / n
    q, qd, qdd = traj.evaluate(t)
    tau = robot.inverse_dynamics(q, qd, qdd)
    tau += np.random.default_rng(seed + 1).normal(0, TORQUE_NOISE, tau.shape)
    return Run(t=t, q=q, tau=tau, qd=qd, qdd=qdd, name=f"{n} samples")


def timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark dhdyn's identification fits.")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    parser.add_argument("--repeats", type=int, default=None, help="repeats (default 3, quick 1)")
    parser.add_argument("--samples", type=int, default=None, help=f"default {N_SAMPLES}")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask path")
    parser.add_argument("--model", default=None, help="default: dvrk-psm (else puma560-drives)")
    parser.add_argument("--out", default=str(Path(__file__).parent), help="folder of RESULTS.md")
    args = parser.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 3)
    n = args.samples or (500 if args.quick else N_SAMPLES)
    name = args.model or model_name()
    robot = dhdyn.load(name)
    t0 = time.perf_counter()
    base = base_of(robot)
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    base_regressor_for(robot, "compiled")  # generated C, cached: once per machine
    t_build = time.perf_counter() - t0
    run = simulated(robot, n)
    truth = base.values()
    rows = []
    cases = [(m, "compiled") for m in ("ols", "wls", "consistent")] + [("consistent", "numpy")]
    for method, backend in cases:
        prior = "file" if method == "consistent" else None
        med, times, fit = timed(
            lambda m=method, p=prior, b=backend: identify(robot, run, m, p, backend=b), repeats
        )
        z = np.abs(fit.values - truth) / fit.std
        solve = fit.info.get("solve_time")
        label = f"{method} ({backend} regressor)"
        rows.append((label, med, times, solve, fit.consistent, float(z.max()), fit))
        runs_s = ", ".join(f"{t:.2f}" for t in times)
        print(f"{label}: median {med:.2f} s over {repeats} ({runs_s})")
    dask_row = None
    if not args.no_dask:
        from dhdyn.identification.distributed import client_for, identify_dask

        with client_for() as client:
            chunk = max(n // 16, 1)

            def go():
                return identify_dask(
                    robot,
                    run.q,
                    run.qd,
                    run.qdd,
                    run.tau,
                    "consistent",
                    "file",
                    chunk=chunk,
                    client=client,
                )

            med, times, fit = timed(go, repeats)
        ref = rows[2][6].values
        diff = float(np.abs(fit.values - ref).max() / np.abs(ref).max())
        dask_row = (med, times, diff, chunk)
        print(f"dask consistent: median {med:.2f} s, relative difference {diff:.1e}")
    text = section(
        bench.machine(),
        name,
        robot,
        base,
        n,
        (t_base, t_build),
        rows,
        dask_row,
        repeats,
        args.quick,
    )
    bench.write_section(Path(args.out), BEGIN, END, text)
    print(f"wrote the identification section of {Path(args.out) / 'RESULTS.md'}")
    return 0


def section(info, name, robot, base, n, setup, rows, dask_row, repeats, quick) -> str:
    t_base, t_build = setup
    consistent = rows[2]
    lines = [
        BEGIN,
        "## Identification fits (`benchmarks/identification.py`)",
        "",
        f"{'Smoke run (--quick): not a measurement. ' if quick else ''}"
        f"`{name}`: {len(base.names)} base parameters of {len(robot.parameters)}, {n} samples "
        f"({n * robot.dof} equations) of a simulated 1 kHz run with torque noise "
        f"{TORQUE_NOISE} N m; median of {repeats} end-to-end fits (regressor of every sample, "
        f"QR factors, solve); base parameters computed once before ({t_base:.1f} s), the "
        f"compiled regressor built once and cached ({t_build:.1f} s; later processes find it). "
        f"Machine: {info.get('cpu', '?')}, {info.get('cores', '?')} cores, shared; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')} (the fits "
        "hold BLAS to one thread themselves: see the blas-threads section).",
        "",
        "| fit | median (s) | runs (s) | of which solver (s) | physical checks "
        "| max abs(error) / std |",
        "| --- | ---: | --- | ---: | --- | ---: |",
    ]
    for method, med, times, solve, ok, zmax, _ in rows:
        lines.append(
            f"| {method} | {med:.2f} | {', '.join(f'{t:.2f}' for t in times)} | "
            f"{'-' if solve is None else f'{solve:.2f}'} | {'pass' if ok else 'fail'} "
            f"| {zmax:.2f} |"
        )
    if dask_row is not None:
        med, times, diff, chunk = dask_row
        lines.append(
            f"| consistent, Dask (local cluster, {chunk}-sample chunks, compiled) | {med:.2f} | "
            f"{', '.join(f'{t:.2f}' for t in times)} | - | - "
            f"| parameters differ by {diff:.1e} (relative) |"
        )
    verdict = "met" if consistent[1] < TARGET_S else "missed"
    lag = consistent[6].info.get("effort_lag")
    if lag is not None:
        chosen = sorted({f"{1000 * d:g}" for d in consistent[6].effort_lag.values()})
        lines += [
            "",
            f"Each fit is the model's default, so it includes the choice of the effort lag "
            f'(`{name}` declares `[identification] effort_lag = "auto"`: '
            f"{len(lag['candidates'])} fits of the method on the run, "
            f"{lag['choice_time']:.1f} s of the consistent fit's last run); the simulated run "
            f"has no lag, and the lags chosen are {', '.join(chosen)} ms.",
        ]
    lines += [
        "",
        f"Target: the consistent fit on {N_SAMPLES} samples in < {TARGET_S:g} s (compiled "
        f"regressor): **{verdict}** "
        f"({consistent[1]:.2f} s{'' if n == N_SAMPLES else f' on {n} samples'}; the WPI dVRK "
        f"package: {WPI_CONSISTENT_S:g} s, stopped at its iteration cap, a ratio of "
        f"{WPI_CONSISTENT_S / consistent[1]:.0f}x). The semidefinite program has the size of the "
        "parameters, not of the data: the samples enter through the R factor of a QR "
        "decomposition, so the solver's time does not grow with the run.",
        "",
        END,
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
