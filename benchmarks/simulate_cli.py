"""``dhdyn simulate`` end to end on the SCARA test robot, phase by phase.

    python benchmarks/simulate_cli.py [--repeats 3] [--src DIR ...] [--out benchmarks/]

Runs ``python -m dhdyn simulate tests/data/scara.toml --controller pd --reference sine
--t-final 3`` (default options otherwise: plots and the 40-frame GIF) ``--repeats`` times per
source tree, the trees in alternation, and reads the phases from the command's own progress
lines (``drawing plots ... done (2.6 s)``); the end-to-end time is the wall time of the whole
process, Python start and imports included. One run first builds (or finds cached) the compiled
dynamics, so the repeats time the cached case. ``--src`` names one or more ``src`` directories
to compare (default: this checkout's); the medians go into the section "dhdyn simulate end to
end (SCARA)" of ``SINGLE_CALL.md`` in ``--out``, replacing that section and nothing else.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMAND = [
    "-m", "dhdyn", "simulate", str(ROOT / "tests" / "data" / "scara.toml"),
    "--controller", "pd", "--reference", "sine", "--t-final", "3",
]  # fmt: skip
PHASES = {
    "integrating": re.compile(r"simulation wall time \(s\)\s+([0-9.]+)"),
    "plots": re.compile(r"drawing plots \.\.\. done \(([0-9.]+) s\)"),
    "animation": re.compile(r"animating \(\d+ frames\) \.\.\. done \(([0-9.]+) s\)"),
}
HEADING = "## dhdyn simulate end to end (SCARA)"


def timed_run(command: list[str], src: Path) -> tuple[subprocess.CompletedProcess, float, float]:
    """``python COMMAND -o TMPDIR`` with ``src`` on ``PYTHONPATH`` and plots off screen: the
    finished process, its wall time and the CPU time it used (s), its children's included.
    A command that fails ends the benchmark with its output (``SystemExit``)."""
    env = dict(os.environ, PYTHONPATH=str(src), MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, *command, "-o", out], env=env, capture_output=True, text=True
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"dhdyn simulate failed with {src}:\n{proc.stdout + proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return proc, wall, cpu


def run_once(src: Path) -> dict[str, float]:
    proc, wall, cpu = timed_run(COMMAND, src)
    text = proc.stdout + proc.stderr
    times = {"end to end": wall, "end to end, CPU": cpu}
    for name, pattern in PHASES.items():
        m = pattern.search(text)
        times[name] = float(m.group(1)) if m else float("nan")
    return times


def section(rows: list[tuple[str, dict[str, float]]], repeats: int) -> str:
    names = ["integrating", "plots", "animation", "end to end", "end to end, CPU"]
    lines = [
        HEADING,
        "",
        f"`python benchmarks/simulate_cli.py --repeats {repeats}`, {platform.machine()}, "
        f"{os.cpu_count()} cores (shared, loaded); medians of {repeats} runs per tree in "
        "alternation, seconds. The command: `dhdyn simulate tests/data/scara.toml --controller pd "
        "--reference sine --t-final 3` (5 PNG plots, 40-frame GIF, compiled backend from the "
        "cache). Phases from the command's progress lines (wall time); end to end is the whole "
        "process (wall time, and the CPU time it used: the fairer figure on a loaded machine).",
        "",
        "| tree | " + " | ".join(names) + " |",
        "| --- | " + " | ".join("---:" for _ in names) + " |",
    ]
    for label, med in rows:
        lines.append(f"| {label} | " + " | ".join(f"{med[n]:.2f}" for n in names) + " |")
    if len(rows) == 2:
        (_, a), (_, b) = rows
        ratio = " | ".join(f"{a[n] / b[n]:.1f}x" if b[n] > 0 else "-" for n in names)
        lines.append(f"| speed-up | {ratio} |")
    target = rows[-1][1]["end to end"]
    verdict = "met" if target < 5.0 else "missed"
    lines += ["", f"Target (issue 12: under 5 s end to end): {verdict} ({target:.2f} s)."]
    return "\n".join(lines) + "\n"


def write_section(path: Path, text: str) -> None:
    old = path.read_text() if path.exists() else ""
    start = old.find(HEADING)
    if start < 0:
        new = old.rstrip("\n") + "\n\n" + text if old else text
    else:
        nxt = old.find("\n## ", start + len(HEADING))
        new = old[:start] + text + ("" if nxt < 0 else old[nxt:])
    path.write_text(new)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--src", nargs="+", type=Path, default=[ROOT / "src"])
    parser.add_argument("--label", nargs="+", help="one name per --src (default: the paths)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = parser.parse_args(argv)
    labels = args.label or [str(s) for s in args.src]
    if len(labels) != len(args.src):
        parser.error("--label takes one name per --src")
    for src in args.src:
        run_once(src)  # build or find the compiled dynamics once per tree
    samples = {label: [] for label in labels}
    for _ in range(args.repeats):
        for label, src in zip(labels, args.src, strict=True):
            samples[label].append(run_once(src))
            print(label, samples[label][-1], flush=True)
    rows = []
    for label in labels:
        runs = samples[label]
        rows.append((label, {k: statistics.median(r[k] for r in runs) for k in runs[0]}))
    text = section(rows, args.repeats)
    print(text)
    write_section(args.out / "SINGLE_CALL.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
