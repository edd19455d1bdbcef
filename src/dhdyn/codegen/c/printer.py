"""Expressions as C99: sympy's ``C99CodePrinter`` with the names of the generated code."""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp
from sympy.printing.c import C99CodePrinter


class CPrinter(C99CodePrinter):
    """C99 for one generated function.

    Parameters
    ----------
    names : mapping of sympy.Symbol to str
        How inputs print (``q[0]``, ``p->m1``, ``p->gravity[2]``); temporaries print as their
        own names (``t0_``).
    """

    def __init__(self, names: Mapping[sp.Symbol, str]):
        # no math macros: M_PI_2 and friends are POSIX, not C99 (numbers print as values)
        super().__init__({"strict": False, "math_macros": {}, "order": "none"})
        self._names = dict(names)

    def _print_Symbol(self, expr):
        return self._names.get(expr, expr.name)

    def _print_Pow(self, expr):
        # small integer powers as products (pow() is a library call); x**-n as 1.0/(x*...*x)
        base, exp = expr.base, expr.exp
        if exp.is_Integer and exp != 0 and abs(exp) <= 8:
            b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Mul"] + 1)
            product = "*".join([b] * int(abs(exp)))
            if exp > 0:
                return product if exp == 1 else f"({product})"
            return f"1.0/({product})" if abs(exp) > 1 else f"1.0/{b}"
        return super()._print_Pow(expr)

    def _print_NumberSymbol(self, expr):
        # M_PI and friends are POSIX, not C99: print the value (17 significant digits)
        return self._print_Float(sp.Float(expr.evalf(20), 17))

    _print_Pi = _print_NumberSymbol  # noqa: N815 - sympy's dispatch name
    _print_Exp1 = _print_NumberSymbol  # noqa: N815
