"""Expressions as C99: sympy's ``C99CodePrinter`` with the names of the generated code."""

from __future__ import annotations

import math
from collections.abc import Mapping

import sympy as sp
from sympy.core.function import Function
from sympy.core.mul import _keep_coeff
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE, precedence

_ADD, _MUL, _POW = PRECEDENCE["Add"], PRECEDENCE["Mul"], PRECEDENCE["Pow"]


def _precedence(item) -> int:
    """sympy's ``precedence(item)``, read from a product's leading number: sympy asks
    ``Mul.could_extract_minus_sign``, which builds ``-item`` to compare (twice for each term
    a sum prints, a third of the time of printing a long chain's code)."""
    if type(item) is not sp.Mul:
        return precedence(item)
    c = item.args[0]
    if not c.is_Number:
        return _MUL  # precedence_Mul: a product with no number in front has no sign
    if c.is_Rational:
        negative = c.p < 0
    elif c.is_Float and math.isfinite(float(c)):
        sign, mantissa = c._mpf_[:2]
        negative = sign == 1 and mantissa != 0
    else:
        return precedence(item)  # oo, zoo, nan: sympy's own rules
    if any(isinstance(a, Function) and getattr(a, "precedence", _MUL) < _MUL for a in item.args):
        return _MUL
    return _ADD if negative else _MUL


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

    # sympy's StrPrinter.parenthesize, StrPrinter._print_Add and CodePrinter._print_Mul (sympy
    # 1.14) with _precedence for sympy's precedence: the same text
    def parenthesize(self, item, level, strict=False):
        prec = _precedence(item)
        if prec < level or (not strict and prec <= level):
            return f"({self._print(item)})"
        return self._print(item)

    def _print_Add(self, expr, order=None):
        terms = self._as_ordered_terms(expr, order=order)
        prec = _precedence(expr)
        out = []
        for term in terms:
            t = self._print(term)
            if t.startswith("-") and not term.is_Add:
                sign, t = "-", t[1:]
            else:
                sign = "+"
            if _precedence(term) < prec or term.is_Add:
                out.extend([sign, f"({t})"])
            else:
                out.extend([sign, t])
        sign = out.pop(0)
        return ("" if sign == "+" else sign) + " ".join(out)

    def _print_Mul(self, expr):
        if expr in self.math_macros:  # C99CodePrinter's wrapper (no macros here)
            return super()._print_Mul(expr)
        prec = _precedence(expr)
        c, e = expr.as_coeff_Mul()
        if c < 0:
            expr = _keep_coeff(-c, e)
            sign = "-"
        else:
            sign = ""
        a, b, pow_paren = [], [], []
        args = (
            expr.as_ordered_factors()
            if self.order not in ("old", "none")
            else sp.Mul.make_args(expr)
        )
        for item in args:
            if (
                item.is_commutative
                and item.is_Pow
                and item.exp.is_Rational
                and item.exp.is_negative
            ):
                if item.exp != -1:
                    b.append(sp.Pow(item.base, -item.exp, evaluate=False))
                else:
                    if len(item.args[0].args) != 1 and isinstance(item.base, sp.Mul):
                        pow_paren.append(item)
                    b.append(sp.Pow(item.base, -item.exp))
            else:
                a.append(item)
        a = a or [sp.S.One]
        if len(a) == 1 and sign == "-":
            a_str = [self.parenthesize(a[0], 0.5 * (_POW + _MUL))]
        else:
            a_str = [self.parenthesize(x, prec) for x in a]
        b_str = [self.parenthesize(x, prec) for x in b]
        for item in pow_paren:
            if item.base in b:
                b_str[b.index(item.base)] = f"({b_str[b.index(item.base)]})"
        if not b:
            return sign + "*".join(a_str)
        if len(b) == 1:
            return sign + "*".join(a_str) + "/" + b_str[0]
        return sign + "*".join(a_str) + "/({})".format("*".join(b_str))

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
