"""Forward-mode derivatives of a straight-line program (``straightline.Program``).

Each temporary ``w = e(args)`` of a program is a few operations on inputs and earlier
temporaries. Its tangent along input x_k is ``dw/dx_k = sum_u (de/du) du/dx_k`` over the
arguments u of e that depend on the inputs: sympy differentiates only the small expression e
(never a whole tree), and every tangent is itself named in the same program. The derivative
program is therefore straight-line too, linear in the size of the original times the number of
inputs a temporary depends on (the sparsity of the tangents is kept: a link's quantities depend
only on the coordinates before it).

``sign`` (the Coulomb term of the drives) has derivative 0 away from 0: sympy's DiracDelta is
dropped, and so is the unevaluated ``Derivative(sign(e), u)`` that sympy leaves where it cannot
tell that e is real (e of derived constants, symbols without assumptions).
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from dhdyn.dynamics.program import Program


def _drop_dirac(expr):
    """The derivative of sign as 0: sympy's DiracDelta, or its unevaluated Derivative."""
    if expr.has(sp.DiracDelta):
        expr = expr.replace(lambda e: isinstance(e, sp.DiracDelta), lambda e: sp.Integer(0))
    if expr.has(sp.Derivative):
        expr = expr.replace(
            lambda e: isinstance(e, sp.Derivative) and isinstance(e.expr, sp.sign),
            lambda e: sp.Integer(0),
        )
    return expr


def differentiate(
    program: Program, outputs: Sequence[sp.Expr], inputs: Sequence[sp.Symbol]
) -> list[list[sp.Expr]]:
    """d outputs / d inputs as expressions of ``program``'s temporaries (added to it).

    Parameters
    ----------
    program : Program
        Extended in place with the tangent temporaries.
    outputs : sequence of sympy.Expr, length m
        Expressions of the inputs and of the program's temporaries.
    inputs : sequence of sympy.Symbol, length n

    Returns
    -------
    list of m lists of n sympy.Expr
        Row i, column k: d outputs_i / d inputs_k.
    """
    index = {s: k for k, s in enumerate(inputs)}
    # tangent of each symbol that depends on an input: {k: d symbol / d input_k}
    grad: dict[sp.Symbol, dict[int, sp.Expr]] = {s: {k: sp.Integer(1)} for s, k in index.items()}

    def tangent(expr) -> dict[int, sp.Expr]:
        expr = sp.sympify(expr)
        out: dict[int, list] = {}
        # in a fixed order, not the set's (string hashes vary per process): the order binds
        # the tangents' temporaries, and so the text of the generated code
        for u in sorted(expr.free_symbols, key=sp.default_sort_key):
            gu = grad.get(u)
            if not gu:
                continue
            partial = _drop_dirac(sp.diff(expr, u))
            if partial == 0:
                continue
            partial = program.bind(partial)
            for k, d in gu.items():
                out.setdefault(k, []).append(partial * d)
        return {k: program.bind(sp.Add(*terms)) for k, terms in out.items()}

    for sym, expr in list(program.assignments.items()):
        t = tangent(expr)
        t = {k: v for k, v in t.items() if v != 0}
        if t:
            grad[sym] = t
    rows = []
    for out in outputs:
        t = tangent(out)
        rows.append([t.get(k, sp.Integer(0)) for k in range(len(inputs))])
    return rows


def expression_derivative(expr, symbol: sp.Symbol) -> sp.Expr:
    """d expr / d symbol of one small expression, the derivative of sign taken as 0."""
    return _drop_dirac(sp.diff(expr, symbol))
