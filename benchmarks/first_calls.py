"""Fast from the first call: a fresh process, an empty cache, plain robot methods (issue 21).

    python benchmarks/first_calls.py [--out benchmarks/] [--steady 2000]

Each peer runs in a process of its own, started fresh: dhdyn with an empty compiled cache and
a C compiler on the PATH, dhdyn with no compiler on the PATH (and ``CC`` unset), the Robotics
Toolbox's ``Puma560()`` (``rne``, ``inertia``, ``accel``) and Pinocchio on dhdyn's URDF export of
puma560 (``rnea``, ``crba``, ``aba``). Each process imports its library and loads the robot
(``setup``), then calls inverse dynamics, the mass matrix and forward dynamics of one state in
turn, timing every call: the first call, the median of the first 100, the longest call of the
whole run, and for dhdyn the time from the start of the process until its background build
gave the straight-line Python and the compiled build (``robot.backend``). Once dhdyn's build has
settled (or at once for the peers), ``--steady`` calls of each give the steady median. One run;
the peers one after the other. Writes the section "Fresh process, empty cache" of
``SINGLE_CALL.md`` in ``--out`` (the other sections stay).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, statistics, sys, time
start = time.perf_counter()
mode, steady = sys.argv[1], int(sys.argv[2])
import numpy as np
rng = np.random.default_rng(0)
q, qd, qdd = (rng.uniform(-1, 1, 6) for _ in range(3))
settled = lambda: True
state = lambda: ""
if mode.startswith("dhdyn"):
    import dhdyn
    robot = dhdyn.load("puma560")
    calls = {"inverse_dynamics": lambda: robot.inverse_dynamics(q, qd, qdd),
             "mass_matrix": lambda: robot.mass_matrix(q),
             "forward_dynamics": lambda: robot.forward_dynamics(q, qd, qdd)}
    settled = lambda: not robot.backend.pending
    state = lambda: robot.backend.name
elif mode == "rtb":
    import warnings
    warnings.filterwarnings("ignore")
    import roboticstoolbox as rtb
    puma = rtb.models.DH.Puma560()
    calls = {"inverse_dynamics": lambda: puma.rne(q, qd, qdd),
             "mass_matrix": lambda: puma.inertia(q),
             "forward_dynamics": lambda: puma.accel(q, qd, qdd)}
else:
    import pinocchio as pin
    model = pin.buildModelFromUrdf(sys.argv[3])
    data = model.createData()
    calls = {"inverse_dynamics": lambda: pin.rnea(model, data, q, qd, qdd),
             "mass_matrix": lambda: pin.crba(model, data, q),
             "forward_dynamics": lambda: pin.aba(model, data, q, qd, qdd)}
setup = time.perf_counter() - start
times = {name: [] for name in calls}
longest = {name: 0.0 for name in calls}
reached = {}
clock = time.perf_counter
while True:
    for name, fn in calls.items():
        t = clock(); fn(); dt = clock() - t
        if len(times[name]) < 100:
            times[name].append(dt)
        longest[name] = max(longest[name], dt)
    now = state()
    if now and now not in reached:
        reached[now] = clock() - start
    done = all(len(t) >= 100 for t in times.values())
    if done and settled():
        break
    if clock() - start > 900:
        break
    if not done or not settled():
        time.sleep(0)  # let a background thread take the interpreter
steady_median = {}
for name, fn in calls.items():
    runs = []
    for _ in range(steady):
        t = clock(); fn(); runs.append(clock() - t)
    steady_median[name] = statistics.median(runs)
print(json.dumps({
    "setup": setup, "first": {n: t[0] for n, t in times.items()},
    "first100": {n: statistics.median(t) for n, t in times.items()},
    "longest": longest, "steady": steady_median, "reached": reached,
    "final": state(),
}))
"""

PEERS = {
    "dhdyn, C compiler on the PATH": "dhdyn",
    "dhdyn, no C compiler": "dhdyn-nocc",
    "Robotics Toolbox Puma560 (rne, inertia, accel)": "rtb",
    "Pinocchio (rnea, crba, aba)": "pinocchio",
}
METHODS = ("inverse_dynamics", "mass_matrix", "forward_dynamics")


