"""``model.tex``: a standalone LaTeX document of the derivation (``pdflatex``, base packages only).

Long sums are cut between terms (:func:`dhdyn.report.display.latex_lines`) and every equation is
an ``align*`` with ``\\allowdisplaybreaks``, so long results run over lines and pages instead of
stopping the compilation. Only ``amsmath``, ``amssymb`` and ``geometry`` are used (Debian's
texlive-latex-base).
"""

from __future__ import annotations

import re
from pathlib import Path

from dhdyn.report.derivation import Derivation
from dhdyn.report.equations import (
    Equation,
    Section,
    constant_rows,
    dh_rows,
    dynamics_sections,
    steps_sections,
)

PREAMBLE = r"""% dhdyn derive: generated file, do not edit (rerun `dhdyn derive` instead)
\documentclass[10pt]{article}
\usepackage[a4paper,margin=18mm]{geometry}
\usepackage{amsmath,amssymb}
\allowdisplaybreaks
\setlength{\parindent}{0pt}
\setlength{\parskip}{4pt}
\setcounter{MaxMatrixCols}{20}
\sloppy
"""

_ESCAPE = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\~{}",
    "^": r"\^{}",
}


def escape(text: str) -> str:
    """Plain text safe for LaTeX (control characters shown as ``\\x1b``-style escapes)."""
    text = re.sub(r"[\x00-\x08\x0b-\x1f\x7f]", lambda m: f"\\x{ord(m.group(0)):02x}", str(text))
    return "".join(_ESCAPE.get(c, c) for c in text)


def _equation(eq: Equation) -> str:
    body = f"{eq.lhs} &= {eq.lines[0]}"
    for line in eq.lines[1:]:
        body += f" \\\\\n &\\quad {line}"
    return f"\\begin{{align*}}\n{body}\n\\end{{align*}}"


def _section(section: Section) -> list[str]:
    command = "section" if section.level <= 2 else "subsection"
    out = [f"\\{command}*{{{escape(section.title)}}}"]
    if section.text:
        # the explanations mix plain words with $...$ math written for both writers
        out.append(section.text.replace("%", r"\%"))
    out += [_equation(eq) for eq in section.equations]
    return out + [""]


def latex_text(derivation: Derivation) -> str:
    """The LaTeX document (deterministic: no timings, no dates)."""
    model = derivation.model
    out = [PREAMBLE, r"\begin{document}", ""]
    out += [f"{{\\Large\\bfseries {escape(model.name)}: derived kinematics and dynamics}}", ""]
    out += [escape(model.description), ""]
    mode = "kept as symbols" if derivation.constants == "symbolic" else "values substituted"
    out += [
        f"Convention: {model.convention.value} Denavit-Hartenberg. Coordinates: "
        + ", ".join(f"\\texttt{{{escape(c)}}}" for c in model.coordinates)
        + f". Constants: {mode}.",
        "",
    ]
    out += [
        r"\section*{Denavit-Hartenberg table}",
        r"\begin{center}",
        r"\begin{tabular}{rlllll}",
        r"\# & joint & $d$ & $\theta$ & $a$ & $\alpha$ \\ \hline",
    ]
    for i, name, kind, d, theta, a, alpha in dh_rows(derivation):
        joint = f"\\texttt{{{escape(name)}}} ({kind})"
        out.append(f"{i} & {joint} & ${d}$ & ${theta}$ & ${a}$ & ${alpha}$ \\\\")
    out += [r"\end{tabular}", r"\end{center}", ""]
    for section in dynamics_sections(derivation) + steps_sections(derivation):
        out += _section(section)
    out += [
        r"\section*{Constants}",
        r"\begin{tabular}{lll}",
        r"constant & value (SI) & use \\ \hline",
    ]
    out += [f"${n}$ & {v} & {m} \\\\" for n, v, m in constant_rows(derivation)]
    out += [r"\end{tabular}", "", r"\end{document}", ""]
    return "\n".join(out)


def write_latex(derivation: Derivation, path: str | Path) -> Path:
    """Write ``model.tex``."""
    path = Path(path)
    path.write_text(latex_text(derivation), encoding="utf-8")
    return path
