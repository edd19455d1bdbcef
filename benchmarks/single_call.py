"""One state through the plain robot methods: dhdyn's default path vs the Robotics Toolbox's rne.

    python benchmarks/single_call.py [--repeats N] [--out benchmarks/]

The target (documentation issue): ``robot.inverse_dynamics`` for one puma560 state, from a warm
process with a plain ``dhdyn.load``, no slower than the Robotics Toolbox's C ``rne``. "Warm"
means the model was compiled once before (in any process): plain robots then use the cached
build by themselves. Measured in one process, the peers in alternation, medians of the repeats;
the toolbox's PUMA is ``rtb.models.DH.Puma560()`` as shipped (with its motors), whose ``rne``
runs its C extension. The NumPy path (``DHDYN_BACKEND=numpy``, or no build yet) is shown too.
Writes the first section of ``SINGLE_CALL.md`` in ``--out`` (the others stay).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def _per_call(fn, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", default=str(Path(__file__).parent))
    args = parser.parse_args(argv)

    os.environ["DHDYN_BACKEND"] = "auto"
    import roboticstoolbox as rtb

    import dhdyn

    dhdyn.compile(dhdyn.load("puma560"))  # the warm cache: a no-op when it is built already
    robot = dhdyn.load("puma560")  # a plain load, as a user writes it
    numpy_robot = dhdyn.load("puma560")
    numpy_robot.__dict__["_fast"] = None  # what DHDYN_BACKEND=numpy gives
    puma = rtb.models.DH.Puma560()
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-1, 1, 6) for _ in range(3))
    robot.inverse_dynamics(q, qd, qdd)
    assert robot._fast is not None, "the compiled build was not picked up"

    peers = {
        "dhdyn robot.inverse_dynamics (default, cached build)": (
            lambda: robot.inverse_dynamics(q, qd, qdd),
            20_000,
        ),
        "Robotics Toolbox Puma560().rne (C)": (lambda: puma.rne(q, qd, qdd), 2_000),
        "dhdyn robot.inverse_dynamics (NumPy path)": (
            lambda: numpy_robot.inverse_dynamics(q, qd, qdd),
            200,
        ),
    }
    times = {name: [] for name in peers}
    names = list(peers)
    for r in range(args.repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            fn, calls = peers[name]
            times[name].append(_per_call(fn, calls))
    medians = {name: statistics.median(t) for name, t in times.items()}
    rne = medians["Robotics Toolbox Puma560().rne (C)"]
    lines = [
        "# Single calls: puma560 inverse dynamics, one state",
        "",
        f"`python benchmarks/single_call.py`, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, {args.repeats} repeats in alternation; median per call.",
        "",
        "| path | per call (us) | vs rtb rne |",
        "| --- | ---: | ---: |",
    ]
    for name, t in medians.items():
        lines.append(f"| {name} | {t * 1e6:.2f} | {t / rne:.3f}x |")
    target = medians["dhdyn robot.inverse_dynamics (default, cached build)"] <= rne
    lines += [
        "",
        f"Target (no slower than rtb's rne from a warm process): {'met' if target else 'MISSED'}.",
    ]
    text = "\n".join(lines) + "\n"
    path = Path(args.out, "SINGLE_CALL.md")
    kept = ""  # the sections other scripts write (simulate_cli.py's) stay
    if path.exists():
        old = path.read_text()
        cut = old.find("\n## ")
        kept = old[cut:] if cut >= 0 else ""
    path.write_text(text + kept)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
