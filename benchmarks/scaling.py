"""How the symbolic model, code generation and compiled code scale with the joints.

    python benchmarks/scaling.py [--joints 3 6 12 24 48] [--budget 600] [--out benchmarks/]
    python benchmarks/scaling.py --only counts    # only the puma560 operation counts
    python benchmarks/scaling.py --only batches   # only the batch table and its targets
    python benchmarks/scaling.py --only build --joints 24 48   # code generation and the C build

For seeded random-geometry chains (:mod:`chains`: nothing folds) of each size, in one process:
the time of the complete symbolic model (``robot.symbolic(constants="numeric")``: tau, B, C,
phi, g, each in its CSE'd form, :class:`dhdyn.dynamics.straightline.SharedMatrix`), of C code
generation (``dhdyn.codegen.generate(robot, "c", constants="numeric")``)
and of the first ``dhdyn.compile`` (generation and C build, empty cache); the operation counts
of the generated tau, B, C and forward dynamics (B, the bias and the Cholesky solve of the C
template); the compiled single-state inverse dynamics and mass matrix against Pinocchio's
``rnea`` and ``crba`` on the chain's URDF export (checked to agree first). Then batches: the
compiled inverse dynamics per state (``DHDYN_THREADS`` 1 and 2) against ``pin.rneaInParallel``
(2 threads) for puma560 and panda. A size whose earlier steps passed ``--budget`` seconds is
skipped and says so.

Writes ``SCALING.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import timeit
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from chains import random_chain  # noqa: E402

import dhdyn  # noqa: E402
from dhdyn.codegen import common, generate, sympy_path  # noqa: E402
from dhdyn.io.urdf_write import urdf_from_robot  # noqa: E402

CHECK_RTOL = 1e-9


def cholesky_ops(n: int) -> int:
    """Adds, mults, divs and square roots of the C template's Cholesky and two solves."""
    ops = 0
    for j in range(n):
        ops += 2 * j + 1  # d -= L L over k < j; sqrt
        ops += (n - j - 1) * (2 * j + 1)  # s -= ... over k < j; / d
    ops += 2 * (n * n) + n  # tau - bias, two triangular solves
    return ops


def per_call(fn, repeats: int = 5, target_s: float = 0.2) -> float:
    """Median seconds per call over ``repeats`` timings of about ``target_s`` each."""
    number = 1
    while timeit.timeit(fn, number=number) < target_s / 10:
        number *= 4
    return statistics.median(timeit.timeit(fn, number=number) / number for _ in range(repeats))


def pinocchio_model(robot, folder: Path):
    import pinocchio as pin

    doc = urdf_from_robot(robot)
    path = folder / f"{robot.name}.urdf"
    doc.write(str(path))
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.asarray(robot.gravity)
    return pin, model, model.createData()


def chain_row(n: int, folder: Path) -> dict:
    row = {"n": n}
    robot = random_chain(n, seed=n, folder=folder)
    t0 = time.perf_counter()
    sym = robot.symbolic(constants="numeric")
    for name in ("tau", "B", "C", "phi", "g"):  # each program is recorded on first use
        getattr(sym, name)
    row["symbolic_s"] = time.perf_counter() - t0
    common.forget_derivations()
    t0 = time.perf_counter()
    generate(robot, "c", constants="numeric")
    row["codegen_s"] = time.perf_counter() - t0
    cmodel = common.collect(robot, constants="numeric")
    counts = {k: f.count.total for k, f in cmodel.functions.items()}
    row["ops"] = {
        "tau": counts["inverse_dynamics"],
        "B": counts["mass_matrix"],
        "C": counts["coriolis_matrix"],
        "FD": counts["mass_matrix"] + counts["inverse_dynamics"] + cholesky_ops(n),
    }
    common.forget_derivations()
    t0 = time.perf_counter()
    fast = dhdyn.compile(robot, cache=folder / "cache")
    row["compile_s"] = time.perf_counter() - t0
    pin, model, data = pinocchio_model(robot, folder)
    rng = np.random.default_rng(n)
    q, qd, qdd = (rng.uniform(-1, 1, n) for _ in range(3))
    tau_pin = pin.rnea(model, data, q, qd, qdd)
    M_pin = pin.crba(model, data, q)
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    np.testing.assert_allclose(
        fast.inverse_dynamics(q, qd, qdd), tau_pin, rtol=CHECK_RTOL, atol=1e-9
    )
    np.testing.assert_allclose(fast.mass_matrix(q), M_pin, rtol=CHECK_RTOL, atol=1e-9)
    row["id_us"] = 1e6 * per_call(lambda: fast.inverse_dynamics(q, qd, qdd))
    row["rnea_us"] = 1e6 * per_call(lambda: pin.rnea(model, data, q, qd, qdd))
    row["M_us"] = 1e6 * per_call(lambda: fast.mass_matrix(q))
    row["crba_us"] = 1e6 * per_call(lambda: pin.crba(model, data, q))
    return row


