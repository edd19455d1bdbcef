"""Expressions as NumPy: sympy's ``NumPyPrinter`` with the names of the generated module."""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp
from sympy.printing.numpy import NumPyPrinter


class PythonPrinter(NumPyPrinter):
    """Vectorised NumPy for one generated function.

    Parameters
    ----------
    names : mapping of sympy.Symbol to str
        How inputs print (locals such as ``q_0``, ``c_m1``, ``gravity_2``); temporaries print
        as their own names (``t0_``).
    """

    def __init__(self, names: Mapping[sp.Symbol, str]):
        super().__init__({"fully_qualified_modules": True, "strict": False, "order": "none"})
        self._names = dict(names)

    def _print_Symbol(self, expr):
        return self._names.get(expr, expr.name)

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.base, expr.exp
        if exp.is_Integer and exp < 0:
            b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Pow"])
            return f"1/{b}" if exp == -1 else f"1/{b}**{-int(exp)}"
        return super()._print_Pow(expr, rational=rational)
