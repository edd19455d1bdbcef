"""Expressions as MATLAB/Octave: sympy's ``OctaveCodePrinter`` with the generated names."""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp
from sympy.printing.octave import OctaveCodePrinter


class MatlabPrinter(OctaveCodePrinter):
    """MATLAB (and GNU Octave) for one generated function.

    Parameters
    ----------
    names : mapping of sympy.Symbol to str
        How inputs print (``q(1)``, ``p.m1``, ``p.gravity(3)``); temporaries print as their
        own names (``t0_``).
    """

    def __init__(self, names: Mapping[sp.Symbol, str]):
        super().__init__({"strict": False, "order": "none"})
        self._names = dict(names)

    def _print_Symbol(self, expr):
        return self._names.get(expr, expr.name)
