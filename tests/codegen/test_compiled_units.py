"""A large generated C file built as several translation units: the same functions, once each,
and a library that computes what the NumPy path does."""

from __future__ import annotations

import re

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import c as c_generator
from dhdyn.codegen import compiled_units, generate
from dhdyn.codegen.compiled import compile_robot

DEFINITION = re.compile(r"^(?:static )?(?:void|int) (\w+)\(.*\)$", re.MULTILINE)


def test_short_or_unknown_sources_are_one_unit():
    assert compiled_units.split_source("int x;\n" * 10, 4) == ["int x;\n" * 10]
    odd = "#include <math.h>\nvoid f(void)\n{\n}\nint table[3] = {1, 2, 3};\n"
    assert compiled_units.split_source(odd * 100_000, 4) == [odd * 100_000]


def test_units_define_every_function_once(monkeypatch):
    monkeypatch.setattr(compiled_units, "SPLIT_BYTES", 0)
    monkeypatch.setattr(c_generator, "PART_STATEMENTS", 40)  # parts in a small arm's C
    text = generate(dhdyn.load("puma560"), "c", constants="numeric")["puma560.c"]
    units = compiled_units.split_source(text, 3)
    assert len(units) == 3
    whole = DEFINITION.findall(text)
    assert any(name.endswith("_part3") for name in whole)
    defined = [name for unit in units for name in DEFINITION.findall(unit)]
    assert set(defined) == set(whole)
    # the public functions and the parts once each (the small static helpers, such as
    # puma560_sincos, are copied into each unit that calls them)
    once = [n for n in whole if "_part" in n or not re.search(rf"^static \w+ {n}\(", text, re.M)]
    assert sorted(n for n in defined if n in once) == sorted(once)
    for unit in units:
        assert unit.startswith(text[: text.index("void puma560_default_params")])
    # a part that only its own unit calls stays static there (with a static prototype, and
    # none elsewhere); one another unit calls has external linkage
    kept = 0
    for k, unit in enumerate(units):
        for name in re.findall(r"^static void (\w+_part\d+)\(", unit, re.M):
            kept += 1
            assert re.search(rf"^static void {name}\(.*\);$", unit, re.M)  # its prototype
            assert not any(re.search(rf"\b{name}\(", u) for j, u in enumerate(units) if j != k)
    assert kept > 0


def test_a_build_in_units_computes_what_numpy_does(monkeypatch, tmp_path, rng):
    monkeypatch.setattr(compiled_units, "SPLIT_BYTES", 0)
    monkeypatch.setattr(c_generator, "PART_STATEMENTS", 40)
    monkeypatch.setattr(compiled_units, "build_jobs", lambda: 3)
    made = []
    split = compiled_units.split_source
    monkeypatch.setattr(
        compiled_units, "split_source", lambda text, n: made.append(split(text, n)) or made[-1]
    )
    robot = dhdyn.load("puma560")
    fast = compile_robot(robot, cache=tmp_path)
    assert fast.build.built and len(made) == 1 and len(made[0]) == 3
    q, qd, qdd = (rng.uniform(-1.5, 1.5, (5, robot.dof)) for _ in range(3))
    for got, expected in [
        (fast.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd)),
        (fast.mass_matrix(q), robot.mass_matrix(q)),
        (fast.coriolis_matrix(q, qd), robot.coriolis_matrix(q, qd)),
        (fast.forward_dynamics(q, qd, qdd), robot.forward_dynamics(q, qd, qdd)),
    ]:
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def test_a_unit_that_fails_names_the_model(monkeypatch, tmp_path):
    monkeypatch.setattr(compiled_units, "SPLIT_BYTES", 0)
    monkeypatch.setattr(compiled_units, "build_jobs", lambda: 2)
    monkeypatch.setattr(
        compiled_units, "split_source", lambda text, n: [text, text.replace("{", "{ @", 1)]
    )
    with pytest.raises(dhdyn.CompilerError, match="compiled module of 'polar' failed"):
        compile_robot(dhdyn.load("polar"), cache=tmp_path)
