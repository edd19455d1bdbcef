"""The straight-line program under construction: temporaries, shared when equal.

A :class:`Program` names the result of every operation the recordings of
:mod:`dhdyn.dynamics.recording` make as a temporary ``w0, w1, ...``, each a few operations on
inputs and earlier temporaries; identical definitions get one temporary (hash-consing). It is
a DAG: :meth:`Program.expand` rebuilds sympy expressions from it. The programs of the
generated functions are those of :mod:`dhdyn.dynamics.straightline`.

:func:`count_operations` counts the arithmetic of straight-line code
(:class:`OperationCount`): code generation reports it for every generated function
(:mod:`dhdyn.codegen.expressions` re-exports both), and a program recorded in two ways keeps
the one of fewer operations (:meth:`Program.operations`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from dhdyn.errors import DhdynError

MAX_TEMPORARIES = 2_000_000
"""A derivation that would record more temporaries than this stops with a clear error
(each takes about 1 kB of memory in sympy): see
:func:`dhdyn.dynamics.straightline.estimate_temporaries`."""


TRIG_FUNCTIONS = (sp.sin, sp.cos, sp.tan, sp.asin, sp.acos, sp.atan, sp.atan2)


@dataclass(frozen=True)
class OperationCount:
    """Arithmetic of one generated function, as the printed code performs it.

    Attributes
    ----------
    adds : int
        Additions and subtractions.
    mults : int
        Multiplications (an integer power x**n counts n - 1; a sign change counts nothing).
    divs : int
        Divisions.
    trig : int
        Calls of sin, cos, tan and their inverses.
    other : int
        Other function calls (sqrt, exp, non-integer powers).
    """

    adds: int = 0
    mults: int = 0
    divs: int = 0
    trig: int = 0
    other: int = 0

    @property
    def total(self) -> int:
        return self.adds + self.mults + self.divs + self.trig + self.other

    def as_dict(self) -> dict[str, int]:
        return {
            "adds": self.adds,
            "mults": self.mults,
            "divs": self.divs,
            "trig": self.trig,
            "other": self.other,
            "total": self.total,
        }


# --- operation counts ----------------------------------------------------------------------
def _count(expr: sp.Expr, tally: dict[str, int]) -> None:
    if expr.is_Atom:
        return
    if isinstance(expr, sp.Add):
        tally["adds"] += len(expr.args) - 1
        for arg in expr.args:
            _count(arg, tally)
        return
    if isinstance(expr, sp.Mul):
        coeff, factors = expr.as_coeff_mul()
        numer = [f for f in factors if not (f.is_Pow and f.exp.is_negative)]
        denom = [f.base ** (-f.exp) for f in factors if f.is_Pow and f.exp.is_negative]
        # a coefficient of +-1 is a sign (folded into an add); p/q is one constant factor
        n_factors = len(numer) + (0 if coeff in (1, -1) else 1)
        if not numer:
            n_factors += 1  # 1/x: the numerator is the constant
        tally["mults"] += max(n_factors - 1, 0) + max(len(denom) - 1, 0)
        tally["divs"] += 1 if denom else 0
        for f in numer + denom:
            _count(f, tally)
        return
    if isinstance(expr, sp.Pow):
        exp = expr.exp
        if exp.is_Integer and exp > 0:
            tally["mults"] += int(exp) - 1
        elif exp.is_Integer:
            tally["divs"] += 1
            tally["mults"] += int(-exp) - 1
        else:
            tally["other"] += 1
        _count(expr.base, tally)
        return
    if isinstance(expr, TRIG_FUNCTIONS):
        tally["trig"] += 1
    elif isinstance(expr, sp.Function):
        tally["other"] += 1
    for arg in expr.args:
        _count(arg, tally)


def count_operations(temporaries, outputs) -> OperationCount:
    """Operations of straight-line code: the temporaries' right-hand sides and the outputs.

    Parameters
    ----------
    temporaries : sequence of (sympy.Symbol, sympy.Expr)
    outputs : sequence of sympy.Expr

    Returns
    -------
    OperationCount

    Examples
    --------
    >>> import sympy as sp
    >>> x, y = sp.symbols("x y")
    >>> count_operations([(sp.Symbol("t0_"), sp.sin(x))], [x * y - 2 * x / y])
    OperationCount(adds=1, mults=2, divs=1, trig=1, other=0)
    """
    tally = dict.fromkeys(("adds", "mults", "divs", "trig", "other"), 0)
    for _, expr in temporaries:
        _count(sp.sympify(expr), tally)
    for expr in outputs:
        _count(sp.sympify(expr), tally)
    return OperationCount(**tally)


def _leads_negative(expr) -> bool:
    """Whether a product, or the first term of a sum, has a negative number as coefficient
    (cheaper than sympy's ``could_extract_minus_sign``; not always one of e and -e)."""
    if expr.is_Add:
        expr = expr.args[0]
        if expr.is_Number:
            return _negative_number(expr)
    if expr.is_Mul:
        first = expr.args[0]
        return first.is_Number and _negative_number(first)
    return False


def _negative_number(n) -> bool:
    """``n.is_negative`` for a sympy number, read from its digits: the assumptions system
    deduces every fact of each new Float on its first query (a sixth of the recording time
    of a chain with numeric constants)."""
    if n.is_Rational:
        return n.p < 0
    if n.is_Float:
        sign, mantissa = n._mpf_[:2]
        return sign == 1 and mantissa != 0
    return bool(n.is_negative)


class Program:
    """Straight-line code under construction: ``assignments`` in order, each a small sympy
    expression of inputs and earlier temporaries; equal expressions get one temporary."""

    def __init__(self, limit: int = MAX_TEMPORARIES):
        self.assignments: dict[sp.Symbol, sp.Expr] = {}
        self._memo: dict[sp.Expr, sp.Symbol] = {}
        self._names = (sp.Dummy(f"w{k}") for k in itertools.count())
        self.limit = limit
        self.trig: dict = {}
        self.spin: dict = {}  # (w, wd) -> the matrix of RecordingOps.spin
        self.tau_joint: list = []  # the rows' torques of an inverse-dynamics program
        self.seconds = 0.0  # time it took to record

    def bind(self, expr) -> sp.Expr:
        """A temporary holding ``expr`` (``expr`` itself when it is a number, a symbol or a
        negated symbol: naming those saves nothing)."""
        if not isinstance(expr, sp.Basic):
            expr = sp.sympify(expr)
        if expr.is_Atom or (
            expr.is_Mul and len(expr.args) == 2 and expr.args[0] == -1 and expr.args[1].is_Atom
        ):
            return expr
        sym = self._memo.get(expr)
        if sym is None and _leads_negative(expr):
            # -(a + b) and a + b share one temporary: a sign is free where it is used
            negated = sp.Add(*(-a for a in expr.args)) if expr.is_Add else -expr
            if not _leads_negative(negated):
                return -self._bind(negated)
        return sym if sym is not None else self._bind(expr)

    def _bind(self, expr):
        sym = self._memo.get(expr)
        if sym is None:
            if len(self.assignments) >= self.limit:
                raise DhdynError(
                    f"the derivation needs more than {self.limit} temporaries; it would not fit "
                    "in memory (derive fewer functions, or substitute the constants)"
                )
            sym = next(self._names)
            self._memo[expr] = sym
            self.assignments[sym] = expr
        return sym

    def bind_matrix(self, m: sp.MatrixBase) -> sp.Matrix:
        return sp.Matrix(m.rows, m.cols, [self.bind(e) for e in m])

    def expand(self, exprs: Sequence[sp.Expr]) -> list[sp.Expr]:
        """``exprs`` with every temporary replaced by its definition, recursively."""
        needed = set()
        stack = [s for e in exprs for s in sp.sympify(e).free_symbols if s in self.assignments]
        while stack:
            s = stack.pop()
            if s in needed:
                continue
            needed.add(s)
            stack.extend(t for t in self.assignments[s].free_symbols if t in self.assignments)
        values: dict[sp.Symbol, sp.Expr] = {}
        for s, e in self.assignments.items():  # definitions come after what they read
            if s in needed:
                values[s] = e.xreplace(values)
        return [sp.sympify(e).xreplace(values) for e in exprs]

    def operations(self, outputs: Sequence[sp.Expr], counted: set | None = None) -> OperationCount:
        """The arithmetic of the straight-line code of ``outputs``: the definitions they read
        and the outputs (:func:`count_operations`): the generated function's count with
        numeric constants, and an upper bound with symbolic ones (code generation hoists
        what reads only constants). Definitions in ``counted`` are left out and those
        counted added to it: calls for parts of the outputs, one set shared, sum to the
        count of the whole."""
        needed = self.needed(outputs, counted)
        if counted is not None:
            counted.update(s for s, _ in needed)
        return count_operations(needed, outputs)

    def needed(
        self, exprs: Sequence[sp.Expr], known: set | None = None
    ) -> list[tuple[sp.Symbol, sp.Expr]]:
        """The definitions ``exprs`` read, directly or through others, in order; those in
        ``known`` and what only they read are left out."""
        needed = set()
        stack = [s for e in exprs for s in sp.sympify(e).free_symbols if s in self.assignments]
        while stack:
            s = stack.pop()
            if s in needed or (known is not None and s in known):
                continue
            needed.add(s)
            stack.extend(t for t in self.assignments[s].free_symbols if t in self.assignments)
        return [(s, e) for s, e in self.assignments.items() if s in needed]
