"""``dhdyn simulate`` on a stiff run: the PUMA 560 under PD gains of 1e6 (issue 23, item 4).

    python benchmarks/simulate_stiff.py [--out benchmarks/]

Runs ``python -m dhdyn simulate puma560 --controller pd --kp 1e6 --kd 2e4 --t-final 2
--no-animation`` once with the default integrator (``auto``: RK45, handing over to Radau when
its steps shrink far below the sampling interval) and writes ``SIMULATE_STIFF.md`` in
``--out``: the status, the integrator that ran, the dynamics evaluations, the integration's
wall time from the summary, and the whole command's wall and CPU time (Python start, the
compiled build or its cache, plots). No target: before, the same command stopped at t = 1.5 s
(RK45 out of steps, then LSODA out of steps too).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate_cli import timed_run  # noqa: E402  (the one timed run of a dhdyn command)

ROOT = Path(__file__).resolve().parents[1]
COMMAND = [
    "-m", "dhdyn", "simulate", "puma560", "--controller", "pd", "--kp", "1e6", "--kd", "2e4",
    "--t-final", "2", "--no-animation",
]  # fmt: skip
ROWS = {
    "status": r"^status\s+(\S+)",
    "samples": r"^samples\s+(\d+)",
    "integrator": r"^integrator\s+(\S+)",
    "backend": r"^backend\s+(\S+)",
    "dynamics evaluations": r"^dynamics evaluations\s+(\d+)",
    "integration wall time (s)": r"^simulation wall time \(s\)\s+([0-9.]+)",
    "max tracking error": r"^max tracking error\s+(\S+)",
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = parser.parse_args()
    proc, wall, cpu = timed_run(COMMAND, ROOT / "src")
    values = {}
    for name, pattern in ROWS.items():
        m = re.search(pattern, proc.stdout, re.M)
        values[name] = m.group(1) if m else "?"
    note = next((x for x in proc.stdout.splitlines() if x.startswith("auto:")), "")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = [
        "# dhdyn simulate on a stiff run (PUMA 560, PD gains 1e6)",
        "",
        f"`python {' '.join(COMMAND)}`, written by `benchmarks/simulate_stiff.py`.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average {load:.1f} at the start; Python {platform.python_version()}.",
        "",
        "| quantity | value |",
        "| --- | --- |",
        *(f"| {k} | {v} |" for k, v in values.items()),
        f"| whole command, wall (s) | {wall:.1f} |",
        f"| whole command, CPU (s) | {cpu:.1f} |",
        "",
        note,
        "",
        "Before (issue 23): `auto` ran out of steps and its handover to LSODA stopped too, at",
        "t = 1.5 s; `--method Radau` got through in 8.1 s. On a loaded machine the wall times",
        "are the CPU time stretched by the load; the CPU time is what the run costs.",
        "",
    ]
    path = args.out / "SIMULATE_STIFF.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    print(path.read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
