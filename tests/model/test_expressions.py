"""The safe expression parser: the whitelist, and nothing else."""

import pytest
import sympy as sp

from dhdyn.model.expressions import ExpressionError, parse_expression

x, b, gamma = sp.symbols("x b gamma")
NAMES = {"x": x, "b": b, "gamma": gamma}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("-x - gamma + pi/2", -x - gamma + sp.pi / 2),
        ("b*cos(gamma)", b * sp.cos(gamma)),
        ("0.2", sp.Rational(1, 5)),
        ("2**3 + +x", 8 + x),
        (
            "atan2(x, b) + sqrt(b) + exp(x) + tan(x) + asin(x) + acos(x) + atan(x)",
            sp.atan2(x, b)
            + sp.sqrt(b)
            + sp.exp(x)
            + sp.tan(x)
            + sp.asin(x)
            + sp.acos(x)
            + sp.atan(x),
        ),
        (3, sp.Integer(3)),
        (0.25, sp.Rational(1, 4)),
    ],
)
def test_whitelisted_expressions(text, expected):
    assert sp.simplify(parse_expression(text, NAMES) - expected) == 0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("__import__('os').system('echo hacked')", "is not allowed"),
        ("__import__('os')", "call of '__import__' is not allowed"),
        ("x.__class__", "Attribute"),
        ("().__class__.__bases__[0]", "is not allowed"),
        ("[1, 2][0]", "is not allowed"),
        ("lambda: 1", "is not allowed"),
        ("sin(x=1)", "positional"),
        ("atan2(x)", "takes 2 positional"),
        ("'abc'", "is not a number"),
        ("True", "is not a number"),
        ("1j", "is not a number"),
        ("x if b else 1", "is not allowed"),
        ("x == 1", "is not allowed"),
        ("x // 2", "is not allowed"),
        ("eval('1')", "call of 'eval'"),
        ("q3 + 1", "unknown name 'q3'"),
        ("e", "unknown name 'e'"),  # e is not Euler's number: only pi is built in
        ("x +", "syntax error"),
        ("", "empty expression"),
        ("-" * 200_000 + "x", "characters; the limit is 10000"),
        ("(" * 4_000 + "x" + ")" * 4_000, "nested too deeply|too many nested parentheses"),
        ("-" * 9_000 + "x", "nested too deeply"),
    ],
)
def test_rejected_expressions(text, message):
    with pytest.raises(ExpressionError, match=message):
        parse_expression(text, NAMES)


def test_nothing_is_evaluated(tmp_path, monkeypatch):
    """A hostile expression must not run: no file appears, no builtin is called."""
    marker = tmp_path / "pwned"
    text = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    with pytest.raises(ExpressionError):
        parse_expression(text, NAMES)
    assert not marker.exists()
