"""The NumPy path's timings for two source trees, measured interleaved in one session.

    python benchmarks/backward_pass.py --before /path/to/old/src --after src [--rounds 7]

Written for issue 19's "one backward pass" (the NumPy path moved from the centre-of-mass
Newton-Euler pass to the barycentric one the generated code runs): each round starts one
worker process per tree, in alternating order, and each worker times
``robot.numeric_dynamics`` (no argument checks, no compiled build) for puma560 and
davinci-xi: inverse dynamics, mass matrix and forward dynamics for one state per call and for
a batch of 10000 states (time per state), and the analytical derivatives of inverse dynamics
(``DynamicsDerivatives``) for one state and a batch of 1000. A worker first checks that its
inverse dynamics agree with the other tree's at seeded states (the printed maximum
difference). The table holds the median over the rounds of each worker's best of five.
A last process of the new tree times the two backward passes themselves (``newton_euler``,
the centre-of-mass form kept for the worked solution, and ``rnea``) on the same inputs,
alternated, on NumPy and on the dual numbers of the derivatives.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BEGIN, END = "<!-- section:backward-pass -->", "<!-- /section:backward-pass -->"
MODELS = ("puma560", "davinci-xi")
CASES = ("inverse dynamics", "mass matrix", "forward dynamics", "ID derivatives")


def _best(fn, calls: int, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def _model_times(name: str) -> dict:
    """Seconds per call (one state) and per state (batch) of each case for one model."""
    import numpy as np

    import dhdyn
    from dhdyn.dynamics.derivatives import DynamicsDerivatives

    robot = dhdyn.load(name)
    dyn = robot.numeric_dynamics
    der = DynamicsDerivatives(dyn)
    rng = np.random.default_rng(0)
    big = [rng.uniform(-1, 1, (10_000, robot.dof)) for _ in range(3)]
    one = [x[:1] for x in big]
    mid = [x[:1000] for x in big]
    calls = {
        "inverse dynamics": lambda s: dyn.inverse_dynamics(*s),
        "mass matrix": lambda s: dyn.mass_matrix(s[0]),
        "forward dynamics": lambda s: dyn.forward_dynamics(*s),
        "ID derivatives": lambda s: der.inverse_dynamics(*s),
    }
    row = {"check": dyn.inverse_dynamics(*[x[:5] for x in big]).tolist()}
    for case, fn in calls.items():
        batch = mid if case == "ID derivatives" else big
        row[f"{case}|single"] = _best(lambda fn=fn: fn(one), 40)
        row[f"{case}|batch"] = _best(lambda fn=fn, b=batch: fn(b), 1) / batch[0].shape[0]
    return row


def _worker() -> dict:
    return {name: _model_times(name) for name in MODELS}


def _pass_times(name: str) -> dict:
    """The two backward passes of one tree on the same inputs, alternated in one process:
    {case: (seconds of newton_euler, seconds of rnea)}, each the best of fifteen."""
    import numpy as np

    import dhdyn
    from dhdyn.dynamics.derivatives import DUAL, Dual, DynamicsDerivatives
    from dhdyn.dynamics.newton_euler import newton_euler, rnea
    from dhdyn.ops import NUMPY

    robot = dhdyn.load(name)
    dyn, model = robot.numeric_dynamics, robot.model
    coupling = DynamicsDerivatives(dyn).coupling
    cols = range(model.n_joints)
    out = {}
    for ops, sizes in ((NUMPY, (1, 10_000, 60_000)), (DUAL, (1, 1000))):
        for n in sizes:
            rng = np.random.default_rng(0)
            q, qd, qdd = (rng.uniform(-1, 1, (n, robot.dof)) for _ in range(3))
            if ops is NUMPY:
                rows = (dyn.coupling.values(q), dyn.coupling.rates(q, qd))
                rows += (dyn.coupling.accelerations(q, qd, qdd),)
                inputs = [[x[:, i] for i in cols] for x in rows]
            else:
                rows = coupling.joint_states(q, qd, qdd)[:3]
                inputs = [
                    [
                        Dual(x.value[:, i], None if x.tangent is None else x.tangent[:, :, i])
                        for i in cols
                    ]
                    for x in rows
                ]
            base = (np.zeros((n, 3)), np.zeros(3), -dyn.gravity, ops)
            passes = (
                lambda x=inputs, b=base: newton_euler(model, dyn.params, *x, *b),
                lambda x=inputs, b=base: rnea(model, dyn.bodies, *x, *b),
            )
            calls = 40 if n == 1 else 1
            best = [float("inf"), float("inf")]
            for _ in range(15):
                for k, fn in enumerate(passes):
                    best[k] = min(best[k], _best(fn, calls, repeats=1))
            kind = "NumPy" if ops is NUMPY else "dual numbers (2 dof tangents)"
            out[f"{kind}, N = {n}"] = best
    return out


def _run(src: str, mode: str = "--worker") -> dict:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src), DHDYN_BACKEND="numpy")
    done = subprocess.run(
        [sys.executable, __file__, mode], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout)


def _passes_table(passes: dict) -> list[str]:
    lines = [
        "| model | operands | newton_euler (centre of mass) | rnea (barycentric) | ratio |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    for name, cases in passes.items():
        for case, (com, bary) in cases.items():
            n = int(case.rsplit("= ", 1)[1])
            lines.append(
                f"| {name} | {case} | {_fmt(com / n)} | {_fmt(bary / n)} | {bary / com:.2f} |"
            )
    return lines


def _fmt(seconds: float) -> str:
    us = seconds * 1e6
    return f"{us:.1f} us" if us >= 10 else f"{us:.2f} us"


def _table(results: dict) -> list[str]:
    """Medians (and their ratio), the median of each round's after / before, the ratio of the
    fastest rounds: on a loaded machine the three disagree by as much as the load moves."""
    lines = [
        "| model | case | before (median) | after (median) | ratio of medians "
        "| median of round ratios | ratio of fastest |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name in MODELS:
        for case in CASES:
            for kind in ("single", "batch"):
                key = f"{case}|{kind}"
                runs = {label: [run[name][key] for run in rs] for label, rs in results.items()}
                med = {label: statistics.median(ts) for label, ts in runs.items()}
                paired = statistics.median(
                    a / b for a, b in zip(runs["after"], runs["before"], strict=True)
                )
                fastest = min(runs["after"]) / min(runs["before"])
                how = "one state per call" if kind == "single" else "batch, per state"
                lines.append(
                    f"| {name} | {case}, {how} | {_fmt(med['before'])} | {_fmt(med['after'])} "
                    f"| {med['after'] / med['before']:.2f} | {paired:.2f} | {fastest:.2f} |"
                )
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", help="the old tree's src folder")
    parser.add_argument("--after", default="src", help="the new tree's src folder")
    parser.add_argument("--before-name", help="what the old tree is (a commit), for the text")
    parser.add_argument("--after-name", help="what the new tree is (a commit), for the text")
    parser.add_argument("--rounds", type=int, default=11)
    parser.add_argument("--out", help="folder whose RESULTS.md gets the section (else: print)")
    parser.add_argument("--raw", help="a JSON file for every worker's times")
    parser.add_argument("--from-raw", help="take the workers' times from a --raw file")
    parser.add_argument("--passes-worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker()))
        return 0
    if args.passes_worker:
        print(json.dumps({name: _pass_times(name) for name in MODELS}))
        return 0
    if not args.before:
        parser.error("--before is required")
    trees = {"before": args.before, "after": args.after}
    if args.from_raw:
        results = json.loads(Path(args.from_raw).read_text(encoding="utf-8"))
    else:
        results = {label: [] for label in trees}
        for r in range(args.rounds):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for label in order:
                results[label].append(_run(trees[label]))
            print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    rounds = len(results["after"])
    passes = _run(args.after, "--passes-worker")
    import numpy as np

    checks = []
    for name in MODELS:
        a = np.array(results["before"][0][name]["check"])
        b = np.array(results["after"][0][name]["check"])
        checks.append(f"{name} {np.max(np.abs(a - b)):.1e}")
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import run as bench

    info = bench.machine()
    before = args.before_name or args.before
    after = args.after_name or args.after
    lines = [
        BEGIN,
        "## One backward pass: the NumPy path before and after (`benchmarks/backward_pass.py`)",
        "",
        f"`robot.numeric_dynamics` with the centre-of-mass backward pass (before: {before}) "
        f"and with the barycentric `rnea` the generated code runs (after: {after}), issue 19. "
        f"{rounds} rounds, each one worker process per tree in alternating order; per "
        "case the median over the rounds of each worker's best of five. Machine: "
        f"{info.get('cpu', '?')}, {info.get('cores', '?')} cores (shared), "
        f"{info.get('date', '?')}, load average {os.getloadavg()[0]:.1f} at the end. "
        "Largest |tau_before - tau_after| at five seeded states (N m): " + ", ".join(checks) + ".",
        "",
        *_table(results),
        "",
        "The two backward passes themselves, in one process of the new tree on the same "
        "inputs (the same forward recursion), alternated, best of fifteen; time per state:",
        "",
        *_passes_table(passes),
        "",
        END,
    ]
    text = "\n".join(lines) + "\n"
    if args.raw:
        Path(args.raw).write_text(json.dumps(results), encoding="utf-8")
    if args.out:
        bench.write_section(Path(args.out), BEGIN, END, text)
        print(f"wrote the backward-pass section of {Path(args.out) / 'RESULTS.md'}")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
