"""Helpers shared by the commands: model arguments, tables a person reads, progress lines."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from contextlib import contextmanager


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    pass


def add_model_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "model", metavar="MODEL", help="a shipped model name (see `dhdyn models`) or a .toml path"
    )


def parse_constants(items: Sequence[str] | None) -> dict[str, float]:
    """``["b=0.35", "m2=1.2"]`` -> ``{"b": 0.35, "m2": 1.2}``, with a clear error otherwise."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set {name}: {value!r} is not a number") from None
    return out


def add_constants_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        help="override a constant of the model (repeatable), e.g. --set b=0.35",
    )


def table(
    headers: Sequence[str], rows: Sequence[Sequence[object]], align: str | None = None
) -> str:
    """A plain-text table with a header rule; ``align`` is one letter per column (l or r)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    align = align or "l" * len(headers)

    def fmt(row):
        parts = [
            c.rjust(w) if a == "r" else c.ljust(w)
            for c, w, a in zip(row, widths, align, strict=True)
        ]
        return "  ".join(parts).rstrip()

    lines = [fmt(cells[0]), "  ".join("-" * w for w in widths)]
    lines += [fmt(r) for r in cells[1:]]
    return "\n".join(lines)


@contextmanager
def progress(message: str, stream=None):
    """Print ``message ...`` then ``done (1.2 s)`` on stderr around a long step."""
    stream = stream or sys.stderr
    print(f"  {message} ...", end="", file=stream, flush=True)
    t0 = time.perf_counter()
    try:
        yield
    except BaseException:
        print(" failed", file=stream, flush=True)
        raise
    print(f" done ({time.perf_counter() - t0:.1f} s)", file=stream, flush=True)
