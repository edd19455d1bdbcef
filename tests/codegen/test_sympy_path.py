"""The light paths of code generation against sympy's own (``dhdyn.codegen.sympy_path``).

The recording's canonical sums and products, the renaming pass and the C printer's shortcuts
each promise sympy's result: the files generated inside ``sympy_path()`` (sympy's
constructors and printer throughout) and outside it must be the same, byte for byte.
"""

from __future__ import annotations

import pytest
import sympy as sp

import dhdyn
from dhdyn.codegen import generate, sympy_path
from dhdyn.codegen.c import printer
from dhdyn.dynamics import recording


@pytest.mark.parametrize(
    ("name", "constants"),
    [("puma560", "numeric"), ("dvrk-psm", "numeric"), ("davinci-xi", "symbolic")],
)
def test_the_light_paths_print_what_sympy_prints(name, constants):
    robot = dhdyn.load(name)
    with sympy_path():
        stock = {lang: generate(robot, lang, constants=constants) for lang in ("c", "python")}
    light = {lang: generate(robot, lang, constants=constants) for lang in ("c", "python")}
    assert light == stock


def test_the_switch_takes_effect_and_is_undone_on_error():
    light_add, light_print = recording._add, printer.CPrinter._print_sum
    assert light_add is not sp.Add
    with pytest.raises(RuntimeError, match="inside"), sympy_path():
        assert recording._add is sp.Add and recording._mul is sp.Mul
        assert printer.CPrinter._print_sum is not light_print
        raise RuntimeError("inside")
    assert recording._add is light_add
    assert printer.CPrinter._print_sum is light_print
