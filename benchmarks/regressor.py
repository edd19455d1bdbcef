"""Benchmarks of the regressor (issue: dynamic parameter identification), one process.

    python benchmarks/regressor.py [--quick] [--repeats N] [--out benchmarks/]

- time to derive the symbolic regressor (``dhdyn.dynamics.regressor.symbolic_regressor``, constants
  symbolic and numeric) and its generated code (derivation + CSE, ``dhdyn.codegen.collect``);
- operation count of the generated regressor of the PUMA 560 against SymPyBotics';
- evaluation per state: dhdyn NumPy, dhdyn compiled (``dhdyn.compile(robot,
  functions=("regressor",))``) and Pinocchio's ``computeJointTorqueRegressor`` on dhdyn's URDF
  export, one state per call and a batch, timed round-robin as ``benchmarks/run.py`` does. Before
  timing, Pinocchio's Y times its own parameters is checked against dhdyn's inverse dynamics and
  dhdyn's compiled Y against its NumPy Y.
- the base parameters (``robot.base_parameters()``): count and time.

Writes its section of ``RESULTS.md`` in ``--out`` (between the markers below; ``run.py`` keeps it).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as bench  # noqa: E402 - the shared timing helpers of benchmarks/run.py

import dhdyn  # noqa: E402
from dhdyn.codegen import collect  # noqa: E402
from dhdyn.dynamics.regressor import symbolic_regressor  # noqa: E402

BEGIN, END = "<!-- section:regressor -->", "<!-- /section:regressor -->"
SYMPYBOTICS_PUMA_REGRESSOR = (996, 530)
"""Multiplications and additions of SymPyBotics' generated PUMA 560 regressor (its README)."""
DERIVE_TARGET_S = 10.0
WPI_DERIVE_S = 12 * 60
"""The WPI dVRK identification package derives its PSM model in about 12 minutes (RA-L 2019)."""
N_BATCH = 2000
"""States per batch: a batch of Y is 6 x 60 doubles per state for the PUMA (2.9 kB); at 10000
states the 29 MB output makes the timing one of page faults, not of the regressor."""


def derive_models() -> list[str]:
    shipped = dhdyn.shipped_models()
    return [n for n in ("dvrk-psm", "puma560", "davinci-xi") if n in shipped]


def derivation_times(name: str) -> dict[str, float]:
    robot = dhdyn.load(name)
    out = {}
    for constants in ("symbolic", "numeric"):
        t0 = time.perf_counter()
        symbolic_regressor(robot.model, constants=constants)
        out[constants] = time.perf_counter() - t0
    return out


def codegen_count(name: str, constants: str):
    robot = dhdyn.load(name)
    t0 = time.perf_counter()
    cm = collect(robot, constants=constants, functions=("regressor",))
    return cm.functions["regressor"].count, time.perf_counter() - t0