def batch_row(name: str, folder: Path, n_states: int = 10_000, threads: int = 2) -> dict:
    """Per-state time of the compiled batch ID with 1 and ``threads`` threads
    (``DHDYN_THREADS``) and of ``pin.rneaInParallel`` with ``threads``, timed in turns."""
    robot = dhdyn.load(name)
    fast = dhdyn.compile(robot, cache=folder / "cache")
    pin, model, _ = pinocchio_model(robot, folder)
    rng = np.random.default_rng(1)
    Q, QD, QDD = (rng.uniform(-1, 1, (n_states, robot.dof)) for _ in range(3))
    pool = pin.ModelPool(model, threads)
    QT, QDT, QDDT = (np.asfortranarray(a.T) for a in (Q, QD, QDD))
    ref = pin.rneaInParallel(threads, pool, QT, QDT, QDDT).T
    np.testing.assert_allclose(fast.inverse_dynamics(Q, QD, QDD), ref, rtol=1e-8, atol=1e-8)
    saved = os.environ.get("DHDYN_THREADS")

    def ours(k):
        def call():
            os.environ["DHDYN_THREADS"] = str(k)
            fast.inverse_dynamics(Q, QD, QDD)

        return call

    calls = {
        "ours1_us": ours(1),
        "ours_us": ours(threads),
        "pin_us": lambda: pin.rneaInParallel(threads, pool, QT, QDT, QDDT),
    }
    times: dict[str, list[float]] = {k: [] for k in calls}
    try:
        for _ in range(7):  # in turns, so that a busy moment hits all three alike
            for key, fn in calls.items():
                times[key].append(per_call(fn, repeats=1, target_s=0.1))
    finally:
        if saved is None:
            os.environ.pop("DHDYN_THREADS", None)
        else:
            os.environ["DHDYN_THREADS"] = saved
    row = {k: 1e6 * statistics.median(v) / n_states for k, v in times.items()}
    return {"name": name, **row, "threads": threads}


def _commit() -> str:
    import subprocess

    try:
        run = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
        )
        return run.stdout.strip() or "?"
    except OSError:
        return "?"


def linearity(rows) -> str:
    """tau operations per joint, relative to the smallest chain's."""
    base = rows[0]["ops"]["tau"] / rows[0]["n"]
    return ", ".join(f"{r['n']}: {r['ops']['tau'] / r['n'] / base:.2f}x" for r in rows)


SYMPYBOTICS_PUMA_M = (407, 262)
"""Multiplications and additions of SymPyBotics' PUMA 560 mass matrix (symbolic inertials)."""


def puma_counts() -> dict:
    """Operation totals of the generated puma560 functions, numeric and symbolic constants:
    per state, and (symbolic) the derived constants' count, paid once per parameter set."""
    from dhdyn.codegen import operation_counts

    robot = dhdyn.load("puma560")
    out = {}
    for mode in ("numeric", "symbolic"):
        counts = operation_counts(robot, constants=mode)
        out[mode] = {k: (v["mults"] + v["divs"], v["adds"], v["total"]) for k, v in counts.items()}
        mb, ab, tb = out[mode]["mass_matrix"]
        mt, at, tt = out[mode]["inverse_dynamics"]
        chol = cholesky_ops(6)
        out[mode]["forward_dynamics"] = (None, None, tb + tt + chol)
        d = common.collect(robot, constants=mode).derived_count
        out[mode][common.DERIVED_ROW] = (d.mults + d.divs, d.adds, d.total)
    return out