def _run(mode: str, steady: int, urdf: Path, scratch: Path) -> dict:
    env = dict(os.environ)
    env["DHDYN_BACKEND"] = "auto"
    env["DHDYN_CACHE_DIR"] = str(scratch / f"cache-{mode}")  # empty: a fresh machine
    if mode == "dhdyn-nocc":
        empty = scratch / "empty-path"
        empty.mkdir(exist_ok=True)
        env["PATH"] = str(empty)
        env.pop("CC", None)
    out = subprocess.run([sys.executable, "-c", CHILD, mode, str(steady), str(urdf)],
                         capture_output=True, text=True, env=env, timeout=1800)  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"{mode} failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).parent))
    parser.add_argument("--steady", type=int, default=2000)
    args = parser.parse_args(argv)
    import dhdyn
    from dhdyn.io.urdf_write import urdf_from_robot

    results = {}
    with tempfile.TemporaryDirectory(prefix="dhdyn-first-calls-") as scratch:
        scratch = Path(scratch)
        urdf = scratch / "puma560.urdf"
        urdf_from_robot(dhdyn.load("puma560")).write(str(urdf))
        for label, mode in PEERS.items():
            results[label] = _run(mode, args.steady, urdf, scratch)
            print(label, json.dumps(results[label]), flush=True)
    rne = results["Robotics Toolbox Puma560 (rne, inertia, accel)"]["steady"]["inverse_dynamics"]
    lines = [
        "## Fresh process, empty cache",
        "",
        f"`python benchmarks/first_calls.py`, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores (shared, loaded: compare within a run); one run, each peer in a "
        "fresh process, the dhdyn ones with an empty compiled cache. Per call of one puma560 "
        "state: first call, median of the first 100, longest call of the run (ms or us as "
        f"marked), and the steady median of {args.steady} calls once dhdyn's background build "
        "has settled. Setup is the import and the load (s); 'fast path at' is when the "
        "straight-line Python / the compiled build took over (s from the process start).",
        "",
        "| peer | method | setup (s) | first (ms) | first 100 (us) | longest (ms) | steady (us) "
        "| steady vs rne | fast path at (s) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for label, r in results.items():
        reached = ", ".join(f"{k} {v:.1f}" for k, v in r["reached"].items() if k != "numpy")
        for k, m in enumerate(METHODS):
            lines.append(
                f"| {label if k == 0 else ''} | {m} | {r['setup'] if k == 0 else 0:.2f} | "
                f"{r['first'][m] * 1e3:.2f} | {r['first100'][m] * 1e6:.1f} | "
                f"{r['longest'][m] * 1e3:.2f} | {r['steady'][m] * 1e6:.2f} | "
                f"{r['steady'][m] / rne:.2f}x | {reached if k == 0 else ''} |"
            )
    with_cc = results["dhdyn, C compiler on the PATH"]
    no_cc = results["dhdyn, no C compiler"]
    worst = max(max(r["longest"].values()) for r in (with_cc, no_cc))
    lines += [
        "",
        "Targets (issue 21): steady inverse dynamics at or below rne with a compiler: "
        f"{with_cc['steady']['inverse_dynamics'] / rne:.2f}x "
        f"({'met' if with_cc['steady']['inverse_dynamics'] <= rne else 'MISSED'}); "
        f"within 3x of rne without one: {no_cc['steady']['inverse_dynamics'] / rne:.2f}x "
        f"({'met' if no_cc['steady']['inverse_dynamics'] <= 3 * rne else 'MISSED'}); "
        f"no call over 0.5 s: longest {worst:.2f} s "
        f"({'met' if worst <= 0.5 else 'MISSED'}, the first call included).",
    ]
    section = "\n".join(lines) + "\n"
    path = Path(args.out, "SINGLE_CALL.md")
    text = path.read_text() if path.exists() else ""
    start = text.find("## Fresh process, empty cache")
    if start >= 0:
        end = text.find("\n## ", start + 1)
        text = text[:start] + section + (text[end + 1 :] if end >= 0 else "")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)
    print(section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