def evaluation(name: str, repeats: int, n_batch: int, target_s: float, rng):
    """Rows (peer, single s/state, batch s/state, note) for one robot."""
    import pinocchio as pin

    from dhdyn.io.urdf_write import urdf_from_robot

    robot = dhdyn.load(name)
    p = len(robot.parameters)
    rows, notes = {}, []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as cache:  # a cold build: derivation, CSE and C compiler
        fast = dhdyn.compile(robot, functions=("regressor",), cache=cache)
    notes.append(
        f"dhdyn.compile(robot, functions=('regressor',)) took {time.perf_counter() - t0:.1f} s "
        "(derivation, CSE and C build, empty cache)"
    )
    Q = rng.uniform(-1.5, 1.5, (n_batch, robot.dof))
    QD = rng.uniform(-1.5, 1.5, (n_batch, robot.dof))
    QDD = rng.uniform(-1.5, 1.5, (n_batch, robot.dof))
    q, qd, qdd = Q[0], QD[0], QDD[0]
    Y = robot.regressor(Q[:3], QD[:3], QDD[:3])
    assert np.allclose(fast.regressor(Q[:3], QD[:3], QDD[:3]), Y, rtol=1e-9, atol=1e-9)
    peers_single = {
        "dhdyn NumPy": lambda: robot.regressor(q, qd, qdd),
        "dhdyn compiled": lambda: fast.regressor(q, qd, qdd),
    }
    peers_batch = {
        "dhdyn NumPy": lambda: robot.regressor(Q, QD, QDD),
        "dhdyn compiled": lambda: fast.regressor(Q, QD, QDD),
    }
    with tempfile.TemporaryDirectory() as tmp:
        doc = urdf_from_robot(robot)
        path = str(Path(tmp) / f"{name}.urdf")
        doc.write(path)
        P = bench.projection(robot, doc)
        if P.identity:
            model = pin.buildModelFromUrdf(path)
            model.gravity.linear = np.asarray(robot.gravity)
            data = model.createData()
            params = np.concatenate(
                [
                    np.asarray(model.inertias[k].toDynamicParameters())
                    for k in range(1, model.njoints)
                ]
            )
            for k in range(3):
                Yp = pin.computeJointTorqueRegressor(model, data, Q[k], QD[k], QDD[k])
                tau = robot.inverse_dynamics(Q[k], QD[k], QDD[k])
                assert np.allclose(Yp @ params, tau, rtol=1e-9, atol=1e-9), "Pinocchio disagrees"
            n_pin = min(n_batch, 2000)

            def pin_loop():
                for k in range(n_pin):
                    pin.computeJointTorqueRegressor(model, data, Q[k], QD[k], QDD[k])

            peers_single["Pinocchio"] = lambda: pin.computeJointTorqueRegressor(
                model, data, q, qd, qdd
            )
            peers_batch["Pinocchio"] = pin_loop
            notes.append(
                f"Pinocchio: computeJointTorqueRegressor on the URDF export (Y_pin @ its own "
                f"parameters checked against dhdyn's inverse dynamics), Python loop over the first "
                f"{n_pin} states for the batch"
            )
        else:
            notes.append(
                "Pinocchio: not timed (its regressor refuses mimic joints; the 5-row chain has "
                "another parameter set)"
            )
    single = bench.interleaved(peers_single, repeats, target_s)
    batch = bench.interleaved(peers_batch, repeats, target_s)
    for peer in peers_single:
        per_state = n_pin if peer == "Pinocchio" else n_batch
        rows[peer] = (single[peer], batch[peer] / per_state)
    return rows, notes, p


def base_timing(name: str):
    robot = dhdyn.load(name)
    t0 = time.perf_counter()
    base = robot.base_parameters()
    numeric = time.perf_counter() - t0
    t0 = time.perf_counter()
    base.expressions  # noqa: B018 - timed
    return base.count, len(robot.parameters), numeric, time.perf_counter() - t0


