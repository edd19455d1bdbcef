"""model.tex compiles with pdflatex (nonstop, halting on the first error)."""

from __future__ import annotations

import shutil
import subprocess

import pytest
import sympy as sp

from dhdyn.report import write_latex
from dhdyn.report.display import LINE_CHARS, latex_lines
from dhdyn.report.latex import escape

needs_pdflatex = pytest.mark.skipif(
    shutil.which("pdflatex") is None, reason="pdflatex not installed"
)


def compile_tex(path):
    return subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", path.name],
        cwd=path.parent,
        capture_output=True,
        text=True,
        timeout=120,
    )


@needs_pdflatex
def test_polar_report_compiles(polar_derivation, tmp_path):
    tex = write_latex(polar_derivation, tmp_path / "model.tex")
    result = compile_tex(tex)
    assert result.returncode == 0, result.stdout[-2000:]
    assert (tmp_path / "model.pdf").stat().st_size > 10_000
    text = tex.read_text()
    assert "do not edit" in text.splitlines()[0]
    for title in ("Mass matrix", "Coriolis matrix", "Gravity torques", "Worked solution"):
        assert title in text


@needs_pdflatex
def test_long_expressions_do_not_stop_the_compilation(polar_derivation, tmp_path):
    """A 300-term sum is cut into lines and broken over pages instead of failing."""
    x = sp.symbols("x0:300", real=True)
    long_sum = sum((k + 1) * s * sp.cos(s) for k, s in enumerate(x))
    lines = latex_lines(long_sum, {})
    assert len(lines) > 20
    assert all(len(line) < 8 * LINE_CHARS for line in lines)
    derivation = type(polar_derivation)(**polar_derivation.__dict__)
    derivation.matrices = {**derivation.matrices, "g": sp.Matrix([long_sum, 0])}
    tex = write_latex(derivation, tmp_path / "model.tex")
    result = compile_tex(tex)
    assert result.returncode == 0, result.stdout[-2000:]


def test_escape():
    assert escape("a_b & 50% #1") == r"a\_b \& 50\% \#1"


def test_same_derivation_same_bytes(polar_derivation, tmp_path):
    a = write_latex(polar_derivation, tmp_path / "a.tex").read_bytes()
    b = write_latex(polar_derivation, tmp_path / "b.tex").read_bytes()
    assert a == b
