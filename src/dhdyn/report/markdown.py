"""``model.md``: the derivation as Markdown with ``$$ ... $$`` math (GitHub, Jupyter)."""

from __future__ import annotations

from pathlib import Path

from dhdyn.report.derivation import DESCRIPTIONS, Derivation
from dhdyn.report.equations import (
    Equation,
    Section,
    constant_rows,
    dh_rows,
    dynamics_sections,
    steps_sections,
)
from dhdyn.text import markdown_code
from dhdyn.text import markdown_text as markdown_text_line

HEADER = "<!-- dhdyn derive: generated file, do not edit (rerun `dhdyn derive` instead) -->"


def _math_block(eq: Equation) -> str:
    if len(eq.lines) == 1:
        return f"$$\n{eq.lhs} = {eq.lines[0]}\n$$"
    body = f"{eq.lhs} ={{}} & {eq.lines[0]}"
    for line in eq.lines[1:]:
        body += f" \\\\\n & \\quad {line}"
    return f"$$\n\\begin{{aligned}}\n{body}\n\\end{{aligned}}\n$$"


def _section(section: Section) -> list[str]:
    out = [f"{'#' * section.level} {section.title}", ""]
    if section.text:
        out += [section.text, ""]
    for eq in section.equations:
        out += [_math_block(eq), ""]
    return out


def _table(headers, rows) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(" --- " for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines + [""]


def markdown_text(derivation: Derivation, summary_rows=None) -> str:
    """The Markdown report; ``summary_rows`` (quantity, size, operations, seconds) adds timings."""
    model = derivation.model
    # the robot file's free text is inert: no HTML, links or math from a description
    out = [HEADER, "", f"# {markdown_text_line(model.name)}: derived kinematics and dynamics", ""]
    out += [markdown_text_line(model.description), ""]
    out += [
        f"- convention: {model.convention.value} Denavit-Hartenberg",
        f"- coordinates $q$: {', '.join(f'`{c}`' for c in model.coordinates)}; rates `<name>_d`, "
        "accelerations `<name>_dd`",
        f"- constants: {derivation.constants}"
        + (" (kept as symbols)" if derivation.constants == "symbolic" else " (values substituted)"),
        "",
    ]
    out += ["## Denavit-Hartenberg table", ""]
    rows = [
        (i, markdown_code(n), t, *(f"${c}$" for c in cells))
        for i, n, t, *cells in dh_rows(derivation)
    ]
    out += _table(["#", "joint", "type", "$d$", r"$\theta$", "$a$", r"$\alpha$"], rows)
    for section in dynamics_sections(derivation) + steps_sections(derivation):
        out += _section(section)
    out += ["## Constants", ""]
    out += _table(
        ["constant", "value (SI)", "in the expressions"],
        [(f"${n}$", v, m) for n, v, m in constant_rows(derivation)],
    )
    if summary_rows:
        out += ["## Sizes and timings", ""]
        out += [
            "Operations are counted on the unsimplified derivation with common "
            "subexpressions shared; times are of this run.",
            "",
        ]
        out += _table(["quantity", "size", "operations", "seconds"], summary_rows)
        steps = [(k, f"{v:.2f}") for k, v in derivation.timings.items()]
        out += _table(["step", "seconds"], steps)
    out += ["## What the symbols are", ""]
    out += [f"- `{k}`: {v}" for k, v in DESCRIPTIONS.items()] + [""]
    return "\n".join(out)


def write_markdown(derivation: Derivation, path: str | Path, summary_rows=None) -> Path:
    """Write ``model.md``."""
    path = Path(path)
    path.write_text(markdown_text(derivation, summary_rows), encoding="utf-8")
    return path
