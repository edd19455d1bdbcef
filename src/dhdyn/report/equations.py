"""The report's content as LaTeX equations, shared by the Markdown and the LaTeX writers.

A :class:`Section` is a title, a line of explanation and a list of :class:`Equation`; each
equation is a left-hand side and its right-hand side cut into lines. The writers decide only
how to wrap them (``$$ ... $$`` blocks or ``align*``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from dhdyn.model.describe import origin_text
from dhdyn.report.derivation import Derivation
from dhdyn.report.display import latex_lines, latex_name, latex_symbol_names, to_latex

MATRIX_CELL_CHARS = 24
"""A matrix whose every entry reads (as plain text) at most this long is shown whole, otherwise
entry by entry."""


@dataclass
class Equation:
    lhs: str
    lines: list[str]


@dataclass
class Section:
    key: str
    title: str
    text: str
    equations: list[Equation] = field(default_factory=list)
    level: int = 2


def symbol_names(derivation: Derivation) -> dict:
    model = derivation.model
    names = latex_symbol_names(model.coordinates, model.constants)
    for symbol, _ in derivation.shared.subexpressions:
        digits = str(symbol)[len(derivation.shared.prefix) :]
        names[symbol] = f"{derivation.shared.prefix}_{{{digits}}}"
    return names


def _cached_lines(derivation: Derivation, expr: sp.Expr, names) -> list[str]:
    """:func:`latex_lines` of ``expr``, printed once per derivation: the Markdown and the LaTeX
    writers show the same equations (sympy's printers took a sixth of a ``derive`` of puma560
    when each writer printed them again). ``names`` are :func:`symbol_names` of ``derivation``."""
    cache = derivation.latex_cache
    if expr not in cache:
        cache[expr] = latex_lines(expr, names)
    return list(cache[expr])


def _matrix_equations(
    matrix: sp.Matrix, lhs: str, label: str, names, *, derivation, symmetric=False, rows=None
) -> list[Equation]:
    """The whole matrix when its entries are short, else one equation per (non-repeated) entry
    of the first ``rows`` rows (all by default)."""
    if all(len(sp.sstr(e)) <= MATRIX_CELL_CHARS for e in matrix):
        cells = [[to_latex(e, names) for e in matrix.row(i)] for i in range(matrix.rows)]
        body = r" \\ ".join(" & ".join(row) for row in cells)
        return [Equation(lhs, [r"\begin{bmatrix} " + body + r" \end{bmatrix}"])]
    out = []
    for i in range(matrix.rows if rows is None else rows):
        for j in range(matrix.cols):
            if symmetric and j > i:
                continue
            sep = "," if max(matrix.shape) > 9 else ""
            index = f"{i + 1}" if matrix.cols == 1 else f"{i + 1}{sep}{j + 1}"
            lines = _cached_lines(derivation, matrix[i, j], names)
            out.append(Equation(f"{label}_{{{index}}}", lines))
    return out


def dynamics_sections(derivation: Derivation) -> list[Section]:
    """Sections for the coupling, forward kinematics, B, C, phi, g, tau and subexpressions."""
    names = symbol_names(derivation)
    model = derivation.model
    m = derivation.shared_matrix
    d = derivation
    sections = []
    coupled = any(
        derivation.matrices["q_joint"][i] not in (*model.q, 0) for i in range(model.n_joints)
    )
    text = (
        "Joint variable of every DH row as a function of the coordinates, and its Jacobian "
        r"$J = \partial q^{\mathrm{DH}} / \partial q$ (joint rates "
        r"$\dot{q}^{\mathrm{DH}} = J \dot{q}$). In the course notes' letters, "
        r"$q^{\mathrm{DH}}$ is their $q$ and dhdyn's coordinates $q$ are their reduced $\bar{q}$."
    )
    if not coupled:
        text += " Every row's variable is a coordinate (or zero for a fixed row)."
    sections.append(
        Section(
            "coupling",
            "Coupling",
            text,
            [
                *_matrix_equations(
                    m("q_joint"), r"q^{\mathrm{DH}}(q)", r"q^{\mathrm{DH}}", names, derivation=d
                ),
                *_matrix_equations(m("J"), "J", "J", names, derivation=d),
            ],
        )
    )
    sections.append(
        Section(
            "fk",
            "Forward kinematics",
            r"Pose of the last frame in frame 0, $T^0_n(q) = A_1 A_2 \cdots A_n$ "
            r"(its last row is $(0, 0, 0, 1)$).",
            _matrix_equations(m("T"), "T^0_n", "T", names, rows=3, derivation=d),
        )
    )
    dyn_text = {
        "B": ("Mass matrix", r"$B(q)$, symmetric: the entries below the diagonal are shown."),
        "C": (
            "Coriolis matrix",
            r"$C(q, \dot{q})$ from the Christoffel symbols "
            r"($\dot{B} - 2C$ is skew-symmetric).",
        ),
        "phi": ("Velocity torques", r"$\phi(q, \dot{q}) = C(q, \dot{q})\,\dot{q}$."),
        "g": (
            "Gravity torques",
            r"$g(q)$, with gravity "
            f"$({', '.join(f'{v:g}' for v in model.gravity)})$ m/s$^2$ in frame 0.",
        ),
        "tau": (
            "Generalized forces",
            r"$\tau = B(q)\,\ddot{q} + \phi(q, \dot{q}) + g(q)$ "
            r"$= J^T \tau_{\mathrm{joint}}$.",
        ),
    }
    labels = {"B": "B", "C": "C", "phi": r"\phi", "g": "g", "tau": r"\tau"}
    for key, (title, text) in dyn_text.items():
        lhs = {"phi": r"\phi", "tau": r"\tau"}.get(key, key)
        sections.append(
            Section(
                key,
                title,
                text,
                _matrix_equations(
                    m(key), lhs, labels[key], names, symmetric=key == "B", derivation=d
                ),
            )
        )
    if derivation.shared.subexpressions:
        prefix = derivation.shared.prefix
        eqs = [Equation(names[s], _cached_lines(d, e, names)) for s, e in d.shared.subexpressions]
        sections.append(
            Section(
                "subexpressions",
                "Common subexpressions",
                f"Large entries above are written through ${prefix}_k$, evaluated in this order.",
                eqs,
            )
        )
    return sections


STEP_LATEX = {
    "omega": r"\omega_{{{i}}}^{{{i}}}",
    "omegadot": r"\dot{{\omega}}_{{{i}}}^{{{i}}}",
    "pdd": r"\ddot{{p}}_{{{i}}}^{{{i}}}",
    "pdd_com": r"\ddot{{p}}_{{C_{{{i}}}}}^{{{i}}}",
    "f": r"f_{{{i}}}^{{{i}}}",
    "mu": r"\mu_{{{i}}}^{{{i}}}",
}


def steps_sections(derivation: Derivation) -> list[Section]:
    """The worked solution: per link, the forward then the backward recursion and tau."""
    if not derivation.steps:
        return []
    names = symbol_names(derivation)
    g = ", ".join(f"{v:g}" for v in derivation.model.gravity)
    sections = [
        Section(
            "steps",
            "Worked solution",
            "The Newton-Euler recursion of the notes with symbolic rates and accelerations, "
            r"link by link; every vector of link $i$ is expressed in frame $i$. The base is at "
            rf"rest and gravity enters as $\ddot{{p}}_0^0 = -g$, $g = ({g})$. "
            r"$\tau_i$ is the force or torque of DH row $i$ ($\tau = J^T \tau_{\mathrm{joint}}$).",
        )
    ]
    for link in derivation.steps:
        eqs = []
        for field_name, pattern in STEP_LATEX.items():
            lhs = pattern.format(i=link.index)
            vector = link.vectors[field_name]
            eqs += _vector_equations(vector, lhs, names, derivation)
        eqs.append(Equation(rf"\tau_{{{link.index}}}", _cached_lines(derivation, link.tau, names)))
        title = f"Link {link.index} ({link.name}, {link.joint_type})"
        sections.append(Section(f"link{link.index}", title, "", eqs, level=3))
    return sections


def _vector_equations(vector: sp.Matrix, lhs: str, names, derivation) -> list[Equation]:
    cells = [to_latex(e, names) for e in vector]
    if all(len(sp.sstr(e)) <= 2 * MATRIX_CELL_CHARS for e in vector):
        return [Equation(lhs, [r"\begin{bmatrix} " + r" \\ ".join(cells) + r" \end{bmatrix}"])]
    return [
        Equation(rf"\left({lhs}\right)_{axis}", _cached_lines(derivation, e, names))
        for axis, e in zip("xyz", vector, strict=True)
    ]


def dh_rows(derivation: Derivation) -> list[tuple[str, ...]]:
    """DH table rows in LaTeX: index, joint, type, d, theta, a, alpha (coupled as expressions)."""
    model = derivation.model
    names = latex_symbol_names(model.coordinates, model.constants)
    rows = []
    for i, j in enumerate(model.joints):
        if j.origin is not None:
            xyz, rpy = origin_text(j.origin)
            cells = [rf"\text{{origin {xyz}}}", rf"\text{{rpy {rpy}}}", "", ""]
        else:
            cells = [to_latex(getattr(j, f), names) for f in ("d", "theta", "a", "alpha")]
        rows.append((str(i + 1), j.name, j.type.value, *cells))
    return rows


def constant_rows(derivation: Derivation) -> list[tuple[str, str, str]]:
    """(LaTeX name, value, how it is used) for every constant of the model."""
    mode = "symbol" if derivation.constants == "symbolic" else "substituted"
    return [(latex_name(k), f"{v:.6g}", mode) for k, v in derivation.model.constants.items()]
