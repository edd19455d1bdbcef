"""Expressions as C99: sympy's ``C99CodePrinter`` with the names of the generated code."""

from __future__ import annotations

import math
from collections.abc import Mapping

import sympy as sp
from sympy.core.function import AppliedUndef, Function, UndefinedFunction
from sympy.core.mul import _keep_coeff
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import (
    PRECEDENCE,
    PRECEDENCE_FUNCTIONS,
    PRECEDENCE_VALUES,
    precedence,
)

_ADD, _MUL, _POW = PRECEDENCE["Add"], PRECEDENCE["Mul"], PRECEDENCE["Pow"]


def _negative(c) -> bool | None:
    """``c < 0`` for a sympy number ``c``, read from its value (sympy's comparison sympifies
    and dispatches); None for oo, zoo and nan."""
    if c.is_Rational:
        return c.p < 0
    if c.is_Float and math.isfinite(float(c)):
        sign, mantissa = c._mpf_[:2]
        return sign == 1 and mantissa != 0
    return None


_TYPE_PRECEDENCE: dict[type, int | None] = {}


def _type_precedence(kind: type) -> int | None:
    """sympy's ``precedence`` of every expression of type ``kind``, once per type: the value
    of the first class of its MRO in sympy's table, or None where it depends on the
    expression (a number's sign, a product's, a ``precedence`` attribute)."""
    if kind in _TYPE_PRECEDENCE:
        return _TYPE_PRECEDENCE[kind]
    value = None
    if not hasattr(kind, "precedence"):
        value = PRECEDENCE["Atom"]
        for cls in kind.mro():
            if cls.__name__ in PRECEDENCE_FUNCTIONS:
                value = None
                break
            if cls.__name__ in PRECEDENCE_VALUES:
                value = PRECEDENCE_VALUES[cls.__name__]
                break
    _TYPE_PRECEDENCE[kind] = value
    return value


def _precedence(item) -> int:
    """sympy's ``precedence(item)``, read from a product's leading number: sympy asks
    ``Mul.could_extract_minus_sign``, which builds ``-item`` to compare (twice for each term
    a sum prints, a third of the time of printing a long chain's code); for other types,
    looked up once per type where it is the same for all (:func:`_type_precedence`)."""
    if type(item) is not sp.Mul:
        value = _type_precedence(type(item))
        return value if value is not None else precedence(item)
    c = item.args[0]
    if not c.is_Number:
        return _MUL  # precedence_Mul: a product with no number in front has no sign
    negative = _negative(c)
    if negative is None:
        return precedence(item)  # oo, zoo, nan: sympy's own rules
    if any(isinstance(a, Function) and getattr(a, "precedence", _MUL) < _MUL for a in item.args):
        return _MUL
    return _ADD if negative else _MUL


_METHODS: dict[tuple[type, type], object] = {}


def _method_of(printer: type, kind: type):
    """The function ``Printer._print`` of sympy (1.14) calls for an expression of type
    ``kind`` (its ``_print_<class>`` of the first class of the type's MRO the printer has,
    with sympy's rules for functions), or None where sympy's own dispatch is to run: a type
    with its own printing method (``_ccode``) or an undefined function."""
    key = (printer, kind)
    if key in _METHODS:
        return _METHODS[key]
    classes = kind.__mro__
    method = None
    if not hasattr(kind, printer.printmethod) and AppliedUndef not in classes:
        if UndefinedFunction not in classes:
            if Function in classes:
                i = classes.index(Function)
                classes = (
                    tuple(
                        c
                        for c in classes[:i]
                        if c.__name__ == classes[0].__name__ or c.__name__.endswith("Base")
                    )
                    + classes[i:]
                )
            for cls in classes:
                method = getattr(printer, "_print_" + cls.__name__, None)
                if method is not None:
                    break
    _METHODS[key] = method
    return method


def c_double(value: float) -> str:
    """A double literal that reads back to the same value (``repr`` has 17 digits when needed)."""
    text = repr(float(value))
    return text if any(ch in text for ch in ".eEn") else text + ".0"


def fma_macro(prefix: str) -> str:
    """The name of ``PREFIX.c``'s fused multiply-add macro (``PREFIX_FMA``, defined by its
    template): what :class:`CPrinter` is given as ``fma`` for the functions of that file."""
    return f"{prefix}_FMA"


