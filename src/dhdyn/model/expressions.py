"""A safe parser for the expressions of robot files.

Robot files hold expressions such as ``"-theta2 - gamma + sigma - pi/2"``. They are parsed with
Python's :mod:`ast` module and the sympy expression is built node by node from a whitelist:
numbers, known names, ``+ - * / **``, unary minus and plus, parentheses and calls of a few
functions. Nothing is ever evaluated as Python (``sympy.sympify`` and ``parse_expr`` both would),
so a robot file can never run code.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping

import sympy as sp

FUNCTIONS = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
    "atan2": sp.atan2,
    "sqrt": sp.sqrt,
    "exp": sp.exp,
}
_ARITY = {name: 2 if name == "atan2" else 1 for name in FUNCTIONS}
BUILTIN_NAMES = {"pi": sp.pi}

_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}


MAX_LENGTH = 10_000
"""Longest robot-file expression accepted (characters): a DH entry is a line, not a program."""


class ExpressionError(ValueError):
    """An expression is not in the robot-file language; the message says which part."""


def number_from_value(value: float | int) -> sp.Expr:
    """Exact sympy number from a TOML number (``0.2`` becomes ``1/5``, not a binary float)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ExpressionError(f"expected a number, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ExpressionError(f"{value!r} is not a finite number")
    return sp.Integer(value) if isinstance(value, int) else sp.Rational(repr(value))


def parse_expression(
    text: str | int | float, names: Mapping[str, sp.Expr], max_length: int | None = None
) -> sp.Expr:
    """Parse a robot-file expression into a sympy expression.

    Parameters
    ----------
    text : str or number
        The expression, e.g. ``"d5 + b*cos(gamma)"``, or a plain number.
    names : mapping of str to sympy.Expr
        The names the expression may use (constants and coordinates); ``pi`` is always known.
    max_length : int, optional
        Longest text accepted, in characters (default :data:`MAX_LENGTH`, meant for robot
        files; derived expressions read back from a report may be longer).

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ExpressionError
        On a syntax error, an unknown name, or any construct outside the whitelist
        (attribute access, subscripts, keyword arguments, strings, lambdas, ...).

    Examples
    --------
    >>> import sympy as sp
    >>> b, g = sp.symbols("b gamma")
    >>> parse_expression("0.5*b*cos(gamma)", {"b": b, "gamma": g})
    b*cos(gamma)/2
    >>> parse_expression("__import__('os')", {})
    Traceback (most recent call last):
    ...
    dhdyn.model.expressions.ExpressionError: call of '__import__' is not allowed; functions are ...
    """
    if not isinstance(text, str):
        return number_from_value(text)
    if not text.strip():
        raise ExpressionError("empty expression")
    limit = MAX_LENGTH if max_length is None else max_length
    if len(text) > limit:
        raise ExpressionError(f"expression of {len(text)} characters; the limit is {limit}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
        return _build(tree.body, names, text)
    except SyntaxError as exc:
        raise ExpressionError(f"syntax error in {text[:60]!r}: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"expression nested too deeply: {text[:60]!r}...") from None


def _build(node: ast.AST, names: Mapping[str, sp.Expr], text: str) -> sp.Expr:
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ExpressionError(f"{value!r} in {text!r} is not a number")
        return number_from_value(value)
    if isinstance(node, ast.Name):
        if node.id in names:
            return names[node.id]
        if node.id in BUILTIN_NAMES:
            return BUILTIN_NAMES[node.id]
        raise ExpressionError(f"unknown name '{node.id}' in {text!r}")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left = _build(node.left, names, text)
        right = _build(node.right, names, text)
        return _BINARY[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        operand = _build(node.operand, names, text)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.Call):
        func = node.func.id if isinstance(node.func, ast.Name) else None
        if func not in FUNCTIONS:
            shown = func if func else ast.unparse(node.func)
            raise ExpressionError(
                f"call of '{shown}' is not allowed; functions are {', '.join(FUNCTIONS)}"
            )
        if node.keywords or len(node.args) != _ARITY[func]:
            raise ExpressionError(f"'{func}' takes {_ARITY[func]} positional argument(s)")
        return FUNCTIONS[func](*(_build(arg, names, text) for arg in node.args))
    kind = type(node).__name__
    raise ExpressionError(f"'{ast.unparse(node)}' ({kind}) is not allowed in {text!r}")