def targets(rows, skipped, batches, puma) -> list[str]:
    """Issue 14's targets, met or missed, from this run."""
    lines = ["", "## Targets (issue 14)", ""]
    by_n = {r["n"]: r for r in rows}

    def met(ok):
        return "met" if ok else "MISSED"

    if 12 in by_n:
        r = by_n[12]
        total = r["symbolic_s"] + r["compile_s"]
        lines.append(
            f"- complete symbolic model + first compile, 12 joints, < 30 s: {total:.1f} s "
            f"({r['symbolic_s']:.1f} + {r['compile_s']:.1f}): {met(total < 30)}"
        )
    if 48 in by_n:
        r = by_n[48]
        total = r["symbolic_s"] + r["compile_s"]
        lines.append(f"- the same, 48 joints, < 300 s: {total:.0f} s: {met(total < 300)}")
    else:
        lines.append("- the same, 48 joints, < 300 s: not run (see the table): MISSED")
    if len(rows) >= 2:
        n = [r["n"] for r in rows]
        ops = [r["ops"]["tau"] for r in rows]
        slopes = [(ops[k + 1] - ops[k]) / (n[k + 1] - n[k]) for k in range(len(rows) - 1)]
        per = [o / m for o, m in zip(ops, n, strict=True)]
        strict = max(per) / min(per)
        # doubling the joints should at most double tau, within 1.2x
        doubling = [(ops[k + 1] / ops[k]) / (n[k + 1] / n[k]) for k in range(len(rows) - 1)]
        lines.append(
            "- tau operations within 1.2x of linear: going from n to the next size multiplies "
            "tau by the joints' ratio times "
            + ", ".join(f"{d:.2f}" for d in doubling)
            + f": {met(max(doubling) <= 1.2)}; each added joint costs "
            + ", ".join(f"{s:.0f}" for s in slopes)
            + f" operations (affine); per joint {min(per):.0f} to {max(per):.0f} ({strict:.2f}x "
            "between the smallest and the largest chain: the first links are cheaper, they "
            "start from a base at rest; the issue's own figures for 'linear' had 1.37x)"
        )
    slow_id = [r["n"] for r in rows if r["id_us"] >= r["rnea_us"]]
    slow_m = [r["n"] for r in rows if r["M_us"] >= r["crba_us"]]
    lines.append(
        f"- compiled ID faster than pin.rnea at every size: "
        f"{met(not slow_id)}{' (not at ' + str(slow_id) + ')' if slow_id else ''}"
    )
    lines.append(
        f"- compiled mass matrix faster than pin.crba at every size: "
        f"{met(not slow_m)}{' (not at ' + str(slow_m) + ' joints)' if slow_m else ''}"
    )
    lines += batch_targets(batches)
    lines += puma_lines(puma)
    return lines


def puma_lines(puma) -> list[str]:
    """The puma560 operation-count targets and table (the part ``--only counts`` rewrites)."""
    if not puma:
        return []

    def met(ok):
        return "met" if ok else "MISSED"

    num, sym = puma["numeric"], puma["symbolic"]
    lines = [
        f"- puma560 generated ID < 450 operations (numeric): {num['inverse_dynamics'][2]}: "
        f"{met(num['inverse_dynamics'][2] < 450)}",
        f"- puma560 generated ID < 700 operations (symbolic inertials, per state): "
        f"{sym['inverse_dynamics'][2]}: {met(sym['inverse_dynamics'][2] < 700)} (plus "
        f"{sym[common.DERIVED_ROW][2]} once per parameter set for the derived constants, "
        "shared by all functions; SymPyBotics: 845)",
    ]
    m, a = SYMPYBOTICS_PUMA_M
    lines += [
        "",
        f"puma560 operation counts per state, dhdyn at commit {_commit()}:",
        "",
        "| puma560 function | numeric mul / add / total | symbolic mul / add / total |",
        "|---|---|---|",
    ]

    def cell(v):
        return f"{v[2]}" if v[0] is None else f"{v[0]} / {v[1]} / {v[2]}"

    for key in ("inverse_dynamics", "mass_matrix", "coriolis_matrix", "forward_dynamics"):
        lines.append(f"| {key} | {cell(num[key])} | {cell(sym[key])} |")
    derived = common.DERIVED_ROW
    lines.append(f"| derived constants, {derived} | - | {cell(sym[derived])} |")
    lines.append(f"| SymPyBotics mass matrix (symbolic) | - | {m} / {a} / {m + a} |")
    lines.append(
        "\nforward_dynamics: B + the bias (ID at qdd = 0) + the Cholesky solve of the C "
        "template (sqrt and divisions counted once each). With symbolic constants whatever "
        "reads only the constants (m c, the inertia about each frame's origin, products of "
        "DH lengths) is a derived constant, computed by PREFIX_update_params once per "
        "parameter set and shared by every function; the function rows count per state."
    )
    return lines