class CPrinter(C99CodePrinter):
    """C99 for one generated function.

    Parameters
    ----------
    names : mapping of sympy.Symbol to str
        How inputs print (``q[0]``, ``p->m1``, ``p->gravity[2]``); temporaries print as their
        own names (``t0_``).
    fma : str, optional
        The name of a function-like macro ``fma(a, b, c)`` = a * b + c: a sum then prints as
        those, one per product after its first term, in the order the sum is taken (see
        :meth:`_print_Add`); without it, as sympy prints it.
    """

    def __init__(self, names: Mapping[sp.Symbol, str], fma: str | None = None):
        # no math macros: M_PI_2 and friends are POSIX, not C99 (numbers print as values)
        super().__init__({"strict": False, "math_macros": {}, "order": "none"})
        self._names = dict(names)
        self._fma = fma

    def doprint(self, expr, assign_to=None):
        """sympy's ``CodePrinter.doprint`` for one expression, without its passes that change
        nothing here: the search for ``re`` of ``UnevaluatedExpr`` (a walk of the whole tree,
        a fifth of the time of printing a long chain's code) and the layout of one line. An
        expression with anything those are for (a function C lacks, ``re`` among them; a
        number constant to declare; several lines) is printed again by sympy's own."""
        if assign_to is not None or not isinstance(expr, sp.Basic):
            return super().doprint(expr, assign_to)
        self._not_supported, self._number_symbols = set(), set()
        text = self._print(expr)
        if self._not_supported or self._number_symbols or "\n" in text:
            return super().doprint(expr)
        return text.lstrip(" \t")  # C99CodePrinter.indent_code of one line

    def _print(self, expr, **kwargs):
        # sympy's Printer._print finds the method of a type by walking its classes on every
        # call; the answer is the same for every expression of a type without its own printing
        # method, so it is looked up once per printer class and type
        method = _method_of(type(self), type(expr))
        if method is None:
            return super()._print(expr, **kwargs)
        self._print_level += 1
        try:
            return method(self, expr, **kwargs)
        finally:
            self._print_level -= 1

    # sympy's StrPrinter.parenthesize, StrPrinter._print_Add and CodePrinter._print_Mul (sympy
    # 1.14) with _precedence for sympy's precedence: the same text
    def parenthesize(self, item, level, strict=False):
        prec = _precedence(item)
        if prec < level or (not strict and prec <= level):
            return f"({self._print(item)})"
        return self._print(item)

    def _print_Add(self, expr, order=None):
        if self._fma is not None:
            return self._fused_sum(self._as_ordered_terms(expr, order=order))
        return self._print_sum(expr, order)

    def _print_sum(self, expr, order=None):
        """A sum as sympy prints it (its ``_print_Add``, which
        :func:`dhdyn.codegen.sympy_path` puts back here)."""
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

    def _fused_sum(self, terms) -> str:
        """t1 + t2 + ... + tn, taken from the left as C takes ``t1 + t2 + ... + tn``, each
        term after the first that is a product x * y added by ``fma(x, y, sum so far)``: one
        rounding instead of two, the same sum otherwise (a term that is not a product, or
        whose last factor is a division, is added as before)."""
        text = self._print(terms[0])
        for term in terms[1:]:
            parts = self._factors(term)
            if parts is not None:
                text = f"{self._fma}({parts[0]}, {parts[1]}, {text})"
                continue
            t = self._print(term)
            text = f"{text} - {t[1:]}" if t.startswith("-") else f"{text} + {t}"
        return text

    def _factors(self, term) -> tuple[str, str] | None:
        """(x, y) printed, for a product ``term`` = x * y of its last factor y and the rest
        x (the number in front included, its sign too); None for anything else, or a
        product whose last factor is a division (printed ``a/b``, kept so)."""
        if not term.is_Mul:
            return None
        c, rest = term.as_coeff_Mul()
        factors = sp.Mul.make_args(rest)
        last = factors[-1]
        if last.is_Pow and last.exp.is_negative:
            return None
        head = factors[:-1]
        if not head and c in (1, -1):
            return None  # -y: subtracted, not multiplied by -1
        x = _keep_coeff(c, sp.Mul(*head, evaluate=False)) if head else c
        return self._print(x), self._print(last)

    def _print_Mul(self, expr):
        if expr in self.math_macros:  # C99CodePrinter's wrapper (no macros here)
            return super()._print_Mul(expr)
        prec = _precedence(expr)
        c, e = expr.as_coeff_Mul()
        negative = _negative(c)
        if negative if negative is not None else c < 0:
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
