"""Bounded displays of a :class:`~dhdyn.dynamics.symbolic.SymbolicDynamics`.

A complete symbolic model can print as megabytes (puma560: 27 MB of text). The repr and the
Jupyter display show sizes, and only the entries small enough to read, simplified within a node
budget, so that showing ``robot.symbolic()`` in a notebook takes well under a second and a few
kilobytes whatever the model.
"""

from __future__ import annotations

import sympy as sp

from dhdyn.simplify import NodeBudget, display_form, tree_size
from dhdyn.tables import markdown_escape

SHOWN_NODES = 60
"""Largest entry (tree nodes, before simplification) that the rich display prints."""
SIMPLIFY_BUDGET = 4_000
"""Tree nodes the rich display may spend on simplifying the entries it prints."""
MAX_ENTRIES = 24
"""At most this many entries are printed; the others are counted."""
QUANTITIES = ("tau", "B", "C", "phi", "g")


def entry_sizes(matrix: sp.Matrix) -> list[int]:
    """Tree size of every entry (shared subexpressions counted once per entry's tree)."""
    memo: dict = {}
    return [tree_size(e, memo) for e in matrix]


def short_repr(sym) -> str:
    """One line: the model, the sizes of the matrices and what is symbolic."""
    dof = sym.q.rows
    mode = f"{len(sym.constants)} symbolic constants" if sym.constants else "numeric constants"
    return (
        f"<SymbolicDynamics of '{sym.model.name}': tau ({dof},), B ({dof}, {dof}), "
        f"C ({dof}, {dof}), phi ({dof},), g ({dof},); {mode}>"
    )


def _entries(sym, budget: NodeBudget):
    """(quantity, index text, printed entry) for the small entries, and how many were left."""
    shown, left = [], 0
    for name in QUANTITIES:
        matrix = getattr(sym, name)
        symmetric = name in ("B",)
        for k, size in enumerate(entry_sizes(matrix)):
            i, j = divmod(k, matrix.cols)
            if symmetric and j > i:
                continue
            if size > SHOWN_NODES or len(shown) >= MAX_ENTRIES:
                left += 1
                continue
            entry = display_form(matrix[k], budget)
            where = f"[{i}]" if matrix.cols == 1 else f"[{i}, {j}]"
            shown.append((name, where, entry))
    return shown, left


def markdown(sym) -> str:
    """Sizes of every matrix, then the entries that fit, as Markdown with LaTeX."""
    lines = [markdown_escape(short_repr(sym)[1:-1]), ""]
    lines += ["| quantity | shape | largest entry (tree nodes) |", "| --- | --- | --- |"]
    for name in QUANTITIES:
        m = getattr(sym, name)
        sizes = entry_sizes(m)
        lines.append(f"| `{name}` | {m.rows} x {m.cols} | {max(sizes) if sizes else 0} |")
    shown, left = _entries(sym, NodeBudget(SIMPLIFY_BUDGET))
    if shown:
        lines += ["", "Entries small enough to read:", ""]
        lines += [f"- ${_latex_name(n)}{w} = {sp.latex(e)}$" for n, w, e in shown]
    if left:
        lines += ["", f'{left} larger entries not shown: `sym.simplified("B")`, `sym.B[i, j]`.']
    return "\n".join(lines)


def _latex_name(name: str) -> str:
    return {"tau": r"\tau", "phi": r"\phi"}.get(name, name)