WHY_MISSES = [
    "",
    "The chain rows above are from the commit named at the top; the batches and the puma560",
    "counts from the commits named with them.",
]


def rewrite_counts(path: Path, puma) -> str:
    """``path`` (a SCALING.md) with only the puma560 operation counts made again: from its
    first puma560 target line to the end (the count table and the closing notes)."""
    text = path.read_text()
    lines = text.splitlines()
    try:
        first = next(k for k, line in enumerate(lines) if line.startswith("- puma560 generated"))
    except StopIteration:
        raise SystemExit(f"{path} has no puma560 count lines; run the whole benchmark") from None
    return "\n".join(lines[:first] + puma_lines(puma) + WHY_MISSES) + "\n"


BATCH_HEADING = "## Batches of 10000 states, per state"
BATCH_TARGET = "- batched ID >= 5x faster per state than pin.rneaInParallel"


def batch_targets(batches) -> list[str]:
    """The batch target lines: dhdyn's default threads against Pinocchio's as many."""
    lines = []
    for b in batches:
        ratio = b["pin_us"] / b["ours_us"]
        lines.append(
            f"{BATCH_TARGET} ({b['name']}, both {b['threads']} threads): {ratio:.1f}x: "
            f"{'met' if ratio >= 5 else 'MISSED'}"
        )
    return lines


def batch_table(batches) -> list[str]:
    lines = [
        BATCH_HEADING,
        "",
        f"Timed in turns, median of 7; `DHDYN_THREADS` 1 and {batches[0]['threads']}; "
        "OPENBLAS_NUM_THREADS=1 recommended.",
        "",
        "| robot | compiled ID, 1 thread | compiled ID, 2 threads | pin.rneaInParallel | "
        "speed-up (1 / 2 threads) |",
        "|---|---|---|---|---|",
    ]
    for b in batches:
        one = b.get("ours1_us", float("nan"))
        lines.append(
            f"| {b['name']} | {one:.3f} us | {b['ours_us']:.3f} us | {b['pin_us']:.3f} us "
            f"({b['threads']} threads) | {b['pin_us'] / one:.2f}x / "
            f"{b['pin_us'] / b['ours_us']:.2f}x |"
        )
    return lines


def replace_batches(text: str, batches) -> str:
    """``text`` (a SCALING.md) with its batch table and batch target lines from ``batches``;
    the rest (the chains' rows, run earlier) kept as it was."""
    lines = text.splitlines()
    start = lines.index(BATCH_HEADING)
    end = next(k for k in range(start + 1, len(lines)) if lines[k].startswith("## "))
    lines[start:end] = [*batch_table(batches), ""]
    kept = [line for line in lines if not line.startswith(BATCH_TARGET)]
    at = next(
        (k for k, line in enumerate(kept) if line.startswith("- puma560 generated ID")),
        kept.index("## Targets (issue 14)") + 2,
    )
    kept[at:at] = batch_targets(batches)
    note = f"- batches rerun alone (`--only batches`) at commit {_commit()}"
    kept = [line for line in kept if not line.startswith("- batches rerun alone")]
    at = next(k for k, line in enumerate(kept) if line.startswith("- machine:"))
    kept.insert(at + 1, note)
    return "\n".join(kept) + "\n"


