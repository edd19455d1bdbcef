"""The expression passes of code generation: CSE, folding constants, hoisting, counting.

Every generated function is straight-line code: temporaries ``t0_``, ``t1_``, ...
(:func:`temporary_symbols`) and outputs. :func:`pythagoras` merges ``sin(x)**2 + cos(x)**2``
before CSE; ``_cse`` runs ``sympy.cse``; ``_substitute`` folds numeric constants in and CSEs
again; ``_ordered`` puts the assignments in first-use order; ``_Hoist`` turns what reads only
the model's constants into derived constants ``d0_``, ``d1_``, ...; :func:`count_operations`
counts the arithmetic of the printed code (:class:`OperationCount`; both are defined in
:mod:`dhdyn.dynamics.program`, whose programs choose between two recordings by it).
:mod:`dhdyn.codegen.common` runs them over a model and re-exports these names.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping

import sympy as sp
from sympy.core.basic import _args_sortkey
from sympy.core.parameters import distribute

from dhdyn.dynamics.program import (  # noqa: F401 - re-exported
    TRIG_FUNCTIONS,
    OperationCount,
    count_operations,
)


def temporary_symbols() -> Iterator[sp.Symbol]:
    """``t0_``, ``t1_``, ...: temporaries no constant or argument is ever named after."""
    k = 0
    while True:
        yield sp.Symbol(f"t{k}_")
        k += 1


# --- collecting the expressions ------------------------------------------------------------
def _merge_pythagoras(add: sp.Add) -> sp.Expr:
    """``k sin(x)**2 + k cos(x)**2 -> k`` among the terms of one sum."""
    found: dict[tuple, int] = {}
    terms = list(add.args)
    for index, term in enumerate(terms):
        factors = sp.Mul.make_args(term)
        for k, f in enumerate(factors):
            if f.is_Pow and f.exp == 2 and isinstance(f.base, (sp.sin, sp.cos)):
                rest = sp.Mul(*(factors[:k] + factors[k + 1 :]))
                found[(type(f.base), f.base.args[0], rest)] = index
    merged, drop = [], set()
    for (kind, arg, rest), index in found.items():
        if kind is sp.sin and (sp.cos, arg, rest) in found:
            other = found[(sp.cos, arg, rest)]
            if index not in drop and other not in drop:
                drop |= {index, other}
                merged.append(rest)
    if not drop:
        return add
    return sp.Add(*[t for i, t in enumerate(terms) if i not in drop], *merged)


def pythagoras(exprs):
    """Apply sin(x)**2 + cos(x)**2 = 1 inside every sum, once per distinct subexpression.

    The recursion builds the position of origin i in frame i as R^T p, whose entries come out
    as ``a cos(theta)**2 + a sin(theta)**2``; CSE alone cannot see that this is ``a``. The
    expressions share subtrees as Python objects, so a memo keeps this linear in their size.
    """
    memo: dict[sp.Basic, sp.Basic] = {}

    def visit(expr):
        if expr.is_Atom:
            return expr
        done = memo.get(expr)
        if done is not None:
            return done
        args = tuple(visit(a) for a in expr.args)
        new = expr.func(*args) if args != expr.args else expr
        if new.is_Add:
            new = _merge_pythagoras(new)
        memo[expr] = new
        return new

    return [visit(sp.sympify(e)) for e in exprs]


# The regressor (a matrix not made by the recursions below) is still CSE'd as expression trees.
def _cse(exprs, cse_options: Mapping | None):
    options = {"optimizations": None, "order": "none", **(cse_options or {})}
    replacements, reduced = sp.cse(list(exprs), symbols=temporary_symbols(), **options)
    return tuple(replacements), tuple(reduced)


def _substitute(temporaries, outputs, values):
    """Constants -> values in straight-line code; temporaries that become a number or a
    single symbol are folded into their uses, unused ones dropped, the rest renumbered."""
    known = dict(values)
    kept = []
    # Number * Add distributes by default in sympy (2*(x + y) -> 2*x + 2*y), which would
    # multiply the terms of every sum that meets a constant: keep the factored forms.
    with distribute(False):
        for sym, expr in temporaries:
            value = expr.xreplace(known)
            if value.is_Atom or (
                value.is_Mul
                and len(value.args) == 2
                and value.args[0] == -1
                and value.args[1].is_Atom
            ):
                known[sym] = value
            else:
                kept.append((sym, value))
                known[sym] = sym
        outputs = [e.xreplace(known) for e in outputs]
    # Folding numbers in makes new repeats ((2159/5000)*t40_ in several places): CSE again.
    with distribute(False):
        names = [sym for sym, _ in kept]
        extra, reduced = sp.cse(
            [e for _, e in kept] + list(outputs),
            symbols=(sp.Symbol(f"r{k}_") for k in itertools.count()),
            optimizations=None,
            order="canonical",
        )
    assignments = dict(extra) | dict(zip(names, reduced[: len(names)], strict=True))
    return _ordered(assignments, reduced[len(names) :])


def _ordered(assignments: Mapping, outputs) -> tuple[tuple, tuple]:
    """Straight-line code for ``outputs``: the assignments they need, each after the ones it
    reads, in first-use order, renamed t0_, t1_, ...; unused ones are dropped."""
    # a temporary that is only another name (t8_ = t7_) is replaced by what it names
    aliases: dict[sp.Symbol, sp.Expr] = {}
    for sym, expr in assignments.items():
        if expr.is_Atom:
            aliases[sym] = expr
    for sym in list(aliases):
        value = aliases[sym]
        while value in aliases:
            value = aliases[value]
        aliases[sym] = value
    if aliases:
        with distribute(False):
            assignments = {
                s: e.xreplace(aliases) for s, e in assignments.items() if s not in aliases
            }
            outputs = [e.xreplace(aliases) for e in outputs]
    order: list[sp.Symbol] = []
    placed: set[sp.Symbol] = set()
    keys: dict[sp.Symbol, tuple] = {}

    def key(sym):
        # sympy's default_sort_key, once per symbol (it builds the key anew on every call)
        found = keys.get(sym)
        if found is None:
            found = keys[sym] = sp.default_sort_key(sym)
        return found

    def place(expr):
        stack = [(expr, False)]
        while stack:
            node, ready = stack.pop()
            if ready:
                if node not in placed:
                    placed.add(node)
                    order.append(node)
                continue
            deps = sorted(
                (s for s in node.free_symbols if s in assignments and s not in placed),
                key=key,
                reverse=True,
            )
            if isinstance(node, sp.Symbol) and node in assignments:
                if node in placed:
                    continue
                stack.append((node, True))
                deps = sorted(
                    (
                        s
                        for s in assignments[node].free_symbols
                        if s in assignments and s not in placed
                    ),
                    key=key,
                    reverse=True,
                )
            stack.extend((d, False) for d in deps)

    for expr in outputs:
        place(expr)
    rename = dict(zip(order, temporary_symbols(), strict=False))  # endless names
    code = tuple((rename[s], _renamed(assignments[s], rename)) for s in order)
    outs = tuple(_renamed(e, rename) for e in outputs)
    return code, outs


def _renamed(expr, rename: Mapping):
    """``expr.xreplace(rename)`` (distribution off) for a one-to-one renaming of symbols.

    Renaming merges no terms and no factors of an expression already in canonical form, so
    a sum or product only needs its arguments put back in sympy's order (the number first,
    the rest by ``Basic.compare``, as ``Add.flatten`` and ``Mul.flatten`` leave them): its
    constructor's search for like terms, which is most of the time of code generation's last
    renaming, is skipped."""
    if expr.is_Atom:
        return rename.get(expr, expr)
    args = expr.args
    new = tuple(_renamed(a, rename) for a in args)
    if new == args:
        return expr
    if expr.is_Add or expr.is_Mul:
        rest = [a for a in new if not a.is_Number]
        rest.sort(key=_symbol_name if _plain_symbols(rest) else _args_sortkey)
        if len(rest) < len(new):
            rest.insert(0, new[0])  # the one number, first in a canonical sum or product
        return expr.func._from_args(rest, expr.is_commutative)
    with distribute(False):
        return expr.func(*new)


def _symbol_name(sym: sp.Symbol) -> str:
    return sym.name


def _plain_symbols(items) -> bool:
    """Whether ``items`` are all ``Symbol``s with the same assumptions: then ``Basic.compare``
    orders them by name (their hashable content is the name and the assumptions), and a
    sort by name is the same order without its comparisons of sympy objects."""
    first = items[0] if items else None
    return all(type(a) is sp.Symbol and a._assumptions0 == first._assumptions0 for a in items)


class _Hoist:
    """Derived constants of several straight-line programs: every temporary, output, or
    group of terms of a sum or factors of a product that reads only ``constants`` (and
    derived constants) gets one derived symbol ``dk_``; equal expressions, in any program,
    share one (they are compared after their own reads are renamed to derived symbols)."""

    def __init__(self, constants):
        self.constants = frozenset(constants)
        self.assignments: list[tuple[sp.Symbol, sp.Expr]] = []
        self._by_expr: dict[sp.Expr, sp.Symbol] = {}
        self._symbols: set[sp.Symbol] = set()  # the derived symbols made so far

    def _pure(self, expr) -> bool:
        return all(s in self.constants or s in self._symbols for s in expr.free_symbols)

    def intern(self, expr) -> sp.Expr:
        """A derived symbol holding ``expr`` (itself when it is a number or a symbol)."""
        if expr.is_Atom:
            return expr
        if expr.could_extract_minus_sign():  # -x and x share one derived constant
            negated = -expr
            if not negated.could_extract_minus_sign():
                return -self.intern(negated)
        sym = self._by_expr.get(expr)
        if sym is None:
            sym = sp.Symbol(f"d{len(self.assignments)}_")
            self._by_expr[expr] = sym
            self._symbols.add(sym)
            self.assignments.append((sym, expr))
        return sym

    def _split(self, expr) -> sp.Expr:
        """``expr`` (not pure) with its pure groups of terms or factors hoisted."""
        if expr.is_Atom:
            return expr
        if isinstance(expr, (sp.Add, sp.Mul)):
            pure = [a for a in expr.args if self._pure(a)]
            rest = [self._split(a) for a in expr.args if not self._pure(a)]
            if expr.is_Mul:
                coeff, factors = sp.Mul(*pure).as_coeff_Mul()
                sign = -1 if coeff.is_negative else 1
                group = sign * coeff * factors
                return sign * self.intern(group) * sp.Mul(*rest)
            return self.intern(sp.Add(*pure)) + sp.Add(*rest)
        args = tuple(self._split(a) for a in expr.args)
        return expr.func(*args) if args != expr.args else expr

    def program(self, temporaries, outputs):
        """One program's code with its pure parts read from derived symbols."""
        known: dict[sp.Symbol, sp.Expr] = {}
        kept = {}
        for sym, expr in temporaries:
            value = expr.xreplace(known)
            if self._pure(value):
                known[sym] = self.intern(value)
            else:
                kept[sym] = self._split(value)
        outs = []
        for expr in outputs:
            value = expr.xreplace(known)
            outs.append(self.intern(value) if self._pure(value) else self._split(value))
        return _ordered(kept, outs)
