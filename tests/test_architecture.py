"""The layers of ARCHITECTURE.md hold: no module imports a layer above its own, and no import
cycles, beyond the ones listed here with the step of the restructuring that removes them.

The lists are exact: a new import against the layers fails, and so does one that has been
removed but is still listed (strike it from the list in the same commit)."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("layers", ROOT / "tools" / "layers.py")
layers = importlib.util.module_from_spec(_spec)
sys.modules["layers"] = layers  # dataclasses look their module up there
_spec.loader.exec_module(layers)

SRC = ROOT / "src"

# (importer, imported): why it is still there. Each goes with the step of issue 19 named.
KNOWN_VIOLATIONS: dict[tuple[str, str], str] = {}
KNOWN_CYCLES: list[list[str]] = []
# (importer, imported): imports inside functions without a comment giving the reason (none:
# each says why; a new one fails the test below)
KNOWN_SILENT: dict[tuple[str, str], str] = {}


def test_every_module_has_a_layer():
    for name in layers.modules(SRC):
        layers.layer_of(name)  # raises for a module no layer claims


def test_no_import_against_the_layers_beyond_the_known_ones():
    found = {(i.source, i.target): i for i in layers.violations(SRC)}
    new = sorted(set(found) - set(KNOWN_VIOLATIONS))
    gone = sorted(set(KNOWN_VIOLATIONS) - set(found))
    assert not new, "imports against the layers (see ARCHITECTURE.md): " + "; ".join(
        f"{s}:{found[s, t].line} imports {t}" for s, t in new
    )
    assert not gone, f"no longer there, strike them from KNOWN_VIOLATIONS: {gone}"


def test_no_import_cycles_beyond_the_known_ones():
    found = layers.cycles(SRC)
    assert [c for c in found if c not in KNOWN_CYCLES] == [], "new import cycles"
    assert [c for c in KNOWN_CYCLES if c not in found] == [], "strike from KNOWN_CYCLES"


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    src = tmp_path / "src"
    for rel, text in {"dhdyn/__init__.py": "", **files}.items():
        path = src / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return src


def test_the_checker_finds_a_wrong_import_inside_a_function(tmp_path):
    src = _tree(
        tmp_path,
        {
            "dhdyn/model/__init__.py": "",
            "dhdyn/model/good.py": "from dhdyn.errors import DhdynError\n"
            "from typing import TYPE_CHECKING\n"
            "if TYPE_CHECKING:\n    from dhdyn.cli.main import main\n",
            "dhdyn/model/bad.py": "def f():\n    from dhdyn.cli.main import main\n",
            "dhdyn/errors.py": "class DhdynError(Exception):\n    pass\n",
            "dhdyn/cli/__init__.py": "",
            "dhdyn/cli/main.py": "from dhdyn.model import good\n",
        },
    )
    (bad,) = layers.violations(src)
    assert (bad.source, bad.target, bad.line, bad.in_function) == (
        "dhdyn.model.bad",
        "dhdyn.cli.main",
        2,
        True,
    )
    assert layers.main([str(src)]) == 1


def test_the_checker_finds_a_cycle_and_relative_imports(tmp_path):
    src = _tree(
        tmp_path,
        {
            "dhdyn/dynamics/__init__.py": "",
            "dhdyn/dynamics/a.py": "from . import b\n",
            "dhdyn/dynamics/b.py": "def f():\n    from .a import x\n",
        },
    )
    assert layers.cycles(src) == [["dhdyn.dynamics.a", "dhdyn.dynamics.b"]]
    assert layers.violations(src) == []


def test_a_lazy_declaration_is_an_import_under_the_same_rules(tmp_path):
    """``x = lazy_module("dhdyn.x")`` (dhdyn.lazy) is read as an import of dhdyn.x: against the
    layers it fails, and it closes a cycle like any import."""
    src = _tree(
        tmp_path,
        {
            "dhdyn/lazy.py": "def lazy_module(name):\n    return name\n",
            "dhdyn/model/__init__.py": "",
            "dhdyn/model/up.py": "from dhdyn.lazy import lazy_module\n"
            "# start-up: the whole CLI\n"
            "main = lazy_module('dhdyn.cli.main')\n",
            "dhdyn/cli/__init__.py": "",
            "dhdyn/cli/main.py": "",
            "dhdyn/dynamics/__init__.py": "",
            "dhdyn/dynamics/a.py": "import dhdyn.lazy\n"
            "b = dhdyn.lazy.lazy_module('dhdyn.dynamics.b')  # start-up: b is big\n"
            "pathlib = dhdyn.lazy.lazy_module('pathlib')  # not dhdyn's: not checked\n",
            "dhdyn/dynamics/b.py": "from dhdyn.dynamics import a\n",
        },
    )
    (bad,) = layers.violations(src)
    assert (bad.source, bad.target, bad.line, bad.in_function, bad.lazy) == (
        "dhdyn.model.up",
        "dhdyn.cli.main",
        3,
        False,
        True,
    )
    assert bad.reason == "start-up: the whole CLI"
    assert layers.cycles(src) == [["dhdyn.dynamics.a", "dhdyn.dynamics.b"]]
    lazy = {(i.source, i.target, i.reason) for i in layers.imports(src) if i.lazy}
    assert lazy == {
        ("dhdyn.model.up", "dhdyn.cli.main", "start-up: the whole CLI"),
        ("dhdyn.dynamics.a", "dhdyn.dynamics.b", "start-up: b is big"),
    }
    assert layers.main([str(src)]) == 1


@pytest.mark.parametrize(
    ("declaration", "message"),
    [
        ("lazy_module(NAME)", "must name its module by one literal string"),
        ("lazy_module('dhdyn.model', 'x')", "must name its module by one literal string"),
        ("lazy_module('dhdyn.modle.x')", r"lazy_module\('dhdyn.modle.x'\) names no module"),
    ],
)
def test_a_lazy_declaration_the_checker_cannot_read_is_named(tmp_path, declaration, message):
    src = _tree(
        tmp_path,
        {
            "dhdyn/model/__init__.py": "",
            "dhdyn/model/m.py": f"from dhdyn.lazy import lazy_module\nx = {declaration}\n",
        },
    )
    with pytest.raises(ValueError, match=f"dhdyn.model.m:2: .*{message}"):
        layers.imports(src)


def test_the_checker_reads_the_reason_of_an_import(tmp_path):
    src = _tree(
        tmp_path,
        {
            "dhdyn/errors.py": "",
            "dhdyn/model/__init__.py": "",
            "dhdyn/model/m.py": "def f():\n"
            "    # start-up: big,\n"
            "    # and slow\n"
            "    from dhdyn.errors import E\n"
            "def g():\n"
            "    from dhdyn.errors import E  # noqa: F401\n"
            "def h():\n"
            "    from dhdyn.errors import E  # optional: a reason\n",
        },
    )
    reasons = [(i.line, i.in_function, i.reason) for i in layers.imports(src)]
    assert reasons == [
        (4, True, "start-up: big, and slow"),
        (6, True, ""),
        (8, True, "optional: a reason"),
    ]
    assert len(layers.in_function_imports(src)) == 3
    assert layers.main([str(src)]) == 1  # the one without a reason


def test_few_imports_inside_functions_each_with_its_reason():
    """A module imports what it uses at its top, or declares it lazily there (dhdyn.lazy) with
    the reason in a comment; at most MAX_IN_FUNCTION imports stay inside functions outside the
    CLI (issue 19), each with its reason (ARCHITECTURE.md, "Imports")."""
    assert layers.MAX_IN_FUNCTION <= 2  # lower both as imports leave functions; never raise
    inside = layers.in_function_imports(SRC)
    assert len(inside) <= layers.MAX_IN_FUNCTION, "imports inside functions: " + "; ".join(
        f"{i.source}:{i.line} imports {i.target}" for i in inside
    )
    lazy = [i for i in layers.imports(SRC) if i.lazy]
    assert lazy, "no lazy declaration found: does tools/layers.py still read them?"
    silent = {(i.source, i.target): i for i in inside + lazy if not i.reason}
    new = sorted(set(silent) - set(KNOWN_SILENT))
    gone = sorted(set(KNOWN_SILENT) - set(silent))
    assert not new, "imports on use without a comment saying why: " + "; ".join(
        f"{s}:{silent[s, t].line} imports {t}" for s, t in new
    )
    assert not gone, f"no longer there, strike them from KNOWN_SILENT: {gone}"


def test_the_model_layer_imports_no_format(tmp_path):
    """The robot-file reader and writer and URDF are the io layer, above the model: the model
    layer importing one of them is an import against the layers (ARCHITECTURE.md)."""
    assert layers.layer_of("dhdyn.model.robot_model") < layers.layer_of("dhdyn.io.formats")
    assert layers.layer_of("dhdyn.io.urdf_write") < layers.layer_of("dhdyn.kinematics.dh")
    found = [i for i in layers.imports(SRC) if i.source.startswith("dhdyn.model")]
    assert found and not [i for i in found if i.target.startswith("dhdyn.io")]
    src = _tree(
        tmp_path,
        {
            "dhdyn/model/__init__.py": "",
            "dhdyn/model/robot_model.py": "",
            "dhdyn/model/m.py": "from dhdyn.io.robot_file_read import load_model\n",
            "dhdyn/io/__init__.py": "",
            "dhdyn/io/robot_file_read.py": "from dhdyn.model.robot_model import RobotModel\n",
        },
    )
    (bad,) = layers.violations(src)
    assert (bad.source, bad.target, bad.line) == ("dhdyn.model.m", "dhdyn.io.robot_file_read", 1)
    assert layers.main([str(src)]) == 1


def test_a_module_outside_every_layer_is_named(tmp_path):
    src = _tree(tmp_path, {"dhdyn/stray.py": ""})
    with pytest.raises(ValueError, match="dhdyn.stray belongs to no layer"):
        layers.violations(src)


def test_no_module_uses_the_facades_private_attributes():
    """What another module needs of a ``Robot`` it gets through a public, documented name
    (``robot.numeric_dynamics``, ``robot.numeric_kinematics``, ...) or is handed by the facade
    (the chooser returns what the robot keeps), never ``robot._x``, ``getattr(robot, "_x")``
    or ``robot.__dict__["_x"]``."""
    assert {"_dynamics", "_in_use"} <= layers.facade_privates(SRC)  # it reads the real facade
    uses = layers.private_uses(SRC)
    assert not uses, "private attributes of dhdyn.Robot used outside robot.py: " + "; ".join(
        f"{u.module}:{u.line} {u.text}" for u in uses
    )


FACADE = """
from functools import cached_property