def section(info, derive, counts, evals, bases, repeats, n_batch, quick) -> str:
    t = bench._fmt_time
    lines = [
        BEGIN,
        "## Regressor and base parameters",
        "",
        "Generated by `python benchmarks/regressor.py"
        + (" --quick" if quick else "")
        + f" --repeats {repeats}` (one run). Do not edit; rerun it.",
        "",
        f"- code: {info['source']}",
        f"- machine: {info['cpu']}, {info['cores']} cores; date: {info['date']}",
        f"- versions: {info['versions']}; OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')} (on a shared, loaded machine "
        "OpenBLAS's threads make small QR and least-squares calls 100x slower: set it to 1)",
        "",
        "### Time to derive the regressor Y(q, qd, qdd)",
        "",
        "| robot | symbolic Y, constants symbolic | constants numeric | generated code "
        "(derivation + CSE, numeric) |",
        "|---|---|---|---|",
    ]
    for name, times in derive.items():
        cg = counts.get((name, "numeric"))
        lines.append(
            f"| {name} | {times['symbolic']:.2f} s | {times['numeric']:.2f} s | "
            + (f"{cg[1]:.1f} s" if cg else "-")
            + " |"
        )
    if "dvrk-psm" not in derive:
        lines += ["", "dvrk-psm is not shipped yet: the PUMA 560 and the da Vinci Xi stand in."]
    worst = max(t["symbolic"] for t in derive.values())
    lines += [
        "",
        f"Target < {DERIVE_TARGET_S:g} s: slowest here {worst:.2f} s "
        f"({'met' if worst < DERIVE_TARGET_S else 'missed'}); the WPI dVRK package takes about "
        f"{WPI_DERIVE_S // 60} minutes for the PSM.",
        "",
        "### Operation count of the generated regressor",
        "",
        "| robot | constants | multiplications | additions | trig | total |",
        "|---|---|---|---|---|---|",
    ]
    for (name, constants), (c, _) in counts.items():
        lines.append(
            f"| {name} | {constants} | {c.mults + c.divs} | {c.adds} | {c.trig} | {c.total} |"
        )
    lines += [
        f"| PUMA 560, SymPyBotics | published figure, not rerun | "
        f"{SYMPYBOTICS_PUMA_REGRESSOR[0]} | {SYMPYBOTICS_PUMA_REGRESSOR[1]} | - | "
        f"{sum(SYMPYBOTICS_PUMA_REGRESSOR)} |",
        "",
        "Counted by dhdyn.codegen (multiplications = mults + divs). Gravity is a parameter of the "
        "generated code; 'numeric': the DH constants' values folded in.",
        "",
        f"### Evaluation, per state (batch of {n_batch})",
        "",
    ]
    for name, (rows, notes, p) in evals.items():
        lines += [f"**{name}** (Y of shape ({dhdyn.load(name).dof}, {p}))", ""]
        lines += [f"- {n}" for n in notes]
        lines += ["", "| peer | one state per call | batch, per state |", "|---|---|---|"]
        pin = rows.get("Pinocchio")
        for peer, (single, batch) in rows.items():
            r1 = f" ({single / pin[0]:.2f}x)" if pin else ""
            r2 = f" ({batch / pin[1]:.2f}x)" if pin else ""
            lines.append(f"| {peer} | {t(single)}{r1} | {t(batch)}{r2} |")
        lines += ["", "In parentheses: time / Pinocchio's in the same run.", ""]
    lines += [
        "### Base parameters (`robot.base_parameters()`)",
        "",
        "| robot | standard | base | numeric (QR over random states) | readable expressions |",
        "|---|---|---|---|---|",
    ]
    for name, (count, p, numeric, exprs) in bases.items():
        lines.append(f"| {name} | {p} | {count} | {numeric:.2f} s | {exprs:.2f} s |")
    lines += ["", END]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark dhdyn's regressor.")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    parser.add_argument("--repeats", type=int, default=None, help="repeats (default 7, quick 1)")
    parser.add_argument("--out", default=str(Path(__file__).parent), help="folder of RESULTS.md")
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 7)
    n_batch = 50 if args.quick else N_BATCH
    target_s = 0.002 if args.quick else 0.05
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20231506)
    models = ["planar-2r"] if args.quick else derive_models()
    derive = {name: derivation_times(name) for name in models}
    count_models = ["planar-2r"] if args.quick else ["puma560"]
    counts = {
        (name, constants): codegen_count(name, constants)
        for name in count_models
        for constants in ("numeric", "symbolic")
    }
    eval_models = ["planar-2r"] if args.quick else ["puma560"]
    evals = {name: evaluation(name, repeats, n_batch, target_s, rng) for name in eval_models}
    base_models = ["planar-2r"] if args.quick else [*derive_models(), "puma560"]
    bases = {name: base_timing(name) for name in dict.fromkeys(base_models)}
    text = section(bench.machine(), derive, counts, evals, bases, repeats, n_batch, args.quick)
    bench.write_section(out, BEGIN, END, text)
    print(f"wrote the regressor section of {out / 'RESULTS.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