def report(rows, skipped, batches, machine: str, puma=None) -> str:
    lines = [
        "# dhdyn scaling with the joints",
        "",
        "Generated by `python benchmarks/scaling.py`. Do not edit; rerun it.",
        "",
        f"- code: dhdyn at commit {_commit()}",
        f"- machine: {machine}; times from one run (medians of 5 for per-call times)",
        "- chains: `benchmarks/chains.py`, random geometry and inertia, seed = joints, "
        "numeric constants",
        "- symbolic: `robot.symbolic(constants='numeric')` (tau, B, C, phi, g, CSE'd); codegen: "
        "`generate(robot, 'c', constants='numeric')`; compile: the first `dhdyn.compile` "
        "(generation + C build, empty cache)",
        "- FD operations: B + bias (the ID function) + the Cholesky factorisation and solves "
        "of the generated C",
        "",
        "| joints | symbolic s | codegen s | first compile s | tau ops | B ops | C ops | FD ops "
        "| ID us (vs pin.rnea) | M us (vs pin.crba) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        o = r["ops"]
        lines.append(
            f"| {r['n']} | {r['symbolic_s']:.1f} | {r['codegen_s']:.1f} | {r['compile_s']:.1f} "
            f"| {o['tau']} | {o['B']} | {o['C']} | {o['FD']} "
            f"| {r['id_us']:.2f} ({r['rnea_us']:.2f}, {r['id_us'] / r['rnea_us']:.2f}x) "
            f"| {r['M_us']:.2f} ({r['crba_us']:.2f}, {r['M_us'] / r['crba_us']:.2f}x) |"
        )
    for n, why in skipped:
        lines.append(f"| {n} | {why} | | | | | | | | |")
    if rows:
        lines += ["", f"tau operations per joint relative to {rows[0]['n']} joints: "
                  f"{linearity(rows)}."]  # fmt: skip
    if batches:
        lines += ["", *batch_table(batches)]
    lines += targets(rows, skipped, batches, puma)
    lines += WHY_MISSES
    return "\n".join(lines) + "\n"


SYMBOLIC_HEADING = "## Symbolic answers (issue 25)"

# Each step in a fresh process: (label, code); the code prints "WALL CPU" seconds of its step.
_STEP = """
import sys, time, tempfile
from pathlib import Path
sys.path.insert(0, {bench!r})
import dhdyn
from chains import random_chain
w0, c0 = time.perf_counter(), time.process_time()
{body}
print(time.perf_counter() - w0, time.process_time() - c0)
"""
SYMBOLIC_STEPS = (
    (
        "random 12-joint chain: `sym.B; sym.C; sym.g` (CSE'd, `SharedMatrix`)",
        "sym = random_chain(12, seed=12, folder=Path(tempfile.mkdtemp())).symbolic("
        "constants='numeric')\nsym.B; sym.C; sym.g",
    ),
    (
        "the same, expanded into sympy trees (`.expanded()`: the form before issue 25)",
        "sym = random_chain(12, seed=12, folder=Path(tempfile.mkdtemp())).symbolic("
        "constants='numeric')\nsym.B.expanded(); sym.C.expanded(); sym.g.expanded()",
    ),
    (
        "dvrk-psm: `sym.Y` (symbolic regressor)",
        "dhdyn.load('dvrk-psm').symbolic().Y",
    ),
    (
        "dvrk-psm: base parameters and their readable expressions",
        "dhdyn.load('dvrk-psm').base_parameters().expressions",
    ),
)
CLI_STEPS = (("`dhdyn derive puma560`", "puma560"), ("`dhdyn derive dvrk-psm`", "dvrk-psm"))


def symbolic_rows(timeout: float) -> list[tuple[str, str, str]]:
    """(step, wall, CPU) of each step of :data:`SYMBOLIC_STEPS` and :data:`CLI_STEPS`, each
    in a fresh process (end to end for the CLI: imports included); past ``timeout`` seconds
    a step is stopped and reported as such."""
    import resource
    import subprocess

    bench = str(Path(__file__).resolve().parent)
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    out = []
    for label, body in SYMBOLIC_STEPS:
        code = _STEP.format(bench=bench, body=body)
        try:
            done = subprocess.run(
                [sys.executable, "-c", code],
                capture_output=True,
                text=True,
                timeout=timeout,
                env=env,
                check=True,
            )
            wall, cpu = (float(v) for v in done.stdout.split()[-2:])
            out.append((label, f"{wall:.1f}", f"{cpu:.1f}"))
        except subprocess.TimeoutExpired:
            out.append((label, f"> {timeout:.0f} (stopped)", "-"))
        print(out[-1], flush=True)
    with tempfile.TemporaryDirectory(prefix="dhdyn-derive-") as tmp:
        for label, model in CLI_STEPS:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            try:
                subprocess.run(
                    [sys.executable, "-m", "dhdyn", "derive", model, "-o", tmp],
                    capture_output=True,
                    timeout=timeout,
                    env=env,
                    check=True,
                )
            except subprocess.TimeoutExpired:
                out.append((label, f"> {timeout:.0f} (stopped)", "-"))
                continue
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            out.append((label, f"{wall:.1f}", f"{cpu:.1f}"))
            print(out[-1], flush=True)
    return out


def symbolic_section(rows, load: str) -> str:
    lines = [
        SYMBOLIC_HEADING,
        "",
        f"`python benchmarks/scaling.py --only symbolic`, dhdyn at commit {_commit()}; each step "
        f"in a fresh process (the Python steps timed after the imports, the CLI end to end), one "
        f"run; load average at the start: {load}. CPU is the process's own time (on a loaded "
        "machine the wall time is mostly waiting for a core).",
        "",
        "| step | wall s | CPU s |",
        "|---|---|---|",
    ]
    lines += [f"| {label} | {wall} | {cpu} |" for label, wall, cpu in rows]
    return "\n".join(lines) + "\n"


BUILD_HEADING = "## Code generation and the first build (issue 25)"


def build_rows(joints) -> list[dict]:
    """For each chain size: the C generation (``generate(robot, 'c', constants='numeric')``,
    empty caches), with the stock sympy paths (:func:`dhdyn.codegen.sympy_path`) and with the
    light ones, and the build of its sources, whole (one compiler command, as before) and cut
    into one translation unit per core (:mod:`dhdyn.codegen.compiled_units`), one after the
    other in this process, each into an empty cache; wall and CPU seconds (the compiler's CPU
    is that of the child processes)."""
    import resource

    from sympy.core.cache import clear_cache

    from dhdyn.codegen import compiled, compiled_units

    def children() -> float:
        use = resource.getrusage(resource.RUSAGE_CHILDREN)
        return use.ru_utime + use.ru_stime

    def codegen(robot):
        common.forget_derivations()
        clear_cache()
        t0, c0 = time.perf_counter(), time.process_time()
        files = generate(robot, "c", constants="numeric")
        return files, (time.perf_counter() - t0, time.process_time() - c0)

    rows = []
    jobs = compiled_units.build_jobs()
    default_jobs = compiled_units.build_jobs
    with tempfile.TemporaryDirectory(prefix="dhdyn-build-") as tmp:
        folder = Path(tmp)
        for n in joints:
            row = {"n": n}
            with sympy_path():
                stock, row["codegen_sympy"] = codegen(random_chain(n, seed=n, folder=folder))
            robot = random_chain(n, seed=n, folder=folder)
            files, row["codegen"] = codegen(robot)
            assert files == stock, "the light paths changed the generated code"
            prefix = common.prefix_from_name(robot.name)
            row["c_mb"] = len(files[f"{prefix}.c"].encode()) / 1e6
            sources = compiled.Sources(prefix=prefix, header=f"{prefix}.h", files=files)
            for label, k in (("whole", 1), ("units", jobs)):
                compiled_units.build_jobs = lambda k=k: k
                try:
                    t0, c0 = time.perf_counter(), children()
                    compiled.compile_robot(robot, cache=folder / label, sources=sources)
                    row[label] = (time.perf_counter() - t0, children() - c0)
                finally:
                    compiled_units.build_jobs = default_jobs
            row["jobs"] = jobs
            rows.append(row)
            print(row, flush=True)
    return rows


def build_section(rows, load: str) -> str:
    def pair(v):
        return f"{v[0]:.1f} / {v[1]:.1f}"

    jobs = rows[0]["jobs"] if rows else 1
    lines = [
        BUILD_HEADING,
        "",
        f"`python benchmarks/scaling.py --only build --joints {' '.join(str(r['n']) for r in rows)}"
        f"`, dhdyn at commit {_commit()}, {os.cpu_count()} cores; load average at the start: "
        f"{load}. Wall / CPU seconds, one run. Code generation: `generate(robot, 'c', "
        "constants='numeric')` (CPU: this process), with sympy's own constructors and printer "
        "throughout (the code before; `dhdyn.codegen.sympy_path()`) and with the light paths "
        "(sums and products of temporaries made in canonical form directly, the last renaming "
        "and the C printer's signs without sympy's flatten), the same files. Build: the C "
        "sources to the loaded "
        "extension, whole (one compiler command, the build before issue 25's split) and in "
        f"{jobs} translation units compiled at once (`dhdyn.codegen.compiled_units`, sources "
        "over 400 kB; CPU: the compiler processes). First compile = code generation + build in "
        "units.",
        "",
        "| joints | C file MB | codegen, sympy s | codegen s | build whole s | build in units s "
        "| first compile s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        first = r["codegen"][0] + r["units"][0]
        lines.append(
            f"| {r['n']} | {r['c_mb']:.1f} | {pair(r['codegen_sympy'])} | {pair(r['codegen'])} | "
            f"{pair(r['whole'])} | "
            f"{pair(r['units'])} | {first:.1f} |"
        )
    for r in rows:
        if r["n"] == 48:
            first = r["codegen"][0] + r["units"][0]
            verdict = "met" if first < 60 else "not met"
            lines += [
                "",
                f"- 48 joints, code generation + first build < 60 s: {first:.1f} s: {verdict}",
            ]
    return "\n".join(lines) + "\n"


def replace_section(text: str, heading: str, section: str) -> str:
    """``text`` with the section under ``heading`` replaced by ``section`` (appended when
    missing)."""
    head, found, tail = text.partition(heading)
    if found:
        rest = tail.split("\n## ", 1)
        after = "\n## " + rest[1] if len(rest) > 1 else ""
        return head + section + after
    return text.rstrip("\n") + "\n\n" + section


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", type=int, nargs="+", default=[3, 6, 12, 24, 48])
    parser.add_argument("--budget", type=float, default=600.0)
    parser.add_argument("--batches", nargs="*", default=["puma560", "panda"])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument(
        "--from-log", type=Path, help="re-render the table from the rows a run printed"
    )
    parser.add_argument(
        "--only",
        choices=("counts", "batches", "symbolic", "build"),
        help="counts: redo only the puma560 operation counts of the existing SCALING.md "
        "(seconds; the timed rows stay those of the last full run); batches: time only the "
        "batches and replace their table and targets there; symbolic: time the symbolic "
        "answers (issue 25) and replace their section; build: time code generation and the C "
        "build, whole and in units, of the --joints chains and replace their section",
    )
    parser.add_argument(
        "--timeout", type=float, default=600.0, help="seconds per symbolic step (--only symbolic)"
    )
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.only == "counts":
        text = rewrite_counts(args.out / "SCALING.md", puma_counts())
        (args.out / "SCALING.md").write_text(text)
        print(text)
        return 0
    if args.only == "symbolic":
        load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
        section = symbolic_section(symbolic_rows(args.timeout), load)
        path = args.out / "SCALING.md"
        path.write_text(replace_section(path.read_text(), SYMBOLIC_HEADING, section))
        print(section)
        return 0
    if args.only == "build":
        load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
        section = build_section(build_rows(args.joints), load)
        path = args.out / "SCALING.md"
        path.write_text(replace_section(path.read_text(), BUILD_HEADING, section))
        print(section)
        return 0
    rows, skipped, batches = [], [], []
    machine = f"{os.cpu_count()} cores, {os.uname().sysname} {os.uname().release}"
    if args.from_log is not None:
        import ast

        for line in args.from_log.read_text().splitlines():
            if line.startswith("{"):
                item = ast.literal_eval(line)
                (batches if "name" in item else rows).append(item)
            elif line.startswith("skipped "):
                n, why = line[len("skipped ") :].split(": ", 1)
                skipped.append((int(n), why))
        text = report(rows, skipped, batches, machine, puma_counts())
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "SCALING.md").write_text(text)
        print(text)
        return 0
    with tempfile.TemporaryDirectory(prefix="dhdyn-scaling-") as tmp:
        folder = Path(tmp)
        for b in args.batches:
            batches.append(batch_row(b, folder))
            print(batches[-1], flush=True)
        if args.only == "batches":
            path = args.out / "SCALING.md"
            path.write_text(replace_batches(path.read_text(), batches))
            print("\n".join(batch_table(batches) + batch_targets(batches)))
            return 0
        for n in args.joints:
            if (
                rows
                and sum(rows[-1][k] for k in ("symbolic_s", "codegen_s", "compile_s"))
                * ((n / rows[-1]["n"]) ** 2)
                > args.budget
            ):
                skipped.append((n, f"skipped: the estimate exceeds --budget {args.budget:.0f} s"))
                print(f"skipped {n}: {skipped[-1][1]}", flush=True)
                continue
            rows.append(chain_row(n, folder))
            print(rows[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    text = report(rows, skipped, batches, machine, puma_counts())
    path = args.out / "SCALING.md"
    if path.is_file() and SYMBOLIC_HEADING in path.read_text():  # kept: rerun with --only symbolic
        kept = SYMBOLIC_HEADING + path.read_text().split(SYMBOLIC_HEADING)[1]
        text = replace_section(text, SYMBOLIC_HEADING, kept)
    path.write_text(text)
    print((args.out / "SCALING.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