class Robot:
    _LOCK = None

    def __init__(self, model):
        self.model = model
        self._cache = {}

    @cached_property
    def _dynamics(self):
        return object()

    def _world(self, q):
        return q

    def frames(self, q):
        return self._world(q), self._cache

    def compile(self):
        self.__dict__.update(_fast=None)
"""


def test_the_checker_finds_a_use_of_the_facades_private_attributes(tmp_path):
    src = _tree(
        tmp_path,
        {
            "dhdyn/robot.py": FACADE,
            "dhdyn/kinematics/__init__.py": "",
            "dhdyn/kinematics/rcm.py": "def rcm_error(robot, q):\n"
            "    world = robot._world(q)\n"
            "    return robot.frames(q), robot.model._world, world\n",
            "dhdyn/viz/__init__.py": "",
            "dhdyn/viz/arm.py": "def drives(robot):\n"
            "    return [r._dynamics.drives for r in (robot,)], type(robot)._LOCK\n"
            "def probe(robot):\n"
            "    return hasattr(robot, '_dynamics'), getattr(robot, 'model', '_world')\n",
            "dhdyn/dynamics/__init__.py": "",
            "dhdyn/dynamics/own.py": "class Other:\n"  # a class's own attribute of that name
            "    def __init__(self, fast):\n"
            "        self._cache = fast\n"
            "        self.__dict__['_fast'] = fast\n"
            "    def _world(self):\n"
            "        return self._cache, self._world, self.__dict__.get('_fast')\n"
            "    def run(this, robot):\n"
            "        return this._world(), robot._cache\n",
            "dhdyn/codegen/__init__.py": "",
            "dhdyn/codegen/choice.py": "def choose(robot, fast):\n"
            "    robot.__dict__['_fast'] = fast\n"
            "    robot.__dict__.update(_cache=1, public=2)\n"
            "    if '_world' not in robot.__dict__ and 'x' in robot.__dict__:\n"
            "        return robot.__dict__.get('_dynamics'), robot.__dict__.get('_other')\n",
        },
    )
    assert layers.facade_privates(src) == {"_LOCK", "_cache", "_dynamics", "_fast", "_world"}
    found = [(u.module, u.line, u.name, u.how) for u in layers.private_uses(src)]
    assert found == [
        ("dhdyn.codegen.choice", 2, "_fast", "__dict__"),
        ("dhdyn.codegen.choice", 3, "_cache", "__dict__"),
        ("dhdyn.codegen.choice", 4, "_world", "__dict__"),
        ("dhdyn.codegen.choice", 5, "_dynamics", "__dict__"),
        ("dhdyn.dynamics.own", 8, "_cache", "attribute"),
        ("dhdyn.kinematics.rcm", 2, "_world", "attribute"),
        ("dhdyn.kinematics.rcm", 3, "_world", "attribute"),
        ("dhdyn.viz.arm", 2, "_dynamics", "attribute"),
        ("dhdyn.viz.arm", 2, "_LOCK", "attribute"),
        ("dhdyn.viz.arm", 4, "_dynamics", "by name"),
    ]
    texts = {u.text for u in layers.private_uses(src)}
    assert {"robot.model._world", "r._dynamics", "type(robot)._LOCK"} <= texts
    assert layers.main([str(src)]) == 1


# --- sizes (ARCHITECTURE.md, "Sizes") ------------------------------------------------------
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 100
LONG_FUNCTIONS: set[tuple[str, str]] = set()
"""The functions over MAX_FUNCTION_LINES that ARCHITECTURE.md gives a reason for (none now)."""


def _sizes(src: Path) -> tuple[list[str], set[tuple[str, str]]]:
    """The modules under ``src/dhdyn`` over MAX_MODULE_LINES and the (module, function) pairs
    over MAX_FUNCTION_LINES, counted with docstrings and comments."""
    big, long = [], set()
    for path in sorted((src / "dhdyn").rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(src).as_posix()
        if text.count("\n") > MAX_MODULE_LINES:
            big.append(f"{rel}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                    long.add((rel, node.name))
    return big, long


def test_no_module_over_600_lines_and_no_function_over_100():
    """A new long module or function fails here, and so does an exception that is no longer
    needed (strike it from LONG_FUNCTIONS and the page)."""
    big, long = _sizes(SRC)
    assert not big, big
    assert long == LONG_FUNCTIONS


def test_the_size_check_finds_a_long_function_and_a_long_module(tmp_path):
    """101 lines of a function (its docstring counted, nested or a method too) and 601 lines
    of a module are over; 100 and 600 are not."""
    body = "    x = 1\n"
    short = "def short():\n" + body * 99  # 100 lines
    longer = "def longer():\n" + '    """Doc."""\n' + body * 99  # 101 lines
    method = "class C:\n    async def method(self):\n" + "        pass\n" * 100  # 101 lines
    src = _tree(
        tmp_path,
        {
            "dhdyn/ok.py": short + "\n" * (600 - 100),
            "dhdyn/sub/__init__.py": "",
            "dhdyn/sub/long.py": short + longer + method,
            "dhdyn/big.py": "x = 1\n" * 601,
        },
    )
    big, long = _sizes(src)
    assert big == ["dhdyn/big.py: 601 lines"]
    assert long == {("dhdyn/sub/long.py", "longer"), ("dhdyn/sub/long.py", "method")}
