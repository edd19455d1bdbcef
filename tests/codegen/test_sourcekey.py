"""The compiled cache key covers every dhdyn module a build uses (issue 19, item 7): the set is
found from the imports (:mod:`dhdyn.codegen.sourcekey`), and this checks it against what a
build really loads."""

import json
import os
import subprocess
import sys

from dhdyn.codegen import compiled, sourcekey

BUILD = """
import json, sys
import dhdyn
from dhdyn.codegen import compiled, scalar
from dhdyn.codegen.common import EXPRESSION_FUNCTIONS, collect
robot = dhdyn.load(sys.argv[1])
sources = compiled.generate_sources(robot, "numeric", ("regressor",))
compiled.wrapper_source(robot, sources, "_m", ("regressor",))
scalar.source(collect(robot, "numeric", functions=EXPRESSION_FUNCTIONS))
robot.inverse_dynamics([0.1] * robot.dof, [0.0] * robot.dof, [0.0] * robot.dof)
print(json.dumps(sorted(m for m in sys.modules if m == "dhdyn" or m.startswith("dhdyn."))))
"""


def test_every_module_a_build_loads_is_in_the_key():
    env = {**os.environ, "DHDYN_BACKEND": "numpy"}
    for model in ("polar", "puma560-drives"):
        out = subprocess.run([sys.executable, "-c", BUILD, model], capture_output=True,
                             text=True, env=env, timeout=600, check=True)  # fmt: skip
        loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
        assert "dhdyn.codegen.c.printer" in loaded  # the build did run
        missing = loaded - set(sourcekey.key_modules())
        assert not missing, f"modules a build loads but the cache key does not hash: {missing}"


def test_key_holds_the_templates_and_not_the_command_line():
    names = {p.relative_to(sourcekey.PACKAGE_DIR).as_posix() for p in sourcekey.key_files()}
    assert "codegen/compiled_templates/module.c.tmpl" in names
    assert "codegen/c/templates/source.c.tmpl" in names
    assert "codegen/compiled.py" in names
    assert not any(n.startswith("cli/") for n in names)  # the CLI is not part of a build
    assert compiled._dhdyn_source_hash() == sourcekey.source_hash()


def test_imports_inside_functions_and_relative_ones_are_followed(tmp_path):
    path = tmp_path / "__init__.py"
    path.write_text(
        "import numpy\n"
        "from . import text\n"
        "def later():\n"
        "    from dhdyn.io import robot_file_read\n"
        "    import dhdyn.ops\n"
        "    from .dynamics.numeric import NumericDynamics\n"
        "symbolic = lazy_module('dhdyn.dynamics.symbolic')  # imported on use\n"
    )
    found = sourcekey._imports("dhdyn", path, module_level_only=False)
    assert {
        "dhdyn.text",
        "dhdyn.io.robot_file_read",
        "dhdyn.ops",
        "dhdyn.dynamics.numeric",
    } <= found
    assert "dhdyn.dynamics.symbolic" in found  # a lazy declaration (dhdyn.lazy) is followed
    assert "numpy" not in found
    # importing the package runs its module-level imports, not its lazy declarations
    assert sourcekey._imports("dhdyn", path, module_level_only=True) == {"dhdyn", "dhdyn.text"}
