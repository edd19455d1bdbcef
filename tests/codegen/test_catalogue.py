"""The catalogue of generated functions (dhdyn.dynamics.catalogue) is the one spelling of them.

Each generator's output is read back as text (the C header's prototypes, the Python module's
``def`` lines, the MATLAB file names, the compiled module's method table) and compared with
the catalogue's entries; the modules that used to keep their own lists of names are scanned so
that none grows one again; a compiled build's methods are the catalogue's.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import (
    EXPRESSION_FUNCTIONS,
    OPTIONAL_FUNCTIONS,
    backend,
    choice,
    compiled,
    languages,
)
from dhdyn.codegen import scalar as scalar_path
from dhdyn.codegen.backend import Backend
from dhdyn.codegen.choice import DYNAMICS
from dhdyn.codegen.common import collect
from dhdyn.codegen.compiled import compile_robot
from dhdyn.dynamics import catalogue
from dhdyn.dynamics.catalogue import CATALOGUE, ENTRIES, GeneratedEntry

SRC = Path(dhdyn.__file__).resolve().parent
EVERYTHING = EXPRESSION_FUNCTIONS + OPTIONAL_FUNCTIONS
COMPOSED = {e.name for e in CATALOGUE if e.program == "composed"}


@pytest.fixture(scope="module")
def planar():
    robot = dhdyn.load("planar-2r")
    return robot, collect(robot, "symbolic", functions=EVERYTHING)


def test_the_lists_come_from_the_catalogue():
    """What the callers read is the catalogue's entries, in its order (written out here from
    what each list is for, not from the code)."""
    standard = ("inverse_dynamics", "mass_matrix", "coriolis_matrix", "velocity_torques",
                "gravity_torques", "forward_kinematics", "jacobian")  # fmt: skip
    assert EXPRESSION_FUNCTIONS == standard
    optional = ("regressor", "dtau_dq", "dtau_dqd", "rnea_derivatives")
    assert OPTIONAL_FUNCTIONS == (*optional, "forward_dynamics_derivatives")
    assert catalogue.COMPOSED == ("forward_dynamics", "forward_dynamics_derivatives")
    assert tuple(n for n, _ in compiled.METHODS) == (*standard, "forward_dynamics")
    assert tuple(compiled.OPTIONAL_METHODS) == OPTIONAL_FUNCTIONS
    assert DYNAMICS == (*standard[:5], "forward_dynamics")
    assert scalar_path.METHODS == standard[:5]
    assert [e.name for e in CATALOGUE] == [*standard, "forward_dynamics", *OPTIONAL_FUNCTIONS]


def test_entries_are_checked():
    with pytest.raises(ValueError, match="program must be one of"):
        GeneratedEntry("x", ("q",), "x", ("dof",), "x", "guessed", "x", "x")
    with pytest.raises(ValueError, match="shape dimensions"):
        GeneratedEntry("x", ("q",), "x", ("n",), "x", "straight-line", "x", "x")
    with pytest.raises(ValueError, match="no attribute"):
        catalogue.names(colour="red")
    with pytest.raises(ValueError, match="composed_of"):
        GeneratedEntry("x", ("q",), "x", ("dof",), "x", "composed", "x", "x")
    with pytest.raises(ValueError, match="composed_of"):
        GeneratedEntry("x", ("q",), "x", ("dof",), "x", "straight-line", "x", "x",
                       composed_of=("mass_matrix",))  # fmt: skip
    assert ENTRIES["rnea_derivatives"].sizes(4) == (12, 4)
    assert ENTRIES["regressor"].sizes(2, 20) == (2, 20)


def test_a_composed_function_brings_its_parts():
    """Asking for forward_dynamics_derivatives brings what it is written from; a backend
    writes it where those are, and only there."""
    parts = catalogue.with_parts(("forward_dynamics_derivatives",))
    assert parts == ("forward_dynamics_derivatives", "inverse_dynamics", "mass_matrix",
                     "rnea_derivatives")  # fmt: skip
    assert catalogue.composed_in(EXPRESSION_FUNCTIONS) == ()
    assert catalogue.composed_in(parts[1:]) == ("forward_dynamics_derivatives",)
    robot = dhdyn.load("planar-2r")
    alone = collect(robot, "numeric", functions=("forward_dynamics_derivatives",))
    assert set(alone.functions) == set(parts[1:])
    header = backend("c").render(collect(robot, "numeric"))["planar_2r.h"]
    assert "forward_dynamics_derivatives" not in header


def test_c_header_declares_exactly_the_catalogue(planar):
    robot, cmodel = planar
    header = backend("c").render(cmodel)["planar_2r.h"]
    declared = set(re.findall(r"^(?:void|int) planar_2r_(\w+)\(", header, flags=re.M))
    wanted = set(EVERYTHING) | COMPOSED
    assert declared == wanted | {f"{n}_batch" for n in wanted} | {
        "default_params",
        "update_params",
    }


def test_python_module_defines_exactly_the_catalogue(planar):
    robot, cmodel = planar
    text = backend("python").render(cmodel)["planar_2r.py"]
    public = {n for n in re.findall(r"^def (\w+)\(", text, flags=re.M) if not n.startswith("_")}
    assert public == set(EVERYTHING) | COMPOSED


def test_matlab_files_are_exactly_the_catalogue(planar):
    robot, cmodel = planar
    files = backend("matlab").render(cmodel)
    functions = {re.fullmatch(r"planar_2r_(\w+)\.m", f).group(1) for f in files}
    assert functions == set(EVERYTHING) | COMPOSED | {"default_params", "block"}
    for name in EVERYTHING:  # each file defines the function it is named after
        assert re.search(rf"^function \w+ = planar_2r_{name}\(", files[f"planar_2r_{name}.m"], re.M)


def test_compiled_method_table_is_the_catalogue(planar):
    robot, _ = planar
    sources = compiled.generate_sources(robot, "numeric", OPTIONAL_FUNCTIONS)
    text = compiled.wrapper_source(robot, sources, "m", OPTIONAL_FUNCTIONS)
    fast = re.findall(r"^    FAST\((\w+), \"(\w+)\((.*?)\) -> ", text, flags=re.M)
    assert [n for n, _, _ in fast] == [e.name for e in CATALOGUE]
    for name, doc_name, args in fast:  # the docstring names the method, its inputs and out=
        expected = (*ENTRIES[name].inputs, "*", "out=None")
        assert doc_name == name and tuple(args.split(", ")) == expected
    docs = dict(re.findall(r"^    FAST\((\w+), \"(.*)\"\),", text, flags=re.M))
    for name, wrt in (("dtau_dq", "dq"), ("dtau_dqd", "dqd")):  # not "d tau / d dq"
        assert f"-> d tau / {wrt}, shape (dof, dof)" in docs[name]
    batches = re.findall(r"^    BATCHDEF\((\w+)\),", text, flags=re.M)
    assert sorted(batches) == sorted(e.name for e in CATALOGUE)


def test_compiled_robot_has_the_catalogue_methods(tmp_path):
    robot = dhdyn.load("planar-2r")
    fast = compile_robot(robot, cache=tmp_path, functions=OPTIONAL_FUNCTIONS)
    for entry in CATALOGUE:
        method = getattr(fast, entry.name)
        assert method.__name__ == entry.name
    module = fast._module  # the extension's own table: nothing more than the catalogue
    exposed = {n for n in dir(module) if not n.startswith("_")} - {"params"}
    assert exposed == {e.name for e in CATALOGUE}


def test_scalar_robot_has_the_single_state_methods():
    robot = dhdyn.load("planar-2r")
    built = scalar_path.build(robot)
    for name in DYNAMICS:
        assert callable(getattr(built, name))
    assert set(built._code) == {n for n in DYNAMICS if n not in COMPOSED}


def test_spot_check_reads_the_catalogue():
    """The chooser's check of a build finds a wrong regressor (an optional method) as it does
    the single-state ones, and refuses what it cannot compare."""
    robot = dhdyn.load("planar-2r")

    class Wrong:
        def regressor(self, *states):
            return np.asarray(robot.regressor(*states)) * 1.001

    assert "regressor disagrees" in choice.spot_check(robot, Wrong(), methods=("regressor",))
    assert choice.spot_check(robot, robot, methods=("regressor",)) is None
    with pytest.raises(ValueError, match="not \\['dtau_dq'\\]"):
        choice.spot_check(robot, robot, methods=("dtau_dq",))


def test_every_language_is_a_backend():
    for language in languages():
        chosen = backend(language).BACKEND
        assert isinstance(chosen, Backend) and chosen.language == language
        assert chosen.suffixes and all(s.startswith(".") for s in chosen.suffixes)


READERS = [
    "dynamics/straightline.py",
    *(str(p.relative_to(SRC)) for p in sorted((SRC / "codegen").rglob("*.py"))),
]


def _name_lists(path: Path) -> list[tuple[int, list[str]]]:
    """Tuples, lists and sets of three or more string constants, all of them catalogue names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Tuple | ast.List | ast.Set) and len(node.elts) >= 3:
            values = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
            if all(v in ENTRIES for v in values):
                found.append((node.lineno, values))
    return found


@pytest.mark.parametrize("module", READERS)
def test_no_reader_spells_its_own_list(module):
    """A list of generated functions written out again in a reader (the lists the catalogue
    replaced) fails here: take it from the catalogue instead."""
    assert _name_lists(SRC / module) == []


def test_the_scan_finds_a_list(tmp_path):
    """The scan above is not blind: a module with its own list of names is found."""
    path = tmp_path / "m.py"
    path.write_text('FUNCTIONS = ("inverse_dynamics", "mass_matrix", "jacobian")\n')
    assert _name_lists(path) == [(1, ["inverse_dynamics", "mass_matrix", "jacobian"])]
